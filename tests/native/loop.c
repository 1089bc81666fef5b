/* A plain C co-simulation master with no Python: dlopen a controller FMU and a plant FMU, couple
 * them in armcosim's Gauss-Seidel order at a fixed step and replay the injected inputs from a
 * table, so that the closed loop of a scenario (Fig. 10) runs with nothing but libc, libm and libdl.
 *
 * Built from fmpy's FMI 2.0 headers, or with -DLOOP_FMI3 from its FMI 3.0 headers for the FMI 3.0
 * FMUs: the loop is the same, only the few calls below (the FMI layer of the host) differ.
 *
 * usage: loop PLAN TABLE > out.csv
 * PLAN, one directive per line (names are "controller" and "plant"):
 *   step H N                       communication step (s) and number of steps
 *   fmu NAME LIBRARY GUID WHERE    the controller first, then the plant (WHERE: the resources
 *                                  folder, a file: URI for FMI 2.0, a path for FMI 3.0)
 *   real|int|bool NAME VR VALUE... a start value (FMI 3.0: an array's values), set before initialisation
 *   string NAME VR VALUE           (VALUE is the rest of the line; may be empty)
 *   link FROM VR TO VR NOISECOL    TO.VR = FROM.VR (+ the table's column NOISECOL; -1: none)
 *   inject NAME VR COL             NAME.VR = the table's column COL, before the plant is read
 *   event NAME VR COL              Boolean input = column COL (0/1), set at the start of each step
 *   output NAME VR LABEL           printed each step (the plant's before its step, the
 *                                  controller's after its own), as armcosim logs them
 * TABLE: a CSV with one header line and one row per step (column 0 is time).
 * Step k, as armcosim's master: events; the plant's injected inputs set and its outputs read;
 * the controller's inputs set from them, its doStep and its outputs read; the plant's u set and
 * its doStep. The time spent in the loop goes to stderr ("loop_seconds S"). */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#ifdef LOOP_FMI3
#include "fmi3Functions.h"
#else
#include "fmi2Functions.h"
#include "logger.h"
#endif

#define MAXV 64
#define MAXN 256 /* values of one start line: an FMI 3.0 array (the regulator's Af has 144) */

static int die(const char *what) {
    fprintf(stderr, "loop: %s\n", what);
    return 2;
}

#define SYM(f, field, symbol) \
    if (!((f)->field = dlsym((f)->lib, symbol))) return die("missing " symbol);

#ifdef LOOP_FMI3
typedef struct {
    char name[32];
    void *lib;
    fmi3Instance c;
    fmi3InstantiateCoSimulationTYPE *instantiate;
    fmi3EnterInitializationModeTYPE *enter;
    fmi3ExitInitializationModeTYPE *exit_init;
    fmi3SetFloat64TYPE *set_real;
    fmi3GetFloat64TYPE *get_real;
    fmi3SetInt32TYPE *set_integer;
    fmi3SetBooleanTYPE *set_boolean;
    fmi3SetStringTYPE *set_string;
    fmi3DoStepTYPE *do_step;
    fmi3TerminateTYPE *terminate;
    fmi3FreeInstanceTYPE *free_instance;
} Fmu;

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env; (void)category;
    fprintf(stderr, "[%d] %s\n", (int)status, message);
}

static int load(Fmu *f, const char *name, const char *library, const char *token, const char *resources) {
    snprintf(f->name, sizeof f->name, "%s", name);
    if (!(f->lib = dlopen(library, RTLD_NOW | RTLD_LOCAL))) return die(dlerror());
    SYM(f, instantiate, "fmi3InstantiateCoSimulation")
    SYM(f, enter, "fmi3EnterInitializationMode") SYM(f, exit_init, "fmi3ExitInitializationMode")
    SYM(f, set_real, "fmi3SetFloat64") SYM(f, get_real, "fmi3GetFloat64") SYM(f, set_integer, "fmi3SetInt32")
    SYM(f, set_boolean, "fmi3SetBoolean") SYM(f, set_string, "fmi3SetString") SYM(f, do_step, "fmi3DoStep")
    SYM(f, terminate, "fmi3Terminate") SYM(f, free_instance, "fmi3FreeInstance")
    f->c = f->instantiate(name, token, resources, fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0, NULL, logger, NULL);
    return f->c ? 0 : die("fmi3InstantiateCoSimulation failed");
}

static int failed(int status) { return status > fmi3Warning; }
static int set_reals(Fmu *f, unsigned vr, const double *v, size_t n) { return failed(f->set_real(f->c, &vr, 1, v, n)); }
static int get_real(Fmu *f, unsigned vr, double *v) { return failed(f->get_real(f->c, &vr, 1, v, 1)); }
static int set_integers(Fmu *f, unsigned vr, const double *v, size_t n) {
    fmi3Int32 x[MAXN];
    for (size_t i = 0; i < n; i++) x[i] = (fmi3Int32)v[i];
    return failed(f->set_integer(f->c, &vr, 1, x, n));
}
static int set_booleans(Fmu *f, unsigned vr, const double *v, size_t n) {
    fmi3Boolean x[MAXN];
    for (size_t i = 0; i < n; i++) x[i] = v[i] != 0.0;
    return failed(f->set_boolean(f->c, &vr, 1, x, n));
}
static int set_string(Fmu *f, unsigned vr, const char *v) { return failed(f->set_string(f->c, &vr, 1, &v, 1)); }
static int initialise(Fmu *f) {
    return failed(f->enter(f->c, fmi3False, 0.0, 0.0, fmi3False, 0.0)) || failed(f->exit_init(f->c));
}
static int do_step(Fmu *f, double t, double h) {
    fmi3Boolean event, terminate, early;
    fmi3Float64 last;
    return failed(f->do_step(f->c, t, h, fmi3True, &event, &terminate, &early, &last));
}
#else
typedef struct {
    char name[32];
    void *lib;
    fmi2Component c;
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2SetBooleanTYPE *set_boolean;
    fmi2SetStringTYPE *set_string;
    fmi2DoStepTYPE *do_step;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *free_instance;
} Fmu;

static int load(Fmu *f, const char *name, const char *library, const char *guid, const char *uri) {
    static fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    snprintf(f->name, sizeof f->name, "%s", name);
    if (!(f->lib = dlopen(library, RTLD_NOW | RTLD_LOCAL))) return die(dlerror());
    SYM(f, instantiate, "fmi2Instantiate") SYM(f, setup, "fmi2SetupExperiment")
    SYM(f, enter, "fmi2EnterInitializationMode") SYM(f, exit_init, "fmi2ExitInitializationMode")
    SYM(f, set_real, "fmi2SetReal") SYM(f, get_real, "fmi2GetReal") SYM(f, set_integer, "fmi2SetInteger")
    SYM(f, set_boolean, "fmi2SetBoolean") SYM(f, set_string, "fmi2SetString") SYM(f, do_step, "fmi2DoStep")
    SYM(f, terminate, "fmi2Terminate") SYM(f, free_instance, "fmi2FreeInstance")
    f->c = f->instantiate(name, fmi2CoSimulation, guid, uri, &cb, fmi2False, fmi2False);
    if (!f->c) return die("fmi2Instantiate failed");
    return f->setup(f->c, fmi2False, 0.0, 0.0, fmi2False, 0.0) > fmi2Warning ? die("fmi2SetupExperiment failed") : 0;
}

static int failed(int status) { return status > fmi2Warning; }
static int set_reals(Fmu *f, unsigned vr, const double *v, size_t n) { return n != 1 || failed(f->set_real(f->c, &vr, 1, v)); }
static int get_real(Fmu *f, unsigned vr, double *v) { return failed(f->get_real(f->c, &vr, 1, v)); }
static int set_integers(Fmu *f, unsigned vr, const double *v, size_t n) {
    fmi2Integer x = (fmi2Integer)v[0];
    return n != 1 || failed(f->set_integer(f->c, &vr, 1, &x));
}
static int set_booleans(Fmu *f, unsigned vr, const double *v, size_t n) {
    fmi2Boolean x = v[0] != 0.0;
    return n != 1 || failed(f->set_boolean(f->c, &vr, 1, &x));
}
static int set_string(Fmu *f, unsigned vr, const char *v) { return failed(f->set_string(f->c, &vr, 1, &v)); }
static int initialise(Fmu *f) { return failed(f->enter(f->c)) || failed(f->exit_init(f->c)); }
static int do_step(Fmu *f, double t, double h) { return failed(f->do_step(f->c, t, h, fmi2True)); }
#endif

typedef struct { int from, to; unsigned from_vr, to_vr; int noise; } Link;
typedef struct { int fmu; unsigned vr; int col; } Column;
typedef struct { int fmu; unsigned vr; char label[64]; } Output;

static int index_of(Fmu *fmus, int n, const char *name) {
    for (int i = 0; i < n; i++)
        if (strcmp(fmus[i].name, name) == 0) return i;
    return -1;
}

int main(int argc, char **argv) {
    if (argc != 3) return die("usage: loop PLAN TABLE");
    FILE *plan = fopen(argv[1], "r");
    if (!plan) return die("cannot open the plan");
    Fmu fmus[2];
    Link links[MAXV];
    Column injects[MAXV], events[MAXV];
    Output outputs[MAXV];
    int nfmu = 0, nlink = 0, ninj = 0, nev = 0, nout = 0;
    long steps = 0;
    double h = 0.0;
    char line[8192];
    while (fgets(line, sizeof line, plan)) {
        char kind[16], a[4096], b[512], c[512], d[4096];
        unsigned vr, vr2;
        int col;
        line[strcspn(line, "\n")] = 0;
        if (sscanf(line, "%15s", kind) != 1) continue;
        if (!strcmp(kind, "step")) {
            if (sscanf(line, "step %lf %ld", &h, &steps) != 2) return die("bad step line");
        } else if (!strcmp(kind, "fmu")) {
            if (nfmu == 2 || sscanf(line, "fmu %511s %4095s %511s %4095s", b, a, c, d) != 4) return die("bad fmu line");
            if (load(&fmus[nfmu], b, a, c, d)) return 1;
            nfmu++;
        } else if (!strcmp(kind, "real") || !strcmp(kind, "int") || !strcmp(kind, "bool")) {
            double values[MAXN];
            size_t n = 0;
            int used = 0;
            if (sscanf(line, "%*s %511s %u %n", b, &vr, &used) != 2) return die("bad start line");
            for (char *p = line + used, *end = NULL; n < MAXN; p = end) {
                values[n] = strtod(p, &end);
                if (end == p) break;
                n++;
            }
            Fmu *f = &fmus[index_of(fmus, nfmu, b)];
            int bad = !n || (kind[0] == 'r' ? set_reals(f, vr, values, n)
                             : kind[0] == 'i' ? set_integers(f, vr, values, n) : set_booleans(f, vr, values, n));
            if (bad) return die(line);
        } else if (!strcmp(kind, "string")) {
            int used = 0;
            if (sscanf(line, "string %511s %u %n", b, &vr, &used) != 2) return die("bad string line");
            Fmu *f = &fmus[index_of(fmus, nfmu, b)];
            if (set_string(f, vr, line + used)) return die(line);
        } else if (!strcmp(kind, "link")) {
            if (nlink == MAXV || sscanf(line, "link %511s %u %511s %u %d", b, &vr, c, &vr2, &col) != 5)
                return die("bad link line");
            links[nlink++] = (Link){index_of(fmus, nfmu, b), index_of(fmus, nfmu, c), vr, vr2, col};
        } else if (!strcmp(kind, "inject") || !strcmp(kind, "event")) {
            if (sscanf(line, "%*s %511s %u %d", b, &vr, &col) != 3) return die("bad inject line");
            Column x = {index_of(fmus, nfmu, b), vr, col};
            if (kind[0] == 'i' && ninj < MAXV) injects[ninj++] = x;
            else if (kind[0] == 'e' && nev < MAXV) events[nev++] = x;
        } else if (!strcmp(kind, "output")) {
            if (nout == MAXV || sscanf(line, "output %511s %u %63s", b, &vr, c) != 3) return die("bad output line");
            outputs[nout] = (Output){index_of(fmus, nfmu, b), vr, ""};
            snprintf(outputs[nout].label, sizeof outputs[nout].label, "%s", c);
            nout++;
        } else {
            return die(line);
        }
    }
    fclose(plan);
    if (nfmu != 2 || steps <= 0 || h <= 0) return die("the plan needs two fmu lines and a step line");
    /* the table, read whole before the loop */
    FILE *tf = fopen(argv[2], "r");
    if (!tf || !fgets(line, sizeof line, tf)) return die("cannot read the table");
    int ncol = 1;
    for (char *p = line; *p; p++) ncol += *p == ',';
    double *table = malloc(sizeof(double) * (size_t)ncol * (size_t)steps);
    double *out = malloc(sizeof(double) * (size_t)(nout + 1) * (size_t)steps);
    if (!table || !out) return die("out of memory");
    for (long k = 0; k < steps; k++)
        for (int j = 0; j < ncol; j++)
            if (fscanf(tf, j ? ",%lf" : "%lf", &table[k * ncol + j]) != 1) return die("the table is short");
    fclose(tf);
    Fmu *ctrl = &fmus[0], *plant = &fmus[1];
    for (int i = 0; i < 2; i++)
        if (initialise(&fmus[i])) return die("initialisation failed");
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (long k = 0; k < steps; k++) {
        const double *row = &table[k * ncol];
        double t = k * h, v;
        for (int i = 0; i < nev; i++)
            if (set_booleans(&fmus[events[i].fmu], events[i].vr, &row[events[i].col], 1)) return 1;
        for (int i = 0; i < ninj; i++)
            if (set_reals(&fmus[injects[i].fmu], injects[i].vr, &row[injects[i].col], 1)) return 1;
        /* sweep: the controller, then the plant; each takes its inputs from the other's latest outputs */
        for (int turn = 0; turn < 2; turn++) {
            Fmu *f = turn ? plant : ctrl;
            for (int i = 0; i < nlink; i++) {
                if (&fmus[links[i].to] != f) continue;
                Fmu *src = &fmus[links[i].from];
                if (get_real(src, links[i].from_vr, &v)) return 1;
                if (links[i].noise >= 0) v = v + row[links[i].noise];
                if (set_reals(f, links[i].to_vr, &v, 1)) return 1;
            }
            if (turn) /* the plant's outputs as logged: read before its step */
                for (int i = 0; i < nout; i++)
                    if (outputs[i].fmu == 1 && get_real(plant, outputs[i].vr, &out[k * (nout + 1) + 1 + i])) return 1;
            if (do_step(f, t, h)) return 1;
            if (!turn)
                for (int i = 0; i < nout; i++)
                    if (outputs[i].fmu == 0 && get_real(ctrl, outputs[i].vr, &out[k * (nout + 1) + 1 + i])) return 1;
        }
        out[k * (nout + 1)] = t;
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    fprintf(stderr, "loop_seconds %.6f\n", (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec));
    printf("time");
    for (int i = 0; i < nout; i++) printf(",%s", outputs[i].label);
    printf("\n");
    for (long k = 0; k < steps; k++) {
        printf("%.17g", out[k * (nout + 1)]);
        for (int i = 0; i < nout; i++) printf(",%.17g", out[k * (nout + 1) + 1 + i]);
        printf("\n");
    }
    for (int i = 0; i < 2; i++) {
        fmus[i].terminate(fmus[i].c);
        fmus[i].free_instance(fmus[i].c);
        dlclose(fmus[i].lib);
    }
    free(table);
    free(out);
    return 0;
}
