/* Memory over instance lifetimes, with no Python in the process: dlopen an FMU's library once, then
 * instantiate, initialise, step, terminate and free it N times after 100 warm-up cycles, and print
 * how far the resident set grew (kB, from /proc/self/statm).
 * usage: cycles LIBRARY GUID RESOURCES_URI N */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>

#include "fmi2Functions.h"

static void quiet(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                  fmi2String message, ...) {
    (void)env; (void)name; (void)status; (void)category; (void)message;
}

static long rss_kb(void) {
    long pages = 0, resident = 0;
    FILE *f = fopen("/proc/self/statm", "r");
    if (!f || fscanf(f, "%ld %ld", &pages, &resident) != 2) resident = -1;
    if (f) fclose(f);
    return resident * (sysconf(_SC_PAGESIZE) / 1024);
}

int main(int argc, char **argv) {
    if (argc != 5) { fprintf(stderr, "usage: cycles LIB GUID URI N\n"); return 2; }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 2; }
    fmi2InstantiateTYPE *instantiate = (fmi2InstantiateTYPE *)dlsym(lib, "fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)dlsym(lib, "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter = (fmi2EnterInitializationModeTYPE *)dlsym(lib, "fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *leave = (fmi2ExitInitializationModeTYPE *)dlsym(lib, "fmi2ExitInitializationMode");
    fmi2DoStepTYPE *step = (fmi2DoStepTYPE *)dlsym(lib, "fmi2DoStep");
    fmi2GetFMUstateTYPE *get_state = (fmi2GetFMUstateTYPE *)dlsym(lib, "fmi2GetFMUstate");
    fmi2FreeFMUstateTYPE *free_state = (fmi2FreeFMUstateTYPE *)dlsym(lib, "fmi2FreeFMUstate");
    fmi2TerminateTYPE *terminate = (fmi2TerminateTYPE *)dlsym(lib, "fmi2Terminate");
    fmi2FreeInstanceTYPE *release = (fmi2FreeInstanceTYPE *)dlsym(lib, "fmi2FreeInstance");
    if (!instantiate || !setup || !enter || !leave || !step || !get_state || !free_state || !terminate || !release) {
        fprintf(stderr, "missing FMI functions\n");
        return 2;
    }
    fmi2CallbackFunctions cb = {quiet, calloc, free, NULL, NULL};
    long n = atol(argv[4]), before = rss_kb(); /* a first call: its own stdio buffers count before */
    for (long i = 0; i < 100 + n; i++) {
        if (i == 100) before = rss_kb();
        fmi2Component c = instantiate("cycle", fmi2CoSimulation, argv[2], argv[3], &cb, fmi2False, fmi2False);
        fmi2FMUstate state = NULL;
        if (!c || setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) || enter(c) || leave(c) || step(c, 0.0, 1e-3, fmi2True) ||
            get_state(c, &state) || free_state(c, &state) || terminate(c)) {
            fprintf(stderr, "cycle %ld failed\n", i);
            return 1;
        }
        release(c);
    }
    printf("%ld\n", rss_kb() - before);
    dlclose(lib);
    return 0;
}
