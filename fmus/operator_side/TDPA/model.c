/*
 * TDPA: time-domain passivity observer and controller at the device port (Hannaford & Ryu 2002,
 * Ryu, Kim & Hannaford 2004), one-port, impedance type; see unit.yaml and docs/design.md §3.10.
 *
 * Energy accounting: H = KE + S + E, E the observed energy. Over a device step with the force F held,
 * KE + S changes by W_h - D_true + F.dx (MasterDevice, exact); the observer adds D_k - F.dx with
 * D_k = sum B dx^2 / h <= D_true. So dH <= W_h per step. The controller keeps E >= E_min one step
 * ahead without knowing the hand: per axis -F dx + B dx^2 / h >= -h F^2 / (4 B) for every dx.
 */
#include <math.h>
#include "fmu.h"
#include "passivity_layer.h"

#define N SIZE_x_M

typedef struct {
    double x_prev[N];   /* device position at the previous step */
    double f_prev[N];   /* the held cue the force of the previous step was made from */
    int last_count;     /* packet_count seen at the previous step */
} ModelState;

const size_t model_state_size = sizeof(ModelState);

/* The same weighted inner product, <a, b>_w with w_i = h / (4 B_i). */
static double weighted_dot(const Variables *v, const double a[N], const double b[N], double h)
{
    double s = 0.0;
    int i;
    for (i = 0; i < N; i++)
        s += h * a[i] * b[i] / (4.0 * v->B_M[i]);
    return s;
}

/*
 * The passivity controller: the force F = beta (f - alpha v) closest to the cue f (alpha >= 0
 * least, beta = 1 if possible) with layer_step_cost(F) <= budget. With q(alpha) the loss of
 * f - alpha v: q(alpha) = A alpha^2 - 2 P alpha + C, A = |v|_w^2, P = <f, v>_w, C = |f|_w^2.
 */
static void control(Variables *v, const double f[N], double budget, double h)
{
    const double c = layer_step_cost(f, v->B_M, h);
    double alpha = 0.0, beta = 1.0;
    int i;
    if (budget < 0.0)
        budget = 0.0;
    if (c > budget) {
        const double a = layer_step_cost(v->v_M, v->B_M, h), p = weighted_dot(v, f, v->v_M, h);
        const double disc = p * p - a * (c - budget);
        if (a > 0.0 && p > 0.0 && disc >= 0.0) {
            alpha = (c - budget) / (p + sqrt(disc));   /* the smaller root of q(alpha) = budget */
        } else {
            double damped[N], q;
            alpha = (a > 0.0 && p > 0.0) ? p / a : 0.0;   /* the least-loss damper, then scale */
            for (i = 0; i < N; i++)
                damped[i] = f[i] - alpha * v->v_M[i];
            q = layer_step_cost(damped, v->B_M, h);
            beta = q > 0.0 ? sqrt(budget / q) : 0.0;
        }
    }
    for (i = 0; i < N; i++)
        v->force[i] = beta * (f[i] - alpha * v->v_M[i]);
    v->alpha = alpha;
    v->force_scale = beta;
}

static void contract_outputs(Variables *v)
{
    int i;
    for (i = 0; i < N; i++)
        v->cue_rendered[i] = v->K_M[i] * (v->y_bar[i] - v->x0[i]) + v->force[i];   /* y_bar = x0: the force */
}

fmi2Status model_initialize(ModelInstance *inst)
{
    Variables *v = &inst->v;
    ModelState *st = (ModelState *)inst->model;
    int i, ok = 1;
    for (i = 0; i < N; i++) {
        ok &= fmu_check(inst, v->K_M[i] >= 0, "parameter K_M[%d] = %g must be >= 0", i + 1, v->K_M[i]);
        ok &= fmu_check(inst, v->B_M[i] > 0,
                        "parameter B_M[%d] = %g must be > 0 (the damping bounds the next step's work)",
                        i + 1, v->B_M[i]);
    }
    ok &= layer_check_budget(inst, v->E_min, v->E_init, v->E_max);
    if (!ok)
        return fmi2Error;
    for (i = 0; i < N; i++) {
        v->y_bar[i] = v->x0[i];
        v->force[i] = 0.0;
        v->cue[i] = 0.0;
        st->x_prev[i] = v->x0[i];
        st->f_prev[i] = 0.0;
    }
    st->last_count = v->packet_count;
    v->stored_energy = v->E_init;
    v->alpha = 0.0;
    v->force_scale = 1.0;
    v->energy_harvested = 0.0;
    v->work_layer = 0.0;
    v->energy_pc = 0.0;
    v->packets_received = 0;
    contract_outputs(v);
    return fmi2OK;
}

/* No direct feedthrough: the force changes only at steps. */
void model_update_outputs(ModelInstance *inst) { (void)inst; }

/* (a) the observer: book the step the device has just made under the held force. */
static void observe(Variables *v, ModelState *st, double h)
{
    double harvested, work = 0.0, withheld = 0.0, energy;
    int i;
    harvested = layer_harvest(v->B_M, v->x_M, st->x_prev, h);   /* <= the damping loss */
    for (i = 0; i < N; i++) {
        const double dx = v->x_M[i] - st->x_prev[i];
        work += v->force[i] * dx;               /* exact for the held force */
        withheld += (st->f_prev[i] - v->force[i]) * dx;
        st->x_prev[i] = v->x_M[i];
    }
    energy = v->stored_energy + harvested - work;
    v->stored_energy = energy < v->E_max ? energy : v->E_max;
    v->energy_harvested += harvested;
    v->work_layer += work;
    v->energy_pc += withheld;
}

fmi2Status model_do_step(ModelInstance *inst, double t, double h)
{
    Variables *v = &inst->v;
    ModelState *st = (ModelState *)inst->model;
    int i;
    (void)t;
    observe(v, st, h);

    /* (b) a new packet sets the cue; otherwise the cue is held */
    if (v->packet_count != st->last_count) {
        st->last_count = v->packet_count;
        v->packets_received += 1;
        for (i = 0; i < N; i++)
            v->cue[i] = v->f[i];
    }

    /* (c) the controller: the force for the next step */
    if (v->enabled) {
        control(v, v->cue, v->stored_energy - v->E_min, h);
    } else {
        for (i = 0; i < N; i++)
            v->force[i] = v->cue[i];
        v->alpha = 0.0;
        v->force_scale = 1.0;
    }
    for (i = 0; i < N; i++)
        st->f_prev[i] = v->cue[i];
    contract_outputs(v);
    return fmi2OK;
}
