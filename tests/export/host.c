/*
 * A minimal FMI 2.0 (and, with --fmi3, FMI 3.0) Co-Simulation master in C99, for the export tests.
 *
 * It links nothing but libc and libdl (in particular not libpython): it dlopens
 * the FMU's binary, resolves the fmi2 functions and drives one instance
 * through the whole life cycle (instantiate with a logger, setup, initialization
 * with the given start values, N fixed steps, reading outputs, terminate, free).
 *
 *   host UNZIPDIR MODEL_IDENTIFIER GUID STEP N [options] [SPEC...]
 *
 *   SPEC  R:vr=value | I:vr=value | B:vr=0|1   set in initialization mode
 *         R:vr | I:vr | B:vr                    an output, read after every step
 *         (FMI 3.0: R or F is Float64, I Int32, B Boolean)
 *   --every K          print the outputs every K steps (default: only after the last)
 *   --logging          instantiate with loggingOn = true
 *   --no-python        fail (exit 3) if the process already has the Python C API
 *   --fmi3             the FMU is FMI 3.0 (GUID is then its instantiationToken)
 *   --expect-no-instance  succeed only if fmi2Instantiate returns NULL having
 *                      logged an error (exit 0), else exit 4
 *
 * Output on stdout: "t=<time> <spec>=<value> ..." lines; log messages on stderr as
 * "LOG <status> <category>: <message>". Exit status 0 on success, 1 on any FMI
 * error (a call returning fmi2Error or fmi2Fatal, or an error logged), 2 on bad
 * arguments or a missing function.
 */
#define _XOPEN_SOURCE 700
#include <dlfcn.h>
#include <limits.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

#define MAX_SPECS 256

typedef struct {
    char type;              /* 'R', 'I', 'B' */
    fmi2ValueReference vr;
    int is_set;
    double value;
    char text[64];
} Spec;

static int errors_logged = 0;

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    char buf[8192];
    va_list ap;
    (void)env;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message ? message : "", ap);
    va_end(ap);
    if (status >= fmi2Error)
        errors_logged++;
    fprintf(stderr, "LOG %d [%s] %s: %s\n", (int)status, instance ? instance : "?",
            category ? category : "", buf);
}

static void logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    logger(env, "host", (fmi2Status)status, category, "%s", message ? message : "");
}

static void *sym(void *lib, const char *name)
{
    void *p = dlsym(lib, name);
    if (!p) {
        fprintf(stderr, "host: the FMU lacks %s\n", name);
        exit(2);
    }
    return p;
}

static int check(fmi2Status st, const char *what)
{
    if (st > fmi2Warning) {
        fprintf(stderr, "host: %s returned status %d\n", what, (int)st);
        return 1;
    }
    return 0;
}

static int parse_spec(const char *arg, Spec *s)
{
    char *end;
    const char *eq;
    if (strlen(arg) < 3 || arg[1] != ':' || !strchr("RFIB", arg[0]))
        return 0;
    s->type = arg[0] == 'F' ? 'R' : arg[0];
    s->vr = (fmi2ValueReference)strtoul(arg + 2, &end, 10);
    if (end == arg + 2)
        return 0;
    eq = strchr(arg, '=');
    s->is_set = eq != NULL;
    if (eq) {
        s->value = strtod(eq + 1, &end);
        if (end == eq + 1 || *end)
            return 0;
    } else if (*end) {
        return 0;
    }
    snprintf(s->text, sizeof s->text, "%c:%u", arg[0], (unsigned)s->vr);   /* printed as given */
    return 1;
}

static void print_row3(fmi3Instance c, double t, Spec *specs, int nspecs, fmi3GetFloat64TYPE *get_float64,
                       fmi3GetInt32TYPE *get_int32, fmi3GetBooleanTYPE *get_boolean, int *failed)
{
    int i;
    printf("t=%.17g", t);
    for (i = 0; i < nspecs && !*failed; i++) {
        Spec *s = &specs[i];
        fmi3ValueReference vr = s->vr;
        if (s->is_set)
            continue;
        if (s->type == 'R') {
            fmi3Float64 v;
            *failed |= check((fmi2Status)get_float64(c, &vr, 1, &v, 1), "fmi3GetFloat64");
            printf(" %s=%.17g", s->text, v);
        } else if (s->type == 'I') {
            fmi3Int32 v;
            *failed |= check((fmi2Status)get_int32(c, &vr, 1, &v, 1), "fmi3GetInt32");
            printf(" %s=%d", s->text, (int)v);
        } else {
            fmi3Boolean v;
            *failed |= check((fmi2Status)get_boolean(c, &vr, 1, &v, 1), "fmi3GetBoolean");
            printf(" %s=%d", s->text, (int)v);
        }
    }
    printf("\n");
}

/* One FMI 3.0 Co-Simulation instance through its life cycle; 1 if anything failed. */
static int run_fmi3(void *lib, const char *token, const char *dir, double h, long nsteps, Spec *specs,
                    int nspecs, int every, int logging)
{
    fmi3InstantiateCoSimulationTYPE *instantiate;
    fmi3FreeInstanceTYPE *free_instance;
    fmi3EnterInitializationModeTYPE *enter_init;
    fmi3ExitInitializationModeTYPE *exit_init;
    fmi3DoStepTYPE *do_step;
    fmi3TerminateTYPE *terminate;
    fmi3GetFloat64TYPE *get_float64;
    fmi3GetInt32TYPE *get_int32;
    fmi3GetBooleanTYPE *get_boolean;
    fmi3SetFloat64TYPE *set_float64;
    fmi3SetInt32TYPE *set_int32;
    fmi3SetBooleanTYPE *set_boolean;
    fmi3GetVersionTYPE *get_version;
    char resources[PATH_MAX + 16];
    fmi3Instance c;
    int failed = 0, i;
    long k;

    *(void **)(&instantiate) = sym(lib, "fmi3InstantiateCoSimulation");
    *(void **)(&free_instance) = sym(lib, "fmi3FreeInstance");
    *(void **)(&enter_init) = sym(lib, "fmi3EnterInitializationMode");
    *(void **)(&exit_init) = sym(lib, "fmi3ExitInitializationMode");
    *(void **)(&do_step) = sym(lib, "fmi3DoStep");
    *(void **)(&terminate) = sym(lib, "fmi3Terminate");
    *(void **)(&get_float64) = sym(lib, "fmi3GetFloat64");
    *(void **)(&get_int32) = sym(lib, "fmi3GetInt32");
    *(void **)(&get_boolean) = sym(lib, "fmi3GetBoolean");
    *(void **)(&set_float64) = sym(lib, "fmi3SetFloat64");
    *(void **)(&set_int32) = sym(lib, "fmi3SetInt32");
    *(void **)(&set_boolean) = sym(lib, "fmi3SetBoolean");
    *(void **)(&get_version) = sym(lib, "fmi3GetVersion");
    if (strncmp(get_version(), "3.", 2) != 0) {
        fprintf(stderr, "host: fmi3GetVersion() = %s\n", get_version());
        return 1;
    }
    snprintf(resources, sizeof resources, "%s/resources/", dir);   /* 3.0: a path, with the separator */
    c = instantiate("host", token, resources, fmi3False, logging ? fmi3True : fmi3False, fmi3False, fmi3False,
                    NULL, 0, NULL, logger3, NULL);
    if (!c) {
        fprintf(stderr, "host: fmi3InstantiateCoSimulation returned NULL\n");
        return 1;
    }
    failed |= check((fmi2Status)enter_init(c, fmi3False, 0.0, 0.0, fmi3True, h * (double)nsteps),
                    "fmi3EnterInitializationMode");
    for (i = 0; i < nspecs && !failed; i++) {
        Spec *s = &specs[i];
        fmi3ValueReference vr = s->vr;
        if (!s->is_set)
            continue;
        if (s->type == 'R') {
            fmi3Float64 v = s->value;
            failed |= check((fmi2Status)set_float64(c, &vr, 1, &v, 1), "fmi3SetFloat64");
        } else if (s->type == 'I') {
            fmi3Int32 v = (fmi3Int32)s->value;
            failed |= check((fmi2Status)set_int32(c, &vr, 1, &v, 1), "fmi3SetInt32");
        } else {
            fmi3Boolean v = s->value != 0.0;
            failed |= check((fmi2Status)set_boolean(c, &vr, 1, &v, 1), "fmi3SetBoolean");
        }
    }
    failed |= failed ? 0 : check((fmi2Status)exit_init(c), "fmi3ExitInitializationMode");
    for (k = 0; k < nsteps && !failed; k++) {
        fmi3Boolean event = fmi3False, stop = fmi3False, early = fmi3False;
        fmi3Float64 reached = 0.0;
        failed |= check((fmi2Status)do_step(c, (double)k * h, h, fmi3True, &event, &stop, &early, &reached),
                        "fmi3DoStep");
        if (!failed && (k + 1 == nsteps || (every > 0 && (k + 1) % every == 0)))
            print_row3(c, (double)(k + 1) * h, specs, nspecs, get_float64, get_int32, get_boolean, &failed);
    }
    failed |= check((fmi2Status)terminate(c), "fmi3Terminate");
    free_instance(c);
    return failed;
}

int main(int argc, char **argv)
{
    Spec specs[MAX_SPECS];
    int nspecs = 0, every = 0, logging = 0, no_python = 0, expect_no_instance = 0, fmi3 = 0, failed = 0;
    int i;
    long k, nsteps;
    double h;
    char path[PATH_MAX + 64], dir[PATH_MAX], uri[PATH_MAX * 3 + 16];
    void *lib;
    /* initialized, not assigned: the fields are const in the FMI 2.0 headers (not since 2.0.1) */
    const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c;

    if (argc < 6) {
        fprintf(stderr, "usage: host UNZIPDIR MODEL_IDENTIFIER GUID STEP N [options] [SPEC...]\n");
        return 2;
    }
    h = strtod(argv[4], NULL);
    nsteps = strtol(argv[5], NULL, 10);
    if (!(h > 0) || nsteps < 0) {
        fprintf(stderr, "host: bad STEP or N\n");
        return 2;
    }
    for (i = 6; i < argc; i++) {
        if (!strcmp(argv[i], "--every") && i + 1 < argc)
            every = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--logging"))
            logging = 1;
        else if (!strcmp(argv[i], "--no-python"))
            no_python = 1;
        else if (!strcmp(argv[i], "--expect-no-instance"))
            expect_no_instance = 1;
        else if (!strcmp(argv[i], "--fmi3"))
            fmi3 = 1;
        else if (nspecs < MAX_SPECS && parse_spec(argv[i], &specs[nspecs]))
            nspecs++;
        else {
            fprintf(stderr, "host: bad argument '%s'\n", argv[i]);
            return 2;
        }
    }
    if (no_python && dlsym(RTLD_DEFAULT, "Py_IsInitialized")) {
        fprintf(stderr, "host: the process already has the Python C API\n");
        return 3;
    }
    if (!realpath(argv[1], dir)) {
        fprintf(stderr, "host: no directory %s\n", argv[1]);
        return 2;
    }
    snprintf(path, sizeof path, "%s/binaries/%s/%s.so", dir, fmi3 ? "x86_64-linux" : "linux64", argv[2]);
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "host: cannot load %s: %s\n", path, dlerror());
        return 1;
    }
    {   /* file URI of the resources folder, percent-encoding what is not unreserved */
        const char *p;
        char *q = uri + sprintf(uri, "file://");
        for (p = dir; *p; p++) {
            unsigned char ch = (unsigned char)*p;
            if ((ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || (ch >= '0' && ch <= '9') ||
                strchr("/-._~", ch))
                *q++ = (char)ch;
            else
                q += sprintf(q, "%%%02X", ch);
        }
        strcpy(q, "/resources");
    }
    if (fmi3)
        failed = run_fmi3(lib, argv[3], dir, h, nsteps, specs, nspecs, every, logging);
    else {
        fmi2InstantiateTYPE *instantiate;
        fmi2FreeInstanceTYPE *free_instance;
        fmi2SetupExperimentTYPE *setup;
        fmi2EnterInitializationModeTYPE *enter_init;
        fmi2ExitInitializationModeTYPE *exit_init;
        fmi2DoStepTYPE *do_step;
        fmi2TerminateTYPE *terminate;
        fmi2GetRealTYPE *get_real;
        fmi2GetIntegerTYPE *get_integer;
        fmi2GetBooleanTYPE *get_boolean;
        fmi2SetRealTYPE *set_real;
        fmi2SetIntegerTYPE *set_integer;
        fmi2SetBooleanTYPE *set_boolean;
        fmi2GetVersionTYPE *get_version;

        *(void **)(&instantiate) = sym(lib, "fmi2Instantiate");
        *(void **)(&free_instance) = sym(lib, "fmi2FreeInstance");
        *(void **)(&setup) = sym(lib, "fmi2SetupExperiment");
        *(void **)(&enter_init) = sym(lib, "fmi2EnterInitializationMode");
        *(void **)(&exit_init) = sym(lib, "fmi2ExitInitializationMode");
        *(void **)(&do_step) = sym(lib, "fmi2DoStep");
        *(void **)(&terminate) = sym(lib, "fmi2Terminate");
        *(void **)(&get_real) = sym(lib, "fmi2GetReal");
        *(void **)(&get_integer) = sym(lib, "fmi2GetInteger");
        *(void **)(&get_boolean) = sym(lib, "fmi2GetBoolean");
        *(void **)(&set_real) = sym(lib, "fmi2SetReal");
        *(void **)(&set_integer) = sym(lib, "fmi2SetInteger");
        *(void **)(&set_boolean) = sym(lib, "fmi2SetBoolean");
        *(void **)(&get_version) = sym(lib, "fmi2GetVersion");

        if (strcmp(get_version(), "2.0") != 0) {
            fprintf(stderr, "host: fmi2GetVersion() = %s\n", get_version());
            return 1;
        }
        c = instantiate("host", fmi2CoSimulation, argv[3], uri, &callbacks, fmi2False,
                        logging ? fmi2True : fmi2False);
        if (expect_no_instance) {
            if (c == NULL && errors_logged > 0) {
                fprintf(stderr, "host: fmi2Instantiate returned NULL after logging an error, as expected\n");
                return 0;
            }
            fprintf(stderr, "host: expected fmi2Instantiate to fail with a logged error\n");
            if (c)
                free_instance(c);
            return 4;
        }
        if (!c) {
            fprintf(stderr, "host: fmi2Instantiate returned NULL\n");
            return 1;
        }
        failed |= check(setup(c, fmi2False, 0.0, 0.0, fmi2True, h * (double)nsteps), "fmi2SetupExperiment");
        failed |= failed ? 0 : check(enter_init(c), "fmi2EnterInitializationMode");
        for (i = 0; i < nspecs && !failed; i++) {
            Spec *s = &specs[i];
            if (!s->is_set)
                continue;
            if (s->type == 'R') {
                fmi2Real v = s->value;
                failed |= check(set_real(c, &s->vr, 1, &v), "fmi2SetReal");
            } else if (s->type == 'I') {
                fmi2Integer v = (fmi2Integer)s->value;
                failed |= check(set_integer(c, &s->vr, 1, &v), "fmi2SetInteger");
            } else {
                fmi2Boolean v = s->value != 0.0;
                failed |= check(set_boolean(c, &s->vr, 1, &v), "fmi2SetBoolean");
            }
        }
        failed |= failed ? 0 : check(exit_init(c), "fmi2ExitInitializationMode");
        for (k = 0; k < nsteps && !failed; k++) {
            const double t = (double)k * h;
            failed |= check(do_step(c, t, h, fmi2True), "fmi2DoStep");
            if (failed || !(k + 1 == nsteps || (every > 0 && (k + 1) % every == 0)))
                continue;
            printf("t=%.17g", t + h);
            for (i = 0; i < nspecs && !failed; i++) {
                Spec *s = &specs[i];
                if (s->is_set)
                    continue;
                if (s->type == 'R') {
                    fmi2Real v;
                    failed |= check(get_real(c, &s->vr, 1, &v), "fmi2GetReal");
                    printf(" %s=%.17g", s->text, v);
                } else if (s->type == 'I') {
                    fmi2Integer v;
                    failed |= check(get_integer(c, &s->vr, 1, &v), "fmi2GetInteger");
                    printf(" %s=%d", s->text, (int)v);
                } else {
                    fmi2Boolean v;
                    failed |= check(get_boolean(c, &s->vr, 1, &v), "fmi2GetBoolean");
                    printf(" %s=%d", s->text, (int)v);
                }
            }
            printf("\n");
        }
        failed |= check(terminate(c), "fmi2Terminate");
        free_instance(c);
    }
    fflush(stdout);
    if (errors_logged) {
        fprintf(stderr, "host: %d error message(s) logged\n", errors_logged);
        failed = 1;
    }
    /* the FMU library is not dlclose'd: Python-backed FMUs keep an interpreter alive */
    return failed ? 1 : 0;
}
