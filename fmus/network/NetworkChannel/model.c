/*
 * NetworkChannel: one link of orchestrator/core/network.py as an FMU (see unit.yaml).
 *
 * Time is counted in steps k = 0, 1, ... of the channel (a fixed step h is assumed).
 * At step k (fmi2DoStep from t_k):
 *   1. if k % send_every == 0: the input is a packet with send step k; its delay in steps
 *      is ceil((delay + U(-jitter, jitter)) / h - 1e-9) (>= 0), then the loss model may
 *      drop it; in fifo order its arrival is not before the previous packet's arrival;
 *   2. every packet with arrival <= k + arrived_by_end is delivered in (arrival, sequence)
 *      order: the receiver takes it if it is newer than the held one, else discards it.
 * The in-flight packets are a binary heap keyed by (arrival, sequence) as the orchestrator's
 * heapq, so the delivery order is the same.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>
#include "fmu.h"

#define N SIZE_in
#define MAX_PACKETS 4096

typedef struct {
    long long arrival;      /* step at which it arrives */
    long long seq;          /* sequence number (send order) */
    long long send;         /* step at which it was sent */
    double value[N];
} Packet;

typedef struct {
    uint64_t rng[4];        /* xoshiro256** state */
    long long step;         /* steps done */
    long long seq;          /* packets sent */
    long long last_arrival; /* latest arrival scheduled (fifo) */
    long long held_seq;     /* -1: nothing received yet */
    long long held_send;
    int bad;                /* Gilbert-Elliott state */
    int warned_step;
    double h;               /* step of the first fmi2DoStep (0 before) */
    int n;                  /* packets in the heap */
    Packet heap[MAX_PACKETS];
} ModelState;

const size_t model_state_size = sizeof(ModelState);

/* ---- random numbers: splitmix64 seeding, xoshiro256** (Blackman & Vigna) ---- */
static uint64_t splitmix64(uint64_t *x)
{
    uint64_t z = (*x += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
}

static uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

static uint64_t next_u64(uint64_t s[4])
{
    const uint64_t result = rotl(s[1] * 5, 7) * 9;
    const uint64_t t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = rotl(s[3], 45);
    return result;
}

/* uniform in [0, 1) with 53 random bits */
static double uniform(ModelState *st) { return (double)(next_u64(st->rng) >> 11) * 0x1.0p-53; }

/* ---- the heap of packets in flight, ordered by (arrival, seq) ---- */
static int before(const Packet *a, const Packet *b)
{
    return a->arrival < b->arrival || (a->arrival == b->arrival && a->seq < b->seq);
}

static void swap(Packet *a, Packet *b)
{
    Packet t = *a;
    *a = *b;
    *b = t;
}

static void heap_push(ModelState *st, const Packet *p)
{
    int i = st->n++;
    st->heap[i] = *p;
    while (i > 0 && before(&st->heap[i], &st->heap[(i - 1) / 2])) {
        swap(&st->heap[i], &st->heap[(i - 1) / 2]);
        i = (i - 1) / 2;
    }
}

static void heap_pop(ModelState *st, Packet *out)
{
    int i = 0;
    *out = st->heap[0];
    st->heap[0] = st->heap[--st->n];
    for (;;) {
        int l = 2 * i + 1, r = l + 1, m = i;
        if (l < st->n && before(&st->heap[l], &st->heap[m]))
            m = l;
        if (r < st->n && before(&st->heap[r], &st->heap[m]))
            m = r;
        if (m == i)
            break;
        swap(&st->heap[i], &st->heap[m]);
        i = m;
    }
}

static int probability(ModelInstance *inst, double value, const char *name)
{
    return fmu_check(inst, value >= 0.0 && value <= 1.0, "parameter %s = %g must be in [0, 1]", name,
                     value);
}

fmi2Status model_initialize(ModelInstance *inst)
{
    Variables *v = &inst->v;
    ModelState *st = (ModelState *)inst->model;
    uint64_t x;
    int i, ok = 1;
    ok &= fmu_check(inst, v->delay >= 0.0 && isfinite(v->delay), "parameter delay = %g must be >= 0",
                    v->delay);
    ok &= fmu_check(inst, v->jitter >= 0.0 && v->jitter <= v->delay,
                    "parameter jitter = %g must be in [0, delay = %g]", v->jitter, v->delay);
    ok &= fmu_check(inst, v->order == 0 || v->order == 1,
                    "parameter order = %d must be 0 (fifo) or 1 (reorder)", v->order);
    ok &= fmu_check(inst, v->loss_model >= 0 && v->loss_model <= 2,
                    "parameter loss_model = %d must be 0 (none), 1 (bernoulli) or 2 (gilbert_elliott)",
                    v->loss_model);
    ok &= probability(inst, v->p, "p");
    ok &= probability(inst, v->p_good_to_bad, "p_good_to_bad");
    ok &= probability(inst, v->p_bad_to_good, "p_bad_to_good");
    ok &= probability(inst, v->loss_good, "loss_good");
    ok &= probability(inst, v->loss_bad, "loss_bad");
    ok &= fmu_check(inst, v->size >= 1 && v->size <= N, "parameter size = %d must be in 1..%d", v->size,
                    N);
    ok &= fmu_check(inst, v->send_every >= 1, "parameter send_every = %d must be >= 1", v->send_every);
    if (!ok)
        return fmi2Error;
    memset(st, 0, sizeof *st);
    x = (uint64_t)(uint32_t)v->seed;
    for (i = 0; i < 4; i++)
        st->rng[i] = splitmix64(&x);
    st->last_arrival = -1;
    st->held_seq = -1;
    for (i = 0; i < N; i++)
        v->out[i] = i < v->size ? v->in[i] : 0.0;
    v->packet_count = 0;
    v->age = 0.0;
    v->packets_sent = v->packets_lost = v->packets_reordered = v->packets_in_flight = 0;
    return fmi2OK;
}

/* No direct feedthrough: out changes at steps only. */
void model_update_outputs(ModelInstance *inst) { (void)inst; }

static int lost(const Variables *v, ModelState *st)
{
    if (v->loss_model == 1)
        return uniform(st) < v->p;
    if (v->loss_model == 2) {
        const double flip = uniform(st);
        st->bad = st->bad ? !(flip < v->p_bad_to_good) : flip < v->p_good_to_bad;
        return uniform(st) < (st->bad ? v->loss_bad : v->loss_good);
    }
    /* telecosim new channel-model: lost branches above this line */
    return 0;
}

/* A delay of d seconds in whole steps of h, rounded up, never below 0: the master's rule
 * (telecosim.orchestrator.core.network.delay_ticks), written again here because this FMU is C
 * for foreign masters. tests/orchestrator/test_exchange_plan.py compiles this function and binds
 * it to the master's over a grid of delays and steps (the 1e-9 edge included): change both. */
static long long steps_of_delay(double d, double h)
{
    const long long steps = (long long)ceil(d / h - 1e-9);
    return steps > 0 ? steps : 0;
}
/* end of steps_of_delay */

static long long delay_steps(const Variables *v, ModelState *st, double h)
{
    double d = v->delay;
    if (v->jitter > 0.0)
        d += -v->jitter + 2.0 * v->jitter * uniform(st);
    return steps_of_delay(d, h);
}

fmi2Status model_do_step(ModelInstance *inst, double t, double h)
{
    Variables *v = &inst->v;
    ModelState *st = (ModelState *)inst->model;
    const long long k = st->step;
    const long long due = k + (v->arrived_by_end ? 1 : 0);
    Packet p;
    int i;
    (void)t;

    if (st->h == 0.0) {
        st->h = h;
    } else if (!st->warned_step && fabs(h - st->h) > 1e-9 * st->h) {
        st->warned_step = 1;
        fmu_log(inst, fmi2Warning, "step %g differs from the first step %g: delays are counted in "
                "steps of the current size (the channel assumes a fixed step)", h, st->h);
    }

    /* 1. send */
    if (k % v->send_every == 0) {
        const long long d = delay_steps(v, st, h); /* drawn for lost packets too, as the orchestrator */
        const long long seq = st->seq++;
        v->packets_sent += 1;
        if (lost(v, st)) {
            v->packets_lost += 1;
        } else {
            if (st->n >= MAX_PACKETS) {
                fmu_log(inst, fmi2Error, "more than %d packets in flight (delay %g s at a step of %g s, "
                        "one packet every %d steps)", MAX_PACKETS, v->delay, h, v->send_every);
                return fmi2Error;
            }
            p.arrival = k + d;
            if (v->order == 0 && p.arrival < st->last_arrival)
                p.arrival = st->last_arrival;
            if (p.arrival > st->last_arrival)
                st->last_arrival = p.arrival;
            p.seq = seq;
            p.send = k;
            for (i = 0; i < N; i++)
                p.value[i] = i < v->size ? v->in[i] : 0.0;
            heap_push(st, &p);
        }
    }

    /* 2. deliver */
    while (st->n > 0 && st->heap[0].arrival <= due) {
        heap_pop(st, &p);
        if (p.seq > st->held_seq) {
            st->held_seq = p.seq;
            st->held_send = p.send;
            memcpy(v->out, p.value, sizeof v->out);
            v->packet_count += 1;
        } else {
            v->packets_reordered += 1;
        }
    }
    v->age = st->held_seq >= 0 ? (double)(due - st->held_send) * h : 0.0;
    v->packets_in_flight = st->n;
    st->step = k + 1;
    return fmi2OK;
}
