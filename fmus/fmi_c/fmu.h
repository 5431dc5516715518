/*
 * Shared FMI 2.0 Co-Simulation layer of the native units (Reference-FMUs style).
 *
 * fmu.c implements the whole fmi2* API once (fmu3.c the fmi3* API), both over the
 * version-neutral core fmu_core.c: instantiation, the state machine,
 * value access by value reference, FMU state snapshots and logging. Each unit
 * adds one model.c with the maths only, implementing the three items below
 * marked "model.c provides". The unit's variables live in `Variables`, a struct
 * generated from fmus/<role>/<Name>/unit.yaml into unit_variables.h by
 * fmus/builder/native.py, together with the GUID and the value-reference table.
 *
 * Call sequence seen by model.c:
 *   model_initialize(inst)  in Initialization Mode when an output is read after
 *                           a value was set, and once more in
 *                           fmi2ExitInitializationMode. Validates parameters
 *                           (log with fmu_check/fmu_log and return fmi2Error),
 *                           sets the initial internal state and outputs from
 *                           parameters and inputs. Must be idempotent.
 *   model_do_step(inst, t, h)  advances from t to t + h with the inputs held
 *                           (zero-order hold) and sets the outputs at t + h.
 *   model_update_outputs(inst)  in Step Complete, before a value is read after an
 *                           input was set: recomputes the outputs that depend
 *                           directly on the inputs (direct feedthrough) at the
 *                           current time, without advancing the state. May do
 *                           nothing.
 * An error return of either moves the instance to the error state (only Get*,
 * Get/SetFMUstate, Reset and FreeInstance are allowed then).
 */
#ifndef FMU_H
#define FMU_H

#include <stddef.h>
/* The standard FMI 2.0 header (types, and the fmi2* prototypes with their export
 * attribute): fmpy's copy, fmus/builder/native.py: fmi_include_dir, the one set the
 * Python units' front end (fmus/fmi_python/export_shim.c) is compiled against too. */
#include "fmi2Functions.h"

typedef enum { VAR_REAL, VAR_INTEGER, VAR_BOOLEAN } VarType;
typedef enum { CAUS_PARAMETER, CAUS_INPUT, CAUS_OUTPUT, CAUS_LOCAL } Causality;

/* One row of the value-reference table: variable_table[vr]. */
typedef struct {
    VarType type;
    Causality causality;
    size_t offset;      /* byte offset of the scalar in Variables */
    const char *name;   /* FMI name, e.g. "x_M[2]" */
} VariableInfo;

/* Generated: Variables, MODEL_IDENTIFIER, MODEL_GUID, N_VARIABLES, SIZE_<name>,
 * variable_table[], variables_set_defaults(). */
#include "unit_variables.h"

typedef enum {
    STATE_INSTANTIATED = 1 << 0,
    STATE_INITIALIZATION = 1 << 1,
    STATE_STEP_COMPLETE = 1 << 2,
    STATE_TERMINATED = 1 << 3,
    STATE_ERROR = 1 << 4
} FmuState;

typedef struct ModelInstance {
    char *instance_name;
    fmi2CallbackFunctions callbacks;
    int logging_on;
    const char *function;       /* the fmi2 function being executed, named in messages */
    /* the FMU state proper (what fmi2GetFMUstate copies) */
    FmuState state;
    double start_time;
    double stop_time;
    int stop_time_defined;
    double time;                /* current communication point */
    int dirty;                  /* a value was set since the outputs were computed */
    Variables v;
    void *model;                /* model_state_size bytes, private to model.c */
} ModelInstance;

/* ---- model.c provides ---- */
extern const size_t model_state_size;
fmi2Status model_initialize(ModelInstance *inst);
fmi2Status model_do_step(ModelInstance *inst, double t, double h);
void model_update_outputs(ModelInstance *inst);

/* ---- fmu_core.c provides to model.c ---- */
#if defined(__GNUC__)
#define FMU_PRINTF(a, b) __attribute__((format(printf, a, b)))
#else
#define FMU_PRINTF(a, b)
#endif

/* Log through the host's logger: "<instance>: <fmi2 function>: <message>".
 * fmi2Error and fmi2Warning messages are always sent, others only when debug
 * logging is on. */
void fmu_log(ModelInstance *inst, fmi2Status status, const char *fmt, ...) FMU_PRINTF(3, 4);

/* Returns ok; when !ok logs the message as an error. For parameter checks:
 *   ok &= fmu_check(inst, M > 0, "parameter M[%d] = %g must be > 0", i + 1, M); */
int fmu_check(ModelInstance *inst, int ok, const char *fmt, ...) FMU_PRINTF(3, 4);

#endif /* FMU_H */
