/*
 * Operator: scripted hand impedance  tau_h = s (K_h (x_d(T) - x_M) - B_h v_M),  T = t + h.
 *
 * Per axis the intended position is a ramp x_d(T) = from + (to - from) clamp((T - t0) / dur, 0, 1)
 * (a hold is a ramp with from = to). Segments are applied in order, once, at the first step whose
 * end time reaches seg_t0; a move or let go starts from the ramp's value AT seg_t0, so the
 * trajectory does not depend on the step size (a grab samples the device at that step).
 */
#include <math.h>
#include "fmu.h"

#define N SIZE_x_M
#define MAX_SEGMENTS SIZE_seg_t0

enum { SEG_MOVE = 0, SEG_LETGO = 1, SEG_GRAB = 2 };

typedef struct {
    int next;               /* first segment not applied yet */
    double t0[N], duration[N], from[N], to[N];  /* current ramp of each axis */
} ModelState;

const size_t model_state_size = sizeof(ModelState);

static double ramp(const ModelState *st, int i, double time)
{
    double r;
    if (time <= st->t0[i])
        return st->from[i];
    if (st->duration[i] <= 0)
        return st->to[i];
    r = (time - st->t0[i]) / st->duration[i];
    return r >= 1.0 ? st->to[i] : st->from[i] + (st->to[i] - st->from[i]) * r;
}

static void hold(ModelState *st, int i, double value, double time)
{
    st->from[i] = st->to[i] = value;
    st->t0[i] = time;
    st->duration[i] = 0.0;
}

static void apply_segment(ModelInstance *inst, int j)
{
    Variables *v = &inst->v;
    ModelState *st = (ModelState *)inst->model;
    const double t0 = v->seg_t0[j];
    int i;
    for (i = 0; i < N; i++) {
        if (v->seg_axis[j] != 0 && v->seg_axis[j] != i + 1)
            continue;
        switch (v->seg_kind[j]) {
        case SEG_MOVE:
            if (v->seg_duration[j] > 0) {
                st->from[i] = ramp(st, i, t0);
                st->to[i] = v->seg_target[j];
                st->t0[i] = t0;
                st->duration[i] = v->seg_duration[j];
            } else {
                hold(st, i, v->seg_target[j], t0);  /* a step */
            }
            break;
        case SEG_LETGO:
            hold(st, i, ramp(st, i, t0), t0);
            v->stiffness_scale[i] = v->letgo_scale;
            break;
        default: /* SEG_GRAB */
            hold(st, i, v->x_M[i], t0);
            v->stiffness_scale[i] = 1.0;
            break;
        }
    }
}

/* The hand force for the current x_d and inputs (direct feedthrough of x_M, v_M). */
void model_update_outputs(ModelInstance *inst)
{
    Variables *v = &inst->v;
    double power = 0.0;
    int i;
    for (i = 0; i < N; i++) {
        const double s = v->stiffness_scale[i];
        v->tau_h[i] = s * (v->K_h[i] * (v->x_d[i] - v->x_M[i]) - v->B_h[i] * v->v_M[i]);
        power += v->tau_h[i] * v->v_M[i];
    }
    v->power = power;
}

/* Apply the segments due by `time`, then the outputs at `time`. */
static void advance(ModelInstance *inst, double time)
{
    Variables *v = &inst->v;
    ModelState *st = (ModelState *)inst->model;
    const double tol = 1e-9 * (1.0 + fabs(time));  /* seg_t0 = 0.5 is reached by 500 steps of 1 ms */
    int i;
    while (st->next < v->seg_count && v->seg_t0[st->next] <= time + tol)
        apply_segment(inst, st->next++);
    for (i = 0; i < N; i++)
        v->x_d[i] = ramp(st, i, time);
    model_update_outputs(inst);
}

fmi2Status model_initialize(ModelInstance *inst)
{
    Variables *v = &inst->v;
    ModelState *st = (ModelState *)inst->model;
    int i, j, ok = 1;
    for (i = 0; i < N; i++) {
        ok &= fmu_check(inst, v->K_h[i] >= 0, "parameter K_h[%d] = %g must be >= 0", i + 1,
                        v->K_h[i]);
        ok &= fmu_check(inst, v->B_h[i] >= 0, "parameter B_h[%d] = %g must be >= 0", i + 1,
                        v->B_h[i]);
    }
    ok &= fmu_check(inst, v->letgo_scale >= 0 && v->letgo_scale <= 1,
                    "parameter letgo_scale = %g must be in [0, 1]", v->letgo_scale);
    ok &= fmu_check(inst, v->seg_count >= 0 && v->seg_count <= MAX_SEGMENTS,
                    "parameter seg_count = %d must be in [0, %d]", v->seg_count, MAX_SEGMENTS);
    for (j = 0; ok && j < v->seg_count; j++) {
        ok &= fmu_check(inst, v->seg_kind[j] >= 0 && v->seg_kind[j] <= 2,
                        "segment %d: seg_kind[%d] = %d must be 0 (move), 1 (let go) or 2 (grab)",
                        j + 1, j + 1, v->seg_kind[j]);
        ok &= fmu_check(inst, v->seg_axis[j] >= 0 && v->seg_axis[j] <= N,
                        "segment %d: seg_axis[%d] = %d must be 0 (all axes) or 1..%d", j + 1,
                        j + 1, v->seg_axis[j], N);
        ok &= fmu_check(inst, v->seg_duration[j] >= 0,
                        "segment %d: seg_duration[%d] = %g must be >= 0", j + 1, j + 1,
                        v->seg_duration[j]);
        ok &= fmu_check(inst, j == 0 || v->seg_t0[j] >= v->seg_t0[j - 1],
                        "segment %d: seg_t0[%d] = %g is before seg_t0[%d] = %g (segments must "
                        "be sorted by start time)", j + 1, j + 1, v->seg_t0[j], j,
                        j > 0 ? v->seg_t0[j - 1] : 0.0);
    }
    if (!ok)
        return fmi2Error;
    st->next = 0;
    for (i = 0; i < N; i++) {
        hold(st, i, v->x_d0[i], inst->start_time);
        v->stiffness_scale[i] = 1.0;
    }
    advance(inst, inst->start_time);
    return fmi2OK;
}

fmi2Status model_do_step(ModelInstance *inst, double t, double h)
{
    advance(inst, t + h);
    return fmi2OK;
}
