/*
 * FMI 3.0 Co-Simulation front end of the Python-backed units (telecosim): an FMI 3.0 layer over
 * the unit's FMI 2.0 front end, as fmus/fmi_c/fmu3.c is one over the native units' model.
 *
 * This library is binaries/x86_64-linux/<modelIdentifier>.so of a Python unit's FMI 3.0 FMU. The
 * same FMU holds the unit's FMI 2.0 binaries unchanged under binaries/linux64/ (export_shim.c's
 * library and pythonfmu's next to it); this library loads that front end (RTLD_LOCAL) and maps
 * every fmi3 call of Co-Simulation onto its fmi2 call, so a unit runs through ONE Python chain
 * whichever version the master speaks: export_shim.c's statuses, Fatal handling, logging,
 * start-up in a host without Python and fast path all apply unchanged.
 *
 *   fmi3InstantiateCoSimulation  checks the instantiationToken (TELECOSIM_TOKEN); refuses Event
 *                                Mode; calls fmi2Instantiate with the 2.0 GUID (TELECOSIM_GUID)
 *                                and the resource path as a file:// URI (percent-encoded);
 *   fmi3EnterInitializationMode  fmi2SetupExperiment + fmi2EnterInitializationMode;
 *   Float64 / Int32 / Boolean / String   fmi2 Real / Integer / Boolean / String (Boolean converted
 *                                element by element: fmi3Boolean is a bool, fmi2Boolean an int;
 *                                the strings fmi3GetString returns are this layer's copies, valid
 *                                until the instance's next fmi3GetString or fmi3FreeInstance);
 *                                the independent variable `time` (TELECOSIM_TIME_VR, after the
 *                                unit's own value references) is answered here: the current
 *                                communication point;
 *   fmi3DoStep                   fmi2DoStep; never early return, event handling or a request to
 *                                terminate; lastSuccessfulTime = t + h after a completed step;
 *   the rest                     fmi3Error with the reason in the log (Model Exchange, Scheduled
 *                                Execution, Event Mode, clocks, configuration mode, derivatives,
 *                                FMU state: canGetAndSetFMUState = false, as in 2.0); Get/Set of a
 *                                type the units have none of: fine when empty, an error otherwise.
 *
 * The 2.0 front end reports through an fmi2 logger whose message is a printf format (it escapes
 * '%'); it is formatted here and passed to the FMI 3.0 logMessage callback. Statuses have the same
 * numbers in both versions (OK .. Fatal = 0 .. 4).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"
#include "fmi3Functions.h"

#if !defined(TELECOSIM_TOKEN) || !defined(TELECOSIM_GUID) || !defined(TELECOSIM_MODEL) || \
    !defined(TELECOSIM_TIME_VR)
#error "compile with -DTELECOSIM_TOKEN=... -DTELECOSIM_GUID=... -DTELECOSIM_MODEL=... -DTELECOSIM_TIME_VR=..."
#endif

/* ---- the FMI 2.0 front end (binaries/linux64/<model>.so of the same FMU) ---------------- */
typedef struct {
    fmi2InstantiateTYPE* Instantiate;
    fmi2FreeInstanceTYPE* FreeInstance;
    fmi2SetDebugLoggingTYPE* SetDebugLogging;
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
} Fmi2;

static Fmi2 fmi2;
static int fmi2_loaded = 0;
static char fmi2_error[4608];

#define BIND(handle, name)                                                                 \
    if (!(*(void**)(&fmi2.name) = dlsym(handle, "fmi2" #name))) {                          \
        snprintf(fmi2_error, sizeof fmi2_error, "%s lacks fmi2" #name, path);              \
        return 0;                                                                          \
    }

/* The 2.0 front end's path: <this library's folder>/../linux64/<model>.so. */
static int load_fmi2(void) {
    Dl_info info;
    char path[4096];
    if (fmi2_loaded) return 1;
    if (!dladdr((void*)&load_fmi2, &info) || !info.dli_fname) {
        snprintf(fmi2_error, sizeof fmi2_error, "cannot locate the FMU binary (dladdr failed)");
        return 0;
    }
    const char* slash = strrchr(info.dli_fname, '/');
    int dir = slash ? (int)(slash - info.dli_fname) : 1;
    snprintf(path, sizeof path, "%.*s/../linux64/%s.so", dir, slash ? info.dli_fname : ".",
             TELECOSIM_MODEL);
    void* handle = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!handle) {
        snprintf(fmi2_error, sizeof fmi2_error, "cannot load the unit's FMI 2.0 front end: %s", dlerror());
        return 0;
    }
    BIND(handle, Instantiate) BIND(handle, FreeInstance) BIND(handle, SetDebugLogging)
    BIND(handle, SetupExperiment) BIND(handle, EnterInitializationMode)
    BIND(handle, ExitInitializationMode) BIND(handle, Terminate) BIND(handle, Reset)
    BIND(handle, GetReal) BIND(handle, GetInteger) BIND(handle, GetBoolean) BIND(handle, GetString)
    BIND(handle, SetReal) BIND(handle, SetInteger) BIND(handle, SetBoolean) BIND(handle, SetString)
    BIND(handle, DoStep)
    fmi2_loaded = 1;
    return 1;
}

/* ---- an instance ------------------------------------------------------------------------ */
typedef struct {
    fmi2Component inner;
    fmi2CallbackFunctions callbacks;       /* passed to fmi2Instantiate: must outlive it */
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log_message;
    char* name;
    char** strings;                        /* the last fmi3GetString's values (drop_strings) */
    size_t n_strings;
    double time;                           /* the current communication point */
    double start;
} Instance;

static void drop_strings(Instance* inst);

static const char* category_of(fmi3Status status) {
    static const char* names[] = {"logStatusOK", "logStatusWarning", "logStatusDiscard",
                                  "logStatusError", "logStatusFatal"};
    return status <= fmi3Fatal ? names[status] : "logStatusError";
}

static void say(const Instance* inst, fmi3Status status, const char* fmt, ...)
    __attribute__((format(printf, 3, 4)));

static void say(const Instance* inst, fmi3Status status, const char* fmt, ...) {
    char text[2048];
    va_list ap;
    if (!inst || !inst->log_message) return;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    inst->log_message(inst->environment, status, category_of(status), text);
}

/* The 2.0 front end's logger: its message is a printf format over the varargs. */
static void from_fmi2(fmi2ComponentEnvironment env, fmi2String instanceName, fmi2Status status,
                      fmi2String category, fmi2String message, ...) {
    const Instance* inst = env;
    char text[4096];
    va_list ap;
    (void)instanceName;
    if (!inst || !inst->log_message || !message) return;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message, ap);
    va_end(ap);
    inst->log_message(inst->environment, (fmi3Status)status,
                      category ? category : category_of((fmi3Status)status), text);
}

/* "file://" + the path, every byte outside [A-Za-z0-9/._~-] percent-encoded. */
static char* file_uri(const char* path) {
    static const char keep[] = "/._~-";
    size_t n = strlen(path);
    char* uri = malloc(7 + 3 * n + 1);
    char* p = uri;
    if (!uri) return NULL;
    p += sprintf(p, "file://");
    for (const unsigned char* c = (const unsigned char*)path; *c; ++c) {
        if ((*c >= 'A' && *c <= 'Z') || (*c >= 'a' && *c <= 'z') || (*c >= '0' && *c <= '9') ||
            strchr(keep, *c))
            *p++ = (char)*c;
        else
            p += sprintf(p, "%%%02X", *c);
    }
    *p = '\0';
    return uri;
}

static Instance* checked(fmi3Instance instance) { return instance; }

/* ---- common functions ------------------------------------------------------------------- */

const char* fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    Instance* inst = checked(instance);
    if (!inst) return fmi3Error;
    return (fmi3Status)fmi2.SetDebugLogging(inst->inner, loggingOn, nCategories, categories);
}

static const char* refusal(fmi3String token, fmi3Boolean eventModeUsed, fmi3String resourcePath) {
    if (!token || strcmp(token, TELECOSIM_TOKEN) != 0) return "instantiationToken mismatch";
    if (eventModeUsed) return "Event Mode is not supported (hasEventMode = false)";
    if (!resourcePath || !*resourcePath) return "no resource path";
    if (!load_fmi2()) return fmi2_error;
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    Instance* inst = calloc(1, sizeof *inst);
    if (!inst) return NULL;
    inst->environment = instanceEnvironment;
    inst->log_message = logMessage;
    inst->name = strdup(instanceName ? instanceName : TELECOSIM_MODEL);
    const char* why = refusal(instantiationToken, eventModeUsed, resourcePath);
    char* uri = why ? NULL : file_uri(resourcePath);
    if (!why && !uri) why = "out of memory";
    if (!why) {
        inst->callbacks = (fmi2CallbackFunctions){.logger = from_fmi2, .allocateMemory = calloc,
                                                  .freeMemory = free, .componentEnvironment = inst};
        inst->inner = fmi2.Instantiate(inst->name, fmi2CoSimulation, TELECOSIM_GUID, uri,
                                       &inst->callbacks, visible, loggingOn);
        if (!inst->inner) why = "the unit's FMI 2.0 front end did not instantiate (its log says why)";
    }
    free(uri);
    if (why) {
        say(inst, fmi3Error, "%s: fmi3InstantiateCoSimulation(%s): %s (token given %s, expected %s)",
            inst->name ? inst->name : TELECOSIM_MODEL, TELECOSIM_MODEL, why,
            instantiationToken ? instantiationToken : "(null)", TELECOSIM_TOKEN);
        free(inst->name);
        free(inst);
        return NULL;
    }
    return inst;
}

void fmi3FreeInstance(fmi3Instance instance) {
    Instance* inst = checked(instance);
    if (!inst) return;
    fmi2.FreeInstance(inst->inner);
    drop_strings(inst);
    free(inst->name);
    free(inst);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    Instance* inst = checked(instance);
    if (!inst) return fmi3Error;
    fmi2Status s = fmi2.SetupExperiment(inst->inner, toleranceDefined, tolerance, startTime,
                                        stopTimeDefined, stopTime);
    if (s > fmi2Warning) return (fmi3Status)s;
    inst->time = inst->start = startTime;
    fmi2Status e = fmi2.EnterInitializationMode(inst->inner);
    return (fmi3Status)(e > s ? e : s);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    Instance* inst = checked(instance);
    return inst ? (fmi3Status)fmi2.ExitInitializationMode(inst->inner) : fmi3Error;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    Instance* inst = checked(instance);
    return inst ? (fmi3Status)fmi2.Terminate(inst->inner) : fmi3Error;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    Instance* inst = checked(instance);
    if (!inst) return fmi3Error;
    inst->time = inst->start = 0.0;
    return (fmi3Status)fmi2.Reset(inst->inner);
}

/* ---- values ----------------------------------------------------------------------------- */

static int counts_agree(const Instance* inst, const char* function, size_t nvr, size_t nValues) {
    if (nvr == nValues) return 1;
    say(inst, fmi3Error, "%s: %s: nValues (%zu) != nValueReferences (%zu): scalar variables only",
        inst->name, function, nValues, nvr);
    return 0;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    Instance* inst = checked(instance);
    fmi2Status worst = fmi2OK;
    if (!inst || !counts_agree(inst, "fmi3GetFloat64", nValueReferences, nValues)) return fmi3Error;
    size_t i = 0;
    while (i < nValueReferences) {          /* runs of the unit's own references, `time` between */
        if (valueReferences[i] == TELECOSIM_TIME_VR) {
            values[i++] = inst->time;
            continue;
        }
        size_t j = i;
        while (j < nValueReferences && valueReferences[j] != TELECOSIM_TIME_VR) ++j;
        fmi2Status s = fmi2.GetReal(inst->inner, valueReferences + i, j - i, values + i);
        if (s > worst) worst = s;
        if (s > fmi2Warning) break;
        i = j;
    }
    return (fmi3Status)worst;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    Instance* inst = checked(instance);
    if (!inst || !counts_agree(inst, "fmi3SetFloat64", nValueReferences, nValues)) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; ++i)
        if (valueReferences[i] == TELECOSIM_TIME_VR) {
            say(inst, fmi3Error, "%s: fmi3SetFloat64: time (value reference %u) is the independent "
                "variable: it cannot be set", inst->name, (unsigned)TELECOSIM_TIME_VR);
            return fmi3Error;
        }
    return (fmi3Status)fmi2.SetReal(inst->inner, valueReferences, nValueReferences, values);
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Int32 values[], size_t nValues) {
    Instance* inst = checked(instance);
    if (!inst || !counts_agree(inst, "fmi3GetInt32", nValueReferences, nValues)) return fmi3Error;
    return (fmi3Status)fmi2.GetInteger(inst->inner, valueReferences, nValueReferences, values);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Int32 values[], size_t nValues) {
    Instance* inst = checked(instance);
    if (!inst || !counts_agree(inst, "fmi3SetInt32", nValueReferences, nValues)) return fmi3Error;
    return (fmi3Status)fmi2.SetInteger(inst->inner, valueReferences, nValueReferences, values);
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Boolean values[], size_t nValues) {
    Instance* inst = checked(instance);
    if (!inst || !counts_agree(inst, "fmi3GetBoolean", nValueReferences, nValues)) return fmi3Error;
    fmi2Boolean* ints = calloc(nValueReferences ? nValueReferences : 1, sizeof *ints);
    if (!ints) return fmi3Error;
    fmi2Status s = fmi2.GetBoolean(inst->inner, valueReferences, nValueReferences, ints);
    if (s <= fmi2Warning)
        for (size_t i = 0; i < nValueReferences; ++i) values[i] = ints[i] != fmi2False;
    free(ints);
    return (fmi3Status)s;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Boolean values[], size_t nValues) {
    Instance* inst = checked(instance);
    if (!inst || !counts_agree(inst, "fmi3SetBoolean", nValueReferences, nValues)) return fmi3Error;
    fmi2Boolean* ints = calloc(nValueReferences ? nValueReferences : 1, sizeof *ints);
    if (!ints) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; ++i) ints[i] = values[i] ? fmi2True : fmi2False;
    fmi2Status s = fmi2.SetBoolean(inst->inner, valueReferences, nValueReferences, ints);
    free(ints);
    return (fmi3Status)s;
}

/* The strings of the last fmi3GetString, the layer's own copies: valid until the instance's next
 * fmi3GetString or fmi3FreeInstance (FMI asks: until its next call of any function), whatever the
 * 2.0 front end and pythonfmu do with the buffers they returned. */
static void drop_strings(Instance* inst) {
    for (size_t i = 0; i < inst->n_strings; ++i) free(inst->strings[i]);
    free(inst->strings);
    inst->strings = NULL;
    inst->n_strings = 0;
}

static char** copy_strings(const fmi2String got[], size_t n) {
    char** copies = calloc(n ? n : 1, sizeof *copies);
    for (size_t i = 0; copies && i < n; ++i)
        if (!(copies[i] = strdup(got[i] ? got[i] : ""))) {
            while (i--) free(copies[i]);
            free(copies);
            return NULL;
        }
    return copies;
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, fmi3String values[], size_t nValues) {
    Instance* inst = checked(instance);
    if (!inst || !counts_agree(inst, "fmi3GetString", nValueReferences, nValues)) return fmi3Error;
    fmi2String* got = calloc(nValueReferences ? nValueReferences : 1, sizeof *got);
    if (!got) return fmi3Error;
    fmi2Status s = fmi2.GetString(inst->inner, valueReferences, nValueReferences, got);
    char** copies = s <= fmi2Warning ? copy_strings(got, nValueReferences) : NULL;
    free(got);
    if (s > fmi2Warning) return (fmi3Status)s;
    if (!copies) {
        say(inst, fmi3Error, "%s: fmi3GetString: out of memory copying the strings", inst->name);
        return fmi3Error;
    }
    drop_strings(inst);
    inst->strings = copies;
    inst->n_strings = nValueReferences;
    for (size_t i = 0; i < nValueReferences; ++i) values[i] = copies[i];
    return (fmi3Status)s;
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const fmi3String values[], size_t nValues) {
    Instance* inst = checked(instance);
    if (!inst || !counts_agree(inst, "fmi3SetString", nValueReferences, nValues)) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; ++i)
        if (!values[i]) {                   /* pythonfmu would read a NULL as a C string */
            say(inst, fmi3Error, "%s: fmi3SetString: values[%zu] (value reference %u) is NULL, not a string",
                inst->name, i, (unsigned)valueReferences[i]);
            return fmi3Error;
        }
    return (fmi3Status)fmi2.SetString(inst->inner, valueReferences, nValueReferences, values);
}

/* The types no Python unit has: an empty call is fine, any value reference is unknown. */
static fmi3Status no_variables(fmi3Instance instance, const char* function, size_t nvr, const char* type) {
    if (!nvr) return fmi3OK;
    say(checked(instance), fmi3Error, "%s: %s: the unit has no %s variables", checked(instance)->name,
        function, type);
    return fmi3Error;
}

#define NO_TYPE(Name, T)                                                                          \
    fmi3Status fmi3Get##Name(fmi3Instance instance, const fmi3ValueReference valueReferences[],  \
                             size_t nValueReferences, T values[], size_t nValues) {               \
        (void)valueReferences; (void)values; (void)nValues;                                       \
        return no_variables(instance, "fmi3Get" #Name, nValueReferences, #Name);                  \
    }                                                                                              \
    fmi3Status fmi3Set##Name(fmi3Instance instance, const fmi3ValueReference valueReferences[],  \
                             size_t nValueReferences, const T values[], size_t nValues) {         \
        (void)valueReferences; (void)values; (void)nValues;                                       \
        return no_variables(instance, "fmi3Set" #Name, nValueReferences, #Name);                  \
    }

NO_TYPE(Float32, fmi3Float32)
NO_TYPE(Int8, fmi3Int8)
NO_TYPE(UInt8, fmi3UInt8)
NO_TYPE(Int16, fmi3Int16)
NO_TYPE(UInt16, fmi3UInt16)
NO_TYPE(UInt32, fmi3UInt32)
NO_TYPE(Int64, fmi3Int64)
NO_TYPE(UInt64, fmi3UInt64)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[],
                         size_t nValues) {
    (void)valueReferences; (void)valueSizes; (void)values; (void)nValues;
    return no_variables(instance, "fmi3GetBinary", nValueReferences, "Binary");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    (void)valueReferences; (void)valueSizes; (void)values; (void)nValues;
    return no_variables(instance, "fmi3SetBinary", nValueReferences, "Binary");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[]) {
    (void)valueReferences; (void)values;
    return no_variables(instance, "fmi3GetClock", nValueReferences, "Clock");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[]) {
    (void)valueReferences; (void)values;
    return no_variables(instance, "fmi3SetClock", nValueReferences, "Clock");
}

/* ---- stepping --------------------------------------------------------------------------- */

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean* eventHandlingNeeded, fmi3Boolean* terminateSimulation,
                      fmi3Boolean* earlyReturn, fmi3Float64* lastSuccessfulTime) {
    Instance* inst = checked(instance);
    if (!inst) return fmi3Error;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime) {
        say(inst, fmi3Error, "%s: fmi3DoStep: an out-argument (eventHandlingNeeded, terminateSimulation, "
            "earlyReturn, lastSuccessfulTime) is NULL", inst->name);
        return fmi3Error;
    }
    *eventHandlingNeeded = *terminateSimulation = *earlyReturn = fmi3False;
    fmi2Status s = fmi2.DoStep(inst->inner, currentCommunicationPoint, communicationStepSize,
                               noSetFMUStatePriorToCurrentPoint);
    if (s <= fmi2Warning) inst->time = currentCommunicationPoint + communicationStepSize;
    *lastSuccessfulTime = inst->time;
    return (fmi3Status)s;
}

/* ---- what the units do not do ----------------------------------------------------------- */

static fmi3Status unsupported(fmi3Instance instance, const char* function, const char* why) {
    Instance* inst = checked(instance);
    say(inst, fmi3Error, "%s: %s: not supported (%s)", inst ? inst->name : TELECOSIM_MODEL, function, why);
    return fmi3Error;
}

#define CS_ONLY "Co-Simulation only"
#define NO_EVENTS "hasEventMode = false"
#define NO_CLOCKS "no clocks"
#define NO_STATE "canGetAndSetFMUState = false: a Python unit's state is not plain data"

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   TELECOSIM_MODEL ": fmi3InstantiateModelExchange: not supported (" CS_ONLY ")");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   TELECOSIM_MODEL ": fmi3InstantiateScheduledExecution: not supported (" CS_ONLY ")");
    return NULL;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterEventMode", NO_EVENTS);
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterStepMode", "no Event Mode: fmi3ExitInitializationMode enters Step Mode");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return unsupported(instance, "fmi3EvaluateDiscreteStates", NO_EVENTS);
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean* discreteStatesNeedUpdate,
                                    fmi3Boolean* terminateSimulation,
                                    fmi3Boolean* nominalsOfContinuousStatesChanged,
                                    fmi3Boolean* valuesOfContinuousStatesChanged,
                                    fmi3Boolean* nextEventTimeDefined, fmi3Float64* nextEventTime) {
    (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
    return unsupported(instance, "fmi3UpdateDiscreteStates", NO_EVENTS);
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t* nDependencies) {
    (void)valueReference; (void)nDependencies;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies",
                       "the dependencies are in the modelDescription's ModelStructure");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents;
    (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies",
                       "the dependencies are in the modelDescription's ModelStructure");
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
    (void)FMUState;
    return unsupported(instance, "fmi3GetFMUState", NO_STATE);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    (void)FMUState;
    return unsupported(instance, "fmi3SetFMUState", NO_STATE);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
    (void)FMUState;
    return unsupported(instance, "fmi3FreeFMUState", NO_STATE);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t* size) {
    (void)FMUState; (void)size;
    return unsupported(instance, "fmi3SerializedFMUStateSize", NO_STATE);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    (void)FMUState; (void)serializedState; (void)size;
    return unsupported(instance, "fmi3SerializeFMUState", NO_STATE);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState* FMUState) {
    (void)serializedState; (void)size; (void)FMUState;
    return unsupported(instance, "fmi3DeserializeFMUState", NO_STATE);
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                        const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                        size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return unsupported(instance, "fmi3GetDirectionalDerivative", "providesDirectionalDerivatives = false");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                    const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                    size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return unsupported(instance, "fmi3GetAdjointDerivative", "providesAdjointDerivatives = false");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetOutputDerivatives", "maxOutputDerivativeOrder = 0");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterConfigurationMode", "no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3ExitConfigurationMode", "no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return unsupported(instance, "fmi3GetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3GetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals;
    return unsupported(instance, "fmi3SetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return unsupported(instance, "fmi3SetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterContinuousTimeMode", CS_ONLY);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean* enterEventMode, fmi3Boolean* terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return unsupported(instance, "fmi3CompletedIntegratorStep", CS_ONLY);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    (void)time;
    return unsupported(instance, "fmi3SetTime", CS_ONLY);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(instance, "fmi3SetContinuousStates", CS_ONLY);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    (void)derivatives; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStateDerivatives", CS_ONLY);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators) {
    (void)eventIndicators; (void)nEventIndicators;
    return unsupported(instance, "fmi3GetEventIndicators", CS_ONLY);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStates", CS_ONLY);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    (void)nominals; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNominalsOfContinuousStates", CS_ONLY);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t* nEventIndicators) {
    (void)nEventIndicators;
    return unsupported(instance, "fmi3GetNumberOfEventIndicators", CS_ONLY);
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t* nContinuousStates) {
    (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNumberOfContinuousStates", CS_ONLY);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition", CS_ONLY);
}
