/*
 * WaveVariables: the master side of the wave-variable channel as a passivity layer (see unit.yaml,
 * docs/design.md §3.11).
 *
 * Transformation (F: the force the device pushes into the channel, F = -force):
 *   force = sqrt(2b) v - b v_M,   u = sqrt(2b) v_M - v,   v_M F = u^2/2 - v^2/2.
 *
 * Books, at step n (after the device's step n):
 *   E_L(n) = E_L(n-1) - force(n-1).(x(n) - x(n-1)) + sum_i B_i (x_i(n) - x_i(n-1))^2 / h.
 * The first term is the exact work of the held force (MasterDevice.work_layer with the sign turned), the
 * second a lower bound of the device's damping loss (Cauchy-Schwarz), so the device + layer satisfy the
 * contract: d(KE + S + E_L) <= dW_h.
 *
 * Energy check: the force chosen now acts over the next step with a displacement dx the layer cannot know
 * (the human's force of that step is not known yet). Whatever dx is, per axis
 *   -f dx + B dx^2 / h >= -f^2 h / (4 B),
 * so a force with sum_i f_i^2 h / (4 B_i) <= E_L(n) - E_min keeps E_L(n+1) >= E_min. The wave used is the
 * received one pulled towards w0 = sqrt(b/2) v_M (the wave of zero force) just enough for that.
 */
#include <math.h>
#include "fmu.h"
#include "passivity_layer.h"

#define N SIZE_x_M

typedef struct {
    double x_prev[N];   /* device position at the previous step */
    int last_count;     /* packet_count seen at the previous step */
} ModelState;

const size_t model_state_size = sizeof(ModelState);

/* The largest alpha in [0, 1] with alpha^2 cost <= budget. */
static double affordable_scale(double budget, double cost)
{
    if (cost <= budget)
        return 1.0;
    if (budget <= 0.0 || isinf(cost))
        return 0.0;
    return sqrt(budget / cost);
}

/* The contract's outputs that follow from the force (fmus/contracts.py). */
static void contract_outputs(Variables *v)
{
    int i;
    for (i = 0; i < N; i++) {
        v->y_bar[i] = v->x0[i];
        v->cue_rendered[i] = v->K_M[i] * (v->y_bar[i] - v->x0[i]) + v->force[i];   /* y_bar = x0: the force */
    }
}

/* Book the step that just ended: the held force's exact work and the harvested damping loss. */
static void book_device_step(Variables *v, ModelState *st, double h)
{
    double work_on_device = 0.0, harvested;
    int i;
    harvested = layer_harvest(v->B_M, v->x_M, st->x_prev, h);
    for (i = 0; i < N; i++) {
        work_on_device += v->force[i] * (v->x_M[i] - st->x_prev[i]);
        st->x_prev[i] = v->x_M[i];
    }
    v->stored_energy += harvested - work_on_device;
    v->energy_harvested += harvested;
}

/* From the received wave, the force for the next step (held over h), the wave used and the wave sent. */
static void transform(Variables *v, double h)
{
    double raw[N], alpha = 1.0;
    int i;
    for (i = 0; i < N; i++)
        raw[i] = sqrt(2.0 * v->b[i]) * v->f[i] - v->b[i] * v->v_M[i];
    if (v->enabled)
        alpha = affordable_scale(v->stored_energy - v->E_min, layer_step_cost(raw, v->B_M, h));
    for (i = 0; i < N; i++) {
        const double w0 = sqrt(0.5 * v->b[i]) * v->v_M[i];
        v->v_used[i] = alpha < 1.0 ? w0 + alpha * (v->f[i] - w0) : v->f[i];
        v->force[i] = alpha < 1.0 ? alpha * raw[i] : raw[i];
        v->u[i] = sqrt(2.0 * v->b[i]) * v->v_M[i] - v->v_used[i];
    }
    v->scale = alpha;
}

static double wave_power(const Variables *v)
{
    double p = 0.0;
    int i;
    for (i = 0; i < N; i++)
        p += 0.5 * v->u[i] * v->u[i] - 0.5 * v->v_used[i] * v->v_used[i];
    return p;
}

fmi2Status model_initialize(ModelInstance *inst)
{
    Variables *v = &inst->v;
    ModelState *st = (ModelState *)inst->model;
    int i, ok = 1;
    for (i = 0; i < N; i++) {
        ok &= fmu_check(inst, v->b[i] > 0, "parameter b[%d] = %g must be > 0 (the wave impedance)", i + 1,
                        v->b[i]);
        ok &= fmu_check(inst, v->B_M[i] >= 0, "parameter B_M[%d] = %g must be >= 0", i + 1, v->B_M[i]);
        ok &= fmu_check(inst, v->K_M[i] >= 0, "parameter K_M[%d] = %g must be >= 0", i + 1, v->K_M[i]);
    }
    ok &= layer_check_budget(inst, v->E_min, v->E_init, INFINITY);
    if (!ok)
        return fmi2Error;
    for (i = 0; i < N; i++)
        st->x_prev[i] = v->x0[i];
    st->last_count = v->packet_count;
    v->stored_energy = v->E_init;
    v->energy_harvested = 0.0;
    v->wave_energy = 0.0;
    v->packets_received = 0;
    /* Before the first step the length of the step the force will be held for is unknown: under the
     * check a nonzero force is then unbounded (h = infinity gives alpha = 0), a zero one passes. */
    transform(v, INFINITY);
    contract_outputs(v);
    return fmi2OK;
}

/* No direct feedthrough: every output changes only at steps. */
void model_update_outputs(ModelInstance *inst) { (void)inst; }

fmi2Status model_do_step(ModelInstance *inst, double t, double h)
{
    Variables *v = &inst->v;
    ModelState *st = (ModelState *)inst->model;
    (void)t;
    book_device_step(v, st, h);
    if (v->packet_count != st->last_count) {
        st->last_count = v->packet_count;
        v->packets_received += 1;
    }
    transform(v, h);
    v->wave_energy += h * wave_power(v);
    contract_outputs(v);
    return fmi2OK;
}
