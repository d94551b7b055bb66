/*
 * fmu_host.c -- a minimal FMI 2.0 / FMI 3.0 Co-Simulation host written in C (no Python).
 *
 * It dlopens FMU binaries, drives them through fmi2Instantiate / SetupExperiment
 * / Enter- and ExitInitializationMode / DoStep / GetReal / Terminate with a
 * logger on stderr, and prints CSV on stdout. A binary that exports
 * fmi3InstantiateCoSimulation is driven through the FMI 3.0 functions instead
 * (fmi3InstantiateCoSimulation without event mode or early return, start values set
 * in Instantiated, fmi3EnterInitializationMode at t = 0, fmi3DoStep, fmi3GetFloat64;
 * a step asking for event handling or termination is an error); GUID is then the
 * instantiation token and VR the FMI 3 value reference.
 *
 * Build:  gcc -O2 -o fmu_host fmu_host.c fmu_loader.c -ldl -lm  (-I<dir with fmi2Functions.h>)
 * For Windows or aarch64 Linux: zig cc -target x86_64-windows-gnu (aarch64-linux-gnu) ...
 * (fmi_runtime.host.build_c_host(directory, target)); the Windows build loads FMUs with
 * LoadLibraryA, and its binary runs under wine.
 * (fmu_loader.c, the dlopen + dlsym of the FMI functions, is shared with the native batch
 * master cosim/engine/native/batch_master.c.)
 *
 * Usage:
 *   fmu_host --plant SO GUID RESOURCE_URI [--controller SO GUID RESOURCE_URI]
 *            [--step H] [--stop T] [--every K] [--bench N]
 *            [--set-plant VR=VALUE]...       Real set before initialization
 *            [--set-controller VR=VALUE]...  (parameters, start values)
 *            [--set-controller-int VR=VALUE]...  Integer set before initialization
 *            [--input VR=VALUE]...           constant plant input (single mode)
 *            [--c2p CVR:PVR]...              controller output -> plant input
 *            [--p2c PVR:CVR]...              plant output -> controller input
 *            [--out NAME=VR]...              plant Real printed as a CSV column
 *            [--cout NAME=VR]...             controller Real printed as a column
 *
 * Single mode (no --controller): the plant runs with constant inputs.
 * Closed-loop mode: at each communication point t_k the plant outputs are
 * set as controller inputs, the controller outputs (direct feedthrough at a
 * sample) are set as plant inputs, then both do their step (t_k, h) -- the
 * coupling order of docs/usage.md, which adds no loop delay.
 * --bench N: instead of the CSV, time N plant round trips (set inputs, doStep,
 * get outputs) and print "median_ns=<median> n=<N>"; with --controller, time N
 * closed-loop steps and print the medians of the plant round trip and of the
 * controller round trip (set inputs, get outputs, doStep) as
 * "median_ns=<plant> controller_median_ns=<controller> controller_p99_ns=<99th
 * percentile> controller_max_ns=<worst> n=<N>".
 * Exit status: 0 on success, 2 if a call failed (details on stderr), 1 on
 * usage errors.
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#ifdef _WIN32
#include <windows.h> /* QueryPerformanceCounter */
#endif

#include "fmi2Functions.h"
#include "fmu_loader.h"

#define MAX_ITEMS 128

typedef struct {
    int fmi3;           /* 1: an FMI 3.0 binary, driven through fn3 / c3 */
    FmuFunctions fn;    /* the binary's FMI 2 functions (fmu_loader.h) */
    fmi2Component c;
    Fmu3Functions fn3;  /* the binary's FMI 3 functions */
    fmi3Instance c3;
} Fmu;

typedef struct { fmi2ValueReference vr; double value; int integer; } Assignment;
typedef struct { fmi2ValueReference from, to; } Link;
typedef struct { const char *name; fmi2ValueReference vr; } Column;

static void logger(fmi2ComponentEnvironment env, fmi2String instanceName, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    static const char *names[] = {"OK", "Warning", "Discard", "Error", "Fatal", "Pending"};
    va_list args;
    (void)env;
    fprintf(stderr, "[%s] %s %s: ", status <= fmi2Pending ? names[status] : "?",
            instanceName ? instanceName : "?", category ? category : "");
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

/* The FMI 3 logger; the instance environment is the instance name. */
static void logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                    fmi3String message) {
    logger(NULL, (fmi2String)env, (fmi2Status)status, category, "%s", message);
}

static void load(Fmu *f, const char *so) {
    char err[1024];
    f->fmi3 = fmu_is_fmi3(so);
    if ((f->fmi3 ? fmu_load3(&f->fn3, so, err, sizeof err) : fmu_load(&f->fn, so, err, sizeof err))
        != 0) {
        fprintf(stderr, "fmu_host: %s\n", err);
        exit(2);
    }
}

/* fmi2Status and fmi3Status number OK, Warning, Discard, Error, Fatal alike. */
static void check(int status, const char *what) {
    if (status > fmi2Warning) {
        fprintf(stderr, "fmu_host: %s failed with status %d\n", what, status);
        exit(2);
    }
}

/* The calls of both FMI versions the host makes, on one variable (or n Reals). */
static int getReals(Fmu *f, const fmi2ValueReference *vr, size_t n, double *values) {
    return f->fmi3 ? (int)f->fn3.getFloat64(f->c3, vr, n, values, n)
                   : (int)f->fn.getReal(f->c, vr, n, values);
}

static int setReal(Fmu *f, fmi2ValueReference vr, double value) {
    return f->fmi3 ? (int)f->fn3.setFloat64(f->c3, &vr, 1, &value, 1)
                   : (int)f->fn.setReal(f->c, &vr, 1, &value);
}

static int setInteger(Fmu *f, fmi2ValueReference vr, int value) {
    const fmi3Int32 i3 = value;
    const fmi2Integer i2 = value;
    return f->fmi3 ? (int)f->fn3.setInt32(f->c3, &vr, 1, &i3, 1)
                   : (int)f->fn.setInteger(f->c, &vr, 1, &i2);
}

static void doStep(Fmu *f, double t, double h, const char *what) {
    if (f->fmi3) {
        fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;
        fmi3Float64 reached = t;
        check(f->fn3.doStep(f->c3, t, h, fmi3True, &event, &terminate, &early, &reached), what);
        if (event || terminate || early) {
            fprintf(stderr, "fmu_host: %s asked for %s at t = %.17g\n", what,
                    event ? "event handling" : terminate ? "termination" : "an early return",
                    reached);
            exit(2);
        }
    } else {
        check(f->fn.doStep(f->c, t, h, fmi2True), what);
    }
}

static void finish(Fmu *f, const char *what) {
    if (f->fmi3) {
        check(f->fn3.terminate(f->c3), what);
        f->fn3.freeInstance(f->c3);
    } else {
        check(f->fn.terminate(f->c), what);
        f->fn.freeInstance(f->c);
    }
}

static void setAll(Fmu *f, const Assignment *a, int n, const char *what) {
    for (int k = 0; k < n; k++)
        check(a[k].integer ? setInteger(f, a[k].vr, (int)a[k].value)
                           : setReal(f, a[k].vr, a[k].value), what);
}

static void start(Fmu *f, const char *name, const char *guid, const char *resources,
                  const Assignment *sets, int nsets) {
    if (f->fmi3) {
        f->c3 = f->fn3.instantiate(name, guid, resources, fmi3False, fmi3False, fmi3False,
                                   fmi3False, NULL, 0, (fmi3InstanceEnvironment)name, logger3,
                                   NULL);
        if (!f->c3) {
            fprintf(stderr, "fmu_host: fmi3InstantiateCoSimulation returned NULL for %s\n",
                    name);
            exit(2);
        }
        setAll(f, sets, nsets, "fmi3SetFloat64 (start values)");
        check(f->fn3.enterInit(f->c3, fmi3False, 0.0, 0.0, fmi3False, 0.0),
              "fmi3EnterInitializationMode");
        check(f->fn3.exitInit(f->c3), "fmi3ExitInitializationMode");
        return;
    }
    f->c = f->fn.instantiate(name, fmi2CoSimulation, guid, resources, &callbacks, fmi2False,
                             fmi2False);
    if (!f->c) {
        fprintf(stderr, "fmu_host: fmi2Instantiate returned NULL for %s\n", name);
        exit(2);
    }
    check(f->fn.setupExperiment(f->c, fmi2False, 0.0, 0.0, fmi2False, 0.0), "fmi2SetupExperiment");
    setAll(f, sets, nsets, "fmi2SetReal (start values)");
    check(f->fn.enterInit(f->c), "fmi2EnterInitializationMode");
    check(f->fn.exitInit(f->c), "fmi2ExitInitializationMode");
}

/* Copy each link's source Real of `from` into its target of `to`. */
static void transfer(Fmu *from, Fmu *to, const Link *links, int n) {
    for (int k = 0; k < n; k++) {
        double value;
        check(getReals(from, &links[k].from, 1, &value), "fmi2GetReal (link)");
        check(setReal(to, links[k].to, value), "fmi2SetReal (link)");
    }
}

static void printRow(double t, Fmu *p, const Column *out, int nout, Fmu *c, const Column *cout,
                     int ncout) {
    double value;
    printf("%.17g", t);
    for (int k = 0; k < nout; k++) {
        check(getReals(p, &out[k].vr, 1, &value), "fmi2GetReal (output)");
        printf(",%.17g", value);
    }
    for (int k = 0; k < ncout; k++) {
        check(getReals(c, &cout[k].vr, 1, &value), "fmi2GetReal (controller output)");
        printf(",%.17g", value);
    }
    printf("\n");
}

static int compareDouble(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

#ifdef _WIN32
static double now(void) {
    LARGE_INTEGER count, frequency;
    QueryPerformanceCounter(&count);
    QueryPerformanceFrequency(&frequency);
    return (double)count.QuadPart / (double)frequency.QuadPart;
}
#else
static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}
#endif

static void usage(void) {
    fprintf(stderr, "usage: fmu_host --plant SO GUID URI [--controller SO GUID URI] [--step H] "
                    "[--stop T] [--every K] [--bench N] [--set-plant VR=V] "
                    "[--set-controller VR=V] [--input VR=V] [--c2p CVR:PVR] [--p2c PVR:CVR] "
                    "[--out NAME=VR] [--cout NAME=VR]\n");
    exit(1);
}

static void parseAssignment(const char *s, Assignment *a) {
    unsigned vr;
    if (sscanf(s, "%u=%lf", &vr, &a->value) != 2) usage();
    a->vr = vr;
    a->integer = 0;
}

static void parseLink(const char *s, Link *l) {
    unsigned from, to;
    if (sscanf(s, "%u:%u", &from, &to) != 2) usage();
    l->from = from;
    l->to = to;
}

static void parseColumn(char *s, Column *c) {
    char *eq = strchr(s, '=');
    if (!eq) usage();
    *eq = '\0';
    c->name = s;
    c->vr = (fmi2ValueReference)strtoul(eq + 1, NULL, 10);
}

int main(int argc, char **argv) {
    const char *pso = NULL, *pguid = NULL, *puri = NULL, *cso = NULL, *cguid = NULL, *curi = NULL;
    double h = 1e-3, stop = 1.0;
    long every = 1, bench = 0;
    Assignment psets[MAX_ITEMS], csets[MAX_ITEMS], inputs[MAX_ITEMS];
    Link c2p[MAX_ITEMS], p2c[MAX_ITEMS];
    Column out[MAX_ITEMS], cout[MAX_ITEMS];
    int npsets = 0, ncsets = 0, ninputs = 0, nc2p = 0, np2c = 0, nout = 0, ncout = 0;
    Fmu plant = {0}, controller = {0};

    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        int more = argc - i - 1;
#define NEED(n) if (more < (n)) usage()
#define ADD(arr, n) if ((n) >= MAX_ITEMS) usage(); else
        if (!strcmp(a, "--plant")) { NEED(3); pso = argv[++i]; pguid = argv[++i]; puri = argv[++i]; }
        else if (!strcmp(a, "--controller")) { NEED(3); cso = argv[++i]; cguid = argv[++i]; curi = argv[++i]; }
        else if (!strcmp(a, "--step")) { NEED(1); h = atof(argv[++i]); }
        else if (!strcmp(a, "--stop")) { NEED(1); stop = atof(argv[++i]); }
        else if (!strcmp(a, "--every")) { NEED(1); every = atol(argv[++i]); }
        else if (!strcmp(a, "--bench")) { NEED(1); bench = atol(argv[++i]); }
        else if (!strcmp(a, "--set-plant")) { NEED(1); ADD(psets, npsets) parseAssignment(argv[++i], &psets[npsets++]); }
        else if (!strcmp(a, "--set-controller")) { NEED(1); ADD(csets, ncsets) parseAssignment(argv[++i], &csets[ncsets++]); }
        else if (!strcmp(a, "--set-controller-int")) { NEED(1); ADD(csets, ncsets) { parseAssignment(argv[++i], &csets[ncsets]); csets[ncsets++].integer = 1; } }
        else if (!strcmp(a, "--input")) { NEED(1); ADD(inputs, ninputs) parseAssignment(argv[++i], &inputs[ninputs++]); }
        else if (!strcmp(a, "--c2p")) { NEED(1); ADD(c2p, nc2p) parseLink(argv[++i], &c2p[nc2p++]); }
        else if (!strcmp(a, "--p2c")) { NEED(1); ADD(p2c, np2c) parseLink(argv[++i], &p2c[np2c++]); }
        else if (!strcmp(a, "--out")) { NEED(1); ADD(out, nout) parseColumn(argv[++i], &out[nout++]); }
        else if (!strcmp(a, "--cout")) { NEED(1); ADD(cout, ncout) parseColumn(argv[++i], &cout[ncout++]); }
        else usage();
    }
    if (!pso || !(h > 0) || every < 1) usage();

    load(&plant, pso);
    start(&plant, "plant", pguid, puri, psets, npsets);
    if (cso) {
        load(&controller, cso);
        start(&controller, "controller", cguid, curi, csets, ncsets);
    }

    if (bench > 0) {
        double *samples = (double *)malloc(sizeof(double) * (size_t)bench);
        double *csamples = (double *)malloc(sizeof(double) * (size_t)bench);
        fmi2ValueReference ovr[MAX_ITEMS];
        double ovalue[MAX_ITEMS], t = 0.0;
        for (int k = 0; k < nout; k++) ovr[k] = out[k].vr;
        setAll(&plant, inputs, ninputs, "fmi2SetReal (input)");
        for (long n = 0; n < bench; n++) {
            double t0 = now();
            if (cso) {
                transfer(&plant, &controller, p2c, np2c);
                transfer(&controller, &plant, c2p, nc2p);
                doStep(&controller, t, h, "fmi2DoStep (controller)");
                csamples[n] = now() - t0;
                t0 = now();
            }
            setAll(&plant, inputs, ninputs, "fmi2SetReal (input)");
            doStep(&plant, t, h, "fmi2DoStep");
            check(getReals(&plant, ovr, (size_t)nout, ovalue), "fmi2GetReal");
            samples[n] = now() - t0;
            t += h;
        }
        qsort(samples, (size_t)bench, sizeof(double), compareDouble);
        printf("median_ns=%.1f", 1e9 * samples[bench / 2]);
        if (cso) {
            qsort(csamples, (size_t)bench, sizeof(double), compareDouble);
            printf(" controller_median_ns=%.1f controller_p99_ns=%.1f controller_max_ns=%.1f",
                   1e9 * csamples[bench / 2], 1e9 * csamples[bench - 1 - bench / 100],
                   1e9 * csamples[bench - 1]);
        }
        printf(" n=%ld\n", bench);
        free(samples);
        free(csamples);
    } else {
        long steps = (long)(stop / h + 0.5);
        printf("time");
        for (int k = 0; k < nout; k++) printf(",%s", out[k].name);
        for (int k = 0; k < ncout; k++) printf(",%s", cout[k].name);
        printf("\n");
        setAll(&plant, inputs, ninputs, "fmi2SetReal (input)");
        printRow(0.0, &plant, out, nout, &controller, cout, cso ? ncout : 0);
        for (long n = 0; n < steps; n++) {
            double t = n * h;
            if (cso) {
                transfer(&plant, &controller, p2c, np2c);
                transfer(&controller, &plant, c2p, nc2p);
                doStep(&controller, t, h, "fmi2DoStep (controller)");
            }
            doStep(&plant, t, h, "fmi2DoStep (plant)");
            if ((n + 1) % every == 0 || n + 1 == steps)
                printRow((n + 1) * h, &plant, out, nout, &controller, cout, cso ? ncout : 0);
        }
    }

    finish(&plant, "fmi2Terminate");
    if (cso) finish(&controller, "fmi2Terminate (controller)");
    return 0;
}
