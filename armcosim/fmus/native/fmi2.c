/* The FMI 2.0 co-simulation layer of armcosim's native FMUs (see core.h for what it shares with
 * the FMI 3.0 layer). One table says in which states each function may be called (CALLS), as the
 * Reference FMUs keep it; every entry point asks the core first. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "core.h"

/* The FMI 2.0 co-simulation state machine (the standard's section 4.2.4): our states are the
 * standard's Instantiated, Initialization Mode, stepComplete, terminated and error (steps are
 * synchronous: no stepInProgress, stepFailed or stepCanceled; fmi2FreeInstance and
 * fmi2Instantiate return no status and are not listed). */
typedef enum {
    CALL_SET_DEBUG_LOGGING, CALL_SETUP_EXPERIMENT, CALL_ENTER_INITIALIZATION_MODE, CALL_EXIT_INITIALIZATION_MODE,
    CALL_TERMINATE, CALL_RESET, CALL_GET_REAL, CALL_GET_INTEGER, CALL_GET_BOOLEAN, CALL_GET_STRING, CALL_SET_REAL,
    CALL_SET_INTEGER, CALL_SET_BOOLEAN, CALL_SET_STRING, CALL_GET_FMU_STATE, CALL_SET_FMU_STATE, CALL_FREE_FMU_STATE,
    CALL_SERIALIZED_FMU_STATE_SIZE, CALL_SERIALIZE_FMU_STATE, CALL_DESERIALIZE_FMU_STATE,
    CALL_GET_DIRECTIONAL_DERIVATIVE, CALL_SET_REAL_INPUT_DERIVATIVES, CALL_GET_REAL_OUTPUT_DERIVATIVES, CALL_DO_STEP,
    CALL_CANCEL_STEP, CALL_GET_STATUS
} Call;

static const struct {
    const char *name;
    unsigned states;
} CALLS[] = {
    [CALL_SET_DEBUG_LOGGING] = {"fmi2SetDebugLogging", S_ANY},
    [CALL_SETUP_EXPERIMENT] = {"fmi2SetupExperiment", S_I},
    [CALL_ENTER_INITIALIZATION_MODE] = {"fmi2EnterInitializationMode", S_I},
    [CALL_EXIT_INITIALIZATION_MODE] = {"fmi2ExitInitializationMode", S_INIT},
    [CALL_TERMINATE] = {"fmi2Terminate", S_STEP},
    [CALL_RESET] = {"fmi2Reset", S_ANY},
    [CALL_GET_REAL] = {"fmi2GetReal", S_INIT | S_STEP | S_TERM | S_ERR},
    [CALL_GET_INTEGER] = {"fmi2GetInteger", S_INIT | S_STEP | S_TERM | S_ERR},
    [CALL_GET_BOOLEAN] = {"fmi2GetBoolean", S_INIT | S_STEP | S_TERM | S_ERR},
    [CALL_GET_STRING] = {"fmi2GetString", S_INIT | S_STEP | S_TERM | S_ERR},
    [CALL_SET_REAL] = {"fmi2SetReal", S_I | S_INIT | S_STEP},
    [CALL_SET_INTEGER] = {"fmi2SetInteger", S_I | S_INIT | S_STEP},
    [CALL_SET_BOOLEAN] = {"fmi2SetBoolean", S_I | S_INIT | S_STEP},
    [CALL_SET_STRING] = {"fmi2SetString", S_I | S_INIT | S_STEP},
    [CALL_GET_FMU_STATE] = {"fmi2GetFMUstate", S_ANY},
    [CALL_SET_FMU_STATE] = {"fmi2SetFMUstate", S_ANY},
    [CALL_FREE_FMU_STATE] = {"fmi2FreeFMUstate", S_ANY},
    [CALL_SERIALIZED_FMU_STATE_SIZE] = {"fmi2SerializedFMUstateSize", S_ANY},
    [CALL_SERIALIZE_FMU_STATE] = {"fmi2SerializeFMUstate", S_ANY},
    [CALL_DESERIALIZE_FMU_STATE] = {"fmi2DeSerializeFMUstate", S_ANY},
    [CALL_GET_DIRECTIONAL_DERIVATIVE] = {"fmi2GetDirectionalDerivative", S_INIT | S_STEP | S_TERM | S_ERR},
    [CALL_SET_REAL_INPUT_DERIVATIVES] = {"fmi2SetRealInputDerivatives", S_I | S_INIT | S_STEP},
    [CALL_GET_REAL_OUTPUT_DERIVATIVES] = {"fmi2GetRealOutputDerivatives", S_STEP | S_TERM | S_ERR},
    [CALL_DO_STEP] = {"fmi2DoStep", S_STEP},
    [CALL_CANCEL_STEP] = {"fmi2CancelStep", 0u}, /* only while a step is in progress: never here */
    [CALL_GET_STATUS] = {"fmi2Get*Status", S_STEP | S_TERM},
};

typedef struct {
    Core core; /* first: an Instance is its Core */
    fmi2CallbackFunctions cb;
} Instance;

static const CoreNames NAMES = {"fmi2SetFMUstate", {"Real", "Integer", "Boolean", "String"}};

static void log_text(Instance *inst, fmi2Status status, const char *text) {
    /* FMI 2 makes the message a printf format: every '%' is doubled, so a user's text can never
     * be a conversion (as the pythonfmu kind does; hosts that do not format show the text as is) */
    char escaped[1024];
    size_t j = 0;
    for (size_t i = 0; text[i] && j + 2 < sizeof escaped; i++) {
        escaped[j++] = text[i];
        if (text[i] == '%') escaped[j++] = '%';
    }
    escaped[j] = 0;
    if (inst->cb.logger)
        inst->cb.logger(inst->cb.componentEnvironment, inst->core.name, status,
                        status >= fmi2Error ? "logError" : "logAll", escaped);
}

static void core_log(Core *core, int error, const char *text) {
    log_text((Instance *)core, error ? fmi2Error : fmi2OK, text);
}

static fmi2Status fail(fmi2Component c, const char *fmt, const char *what) {
    core_fail(c, fmt, what);
    return fmi2Error;
}

/* may `call` be made in the instance's state? (refused and logged when not) */
static int allowed(fmi2Component c, Call call) { return core_allowed(c, CALLS[call].name, CALLS[call].states); }

#define STATUS(ok) ((ok) == 0 ? fmi2OK : fmi2Error)

/* the local path of a file: URI (RFC 8089: file:///p, file://localhost/p, file:/p), percent-decoded;
 * "" for anything else or a path that does not fit */
static void uri_to_path(const char *uri, char *out, size_t n) {
    const char *p = NULL;
    out[0] = 0;
    if (!uri || strncmp(uri, "file:", 5) != 0) return;
    p = uri + 5;
    if (strncmp(p, "//localhost/", 12) == 0) p += 11;
    else if (strncmp(p, "///", 3) == 0) p += 2;
    else if (strncmp(p, "//", 2) == 0) return; /* a remote host */
#ifdef _WIN32
    if (p[0] == '/' && p[1] && p[2] == ':') p++; /* /C:/... */
#endif
    size_t j = 0;
    for (size_t i = 0; p[i]; i++) {
        char c = p[i];
        if (c == '%' && p[i + 1] && p[i + 2]) {
            char hex[3] = {p[i + 1], p[i + 2], 0};
            char *end = NULL;
            long v = strtol(hex, &end, 16);
            if (end == hex + 2 && v > 0) {
                c = (char)v;
                i += 2;
            }
        }
        if (j + 1 >= n) {
            out[0] = 0;
            return;
        }
        out[j++] = c;
    }
    out[j] = 0;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)visible; (void)loggingOn;
    if (!functions) return NULL;
    Instance *inst = calloc(1, sizeof *inst);
    if (!inst) return NULL;
    inst->cb = *functions;
    inst->core.log = core_log;
    inst->core.names = &NAMES;
    snprintf(inst->core.name, sizeof inst->core.name, "%s", instanceName ? instanceName : "");
    if (fmuType != fmi2CoSimulation) {
        log_text(inst, fmi2Error, "this FMU supports co-simulation only");
        free(inst);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        log_text(inst, fmi2Error, "the GUID does not match this FMU's modelDescription.xml");
        free(inst);
        return NULL;
    }
    char resources[1024];
    uri_to_path(fmuResourceLocation, resources, sizeof resources);
    if (core_open(&inst->core, resources) != 0) {
        free(inst);
        return NULL;
    }
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = c;
    if (!inst) return;
    core_close(&inst->core);
    free(inst);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    (void)on; (void)n; (void)cats;
    if (!c) return fmi2Error;
    return allowed(c, CALL_SET_DEBUG_LOGGING) ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDef, fmi2Real stop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)stop;
    if (!c || !allowed(c, CALL_SETUP_EXPERIMENT)) return fmi2Error;
    return STATUS(core_start(c, start));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    if (!c || !allowed(c, CALL_ENTER_INITIALIZATION_MODE)) return fmi2Error;
    ((Core *)c)->phase = PHASE_INITIALIZING;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    if (!c || !allowed(c, CALL_EXIT_INITIALIZATION_MODE)) return fmi2Error;
    return STATUS(core_initialise(c));
}

fmi2Status fmi2Terminate(fmi2Component c) {
    if (!c || !allowed(c, CALL_TERMINATE)) return fmi2Error;
    ((Core *)c)->phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    if (!c || !allowed(c, CALL_RESET)) return fmi2Error;
    core_reset(c);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Core *core = c;
    if (!core || !allowed(c, CALL_GET_REAL) || (nvr && (!vr || !value))) return fmi2Error;
    for (size_t i = 0; i < nvr; i++)
        if (model_get_real(core->model, vr[i], &value[i]) != 0) {
            value[i] = NAN;
            core_fail(core, "fmi2GetReal: valueReference %u is not a variable of type Real", (unsigned)vr[i]);
            return fmi2Error;
        }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    Core *core = c;
    if (!core || !allowed(c, CALL_GET_INTEGER) || (nvr && (!vr || !value))) return fmi2Error;
    for (size_t i = 0; i < nvr; i++)
        if (model_get_integer(core->model, vr[i], &value[i]) != 0) {
            core_fail(core, "fmi2GetInteger: valueReference %u is not a variable of type Integer", (unsigned)vr[i]);
            return fmi2Error;
        }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    Core *core = c;
    if (!core || !allowed(c, CALL_GET_BOOLEAN) || (nvr && (!vr || !value))) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        int b;
        if (model_get_boolean(core->model, vr[i], &b) != 0) {
            core_fail(core, "fmi2GetBoolean: valueReference %u is not a variable of type Boolean", (unsigned)vr[i]);
            return fmi2Error;
        }
        value[i] = b ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    Core *core = c;
    if (!core || !allowed(c, CALL_GET_STRING) || (nvr && (!vr || !value))) return fmi2Error;
    for (size_t i = 0; i < nvr; i++)
        if (model_get_string(core->model, vr[i], &value[i]) != 0) {
            value[i] = "";
            core_fail(core, "fmi2GetString: valueReference %u is not a variable of type String", (unsigned)vr[i]);
            return fmi2Error;
        }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    if (!c || !allowed(c, CALL_SET_REAL) || (nvr && (!vr || !value))) return fmi2Error;
    for (size_t i = 0; i < nvr; i++)
        if (core_set_real(c, "fmi2SetReal", vr[i], value[i]) != 0) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    if (!c || !allowed(c, CALL_SET_INTEGER) || (nvr && (!vr || !value))) return fmi2Error;
    for (size_t i = 0; i < nvr; i++)
        if (core_set_integer(c, "fmi2SetInteger", vr[i], value[i]) != 0) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    if (!c || !allowed(c, CALL_SET_BOOLEAN) || (nvr && (!vr || !value))) return fmi2Error;
    for (size_t i = 0; i < nvr; i++)
        if (core_set_boolean(c, "fmi2SetBoolean", vr[i], value[i] != fmi2False) != 0) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    if (!c || !allowed(c, CALL_SET_STRING) || (nvr && (!vr || !value))) return fmi2Error;
    for (size_t i = 0; i < nvr; i++)
        if (core_set_string(c, "fmi2SetString", vr[i], value[i]) != 0) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    (void)noSetPrior;
    if (!c || !allowed(c, CALL_DO_STEP)) return fmi2Error;
    return STATUS(core_step(c, t, h));
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    if (c && allowed(c, CALL_CANCEL_STEP)) fail(c, "%s: steps are never asynchronous", "fmi2CancelStep");
    return fmi2Error;
}

static fmi2Status no_status(fmi2Component c, const char *what) {
    if (c && allowed(c, CALL_GET_STATUS)) fail(c, "%s: no asynchronous status to report", what);
    return fmi2Error;
}
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) { (void)s; (void)v; return no_status(c, "fmi2GetStatus"); }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) { (void)s; (void)v; return no_status(c, "fmi2GetRealStatus"); }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) { (void)s; (void)v; return no_status(c, "fmi2GetIntegerStatus"); }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) { (void)s; (void)v; return no_status(c, "fmi2GetBooleanStatus"); }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) { (void)s; (void)v; return no_status(c, "fmi2GetStringStatus"); }

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *out) {
    if (!c || !allowed(c, CALL_GET_FMU_STATE)) return fmi2Error;
    if (!out) return fail(c, "%s: the FMUstate pointer is NULL", "fmi2GetFMUstate");
    void *st = core_state_get(c, *out);
    if (!st) return fmi2Error;
    *out = st;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
    if (!c || !allowed(c, CALL_SET_FMU_STATE)) return fmi2Error;
    if (!s) return fail(c, "%s: the FMUstate is NULL (get one with fmi2GetFMUstate)", "fmi2SetFMUstate");
    return STATUS(core_state_set(c, s, "fmi2SetFMUstate"));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) {
    if (!c || !allowed(c, CALL_FREE_FMU_STATE)) return fmi2Error;
    if (s && *s) {
        core_state_free(*s);
        *s = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    if (!c || !allowed(c, CALL_SERIALIZED_FMU_STATE_SIZE)) return fmi2Error;
    if (!s || !n) return fail(c, "%s: the FMUstate or the size pointer is NULL", "fmi2SerializedFMUstateSize");
    *n = core_state_bytes();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte bytes[], size_t n) {
    if (!c || !allowed(c, CALL_SERIALIZE_FMU_STATE)) return fmi2Error;
    if (!s || !bytes) return fail(c, "%s: the FMUstate or the buffer is NULL", "fmi2SerializeFMUstate");
    return STATUS(core_state_serialise(c, s, (unsigned char *)bytes, n, "fmi2SerializeFMUstate"));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t n, fmi2FMUstate *out) {
    if (!c || !allowed(c, CALL_DESERIALIZE_FMU_STATE)) return fmi2Error;
    if (!bytes || !out) return fail(c, "%s: the buffer or the FMUstate pointer is NULL", "fmi2DeSerializeFMUstate");
    void *st = core_state_deserialise(c, (const unsigned char *)bytes, n, *out, "fmi2DeSerializeFMUstate");
    if (!st) return fmi2Error;
    *out = st;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[],
                                        size_t nz, const fmi2Real dv[], fmi2Real dz[]) {
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    if (c && allowed(c, CALL_GET_DIRECTIONAL_DERIVATIVE))
        fail(c, "%s is not supported (providesDirectionalDerivative = false)", "fmi2GetDirectionalDerivative");
    return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    if (c && allowed(c, CALL_SET_REAL_INPUT_DERIVATIVES))
        fail(c, "%s is not supported (canInterpolateInputs = false)", "fmi2SetRealInputDerivatives");
    return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    if (c && allowed(c, CALL_GET_REAL_OUTPUT_DERIVATIVES))
        fail(c, "%s is not supported (maxOutputDerivativeOrder = 0)", "fmi2GetRealOutputDerivatives");
    return fmi2Error;
}
