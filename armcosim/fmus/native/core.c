/* The life cycle both FMI layers share (see core.h): the rules follow the Reference FMUs: a call
 * out of order is refused, logged with why, and leaves the instance in the error state; a failed
 * instance refuses every later step, repeating the first error; parameters are fixed once
 * initialisation ends; no user text ever reaches a format string. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#ifdef ARMCOSIM_TEST_STEP_DELAY_NS
#include <time.h>
#endif

#include "core.h"
#include "problems.h"

#define MAX_STEP 1.0 /* s: the longest communication step (a longer one is refused, not guessed) */

static const char *PHASE_NAMES[] = {"instantiated", "initializing", "stepping", "terminated", "failed"};

const VarInfo *slave_variable(ValueRef vr) {
    if (vr < MODEL_NVARS && MODEL_VARS[vr].vr == vr) return &MODEL_VARS[vr]; /* numbered in order */
    for (size_t i = 0; i < MODEL_NVARS; i++)
        if (MODEL_VARS[i].vr == vr) return &MODEL_VARS[i];
    return NULL;
}

/* every parameter and input of the model's table set to its start value through the model's own
 * setters, after its model_defaults: the defaults are the modelDescription's, written once */
static void start_values(Model *m) {
    char ignored[8];
    for (size_t i = 0; i < MODEL_NVARS; i++) {
        const VarInfo *v = &MODEL_VARS[i];
        if (v->causality != CAUS_PARAMETER && v->causality != CAUS_INPUT) continue;
        if (v->kind == KIND_REAL) model_set_real(m, v->vr, v->start, ignored, sizeof ignored);
        else if (v->kind == KIND_INTEGER) model_set_integer(m, v->vr, (int)v->start, ignored, sizeof ignored);
        else if (v->kind == KIND_BOOLEAN) model_set_boolean(m, v->vr, v->start != 0.0, ignored, sizeof ignored);
        else model_set_string(m, v->vr, v->start_text ? v->start_text : "", ignored, sizeof ignored);
    }
}

int core_open(Core *core, const char *resources) {
    core->model = calloc(1, model_size());
    if (!core->model) return -1;
    snprintf(core->resources, sizeof core->resources, "%s", resources ? resources : "");
    model_defaults(core->model);
    start_values(core->model);
    model_attach(core->model, core->resources);
    core->phase = PHASE_INSTANTIATED;
    core->t_next = -INFINITY;
    return 0;
}

void core_close(Core *core) {
    if (!core->model) return;
    model_release(core->model);
    free(core->model);
    core->model = NULL;
}

void core_reset(Core *core) {
    model_release(core->model);
    model_defaults(core->model);
    start_values(core->model);
    model_attach(core->model, core->resources);
    core->phase = PHASE_INSTANTIATED;
    core->failure[0] = 0;
    core->t_next = -INFINITY;
    core->start_time = 0.0;
}

int core_fail(Core *core, const char *fmt, ...) {
    char text[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    if (core->phase != PHASE_FAILED) snprintf(core->failure, sizeof core->failure, "%s", text);
    core->phase = PHASE_FAILED;
    core->log(core, 1, text);
    return -1;
}

int core_allowed(Core *core, const char *call, unsigned states) {
    if (states & IN(core->phase)) return 1;
    char list[128] = "";
    for (int p = PHASE_INSTANTIATED; p <= PHASE_FAILED; p++)
        if (states & IN(p)) {
            if (list[0]) strncat(list, ", ", sizeof list - strlen(list) - 1);
            strncat(list, PHASE_NAMES[p], sizeof list - strlen(list) - 1);
        }
    if (core->phase == PHASE_FAILED)
        core_fail(core, "%s refused: the FMU failed earlier (%s); allowed in: %s", call, core->failure,
                  list[0] ? list : "no state of this FMU");
    else
        core_fail(core, "%s called in state %s: allowed in: %s%s", call, PHASE_NAMES[core->phase],
                  list[0] ? list : "no state of this FMU",
                  (states & S_STEP) && core->phase < PHASE_STEPPING ? " (initialise the FMU first)" : "");
    return 0;
}

const VarInfo *core_settable(Core *core, const char *call, ValueRef vr, VarKind kind) {
    const VarInfo *v = slave_variable(vr);
    const char *type = core->names->type_names[kind];
    if (!v || v->kind != kind) {
        core_fail(core, "%s: valueReference %u is not a variable of type %s", call, (unsigned)vr, type);
        return NULL;
    }
    if (v->causality == CAUS_OUTPUT || v->causality == CAUS_OTHER) {
        core_fail(core, "%s: %s cannot be set (causality output)", call, v->name);
        return NULL;
    }
    if (v->causality == CAUS_PARAMETER && core->phase != PHASE_INSTANTIATED && core->phase != PHASE_INITIALIZING) {
        core_fail(core, "%s is a fixed parameter: it can be set only before initialisation ends", v->name);
        return NULL;
    }
    return v;
}

/* a value the model refused: its own message, else the generic one */
static int refused(Core *core, const char *call, const VarInfo *v, const char *err) {
    return err[0] ? core_fail(core, "%s", err) : core_fail(core, "%s: %s cannot be set", call, v->name);
}

int core_set_real(Core *core, const char *call, ValueRef vr, double value) {
    char err[400] = "";
    const VarInfo *v = core_settable(core, call, vr, KIND_REAL);
    if (!v) return -1;
    if (v->causality == CAUS_PARAMETER && !isfinite(value)) return core_fail(core, "%s = %g: must be finite", v->name, value);
    return model_set_real(core->model, vr, value, err, sizeof err) ? refused(core, call, v, err) : 0;
}

int core_set_integer(Core *core, const char *call, ValueRef vr, int value) {
    char err[400] = "";
    const VarInfo *v = core_settable(core, call, vr, KIND_INTEGER);
    if (!v) return -1;
    return model_set_integer(core->model, vr, value, err, sizeof err) ? refused(core, call, v, err) : 0;
}

int core_set_boolean(Core *core, const char *call, ValueRef vr, int value) {
    char err[400] = "";
    const VarInfo *v = core_settable(core, call, vr, KIND_BOOLEAN);
    if (!v) return -1;
    return model_set_boolean(core->model, vr, value != 0, err, sizeof err) ? refused(core, call, v, err) : 0;
}

int core_set_string(Core *core, const char *call, ValueRef vr, const char *value) {
    char err[400] = "";
    const VarInfo *v = core_settable(core, call, vr, KIND_STRING);
    if (!v) return -1;
    if (!value) return core_fail(core, "%s: %s = NULL: a String must be text", call, v->name);
    return model_set_string(core->model, vr, value, err, sizeof err) ? refused(core, call, v, err) : 0;
}

int core_start(Core *core, double start_time) {
    if (!isfinite(start_time)) return core_fail(core, "the start time must be finite (%g)", start_time);
    core->start_time = start_time;
    return 0;
}

/* every parameter against its range from the model's [ranges] (the generated table), all in one
 * message; the model's own rules (several parameters together) only once these hold */
static int range_problems(const Model *model, char *err, size_t n) {
    Problems ps = problems_in(err, n);
    for (size_t i = 0; i < MODEL_NVARS; i++) {
        const VarInfo *v = &MODEL_VARS[i];
        if (!v->rule) continue;
        double x;
        int k;
        char text[32];
        if (v->kind == KIND_INTEGER) {
            if (model_get_integer(model, v->vr, &k) != 0) continue;
            x = k;
            snprintf(text, sizeof text, "%d", k);
        } else if (model_get_real(model, v->vr, &x) != 0) {
            continue;
        } else {
            repr_real(x, text);
        }
        int low_ok = v->low_open ? x > v->low : x >= v->low, high_ok = v->high_open ? x < v->high : x <= v->high;
        if (!(isfinite(x) && low_ok && high_ok)) problem(&ps, "%s = %s: %s", v->name, text, v->rule);
    }
    return ps.used ? -1 : 0;
}

/* what is wrong with a state's model, which the state would restore: an initialised one's
 * parameters out of their ranges, or the model's own objection (model_state_problem) */
static int state_problem(const Model *model, int phase, char *err, size_t n) {
    if ((phase == PHASE_STEPPING || phase == PHASE_TERMINATED) && range_problems(model, err, n) != 0) return -1;
    return model_state_problem(model, err, n);
}

int core_initialise(Core *core) {
    char err[400];
    if (range_problems(core->model, err, sizeof err) != 0) return core_fail(core, "initialisation failed: %s", err);
    if (model_initialise(core->model, core->start_time, err, sizeof err) != 0)
        return core_fail(core, "initialisation failed: %s", err);
    core->phase = PHASE_STEPPING;
    core->t_next = core->start_time; /* the first step starts at the experiment's start */
    return 0;
}

int core_step(Core *core, double t, double h) {
    char err[400];
    if (!(h > 0.0 && h <= MAX_STEP && isfinite(t)))
        return core_fail(core, "doStep(t=%g, h=%g): t must be finite and h within (0, %g] s", t, h, MAX_STEP);
    if (t < core->t_next - 1e-9 * fmax(1.0, fabs(core->t_next)))
        return core_fail(core, "doStep(t=%.17g): time went backwards (the last step ended at t = %.17g); to go "
                         "back, restore an earlier FMU state (%s)", t, core->t_next, core->names->set_state);
    if (t > core->t_next + 1e-9 * fmax(1.0, fabs(core->t_next)))
        return core_fail(core, "doStep(t=%.17g): the last step ended at t = %.17g; a step starts where the last one "
                         "ended, so the %g s between would go unsimulated", t, core->t_next, t - core->t_next);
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
    if (model_step(core->model, t, h, err, sizeof err) != 0) return core_fail(core, "%s", err);
    core->t_next = t + h;
    return 0;
}

/* An FMU state is a copy of the instance's phase, clock and model: the models hold no pointers in
 * their state bytes, so a copy is the whole state. Serialised, it is prefixed by a tag, the GUID
 * (FMI 3: the instantiation token) and the model's size, and a state from another FMU or another
 * build is refused. */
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

static State *state_new(void) {
    State *st = calloc(1, sizeof *st);
    if (st && !(st->model = calloc(1, model_size()))) {
        free(st);
        st = NULL;
    }
    return st;
}

void *core_state_get(Core *core, void *reuse) {
    State *st = reuse ? reuse : state_new();
    if (!st) {
        core_fail(core, "getting the FMU state: out of memory");
        return NULL;
    }
    st->phase = core->phase;
    st->t_next = core->t_next;
    st->start_time = core->start_time;
    memcpy(st->failure, core->failure, sizeof st->failure);
    memcpy(st->model, core->model, model_state_size());
    return st;
}

int core_state_set(Core *core, const void *state, const char *call) {
    const State *st = state;
    char err[400] = "";
    if (state_problem(st->model, st->phase, err, sizeof err) != 0) return core_fail(core, "%s: %s", call, err);
    core->phase = st->phase;
    core->t_next = st->t_next;
    core->start_time = st->start_time;
    memcpy(core->failure, st->failure, sizeof core->failure);
    memcpy(core->model, st->model, model_state_size());
    if (model_restored(core->model, core->phase == PHASE_STEPPING || core->phase == PHASE_TERMINATED, err,
                       sizeof err) != 0)
        return core_fail(core, "%s: %s", call, err);
    return 0;
}

void core_state_free(void *state) {
    State *st = state;
    if (!st) return;
    free(st->model);
    free(st);
}

size_t core_state_bytes(void) { return sizeof(StateHeader) + model_state_size(); }

int core_state_serialise(Core *core, const void *state, unsigned char *bytes, size_t n, const char *call) {
    const State *st = state;
    if (n < core_state_bytes())
        return core_fail(core, "%s: the buffer holds %zu bytes, the state needs %zu", call, n, core_state_bytes());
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
    return 0;
}

void *core_state_deserialise(Core *core, const unsigned char *bytes, size_t n, void *reuse, const char *call) {
    StateHeader head;
    if (n != core_state_bytes()) {
        core_fail(core, "%s: %zu bytes are not a state of this FMU (%zu expected)", call, n, core_state_bytes());
        return NULL;
    }
    memcpy(&head, bytes, sizeof head);
    if (strncmp(head.tag, STATE_TAG, sizeof head.tag) != 0 || strncmp(head.guid, MODEL_GUID, sizeof head.guid) != 0 ||
        head.model_size != model_state_size() || (unsigned)head.phase > PHASE_FAILED) {
        core_fail(core, "%s: the bytes are not a state of this FMU (another FMU or build)", call);
        return NULL;
    }
    char err[400] = "";
    Model *probe = calloc(1, model_size()); /* the bytes judged before any state takes them */
    if (!probe) {
        core_fail(core, "%s: out of memory", call);
        return NULL;
    }
    memcpy(probe, bytes + sizeof head, model_state_size());
    int bad = state_problem(probe, head.phase, err, sizeof err);
    free(probe);
    if (bad) {
        core_fail(core, "%s: %s", call, err);
        return NULL;
    }
    State *st = reuse ? reuse : state_new();
    if (!st) {
        core_fail(core, "%s: out of memory", call);
        return NULL;
    }
    st->phase = head.phase;
    st->t_next = head.t_next;
    st->start_time = head.start_time;
    memcpy(st->failure, head.failure, sizeof st->failure);
    st->failure[sizeof st->failure - 1] = 0;
    memcpy(st->model, bytes + sizeof head, model_state_size());
    return st;
}
