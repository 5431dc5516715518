/* VirtualWall: a unilateral spring-damper wall on one axis of the received device position (unit.yaml).
 * The hooks are those of fmus/fmi_c/fmu.h; the Variables struct is generated from unit.yaml. */
#include "fmu.h"

#define N SIZE_x

typedef struct {
    double p_prev;   /* penetration signal p = x[axis] - x_w at the previous step */
    int started;     /* 0 until the first step: dp/dt is 0 there (no previous sample) */
} ModelState;

const size_t model_state_size = sizeof(ModelState);

fmi2Status model_initialize(ModelInstance *inst)
{
    Variables *v = &inst->v;
    ModelState *st = (ModelState *)inst->model;
    int i, ok = 1;
    ok &= fmu_check(inst, v->K_w >= 0, "parameter K_w = %g must be >= 0", v->K_w);
    ok &= fmu_check(inst, v->B_w >= 0, "parameter B_w = %g must be >= 0", v->B_w);
    ok &= fmu_check(inst, v->axis >= 1 && v->axis <= N, "parameter axis = %d must be in 1..%d", v->axis, N);
    if (!ok)
        return fmi2Error;
    for (i = 0; i < N; i++)
        v->f[i] = 0.0;
    v->penetration = 0.0;
    st->p_prev = 0.0;
    st->started = 0;
    return fmi2OK;
}

fmi2Status model_do_step(ModelInstance *inst, double t, double h)
{
    Variables *v = &inst->v;
    ModelState *st = (ModelState *)inst->model;
    const int a = v->axis - 1;
    const double p = v->x[a] - v->x_w;
    const double p_dot = st->started ? (p - st->p_prev) / h : 0.0;
    double push = 0.0;
    int i;
    (void)t;
    if (p > 0) {
        push = v->K_w * p + v->B_w * p_dot;
        if (push < 0)
            push = 0.0;   /* a wall pushes back, never pulls (a fast retreat would make K p + B dp/dt < 0) */
    }
    for (i = 0; i < N; i++)
        v->f[i] = 0.0;
    v->f[a] = -push;
    v->penetration = p > 0 ? p : 0.0;
    st->p_prev = p;
    st->started = 1;
    return fmi2OK;
}

void model_update_outputs(ModelInstance *inst)
{
    (void)inst;   /* f is computed at steps from the x held over the step: no direct feedthrough */
}
