/*
 * FMI 2.0 Co-Simulation front end of the Python-backed units (telecosim).
 *
 * This library is binaries/linux64/<modelIdentifier>.so of every Python FMU.
 * It loads pythonfmu's export library (shipped unchanged next to it as
 * binaries/linux64/pythonfmu-export.so) and forwards every FMI call to it,
 * fixing what that library gets wrong for a co-simulation master:
 *
 *  - Status. pythonfmu turns a Python `do_step` returning False into
 *    fmi2Discard and a Python exception into fmi2Fatal, after which its
 *    instance is corrupted (it drops its Python references without clearing
 *    them: the next call, e.g. fmi2FreeInstance, crashes the host). PyUnit
 *    (fmus/fmi_python/pyunit.py) therefore never lets an exception escape; it logs the
 *    error with status fmi2Error instead. This library watches the log
 *    messages of each call and returns at least the worst status logged
 *    during it, so a failing unit yields fmi2Error, not Discard or OK.
 *  - Fatal. After pythonfmu reported fmi2Fatal the inner instance is never
 *    called again (not even freed: leaking beats crashing the host).
 *  - Logging. pythonfmu forwards messages only when loggingOn, and passes the
 *    text as the printf format of the FMI logger (a '%' in a message reads
 *    garbage varargs). The inner instance always logs to us; we forward
 *    messages of status >= fmi2Warning always, others only when the master
 *    enabled logging, with '%' escaped and a category derived from the status
 *    when pythonfmu gives none.
 *  - Resource location. pythonfmu only strips "file://" and decodes "%20";
 *    we decode the whole file URI (file:///p, file:/p, file://localhost/p).
 *  - GUID. pythonfmu does not check it; we do (compiled in as TELECOSIM_GUID).
 *  - FMU state. The units do not declare canGetAndSetFMUstate, so those calls
 *    are refused with fmi2Error instead of pythonfmu's partial implementation.
 *  - Hosts without Python. pythonfmu's library leaves the Python C API
 *    unresolved (it expects to be loaded into a Python process; pythonfmu
 *    issue #202: "undefined symbol: _Py_NoneStruct"). When the process has no
 *    Python C API (a C or C++ master), this library first loads libpython
 *    with RTLD_GLOBAL and initializes the interpreter in the environment the
 *    FMU was exported for, then loads pythonfmu's library. See
 *    python_runtime.c (load_python_runtime); docs/export.md.
 *
 *  - Fast path. In step mode (after fmi2ExitInitializationMode, until
 *    fmi2Terminate or fmi2Reset) fmi2Get/Set Real, Integer and Boolean and
 *    fmi2DoStep skip pythonfmu: the PyUnit instance is called directly,
 *    with memoryviews over the master's arrays and PyUnit's get/set plan of
 *    the value references (cached here per list of them); see "the fast
 *    path" below. The status,
 *    messages and Fatal handling are pythonfmu's, done here: its log queue is
 *    drained to the same logger after each call, an exception escaping the
 *    unit gives pythonfmu's fmi2Fatal message, and whatever the plan cannot
 *    move (an unknown value reference, a wrong type, a variable that cannot
 *    be set, a failure while moving) goes through pythonfmu's call, which
 *    reports it as before. TELECOSIM_PYTHON_FAST_PATH=0 turns it off (read
 *    at fmi2Instantiate): every call then goes through pythonfmu.
 *
 * The FMI types and the fmi2* declarations (with their export attribute) are
 * the standard headers', the same fmpy copy the native units' fmu.c is built
 * against (fmus/builder/native.py: fmi_include_dir); nothing is redeclared here.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "python_runtime.h"

#ifndef TELECOSIM_GUID
#error "compile with -DTELECOSIM_GUID=\"{...}\""
#endif
#ifndef TELECOSIM_MODEL
#error "compile with -DTELECOSIM_MODEL=\"<modelIdentifier>\""
#endif
#define INNER_LIBRARY "pythonfmu-export.so"

/* ---- the inner (pythonfmu) library --------------------------------------- */
/* The functions forwarded to; the others are answered here (see the API below). */
typedef struct {
    fmi2InstantiateTYPE* Instantiate;
    fmi2FreeInstanceTYPE* FreeInstance;
    fmi2SetupExperimentTYPE* SetupExperiment;
    fmi2EnterInitializationModeTYPE* EnterInitializationMode;
    fmi2ExitInitializationModeTYPE* ExitInitializationMode;
    fmi2TerminateTYPE* Terminate;
    fmi2ResetTYPE* Reset;
    fmi2GetRealTYPE* GetReal;
    fmi2GetIntegerTYPE* GetInteger;
    fmi2GetBooleanTYPE* GetBoolean;
    fmi2GetStringTYPE* GetString;
    fmi2SetRealTYPE* SetReal;
    fmi2SetIntegerTYPE* SetInteger;
    fmi2SetBooleanTYPE* SetBoolean;
    fmi2SetStringTYPE* SetString;
    fmi2DoStepTYPE* DoStep;
    fmi2GetRealStatusTYPE* GetRealStatus;
} Inner;

static Inner inner;
static char inner_error[3072];
static char inner_note[1536];            /* how the Python runtime was found (debug log) */
static pthread_mutex_t inner_lock = PTHREAD_MUTEX_INITIALIZER;
static int inner_tried = 0;              /* load_inner ran (once per process, under inner_lock) */
static int inner_ok = 0;
static PythonApi py;                     /* the Python C API of the fast path (python_api_resolve) */
static int py_ok = 0;                    /* resolved (by load_inner) */
static char py_why[256];                 /* why not */

/* The reason load_inner failed, reported by every fmi2Instantiate (truncated to fit). */
static void set_inner_error(const char* fmt, ...) __attribute__((format(printf, 1, 2)));

static void set_inner_error(const char* fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(inner_error, sizeof inner_error, fmt, ap);
    va_end(ap);
}

#define LOAD(handle, name)                                                        \
    do {                                                                          \
        *(void**)(&inner.name) = dlsym(handle, "fmi2" #name);                     \
        if (!inner.name) {                                                        \
            set_inner_error("%s lacks fmi2%s", INNER_LIBRARY, #name);             \
            return 0;                                                             \
        }                                                                         \
    } while (0)

static void (*inner_finalize)(void);

static void release_inner_state(void) {
    if (inner_finalize) inner_finalize();
    inner_finalize = NULL;
}

/* pythonfmu's library is next to ours (binaries/linux64/): its path into path[n]. */
static int inner_library_path(char* path, size_t n) {
    Dl_info info;
    if (!dladdr((void*)&inner_library_path, &info) || !info.dli_fname) {
        set_inner_error("cannot locate the FMU binary (dladdr failed)");
        return 0;
    }
    const char* slash = strrchr(info.dli_fname, '/');
    size_t dir = slash ? (size_t)(slash - info.dli_fname) : 0;
    if (dir + 1 + sizeof INNER_LIBRARY > n) {
        set_inner_error("path of the FMU binary too long");
        return 0;
    }
    if (dir) memcpy(path, info.dli_fname, dir);
    else path[dir++] = '.';
    snprintf(path + dir, n - dir, "/%s", INNER_LIBRARY);
    return 1;
}

/* The forwarded functions; the first missing one is the error. */
static int resolve_inner(void* handle) {
    LOAD(handle, Instantiate);
    LOAD(handle, FreeInstance);
    LOAD(handle, SetupExperiment);
    LOAD(handle, EnterInitializationMode);
    LOAD(handle, ExitInitializationMode);
    LOAD(handle, Terminate);
    LOAD(handle, Reset);
    LOAD(handle, GetReal);
    LOAD(handle, GetInteger);
    LOAD(handle, GetBoolean);
    LOAD(handle, GetString);
    LOAD(handle, SetReal);
    LOAD(handle, SetInteger);
    LOAD(handle, SetBoolean);
    LOAD(handle, SetString);
    LOAD(handle, DoStep);
    LOAD(handle, GetRealStatus);
    return 1;
}

/* Once per process: the Python runtime first (pythonfmu's library needs its C API),
 * then pythonfmu's library. Sets inner_ok, or inner_error. */
static void load_inner(const char* resources) {
    if (!load_python_runtime(resources, inner_error, sizeof inner_error, inner_note, sizeof inner_note))
        return;
    char path[4096];
    if (!inner_library_path(path, sizeof path)) return;
    /* Never dlclose'd: pythonfmu's library owns interpreter state. */
    void* handle = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!handle) {
        set_inner_error("cannot load %s: %s", path, dlerror());
        return;
    }
    if (!resolve_inner(handle)) return;
    /* pythonfmu keeps its interpreter guard in a global shared_ptr that is released twice
     * when the process exits with the library still loaded (first by its static destructor,
     * then by its __attribute__((destructor)), on the freed control block: a double free
     * that aborts a C host at exit). Releasing it ourselves from an atexit handler, which
     * runs before both (registered later), leaves them nothing to do. */
    *(void**)(&inner_finalize) = dlsym(handle, "finalizePythonInterpreter");
    if (inner_finalize) atexit(release_inner_state);
    py_ok = python_api_resolve(&py, py_why, sizeof py_why);
    inner_ok = 1;
}

/* ---- one instance --------------------------------------------------------- */
/* One list of value references the master gets or sets, and PyUnit's plan for it. */
typedef struct {
    fmi2ValueReference* vr;          /* a copy */
    size_t nvr;
    PyObj* plan;                     /* PyUnit's plan, or None: pythonfmu's path moves this list */
} PlanEntry;

#define PLANS_KEPT 8                 /* a master moves one or two lists per direction */
typedef struct {
    PlanEntry entry[PLANS_KEPT];
    int used, next;                  /* next: the entry replaced when all are used */
} Plans;

/* The types the fast path moves: the PyUnit type name, the memoryview format of the C type. */
enum { REAL, INTEGER, BOOLEAN, FAST_TYPES };
static const struct {
    const char* name;
    const char* format;
    size_t size;
    const char* get_what;            /* pythonfmu's words for a failure (handle_py_exception) */
    const char* set_what;
} fast_type[FAST_TYPES] = {
    {"Real", "d", sizeof(fmi2Real), "[getReal] PyObject_CallMethod", "[setReal] PyObject_CallMethod"},
    {"Integer", "i", sizeof(fmi2Integer), "[getInteger] PyObject_CallMethod", "[setInteger] PyObject_CallMethod"},
    {"Boolean", "i", sizeof(fmi2Boolean), "[getBoolean] PyObject_CallMethod", "[setBoolean] PyObject_CallMethod"},
};

typedef struct {
    int enabled;                     /* TELECOSIM_PYTHON_FAST_PATH is not 0, and the API resolved */
    PyObj* unit;                     /* the PyUnit instance pythonfmu created (our reference) */
    PyObj* log_queue;                /* its log queue, the list pythonfmu drains */
    int stepping;                    /* step mode: the fast path is taken */
    Plans get[FAST_TYPES], set[FAST_TYPES];
    int timed;                       /* the last fmi2DoStep was a fast one: */
    double last_successful_time;     /* fmi2LastSuccessfulTime, as pythonfmu would keep it */
} Fast;

typedef struct {
    fmi2Component inner;
    fmi2CallbackFunctions host;      /* the master's callbacks */
    fmi2CallbackFunctions to_inner;  /* ours, handed to pythonfmu */
    char* name;
    int logging_on;                  /* the master's wish */
    int dead;                        /* pythonfmu reported fmi2Fatal */
    fmi2Status worst;                /* worst status logged during the current call */
    Fast fast;
} Shim;

static const char* status_category(fmi2Status s) {
    switch (s) {
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    case fmi2Fatal: return "logStatusFatal";
    default: return "logAll";
    }
}

/* Sends one message to the master's logger: warnings and errors always, others when
 * logging is on (pythonfmu would drop them unless loggingOn). */
static void emit(Shim* s, fmi2Status status, const char* category, const char* message) {
    if (!s->host.logger) return;
    if (!(s->logging_on || status >= fmi2Warning)) return;
    if (!category || !*category) category = status_category(status);
    if (!message) message = "";
    /* FMI: the message is a printf format; escape the '%' of the text. */
    size_t percents = 0, n = 0;
    for (const char* p = message; *p; p++, n++) percents += (*p == '%');
    if (!percents) {
        s->host.logger(s->host.componentEnvironment, s->name, status, category, message);
        return;
    }
    char* escaped = malloc(n + percents + 1);
    if (!escaped) return;
    char* q = escaped;
    for (const char* p = message; *p; p++) {
        *q++ = *p;
        if (*p == '%') *q++ = '%';
    }
    *q = '\0';
    s->host.logger(s->host.componentEnvironment, s->name, status, category, escaped);
    free(escaped);
}

/* pythonfmu's logger callback: remembers the worst status of the current call. */
static void inner_logger(fmi2ComponentEnvironment env, fmi2String instanceName, fmi2Status status,
                         fmi2String category, fmi2String message, ...) {
    (void)instanceName;
    Shim* s = (Shim*)env;
    if (!s) return;
    if (status > s->worst && status <= fmi2Fatal) s->worst = status;
    emit(s, status, category, message);
}

/* A message of the front end itself (printf-style). */
static void logf_(Shim* s, fmi2Status status, const char* fmt, ...) {
    char buf[4096];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    emit(s, status, NULL, buf);
}

/* The status of a forwarded call: at least the worst error logged during it (pythonfmu
 * returns OK or Discard for a unit that logged an error); Fatal ends the instance. */
static fmi2Status finish(Shim* s, fmi2Status st) {
    if (st == fmi2Fatal) s->dead = 1;
    if (s->worst >= fmi2Error && st < s->worst) st = s->worst;
    return st;
}

#define SHIM(c, fn)                                                              \
    Shim* s = (Shim*)(c);                                                        \
    if (!s) return fmi2Error;                                                    \
    if (s->dead) {                                                               \
        logf_(s, fmi2Fatal, "%s: the instance failed fatally before; "           \
              "no further calls are possible", fn);                              \
        return fmi2Fatal;                                                        \
    }                                                                            \
    s->worst = fmi2OK

/* ---- the fast path ---------------------------------------------------------- */
/* In step mode, fmi2Get/Set Real, Integer, Boolean and fmi2DoStep call the PyUnit instance directly
 * (fmus/fmi_python/pyunit.py, "the front end's fast path"), doing what pythonfmu's call would do around
 * it: the GIL, the method, its log queue drained to inner_logger, an escaping exception as
 * fmi2Fatal with pythonfmu's message. Every function here runs under the GIL unless it
 * takes it itself (fast_*). */
#define REGISTRY "_telecosim_fmu_instances"   /* fmus/fmi_python/pyunit.py: FRONT_END_REGISTRY */
#define FAST_PATH_ENV "TELECOSIM_PYTHON_FAST_PATH"

/* Interned attribute and method names, made once per process. */
static struct {
    PyObj *fast_plan, *fast_get, *fast_set, *do_step, *get_log_queue, *msg, *category, *status,
        *release, *type[FAST_TYPES];
} names;
static int names_made = 0;

static int make_names(void) {
    if (names_made) return 1;
    const char* text[] = {"_pyunit_fast_plan", "_pyunit_fast_get", "_pyunit_fast_set", "do_step",
                          "_get_log_queue", "msg", "category", "status", "release",
                          fast_type[REAL].name, fast_type[INTEGER].name, fast_type[BOOLEAN].name};
    PyObj** slot[] = {&names.fast_plan, &names.fast_get, &names.fast_set, &names.do_step,
                      &names.get_log_queue, &names.msg, &names.category, &names.status,
                      &names.release, &names.type[REAL], &names.type[INTEGER], &names.type[BOOLEAN]};
    for (size_t k = 0; k < sizeof text / sizeof text[0]; k++)
        if (!*slot[k] && !(*slot[k] = py.intern(text[k]))) return 0;
    names_made = 1;
    return 1;
}

/* TELECOSIM_PYTHON_FAST_PATH: unset or 1 on, 0 off; another value is warned about (on). */
static int fast_path_wanted(Shim* s) {
    const char* v = getenv(FAST_PATH_ENV);
    if (!v || !strcmp(v, "1") || !*v) return 1;
    if (!strcmp(v, "0")) return 0;
    logf_(s, fmi2Warning, "%s=%s: expected 0 (off) or 1 (on); the fast path stays on", FAST_PATH_ENV, v);
    return 1;
}

/* A memoryview over n items of a C array (valid during the call only: released after it). */
static PyObj* view(const void* data, size_t n, size_t itemsize, const char* format, int readonly) {
    PyBufferInfo b = {(void*)data, NULL, (ptrdiff_t)(n * itemsize), (ptrdiff_t)itemsize, readonly, 1,
                      format, NULL, NULL, NULL, NULL};
    return py.memoryview(&b);
}

/* memoryview.release(): a view the unit kept would read the master's memory after the call. */
static void release_view(PyObj* v) {
    if (!v) return;
    py.dec_ref(py.call_method(v, names.release, NULL));
    py.err_clear();                      /* still exported (numpy): freed with the last holder */
    py.dec_ref(v);
}

/* The registry dict sys._telecosim_fmu_instances (made on first use), borrowed; NULL on failure. */
static PyObj* registry(void) {
    PyObj* r = py.sys_get(REGISTRY);
    if (r) return r;
    PyObj* d = py.dict_new();
    int bad = !d || py.sys_set(REGISTRY, d) != 0;
    py.dec_ref(d);
    return bad ? NULL : py.sys_get(REGISTRY);
}

/* Before pythonfmu creates the Python instance (fmi2Instantiate, fmi2Reset): an empty slot
 * (None) under this thread's id, which PyUnit.__init__ fills with itself. */
static void fast_expect(Shim* s) {
    if (!s->fast.enabled) return;
    int gil = py.gil_ensure();
    PyObj* r = make_names() ? registry() : NULL;
    PyObj* key = r ? py.from_ulong(py.thread_ident()) : NULL;
    if (!key || py.dict_set(r, key, py.none) != 0) s->fast.enabled = 0;
    py.dec_ref(key);
    py.err_clear();
    py.gil_release(gil);
}

/* After it: the slot taken out; the instance in it (if pythonfmu made one) adopted with its
 * log queue (pythonfmu's _get_log_queue()). */
static void fast_adopt(Shim* s, int created) {
    if (!s->fast.enabled) return;
    int gil = py.gil_ensure();
    PyObj* r = registry();
    PyObj* key = r ? py.from_ulong(py.thread_ident()) : NULL;
    PyObj* unit = key ? py.dict_get(r, key) : NULL;   /* borrowed */
    if (unit && unit != py.none && created) {
        PyObj* queue = py.call_method(unit, names.get_log_queue, NULL);
        if (queue) {
            py.inc_ref(unit);
            s->fast.unit = unit;
            s->fast.log_queue = queue;
        }
    }
    if (unit) py.dict_del(r, key);
    py.dec_ref(key);
    py.err_clear();
    py.gil_release(gil);
}

static void plans_clear(Plans* p) {
    for (int k = 0; k < p->used; k++) {
        free(p->entry[k].vr);
        py.dec_ref(p->entry[k].plan);
    }
    memset(p, 0, sizeof *p);
}

/* Drops the instance and the plans (fmi2FreeInstance, fmi2Reset): pythonfmu then holds the
 * last reference, as without the fast path. */
static void fast_release(Shim* s) {
    if (!s->fast.unit) return;
    int gil = py.gil_ensure();
    for (int t = 0; t < FAST_TYPES; t++) {
        plans_clear(&s->fast.get[t]);
        plans_clear(&s->fast.set[t]);
    }
    py.dec_ref(s->fast.unit);
    py.dec_ref(s->fast.log_queue);
    py.gil_release(gil);
    s->fast.unit = s->fast.log_queue = NULL;
    s->fast.stepping = 0;
}

/* The text of attribute `name` of a message (UTF-8; "" for None or a missing one). The object
 * holding it is appended to keep[] (released by the caller after logging). */
static const char* message_text(PyObj* m, PyObj* name, PyObj** keep) {
    PyObj* v = py.get_attr(m, name);
    *keep = v;
    const char* text = (v && v != py.none) ? py.utf8(v) : "";
    py.err_clear();
    return text ? text : "(a message that is not valid text)";
}

/* What pythonfmu's clearLogBuffer does after each call: every queued message to our logger
 * (status, category or none, text), then the queue emptied. */
static void drain(Shim* s) {
    ptrdiff_t n = py.list_size(s->fast.log_queue);
    for (ptrdiff_t i = 0; i < n; i++) {
        PyObj* m = py.list_item(s->fast.log_queue, i);
        PyObj *keep[3] = {NULL, NULL, NULL};
        const char* text = message_text(m, names.msg, &keep[0]);
        const char* category = message_text(m, names.category, &keep[1]);
        keep[2] = py.get_attr(m, names.status);
        long status = keep[2] ? py.as_long(keep[2]) : (long)fmi2Error;
        py.err_clear();
        inner_logger(s, s->name, (fmi2Status)status, *category ? category : NULL, text);
        for (int k = 0; k < 3; k++) py.dec_ref(keep[k]);
    }
    if (n > 0) py.list_set_slice(s->fast.log_queue, 0, n, NULL);
    py.err_clear();
}

/* An exception escaped the unit (a BaseException: PyUnit catches the others): what pythonfmu's
 * handle_py_exception reports, after the queued messages, and fmi2Fatal. */
static fmi2Status fast_fatal(Shim* s, const char* what) {
    PyObj *type = NULL, *value = NULL, *traceback = NULL;
    py.err_fetch(&type, &value, &traceback);
    drain(s);
    PyObj* repr = value ? py.repr(value) : NULL;
    const char* text = repr ? py.utf8(repr) : NULL;
    py.err_clear();
    const char* head = "Fatal py exception encountered: ";
    size_t n = strlen(head) + strlen(what) + 2 + strlen(text ? text : "unknown error");
    char* message = malloc(n);
    if (message) {
        snprintf(message, n, "%s%s\n%s", head, what, text ? text : "unknown error");
        inner_logger(s, s->name, fmi2Fatal, NULL, message);
        free(message);
    }
    py.dec_ref(repr);
    py.dec_ref(type);
    py.dec_ref(value);
    py.dec_ref(traceback);
    return fmi2Fatal;
}

/* PyUnit's plan for this list of value references (borrowed: the cache holds it), made by the
 * unit on the first call with the list; NULL if that raised (the exception is set). */
static PyObj* plan_of(Shim* s, int type, int setting, const fmi2ValueReference vr[], size_t nvr) {
    Plans* p = setting ? &s->fast.set[type] : &s->fast.get[type];
    for (int k = 0; k < p->used; k++)
        if (p->entry[k].nvr == nvr && !memcmp(p->entry[k].vr, vr, nvr * sizeof *vr)) return p->entry[k].plan;
    PyObj* refs = view(vr, nvr, sizeof *vr, "I", 1);
    PyObj* plan = refs ? py.call_method(s->fast.unit, names.fast_plan, names.type[type], refs,
                                        setting ? py.true_ : py.false_, NULL)
                       : NULL;
    release_view(refs);
    if (!plan) return NULL;
    fmi2ValueReference* copy = malloc(nvr * sizeof *vr);
    if (!copy) {                         /* out of memory: pythonfmu's path, this time */
        py.dec_ref(plan);
        return py.none;
    }
    memcpy(copy, vr, nvr * sizeof *vr);
    int k = p->used;
    if (k < PLANS_KEPT) {
        p->used++;
    } else {                             /* all kept: replace the oldest */
        k = p->next;
        p->next = (p->next + 1) % PLANS_KEPT;
    }
    PlanEntry* e = &p->entry[k];
    free(e->vr);
    py.dec_ref(e->plan);
    *e = (PlanEntry){copy, nvr, plan};
    return plan;
}

/* One fmi2Get<type> (setting 0, data = the master's values out) or fmi2Set<type> (1, in) by
 * plan. 1 if done (status in *st), 0 if pythonfmu's call must do it. */
static int fast_move(Shim* s, int type, int setting, const fmi2ValueReference vr[], size_t nvr, const void* data,
                     fmi2Status* st) {
    if (!s->fast.stepping) return 0;
    int gil = py.gil_ensure();
    int done = 0;
    PyObj* plan = plan_of(s, type, setting, vr, nvr);
    PyObj* result = NULL;
    if (plan && plan != py.none) {
        PyObj* values = view(data, nvr, fast_type[type].size, fast_type[type].format, setting);
        result = values ? py.call_method(s->fast.unit, setting ? names.fast_set : names.fast_get, plan, values, NULL)
                        : NULL;
        release_view(values);
    }
    if (!plan || (plan != py.none && !result)) {
        *st = fast_fatal(s, setting ? fast_type[type].set_what : fast_type[type].get_what);
        done = 1;
    } else if (result == py.true_) {
        drain(s);
        *st = fmi2OK;
        done = 1;
    }
    py.dec_ref(result);
    py.gil_release(gil);
    return done;
}

/* One fmi2DoStep: the unit's do_step, as pythonfmu calls it (True: fmi2OK, else fmi2Discard). */
static fmi2Status fast_do_step(Shim* s, fmi2Real t, fmi2Real h) {
    int gil = py.gil_ensure();
    PyObj* a = py.from_double(t);
    PyObj* b = py.from_double(h);
    PyObj* result = (a && b) ? py.call_method(s->fast.unit, names.do_step, a, b, NULL) : NULL;
    py.dec_ref(a);
    py.dec_ref(b);
    fmi2Status st;
    if (!result) {
        st = fast_fatal(s, "[doStep] PyObject_CallMethod");
    } else {
        int ok = py.is_true(result) != 0;    /* pythonfmu: static_cast<bool>(PyObject_IsTrue) */
        py.dec_ref(result);
        py.err_clear();
        drain(s);
        st = ok ? fmi2OK : fmi2Discard;
        s->fast.timed = 1;
        s->fast.last_successful_time = ok ? t + h : t;
    }
    py.gil_release(gil);
    return st;
}

/* A debug line per instance: whether its calls take the fast path, and if not why. */
static void log_fast_path(Shim* s) {
    if (s->fast.unit) logf_(s, fmi2OK, "fast path on (%s=0 turns it off)", FAST_PATH_ENV);
    else if (!py_ok) logf_(s, fmi2OK, "fast path off: %s", py_why);
    else if (!s->fast.enabled) logf_(s, fmi2OK, "fast path off (%s)", FAST_PATH_ENV);
    else logf_(s, fmi2OK, "fast path off: the Python instance did not register (not a PyUnit?)");
}

/* ---- FMI 2.0 API ---------------------------------------------------------- */
/* Declared (and exported) by fmi2Functions.h; the library is built -fvisibility=hidden,
 * so these are its only exported symbols. */
const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

static int hexval(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* file URI (or plain path) -> malloc'ed plain path, NULL if not a local file */
static char* uri_to_path(const char* uri) {
    const char* p = uri;
    if (strncmp(p, "file:", 5) == 0) {
        p += 5;
        if (strncmp(p, "//", 2) == 0) {
            p += 2;
            if (strncmp(p, "localhost/", 10) == 0) p += 9;
            else if (*p != '/') return NULL; /* file://host/... */
        }
    }
    char* out = malloc(strlen(p) + 1);
    if (!out) return NULL;
    char* q = out;
    while (*p) {
        if (p[0] == '%' && hexval(p[1]) >= 0 && hexval(p[2]) >= 0) {
            *q++ = (char)(hexval(p[1]) * 16 + hexval(p[2]));
            p += 3;
        } else {
            *q++ = *p++;
        }
    }
    *q = '\0';
    size_t n = strlen(out);
    while (n > 1 && out[n - 1] == '/') out[--n] = '\0';
    return out;
}

/* A new instance whose log goes to the master's logger, before anything is checked. */
static Shim* new_shim(fmi2String instanceName, const fmi2CallbackFunctions* functions,
                      fmi2Boolean loggingOn) {
    Shim* s = calloc(1, sizeof *s);
    if (!s) return NULL;
    /* memcpy, not assignment: the fields are const in the FMI 2.0 headers (not since 2.0.1) */
    const fmi2CallbackFunctions to_inner = {inner_logger, calloc, free, NULL, s};
    if (functions) memcpy(&s->host, functions, sizeof s->host);
    memcpy(&s->to_inner, &to_inner, sizeof to_inner);
    s->name = strdup(instanceName ? instanceName : TELECOSIM_MODEL);
    s->logging_on = loggingOn;
    return s;
}

static void free_shim(Shim* s) {
    free(s->name);
    free(s);
}

/* Why the master's arguments are refused (NULL: accepted, the path in *resources). */
static const char* refuse(fmi2Type fmuType, fmi2String fmuGUID, fmi2String fmuResourceLocation,
                          char** resources) {
    if (fmuType != fmi2CoSimulation) return "only Co-Simulation is supported";
    if (!fmuGUID || strcmp(fmuGUID, TELECOSIM_GUID) != 0) return "GUID mismatch";
    if (!fmuResourceLocation || !(*resources = uri_to_path(fmuResourceLocation)))
        return "the resource location is not a local file URI";
    return NULL;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions* functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Shim* s = new_shim(instanceName, functions, loggingOn);
    if (!s) return NULL;
    char* resources = NULL;
    const char* why = refuse(fmuType, fmuGUID, fmuResourceLocation, &resources);
    if (why) {
        logf_(s, fmi2Error, "fmi2Instantiate(%s): %s (GUID given %s, expected %s; resources %s)",
              TELECOSIM_MODEL, why, fmuGUID ? fmuGUID : "(null)", TELECOSIM_GUID,
              fmuResourceLocation ? fmuResourceLocation : "(null)");
        free(resources);
        free_shim(s);
        return NULL;
    }
    pthread_mutex_lock(&inner_lock);
    if (!inner_tried) {                 /* the first instance's resources/python_env.txt counts */
        inner_tried = 1;
        load_inner(resources);
    }
    pthread_mutex_unlock(&inner_lock);
    if (!inner_ok) {
        logf_(s, fmi2Error, "fmi2Instantiate(%s): %s", TELECOSIM_MODEL, inner_error);
        free(resources);
        free_shim(s);
        return NULL;
    }
    if (inner_note[0]) logf_(s, fmi2OK, "%s", inner_note);
    s->fast.enabled = fast_path_wanted(s) && py_ok;
    fast_expect(s);
    s->inner = inner.Instantiate(s->name, fmuType, fmuGUID, resources, &s->to_inner, visible, fmi2True);
    fast_adopt(s, s->inner != NULL);
    log_fast_path(s);
    free(resources);
    if (!s->inner) {
        logf_(s, fmi2Error, "fmi2Instantiate(%s): the Python unit could not be instantiated",
              TELECOSIM_MODEL);
        free_shim(s);
        return NULL;
    }
    return s;
}

void fmi2FreeInstance(fmi2Component c) {
    Shim* s = (Shim*)c;
    if (!s) return;
    fast_release(s);
    if (!s->dead) inner.FreeInstance(s->inner);
    free(s->name);
    free(s);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                                      const fmi2String categories[]) {
    (void)nCategories;
    (void)categories; /* no LogCategories are declared: categories are not filtered */
    Shim* s = (Shim*)c;
    if (!s) return fmi2Error;
    s->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                      fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    SHIM(c, "fmi2SetupExperiment");
    return finish(s, inner.SetupExperiment(s->inner, toleranceDefined, tolerance, startTime,
                                           stopTimeDefined, stopTime));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    SHIM(c, "fmi2EnterInitializationMode");
    s->fast.stepping = 0;
    return finish(s, inner.EnterInitializationMode(s->inner));
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    SHIM(c, "fmi2ExitInitializationMode");
    fmi2Status st = finish(s, inner.ExitInitializationMode(s->inner));
    s->fast.stepping = s->fast.unit != NULL && !s->dead;   /* PyUnit's set plans are step mode's now */
    return st;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    SHIM(c, "fmi2Terminate");
    s->fast.stepping = 0;
    return finish(s, inner.Terminate(s->inner));
}

fmi2Status fmi2Reset(fmi2Component c) {
    SHIM(c, "fmi2Reset");
    fast_release(s);                     /* pythonfmu makes a new Python instance: adopt that one */
    fast_expect(s);
    fmi2Status st = finish(s, inner.Reset(s->inner));
    fast_adopt(s, !s->dead);
    return st;
}

#define GETSET(Name, T)                                                              \
    fmi2Status fmi2Get##Name(fmi2Component c, const fmi2ValueReference vr[],  \
                                    size_t nvr, T value[]) {                         \
        SHIM(c, "fmi2Get" #Name);                                                    \
        if (nvr == 0) return fmi2OK;                                                 \
        return finish(s, inner.Get##Name(s->inner, vr, nvr, value));                 \
    }                                                                                \
    fmi2Status fmi2Set##Name(fmi2Component c, const fmi2ValueReference vr[],  \
                                    size_t nvr, const T value[]) {                   \
        SHIM(c, "fmi2Set" #Name);                                                    \
        if (nvr == 0) return fmi2OK;                                                 \
        return finish(s, inner.Set##Name(s->inner, vr, nvr, value));                 \
    }

#define GETSET_FAST(Name, T, TYPE)                                                   \
    fmi2Status fmi2Get##Name(fmi2Component c, const fmi2ValueReference vr[],         \
                             size_t nvr, T value[]) {                                \
        SHIM(c, "fmi2Get" #Name);                                                    \
        if (nvr == 0) return fmi2OK;                                                 \
        fmi2Status st;                                                               \
        if (fast_move(s, TYPE, 0, vr, nvr, value, &st)) return finish(s, st);        \
        return finish(s, inner.Get##Name(s->inner, vr, nvr, value));                 \
    }                                                                                \
    fmi2Status fmi2Set##Name(fmi2Component c, const fmi2ValueReference vr[],         \
                             size_t nvr, const T value[]) {                          \
        SHIM(c, "fmi2Set" #Name);                                                    \
        if (nvr == 0) return fmi2OK;                                                 \
        fmi2Status st;                                                               \
        if (fast_move(s, TYPE, 1, vr, nvr, value, &st)) return finish(s, st);        \
        return finish(s, inner.Set##Name(s->inner, vr, nvr, value));                 \
    }

GETSET_FAST(Real, fmi2Real, REAL)
GETSET_FAST(Integer, fmi2Integer, INTEGER)
GETSET_FAST(Boolean, fmi2Boolean, BOOLEAN)
GETSET(String, fmi2String)

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                             fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    SHIM(c, "fmi2DoStep");
    if (s->fast.stepping) return finish(s, fast_do_step(s, currentCommunicationPoint, communicationStepSize));
    s->fast.timed = 0;                   /* pythonfmu's own fmi2LastSuccessfulTime from here */
    return finish(s, inner.DoStep(s->inner, currentCommunicationPoint, communicationStepSize,
                                  noSetFMUStatePriorToCurrentPoint));
}

static fmi2Status unsupported(fmi2Component c, const char* fn) {
    Shim* s = (Shim*)c;
    if (s) logf_(s, fmi2Error, "%s is not supported by %s", fn, TELECOSIM_MODEL);
    return fmi2Error;
}

fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status* value) {
    Shim* s = (Shim*)c;
    if (s && value && k == fmi2DoStepStatus) { /* doStep is synchronous */
        *value = fmi2OK;
        return fmi2OK;
    }
    return unsupported(c, "fmi2GetStatus for this status kind");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real* value) {
    SHIM(c, "fmi2GetRealStatus");
    if (k == fmi2LastSuccessfulTime && value && s->fast.timed) {
        *value = s->fast.last_successful_time;
        return fmi2OK;
    }
    return finish(s, inner.GetRealStatus(s->inner, k, value));
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer* value) {
    (void)k;
    (void)value;
    return unsupported(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean* value) {
    Shim* s = (Shim*)c;
    if (s && value && k == fmi2Terminated) { /* the units never request termination */
        *value = fmi2False;
        return fmi2OK;
    }
    return unsupported(c, "fmi2GetBooleanStatus for this status kind");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String* value) {
    (void)k;
    (void)value;
    return unsupported(c, "fmi2GetStringStatus");
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* state) {
    (void)state;
    return unsupported(c, "fmi2GetFMUstate (canGetAndSetFMUstate=false)");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    (void)state;
    return unsupported(c, "fmi2SetFMUstate (canGetAndSetFMUstate=false)");
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* state) {
    (void)state;
    return unsupported(c, "fmi2FreeFMUstate (canGetAndSetFMUstate=false)");
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t* size) {
    (void)state;
    (void)size;
    return unsupported(c, "fmi2SerializedFMUstateSize (canSerializeFMUstate=false)");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    (void)state;
    (void)bytes;
    (void)size;
    return unsupported(c, "fmi2SerializeFMUstate (canSerializeFMUstate=false)");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                          fmi2FMUstate* state) {
    (void)bytes;
    (void)size;
    (void)state;
    return unsupported(c, "fmi2DeSerializeFMUstate (canSerializeFMUstate=false)");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                               const fmi2ValueReference z[], size_t nz,
                                               const fmi2Real dv[], fmi2Real dz[]) {
    (void)u;
    (void)nu;
    (void)z;
    (void)nz;
    (void)dv;
    (void)dz;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                              const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                               const fmi2Integer order[], fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}
