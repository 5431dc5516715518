/*
 * The FMI-version-neutral core of the native units' FMI layers (Reference-FMUs style).
 *
 * fmu_core.c holds everything that does not depend on the FMI version: the instance
 * life cycle and state machine, value-reference/type/causality checks, variable access,
 * FMU-state snapshots and their serialization, and logging (fmu_log/fmu_check of fmu.h).
 * The two API files translate arguments and statuses and call it: fmu.c (FMI 2.0) and
 * fmu3.c (FMI 3.0). Each defines `fmu_api`, the few version-specific names and the
 * version-neutral log callback. Core functions return fmi2Status (fmu.h's status type;
 * fmu3.c maps it to fmi3Status, same numbers).
 */
#ifndef FMU_CORE_H
#define FMU_CORE_H

#include "fmu.h"

typedef struct {
    const char *step_state;      /* name of STATE_STEP_COMPLETE: "Step Complete" / "Step Mode" */
    const char *type_names[3];   /* names of VAR_REAL, VAR_INTEGER, VAR_BOOLEAN */
    const char *reset_function;  /* "fmi2Reset" / "fmi3Reset" */
    const char *token_name;      /* "GUID" / "instantiationToken" */
    const char *state_arg;       /* "FMUstate" / "FMUState" */
    unsigned int snapshot_magic;
    int has_time_vr;             /* vr N_VARIABLES is the read-only Real "time" */
    int c_bool_booleans;         /* Boolean values are C bool (else int) */
    /* Sends a formatted message (already "<instance>: <function>: ...") to the host. */
    void (*send)(ModelInstance *inst, fmi2Status status, const char *text);
} FmuApi;

extern const FmuApi fmu_api;   /* defined by the API file (fmu.c or fmu3.c) */

#define ANY_STATE (STATE_INSTANTIATED | STATE_INITIALIZATION | STATE_STEP_COMPLETE | \
                   STATE_TERMINATED | STATE_ERROR)
#define GET_STATES (STATE_INITIALIZATION | STATE_STEP_COMPLETE | STATE_TERMINATED | STATE_ERROR)
#define SET_STATES (STATE_INSTANTIATED | STATE_INITIALIZATION | STATE_STEP_COMPLETE)

/* life cycle */
ModelInstance *core_new(size_t size, const char *name);
void core_start(ModelInstance *inst, int logging_on, const char *function);
void core_free(ModelInstance *inst);

/* state machine: entry check (NULL when rejected, logged), transitions */
ModelInstance *core_enter(void *c, const char *function, int allowed);
fmi2Status core_set_debug_logging(void *c, const char *function, int logging_on,
                                  size_t n_categories, const void *categories);
int core_setup_experiment(ModelInstance *inst, double start, int stop_defined, double stop);
fmi2Status core_enter_initialization(void *c, const char *function);
fmi2Status core_exit_initialization(void *c, const char *function);
fmi2Status core_terminate(void *c, const char *function);
fmi2Status core_reset(void *c, const char *function);
int core_check_step(ModelInstance *inst, double t, double h);
fmi2Status core_step(ModelInstance *inst, double t, double h);
fmi2Status core_unsupported(void *c, const char *function, const char *why);
fmi2Status core_no_variables(void *c, const char *function, int allowed, size_t nvr,
                             const char *type);

/* variable access, after core_enter and the API's argument checks */
fmi2Status core_get(ModelInstance *inst, VarType type, const unsigned int vr[], size_t nvr,
                    void *value);
fmi2Status core_set(ModelInstance *inst, VarType type, const unsigned int vr[], size_t nvr,
                    const void *value);

/* FMU states */
fmi2Status core_get_state(void *c, const char *function, void **state);
fmi2Status core_set_state(void *c, const char *function, const void *state);
fmi2Status core_free_state(void *c, const char *function, void **state);
fmi2Status core_state_size(void *c, const char *function, const void *state, size_t *size);
fmi2Status core_serialize(void *c, const char *function, const void *state, void *buffer,
                          size_t size);
fmi2Status core_deserialize(void *c, const char *function, const void *buffer, size_t size,
                            void **state);

#endif /* FMU_CORE_H */
