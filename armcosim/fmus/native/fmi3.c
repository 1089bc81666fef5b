/* The FMI 3.0 co-simulation layer of armcosim's native FMUs: the same models and the same life
 * cycle (core.c) as the FMI 2.0 layer (fmi2.c), with FMI 3.0's calls and types. What FMI 3.0 adds
 * and these FMUs use: array variables (the controller's gain matrices, Fmi3Var), the types
 * Float64, Int32, Boolean and String, and FMU states with serialisation. Not used: event mode and
 * clocks (the sampled controller steps at the master's communication points, as in FMI 2.0),
 * model exchange and scheduled execution; each such call answers fmi3Error and says why. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "core.h"

typedef enum {
    CALL_SET_DEBUG_LOGGING, CALL_ENTER_INITIALIZATION_MODE, CALL_EXIT_INITIALIZATION_MODE, CALL_TERMINATE,
    CALL_RESET, CALL_GET, CALL_SET, CALL_FMU_STATE, CALL_DO_STEP, CALL_NEVER
} Call;

/* the phases each call may be made in (the standard's section 4.3 for a co-simulation FMU with no
 * event mode: Instantiated, Initialization Mode, Step Mode, Terminated, and the error state) */
static const unsigned STATES[] = {
    [CALL_SET_DEBUG_LOGGING] = S_ANY,
    [CALL_ENTER_INITIALIZATION_MODE] = S_I,
    [CALL_EXIT_INITIALIZATION_MODE] = S_INIT,
    [CALL_TERMINATE] = S_STEP,
    [CALL_RESET] = S_ANY,
    [CALL_GET] = S_INIT | S_STEP | S_TERM | S_ERR,
    [CALL_SET] = S_I | S_INIT | S_STEP,
    [CALL_FMU_STATE] = S_ANY,
    [CALL_DO_STEP] = S_STEP,
    [CALL_NEVER] = 0u,
};

typedef struct {
    Core core; /* first: an Instance is its Core */
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback logger;
} Instance;

static const CoreNames NAMES = {"fmi3SetFMUState", {"Float64", "Int32", "Boolean", "String"}};

static void core_log(Core *core, int error, const char *text) {
    Instance *inst = (Instance *)core;
    /* FMI 3.0 messages are plain text: no format, nothing to escape */
    if (inst->logger) inst->logger(inst->environment, error ? fmi3Error : fmi3OK, error ? "logError" : "logAll", text);
}

static int allowed(fmi3Instance c, const char *call, Call which) { return core_allowed(c, call, STATES[which]); }

static fmi3Status fail(fmi3Instance c, const char *fmt, const char *what) {
    core_fail(c, fmt, what);
    return fmi3Error;
}

#define STATUS(ok) ((ok) == 0 ? fmi3OK : fmi3Error)

/* the FMI 3.0 variable with this value reference, or NULL */
static const Fmi3Var *variable3(ValueRef vr) {
    return vr < MODEL_NINDEX3 && MODEL_VARS3_INDEX[vr] >= 0 ? &MODEL_VARS3[MODEL_VARS3_INDEX[vr]] : NULL;
}

/* the variables `vr` of kind `kind`, and the number of values they hold, checked against nValues:
 * 0, else -1 (logged) */
static int counted(Core *core, const char *call, const fmi3ValueReference vr[], size_t nvr, size_t nValues,
                   VarKind kind, int time_too) {
    size_t total = 0;
    for (size_t i = 0; i < nvr; i++) {
        const Fmi3Var *v = variable3(vr[i]);
        if (time_too && vr[i] == MODEL_TIME_VR) {
            total += 1;
            continue;
        }
        if (!v || v->kind != kind)
            return core_fail(core, "%s: valueReference %u is not a variable of type %s", call, (unsigned)vr[i],
                             core->names->type_names[kind]);
        total += v->n;
    }
    if (total != nValues)
        return core_fail(core, "%s: nValues is %zu, but the %zu value references name %zu values", call, nValues,
                         nvr, total);
    return 0;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)visible; (void)loggingOn; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    Instance *inst = calloc(1, sizeof *inst);
    if (!inst) return NULL;
    inst->environment = instanceEnvironment;
    inst->logger = logMessage;
    inst->core.log = core_log;
    inst->core.names = &NAMES;
    snprintf(inst->core.name, sizeof inst->core.name, "%s", instanceName ? instanceName : "");
    const char *refused = NULL;
    if (!instantiationToken || strcmp(instantiationToken, MODEL_GUID) != 0)
        refused = "the instantiationToken does not match this FMU's modelDescription.xml";
    else if (eventModeUsed)
        refused = "this FMU has no event mode (hasEventMode = false): instantiate it with eventModeUsed = false";
    else if (nRequiredIntermediateVariables)
        refused = "this FMU provides no intermediate update (providesIntermediateUpdate = false)";
    if (refused) {
        core_log(&inst->core, 1, refused);
        free(inst);
        return NULL;
    }
    if (core_open(&inst->core, resourcePath) != 0) {
        free(inst);
        return NULL;
    }
    return inst;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logError",
                   "this FMU supports co-simulation only (no ModelExchange element)");
    (void)instanceName;
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logError",
                   "this FMU supports co-simulation only (no ScheduledExecution element)");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c) {
    Instance *inst = c;
    if (!inst) return;
    core_close(&inst->core);
    free(inst);
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cats[]) {
    (void)on; (void)n; (void)cats;
    return c && allowed(c, "fmi3SetDebugLogging", CALL_SET_DEBUG_LOGGING) ? fmi3OK : fmi3Error;
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDef, fmi3Float64 tol, fmi3Float64 start,
                                       fmi3Boolean stopDef, fmi3Float64 stop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)stop;
    if (!c || !allowed(c, "fmi3EnterInitializationMode", CALL_ENTER_INITIALIZATION_MODE)) return fmi3Error;
    if (core_start(c, start) != 0) return fmi3Error;
    ((Core *)c)->phase = PHASE_INITIALIZING;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    if (!c || !allowed(c, "fmi3ExitInitializationMode", CALL_EXIT_INITIALIZATION_MODE)) return fmi3Error;
    return STATUS(core_initialise(c)); /* straight into Step Mode: no event mode */
}

fmi3Status fmi3Terminate(fmi3Instance c) {
    if (!c || !allowed(c, "fmi3Terminate", CALL_TERMINATE)) return fmi3Error;
    ((Core *)c)->phase = PHASE_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance c) {
    if (!c || !allowed(c, "fmi3Reset", CALL_RESET)) return fmi3Error;
    core_reset(c);
    return fmi3OK;
}

/* the checks every getter and setter makes before its values: 0, else -1 (logged) */
static int access(fmi3Instance c, const char *call, Call which, const fmi3ValueReference vr[], size_t nvr,
                  const void *values, size_t nValues, VarKind kind) {
    if (!c || !allowed(c, call, which)) return -1;
    if ((nvr && !vr) || (nValues && !values)) return core_fail(c, "%s: a NULL array", call);
    return counted(c, call, vr, nvr, nValues, kind, which == CALL_GET && kind == KIND_REAL);
}

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues) {
    Core *core = c;
    if (access(c, "fmi3GetFloat64", CALL_GET, vr, nvr, values, nValues, KIND_REAL) != 0) return fmi3Error;
    for (size_t i = 0, k = 0; i < nvr; i++) {
        if (vr[i] == MODEL_TIME_VR) {
            values[k++] = core->phase >= PHASE_STEPPING ? core->t_next : core->start_time;
            continue;
        }
        const Fmi3Var *v = variable3(vr[i]);
        for (size_t j = 0; j < v->n; j++, k++)
            if (model_get_real(core->model, v->elements[j], &values[k]) != 0) values[k] = NAN;
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 values[],
                          size_t nValues) {
    if (access(c, "fmi3SetFloat64", CALL_SET, vr, nvr, values, nValues, KIND_REAL) != 0) return fmi3Error;
    for (size_t i = 0, k = 0; i < nvr; i++) {
        const Fmi3Var *v = variable3(vr[i]);
        for (size_t j = 0; j < v->n; j++)
            if (core_set_real(c, "fmi3SetFloat64", v->elements[j], values[k++]) != 0) return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 values[], size_t nValues) {
    Core *core = c;
    if (access(c, "fmi3GetInt32", CALL_GET, vr, nvr, values, nValues, KIND_INTEGER) != 0) return fmi3Error;
    for (size_t i = 0, k = 0; i < nvr; i++) {
        const Fmi3Var *v = variable3(vr[i]);
        for (size_t j = 0; j < v->n; j++, k++) {
            int value = 0;
            model_get_integer(core->model, v->elements[j], &value);
            values[k] = value;
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 values[],
                        size_t nValues) {
    if (access(c, "fmi3SetInt32", CALL_SET, vr, nvr, values, nValues, KIND_INTEGER) != 0) return fmi3Error;
    for (size_t i = 0, k = 0; i < nvr; i++) {
        const Fmi3Var *v = variable3(vr[i]);
        for (size_t j = 0; j < v->n; j++)
            if (core_set_integer(c, "fmi3SetInt32", v->elements[j], values[k++]) != 0) return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean values[],
                          size_t nValues) {
    Core *core = c;
    if (access(c, "fmi3GetBoolean", CALL_GET, vr, nvr, values, nValues, KIND_BOOLEAN) != 0) return fmi3Error;
    for (size_t i = 0, k = 0; i < nvr; i++) {
        const Fmi3Var *v = variable3(vr[i]);
        for (size_t j = 0; j < v->n; j++, k++) {
            int value = 0;
            model_get_boolean(core->model, v->elements[j], &value);
            values[k] = value ? fmi3True : fmi3False;
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Boolean values[],
                          size_t nValues) {
    if (access(c, "fmi3SetBoolean", CALL_SET, vr, nvr, values, nValues, KIND_BOOLEAN) != 0) return fmi3Error;
    for (size_t i = 0, k = 0; i < nvr; i++) {
        const Fmi3Var *v = variable3(vr[i]);
        for (size_t j = 0; j < v->n; j++)
            if (core_set_boolean(c, "fmi3SetBoolean", v->elements[j], values[k++] ? 1 : 0) != 0) return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3GetString(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3String values[],
                         size_t nValues) {
    Core *core = c;
    if (access(c, "fmi3GetString", CALL_GET, vr, nvr, values, nValues, KIND_STRING) != 0) return fmi3Error;
    for (size_t i = 0, k = 0; i < nvr; i++) {
        const Fmi3Var *v = variable3(vr[i]);
        for (size_t j = 0; j < v->n; j++, k++)
            if (model_get_string(core->model, v->elements[j], &values[k]) != 0) values[k] = "";
    }
    return fmi3OK;
}

fmi3Status fmi3SetString(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3String values[],
                         size_t nValues) {
    if (access(c, "fmi3SetString", CALL_SET, vr, nvr, values, nValues, KIND_STRING) != 0) return fmi3Error;
    for (size_t i = 0, k = 0; i < nvr; i++) {
        const Fmi3Var *v = variable3(vr[i]);
        for (size_t j = 0; j < v->n; j++)
            if (core_set_string(c, "fmi3SetString", v->elements[j], values[k++]) != 0) return fmi3Error;
    }
    return fmi3OK;
}

/* the types these FMUs declare no variable of: no reference is one of theirs */
static fmi3Status no_such_type(fmi3Instance c, const char *call, Call which, const fmi3ValueReference vr[],
                               size_t nvr) {
    if (!c || !allowed(c, call, which)) return fmi3Error;
    if (!nvr) return fmi3OK;
    core_fail(c, "%s: valueReference %u: this FMU has no variable of this type", call, vr ? (unsigned)vr[0] : 0u);
    return fmi3Error;
}

#define NO_SUCH_TYPE(Type, type)                                                                             \
    fmi3Status fmi3Get##Type(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, type values[],        \
                             size_t nValues) {                                                                \
        (void)values; (void)nValues;                                                                          \
        return no_such_type(c, "fmi3Get" #Type, CALL_GET, vr, nvr);                                           \
    }                                                                                                         \
    fmi3Status fmi3Set##Type(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const type values[],  \
                             size_t nValues) {                                                                \
        (void)values; (void)nValues;                                                                          \
        return no_such_type(c, "fmi3Set" #Type, CALL_SET, vr, nvr);                                           \
    }
NO_SUCH_TYPE(Float32, fmi3Float32)
NO_SUCH_TYPE(Int8, fmi3Int8)
NO_SUCH_TYPE(UInt8, fmi3UInt8)
NO_SUCH_TYPE(Int16, fmi3Int16)
NO_SUCH_TYPE(UInt16, fmi3UInt16)
NO_SUCH_TYPE(UInt32, fmi3UInt32)
NO_SUCH_TYPE(Int64, fmi3Int64)
NO_SUCH_TYPE(UInt64, fmi3UInt64)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues) {
    (void)valueSizes; (void)values; (void)nValues;
    return no_such_type(c, "fmi3GetBinary", CALL_GET, vr, nvr);
}
fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    (void)valueSizes; (void)values; (void)nValues;
    return no_such_type(c, "fmi3SetBinary", CALL_SET, vr, nvr);
}
fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    (void)values;
    return no_such_type(c, "fmi3GetClock", CALL_GET, vr, nvr);
}
fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    (void)values;
    return no_such_type(c, "fmi3SetClock", CALL_SET, vr, nvr);
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    (void)noSetFMUStatePriorToCurrentPoint;
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (!c || !allowed(c, "fmi3DoStep", CALL_DO_STEP)) return fmi3Error;
    int ok = core_step(c, t, h);
    if (lastSuccessfulTime) *lastSuccessfulTime = ok == 0 ? t + h : t;
    return STATUS(ok);
}

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *out) {
    if (!c || !allowed(c, "fmi3GetFMUState", CALL_FMU_STATE)) return fmi3Error;
    if (!out) return fail(c, "%s: the FMUState pointer is NULL", "fmi3GetFMUState");
    void *st = core_state_get(c, *out);
    if (!st) return fmi3Error;
    *out = st;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState s) {
    if (!c || !allowed(c, "fmi3SetFMUState", CALL_FMU_STATE)) return fmi3Error;
    if (!s) return fail(c, "%s: the FMUState is NULL (get one with fmi3GetFMUState)", "fmi3SetFMUState");
    return STATUS(core_state_set(c, s, "fmi3SetFMUState"));
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *s) {
    if (!c || !allowed(c, "fmi3FreeFMUState", CALL_FMU_STATE)) return fmi3Error;
    if (s && *s) {
        core_state_free(*s);
        *s = NULL;
    }
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState s, size_t *n) {
    if (!c || !allowed(c, "fmi3SerializedFMUStateSize", CALL_FMU_STATE)) return fmi3Error;
    if (!s || !n) return fail(c, "%s: the FMUState or the size pointer is NULL", "fmi3SerializedFMUStateSize");
    *n = core_state_bytes();
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState s, fmi3Byte bytes[], size_t n) {
    if (!c || !allowed(c, "fmi3SerializeFMUState", CALL_FMU_STATE)) return fmi3Error;
    if (!s || !bytes) return fail(c, "%s: the FMUState or the buffer is NULL", "fmi3SerializeFMUState");
    return STATUS(core_state_serialise(c, s, (unsigned char *)bytes, n, "fmi3SerializeFMUState"));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte bytes[], size_t n, fmi3FMUState *out) {
    if (!c || !allowed(c, "fmi3DeserializeFMUState", CALL_FMU_STATE)) return fmi3Error;
    if (!bytes || !out) return fail(c, "%s: the buffer or the FMUState pointer is NULL", "fmi3DeserializeFMUState");
    void *st = core_state_deserialise(c, (const unsigned char *)bytes, n, *out, "fmi3DeserializeFMUState");
    if (!st) return fmi3Error;
    *out = st;
    return fmi3OK;
}

/* what these FMUs do not do: refused in every state, naming the capability they declare absent */
static fmi3Status unsupported(fmi3Instance c, const char *call) {
    if (c) allowed(c, call, CALL_NEVER); /* allowed in no state: refused and logged */
    return fmi3Error;
}
#define UNSUPPORTED(call, why) unsupported(c, call " (" why ")")

fmi3Status fmi3EnterEventMode(fmi3Instance c) { return UNSUPPORTED("fmi3EnterEventMode", "hasEventMode = false"); }
fmi3Status fmi3EnterStepMode(fmi3Instance c) { return UNSUPPORTED("fmi3EnterStepMode", "hasEventMode = false"); }
fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) { return UNSUPPORTED("fmi3EnterConfigurationMode", "no structural parameter"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) { return UNSUPPORTED("fmi3ExitConfigurationMode", "no structural parameter"); }
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) { return UNSUPPORTED("fmi3EvaluateDiscreteStates", "hasEventMode = false"); }
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) { return UNSUPPORTED("fmi3EnterContinuousTimeMode", "co-simulation only"); }
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr, size_t *n) {
    (void)vr; (void)n;
    return UNSUPPORTED("fmi3GetNumberOfVariableDependencies", "providesPerElementDependencies = false");
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent, size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[], size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return UNSUPPORTED("fmi3GetVariableDependencies", "providesPerElementDependencies = false");
}
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return UNSUPPORTED("fmi3GetDirectionalDerivative", "providesDirectionalDerivatives = false");
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return UNSUPPORTED("fmi3GetAdjointDerivative", "providesAdjointDerivatives = false");
}
fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues) {
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues;
    return UNSUPPORTED("fmi3GetOutputDerivatives", "maxOutputDerivativeOrder = 0");
}
fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)intervals; (void)qualifiers;
    return UNSUPPORTED("fmi3GetIntervalDecimal", "no clocks");
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers;
    return UNSUPPORTED("fmi3GetIntervalFraction", "no clocks");
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    return UNSUPPORTED("fmi3GetShiftDecimal", "no clocks");
}
fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return UNSUPPORTED("fmi3GetShiftFraction", "no clocks");
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 intervals[]) {
    (void)vr; (void)nvr; (void)intervals;
    return UNSUPPORTED("fmi3SetIntervalDecimal", "no clocks");
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return UNSUPPORTED("fmi3SetIntervalFraction", "no clocks");
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    return UNSUPPORTED("fmi3SetShiftDecimal", "no clocks");
}
fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return UNSUPPORTED("fmi3SetShiftFraction", "no clocks");
}
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate, fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
    return UNSUPPORTED("fmi3UpdateDiscreteStates", "hasEventMode = false");
}
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return UNSUPPORTED("fmi3CompletedIntegratorStep", "co-simulation only");
}
fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time) {
    (void)time;
    return UNSUPPORTED("fmi3SetTime", "co-simulation only");
}
fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx) {
    (void)x; (void)nx;
    return UNSUPPORTED("fmi3SetContinuousStates", "co-simulation only");
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t nx) {
    (void)dx; (void)nx;
    return UNSUPPORTED("fmi3GetContinuousStateDerivatives", "co-simulation only");
}
fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t nz) {
    (void)z; (void)nz;
    return UNSUPPORTED("fmi3GetEventIndicators", "co-simulation only");
}
fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx) {
    (void)x; (void)nx;
    return UNSUPPORTED("fmi3GetContinuousStates", "co-simulation only");
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 nominals[], size_t nx) {
    (void)nominals; (void)nx;
    return UNSUPPORTED("fmi3GetNominalsOfContinuousStates", "co-simulation only");
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) {
    (void)n;
    return UNSUPPORTED("fmi3GetNumberOfEventIndicators", "co-simulation only");
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) {
    (void)n;
    return UNSUPPORTED("fmi3GetNumberOfContinuousStates", "co-simulation only");
}
fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clockReference, fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return UNSUPPORTED("fmi3ActivateModelPartition", "no scheduled execution");
}
