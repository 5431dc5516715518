/*
 * Python start-up of the Python-backed units' FMI front end (telecosim):
 * finding and loading libpython and starting the interpreter of the exporting
 * environment when the host process has no Python. The fmi2* entry points are
 * in export_shim.c; this file only makes the Python C API available before
 * pythonfmu's export library is loaded (python_runtime.h, docs/export.md).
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
 * in UTF-8 mode (PEP 540, whatever the host's locale: an `env -i` host has the C
 * locale, whose ASCII would be the encoding of the unit's text files), and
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
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <link.h>
#include <spawn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "python_runtime.h"

#ifndef TELECOSIM_PYTHON_VERSION
#define TELECOSIM_PYTHON_VERSION "3.11"
#endif
#define PY_SONAME "libpython" TELECOSIM_PYTHON_VERSION ".so.1.0"
#define PY_LINKNAME "libpython" TELECOSIM_PYTHON_VERSION ".so"
#define ENV_FILE "python_env.txt"

/* ---- resources/python_env.txt and small helpers -------------------------- */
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

/* Runs `exe -X utf8 -c "import numpy, yaml"` (posix_spawn: safe with threads); 1 if it succeeds. */
static int spawn_check(const char* exe, char* why, size_t n) {
    int fds[2];
    if (pipe(fds) != 0) return 1;
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_adddup2(&actions, fds[1], 2);
    posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
    posix_spawn_file_actions_addclose(&actions, fds[0]);
    char* argv[] = {(char*)exe, (char*)"-X", (char*)"utf8", (char*)"-c", (char*)"import numpy, yaml", NULL};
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

/* ---- one start-up: what was found so far ---------------------------------- */

/* PyPreConfig and PyStatus of CPython 3.11 on Linux (cpython/initconfig.h; no Python
 * header is included here): the fields in their order, all ints but PyStatus's strings. */
typedef struct {
    int config_init, parse_argv, isolated, use_environment, configure_locale;
    int coerce_c_locale, coerce_c_locale_warn, utf8_mode, dev_mode, allocator;
} PreConfig;

typedef struct {
    int type;                            /* 0 ok, 1 error, 2 exit */
    const char* func;
    const char* err_msg;
    int exitcode;
} PyStatusValue;

/* The Python C API functions used here (resolved from the loaded libpython). */
typedef struct {
    int (*is_initialized)(void);
    const char* (*get_version)(void);
    void* (*decode)(const char*, size_t*);
    void (*set_program_name)(const void*);
    void (*initialize_ex)(int);
    int (*run)(const char*);
    void* (*save_thread)(void);
    void (*preconfig_init)(PreConfig*);
    PyStatusValue (*pre_initialize)(const PreConfig*);
} PyApi;

typedef struct {
    PyEnv file;                  /* resources/python_env.txt */
    const char* env_lib;         /* $TELECOSIM_LIBPYTHON */
    const char* env_exe;         /* $TELECOSIM_PYTHON */
    const char* env_sites;       /* $TELECOSIM_PYTHONPATH */
    void* lib;                   /* never dlclose'd: the interpreter lives until the process ends */
    char where[1400];            /* how lib was found, for the messages */
    int from_file;               /* lib is python_env.txt's libpython */
    char tried[2048];            /* the names that failed to load */
    const char* version;         /* Py_GetVersion() */
    const char* exe;             /* the program name; "" for Python's default */
    PyApi api;
    char* error;                 /* the caller's buffer for the failure message */
    size_t error_size;
} Startup;

static void fail(Startup* st, const char* fmt, ...) __attribute__((format(printf, 2, 3)));

static void fail(Startup* st, const char* fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(st->error, st->error_size, fmt, ap);
    va_end(ap);
}

/* dlsym of a Python C API function into *slot (a function pointer); 0 if libpython lacks it. */
static int resolve(Startup* st, void* slot, const char* name) {
    *(void**)slot = dlsym(st->lib, name);
    if (*(void**)slot) return 1;
    fail(st, "the Python library %s lacks %s", st->where, name);
    return 0;
}

/* ---- finding libpython, in the order of the comment at the top ------------ */
static const char* const LIB_NAMES[] = {PY_SONAME, PY_LINKNAME};
#define N_LIB_NAMES (sizeof LIB_NAMES / sizeof LIB_NAMES[0])

/* 1. $TELECOSIM_LIBPYTHON. Explicit, so its failure is the error: 0 then. */
static int open_from_environment(Startup* st) {
    if (!st->env_lib || !*st->env_lib) return 1;
    st->lib = dlopen(st->env_lib, RTLD_NOW | RTLD_GLOBAL);
    if (!st->lib) {
        fail(st, "this Python-backed FMU needs the Python %s runtime "
             "and the host process has no Python: TELECOSIM_LIBPYTHON=%s cannot be loaded (%s)",
             TELECOSIM_PYTHON_VERSION, st->env_lib, dlerror());
        return 0;
    }
    snprintf(st->where, sizeof st->where, "%s ($TELECOSIM_LIBPYTHON)", st->env_lib);
    return 1;
}

/* 2. The exporting machine's library (python_env.txt), if this machine has that file. */
static void open_from_env_file(Startup* st) {
    if (st->lib || !st->file.libpython[0] || !file_exists(st->file.libpython)) return;
    st->lib = try_dlopen(st->file.libpython, st->tried, sizeof st->tried);
    if (st->lib) {
        snprintf(st->where, sizeof st->where, "%s (resources/" ENV_FILE ")", st->file.libpython);
        st->from_file = 1;
    }
}

/* 3. The sonames, through ld.so's own search ($LD_LIBRARY_PATH, the ld.so cache). */
static void open_by_soname(Startup* st) {
    for (size_t i = 0; !st->lib && i < N_LIB_NAMES; i++) {
        st->lib = try_dlopen(LIB_NAMES[i], st->tried, sizeof st->tried);
        if (st->lib) snprintf(st->where, sizeof st->where, "%s (library search path)", LIB_NAMES[i]);
    }
}

/* 4. The names in <home>/lib of python_env.txt and the usual library directories
 *    (only existing files are tried, so that "tried" lists real candidates). */
static void open_in_directories(Startup* st) {
    char home_lib[1100] = "";
    if (st->file.home[0]) snprintf(home_lib, sizeof home_lib, "%s/lib", st->file.home);
    const char* dirs[] = {home_lib, "/usr/lib/x86_64-linux-gnu", "/usr/lib64", "/usr/lib", "/usr/local/lib"};
    for (size_t d = 0; !st->lib && d < sizeof dirs / sizeof dirs[0]; d++) {
        if (!dirs[d][0]) continue;
        for (size_t i = 0; !st->lib && i < N_LIB_NAMES; i++) {
            char path[1200];
            snprintf(path, sizeof path, "%s/%s", dirs[d], LIB_NAMES[i]);
            if (!file_exists(path)) continue;
            st->lib = try_dlopen(path, st->tried, sizeof st->tried);
            if (st->lib) snprintf(st->where, sizeof st->where, "%s", path);
        }
    }
}

/* Loads libpython with RTLD_GLOBAL (pythonfmu's library resolves the C API from it). */
static int find_libpython(Startup* st) {
    if (!open_from_environment(st)) return 0;
    open_from_env_file(st);
    open_by_soname(st);
    open_in_directories(st);
    if (st->lib) return 1;
    fail(st, "this Python-backed FMU needs the Python %s runtime, and the host process has no Python: "
         "libpython%s was not found (tried: %s). Install Python %s with its shared library "
         "(e.g. Debian/Ubuntu: apt-get install libpython%s) or set TELECOSIM_LIBPYTHON to the "
         "path of libpython%s.so.1.0; the FMU also needs numpy and PyYAML (see documentation/index.html)",
         TELECOSIM_PYTHON_VERSION, TELECOSIM_PYTHON_VERSION, st->tried[0] ? st->tried : "nothing",
         TELECOSIM_PYTHON_VERSION, TELECOSIM_PYTHON_VERSION, TELECOSIM_PYTHON_VERSION);
    return 0;
}

/* pythonfmu's binary is built for one Python minor version: "3.11" matches 3.11.x, not 3.110. */
static int check_version(Startup* st) {
    if (!resolve(st, &st->api.is_initialized, "Py_IsInitialized") ||
        !resolve(st, &st->api.get_version, "Py_GetVersion"))
        return 0;
    st->version = st->api.get_version();
    size_t vlen = strlen(TELECOSIM_PYTHON_VERSION);
    if (strncmp(st->version, TELECOSIM_PYTHON_VERSION, vlen) != 0 ||
        (st->version[vlen] >= '0' && st->version[vlen] <= '9')) {
        fail(st, "the Python library %s is version %.20s, this FMU needs %s", st->where, st->version,
             TELECOSIM_PYTHON_VERSION);
        return 0;
    }
    return 1;
}

/* The program name: $TELECOSIM_PYTHON, else python_env.txt's executable, which only goes
 * with the exporting machine's library (another libpython would get a foreign prefix). */
static void choose_executable(Startup* st) {
    st->exe = "";
    if (st->env_exe && *st->env_exe) st->exe = st->env_exe;
    else if (st->file.executable[0] && file_exists(st->file.executable) &&
             (st->from_file || same_file(st->lib, st->file.libpython)))
        st->exe = st->file.executable;
}

/* ---- starting the interpreter ---------------------------------------------- */

/* Python code adding the site directories of python_env.txt and $TELECOSIM_PYTHONPATH
 * (site.addsitedir, so .pth files count); malloc'ed, NULL when out of memory. */
static char* site_code(const Startup* st) {
    char sites[8192] = "";
    snprintf(sites, sizeof sites, "%s%s%s", st->file.sites,
             (st->file.sites[0] && st->env_sites && *st->env_sites) ? ":" : "",
             st->env_sites ? st->env_sites : "");
    char* literal = py_bytes_literal(sites);
    size_t n = (literal ? strlen(literal) : 0) + 256;
    char* code = malloc(n);
    if (!literal || !code) {
        free(literal);
        free(code);
        return NULL;
    }
    snprintf(code, n, "import os, site\nfor _d in os.fsdecode(%s).split(':'):\n"
             "    if _d and os.path.isdir(_d): site.addsitedir(_d)\ndel _d\n", literal);
    free(literal);
    return code;
}

/* Checked after each start: a wrong PreConfig layout would otherwise go unnoticed. */
#define UTF8_CHECK "import sys\nif not sys.flags.utf8_mode: raise RuntimeError('not in UTF-8 mode')\n"

/* The forked child of trial_start: start, report on stderr (the pipe), leave. */
static void run_trial_child(const PyApi* api, int fds[2], void* wide, const char* code) {
    close(fds[0]);
    dup2(fds[1], 2);
    int null = open("/dev/null", O_WRONLY);
    if (null >= 0) dup2(null, 1);
    if (wide) api->set_program_name(wide);
    api->initialize_ex(0);
    api->run(code);
    _exit(api->is_initialized() && api->run(UTF8_CHECK) == 0 && api->run("import numpy, yaml") == 0 ? 0 : 3);
}

/* Python aborts the process when it cannot start (e.g. no standard library found):
 * try it first in a child process, with the packages every unit needs. 1 if it starts
 * (or cannot be tried), else 0 with the reason in why. */
static int trial_start(const Startup* st, void* wide, const char* code, char* why, size_t n) {
    if (single_threaded()) {
        int fds[2];
        pid_t pid = -1;
        if (pipe(fds) == 0 && (pid = fork()) < 0) {
            close(fds[0]);
            close(fds[1]);
        }
        if (pid == 0) run_trial_child(&st->api, fds, wide, code);
        return pid > 0 ? collect_child(pid, fds, why, n) : 1;
    }
    if (*st->exe) return spawn_check(st->exe, why, n);   /* threads: fork is unsafe; ask the interpreter */
    return 1;
}

/* UTF-8 mode (PEP 540) whatever the host's locale: a C host started by a service manager
 * or `env -i` has the C locale, whose ASCII would otherwise be the encoding of every file
 * the unit opens in text mode and of the paths. Before Py_DecodeLocale, so that the
 * program name is decoded as the file system encoding will be. The rest is what
 * Py_InitializeEx's own pre-initialization does (environment read, LC_CTYPE from the
 * environment), except that the C locale is not coerced: that would set LC_CTYPE in the
 * host's environment. */
static int pre_initialize_utf8(Startup* st) {
    if (!resolve(st, &st->api.preconfig_init, "PyPreConfig_InitPythonConfig") ||
        !resolve(st, &st->api.pre_initialize, "Py_PreInitialize"))
        return 0;
    PreConfig pre;
    st->api.preconfig_init(&pre);
    pre.parse_argv = 0;
    pre.coerce_c_locale = 0;
    pre.coerce_c_locale_warn = 0;
    pre.utf8_mode = 1;
    PyStatusValue status = st->api.pre_initialize(&pre);
    if (status.type != 0) {
        fail(st, "the Python runtime %s cannot be pre-initialized in UTF-8 mode: %s%s%s", st->where,
             status.func ? status.func : "", status.func ? ": " : "",
             status.err_msg ? status.err_msg : "(no message)");
        return 0;
    }
    return 1;
}

/* Initializes the interpreter in this process once the trial passed, adds the site
 * directories and releases the GIL (pythonfmu takes it with PyGILState_Ensure). */
static int start_interpreter(Startup* st) {
    if (!pre_initialize_utf8(st) ||
        !resolve(st, &st->api.decode, "Py_DecodeLocale") ||
        !resolve(st, &st->api.set_program_name, "Py_SetProgramName") ||
        !resolve(st, &st->api.initialize_ex, "Py_InitializeEx") ||
        !resolve(st, &st->api.run, "PyRun_SimpleString") ||
        !resolve(st, &st->api.save_thread, "PyEval_SaveThread"))
        return 0;
    char* code = site_code(st);
    if (!code) {
        fail(st, "out of memory");
        return 0;
    }
    void* wide = *st->exe ? st->api.decode(st->exe, NULL) : NULL;   /* kept: Python keeps the pointer */
    char why[1536];
    if (!trial_start(st, wide, code, why, sizeof why)) {
        free(code);
        fail(st, "the Python runtime %s (program name %s) cannot "
             "run this unit: %s. Set TELECOSIM_PYTHON to the python of an environment with the "
             "unit's packages (see documentation/index.html)", st->where, *st->exe ? st->exe : "(default)", why);
        return 0;
    }
    if (wide) st->api.set_program_name(wide);
    st->api.initialize_ex(0);                 /* 0: no signal handlers in the host */
    if (!st->api.is_initialized()) {
        free(code);
        fail(st, "the Python interpreter of %s failed to initialize", st->where);
        return 0;
    }
    st->api.run(code);
    free(code);
    if (st->api.run(UTF8_CHECK) != 0) {
        fail(st, "the Python interpreter of %s did not start in UTF-8 mode", st->where);
        return 0;
    }
    st->api.save_thread();
    return 1;
}

int load_python_runtime(const char* resources, char* error, size_t error_size, char* note,
                        size_t note_size) {
    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized")) {
        snprintf(note, note_size, "running in the host process's Python");
        return 1;
    }
    Startup st;
    memset(&st, 0, sizeof st);
    st.error = error;
    st.error_size = error_size;
    read_env_file(resources, &st.file);
    st.env_lib = getenv("TELECOSIM_LIBPYTHON");
    st.env_exe = getenv("TELECOSIM_PYTHON");
    st.env_sites = getenv("TELECOSIM_PYTHONPATH");
    if (!find_libpython(&st) || !check_version(&st)) return 0;
    choose_executable(&st);
    int started = !st.api.is_initialized();    /* else another loader's interpreter, as it is */
    if (started && !start_interpreter(&st)) return 0;
    snprintf(note, note_size, "no Python in the host process: loaded %s (Python %.*s%s), "
             "program name %s", st.where, (int)strcspn(st.version, " "), st.version,
             started ? ", UTF-8 mode" : ", already running", *st.exe ? st.exe : "(default)");
    return 1;
}

/* ---- the Python C API of the front end's fast path ------------------------ */
#define API(slot, name)                                                          \
    do {                                                                         \
        *(void**)(&api->slot) = dlsym(RTLD_DEFAULT, name);                       \
        if (!api->slot) {                                                        \
            snprintf(why, why_size, "the Python C API lacks %s", name);          \
            return 0;                                                            \
        }                                                                        \
    } while (0)

int python_api_resolve(PythonApi* api, char* why, size_t why_size) {
    API(gil_ensure, "PyGILState_Ensure");
    API(gil_release, "PyGILState_Release");
    API(memoryview, "PyMemoryView_FromBuffer");
    API(call_method, "PyObject_CallMethodObjArgs");
    API(intern, "PyUnicode_InternFromString");
    API(is_true, "PyObject_IsTrue");
    API(inc_ref, "Py_IncRef");
    API(dec_ref, "Py_DecRef");
    API(from_double, "PyFloat_FromDouble");
    API(from_ulong, "PyLong_FromUnsignedLong");
    API(as_long, "PyLong_AsLong");
    API(thread_ident, "PyThread_get_thread_ident");
    API(sys_get, "PySys_GetObject");
    API(sys_set, "PySys_SetObject");
    API(dict_new, "PyDict_New");
    API(dict_set, "PyDict_SetItem");
    API(dict_get, "PyDict_GetItem");
    API(dict_del, "PyDict_DelItem");
    API(list_size, "PyList_Size");
    API(list_item, "PyList_GetItem");
    API(list_set_slice, "PyList_SetSlice");
    API(get_attr, "PyObject_GetAttr");
    API(repr, "PyObject_Repr");
    API(utf8, "PyUnicode_AsUTF8");
    API(err_fetch, "PyErr_Fetch");
    API(err_clear, "PyErr_Clear");
    API(none, "_Py_NoneStruct");
    API(true_, "_Py_TrueStruct");
    API(false_, "_Py_FalseStruct");
    return 1;
}
