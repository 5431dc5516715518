/*
 * Operator: scripted hand impedance  tau_h = s (K_h (x_d(T) - x_M) - B_h v_M),  T = t + h.
 *
 * Per axis the intended position is a ramp x_d(T) = from + (to - from) clamp((T - t0) / dur, 0, 1)
 * (a hold is a ramp with from = to). Segments are applied in order, once, at the first step whose
 * end time reaches seg_t0; a move or let go starts from the ramp's value AT seg_t0, so the
 * trajectory does not depend on the step size (a grab samples the device at that step).
 *
 * Pushes (push_axes): a one-axis move to a nonzero target runs the stages below, each
 * entered at the step whose end time meets its condition; the felt cue is K_cue y_bar (the part
 * of the device force beyond its centring spring). The script's clock stops while a push runs.
 * With push_multi = 1 a move of all axes to a nonzero target is a push of several axes at once;
 * the one-axis moves at the same seg_t0 right after it join it (their own targets), and the felt
 * cue opposing any of its push axes ends it.
 * While a push pushes or holds, the hand's impedance on the axes it does not command is scaled by
 * off_axis_scale (1: as stiff as on the push axes; < 1: the hand yields to the cues there).
 */
#include <math.h>
#include "fmu.h"

#define N SIZE_x_M
#define MAX_SEGMENTS SIZE_seg_t0

enum { SEG_MOVE = 0, SEG_LETGO = 1, SEG_GRAB = 2 };
enum { PUSH_NONE = 0, PUSH_PUSHING, PUSH_HOLDING, PUSH_LETGO, PUSH_BACKING, PUSH_RETURNING,
       PUSH_RESTING };

typedef struct {
    int next;               /* first segment not applied yet */
    double t0[N], duration[N], from[N], to[N];  /* current ramp of each axis */
    int stage, axis;        /* push stage, 0-based axis of the push (-1: several axes at once) */
    double target[N];       /* push target of each axis (0: not in the push) */
    double ramp_time, stage_t0;  /* the push's ramp duration, stage start */
    double paused;          /* total duration of the pushes so far: the script's clock stops while a
                               push runs, so a segment applies at seg_t0 + paused */
    double push_t0;         /* start of the current push */
    double pushed;          /* time spent pushing and holding */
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

static void ramp_to(ModelState *st, int i, double target, double duration, double time)
{
    if (duration > 0) {
        st->from[i] = ramp(st, i, time);
        st->to[i] = target;
        st->t0[i] = time;
        st->duration[i] = duration;
    } else {
        hold(st, i, target, time);
    }
}

static int is_push(const Variables *v, int j)
{
    return v->seg_kind[j] == SEG_MOVE && v->seg_axis[j] != 0 && v->push_axes[v->seg_axis[j] - 1] &&
           v->seg_target[j] != 0.0;
}

/* A move of all axes to a nonzero target with push_multi = 1 and some push axis: a multi-axis push. */
static int is_multi_push(const Variables *v, int j)
{
    int i, any = 0;
    for (i = 0; i < N; i++)
        any |= v->push_axes[i];
    return v->push_multi && any && v->seg_kind[j] == SEG_MOVE && v->seg_axis[j] == 0 &&
           v->seg_target[j] != 0.0;
}

/* One-axis moves at the same seg_t0 right after a multi-axis push join it. */
static int joins_push(const Variables *v, int first, int j)
{
    return j < v->seg_count && v->seg_t0[j] == v->seg_t0[first] && v->seg_kind[j] == SEG_MOVE &&
           v->seg_axis[j] != 0;
}

static void begin_push(Variables *v, ModelState *st, int j, double t0)
{
    int i;
    st->stage = PUSH_PUSHING;
    st->axis = v->seg_axis[j] - 1;
    for (i = 0; i < N; i++)
        st->target[i] = (st->axis < 0 || i == st->axis) ? v->seg_target[j] : 0.0;
    st->ramp_time = v->seg_duration[j];
    st->stage_t0 = st->push_t0 = t0;
    st->pushed = 0.0;
    v->push_index += 1;
    v->push_axis = v->seg_axis[j];
}

static void apply_segment(ModelInstance *inst, int j)
{
    Variables *v = &inst->v;
    ModelState *st = (ModelState *)inst->model;
    const double t0 = v->seg_t0[j] + st->paused;
    int i;
    if (st->stage == PUSH_PUSHING && st->axis < 0)
        st->target[v->seg_axis[j] - 1] = v->seg_target[j];   /* joins the multi-axis push */
    else if (is_push(v, j) || is_multi_push(v, j))
        begin_push(v, st, j, t0);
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

/* An axis the current push does not command, while it pushes or holds: there the hand yields to the
 * cues (off_axis_scale) instead of holding x_d. */
static int yields(const ModelState *st, int i)
{
    return (st->stage == PUSH_PUSHING || st->stage == PUSH_HOLDING) && st->target[i] == 0.0;
}

/* The hand force for the current x_d and inputs (direct feedthrough of x_M, v_M). */
void model_update_outputs(ModelInstance *inst)
{
    Variables *v = &inst->v;
    const ModelState *st = (const ModelState *)inst->model;
    double power = 0.0;
    int i;
    for (i = 0; i < N; i++) {
        const double s = yields(st, i) ? v->stiffness_scale[i] * v->off_axis_scale : v->stiffness_scale[i];
        v->tau_h[i] = s * (v->K_h[i] * (v->x_d[i] - v->x_M[i]) - v->B_h[i] * v->v_M[i]);
        power += v->tau_h[i] * v->v_M[i];
    }
    v->power = power;
}

static double felt_cue(const Variables *v, int i)
{
    return v->K_cue[i] * v->y_bar[i];
}

/* Back off: each axis of the push ramps to -push_back times its target, every other axis to 0. */
static void begin_backing(Variables *v, ModelState *st, double time)
{
    int i;
    for (i = 0; i < N; i++)
        ramp_to(st, i, st->target[i] != 0.0 ? -v->push_back * st->target[i] : 0.0, st->ramp_time,
                time);
    if (st->stage == PUSH_PUSHING || st->stage == PUSH_HOLDING)
        st->pushed = time - st->push_t0;
    st->stage = PUSH_BACKING;
    st->stage_t0 = time;
}

/* The felt cue opposes a push axis of the current push by cue_threshold. */
static int cue_resists(const Variables *v, const ModelState *st)
{
    int i;
    for (i = 0; i < N; i++) {
        const double sign = st->target[i] > 0 ? 1.0 : -1.0;
        if (st->target[i] != 0.0 && v->push_axes[i] && -sign * felt_cue(v, i) >= v->cue_threshold)
            return 1;
    }
    return 0;
}

/* The push stages (see the unit description), at the end time of the step. */
static void update_push(Variables *v, ModelState *st, double time)
{
    const double elapsed = time - st->stage_t0;
    double largest = 0.0;
    int i;
    switch (st->stage) {
    case PUSH_PUSHING:
        if (cue_resists(v, st)) {
            for (i = 0; i < N; i++)       /* hold every axis of the push where it is */
                if (st->target[i] != 0.0)
                    hold(st, i, ramp(st, i, time), time);
            st->stage = PUSH_HOLDING;
            st->stage_t0 = time;
        } else if (elapsed >= v->push_timeout) {
            begin_backing(v, st, time);
        }
        break;
    case PUSH_HOLDING:
        if (elapsed < v->push_hold)
            break;
        if (v->push_release == 1) {
            for (i = 0; i < N; i++) {
                hold(st, i, ramp(st, i, time), time);
                v->stiffness_scale[i] = v->letgo_scale;
            }
            st->stage = PUSH_LETGO;
            st->stage_t0 = time;
        } else {
            begin_backing(v, st, time);
        }
        break;
    case PUSH_LETGO:
        if (elapsed >= v->push_letgo) {
            for (i = 0; i < N; i++) {        /* grab where the device is */
                hold(st, i, v->x_M[i], time);
                v->stiffness_scale[i] = 1.0;
            }
            begin_backing(v, st, time);
        }
        break;
    case PUSH_BACKING:
        for (i = 0; i < N; i++)
            largest = fmax(largest, fabs(felt_cue(v, i)));
        if ((largest <= v->cue_off && elapsed >= st->ramp_time + st->pushed / v->push_back) ||
            elapsed >= v->push_timeout) {
            for (i = 0; i < N; i++)
                ramp_to(st, i, 0.0, st->ramp_time, time);
            st->stage = PUSH_RETURNING;
            st->stage_t0 = time;
        }
        break;
    case PUSH_RETURNING:
        if (elapsed >= st->ramp_time) {
            st->stage = PUSH_RESTING;
            st->stage_t0 = time;
        }
        break;
    case PUSH_RESTING:
        if (elapsed >= v->push_rest) {
            st->stage = PUSH_NONE;
            st->paused += time - st->push_t0;
        }
        break;
    default:
        break;
    }
    v->push_stage = st->stage;
}

/* Apply the segments due by `time` (none while a push runs), the push stages, then the outputs
 * at `time`. */
static void advance(ModelInstance *inst, double time)
{
    Variables *v = &inst->v;
    ModelState *st = (ModelState *)inst->model;
    const double tol = 1e-9 * (1.0 + fabs(time));  /* seg_t0 = 0.5 is reached by 500 steps of 1 ms */
    int i;
    while (st->stage == PUSH_NONE && st->next < v->seg_count &&
           v->seg_t0[st->next] + st->paused <= time + tol) {
        const int first = st->next;
        apply_segment(inst, st->next++);
        while (st->stage == PUSH_PUSHING && st->axis < 0 && joins_push(v, first, st->next))
            apply_segment(inst, st->next++);
    }
    if (st->stage != PUSH_NONE)
        update_push(v, st, time);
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
    ok &= fmu_check(inst, v->off_axis_scale >= 0 && v->off_axis_scale <= 1,
                    "parameter off_axis_scale = %g must be in [0, 1]", v->off_axis_scale);
    for (i = 0; i < N; i++) {
        ok &= fmu_check(inst, v->push_axes[i] == 0 || v->push_axes[i] == 1,
                        "parameter push_axes[%d] = %d must be 0 or 1", i + 1, v->push_axes[i]);
        ok &= fmu_check(inst, v->K_cue[i] > 0, "parameter K_cue[%d] = %g must be > 0", i + 1,
                        v->K_cue[i]);
    }
    ok &= fmu_check(inst, v->cue_threshold > 0, "parameter cue_threshold = %g must be > 0",
                    v->cue_threshold);
    ok &= fmu_check(inst, v->cue_off >= 0 && v->cue_off < v->cue_threshold,
                    "parameter cue_off = %g must be in [0, cue_threshold = %g)", v->cue_off,
                    v->cue_threshold);
    ok &= fmu_check(inst, v->push_hold >= 0, "parameter push_hold = %g must be >= 0",
                    v->push_hold);
    ok &= fmu_check(inst, v->push_back > 0 && v->push_back <= 1,
                    "parameter push_back = %g must be in (0, 1]", v->push_back);
    ok &= fmu_check(inst, v->push_multi == 0 || v->push_multi == 1,
                    "parameter push_multi = %d must be 0 (one axis per push) or 1 (a move of all "
                    "axes is a push)", v->push_multi);
    ok &= fmu_check(inst, v->push_release == 0 || v->push_release == 1,
                    "parameter push_release = %d must be 0 (back off) or 1 (let go)",
                    v->push_release);
    ok &= fmu_check(inst, v->push_letgo >= 0, "parameter push_letgo = %g must be >= 0",
                    v->push_letgo);
    ok &= fmu_check(inst, v->push_rest >= 0, "parameter push_rest = %g must be >= 0",
                    v->push_rest);
    ok &= fmu_check(inst, v->push_timeout > 0, "parameter push_timeout = %g must be > 0",
                    v->push_timeout);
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
    st->stage = PUSH_NONE;
    st->axis = 0;
    st->ramp_time = st->stage_t0 = 0.0;
    for (i = 0; i < N; i++)
        st->target[i] = 0.0;
    st->paused = st->push_t0 = st->pushed = 0.0;
    v->push_stage = v->push_index = v->push_axis = 0;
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
