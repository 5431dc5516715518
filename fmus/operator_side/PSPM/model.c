/*
 * PSPM: passive set-position modulation (Lee & Huang 2010), see unit.yaml for the algorithm.
 *
 * Energy accounting (K-norm |z|^2_K = sum_i K_i z_i^2):
 *   H = kinetic + 1/2 |x - y_bar|^2_K + E.
 * Over a master step with y_bar held, kinetic + spring changes by W_h - D_true; the PSPM step
 * adds D_k <= D_true to E and moves y_bar at fixed x_k, paying the spring-energy change from
 * E. So dH <= W_h per step, and E_k >= E_min gives W_h(t) >= -H(0).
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

/* The contract's outputs that follow from the state (fmus/contracts.py). */
static void contract_outputs(Variables *v)
{
    int i;
    for (i = 0; i < N; i++) {
        v->force[i] = 0.0;
        v->cue_rendered[i] = v->K_M[i] * v->y_bar[i];
    }
    v->stored_energy = v->reservoir_energy;
}

fmi2Status model_initialize(ModelInstance *inst)
{
    Variables *v = &inst->v;
    ModelState *st = (ModelState *)inst->model;
    int i, ok = 1;
    for (i = 0; i < N; i++) {
        ok &= fmu_check(inst, v->K_M[i] > 0, "parameter K_M[%d] = %g must be > 0 (y = f / K_M)",
                        i + 1, v->K_M[i]);
        ok &= fmu_check(inst, v->B_M[i] >= 0, "parameter B_M[%d] = %g must be >= 0", i + 1,
                        v->B_M[i]);
    }
    ok &= layer_check_budget(inst, v->E_min, v->E_init, v->E_max);
    if (!ok)
        return fmi2Error;
    for (i = 0; i < N; i++) {
        v->y_bar[i] = v->x0[i];
        v->y[i] = v->x0[i];
        st->x_prev[i] = v->x0[i];
    }
    st->last_count = v->packet_count;
    v->reservoir_energy = v->E_init;
    v->energy_harvested = 0.0;
    v->scale = 1.0;
    v->packets_received = 0;
    contract_outputs(v);
    return fmi2OK;
}

/* No direct feedthrough: y_bar changes only at steps. */
void model_update_outputs(ModelInstance *inst) { (void)inst; }

fmi2Status model_do_step(ModelInstance *inst, double t, double h)
{
    Variables *v = &inst->v;
    ModelState *st = (ModelState *)inst->model;
    const double *x = v->x_M, *k = v->K_M;
    double harvested, before, after, energy, alpha = 1.0;
    int i;
    (void)t;

    /* (a) harvest a lower bound of the damping loss over the step: B dx^2 / h <= int B v^2 dt */
    harvested = layer_harvest(v->B_M, x, st->x_prev, h);
    for (i = 0; i < N; i++)
        st->x_prev[i] = x[i];

    /* (b) a new packet sets the target; otherwise the target is held */
    if (v->packet_count != st->last_count) {
        st->last_count = v->packet_count;
        v->packets_received += 1;
        for (i = 0; i < N; i++)
            v->y[i] = v->f[i] / k[i];
    }

    /* (c) the closest y_bar (K-norm) to y that keeps E >= E_min */
    before = layer_spring_energy(k, v->y_bar, x);
    if (v->enabled) {
        const double budget = v->reservoir_energy + harvested - v->E_min + before;
        const double need = layer_spring_energy(k, v->y, x);
        if (need > budget)
            alpha = budget > 0 ? sqrt(budget / need) : 0.0;
    }
    for (i = 0; i < N; i++)
        v->y_bar[i] = alpha < 1.0 ? x[i] + alpha * (v->y[i] - x[i]) : v->y[i];

    /* (d) the reservoir pays for the change of spring energy at x_k */
    after = layer_spring_energy(k, v->y_bar, x);
    energy = v->reservoir_energy + harvested - (after - before);
    v->reservoir_energy = energy < v->E_max ? energy : v->E_max;
    v->energy_harvested += harvested;
    v->scale = alpha;
    contract_outputs(v);
    return fmi2OK;
}
