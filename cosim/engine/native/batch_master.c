/*
 * batch_master.c -- the co-simulation master of cosim.engine.master in C, for many runs.
 *
 * Loads the binaries of two FMI 2.0 Co-Simulation FMUs (nb_open, with the loader
 * fmi_runtime/host/fmu_loader.c it shares with the C host), and runs
 * closed loops of a controller against a plant (nb_run): instantiate, set the values
 * before initialization, initialize, step on the fixed grid t_n = t0 + n h with the
 * coupling order and the transport latency of the Python master, record the requested
 * Real variables at every t_n into caller-owned buffers, terminate, free the instance.
 * The library stays loaded between runs. Everything else (model descriptions, value
 * references, metrics, messages) is the Python driver's job (driver.py).
 *
 * Coupling (spec->coupling), at every t_n, n = 0 .. N:
 *   Gauss-Seidel (0), the order of cosim/engine/master.py:
 *     (1) y := plant outputs          (2) controller inputs := y
 *     (3) u := controller outputs, pushed into the latency FIFO
 *     (4) plant inputs := FIFO output u(t_{n-L}) (zeros for n < L)
 *     (5) record the controller's and the plant's variables
 *     (6) doStep controller, then plant, over [t_n, t_n + h] (not after t_N)
 *   Jacobi (1), as defined in the docstring of cosim/engine/master.py: at t_0 as
 *     Gauss-Seidel; from t_1 on the controller outputs are read (and recorded) right
 *     after its doStep, BEFORE its inputs y(t_n) are set, i.e. (1) y := plant outputs,
 *     (2) u := controller outputs, (3) controller inputs := y, then (4)-(6) as above.
 *
 * Clock (spec->clock_ns), as Timing.clock: t_n = t0 + n h and steps h, or libcosim's
 * integer nanoseconds T_n = T0 + n H, passed as T_n / 1e9 with steps t_{n+1} - t_n.
 *
 * Stop rule (spec->n_stop conditions, cosim/engine/stop.py): after the plant's row of t_n
 * is recorded, each condition's polynomial is evaluated on the recorded row of its side,
 * term by term and left to right as the Python master does (t = c, t = t * a, t = t * b;
 * acc = t_0, acc = acc + t_j), and compared ("<=": holds unless acc > threshold; ">":
 * holds unless acc <= threshold). At the first t_n where one holds the run ends there
 * (no doStep), nb_outcome.stopped = 1 + the index of the first condition that holds.
 *
 * Streaming: the recording buffers hold spec->capacity rows. When they are full, the
 * caller's spec->flush(ctx, rows) takes them (a nonzero return aborts the run:
 * nb_outcome.aborted) and the next rows start at row 0 again; nb_outcome.base is the
 * communication point of row 0 when nb_run returns (rows base .. rows - 1 are in the
 * buffers for the caller to take).
 *
 * Errors: every FMI status is checked. Warning is counted; Discard, Error, Fatal (or
 * anything else) stop the run, and nb_outcome names the participant, the function, the
 * time and the status. The FMU's log messages (the logger callback, formatted with
 * vsnprintf) are kept per FMU, the newest NB_LOG_KEEP of them.
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_loader.h"

#define NB_LOG_KEEP 8
#define NB_LOG_LEN 512

typedef struct {
    FmuFunctions fn; /* the binary's FMI functions (fmi_runtime/host/fmu_loader.h) */
    fmi2Component c;
    fmi2CallbackFunctions callbacks;
    long warnings;
    long n_log; /* messages logged since nb_clear_log */
    char log[NB_LOG_KEEP][NB_LOG_LEN];
} nb_fmu;

/* One run: grid, values set before initialization, connections, recording. */
typedef struct {
    const char *instance_name, *guid, *resource_uri;
    int n_set;
    const int *set_type; /* 0 Real, 1 Integer, 2 Boolean */
    const unsigned *set_vr;
    const double *set_value;
    int n_rec;
    const unsigned *rec_vr;
    double *rec; /* capacity x n_rec, row-major (spec->capacity) */
} nb_side;

/* Takes the first `rows` rows of the recording buffers; nonzero aborts the run. */
typedef int (*nb_flush)(void *ctx, long rows);

typedef struct {
    double t0, h;
    long n_steps;
    long latency;
    int coupling;           /* 0 Gauss-Seidel, 1 Jacobi */
    int clock_ns;           /* 0: t_n = t0 + n h; 1: t_n = (T0 + n H) / 1e9 in nanoseconds */
    long long t0_ns, h_ns; /* T0, H (clock_ns) */
    int n_c2p;    /* controller output c_out[k] -> plant input p_in[k] */
    const unsigned *c_out, *p_in;
    int n_p2c; /* plant output p_out[k] -> controller input c_in[k] */
    const unsigned *p_out, *c_in;
    nb_side controller, plant;
    /* the stop rule: condition k reads the recorded row of side stop_side[k] (0 controller,
     * 1 plant), has the terms stop_terms[k] .. stop_terms[k + 1] - 1 and the comparison
     * stop_op[k] (0 "<=", 1 ">") with stop_threshold[k]; a term is term_coef[j] times the
     * recorded columns term_a[j] and term_b[j] (-1: none) */
    int n_stop;
    const int *stop_side, *stop_op, *stop_terms;
    const double *stop_threshold;
    const double *term_coef;
    const int *term_a, *term_b;
    long capacity; /* rows of the recording buffers (rec) */
    nb_flush flush;
    void *flush_ctx;
} nb_spec;

typedef struct {
    long rows;     /* communication points recorded */
    int failed;    /* 0: complete, 1: a call failed (or fmi2Instantiate returned NULL) */
    int phase;     /* where it failed: 1 instantiation, 2 initialization, 3 the loop */
    int who;       /* 0 controller, 1 plant */
    int status;    /* the failing call's fmi2Status */
    int set_index; /* index of the failing value set before initialization, or -1 */
    long n_log;    /* messages the failing FMU had logged when it failed */
    double time;
    char function[48];
    long base;   /* communication point of buffer row 0 at the end */
    int stopped; /* 0, or 1 + the index of the stop condition that ended the run */
    int aborted; /* 1 if spec->flush asked to abort the run */
} nb_outcome;

static void logger(fmi2ComponentEnvironment env, fmi2String instanceName, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    static const char *names[] = {"OK", "Warning", "Discard", "Error", "Fatal", "Pending"};
    nb_fmu *f = (nb_fmu *)env;
    char *slot = f->log[f->n_log % NB_LOG_KEEP];
    int used;
    va_list args;
    (void)instanceName;
    (void)category;
    if (status >= 0 && status <= fmi2Pending)
        used = snprintf(slot, NB_LOG_LEN, "[%s] ", names[status]);
    else
        used = snprintf(slot, NB_LOG_LEN, "[%d] ", (int)status);
    va_start(args, message);
    vsnprintf(slot + used, (size_t)(NB_LOG_LEN - used), message ? message : "", args);
    va_end(args);
    f->n_log++;
}

/* Load an FMU binary; NULL with a message in err (naming the file, or the symbol). */
nb_fmu *nb_open(const char *so, char *err, int errlen) {
    nb_fmu *f = (nb_fmu *)calloc(1, sizeof(nb_fmu));
    if (!f) {
        snprintf(err, (size_t)errlen, "out of memory loading %s", so);
        return NULL;
    }
    if (fmu_load(&f->fn, so, err, (size_t)errlen) != 0) {
        free(f);
        return NULL;
    }
    f->callbacks.logger = logger;
    f->callbacks.allocateMemory = calloc;
    f->callbacks.freeMemory = free;
    f->callbacks.componentEnvironment = f;
    return f;
}

void nb_close(nb_fmu *f) {
    if (!f) return;
    fmu_unload(&f->fn);
    free(f);
}

/* Messages logged so far, and message number k (still kept if k >= n_log - NB_LOG_KEEP). */
long nb_log_count(const nb_fmu *f) { return f->n_log; }

const char *nb_log_message(const nb_fmu *f, long k) { return f->log[k % NB_LOG_KEEP]; }

long nb_warnings(const nb_fmu *f) { return f->warnings; }

/* Record a failure of `who`'s call `function` at time t; 1 if the run must stop. */
static int failed(nb_fmu *f, fmi2Status s, int who, const char *function, double t,
                  nb_outcome *o) {
    if (s == fmi2OK) return 0;
    if (s == fmi2Warning) {
        f->warnings++;
        return 0;
    }
    o->failed = 1;
    o->who = who;
    o->status = (int)s;
    o->n_log = f->n_log;
    o->time = t;
    snprintf(o->function, sizeof o->function, "%s", function);
    return 1;
}

static int instantiate(nb_fmu *f, const nb_side *side, int who, nb_outcome *o) {
    f->warnings = 0;
    f->n_log = 0;
    f->c = f->fn.instantiate(side->instance_name, fmi2CoSimulation, side->guid,
                             side->resource_uri, &f->callbacks, fmi2False, fmi2False);
    if (!f->c) {
        o->failed = 1;
        o->who = who;
        o->n_log = f->n_log;
        snprintf(o->function, sizeof o->function, "fmi2Instantiate");
        return 1;
    }
    return 0;
}

static int initialize(nb_fmu *f, const nb_side *side, int who, double t0, nb_outcome *o) {
    static const char *setters[] = {"fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean"};
    if (failed(f, f->fn.setupExperiment(f->c, fmi2False, 0.0, t0, fmi2False, 0.0), who,
               "fmi2SetupExperiment", t0, o))
        return 1;
    for (int k = 0; k < side->n_set; k++) {
        const fmi2ValueReference vr = side->set_vr[k];
        fmi2Status s;
        if (side->set_type[k] == 0) {
            fmi2Real value = side->set_value[k];
            s = f->fn.setReal(f->c, &vr, 1, &value);
        } else if (side->set_type[k] == 1) {
            fmi2Integer value = (fmi2Integer)side->set_value[k];
            s = f->fn.setInteger(f->c, &vr, 1, &value);
        } else {
            fmi2Boolean value = side->set_value[k] != 0.0;
            s = f->fn.setBoolean(f->c, &vr, 1, &value);
        }
        if (failed(f, s, who, setters[side->set_type[k]], t0, o)) {
            o->set_index = k;
            return 1;
        }
    }
    if (failed(f, f->fn.enterInit(f->c), who, "fmi2EnterInitializationMode", t0, o)) return 1;
    return failed(f, f->fn.exitInit(f->c), who, "fmi2ExitInitializationMode", t0, o);
}

/* Record the side's variables into buffer row `row`. */
static int record(nb_fmu *f, const nb_side *side, int who, long row, double t, nb_outcome *o) {
    if (!side->n_rec) return 0;
    return failed(f, f->fn.getReal(f->c, side->rec_vr, (size_t)side->n_rec,
                                   side->rec + row * side->n_rec),
                  who, "fmi2GetReal", t, o);
}

/* 1 + the index of the first stop condition holding on buffer row `row`, or 0. */
static int stop_hit(const nb_spec *sp, long row) {
    for (int k = 0; k < sp->n_stop; k++) {
        const nb_side *side = sp->stop_side[k] ? &sp->plant : &sp->controller;
        const double *values = side->rec + row * side->n_rec;
        double acc = 0.0;
        for (int j = sp->stop_terms[k]; j < sp->stop_terms[k + 1]; j++) {
            double term = sp->term_coef[j];
            if (sp->term_a[j] >= 0) term = term * values[sp->term_a[j]];
            if (sp->term_b[j] >= 0) term = term * values[sp->term_b[j]];
            acc = j == sp->stop_terms[k] ? term : acc + term;
        }
        if (sp->stop_op[k] == 0 ? !(acc > sp->stop_threshold[k])
                                : !(acc <= sp->stop_threshold[k]))
            return k + 1;
    }
    return 0;
}

static int read_controller(nb_fmu *ctl, const nb_spec *sp, long row, double t, double *u,
                           nb_outcome *o) {
    if (sp->n_c2p &&
        failed(ctl, ctl->fn.getReal(ctl->c, sp->c_out, (size_t)sp->n_c2p, u), 0, "fmi2GetReal",
               t, o))
        return 1;
    return record(ctl, &sp->controller, 0, row, t, o);
}

static int set_controller(nb_fmu *ctl, const nb_spec *sp, double t, const double *y,
                          nb_outcome *o) {
    return sp->n_p2c &&
           failed(ctl, ctl->fn.setReal(ctl->c, sp->c_in, (size_t)sp->n_p2c, y), 0, "fmi2SetReal",
                  t, o);
}

/* t_n of the clock (cosim/engine/master.py, Timing.time). */
static double time_at(const nb_spec *sp, long n) {
    if (sp->clock_ns) return (double)(sp->t0_ns + (long long)n * sp->h_ns) / 1e9;
    return sp->t0 + (double)n * sp->h;
}

/* The coupling loop (file comment); 1 if a call failed or the flush aborted the run. */
static int loop(nb_fmu *ctl, nb_fmu *plt, const nb_spec *sp, double *y, double *fifo,
                const double *zeros, nb_outcome *o) {
    const long lat = sp->latency, slots = sp->latency + 1;
    for (long n = 0; n <= sp->n_steps; n++) {
        long row = n - o->base;
        if (row == sp->capacity) { /* the buffers are full: the caller takes them */
            if (sp->flush && sp->flush(sp->flush_ctx, sp->capacity)) {
                o->failed = 1;
                o->aborted = 1;
                return 1;
            }
            o->base = n;
            row = 0;
        }
        const double t = time_at(sp, n);
        const double step = sp->clock_ns ? time_at(sp, n + 1) - t : sp->h;
        double *u = fifo + (n % slots) * sp->n_c2p;
        const double *applied = n >= lat ? fifo + ((n - lat) % slots) * sp->n_c2p : zeros;
        const double t_applied = time_at(sp, n >= lat ? n - lat : 0);
        if (sp->n_p2c &&
            failed(plt, plt->fn.getReal(plt->c, sp->p_out, (size_t)sp->n_p2c, y), 1, "fmi2GetReal",
                   t, o))
            return 1;
        if (sp->coupling == 1 && n > 0) {
            if (read_controller(ctl, sp, row, t, u, o) || set_controller(ctl, sp, t, y, o))
                return 1;
        } else if (set_controller(ctl, sp, t, y, o) || read_controller(ctl, sp, row, t, u, o)) {
            return 1;
        }
        if (sp->n_c2p &&
            failed(plt, plt->fn.setReal(plt->c, sp->p_in, (size_t)sp->n_c2p, applied), 1,
                   "fmi2SetReal", t_applied, o))
            return 1;
        if (record(plt, &sp->plant, 1, row, t, o)) return 1;
        o->rows = n + 1;
        if (sp->n_stop && (o->stopped = stop_hit(sp, row)) != 0) return 0;
        if (n < sp->n_steps) {
            if (failed(ctl, ctl->fn.doStep(ctl->c, t, step, fmi2True), 0, "fmi2DoStep", t, o))
                return 1;
            if (failed(plt, plt->fn.doStep(plt->c, t, step, fmi2True), 1, "fmi2DoStep", t, o))
                return 1;
        }
    }
    return 0;
}

static void release(nb_fmu *f, int terminate) {
    if (!f->c) return;
    if (terminate) f->fn.terminate(f->c); /* its status does not change the result */
    f->fn.freeInstance(f->c);
    f->c = NULL;
}

/*
 * One closed-loop run. Returns 0 when complete, 1 otherwise (details in *o; o->rows
 * points recorded). The instances are freed before returning; after a Fatal status
 * the caller should reload the library (nb_close, nb_open).
 */
int nb_run(nb_fmu *ctl, nb_fmu *plt, const nb_spec *sp, nb_outcome *o) {
    int stop;
    size_t fifo_len = (size_t)(sp->latency + 1) * (size_t)(sp->n_c2p ? sp->n_c2p : 1);
    double *fifo = (double *)calloc(fifo_len, sizeof(double));
    double *zeros = (double *)calloc((size_t)(sp->n_c2p ? sp->n_c2p : 1), sizeof(double));
    double *y = (double *)calloc((size_t)(sp->n_p2c ? sp->n_p2c : 1), sizeof(double));
    memset(o, 0, sizeof *o);
    o->set_index = -1;
    if (!fifo || !zeros || !y) {
        free(fifo);
        free(zeros);
        free(y);
        o->failed = 1;
        snprintf(o->function, sizeof o->function, "out of memory");
        return 1;
    }
    ctl->c = plt->c = NULL;
    o->phase = 1;
    stop = instantiate(ctl, &sp->controller, 0, o) || instantiate(plt, &sp->plant, 1, o);
    if (!stop) {
        o->phase = 2;
        stop = initialize(ctl, &sp->controller, 0, sp->t0, o) ||
               initialize(plt, &sp->plant, 1, sp->t0, o);
    }
    if (!stop) {
        o->phase = 3;
        stop = loop(ctl, plt, sp, y, fifo, zeros, o);
    }
    /* no fmi2Terminate for the FMU that failed (nor for any after Fatal) */
    {
        const int call_failed = o->failed && !o->aborted;
        release(ctl, !(call_failed && (o->who == 0 || o->status == fmi2Fatal)));
        release(plt, !(call_failed && (o->who == 1 || o->status == fmi2Fatal)));
    }
    free(fifo);
    free(zeros);
    free(y);
    return stop;
}
