/* A plain C FMI 2.0 host with no Python: dlopen an FMU's library, replay a two-row input table
 * (linear between its rows, applied at each communication point as fmpy's simulate_fmu does) and
 * print the named Real outputs as CSV at every communication point.
 * usage: host LIBRARY GUID RESOURCES_URI STOP STEP "in1=vr:a:b,in2=vr:a:b" "out1=vr,out2=vr" */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "logger.h"


#define LOAD(name) name##TYPE *name = (name##TYPE *)dlsym(lib, #name); if (!name) { fprintf(stderr, "no %s\n", #name); return 2; }

int main(int argc, char **argv) {
    if (argc != 8) { fprintf(stderr, "usage: host LIB GUID URI STOP STEP INPUTS OUTPUTS\n"); return 2; }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 2; }
    LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2SetReal) LOAD(fmi2GetReal) LOAD(fmi2DoStep) LOAD(fmi2Terminate)
    LOAD(fmi2FreeInstance)
    double stop = atof(argv[4]), step = atof(argv[5]);
    unsigned in_vr[16], out_vr[16];
    double in_a[16], in_b[16];
    char *out_name[16];
    int nin = 0, nout = 0;
    for (char *tok = strtok(argv[6], ","); tok && nin < 16; tok = strtok(NULL, ",")) {
        char *colon = strchr(tok, '=');
        if (sscanf(colon + 1, "%u:%lf:%lf", &in_vr[nin], &in_a[nin], &in_b[nin]) != 3) return 2;
        nin++;
    }
    for (char *tok = strtok(argv[7], ","); tok && nout < 16; tok = strtok(NULL, ",")) {
        char *eq = strchr(tok, '=');
        *eq = 0;
        out_name[nout] = tok;
        out_vr[nout] = (unsigned)atoi(eq + 1);
        nout++;
    }
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("host", fmi2CoSimulation, argv[2], argv[3], &cb, fmi2False, fmi2False);
    if (!c) { fprintf(stderr, "fmi2Instantiate failed\n"); return 1; }
    double t = 0.0, v[16], out[16];
#define APPLY() do { for (int i = 0; i < nin; i++) v[i] = in_a[i] + (in_b[i] - in_a[i]) * (t / stop); \
                     if (fmi2SetReal(c, in_vr, nin, v) > fmi2Warning) return 1; } while (0)
#define SAMPLE() do { if (fmi2GetReal(c, out_vr, nout, out) > fmi2Warning) return 1; \
                      printf("%.17g", t); \
                      for (int i = 0; i < nout; i++) { printf(",%.17g", out[i]); } \
                      printf("\n"); } while (0)
    /* the order of fmpy's simulate_fmu: inputs at t, step, outputs at the step's end */
    APPLY();
    if (fmi2SetupExperiment(c, fmi2False, 0.0, t, fmi2False, 0.0) > fmi2Warning) return 1;
    if (fmi2EnterInitializationMode(c) > fmi2Warning) return 1;
    if (fmi2ExitInitializationMode(c) > fmi2Warning) return 1;
    printf("time");
    for (int i = 0; i < nout; i++) printf(",%s", out_name[i]);
    printf("\n");
    SAMPLE();
    for (long n = 0; t < stop - 1e-12; n++) {
        APPLY();
        double next = (n + 1) * step;
        if (fmi2DoStep(c, t, next - t, fmi2True) > fmi2Warning) return 1;
        t = next;
        SAMPLE();
    }
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    dlclose(lib);
    return 0;
}
