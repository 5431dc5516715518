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
 *    (fmus/pyunit.py) therefore never lets an exception escape; it logs the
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
 *    load_python_runtime below; docs/export.md.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <link.h>
#include <pthread.h>
#include <spawn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#ifndef TELECOSIM_GUID
#error "compile with -DTELECOSIM_GUID=\"{...}\""
#endif
#ifndef TELECOSIM_MODEL
#error "compile with -DTELECOSIM_MODEL=\"<modelIdentifier>\""
#endif
#define INNER_LIBRARY "pythonfmu-export.so"

#define EXPORT __attribute__((visibility("default")))

/* ---- FMI 2.0 types (fmi2TypesPlatform.h / fmi2FunctionTypes.h) ---------- */
typedef void* fmi2Component;
typedef void* fmi2ComponentEnvironment;
typedef void* fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char* fmi2String;
typedef char fmi2Byte;
#define fmi2True 1
#define fmi2False 0

typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef void* (*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void*);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);

typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocateMemory;
    fmi2CallbackFreeMemory freeMemory;
    fmi2StepFinished stepFinished;
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

/* ---- the inner (pythonfmu) library --------------------------------------- */
typedef struct {
    fmi2Component (*Instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                 const fmi2CallbackFunctions*, fmi2Boolean, fmi2Boolean);
    void (*FreeInstance)(fmi2Component);
    fmi2Status (*SetupExperiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
    fmi2Status (*EnterInitializationMode)(fmi2Component);
    fmi2Status (*ExitInitializationMode)(fmi2Component);
    fmi2Status (*Terminate)(fmi2Component);
    fmi2Status (*Reset)(fmi2Component);
    fmi2Status (*GetReal)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]);
    fmi2Status (*GetInteger)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Integer[]);
    fmi2Status (*GetBoolean)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Boolean[]);
    fmi2Status (*GetString)(fmi2Component, const fmi2ValueReference[], size_t, fmi2String[]);
    fmi2Status (*SetReal)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Real[]);
    fmi2Status (*SetInteger)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Integer[]);
    fmi2Status (*SetBoolean)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Boolean[]);
    fmi2Status (*SetString)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2String[]);
    fmi2Status (*DoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
    fmi2Status (*GetRealStatus)(fmi2Component, const fmi2StatusKind, fmi2Real*);
} Inner;

static Inner inner;
static char inner_error[3072];
static char inner_note[1536];            /* how the Python runtime was found (debug log) */
static pthread_mutex_t inner_lock = PTHREAD_MUTEX_INITIALIZER;
static int inner_tried = 0;              /* load_inner ran (once per process, under inner_lock) */
static int inner_ok = 0;

#define LOAD(handle, name)                                                        \
    do {                                                                          \
        *(void**)(&inner.name) = dlsym(handle, "fmi2" #name);                     \
        if (!inner.name) {                                                        \
            snprintf(inner_error, sizeof inner_error, "%s lacks fmi2%s",          \
                     INNER_LIBRARY, #name);                                       \
            return;                                                               \
        }                                                                         \
    } while (0)

/* ---- the Python runtime, for hosts that have none --------------------------
 *
 * A Python master (fmpy, ...) already has the Python C API in its global
 * symbol scope: nothing is done then (the unit runs in the host's
 * interpreter, as before). Otherwise libpython is loaded with RTLD_GLOBAL,
 * trying in order:
 *   1. $TELECOSIM_LIBPYTHON (a path; if it is set and fails, that is the error: no fallback);
 *   2. "libpython=" of resources/python_env.txt (written by `telecosim export`:
 *      the exporting machine's library, used if it exists here);
 *   3. the sonames libpython3.11.so.1.0 and libpython3.11.so (ld.so's search:
 *      $LD_LIBRARY_PATH, the ld.so cache, /lib, /usr/lib);
 *   4. those names in "<home>/lib" of python_env.txt and in /usr/lib/x86_64-linux-gnu,
 *      /usr/lib64, /usr/lib, /usr/local/lib.
 * The interpreter is then initialized here (so pythonfmu, finding it
 * initialized, neither initializes nor finalizes it; it is never finalized),
 * with the program name set to the Python executable of the environment:
 * $TELECOSIM_PYTHON, else "executable=" of python_env.txt (e.g. a venv's
 * bin/python: Python then finds the venv's pyvenv.cfg and site-packages exactly
 * as when that interpreter runs). Extra site directories (.pth files honoured)
 * come from "site=" lines and $TELECOSIM_PYTHONPATH (':'-separated). PYTHONHOME
 * and PYTHONPATH of the process keep their usual meaning. Python aborts a
 * process it cannot start in (e.g. no standard library found), so the start,
 * with `import numpy, yaml`, is first tried in a forked child (or, when the host
 * already has threads, by running the configured executable with posix_spawn).
 * Any failure is reported by fmi2Instantiate through the FMI logger (and it
 * returns NULL).
 */
#ifndef TELECOSIM_PYTHON_VERSION
#define TELECOSIM_PYTHON_VERSION "3.11"
#endif
#define PY_SONAME "libpython" TELECOSIM_PYTHON_VERSION ".so.1.0"
#define PY_LINKNAME "libpython" TELECOSIM_PYTHON_VERSION ".so"
#define ENV_FILE "python_env.txt"

typedef struct {
    char libpython[1024];
    char executable[1024];
    char home[1024];
    char sites[4096];                    /* ':'-separated */
} PyEnv;

static void chomp(char* line) {
    size_t n = strlen(line);
    while (n && (line[n - 1] == '\n' || line[n - 1] == '\r' || line[n - 1] == ' ')) line[--n] = '\0';
}

static void append_site(PyEnv* env, const char* dir) {
    size_t used = strlen(env->sites);
    if (!*dir || used + strlen(dir) + 2 > sizeof env->sites) return;
    if (used) env->sites[used++] = ':';
    strcpy(env->sites + used, dir);
}

/* python_env.txt: "key=value" lines; '#' starts a comment line. */
static void read_env_file(const char* resources, PyEnv* env) {
    char path[4096];
    if (!resources) return;
    snprintf(path, sizeof path, "%s/%s", resources, ENV_FILE);
    FILE* f = fopen(path, "r");
    if (!f) return;
    char line[4200];
    while (fgets(line, sizeof line, f)) {
        chomp(line);
        if (line[0] == '#' || !line[0]) continue;
        char* eq = strchr(line, '=');
        if (!eq) continue;
        *eq = '\0';
        const char* value = eq + 1;
        if (!strcmp(line, "libpython")) snprintf(env->libpython, sizeof env->libpython, "%s", value);
        else if (!strcmp(line, "executable")) snprintf(env->executable, sizeof env->executable, "%s", value);
        else if (!strcmp(line, "home")) snprintf(env->home, sizeof env->home, "%s", value);
        else if (!strcmp(line, "site")) append_site(env, value);
    }
    fclose(f);
}

static int file_exists(const char* path) {
    FILE* f = fopen(path, "rb");
    if (!f) return 0;
    fclose(f);
    return 1;
}

static void* try_dlopen(const char* name, char* tried, size_t n) {
    void* h = dlopen(name, RTLD_NOW | RTLD_GLOBAL);
    if (!h) {
        size_t used = strlen(tried);
        snprintf(tried + used, n - used, "%s%s", used ? ", " : "", name);
    }
    return h;
}

/* Is the loaded library `lib` the file `path`? (dlinfo: the path it was loaded from) */
static int same_file(void* lib, const char* path) {
    struct link_map* map = NULL;
    char a[PATH_MAX], b[PATH_MAX];
    if (!path[0] || dlinfo(lib, RTLD_DI_LINKMAP, &map) != 0 || !map || !map->l_name) return 0;
    if (!realpath(map->l_name, a) || !realpath(path, b)) return 0;
    return strcmp(a, b) == 0;
}

/* Python source literal of a byte string: b'\xNN...' (any path is safe in it). */
static char* py_bytes_literal(const char* text) {
    size_t n = strlen(text);
    char* out = malloc(4 * n + 4);
    if (!out) return NULL;
    char* q = out;
    *q++ = 'b';
    *q++ = '\'';
    for (const unsigned char* p = (const unsigned char*)text; *p; p++) q += sprintf(q, "\\x%02x", *p);
    *q++ = '\'';
    *q = '\0';
    return out;
}

/* ---- checking that the interpreter starts, without risking the host ---- */
static int single_threaded(void) {
    FILE* f = fopen("/proc/self/status", "r");
    char line[256];
    int threads = 0;
    if (!f) return 0;
    while (fgets(line, sizeof line, f))
        if (sscanf(line, "Threads: %d", &threads) == 1) break;
    fclose(f);
    return threads == 1;
}

/* Reads the child's stderr (its last line into why), waits for it; 1 if it exited with 0. */
static int collect_child(pid_t pid, int fds[2], char* why, size_t n) {
    char out[1536];
    size_t used = 0;
    ssize_t got;
    close(fds[1]);
    while ((got = read(fds[0], out + used, sizeof out - 1 - used)) > 0) {
        used += (size_t)got;
        if (used == sizeof out - 1) {                 /* keep the end: the error is the last line */
            memmove(out, out + sizeof out / 2, used - sizeof out / 2);
            used -= sizeof out / 2;
        }
    }
    out[used] = '\0';
    close(fds[0]);
    int status = 0;
    while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {}
    if (WIFEXITED(status) && WEXITSTATUS(status) == 0) return 1;
    chomp(out);
    const char* line = strstr(out, "Fatal Python error");      /* Python's own abort: its reason */
    if (!line) line = (line = strrchr(out, '\n')) ? line + 1 : out; /* else the last line (an exception) */
    size_t len = strcspn(line, "\n");
    if (!used) snprintf(why, n, "it failed to start (%s)", WIFSIGNALED(status) ? "killed by a signal" : "no message");
    else snprintf(why, n, "%.*s", (int)len, line);
    return 0;
}

extern char** environ;

/* Runs `exe -c "import numpy, yaml"` (posix_spawn: safe with threads); 1 if it succeeds. */
static int spawn_check(const char* exe, char* why, size_t n) {
    int fds[2];
    if (pipe(fds) != 0) return 1;
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_adddup2(&actions, fds[1], 2);
    posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
    posix_spawn_file_actions_addclose(&actions, fds[0]);
    char* argv[] = {(char*)exe, (char*)"-c", (char*)"import numpy, yaml", NULL};
    pid_t pid;
    int rc = posix_spawn(&pid, exe, &actions, NULL, argv, environ);
    posix_spawn_file_actions_destroy(&actions);
    if (rc != 0) {
        close(fds[0]);
        close(fds[1]);
        snprintf(why, n, "%s cannot be run (%s)", exe, strerror(rc));
        return 0;
    }
    return collect_child(pid, fds, why, n);
}

typedef int (*py_int_void)(void);
typedef void (*py_void_int)(int);
typedef const char* (*py_str_void)(void);
typedef void* (*py_decode)(const char*, size_t*);
typedef void (*py_set_wstr)(const void*);
typedef int (*py_run)(const char*);
typedef void* (*py_save)(void);

#define PYSYM(var, type, name)                                                     \
    type var;                                                                      \
    *(void**)(&var) = dlsym(lib, name);                                            \
    if (!var) {                                                                    \
        snprintf(inner_error, sizeof inner_error, "the Python library %s lacks %s", \
                 where, name);                                                     \
        return 0;                                                                  \
    }

/* Returns 1 when the Python C API is available (and initialized if we loaded it). */
static int load_python_runtime(const char* resources) {
    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized")) {
        snprintf(inner_note, sizeof inner_note, "running in the host process's Python");
        return 1;
    }
    PyEnv file = {{0}, {0}, {0}, {0}};
    read_env_file(resources, &file);
    const char* env_lib = getenv("TELECOSIM_LIBPYTHON");
    const char* env_exe = getenv("TELECOSIM_PYTHON");
    const char* env_sites = getenv("TELECOSIM_PYTHONPATH");

    char tried[2048] = "";
    void* lib = NULL;
    char where[1400] = "";
    int from_file = 0;
    if (env_lib && *env_lib) {              /* explicit: no fallback if it fails */
        lib = dlopen(env_lib, RTLD_NOW | RTLD_GLOBAL);
        if (!lib) {
            snprintf(inner_error, sizeof inner_error, "this Python-backed FMU needs the Python %s runtime "
                     "and the host process has no Python: TELECOSIM_LIBPYTHON=%s cannot be loaded (%s)",
                     TELECOSIM_PYTHON_VERSION, env_lib, dlerror());
            return 0;
        }
        snprintf(where, sizeof where, "%s ($TELECOSIM_LIBPYTHON)", env_lib);
    }
    if (!lib && file.libpython[0] && file_exists(file.libpython)) {
        lib = try_dlopen(file.libpython, tried, sizeof tried);
        if (lib) {
            snprintf(where, sizeof where, "%s (resources/" ENV_FILE ")", file.libpython);
            from_file = 1;
        }
    }
    const char* names[] = {PY_SONAME, PY_LINKNAME};
    for (size_t i = 0; !lib && i < sizeof names / sizeof names[0]; i++) {
        lib = try_dlopen(names[i], tried, sizeof tried);
        if (lib) snprintf(where, sizeof where, "%s (library search path)", names[i]);
    }
    char home_lib[1100] = "";
    if (file.home[0]) snprintf(home_lib, sizeof home_lib, "%s/lib", file.home);
    const char* dirs[] = {home_lib, "/usr/lib/x86_64-linux-gnu", "/usr/lib64", "/usr/lib", "/usr/local/lib"};
    for (size_t d = 0; !lib && d < sizeof dirs / sizeof dirs[0]; d++) {
        if (!dirs[d][0]) continue;
        for (size_t i = 0; !lib && i < sizeof names / sizeof names[0]; i++) {
            char path[1200];
            snprintf(path, sizeof path, "%s/%s", dirs[d], names[i]);
            if (!file_exists(path)) continue;
            lib = try_dlopen(path, tried, sizeof tried);
            if (lib) snprintf(where, sizeof where, "%s", path);
        }
    }
    if (!lib) {
        snprintf(inner_error, sizeof inner_error,
                 "this Python-backed FMU needs the Python %s runtime, and the host process has no Python: "
                 "libpython%s was not found (tried: %s). Install Python %s with its shared library "
                 "(e.g. Debian/Ubuntu: apt-get install libpython%s) or set TELECOSIM_LIBPYTHON to the "
                 "path of libpython%s.so.1.0; the FMU also needs numpy and PyYAML (see documentation/index.html)",
                 TELECOSIM_PYTHON_VERSION, TELECOSIM_PYTHON_VERSION, tried[0] ? tried : "nothing",
                 TELECOSIM_PYTHON_VERSION, TELECOSIM_PYTHON_VERSION, TELECOSIM_PYTHON_VERSION);
        return 0;
    }
    /* Never dlclose'd: the interpreter lives until the process ends. */
    PYSYM(is_initialized, py_int_void, "Py_IsInitialized");
    PYSYM(get_version, py_str_void, "Py_GetVersion");
    const char* version = get_version();
    size_t vlen = strlen(TELECOSIM_PYTHON_VERSION);
    if (strncmp(version, TELECOSIM_PYTHON_VERSION, vlen) != 0 || (version[vlen] >= '0' && version[vlen] <= '9')) {
        snprintf(inner_error, sizeof inner_error, "the Python library %s is version %.20s, this FMU needs %s",
                 where, version, TELECOSIM_PYTHON_VERSION);
        return 0;
    }
    /* the exporting machine's executable only goes with the exporting machine's library */
    const char* exe = "";
    if (env_exe && *env_exe) exe = env_exe;
    else if (file.executable[0] && file_exists(file.executable) && (from_file || same_file(lib, file.libpython)))
        exe = file.executable;
    if (!is_initialized()) {
        PYSYM(decode, py_decode, "Py_DecodeLocale");
        PYSYM(set_program_name, py_set_wstr, "Py_SetProgramName");
        PYSYM(initialize_ex, py_void_int, "Py_InitializeEx");
        PYSYM(run, py_run, "PyRun_SimpleString");
        PYSYM(save_thread, py_save, "PyEval_SaveThread");
        char sites[8192] = "";
        snprintf(sites, sizeof sites, "%s%s%s", file.sites,
                 (file.sites[0] && env_sites && *env_sites) ? ":" : "", env_sites ? env_sites : "");
        char* literal = py_bytes_literal(sites);
        size_t n = (literal ? strlen(literal) : 0) + 256;
        char* code = malloc(n);
        if (!literal || !code) {
            free(literal);
            free(code);
            snprintf(inner_error, sizeof inner_error, "out of memory");
            return 0;
        }
        snprintf(code, n, "import os, site\nfor _d in os.fsdecode(%s).split(':'):\n"
                 "    if _d and os.path.isdir(_d): site.addsitedir(_d)\ndel _d\n", literal);
        free(literal);
        void* wide = *exe ? decode(exe, NULL) : NULL;   /* kept: Python keeps the pointer */
        /* Python aborts the process when it cannot start (e.g. no standard library found):
         * try it first in a child process, with the packages every unit needs. */
        char why[1536];
        int verdict = 1;
        if (single_threaded()) {
            int fds[2];
            pid_t pid = -1;
            if (pipe(fds) == 0 && (pid = fork()) < 0) {
                close(fds[0]);
                close(fds[1]);
            }
            if (pid == 0) {                           /* the child: start, report, leave */
                close(fds[0]);
                dup2(fds[1], 2);
                int null = open("/dev/null", O_WRONLY);
                if (null >= 0) dup2(null, 1);
                if (wide) set_program_name(wide);
                initialize_ex(0);
                run(code);
                _exit(is_initialized() && run("import numpy, yaml") == 0 ? 0 : 3);
            }
            if (pid > 0) verdict = collect_child(pid, fds, why, sizeof why);
        } else if (*exe) {                            /* threads: fork is unsafe; ask the interpreter */
            verdict = spawn_check(exe, why, sizeof why);
        }
        if (!verdict) {
            free(code);
            snprintf(inner_error, sizeof inner_error, "the Python runtime %s (program name %s) cannot "
                     "run this unit: %s. Set TELECOSIM_PYTHON to the python of an environment with the "
                     "unit's packages (see documentation/index.html)", where, *exe ? exe : "(default)", why);
            return 0;
        }
        if (wide) set_program_name(wide);
        initialize_ex(0);                     /* 0: no signal handlers in the host */
        if (!is_initialized()) {
            free(code);
            snprintf(inner_error, sizeof inner_error, "the Python interpreter of %s failed to initialize", where);
            return 0;
        }
        run(code);
        free(code);
        save_thread();                        /* pythonfmu takes the GIL with PyGILState_Ensure */
    }
    snprintf(inner_note, sizeof inner_note, "no Python in the host process: loaded %s (Python %.12s), "
             "program name %s", where, version, *exe ? exe : "(default)");
    return 1;
}

static void (*inner_finalize)(void);

static void release_inner_state(void) {
    if (inner_finalize) inner_finalize();
    inner_finalize = NULL;
}

static void load_inner(const char* resources) {
    if (!load_python_runtime(resources)) return;
    Dl_info info;
    if (!dladdr((void*)&load_inner, &info) || !info.dli_fname) {
        snprintf(inner_error, sizeof inner_error, "cannot locate the FMU binary (dladdr failed)");
        return;
    }
    char path[4096];
    const char* slash = strrchr(info.dli_fname, '/');
    size_t dir = slash ? (size_t)(slash - info.dli_fname) : 0;
    if (dir + 1 + sizeof INNER_LIBRARY > sizeof path) {
        snprintf(inner_error, sizeof inner_error, "path of the FMU binary too long");
        return;
    }
    if (dir) memcpy(path, info.dli_fname, dir);
    else path[dir++] = '.';
    snprintf(path + dir, sizeof path - dir, "/%s", INNER_LIBRARY);
    /* Never dlclose'd: pythonfmu's library owns interpreter state. */
    void* handle = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!handle) {
        snprintf(inner_error, sizeof inner_error, "cannot load %s: %s", path, dlerror());
        return;
    }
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
    /* pythonfmu keeps its interpreter guard in a global shared_ptr that is released twice
     * when the process exits with the library still loaded (first by its static destructor,
     * then by its __attribute__((destructor)), on the freed control block: a double free
     * that aborts a C host at exit). Releasing it ourselves from an atexit handler, which
     * runs before both (registered later), leaves them nothing to do. */
    *(void**)(&inner_finalize) = dlsym(handle, "finalizePythonInterpreter");
    if (inner_finalize) atexit(release_inner_state);
    inner_ok = 1;
}

/* ---- one instance --------------------------------------------------------- */
typedef struct {
    fmi2Component inner;
    fmi2CallbackFunctions host;      /* the master's callbacks */
    fmi2CallbackFunctions to_inner;  /* ours, handed to pythonfmu */
    char* name;
    int logging_on;                  /* the master's wish */
    int dead;                        /* pythonfmu reported fmi2Fatal */
    fmi2Status worst;                /* worst status logged during the current call */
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

static void inner_logger(fmi2ComponentEnvironment env, fmi2String instanceName, fmi2Status status,
                         fmi2String category, fmi2String message, ...) {
    (void)instanceName;
    Shim* s = (Shim*)env;
    if (!s) return;
    if (status > s->worst && status <= fmi2Fatal) s->worst = status;
    emit(s, status, category, message);
}

static void logf_(Shim* s, fmi2Status status, const char* fmt, ...) {
    char buf[4096];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    emit(s, status, NULL, buf);
}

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

/* ---- FMI 2.0 API ---------------------------------------------------------- */
EXPORT const char* fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char* fmi2GetVersion(void) { return "2.0"; }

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

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation,
                                     const fmi2CallbackFunctions* functions, fmi2Boolean visible,
                                     fmi2Boolean loggingOn) {
    Shim* s = calloc(1, sizeof *s);
    if (!s) return NULL;
    if (functions) s->host = *functions;
    s->name = strdup(instanceName ? instanceName : TELECOSIM_MODEL);
    s->logging_on = loggingOn;
    s->to_inner.logger = inner_logger;
    s->to_inner.allocateMemory = calloc;
    s->to_inner.freeMemory = free;
    s->to_inner.stepFinished = NULL;
    s->to_inner.componentEnvironment = s;

    const char* why = NULL;
    char* resources = NULL;
    if (fmuType != fmi2CoSimulation) why = "only Co-Simulation is supported";
    else if (!fmuGUID || strcmp(fmuGUID, TELECOSIM_GUID) != 0) why = "GUID mismatch";
    else if (!fmuResourceLocation || !(resources = uri_to_path(fmuResourceLocation)))
        why = "the resource location is not a local file URI";
    if (why) {
        logf_(s, fmi2Error, "fmi2Instantiate(%s): %s (GUID given %s, expected %s; resources %s)",
              TELECOSIM_MODEL, why, fmuGUID ? fmuGUID : "(null)", TELECOSIM_GUID,
              fmuResourceLocation ? fmuResourceLocation : "(null)");
        free(resources);
        free(s->name);
        free(s);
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
        free(s->name);
        free(s);
        return NULL;
    }
    if (inner_note[0]) logf_(s, fmi2OK, "%s", inner_note);
    s->inner = inner.Instantiate(s->name, fmuType, fmuGUID, resources, &s->to_inner, visible, fmi2True);
    free(resources);
    if (!s->inner) {
        logf_(s, fmi2Error, "fmi2Instantiate(%s): the Python unit could not be instantiated",
              TELECOSIM_MODEL);
        free(s->name);
        free(s);
        return NULL;
    }
    return s;
}

EXPORT void fmi2FreeInstance(fmi2Component c) {
    Shim* s = (Shim*)c;
    if (!s) return;
    if (!s->dead) inner.FreeInstance(s->inner);
    free(s->name);
    free(s);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                                      const fmi2String categories[]) {
    (void)nCategories;
    (void)categories; /* no LogCategories are declared: categories are not filtered */
    Shim* s = (Shim*)c;
    if (!s) return fmi2Error;
    s->logging_on = loggingOn;
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                      fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    SHIM(c, "fmi2SetupExperiment");
    return finish(s, inner.SetupExperiment(s->inner, toleranceDefined, tolerance, startTime,
                                           stopTimeDefined, stopTime));
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    SHIM(c, "fmi2EnterInitializationMode");
    return finish(s, inner.EnterInitializationMode(s->inner));
}

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    SHIM(c, "fmi2ExitInitializationMode");
    return finish(s, inner.ExitInitializationMode(s->inner));
}

EXPORT fmi2Status fmi2Terminate(fmi2Component c) {
    SHIM(c, "fmi2Terminate");
    return finish(s, inner.Terminate(s->inner));
}

EXPORT fmi2Status fmi2Reset(fmi2Component c) {
    SHIM(c, "fmi2Reset");
    return finish(s, inner.Reset(s->inner));
}

#define GETSET(Name, T)                                                              \
    EXPORT fmi2Status fmi2Get##Name(fmi2Component c, const fmi2ValueReference vr[],  \
                                    size_t nvr, T value[]) {                         \
        SHIM(c, "fmi2Get" #Name);                                                    \
        if (nvr == 0) return fmi2OK;                                                 \
        return finish(s, inner.Get##Name(s->inner, vr, nvr, value));                 \
    }                                                                                \
    EXPORT fmi2Status fmi2Set##Name(fmi2Component c, const fmi2ValueReference vr[],  \
                                    size_t nvr, const T value[]) {                   \
        SHIM(c, "fmi2Set" #Name);                                                    \
        if (nvr == 0) return fmi2OK;                                                 \
        return finish(s, inner.Set##Name(s->inner, vr, nvr, value));                 \
    }

GETSET(Real, fmi2Real)
GETSET(Integer, fmi2Integer)
GETSET(Boolean, fmi2Boolean)
GETSET(String, fmi2String)

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                             fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    SHIM(c, "fmi2DoStep");
    return finish(s, inner.DoStep(s->inner, currentCommunicationPoint, communicationStepSize,
                                  noSetFMUStatePriorToCurrentPoint));
}

static fmi2Status unsupported(fmi2Component c, const char* fn) {
    Shim* s = (Shim*)c;
    if (s) logf_(s, fmi2Error, "%s is not supported by %s", fn, TELECOSIM_MODEL);
    return fmi2Error;
}

EXPORT fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }

EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status* value) {
    Shim* s = (Shim*)c;
    if (s && value && k == fmi2DoStepStatus) { /* doStep is synchronous */
        *value = fmi2OK;
        return fmi2OK;
    }
    return unsupported(c, "fmi2GetStatus for this status kind");
}

EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real* value) {
    SHIM(c, "fmi2GetRealStatus");
    return finish(s, inner.GetRealStatus(s->inner, k, value));
}

EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer* value) {
    (void)k;
    (void)value;
    return unsupported(c, "fmi2GetIntegerStatus");
}

EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean* value) {
    Shim* s = (Shim*)c;
    if (s && value && k == fmi2Terminated) { /* the units never request termination */
        *value = fmi2False;
        return fmi2OK;
    }
    return unsupported(c, "fmi2GetBooleanStatus for this status kind");
}

EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String* value) {
    (void)k;
    (void)value;
    return unsupported(c, "fmi2GetStringStatus");
}

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* state) {
    (void)state;
    return unsupported(c, "fmi2GetFMUstate (canGetAndSetFMUstate=false)");
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    (void)state;
    return unsupported(c, "fmi2SetFMUstate (canGetAndSetFMUstate=false)");
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* state) {
    (void)state;
    return unsupported(c, "fmi2FreeFMUstate (canGetAndSetFMUstate=false)");
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t* size) {
    (void)state;
    (void)size;
    return unsupported(c, "fmi2SerializedFMUstateSize (canSerializeFMUstate=false)");
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    (void)state;
    (void)bytes;
    (void)size;
    return unsupported(c, "fmi2SerializeFMUstate (canSerializeFMUstate=false)");
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                          fmi2FMUstate* state) {
    (void)bytes;
    (void)size;
    (void)state;
    return unsupported(c, "fmi2DeSerializeFMUstate (canSerializeFMUstate=false)");
}

EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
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

EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                              const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}

EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                               const fmi2Integer order[], fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}
