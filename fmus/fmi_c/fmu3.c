/*
 * The FMI 3.0 Co-Simulation API, shared by all native units: the FMI 3.0 twin of fmu.c.
 *
 * A thin layer over the version-neutral core (fmu_core.c) that fmu.c uses too: it
 * translates the fmi3 arguments and statuses and calls the core (state machine, value
 * access, FMU states, logging); here are the FMI 3.0 logMessage callback and names.
 *
 * It runs the SAME model hooks (model_initialize, model_do_step, model_update_outputs,
 * model_state_size: see fmu.h) over the SAME generated unit_variables.h (Variables, the
 * value-reference table, the start values), so each model.c compiles unchanged into an
 * FMI 2.0 binary (fmu.c + model.c) and an FMI 3.0 binary (fmu3.c + model.c), as the
 * Reference FMUs do. fmu.h is included as is: model.c sees ModelInstance, fmi2Status and
 * fmu_log/fmu_check exactly as in the 2.0 build; the core logs through fmu3.c's
 * send3, over the FMI 3.0 logMessage callback, and maps fmi2Status to fmi3Status (same numbers, 0..4).
 *
 * Variables are scalar in both versions (vectors are expanded to x[1]..x[n], the same names
 * and value references as the 2.0 modelDescription): Real -> Float64, Integer -> Int32,
 * Boolean -> Boolean (stored as int in Variables, converted here).
 *
 * State machine (FMI 3.0 CS, no Event Mode, no early return, no clocks), as fmu.c:
 *   Instantiated -> fmi3EnterInitializationMode -> Initialization Mode
 *   -> fmi3ExitInitializationMode -> Step Mode (STATE_STEP_COMPLETE) -> fmi3Terminate
 *   -> Terminated; fmi3Reset from any state; a failing model hook -> the error state.
 * Parameters (variability fixed) are set before fmi3ExitInitializationMode only, inputs in
 * Instantiated, Initialization and Step Mode, outputs never; a rejected call returns
 * fmi3Error, logs why and changes nothing. Every other required function is present and
 * returns fmi3Error (or fmi3OK for an empty call on a type the unit has none of), naming
 * why in the log.
 */
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_core.h"
#include "fmi3Functions.h"

/* What model.c sees (ModelInstance, first member) plus the FMI 3.0 host callbacks. */
typedef struct {
    ModelInstance m;
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log_message;
} Instance3;

static fmi3Status status3(fmi2Status s) { return s <= fmi2Fatal ? (fmi3Status)s : fmi3Error; }

/* ---------------------------------------------------------------- logging */
static const char *category_of(fmi3Status status)
{
    switch (status) {
    case fmi3OK: return "logStatusOK";
    case fmi3Warning: return "logStatusWarning";
    case fmi3Discard: return "logStatusDiscard";
    case fmi3Error: return "logStatusError";
    default: return "logStatusFatal";
    }
}

static void send_log(fmi3LogMessageCallback log_message, fmi3InstanceEnvironment env,
                     fmi3Status status, const char *text)
{
    if (log_message)
        log_message(env, status, category_of(status), text);   /* not a printf format in 3.0 */
}

static void send3(ModelInstance *inst, fmi2Status status, const char *text)
{
    Instance3 *i3 = (Instance3 *)inst;
    send_log(i3->log_message, i3->environment, status3(status), text);
}

/* The independent variable "time" (FMI 3.0 requires one) is vr N_VARIABLES, the value
 * reference after the unit's own, so that those keep their FMI 2.0 numbers. Read-only. */
const FmuApi fmu_api = {
    "Step Mode", {"Float64", "Int32", "Boolean"}, "fmi3Reset", "instantiationToken", "FMUState",
    0x464d5533u /* "FMU3" */, 1, 1, send3
};

/* ---------------------------------------------------------- state machine */

/* A required function this FMU does not support: fmi3Error with the reason. */
static fmi3Status unsupported(fmi3Instance instance, const char *function, const char *why)
{
    return status3(core_unsupported(instance, function, why));
}

/* Get/Set of a type the unit has no variables of: fine when empty, an error otherwise. */
static fmi3Status no_variables(fmi3Instance instance, const char *function, int allowed, size_t nvr,
                               const char *type)
{
    return status3(core_no_variables(instance, function, allowed, nvr, type));
}

/* ------------------------------------------------------ common functions */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    return status3(core_set_debug_logging(instance, "fmi3SetDebugLogging", loggingOn, nCategories,
                                          categories));
}

static int check_instantiation(const char *name, fmi3String token, fmi3Boolean eventModeUsed,
                               fmi3InstanceEnvironment env, fmi3LogMessageCallback log_message)
{
    char text[512];
    if (!*name) {
        send_log(log_message, env, fmi3Error,
                 "fmi3InstantiateCoSimulation: instanceName must be a non-empty string");
        return 0;
    }
    if (!token || strcmp(token, MODEL_GUID) != 0) {
        snprintf(text, sizeof text, "%s: fmi3InstantiateCoSimulation: wrong instantiationToken "
                 "%s, expected %s (the modelDescription.xml does not belong to this binary)",
                 name, token ? token : "(null)", MODEL_GUID);
        send_log(log_message, env, fmi3Error, text);
        return 0;
    }
    if (eventModeUsed) {
        snprintf(text, sizeof text, "%s: fmi3InstantiateCoSimulation: eventModeUsed = true, but "
                 MODEL_IDENTIFIER " has no Event Mode (hasEventMode = false)", name);
        send_log(log_message, env, fmi3Error, text);
        return 0;
    }
    return 1;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    Instance3 *i3;
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed;   /* allowed, never used: fmi3DoStep always completes the step */
    (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;
    if (!instanceName || !check_instantiation(instanceName, instantiationToken, eventModeUsed,
                                              instanceEnvironment, logMessage))
        return NULL;
    i3 = (Instance3 *)core_new(sizeof *i3, instanceName);
    if (!i3) {
        send_log(logMessage, instanceEnvironment, fmi3Error, "fmi3InstantiateCoSimulation: out of memory");
        return NULL;
    }
    i3->environment = instanceEnvironment;
    i3->log_message = logMessage;
    core_start(&i3->m, loggingOn, "fmi3InstantiateCoSimulation");
    return i3;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn;
    send_log(logMessage, instanceEnvironment, fmi3Error, "fmi3InstantiateModelExchange: "
             MODEL_IDENTIFIER " supports Co-Simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName,
                                               fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    send_log(logMessage, instanceEnvironment, fmi3Error, "fmi3InstantiateScheduledExecution: "
             MODEL_IDENTIFIER " supports Co-Simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { core_free((ModelInstance *)instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    const char *function = "fmi3EnterInitializationMode";
    ModelInstance *inst = core_enter(instance, function, STATE_INSTANTIATED);
    (void)toleranceDefined;
    (void)tolerance;
    if (!inst || !core_setup_experiment(inst, startTime, stopTimeDefined, stopTime))
        return fmi3Error;
    return status3(core_enter_initialization(inst, function));
}

/* eventModeUsed = false: straight into Step Mode */
fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    return status3(core_exit_initialization(instance, "fmi3ExitInitializationMode"));
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterEventMode", "hasEventMode = false");
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    return status3(core_terminate(instance, "fmi3Terminate"));
}

fmi3Status fmi3Reset(fmi3Instance instance) { return status3(core_reset(instance, "fmi3Reset")); }

/* ---------------------------------------------------------- value access */

/* Every variable is a scalar: nValues must equal nValueReferences. */
static ModelInstance *enter_values(fmi3Instance instance, const char *function, int allowed,
                                   const fmi3ValueReference vr[], size_t nvr, const void *value,
                                   size_t nValues)
{
    ModelInstance *inst = core_enter(instance, function, allowed);
    if (!inst)
        return NULL;
    if (nvr > 0 && (!vr || !value)) {
        fmu_log(inst, fmi2Error, "%s is NULL but nValueReferences = %lu", !vr ? "valueReferences" : "values",
                (unsigned long)nvr);
        return NULL;
    }
    if (nValues != nvr) {
        fmu_log(inst, fmi2Error, "nValues = %lu, expected %lu (every variable is a scalar)",
                (unsigned long)nValues, (unsigned long)nvr);
        return NULL;
    }
    return inst;
}

static fmi3Status get_values(fmi3Instance instance, const char *function, VarType type,
                             const fmi3ValueReference vr[], size_t nvr, void *value, size_t nValues)
{
    ModelInstance *inst = enter_values(instance, function, GET_STATES, vr, nvr, value, nValues);
    return inst ? status3(core_get(inst, type, vr, nvr, value)) : fmi3Error;
}

static fmi3Status set_values(fmi3Instance instance, const char *function, VarType type,
                             const fmi3ValueReference vr[], size_t nvr, const void *value,
                             size_t nValues)
{
    ModelInstance *inst = enter_values(instance, function, SET_STATES, vr, nvr, value, nValues);
    return inst ? status3(core_set(inst, type, vr, nvr, value)) : fmi3Error;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues)
{
    return get_values(instance, "fmi3GetFloat64", VAR_REAL, valueReferences, nValueReferences,
                      values, nValues);
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Int32 values[], size_t nValues)
{
    return get_values(instance, "fmi3GetInt32", VAR_INTEGER, valueReferences, nValueReferences,
                      values, nValues);
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Boolean values[], size_t nValues)
{
    return get_values(instance, "fmi3GetBoolean", VAR_BOOLEAN, valueReferences, nValueReferences,
                      values, nValues);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues)
{
    return set_values(instance, "fmi3SetFloat64", VAR_REAL, valueReferences, nValueReferences,
                      values, nValues);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Int32 values[], size_t nValues)
{
    return set_values(instance, "fmi3SetInt32", VAR_INTEGER, valueReferences, nValueReferences,
                      values, nValues);
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Boolean values[], size_t nValues)
{
    return set_values(instance, "fmi3SetBoolean", VAR_BOOLEAN, valueReferences, nValueReferences,
                      values, nValues);
}

/* The types no native unit has: an empty call is fine, any value reference is unknown. */
#define NO_GET(Name, T)                                                                           \
    fmi3Status fmi3Get##Name(fmi3Instance instance, const fmi3ValueReference valueReferences[],  \
                             size_t nValueReferences, T values[], size_t nValues)                 \
    {                                                                                              \
        (void)valueReferences; (void)values; (void)nValues;                                       \
        return no_variables(instance, "fmi3Get" #Name, GET_STATES, nValueReferences, #Name);      \
    }
#define NO_SET(Name, T)                                                                           \
    fmi3Status fmi3Set##Name(fmi3Instance instance, const fmi3ValueReference valueReferences[],  \
                             size_t nValueReferences, const T values[], size_t nValues)           \
    {                                                                                              \
        (void)valueReferences; (void)values; (void)nValues;                                       \
        return no_variables(instance, "fmi3Set" #Name, SET_STATES, nValueReferences, #Name);      \
    }
#define NO_TYPE(Name, T) NO_GET(Name, T) NO_SET(Name, T)

NO_TYPE(Float32, fmi3Float32)
NO_TYPE(Int8, fmi3Int8)
NO_TYPE(UInt8, fmi3UInt8)
NO_TYPE(Int16, fmi3Int16)
NO_TYPE(UInt16, fmi3UInt16)
NO_TYPE(UInt32, fmi3UInt32)
NO_TYPE(Int64, fmi3Int64)
NO_TYPE(UInt64, fmi3UInt64)
NO_TYPE(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[],
                         size_t nValues)
{
    (void)valueReferences; (void)valueSizes; (void)values; (void)nValues;
    return no_variables(instance, "fmi3GetBinary", GET_STATES, nValueReferences, "Binary");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues)
{
    (void)valueReferences; (void)valueSizes; (void)values; (void)nValues;
    return no_variables(instance, "fmi3SetBinary", SET_STATES, nValueReferences, "Binary");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[])
{
    (void)valueReferences; (void)values;
    return no_variables(instance, "fmi3GetClock", GET_STATES, nValueReferences, "Clock");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[])
{
    (void)valueReferences; (void)values;
    return no_variables(instance, "fmi3SetClock", SET_STATES, nValueReferences, "Clock");
}

/* ------------------------------------------------------------ dependencies */

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    (void)valueReference; (void)nDependencies;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies",
                       "the dependencies are in the modelDescription's ModelStructure");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t nDependencies)
{
    (void)dependent; (void)elementIndicesOfDependent; (void)independents;
    (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies",
                       "the dependencies are in the modelDescription's ModelStructure");
}

/* ------------------------------------------------------------ FMU states */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    return status3(core_get_state(instance, "fmi3GetFMUState", FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    return status3(core_set_state(instance, "fmi3SetFMUState", FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    return status3(core_free_state(instance, "fmi3FreeFMUState", FMUState));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size)
{
    return status3(core_state_size(instance, "fmi3SerializedFMUStateSize", FMUState, size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size)
{
    return status3(core_serialize(instance, "fmi3SerializeFMUState", FMUState, serializedState,
                                  size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState)
{
    return status3(core_deserialize(instance, "fmi3DeserializeFMUState", serializedState, size,
                                    FMUState));
}

/* ----------------------------------------------------------- derivatives */

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return unsupported(instance, "fmi3GetDirectionalDerivative",
                       "providesDirectionalDerivatives = false");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return unsupported(instance, "fmi3GetAdjointDerivative", "providesAdjointDerivatives = false");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetOutputDerivatives", "maxOutputDerivativeOrder = 0");
}

/* ------------------------------------- configuration, clocks, discrete states */

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterConfigurationMode", "no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3ExitConfigurationMode", "no structural parameters");
}

#define NO_CLOCKS "no clocks"

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[])
{
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return unsupported(instance, "fmi3GetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3GetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[])
{
    (void)valueReferences; (void)nValueReferences; (void)intervals;
    return unsupported(instance, "fmi3SetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[])
{
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return unsupported(instance, "fmi3SetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EvaluateDiscreteStates", "hasEventMode = false");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime)
{
    (void)discreteStatesNeedUpdate; (void)terminateSimulation;
    (void)nominalsOfContinuousStatesChanged; (void)valuesOfContinuousStatesChanged;
    (void)nextEventTimeDefined; (void)nextEventTime;
    return unsupported(instance, "fmi3UpdateDiscreteStates", "hasEventMode = false");
}

/* ------------------------------------------- Model Exchange, Scheduled Execution */

#define CS_ONLY "Co-Simulation only"

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterContinuousTimeMode", CS_ONLY);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return unsupported(instance, "fmi3CompletedIntegratorStep", CS_ONLY);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    (void)time;
    return unsupported(instance, "fmi3SetTime", CS_ONLY);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(instance, "fmi3SetContinuousStates", CS_ONLY);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates)
{
    (void)derivatives; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStateDerivatives", CS_ONLY);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators)
{
    (void)eventIndicators; (void)nEventIndicators;
    return unsupported(instance, "fmi3GetEventIndicators", CS_ONLY);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStates", CS_ONLY);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates)
{
    (void)nominals; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNominalsOfContinuousStates", CS_ONLY);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    (void)nEventIndicators;
    return unsupported(instance, "fmi3GetNumberOfEventIndicators", CS_ONLY);
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNumberOfContinuousStates", CS_ONLY);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    (void)clockReference; (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition", CS_ONLY);
}

/* ------------------------------------------------------------ stepping */

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterStepMode",
                       "no Event Mode: fmi3ExitInitializationMode enters Step Mode");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    fmi3Status status;
    ModelInstance *inst = core_enter(instance, "fmi3DoStep", STATE_STEP_COMPLETE);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!inst)
        return fmi3Error;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime) {
        fmu_log(inst, fmi2Error, "an out-argument (eventHandlingNeeded, terminateSimulation, "
                "earlyReturn, lastSuccessfulTime) is NULL");
        return fmi3Error;
    }
    if (!core_check_step(inst, currentCommunicationPoint, communicationStepSize))
        return fmi3Error;
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    status = status3(core_step(inst, currentCommunicationPoint, communicationStepSize));
    *lastSuccessfulTime = inst->time;
    return status;
}
