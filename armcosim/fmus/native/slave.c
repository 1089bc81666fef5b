/* FMI 2.0 co-simulation entry points for armcosim's native FMUs (see slave.h). The rules follow
 * the Reference-FMUs: one table says in which states each function may be called (CALLS), and a
 * call out of order answers fmi2Error, logs why and leaves the instance in the error state; a
 * failed instance refuses every later step, repeating the first error;
 * parameters are fixed once initialisation ends; no user text ever reaches a format string. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#ifdef ARMCOSIM_TEST_STEP_DELAY_NS
#include <time.h>
#endif

#include "slave.h"

#define MAX_STEP 1.0 /* s: the longest communication step (a longer one is refused, not guessed) */

static const char *PHASE_NAMES[] = {"instantiated", "initializing", "stepping", "terminated", "failed"};

/* The FMI 2.0 co-simulation state machine as one table (the standard's section 4.2.4, as the
 * Reference FMUs keep it): each function lists the states it may be called in, and every entry
 * point asks `allowed` first. Our states are the standard's Instantiated, Initialization Mode,
 * stepComplete, terminated and error (steps are synchronous: no stepInProgress, stepFailed or
 * stepCanceled; fmi2FreeInstance and fmi2Instantiate return no status and are not listed). */
#define IN(phase) (1u << (phase))
#define S_I IN(PHASE_INSTANTIATED)
#define S_INIT IN(PHASE_INITIALIZING)
#define S_STEP IN(PHASE_STEPPING)
#define S_TERM IN(PHASE_TERMINATED)
#define S_ERR IN(PHASE_FAILED)
#define S_ANY (S_I | S_INIT | S_STEP | S_TERM | S_ERR)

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
        inst->cb.logger(inst->cb.componentEnvironment, inst->name, status, status >= fmi2Error ? "logError" : "logAll",
                        escaped);
}

static fmi2Status fail(Instance *inst, const char *fmt, ...) {
    char text[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    if (inst->phase != PHASE_FAILED)
        snprintf(inst->failure, sizeof inst->failure, "%s", text);
    inst->phase = PHASE_FAILED;
    log_text(inst, fmi2Error, text);
    return fmi2Error;
}

/* may `call` be made in the instance's state? If not, it is refused with a message that names the
 * call, the state and the states it is allowed in, and the instance is in the error state (as the
 * standard has it after fmi2Error); a failed instance's first failure is repeated. */
static int allowed(Instance *inst, Call call) {
    if (CALLS[call].states & IN(inst->phase)) return 1;
    char states[128] = "";
    for (int p = PHASE_INSTANTIATED; p <= PHASE_FAILED; p++)
        if (CALLS[call].states & IN(p)) {
            if (states[0]) strncat(states, ", ", sizeof states - strlen(states) - 1);
            strncat(states, PHASE_NAMES[p], sizeof states - strlen(states) - 1);
        }
    if (inst->phase == PHASE_FAILED)
        fail(inst, "%s refused: the FMU failed earlier (%s); allowed in: %s", CALLS[call].name, inst->failure,
             states[0] ? states : "no state of this FMU");
    else
        fail(inst, "%s called in state %s: allowed in: %s%s", CALLS[call].name, PHASE_NAMES[inst->phase],
             states[0] ? states : "no state of this FMU",
             (CALLS[call].states & S_STEP) && inst->phase < PHASE_STEPPING ? " (initialise the FMU first)" : "");
    return 0;
}

const VarInfo *slave_variable(fmi2ValueReference vr) {
    if (vr < MODEL_NVARS && MODEL_VARS[vr].vr == vr) return &MODEL_VARS[vr]; /* numbered in order */
    for (size_t i = 0; i < MODEL_NVARS; i++)
        if (MODEL_VARS[i].vr == vr) return &MODEL_VARS[i];
    return NULL;
}

static const char *KIND_NAMES[] = {"Real", "Integer", "Boolean", "String"};

/* a value the model refused: its own message, else the generic one */
static fmi2Status refused(Instance *inst, const char *kind, const VarInfo *v, const char *err) {
    return err[0] ? fail(inst, "%s", err) : fail(inst, "fmi2Set%s: %s cannot be set", kind, v->name);
}

/* may this variable be set now? (an error logged when not) */
static int settable(Instance *inst, const VarInfo *v, VarKind kind, fmi2ValueReference vr) {
    if (!v || v->kind != kind) {
        fail(inst, "fmi2Set%s: valueReference %u is not a variable of type %s", KIND_NAMES[kind], (unsigned)vr,
             KIND_NAMES[kind]);
        return 0;
    }
    if (v->causality == CAUS_OUTPUT || v->causality == CAUS_OTHER) {
        fail(inst, "fmi2Set%s: %s cannot be set (causality output)", KIND_NAMES[kind], v->name);
        return 0;
    }
    if (v->causality == CAUS_PARAMETER && inst->phase != PHASE_INSTANTIATED && inst->phase != PHASE_INITIALIZING) {
        fail(inst, "%s is a fixed parameter: it can be set only before initialisation ends", v->name);
        return 0;
    }
    return 1;
}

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
    snprintf(inst->name, sizeof inst->name, "%s", instanceName ? instanceName : "");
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
    inst->model = calloc(1, model_size());
    if (!inst->model) { free(inst); return NULL; }
    model_defaults(inst->model);
    uri_to_path(fmuResourceLocation, inst->resources, sizeof inst->resources);
    model_attach(inst->model, inst->resources);
    inst->phase = PHASE_INSTANTIATED;
    inst->t_next = -INFINITY;
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = c;
    if (!inst) return;
    model_release(inst->model);
    free(inst->model);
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
    Instance *inst = c;
    (void)tolDef; (void)tol; (void)stopDef; (void)stop;
    if (!inst) return fmi2Error;
    if (!allowed(inst, CALL_SETUP_EXPERIMENT)) return fmi2Error;
    if (!isfinite(start)) return fail(inst, "fmi2SetupExperiment: the start time must be finite");
    inst->start_time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *inst = c;
    if (!inst) return fmi2Error;
    if (!allowed(inst, CALL_ENTER_INITIALIZATION_MODE)) return fmi2Error;
    inst->phase = PHASE_INITIALIZING;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *inst = c;
    char err[400];
    if (!inst) return fmi2Error;
    if (!allowed(inst, CALL_EXIT_INITIALIZATION_MODE)) return fmi2Error;
    if (model_initialise(inst->model, inst->start_time, err, sizeof err) != 0) return fail(inst, "initialisation failed: %s", err);
    inst->phase = PHASE_STEPPING;
    inst->t_next = inst->start_time; /* the first step starts at the experiment's start */
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Instance *inst = c;
    if (!inst) return fmi2Error;
    if (!allowed(inst, CALL_TERMINATE)) return fmi2Error;
    inst->phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *inst = c;
    if (!inst) return fmi2Error;
    if (!allowed(inst, CALL_RESET)) return fmi2Error;
    model_release(inst->model);
    model_defaults(inst->model);
    model_attach(inst->model, inst->resources);
    inst->phase = PHASE_INSTANTIATED;
    inst->failure[0] = 0;
    inst->t_next = -INFINITY;
    inst->start_time = 0.0;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Instance *inst = c;
    if (!inst || !allowed(inst, CALL_GET_REAL) || (nvr && (!vr || !value))) return fmi2Error;
    for (size_t i = 0; i < nvr; i++)
        if (model_get_real(inst->model, vr[i], &value[i]) != 0) {
            value[i] = NAN;
            return fail(inst, "fmi2GetReal: valueReference %u is not a variable of type Real", (unsigned)vr[i]);
        }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Instance *inst = c;
    char err[400] = "";
    if (!inst || !allowed(inst, CALL_SET_REAL) || (nvr && (!vr || !value))) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        const VarInfo *v = slave_variable(vr[i]);
        if (!settable(inst, v, KIND_REAL, vr[i])) return fmi2Error;
        if (v->causality == CAUS_PARAMETER && !isfinite(value[i])) return fail(inst, "%s = %g: must be finite", v->name, value[i]);
        if (model_set_real(inst->model, vr[i], value[i], err, sizeof err) != 0) return refused(inst, "Real", v, err);
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    Instance *inst = c;
    if (!inst || !allowed(inst, CALL_GET_INTEGER) || (nvr && (!vr || !value))) return fmi2Error;
    for (size_t i = 0; i < nvr; i++)
        if (model_get_integer(inst->model, vr[i], &value[i]) != 0)
            return fail(inst, "fmi2GetInteger: valueReference %u is not a variable of type Integer", (unsigned)vr[i]);
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    Instance *inst = c;
    char err[400] = "";
    if (!inst || !allowed(inst, CALL_SET_INTEGER) || (nvr && (!vr || !value))) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        const VarInfo *v = slave_variable(vr[i]);
        if (!settable(inst, v, KIND_INTEGER, vr[i])) return fmi2Error;
        if (model_set_integer(inst->model, vr[i], value[i], err, sizeof err) != 0) return refused(inst, "Integer", v, err);
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    Instance *inst = c;
    if (!inst || !allowed(inst, CALL_GET_BOOLEAN) || (nvr && (!vr || !value))) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        int b;
        if (model_get_boolean(inst->model, vr[i], &b) != 0)
            return fail(inst, "fmi2GetBoolean: valueReference %u is not a variable of type Boolean", (unsigned)vr[i]);
        value[i] = b ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    Instance *inst = c;
    char err[400] = "";
    if (!inst || !allowed(inst, CALL_SET_BOOLEAN) || (nvr && (!vr || !value))) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        const VarInfo *v = slave_variable(vr[i]);
        if (!settable(inst, v, KIND_BOOLEAN, vr[i])) return fmi2Error;
        if (model_set_boolean(inst->model, vr[i], value[i] != fmi2False, err, sizeof err) != 0)
            return refused(inst, "Boolean", v, err);
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    Instance *inst = c;
    if (!inst || !allowed(inst, CALL_GET_STRING) || (nvr && (!vr || !value))) return fmi2Error;
    for (size_t i = 0; i < nvr; i++)
        if (model_get_string(inst->model, vr[i], &value[i]) != 0) {
            value[i] = "";
            return fail(inst, "fmi2GetString: valueReference %u is not a variable of type String", (unsigned)vr[i]);
        }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    Instance *inst = c;
    char err[400] = "";
    if (!inst || !allowed(inst, CALL_SET_STRING) || (nvr && (!vr || !value))) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        const VarInfo *v = slave_variable(vr[i]);
        if (!settable(inst, v, KIND_STRING, vr[i])) return fmi2Error;
        if (!value[i]) return fail(inst, "fmi2SetString: %s = NULL: a String must be text", v->name);
        if (model_set_string(inst->model, vr[i], value[i], err, sizeof err) != 0) return refused(inst, "String", v, err);
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    Instance *inst = c;
    char err[400];
    (void)noSetPrior;
    if (!inst || !allowed(inst, CALL_DO_STEP)) return fmi2Error;
    if (!(h > 0.0 && h <= MAX_STEP && isfinite(t)))
        return fail(inst, "doStep(t=%g, h=%g): t must be finite and h within (0, %g] s", t, h, MAX_STEP);
    if (t < inst->t_next - 1e-9 * fmax(1.0, fabs(inst->t_next)))
        return fail(inst, "doStep(t=%.17g): time went backwards (the last step ended at t = %.17g); to go back, "
                    "restore an earlier FMUstate (fmi2SetFMUstate)", t, inst->t_next);
    if (t > inst->t_next + 1e-9 * fmax(1.0, fabs(inst->t_next)))
        return fail(inst, "doStep(t=%.17g): the last step ended at t = %.17g; a step starts where the last one "
                    "ended (FMI 2.0), so the %g s between would go unsimulated", t, inst->t_next, t - inst->t_next);
#ifdef ARMCOSIM_TEST_STEP_DELAY_NS
    /* never in a built FMU: tests/test_step_time.py compiles a controller with it (and
     * -D_POSIX_C_SOURCE=200112L), a doStep made slow on purpose for the step-time budget */
    {
        struct timespec a, b;
        clock_gettime(CLOCK_MONOTONIC, &a);
        do clock_gettime(CLOCK_MONOTONIC, &b);
        while ((b.tv_sec - a.tv_sec) * 1000000000LL + (b.tv_nsec - a.tv_nsec) < ARMCOSIM_TEST_STEP_DELAY_NS);
    }
#endif
    if (model_step(inst->model, t, h, err, sizeof err) != 0) return fail(inst, "%s", err);
    inst->t_next = t + h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    if (c && allowed(c, CALL_CANCEL_STEP)) fail(c, "fmi2CancelStep: steps are never asynchronous");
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

/* An FMU state is a copy of the instance's phase, clock and model: the models hold no pointers, so
 * a copy is the whole state. Serialised, it is prefixed by a tag, the GUID and the model's size,
 * and a state from another FMU or another build is refused. */
#define STATE_TAG "armcosim-fmustate-1"

typedef struct {
    Phase phase;
    double t_next, start_time;
    char failure[512];
    Model *model;
} State;

typedef struct {
    char tag[24];
    char guid[48];
    unsigned long long model_size;
    Phase phase;
    double t_next, start_time;
    char failure[512];
} StateHeader;

/* a new, empty state (NULL when out of memory) */
static State *state_new(void) {
    State *st = calloc(1, sizeof *st);
    if (st && !(st->model = calloc(1, model_size()))) {
        free(st);
        st = NULL;
    }
    return st;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *out) {
    Instance *inst = c;
    if (!inst || !allowed(inst, CALL_GET_FMU_STATE)) return fmi2Error;
    if (!out) return fail(inst, "fmi2GetFMUstate: the FMUstate pointer is NULL");
    State *st = *out ? *out : state_new();
    if (!st) return fail(inst, "fmi2GetFMUstate: out of memory");
    st->phase = inst->phase;
    st->t_next = inst->t_next;
    st->start_time = inst->start_time;
    memcpy(st->failure, inst->failure, sizeof st->failure);
    memcpy(st->model, inst->model, model_state_size());
    *out = st;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
    Instance *inst = c;
    const State *st = s;
    if (!inst || !allowed(inst, CALL_SET_FMU_STATE)) return fmi2Error;
    if (!st) return fail(inst, "fmi2SetFMUstate: the FMUstate is NULL (get one with fmi2GetFMUstate)");
    char err[400] = "";
    if (model_state_problem(st->model, err, sizeof err) != 0) return fail(inst, "fmi2SetFMUstate: %s", err);
    inst->phase = st->phase;
    inst->t_next = st->t_next;
    inst->start_time = st->start_time;
    memcpy(inst->failure, st->failure, sizeof inst->failure);
    memcpy(inst->model, st->model, model_state_size());
    if (model_restored(inst->model, inst->phase == PHASE_STEPPING || inst->phase == PHASE_TERMINATED, err,
                       sizeof err) != 0)
        return fail(inst, "fmi2SetFMUstate: %s", err);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) {
    if (!c || !allowed(c, CALL_FREE_FMU_STATE)) return fmi2Error;
    if (s && *s) {
        State *st = *s;
        free(st->model);
        free(st);
        *s = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    if (!c || !allowed(c, CALL_SERIALIZED_FMU_STATE_SIZE)) return fmi2Error;
    if (!s || !n) return fail(c, "fmi2SerializedFMUstateSize: the FMUstate or the size pointer is NULL");
    *n = sizeof(StateHeader) + model_state_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte bytes[], size_t n) {
    const State *st = s;
    if (!c || !allowed(c, CALL_SERIALIZE_FMU_STATE)) return fmi2Error;
    if (!st || !bytes) return fail(c, "fmi2SerializeFMUstate: the FMUstate or the buffer is NULL");
    if (n < sizeof(StateHeader) + model_state_size())
        return fail(c, "fmi2SerializeFMUstate: the buffer holds %zu bytes, the state needs %zu", n,
                    sizeof(StateHeader) + model_state_size());
    StateHeader head;
    memset(&head, 0, sizeof head);
    snprintf(head.tag, sizeof head.tag, "%s", STATE_TAG);
    snprintf(head.guid, sizeof head.guid, "%s", MODEL_GUID);
    head.model_size = model_state_size();
    head.phase = st->phase;
    head.t_next = st->t_next;
    head.start_time = st->start_time;
    memcpy(head.failure, st->failure, sizeof head.failure);
    memcpy(bytes, &head, sizeof head);
    memcpy(bytes + sizeof head, st->model, model_state_size());
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t n, fmi2FMUstate *out) {
    StateHeader head;
    if (!c || !allowed(c, CALL_DESERIALIZE_FMU_STATE)) return fmi2Error;
    if (!bytes || !out) return fail(c, "fmi2DeSerializeFMUstate: the buffer or the FMUstate pointer is NULL");
    if (n != sizeof head + model_state_size())
        return fail(c, "fmi2DeSerializeFMUstate: %zu bytes are not a state of this FMU (%zu expected)", n,
                    sizeof head + model_state_size());
    memcpy(&head, bytes, sizeof head);
    if (strncmp(head.tag, STATE_TAG, sizeof head.tag) != 0 || strncmp(head.guid, MODEL_GUID, sizeof head.guid) != 0 ||
        head.model_size != model_state_size() || (unsigned)head.phase > PHASE_FAILED)
        return fail(c, "fmi2DeSerializeFMUstate: the bytes are not a state of this FMU (another FMU or build)");
    char err[400] = "";
    Model *probe = calloc(1, model_size()); /* the bytes judged before any state takes them */
    if (!probe) return fail(c, "fmi2DeSerializeFMUstate: out of memory");
    memcpy(probe, bytes + sizeof head, model_state_size());
    int bad = model_state_problem(probe, err, sizeof err);
    free(probe);
    if (bad) return fail(c, "fmi2DeSerializeFMUstate: %s", err);
    State *st = *out ? *out : state_new();
    if (!st) return fail(c, "fmi2DeSerializeFMUstate: out of memory");
    st->phase = head.phase;
    st->t_next = head.t_next;
    st->start_time = head.start_time;
    memcpy(st->failure, head.failure, sizeof st->failure);
    st->failure[sizeof st->failure - 1] = 0;
    memcpy(st->model, bytes + sizeof head, model_state_size());
    *out = st;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[],
                                        size_t nz, const fmi2Real dv[], fmi2Real dz[]) {
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    if (c && allowed(c, CALL_GET_DIRECTIONAL_DERIVATIVE))
        fail(c, "fmi2GetDirectionalDerivative is not supported (providesDirectionalDerivative = false)");
    return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    if (c && allowed(c, CALL_SET_REAL_INPUT_DERIVATIVES))
        fail(c, "fmi2SetRealInputDerivatives is not supported (canInterpolateInputs = false)");
    return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    if (c && allowed(c, CALL_GET_REAL_OUTPUT_DERIVATIVES))
        fail(c, "fmi2GetRealOutputDerivatives is not supported (maxOutputDerivativeOrder = 0)");
    return fmi2Error;
}
