/* The master's stepping loop in C, for the rows of one block: the same calls, in the same order,
 * on the same frame as the Python loop in master.py (_Stepper.run), which stays the reference and
 * the fallback. Python keeps everything else: the block's realisation (noise, tabulated signals,
 * their switching), events between calls, flushing, divergence, signals and progress.
 *
 * Supported: plants read before the sweep (their injected inputs written first), sampled
 * participants, connections with gain and noise, Gauss-Seidel with re-reads of a plant whose
 * feedthrough input an earlier sampled participant drives, Jacobi, state-dependent signals
 * (amplitude * sin(x) or amplitude * x of an output, with start and stop), Integer / Boolean
 * outputs read into the discrete frame, the human-operator model without tremor. Not supported
 * (the Python loop runs them): an operator's tremor, discrete connections. Compiled with -ffp-contract=off: a * b + c is two roundings, as
 * in Python.
 *
 * FMI 3.0: a participant with fmi3 set is called through FMI 3.0's signatures (the value count,
 * the step's out-arguments, one-byte Booleans widened into the discrete frame); the rest is equal.
 *
 * Step times: with a timing frame, each participant's fmi2DoStep is timed around the call, and
 * the whole row, on CLOCK_MONOTONIC (Python's time.monotonic_ns reads the same clock). Pacing:
 * with a period, row k waits for its release t0 + k * period with an absolute-deadline sleep
 * (no drift: a late step does not shift the later ones), and records how late it started. */
#define _POSIX_C_SOURCE 200112L
#include <errno.h>
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <time.h>

#include "operator.h" /* the human-operator model, shared with the ArmOperator FMU (fmus/native/) */

typedef int (*set_real_f)(void *, const unsigned *, size_t, const double *);
typedef int (*get_real_f)(void *, const unsigned *, size_t, double *);
typedef int (*get_int_f)(void *, const unsigned *, size_t, int *);
typedef int (*do_step_f)(void *, double, double, int);
typedef int (*set_real3_f)(void *, const unsigned *, size_t, const double *, size_t);
typedef int (*get_real3_f)(void *, const unsigned *, size_t, double *, size_t);
typedef int (*get_int3_f)(void *, const unsigned *, size_t, int *, size_t);
typedef int (*get_bool3_f)(void *, const unsigned *, size_t, bool *, size_t);
typedef int (*do_step3_f)(void *, double, double, bool, bool *, bool *, bool *, double *);

enum { CALL_SET = 0, CALL_GET = 1, CALL_STEP = 2, CALL_GET_DISCRETE = 3 };
#define FMI_WARNING 1

typedef struct {
    long dst, this_step, src;
    double gain;
    const double *noise; /* per row of the block */
} Link;

typedef struct {
    void *comp;
    set_real_f set_real;
    get_real_f get_real;
    do_step_f do_step;
    long sampled;
    const unsigned *out_vr; long n_out, out_col;
    const unsigned *pre_vr; long n_pre, pre_col;
    const unsigned *sweep_vr; long n_sweep, sweep_col;
    const unsigned *conn_vr; long n_conn, conn_col;
    const Link *links; long n_links;
    get_int_f d_get[2]; const unsigned *d_vr[2]; long d_n[2], d_col[2]; long n_discrete;
    const long *refresh; long n_refresh; /* participants read again after this one steps */
    long fmi3; long d_bool[2]; /* FMI 3.0's calls; d_get[i] reads one-byte Booleans */
} Part;

/* the calls of one participant, in its FMI version's signatures */
static int set_real(const Part *p, const unsigned *vr, long n, const double *v) {
    return p->fmi3 ? ((set_real3_f)p->set_real)(p->comp, vr, (size_t)n, v, (size_t)n)
                   : p->set_real(p->comp, vr, (size_t)n, v);
}
static int get_real(const Part *p, const unsigned *vr, long n, double *v) {
    return p->fmi3 ? ((get_real3_f)p->get_real)(p->comp, vr, (size_t)n, v, (size_t)n)
                   : p->get_real(p->comp, vr, (size_t)n, v);
}
static int do_step(const Part *p, double t, double h) {
    bool event = false, terminate = false, early = false;
    double last = 0.0;
    return p->fmi3 ? ((do_step3_f)p->do_step)(p->comp, t, h, true, &event, &terminate, &early, &last)
                   : p->do_step(p->comp, t, h, 1);
}

typedef struct {
    long src, now; /* the output's column; read at this step (a plant) or the step before */
    double amplitude, start, stop;
    long sine;
} Term;

/* an injected human operator (operator.h), with its ring of what it saw; no tremor (that is drawn
 * from Python's generator) */
typedef struct {
    long src, now;
    double K, B, limit, ff_inertia, h;
    long delay_steps, n;
    double *history; long *count;       /* its state, kept by Python between calls */
    long lift;                           /* 0: sine target, 1: lift */
    double amplitude, frequency, ramp, lift_from, lift_to, lift_start, lift_duration;
} Operator;

typedef struct {
    long col, late;
    const double *values;        /* the tabulated part, per row */
    const unsigned char *on;     /* per row */
    const Term *terms; long n_terms;
    Operator *op;                /* or NULL */
} Signal;

/* the operator's torque at t after seeing theta (operator.h), from its plan and its state */
static double torque(Operator *o, double t, double theta) {
    OperatorLaw law = {o->K, o->B, o->ff_inertia, o->limit, (int)o->lift, o->amplitude, o->frequency, o->ramp,
                       o->lift_from, o->lift_to, o->lift_start, o->lift_duration};
    return operator_torque(&law, o->history, o->n, o->delay_steps, o->count, o->h, t, theta);
}

typedef struct {
    const Part *parts; long n_parts;          /* in the sweep's order */
    const long *pre; long n_pre;              /* the plants, read before the sweep */
    const long *state_reads; long n_state_reads;
    const Signal *signals; long n_signals;
    long jacobi, width, dwidth;
    double h;
    double *frame; int *dframe; long rows;    /* the block's rows */
    double *timing; long twidth;              /* per row: each part's doStep (s), the row's, its lateness; or NULL */
    double period_ns; long long t0_ns;        /* pacing: release of step k at t0 + k * period; period 0: none */
} Plan;

static long long now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (long long)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

/* wait for step k's release; how late (s) it began */
static double paced(const Plan *pl, long k) {
    long long release = pl->t0_ns + llround((double)k * pl->period_ns);
    long long now = now_ns();
    if (now < release) {
        struct timespec at = {(time_t)(release / 1000000000LL), (long)(release % 1000000000LL)};
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &at, NULL) == EINTR) {}
        now = now_ns();
    }
    return (double)(now - release) * 1e-9;
}

typedef struct {
    long part, call, status, step;
} Failure;

static int read_discrete(const Part *p, int *drow) {
    for (long i = 0; i < p->n_discrete; i++) {
        size_t n = (size_t)p->d_n[i];
        int status;
        if (!p->fmi3) {
            status = p->d_get[i](p->comp, p->d_vr[i], n, drow + p->d_col[i]);
        } else if (!p->d_bool[i]) {
            status = ((get_int3_f)p->d_get[i])(p->comp, p->d_vr[i], n, drow + p->d_col[i], n);
        } else {
            bool b[64];
            if (n > 64) return 3; /* fmi3Error: the Python side never plans more */
            status = ((get_bool3_f)p->d_get[i])(p->comp, p->d_vr[i], n, b, n);
            for (size_t j = 0; j < n; j++) drow[p->d_col[i] + (long)j] = b[j];
        }
        if (status > FMI_WARNING) return status;
    }
    return 0;
}

static void gather(const Link *links, long n, double *r, const double *prev, long row) {
    for (long i = 0; i < n; i++) {
        const Link *l = &links[i];
        r[l->dst] = (l->this_step ? r : prev)[l->src] * l->gain + l->noise[row];
    }
}

static int any_on(const Plan *pl, long late, long row) {
    for (long i = 0; i < pl->n_signals; i++)
        if (pl->signals[i].late == late && pl->signals[i].on[row]) return 1;
    return 0;
}

static void evaluate(const Plan *pl, long late, long row, double t, double *r, const double *prev) {
    for (long i = 0; i < pl->n_signals; i++) {
        const Signal *s = &pl->signals[i];
        if (s->late != late) continue;
        if (!s->on[row]) { r[s->col] = 0.0; continue; }
        double v = s->values[row];
        for (long j = 0; j < s->n_terms; j++) {
            const Term *term = &s->terms[j];
            double x = (term->now ? r : prev)[term->src];
            v += (term->start <= t && t < term->stop) ? term->amplitude * (term->sine ? sin(x) : x) : 0.0;
        }
        if (s->op) v += torque(s->op, t, (s->op->now ? r : prev)[s->op->src]);
        r[s->col] = v;
    }
}

#define FAIL(p, c, s) do { fail->part = (p); fail->call = (c); fail->status = (s); fail->step = k; return row - first_row; } while (0)

/* rows [first_row, end_row) of the block, step k0 at first_row; the rows done (end_row - first_row
 * when all went well, else the failing row, with the failure described) */
long armcosim_loop(const Plan *pl, long first_row, long end_row, long k0, Failure *fail) {
    const long B = pl->rows, W = pl->width, DW = pl->dwidth;
    const double h = pl->h;
    int status;
    for (long row = first_row; row < end_row; row++) {
        long k = k0 + (row - first_row);
        double t = (double)k * h;
        double *r = pl->frame + row * W;
        const double *prev = pl->frame + (row ? row - 1 : B - 1) * W;
        int *drow = pl->dframe + row * DW;
        double *tim = pl->timing ? pl->timing + row * pl->twidth : NULL;
        if (pl->period_ns > 0) {
            double late = paced(pl, k);
            if (tim) tim[pl->n_parts + 1] = late;
        }
        long long row_start = tim ? now_ns() : 0;
        if (any_on(pl, 0, row)) {
            for (long i = 0; i < pl->n_state_reads; i++) {
                const Part *p = &pl->parts[pl->state_reads[i]];
                if ((status = get_real(p, p->out_vr, p->n_out, r + p->out_col)) > FMI_WARNING)
                    FAIL(pl->state_reads[i], CALL_GET, status);
            }
            evaluate(pl, 0, row, t, r, prev);
        }
        for (long i = 0; i < pl->n_pre; i++) {
            const Part *p = &pl->parts[pl->pre[i]];
            if (p->n_pre && (status = set_real(p, p->pre_vr, p->n_pre, r + p->pre_col)) > FMI_WARNING)
                FAIL(pl->pre[i], CALL_SET, status);
            if ((status = get_real(p, p->out_vr, p->n_out, r + p->out_col)) > FMI_WARNING)
                FAIL(pl->pre[i], CALL_GET, status);
            if ((status = read_discrete(p, drow)) > FMI_WARNING) FAIL(pl->pre[i], CALL_GET_DISCRETE, status);
        }
        if (any_on(pl, 1, row)) evaluate(pl, 1, row, t, r, prev);
        if (pl->jacobi)
            for (long i = 0; i < pl->n_parts; i++) gather(pl->parts[i].links, pl->parts[i].n_links, r, prev, row);
        for (long i = 0; i < pl->n_parts; i++) {
            const Part *p = &pl->parts[i];
            if (!pl->jacobi) gather(p->links, p->n_links, r, prev, row);
            if (p->n_sweep && (status = set_real(p, p->sweep_vr, p->n_sweep, r + p->sweep_col)) > FMI_WARNING)
                FAIL(i, CALL_SET, status);
            long long before = tim ? now_ns() : 0;
            status = do_step(p, t, h);
            if (tim) tim[i] = (double)(now_ns() - before) * 1e-9;
            if (status > FMI_WARNING) FAIL(i, CALL_STEP, status);
            if (p->sampled) {
                if ((status = get_real(p, p->out_vr, p->n_out, r + p->out_col)) > FMI_WARNING)
                    FAIL(i, CALL_GET, status);
                if ((status = read_discrete(p, drow)) > FMI_WARNING) FAIL(i, CALL_GET_DISCRETE, status);
            }
            for (long j = 0; j < p->n_refresh; j++) {
                const Part *q = &pl->parts[p->refresh[j]];
                gather(q->links, q->n_links, r, prev, row);
                if ((status = set_real(q, q->conn_vr, q->n_conn, r + q->conn_col)) > FMI_WARNING)
                    FAIL(p->refresh[j], CALL_SET, status);
                if ((status = get_real(q, q->out_vr, q->n_out, r + q->out_col)) > FMI_WARNING)
                    FAIL(p->refresh[j], CALL_GET, status);
            }
        }
        if (tim) tim[pl->n_parts] = (double)(now_ns() - row_start) * 1e-9;
    }
    return end_row - first_row;
}
