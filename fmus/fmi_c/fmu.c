/*
 * The FMI 2.0 Co-Simulation API, shared by all native units. See fmu.h.
 *
 * A thin layer over the version-neutral core (fmu_core.c): it translates the fmi2
 * arguments and calls the core, which holds the state machine, the value access,
 * the FMU states and the logging; here are the FMI 2.0 logger and names.
 *
 * Rules enforced (FMI 2.0 state machine, CS):
 *   - parameters (variability fixed) can be set only before fmi2ExitInitializationMode,
 *     inputs in Instantiated, Initialization Mode and Step Complete, outputs never;
 *   - values are read in Initialization Mode (outputs computed on demand by
 *     model_initialize), Step Complete (direct-feedthrough outputs refreshed by
 *     model_update_outputs after an input was set), Terminated and Error;
 *   - a rejected call (bad state, null pointer, unknown value reference, type or
 *     causality mismatch, non-finite Real) returns fmi2Error, logs why and leaves
 *     the instance unchanged; a failing model_initialize / model_do_step moves it
 *     to the error state.
 * FMU states are a memcpy of the instance's state, the Variables and the model's
 * private state; serialization is that snapshot prefixed with a magic number and
 * the GUID, checked on de-serialization.
 */
#include <stdio.h>
#include <string.h>

#include "fmu_core.h"

/* ---------------------------------------------------------------- logging */

static const char *category_of(fmi2Status status)
{
    switch (status) {
    case fmi2OK: return "logStatusOK";
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    case fmi2Fatal: return "logStatusFatal";
    default: return "logStatusPending";
    }
}

/* The logger's message is a printf format: escape '%' so that any host shows the text as is. */
static void send_log(const fmi2CallbackFunctions *cb, const char *name, fmi2Status status,
                     const char *text)
{
    char escaped[2048];
    size_t j = 0;
    const char *p;
    if (!cb || !cb->logger)
        return;
    for (p = text; *p && j + 2 < sizeof escaped; p++) {
        if (*p == '%')
            escaped[j++] = '%';
        escaped[j++] = *p;
    }
    escaped[j] = '\0';
    cb->logger(cb->componentEnvironment, name, status, category_of(status), escaped);
}

static void send2(ModelInstance *inst, fmi2Status status, const char *text)
{
    send_log(&inst->callbacks, inst->instance_name, status, text);
}

const FmuApi fmu_api = {
    "Step Complete", {"Real", "Integer", "Boolean"}, "fmi2Reset", "GUID", "FMUstate",
    0x464d5553u /* "FMUS" */, 0, 0, send2
};

/* ------------------------------------------------------ common functions */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    return core_set_debug_logging(c, "fmi2SetDebugLogging", loggingOn, nCategories, categories);
}

/* 0 (logged) unless the instantiation can proceed. */
static int check_instantiation(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                               const fmi2CallbackFunctions *functions)
{
    char text[512];
    const char *name = instanceName ? instanceName : "(null)";
    if (!instanceName || !*instanceName) {
        send_log(functions, name, fmi2Error, "fmi2Instantiate: instanceName must be a non-empty string");
        return 0;
    }
    if (fmuType != fmi2CoSimulation) {
        snprintf(text, sizeof text, "%s: fmi2Instantiate: " MODEL_IDENTIFIER
                 " supports Co-Simulation only (fmuType = %d)", name, (int)fmuType);
        send_log(functions, name, fmi2Error, text);
        return 0;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        snprintf(text, sizeof text, "%s: fmi2Instantiate: wrong GUID %s, expected %s (the "
                 "modelDescription.xml does not belong to this binary)", name,
                 fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
        send_log(functions, name, fmi2Error, text);
        return 0;
    }
    return 1;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    ModelInstance *inst;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions)
        return NULL;
    if (!check_instantiation(instanceName, fmuType, fmuGUID, functions))
        return NULL;
    inst = core_new(sizeof *inst, instanceName);
    if (!inst) {
        send_log(functions, instanceName, fmi2Error, "fmi2Instantiate: out of memory");
        return NULL;
    }
    memcpy(&inst->callbacks, functions, sizeof inst->callbacks);   /* const fields in the 2.0 headers */
    core_start(inst, loggingOn, "fmi2Instantiate");
    return inst;
}

void fmi2FreeInstance(fmi2Component c) { core_free((ModelInstance *)c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    ModelInstance *inst = core_enter(c, "fmi2SetupExperiment", STATE_INSTANTIATED);
    (void)toleranceDefined;
    (void)tolerance;
    if (!inst || !core_setup_experiment(inst, startTime, stopTimeDefined, stopTime))
        return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    return core_enter_initialization(c, "fmi2EnterInitializationMode");
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    return core_exit_initialization(c, "fmi2ExitInitializationMode");
}

fmi2Status fmi2Terminate(fmi2Component c) { return core_terminate(c, "fmi2Terminate"); }

fmi2Status fmi2Reset(fmi2Component c) { return core_reset(c, "fmi2Reset"); }

/* ---------------------------------------------------------- value access */

static ModelInstance *enter_values(fmi2Component c, const char *function, int allowed,
                                   const fmi2ValueReference vr[], size_t nvr, const void *value)
{
    ModelInstance *inst = core_enter(c, function, allowed);
    if (inst && nvr > 0 && (!vr || !value)) {
        fmu_log(inst, fmi2Error, "%s is NULL but nvr = %lu", !vr ? "vr" : "value",
                (unsigned long)nvr);
        return NULL;
    }
    return inst;
}

static fmi2Status get_values(fmi2Component c, const char *function, VarType type,
                             const fmi2ValueReference vr[], size_t nvr, void *value)
{
    ModelInstance *inst = enter_values(c, function, GET_STATES, vr, nvr, value);
    return inst ? core_get(inst, type, vr, nvr, value) : fmi2Error;
}

static fmi2Status set_values(fmi2Component c, const char *function, VarType type,
                             const fmi2ValueReference vr[], size_t nvr, const void *value)
{
    ModelInstance *inst = enter_values(c, function, SET_STATES, vr, nvr, value);
    return inst ? core_set(inst, type, vr, nvr, value) : fmi2Error;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    return get_values(c, "fmi2GetReal", VAR_REAL, vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    return get_values(c, "fmi2GetInteger", VAR_INTEGER, vr, nvr, value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    return get_values(c, "fmi2GetBoolean", VAR_BOOLEAN, vr, nvr, value);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    (void)vr;
    (void)value;
    return core_no_variables(c, "fmi2GetString", GET_STATES, nvr, "String");
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    return set_values(c, "fmi2SetReal", VAR_REAL, vr, nvr, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    return set_values(c, "fmi2SetInteger", VAR_INTEGER, vr, nvr, value);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    return set_values(c, "fmi2SetBoolean", VAR_BOOLEAN, vr, nvr, value);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    (void)vr;
    (void)value;
    return core_no_variables(c, "fmi2SetString", SET_STATES, nvr, "String");
}

/* ------------------------------------------------------------ FMU states */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    return core_get_state(c, "fmi2GetFMUstate", FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    return core_set_state(c, "fmi2SetFMUstate", FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    return core_free_state(c, "fmi2FreeFMUstate", FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    return core_state_size(c, "fmi2SerializedFMUstateSize", FMUstate, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size)
{
    return core_serialize(c, "fmi2SerializeFMUstate", FMUstate, serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    return core_deserialize(c, "fmi2DeSerializeFMUstate", serializedState, size, FMUstate);
}

/* ----------------------------------------------------------- derivatives */

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown;
    (void)dvUnknown;
    return core_unsupported(c, "fmi2GetDirectionalDerivative",
                            "providesDirectionalDerivative = false");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    return core_unsupported(c, "fmi2SetRealInputDerivatives", "canInterpolateInputs = false");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    return core_unsupported(c, "fmi2GetRealOutputDerivatives", "maxOutputDerivativeOrder = 0");
}

/* ------------------------------------------------------------ stepping */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    ModelInstance *inst = core_enter(c, "fmi2DoStep", STATE_STEP_COMPLETE);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!inst || !core_check_step(inst, currentCommunicationPoint, communicationStepSize))
        return fmi2Error;
    return core_step(inst, currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    ModelInstance *inst = core_enter(c, "fmi2CancelStep", ANY_STATE);
    if (inst)
        fmu_log(inst, fmi2Error, "fmi2DoStep never returns fmi2Pending: nothing to cancel");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    ModelInstance *inst = core_enter(c, "fmi2GetStatus", GET_STATES);
    (void)value;
    if (!inst)
        return fmi2Error;
    fmu_log(inst, fmi2Discard, "status kind %d not available: fmi2DoStep never returns "
            "fmi2Pending", (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    ModelInstance *inst = core_enter(c, "fmi2GetRealStatus", GET_STATES);
    if (!inst)
        return fmi2Error;
    if (!value) {
        fmu_log(inst, fmi2Error, "value is NULL");
        return fmi2Error;
    }
    if (s == fmi2LastSuccessfulTime) {
        *value = inst->time;
        return fmi2OK;
    }
    fmu_log(inst, fmi2Discard, "status kind %d not available for Real", (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    ModelInstance *inst = core_enter(c, "fmi2GetIntegerStatus", GET_STATES);
    (void)value;
    if (!inst)
        return fmi2Error;
    fmu_log(inst, fmi2Discard, "status kind %d not available for Integer", (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    ModelInstance *inst = core_enter(c, "fmi2GetBooleanStatus", GET_STATES);
    if (!inst)
        return fmi2Error;
    if (!value) {
        fmu_log(inst, fmi2Error, "value is NULL");
        return fmi2Error;
    }
    if (s == fmi2Terminated) {
        *value = fmi2False; /* the FMU never asks to end the simulation */
        return fmi2OK;
    }
    fmu_log(inst, fmi2Discard, "status kind %d not available for Boolean", (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    ModelInstance *inst = core_enter(c, "fmi2GetStringStatus", GET_STATES);
    (void)value;
    if (!inst)
        return fmi2Error;
    fmu_log(inst, fmi2Discard, "status kind %d not available for String", (int)s);
    return fmi2Discard;
}
