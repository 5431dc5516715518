/*
 * WaveRemote: the robot side of the wave-variable channel (see unit.yaml, docs/design.md §3.11).
 *
 *   u = (b xdot_s + F) / sqrt(2b),  v = (b xdot_s - F) / sqrt(2b),  F = F_s - cue
 *   =>  xdot_s = (sqrt(2b) u - F) / b,  v_s = u - sqrt(2/b) F,  xdot_s F = u^2/2 - v_s^2/2.
 * F_s is the remote's reaction, cue the force the device should feel (at rest it feels cue); with
 * match_impedance F also holds the matching damper b xdot_s.
 */
#include <math.h>
#include "fmu.h"

#define N SIZE_u

typedef struct {
    int last_count;     /* packet_count seen at the previous step */
} ModelState;

const size_t model_state_size = sizeof(ModelState);

/* The decoded velocity, the returning wave and the power into the remote, from the current inputs. With
 * match_impedance the remote is terminated by a damper of the wave impedance, F = F_s - cue + b xdot_s: an
 * incoming wave is absorbed, not reflected back and forth between the two ends (Niemeyer & Slotine). */
static void transform(Variables *v)
{
    double power = 0.0;
    int i;
    for (i = 0; i < N; i++) {
        const double b = v->b[i], u = v->u[i], drive = v->F_s[i] - v->cue[i];
        const double xdot = (sqrt(2.0 * b) * u - drive) / (v->match_impedance ? 2.0 * b : b);
        const double force = drive + (v->match_impedance ? b * xdot : 0.0);
        v->xdot_s[i] = xdot;
        v->v_s[i] = u - sqrt(2.0 / b) * force;
        power += xdot * force;
    }
    v->power = power;
}

static double wave_power(const Variables *v)
{
    double p = 0.0;
    int i;
    for (i = 0; i < N; i++)
        p += 0.5 * v->u[i] * v->u[i] - 0.5 * v->v_s[i] * v->v_s[i];
    return p;
}

fmi2Status model_initialize(ModelInstance *inst)
{
    Variables *v = &inst->v;
    ModelState *st = (ModelState *)inst->model;
    int i, ok = 1;
    for (i = 0; i < N; i++)
        ok &= fmu_check(inst, v->b[i] > 0, "parameter b[%d] = %g must be > 0 (the wave impedance)", i + 1,
                        v->b[i]);
    if (!ok)
        return fmi2Error;
    st->last_count = v->packet_count;
    v->energy_delivered = 0.0;
    v->wave_energy = 0.0;
    v->packets_received = 0;
    transform(v);
    return fmi2OK;
}

/* v_s, xdot_s and power feed through from u, F_s and cue. */
void model_update_outputs(ModelInstance *inst) { transform(&inst->v); }

/* The inputs are held over the step: the channel delivers h xdot_s . F_s to the remote. */
fmi2Status model_do_step(ModelInstance *inst, double t, double h)
{
    Variables *v = &inst->v;
    ModelState *st = (ModelState *)inst->model;
    (void)t;
    if (v->packet_count != st->last_count) {
        st->last_count = v->packet_count;
        v->packets_received += 1;
    }
    transform(v);
    v->energy_delivered += h * v->power;
    v->wave_energy += h * wave_power(v);
    return fmi2OK;
}
