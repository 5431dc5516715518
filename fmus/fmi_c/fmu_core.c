/*
 * The FMI-version-neutral core shared by fmu.c (FMI 2.0) and fmu3.c (FMI 3.0). See fmu_core.h.
 *
 * Rules enforced (both versions' CS state machine):
 *   - parameters (variability fixed) can be set only before ExitInitializationMode,
 *     inputs in Instantiated, Initialization Mode and Step Complete/Step Mode, outputs never;
 *   - values are read in Initialization Mode (outputs computed on demand by
 *     model_initialize), Step Complete (direct-feedthrough outputs refreshed by
 *     model_update_outputs after an input was set), Terminated and Error;
 *   - a rejected call logs why, returns an error and leaves the instance unchanged; a
 *     failing model_initialize / model_do_step moves it to the error state.
 * FMU states are a memcpy of the instance's state, the Variables and the model's private
 * state; serialization is that snapshot prefixed with a magic number and the GUID (the
 * instantiation token in 3.0), checked on de-serialization.
 */
#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define UNIT_VARIABLES_IMPLEMENTATION
#include "fmu_core.h"

#define GUID_CAPACITY 64

typedef struct {
    unsigned int magic;
    char guid[GUID_CAPACITY];
    FmuState state;
    double start_time;
    double stop_time;
    int stop_time_defined;
    double time;
    int dirty;
    Variables v;
    unsigned char model[]; /* model_state_size bytes */
} Snapshot;

#define SNAPSHOT_SIZE (sizeof(Snapshot) + model_state_size)
#define MODEL_SIZE (model_state_size ? model_state_size : 1)

/* ---------------------------------------------------------------- logging */

static void vlog(ModelInstance *inst, fmi2Status status, const char *fmt, va_list ap)
{
    char text[1024];
    int n;
    if (status < fmi2Warning && !inst->logging_on)
        return;
    n = snprintf(text, sizeof text, "%s: %s: ", inst->instance_name,
                 inst->function ? inst->function : "?");
    if (n < 0 || (size_t)n >= sizeof text)
        n = 0;
    vsnprintf(text + n, sizeof text - (size_t)n, fmt, ap);
    fmu_api.send(inst, status, text);
}

void fmu_log(ModelInstance *inst, fmi2Status status, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(inst, status, fmt, ap);
    va_end(ap);
}

int fmu_check(ModelInstance *inst, int ok, const char *fmt, ...)
{
    va_list ap;
    if (!ok) {
        va_start(ap, fmt);
        vlog(inst, fmi2Error, fmt, ap);
        va_end(ap);
    }
    return ok;
}

/* ------------------------------------------------------------ life cycle */

static void set_initial_state(ModelInstance *inst)
{
    inst->state = STATE_INSTANTIATED;
    inst->start_time = 0.0;
    inst->stop_time = 0.0;
    inst->stop_time_defined = 0;
    inst->time = 0.0;
    inst->dirty = 1;
    variables_set_defaults(&inst->v);
    memset(inst->model, 0, MODEL_SIZE);
}

/* A zeroed instance of `size` bytes (ModelInstance first) named `name`, or NULL (out of memory). */
ModelInstance *core_new(size_t size, const char *name)
{
    size_t len = strlen(name);
    ModelInstance *inst = (ModelInstance *)calloc(1, size);
    if (inst) {
        inst->instance_name = (char *)malloc(len + 1);
        inst->model = calloc(1, MODEL_SIZE);
    }
    if (!inst || !inst->instance_name || !inst->model) {
        if (inst)
            core_free(inst);
        return NULL;
    }
    memcpy(inst->instance_name, name, len + 1);
    return inst;
}

/* Once the API has stored its callbacks: initial state, and the "instantiated" message. */
void core_start(ModelInstance *inst, int logging_on, const char *function)
{
    inst->logging_on = logging_on ? 1 : 0;
    set_initial_state(inst);
    inst->function = function;
    fmu_log(inst, fmi2OK, "instantiated " MODEL_IDENTIFIER " %s", MODEL_GUID);
}

void core_free(ModelInstance *inst)
{
    if (!inst)
        return;
    free(inst->model);
    free(inst->instance_name);
    free(inst);
}

/* ---------------------------------------------------------- state machine */

static const char *state_name(FmuState s)
{
    switch (s) {
    case STATE_INSTANTIATED: return "Instantiated";
    case STATE_INITIALIZATION: return "Initialization Mode";
    case STATE_STEP_COMPLETE: return fmu_api.step_state;
    case STATE_TERMINATED: return "Terminated";
    default: return "Error";
    }
}

/* Entry of every API function that takes an instance: null check, name for messages, state check. */
ModelInstance *core_enter(void *c, const char *function, int allowed)
{
    ModelInstance *inst = (ModelInstance *)c;
    if (!inst)
        return NULL;
    inst->function = function;
    if (!(inst->state & allowed)) {
        fmu_log(inst, fmi2Error, "not allowed in state %s", state_name(inst->state));
        return NULL;
    }
    return inst;
}

static fmi2Status run_initialize(ModelInstance *inst)
{
    fmi2Status status = model_initialize(inst);
    if (status <= fmi2Warning)
        inst->dirty = 0;
    return status;
}

fmi2Status core_set_debug_logging(void *c, const char *function, int logging_on,
                                  size_t n_categories, const void *categories)
{
    ModelInstance *inst = core_enter(c, function, ANY_STATE);
    if (!inst)
        return fmi2Error;
    if (n_categories > 0 && !categories) {
        fmu_log(inst, fmi2Error, "categories is NULL but nCategories = %lu",
                (unsigned long)n_categories);
        return fmi2Error;
    }
    inst->logging_on = logging_on ? 1 : 0;
    return fmi2OK;
}

/* Validates and stores the experiment; 0 (logged) when invalid. */
int core_setup_experiment(ModelInstance *inst, double start, int stop_defined, double stop)
{
    if (!isfinite(start) || (stop_defined && !(stop >= start))) {
        fmu_log(inst, fmi2Error, "invalid experiment: startTime = %g, stopTime = %g", start, stop);
        return 0;
    }
    inst->start_time = start;
    inst->time = start;
    inst->stop_time_defined = stop_defined ? 1 : 0;
    inst->stop_time = stop;
    return 1;
}

fmi2Status core_enter_initialization(void *c, const char *function)
{
    ModelInstance *inst = core_enter(c, function, STATE_INSTANTIATED);
    if (!inst)
        return fmi2Error;
    inst->state = STATE_INITIALIZATION;
    inst->dirty = 1;
    return fmi2OK;
}

fmi2Status core_exit_initialization(void *c, const char *function)
{
    fmi2Status status;
    ModelInstance *inst = core_enter(c, function, STATE_INITIALIZATION);
    if (!inst)
        return fmi2Error;
    status = run_initialize(inst);
    if (status > fmi2Warning) {
        inst->state = STATE_ERROR;
        return status;
    }
    inst->time = inst->start_time;
    inst->state = STATE_STEP_COMPLETE;
    return status;
}

fmi2Status core_terminate(void *c, const char *function)
{
    ModelInstance *inst = core_enter(c, function, STATE_STEP_COMPLETE);
    if (!inst)
        return fmi2Error;
    inst->state = STATE_TERMINATED;
    return fmi2OK;
}

fmi2Status core_reset(void *c, const char *function)
{
    ModelInstance *inst = core_enter(c, function, ANY_STATE);
    if (!inst)
        return fmi2Error;
    set_initial_state(inst);
    return fmi2OK;
}

/* 0 (logged) unless t is finite and h finite and > 0. */
int core_check_step(ModelInstance *inst, double t, double h)
{
    if (!isfinite(t) || !(h > 0) || !isfinite(h)) {
        fmu_log(inst, fmi2Error, "invalid step: currentCommunicationPoint = %g, "
                "communicationStepSize = %g (must be > 0)", t, h);
        return 0;
    }
    return 1;
}

/* Advances a checked step from t to t + h; an error moves the instance to the error state. */
fmi2Status core_step(ModelInstance *inst, double t, double h)
{
    fmi2Status status = model_do_step(inst, t, h);
    if (status > fmi2Warning) {
        inst->state = STATE_ERROR;
        return status;
    }
    inst->time = t + h;
    inst->dirty = 0;
    return status;
}

/* A function this FMU does not support: an error with the reason. */
fmi2Status core_unsupported(void *c, const char *function, const char *why)
{
    ModelInstance *inst = core_enter(c, function, ANY_STATE);
    if (inst)
        fmu_log(inst, fmi2Error, "not supported (%s)", why);
    return fmi2Error;
}

/* Get/Set of a type the unit has no variables of: fine when empty, an error otherwise. */
fmi2Status core_no_variables(void *c, const char *function, int allowed, size_t nvr,
                             const char *type)
{
    ModelInstance *inst = core_enter(c, function, allowed);
    if (!inst)
        return fmi2Error;
    if (nvr == 0)
        return fmi2OK;
    fmu_log(inst, fmi2Error, "this FMU has no %s variables", type);
    return fmi2Error;
}

/* ---------------------------------------------------------- value access */

static const char *causality_name(Causality c)
{
    switch (c) {
    case CAUS_PARAMETER: return "parameter";
    case CAUS_INPUT: return "input";
    case CAUS_OUTPUT: return "output";
    default: return "local";
    }
}

static int is_time(unsigned int vr) { return fmu_api.has_time_vr && vr == N_VARIABLES; }

/* Checks that a vr exists and has the type the function accesses. */
static int check_vr(ModelInstance *inst, unsigned int vr, VarType type)
{
    if (vr >= N_VARIABLES) {
        fmu_log(inst, fmi2Error, "unknown value reference %u (this FMU has %d variables)", vr,
                N_VARIABLES);
        return 0;
    }
    if (variable_table[vr].type != type) {
        fmu_log(inst, fmi2Error, "variable '%s' (vr %u) is %s, not %s", variable_table[vr].name,
                vr, fmu_api.type_names[variable_table[vr].type], fmu_api.type_names[type]);
        return 0;
    }
    return 1;
}

static void *address_of(ModelInstance *inst, unsigned int vr)
{
    return is_time(vr) ? (void *)&inst->time : (char *)&inst->v + variable_table[vr].offset;
}

/* Outputs up to date before a read: model_initialize or model_update_outputs when dirty. */
static fmi2Status refresh(ModelInstance *inst)
{
    if (inst->dirty && inst->state == STATE_INITIALIZATION)
        return run_initialize(inst);
    if (inst->dirty && inst->state == STATE_STEP_COMPLETE) {
        model_update_outputs(inst);
        inst->dirty = 0;
    }
    return fmi2OK;
}

static void read_value(const void *src, VarType type, void *value, size_t k)
{
    if (type == VAR_REAL)
        ((double *)value)[k] = *(const double *)src;
    else if (type == VAR_BOOLEAN && fmu_api.c_bool_booleans)
        ((bool *)value)[k] = *(const int *)src != 0;
    else
        ((int *)value)[k] = *(const int *)src;
}

fmi2Status core_get(ModelInstance *inst, VarType type, const unsigned int vr[], size_t nvr,
                    void *value)
{
    size_t k;
    fmi2Status status;
    for (k = 0; k < nvr; k++)
        if (!(type == VAR_REAL && is_time(vr[k])) && !check_vr(inst, vr[k], type))
            return fmi2Error;
    status = refresh(inst);
    if (status > fmi2Warning)
        return status;
    for (k = 0; k < nvr; k++)
        read_value(address_of(inst, vr[k]), type, value, k);
    return fmi2OK;
}

static int check_settable(ModelInstance *inst, unsigned int vr, VarType type, double real)
{
    const VariableInfo *info;
    if (is_time(vr)) {
        fmu_log(inst, fmi2Error, "'time' (vr %u) is the independent variable and cannot be set",
                vr);
        return 0;
    }
    if (!check_vr(inst, vr, type))
        return 0;
    info = &variable_table[vr];
    if (info->causality == CAUS_OUTPUT || info->causality == CAUS_LOCAL) {
        fmu_log(inst, fmi2Error, "variable '%s' (vr %u) is an %s and cannot be set", info->name,
                vr, causality_name(info->causality));
        return 0;
    }
    if (info->causality == CAUS_PARAMETER && inst->state == STATE_STEP_COMPLETE) {
        fmu_log(inst, fmi2Error, "parameter '%s' (vr %u) is fixed and cannot be set after "
                "initialization (call %s first)", info->name, vr, fmu_api.reset_function);
        return 0;
    }
    if (type == VAR_REAL && !isfinite(real)) {
        fmu_log(inst, fmi2Error, "value %g for '%s' (vr %u) is not finite", real, info->name, vr);
        return 0;
    }
    return 1;
}

static void write_value(void *dst, VarType type, const void *value, size_t k)
{
    if (type == VAR_REAL)
        *(double *)dst = ((const double *)value)[k];
    else if (type == VAR_INTEGER)
        *(int *)dst = ((const int *)value)[k];
    else if (fmu_api.c_bool_booleans)
        *(int *)dst = ((const bool *)value)[k] ? 1 : 0;
    else
        *(int *)dst = ((const int *)value)[k] ? 1 : 0;
}

fmi2Status core_set(ModelInstance *inst, VarType type, const unsigned int vr[], size_t nvr,
                    const void *value)
{
    size_t k;
    /* validate everything first: a rejected call changes nothing */
    for (k = 0; k < nvr; k++)
        if (!check_settable(inst, vr[k], type, type == VAR_REAL ? ((const double *)value)[k] : 0.0))
            return fmi2Error;
    for (k = 0; k < nvr; k++)
        write_value(address_of(inst, vr[k]), type, value, k);
    if (nvr > 0)
        inst->dirty = 1;
    return fmi2OK;
}

/* ------------------------------------------------------------ FMU states */

static void take_snapshot(const ModelInstance *inst, Snapshot *s)
{
    s->magic = fmu_api.snapshot_magic;
    strncpy(s->guid, MODEL_GUID, GUID_CAPACITY - 1);
    s->guid[GUID_CAPACITY - 1] = '\0';
    s->state = inst->state;
    s->start_time = inst->start_time;
    s->stop_time = inst->stop_time;
    s->stop_time_defined = inst->stop_time_defined;
    s->time = inst->time;
    s->dirty = inst->dirty;
    s->v = inst->v;
    memcpy(s->model, inst->model, model_state_size);
}

static void restore_snapshot(ModelInstance *inst, const Snapshot *s)
{
    inst->state = s->state;
    inst->start_time = s->start_time;
    inst->stop_time = s->stop_time;
    inst->stop_time_defined = s->stop_time_defined;
    inst->time = s->time;
    inst->dirty = s->dirty;
    inst->v = s->v;
    memcpy(inst->model, s->model, model_state_size);
}

static int valid_snapshot(ModelInstance *inst, const Snapshot *s)
{
    if (s->magic != fmu_api.snapshot_magic || strncmp(s->guid, MODEL_GUID, GUID_CAPACITY) != 0) {
        fmu_log(inst, fmi2Error, "the FMU state was not taken from a " MODEL_IDENTIFIER
                " instance with %s " MODEL_GUID, fmu_api.token_name);
        return 0;
    }
    return 1;
}

static ModelInstance *enter_with(void *c, const char *function, const void *arg, const char *name)
{
    ModelInstance *inst = core_enter(c, function, ANY_STATE);
    if (inst && !arg) {
        fmu_log(inst, fmi2Error, "%s is NULL", name);
        return NULL;
    }
    return inst;
}

fmi2Status core_get_state(void *c, const char *function, void **state)
{
    ModelInstance *inst = enter_with(c, function, state, fmu_api.state_arg);
    if (!inst)
        return fmi2Error;
    if (!*state) {
        *state = calloc(1, SNAPSHOT_SIZE);
        if (!*state) {
            fmu_log(inst, fmi2Error, "out of memory");
            return fmi2Error;
        }
    } else if (!valid_snapshot(inst, (const Snapshot *)*state)) {
        return fmi2Error;
    }
    take_snapshot(inst, (Snapshot *)*state);
    return fmi2OK;
}

fmi2Status core_set_state(void *c, const char *function, const void *state)
{
    ModelInstance *inst = enter_with(c, function, state, fmu_api.state_arg);
    if (!inst || !valid_snapshot(inst, (const Snapshot *)state))
        return fmi2Error;
    restore_snapshot(inst, (const Snapshot *)state);
    return fmi2OK;
}

fmi2Status core_free_state(void *c, const char *function, void **state)
{
    ModelInstance *inst = enter_with(c, function, state, fmu_api.state_arg);
    if (!inst)
        return fmi2Error;
    free(*state);
    *state = NULL;
    return fmi2OK;
}

fmi2Status core_state_size(void *c, const char *function, const void *state, size_t *size)
{
    ModelInstance *inst = core_enter(c, function, ANY_STATE);
    if (!inst)
        return fmi2Error;
    if (!state || !size) {
        fmu_log(inst, fmi2Error, "%s is NULL", !state ? fmu_api.state_arg : "size");
        return fmi2Error;
    }
    *size = SNAPSHOT_SIZE;
    return fmi2OK;
}

fmi2Status core_serialize(void *c, const char *function, const void *state, void *buffer,
                          size_t size)
{
    ModelInstance *inst = core_enter(c, function, ANY_STATE);
    if (!inst)
        return fmi2Error;
    if (!state || !buffer) {
        fmu_log(inst, fmi2Error, "%s is NULL", !state ? fmu_api.state_arg : "serializedState");
        return fmi2Error;
    }
    if (size < SNAPSHOT_SIZE) {
        fmu_log(inst, fmi2Error, "buffer of %lu bytes is too small, %lu needed",
                (unsigned long)size, (unsigned long)SNAPSHOT_SIZE);
        return fmi2Error;
    }
    if (!valid_snapshot(inst, (const Snapshot *)state))
        return fmi2Error;
    memcpy(buffer, state, SNAPSHOT_SIZE);
    return fmi2OK;
}

static Snapshot *copy_serialized(ModelInstance *inst, const void *buffer, size_t size)
{
    Snapshot *s;
    if (size != SNAPSHOT_SIZE) {
        fmu_log(inst, fmi2Error, "serialized state has %lu bytes, expected %lu",
                (unsigned long)size, (unsigned long)SNAPSHOT_SIZE);
        return NULL;
    }
    s = (Snapshot *)calloc(1, SNAPSHOT_SIZE);
    if (!s) {
        fmu_log(inst, fmi2Error, "out of memory");
        return NULL;
    }
    memcpy(s, buffer, SNAPSHOT_SIZE);
    if (!valid_snapshot(inst, s)) {
        free(s);
        return NULL;
    }
    return s;
}

fmi2Status core_deserialize(void *c, const char *function, const void *buffer, size_t size,
                            void **state)
{
    Snapshot *s;
    ModelInstance *inst = core_enter(c, function, ANY_STATE);
    if (!inst)
        return fmi2Error;
    if (!buffer || !state) {
        fmu_log(inst, fmi2Error, "%s is NULL", !buffer ? "serializedState" : fmu_api.state_arg);
        return fmi2Error;
    }
    s = copy_serialized(inst, buffer, size);
    if (!s)
        return fmi2Error;
    free(*state);
    *state = s;
    return fmi2OK;
}
