/* A host for the native FMUs' sources built with AddressSanitizer and UndefinedBehaviorSanitizer:
 * it links a model's sources directly (no dlopen) and drives them with hostile input, so that an
 * out-of-bounds access or undefined behaviour ends the process with a sanitizer report.
 *
 *   sanitize design VR FILE...   ArmController: design_file (value reference VR) = each FILE, then
 *                                initialise and step (a refusal is fine; a sanitizer report is not)
 *   sanitize table URI VR        ArmSignal: column (VR) = 0 with the resources folder URI (its
 *                                signals.bin from the corpus), then initialise and step
 *   sanitize state [URI VR]      any model: a state after 5 steps, serialised; every aligned
 *                                32-bit word of it set to -1 and INT_MAX in turn,
 *                                deserialised and, where accepted, restored and stepped
 * Exit 0 when every call returned (whatever its status). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

extern const char MODEL_GUID[];

static void quiet(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                  fmi2String message, ...) {
    (void)env; (void)name; (void)status; (void)category; (void)message;
}

static const fmi2CallbackFunctions CALLBACKS = {quiet, calloc, free, NULL, NULL};

static fmi2Component start(const char *uri) {
    return fmi2Instantiate("s", fmi2CoSimulation, MODEL_GUID, uri, &CALLBACKS, fmi2False, fmi2False);
}

static void run(fmi2Component c, int steps) {
    if (fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK) return;
    if (fmi2EnterInitializationMode(c) != fmi2OK || fmi2ExitInitializationMode(c) != fmi2OK) return;
    for (int k = 0; k < steps; k++)
        if (fmi2DoStep(c, k * 1e-3, 1e-3, fmi2True) != fmi2OK) return;
}

static int design(int argc, char **argv) {
    fmi2ValueReference vr = (fmi2ValueReference)strtoul(argv[2], NULL, 10);
    for (int i = 3; i < argc; i++) {
        fmi2Component c = start("");
        fmi2String file = argv[i];
        if (fmi2SetString(c, &vr, 1, &file) == fmi2OK) run(c, 3);
        fmi2FreeInstance(c);
    }
    return 0;
}

static int table(char **argv) {
    fmi2ValueReference vr = (fmi2ValueReference)strtoul(argv[3], NULL, 10);
    fmi2Integer column = 0;
    fmi2Component c = start(argv[2]);
    if (fmi2SetInteger(c, &vr, 1, &column) == fmi2OK) run(c, 20);
    fmi2FreeInstance(c);
    return 0;
}

static int state(int argc, char **argv) {
    const char *uri = argc > 2 ? argv[2] : "";
    fmi2Component c = start(uri);
    if (argc > 3) {
        fmi2ValueReference vr = (fmi2ValueReference)strtoul(argv[3], NULL, 10);
        fmi2Integer column = 0;
        fmi2SetInteger(c, &vr, 1, &column);
    }
    run(c, 5);
    fmi2FMUstate s = NULL;
    size_t n = 0;
    if (fmi2GetFMUstate(c, &s) != fmi2OK || fmi2SerializedFMUstateSize(c, s, &n) != fmi2OK) return 1;
    fmi2Byte *bytes = malloc(n), *edited = malloc(n);
    if (!bytes || !edited || fmi2SerializeFMUstate(c, s, bytes, n) != fmi2OK) return 1;
    /* every aligned 32-bit word (indices, sizes and counts are ints and longs) set to -1 and to
     * the largest int in turn: two values keep the controller's 10 kB state within the suite's time */
    const unsigned int values[] = {0xffffffffu, 0x7fffffffu};
    long accepted = 0;
    for (size_t i = 0; i + 4 <= n; i += 4)
        for (size_t v = 0; v < sizeof values / sizeof values[0]; v++) {
            /* into the instance that made the state, reset first (one fresh instance per edit
             * would cost the controller 7 ms each under the sanitizers): the state is all it has */
            fmi2FMUstate t = NULL;
            memcpy(edited, bytes, n);
            memcpy(edited + i, &values[v], 4);
            fmi2Reset(c);
            if (fmi2DeSerializeFMUstate(c, edited, n, &t) == fmi2OK) {
                accepted++;
                if (fmi2SetFMUstate(c, t) == fmi2OK) fmi2DoStep(c, 5e-3, 1e-3, fmi2True);
                fmi2FreeFMUstate(c, &t);
            }
        }
    printf("%zu bytes, %ld edited states accepted\n", n, accepted);
    fmi2FreeFMUstate(c, &s);
    fmi2FreeInstance(c);
    free(bytes);
    free(edited);
    return 0;
}

int main(int argc, char **argv) {
    if (argc >= 3 && strcmp(argv[1], "design") == 0) return design(argc, argv);
    if (argc == 4 && strcmp(argv[1], "table") == 0) return table(argv);
    if (argc >= 2 && strcmp(argv[1], "state") == 0) return state(argc, argv);
    fprintf(stderr, "usage: sanitize design VR FILE... | table URI VR | state [URI VR]\n");
    return 2;
}
