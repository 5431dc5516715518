/* The master's inner loop for a group of native FMUs: many ticks per call.
 *
 * orchestrator/core/native_loop/__init__.py describes the group (units, their input and
 * output blocks, links, scripted inputs, recorded columns) once, in the structs below,
 * then calls group_run(group, n0, n1) for the ticks [n0, n1) in which only group units
 * are due. It executes the plan (orchestrator/core/exchange.py's ExchangePlan) it is handed as
 * data, deriving none of it: who is due at each tick and which tick ends with a recorded row (the
 * stretch's table), Gauss-Seidel or Jacobi, each link's delay in ticks (fixed, or per packet when
 * the channel has jitter: drawn and rounded by Python's network.delay_ticks) and the loss draws
 * of its packets. Each tick does exactly what orchestrator/core/execution.py's Python loop does,
 * in the same order and with the same floating-point operations:
 *   scripted inputs sampled (their values precomputed by Python) and sent on their links;
 *   the due units fed (links delivered), stepped and read (Gauss-Seidel, or Jacobi: all fed
 *   first), outputs checked for NaN/Inf and sent on their links (orchestrator/core/network.py's
 *   Link: FIFO or reorder, Bernoulli or Gilbert-Elliott loss);
 *   a recorded row after each tick the table marks.
 * It returns the number of ticks done; on a failed FMI call or a non-finite output it
 * stops at once and fills group->error for Python to raise the same error it raises.
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

typedef int (*set_real_fn)(void *, const unsigned *, size_t, const double *);
typedef int (*set_int_fn)(void *, const unsigned *, size_t, const int *);
typedef int (*get_real_fn)(void *, const unsigned *, size_t, double *);
typedef int (*get_int_fn)(void *, const unsigned *, size_t, int *);
typedef int (*do_step_fn)(void *, double, double, int);

#define FMI2_WARNING 1

enum { COPY_OUTPUT = 0, COPY_LINK = 1, COPY_COUNT = 2, COPY_SCRIPTED = 3 };
enum { TYPE_REAL = 0, TYPE_INT = 1 };
enum { LOSS_NONE = 0, LOSS_BERNOULLI = 1, LOSS_GILBERT = 2 };
/* telecosim new channel-model: loss codes above this line */
enum { ORDER_FIFO = 0, ORDER_REORDER = 1 };   /* network.py's ORDERS; a Link has fifo = (order == ORDER_FIFO) */
enum { FAIL_NONE = 0, FAIL_SET = 1, FAIL_STEP = 2, FAIL_GET = 3, FAIL_NONFINITE = 4, FAIL_PROBE = 5 };

typedef struct {
    int kind;             /* COPY_* */
    int n;                /* values copied */
    int dest;             /* first position in the block's buffer */
    int index;            /* link or scripted input */
    const double *src;    /* COPY_OUTPUT: the producer's outputs */
    const long long *pos; /* COPY_OUTPUT: positions in them */
} Copy;

typedef struct {
    int type;             /* TYPE_* */
    int n;
    const unsigned *vr;
    void *fn;             /* fmi2Set<Type> (inputs) or fmi2Get<Type> (outputs, probes) */
    double *rbuf;         /* TYPE_REAL */
    int *ibuf;            /* TYPE_INT */
    int ncopies;          /* inputs: the copies that fill the buffer */
    Copy *copies;
    int pos;              /* outputs (TYPE_INT): first position in the unit's outputs */
    int fname;            /* index of the FMI function's name, for the error */
} Block;

typedef struct {
    int link;
    int n;
    const long long *pos; /* positions in the unit's outputs */
    double *value;        /* n values: the packet sent */
} Send;

typedef struct {
    void *component;
    do_step_fn do_step;
    int column;           /* its column in the stretch's table of who is due */
    double step_size;
    int nin;
    Block *in;
    int nout;
    Block *out;           /* the Real block reads straight into outputs */
    double *outputs;
    int noutputs;
    int nsends;
    Send *sends;
} Unit;

typedef struct {
    /* configuration */
    int size;
    int fifo;
    int loss_model;
    long long fixed_ticks;   /* every packet's delay, without jitter */
    double base_step;
    double p, p_good_to_bad, p_bad_to_good, loss_good, loss_bad;
    /* this stretch's random draws, taken by Python from the link's generator in the order sends take them */
    const long long *delays; /* per packet, with jitter (NULL: fixed_ticks) */
    const double *draws;     /* the loss model's, per packet */
    int next_delay, next_draw;
    /* state (orchestrator/core/network.py's Link, copied in and out by Python) */
    long long seq, last_arrival;
    int bad_state;
    double *held;
    long long held_seq, held_send_tick, count;
    long long sent, lost, delivered, stale;
    double max_age;
    /* queue sorted by (arrival, seq): entries [head, head + len) of capacity cap */
    int head, len, cap;
    long long *q_arrival, *q_seq, *q_send;
    double *q_value;      /* cap * size */
} Link;

typedef struct {
    int column;           /* its column in the stretch's table */
    int size;
    int link;             /* -1: no channel */
    double *held;
    const double *values; /* precomputed samples of this call, size each */
    int next;             /* next precomputed sample */
} Scripted;

typedef struct {
    int kind;             /* 0: outputs[pos]; 1: an FMI get (block) */
    int n;
    const double *src;
    const long long *pos;
    Block *block;
    void *component;
} Probe;

typedef struct {
    int unit;
    int kind;             /* FAIL_* */
    int fname;
    int status;
    int position;         /* FAIL_NONFINITE: the output; FAIL_PROBE: the probe */
    long long tick;
} Error;

typedef struct {
    int nunits;
    Unit *units;
    int nlinks;
    Link *links;
    int nscripted;
    Scripted *scripted;
    int jacobi;
    double base_step;
    /* the stretch's table: per tick from first_tick, ncolumns_due flags (units, scripted inputs, row recorded after) */
    const unsigned char *due;
    int ncolumns_due;
    long long first_tick;
    /* recording (no rows wanted: record_column = -1) */
    int record_column;
    int nprobes;
    Probe *probes;
    int nrecord_links;
    const int *record_links;
    int ncolumns;
    double *rows;         /* max_rows * ncolumns */
    int max_rows;
    int nrows;
    Error error;
} Group;

/* ------------------------------------------------------------------ links */

static double uniform01(Link *l) { return l->draws[l->next_draw++]; }

static int link_lost(Link *l) {
    if (l->loss_model == LOSS_BERNOULLI)
        return uniform01(l) < l->p;
    if (l->loss_model == LOSS_GILBERT) {
        double flip = uniform01(l);
        if (l->bad_state)
            l->bad_state = flip >= l->p_bad_to_good;
        else
            l->bad_state = flip < l->p_good_to_bad;
        return uniform01(l) < (l->bad_state ? l->loss_bad : l->loss_good);
    }
    /* telecosim new channel-model: link_lost branches above this line */
    return 0;
}

static long long link_delay_ticks(Link *l) {
    return l->delays ? l->delays[l->next_delay++] : l->fixed_ticks;
}

static void queue_make_room(Link *l) {
    if (l->head + l->len < l->cap) return;
    memmove(l->q_arrival, l->q_arrival + l->head, (size_t)l->len * sizeof(long long));
    memmove(l->q_seq, l->q_seq + l->head, (size_t)l->len * sizeof(long long));
    memmove(l->q_send, l->q_send + l->head, (size_t)l->len * sizeof(long long));
    memmove(l->q_value, l->q_value + (size_t)l->head * l->size, (size_t)l->len * l->size * sizeof(double));
    l->head = 0;
}

/* Insert keeping (arrival, seq) order: the order in which Python's heap pops. */
static void queue_push(Link *l, long long arrival, long long seq, long long send_tick, const double *value) {
    queue_make_room(l);
    int at = l->head + l->len;
    while (at > l->head && (l->q_arrival[at - 1] > arrival ||
                            (l->q_arrival[at - 1] == arrival && l->q_seq[at - 1] > seq))) {
        l->q_arrival[at] = l->q_arrival[at - 1];
        l->q_seq[at] = l->q_seq[at - 1];
        l->q_send[at] = l->q_send[at - 1];
        memcpy(l->q_value + (size_t)at * l->size, l->q_value + (size_t)(at - 1) * l->size,
               (size_t)l->size * sizeof(double));
        at--;
    }
    l->q_arrival[at] = arrival;
    l->q_seq[at] = seq;
    l->q_send[at] = send_tick;
    memcpy(l->q_value + (size_t)at * l->size, value, (size_t)l->size * sizeof(double));
    l->len++;
}

static void link_send(Link *l, long long tick, const double *value) {
    l->sent++;
    long long seq = l->seq++;
    long long delay = link_delay_ticks(l);   /* drawn for lost packets too */
    if (link_lost(l)) {
        l->lost++;
        return;
    }
    long long arrival = tick + delay;
    if (l->fifo && arrival < l->last_arrival) arrival = l->last_arrival;
    if (arrival > l->last_arrival) l->last_arrival = arrival;
    queue_push(l, arrival, seq, tick, value);
}

static void link_deliver(Link *l, long long tick) {
    while (l->len > 0 && l->q_arrival[l->head] <= tick) {
        int at = l->head++;
        l->len--;
        if (l->q_seq[at] > l->held_seq) {
            memcpy(l->held, l->q_value + (size_t)at * l->size, (size_t)l->size * sizeof(double));
            l->held_seq = l->q_seq[at];
            l->held_send_tick = l->q_send[at];
            l->count++;
            l->delivered++;
        } else {
            l->stale++;
        }
    }
    if (l->len == 0) l->head = 0;
    if (l->held_seq >= 0) {
        double age = (double)(tick - l->held_send_tick) * l->base_step;
        if (age > l->max_age) l->max_age = age;
    }
}

static double link_age(const Link *l, long long tick) {
    return l->held_seq >= 0 ? (double)(tick - l->held_send_tick) * l->base_step : 0.0;
}

/* ------------------------------------------------------------------ units */

static int fail(Group *g, int unit, int kind, int fname, int status, int position, long long tick) {
    g->error.unit = unit;
    g->error.kind = kind;
    g->error.fname = fname;
    g->error.status = status;
    g->error.position = position;
    g->error.tick = tick;
    return 0;
}

static void fill_copy(Group *g, Block *b, const Copy *c, long long tick) {
    const double *from;
    double count;
    if (c->kind == COPY_OUTPUT) {
        if (b->type == TYPE_REAL)
            for (int i = 0; i < c->n; i++) b->rbuf[c->dest + i] = c->src[c->pos[i]];
        else
            for (int i = 0; i < c->n; i++) b->ibuf[c->dest + i] = (int)c->src[c->pos[i]];
        return;
    }
    if (c->kind == COPY_COUNT) {
        count = (double)g->links[c->index].count;
        from = &count;
    } else if (c->kind == COPY_LINK) {
        link_deliver(&g->links[c->index], tick);
        from = g->links[c->index].held;
    } else {
        from = g->scripted[c->index].held;
    }
    if (b->type == TYPE_REAL)
        for (int i = 0; i < c->n; i++) b->rbuf[c->dest + i] = from[i];
    else
        for (int i = 0; i < c->n; i++) b->ibuf[c->dest + i] = (int)from[i];
}

static int feed(Group *g, int k, long long tick) {
    Unit *u = &g->units[k];
    for (int b = 0; b < u->nin; b++) {
        Block *blk = &u->in[b];
        for (int c = 0; c < blk->ncopies; c++) fill_copy(g, blk, &blk->copies[c], tick);
        int status = blk->type == TYPE_REAL
            ? ((set_real_fn)blk->fn)(u->component, blk->vr, (size_t)blk->n, blk->rbuf)
            : ((set_int_fn)blk->fn)(u->component, blk->vr, (size_t)blk->n, blk->ibuf);
        if (status > FMI2_WARNING) return fail(g, k, FAIL_SET, blk->fname, status, 0, tick);
    }
    return 1;
}

static int read_outputs(Group *g, int k, long long tick) {
    Unit *u = &g->units[k];
    for (int b = 0; b < u->nout; b++) {
        Block *blk = &u->out[b];
        int status;
        if (blk->type == TYPE_REAL) {
            status = ((get_real_fn)blk->fn)(u->component, blk->vr, (size_t)blk->n, u->outputs);
        } else {
            status = ((get_int_fn)blk->fn)(u->component, blk->vr, (size_t)blk->n, blk->ibuf);
            if (status <= FMI2_WARNING)
                for (int i = 0; i < blk->n; i++) u->outputs[blk->pos + i] = (double)blk->ibuf[i];
        }
        if (status > FMI2_WARNING) return fail(g, k, FAIL_GET, blk->fname, status, 0, tick);
    }
    for (int i = 0; i < u->noutputs; i++)
        if (!isfinite(u->outputs[i])) return fail(g, k, FAIL_NONFINITE, 0, 0, i, tick);
    return 1;
}

static int advance(Group *g, int k, long long tick) {
    Unit *u = &g->units[k];
    double t = (double)tick * g->base_step;
    int status = u->do_step(u->component, t, u->step_size, 1);
    if (status > FMI2_WARNING) return fail(g, k, FAIL_STEP, 0, status, 0, tick);
    if (!read_outputs(g, k, tick)) return 0;
    for (int s = 0; s < u->nsends; s++) {
        Send *send = &u->sends[s];
        for (int i = 0; i < send->n; i++) send->value[i] = u->outputs[send->pos[i]];
        link_send(&g->links[send->link], tick, send->value);
    }
    return 1;
}

/* ------------------------------------------------------------------ ticks */

static int is_due(const Group *g, long long tick, int column) {
    return g->due[(size_t)(tick - g->first_tick) * g->ncolumns_due + column];
}

static void sample_scripted(Group *g, long long tick) {
    for (int s = 0; s < g->nscripted; s++) {
        Scripted *sc = &g->scripted[s];
        if (!is_due(g, tick, sc->column)) continue;
        memcpy(sc->held, sc->values + (size_t)sc->next * sc->size, (size_t)sc->size * sizeof(double));
        sc->next++;
        if (sc->link >= 0) link_send(&g->links[sc->link], tick, sc->held);
    }
}

static int record_row(Group *g, long long ticks_done) {
    double *row = g->rows + (size_t)g->nrows * g->ncolumns;
    int c = 0;
    row[c++] = (double)ticks_done * g->base_step;
    for (int p = 0; p < g->nprobes; p++) {
        Probe *pr = &g->probes[p];
        if (pr->kind == 0) {
            for (int i = 0; i < pr->n; i++) row[c++] = pr->src[pr->pos[i]];
            continue;
        }
        Block *b = pr->block;
        int status = b->type == TYPE_REAL
            ? ((get_real_fn)b->fn)(pr->component, b->vr, (size_t)b->n, b->rbuf)
            : ((get_int_fn)b->fn)(pr->component, b->vr, (size_t)b->n, b->ibuf);
        if (status > FMI2_WARNING) return fail(g, -1, FAIL_PROBE, b->fname, status, p, ticks_done);
        for (int i = 0; i < b->n; i++) row[c++] = b->type == TYPE_REAL ? b->rbuf[i] : (double)b->ibuf[i];
    }
    for (int k = 0; k < g->nrecord_links; k++) {
        const Link *l = &g->links[g->record_links[k]];
        row[c++] = (double)l->count;
        row[c++] = link_age(l, ticks_done);
    }
    g->nrows++;
    return 1;
}

static int step_tick(Group *g, long long tick) {
    sample_scripted(g, tick);
    if (g->jacobi) {
        for (int k = 0; k < g->nunits; k++)
            if (is_due(g, tick, g->units[k].column) && !feed(g, k, tick)) return 0;
        for (int k = 0; k < g->nunits; k++)
            if (is_due(g, tick, g->units[k].column) && !advance(g, k, tick)) return 0;
        return 1;
    }
    for (int k = 0; k < g->nunits; k++) {
        if (!is_due(g, tick, g->units[k].column)) continue;
        if (!feed(g, k, tick) || !advance(g, k, tick)) return 0;
    }
    return 1;
}

__attribute__((visibility("default")))
long long group_run(Group *g, long long n0, long long n1) {
    g->error.kind = FAIL_NONE;
    g->nrows = 0;
    for (int s = 0; s < g->nscripted; s++) g->scripted[s].next = 0;
    for (long long n = n0; n < n1; n++) {
        if (!step_tick(g, n)) return n - n0;
        if (g->record_column >= 0 && is_due(g, n, g->record_column) && g->nrows < g->max_rows &&
            !record_row(g, n + 1))
            return n + 1 - n0;
    }
    return n1 - n0;
}

__attribute__((visibility("default")))
int group_abi_version(void) { return 2; }

/* Whether this loop implements a loss model (what == 0) or a packet order (what == 1) by its code
 * (network.py's LOSS_KINDS codes, ORDERS): Python declines a run with any other, so that a channel
 * model added to network.py before its branch here runs in Python, never in C as if lossless. */
__attribute__((visibility("default")))
int group_implements(int what, int code) {
    /* telecosim new channel-model: group_implements codes above this line */
    if (what == 0) return code == LOSS_NONE || code == LOSS_BERNOULLI || code == LOSS_GILBERT;
    if (what == 1) return code == ORDER_FIFO || code == ORDER_REORDER;
    return 0;
}
