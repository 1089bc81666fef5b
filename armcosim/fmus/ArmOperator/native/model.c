/* The ArmOperator FMU in C: the human-operator model (operator.h, shared with armcosim's C stepper;
 * runtime/human.py and fmus/ArmOperator/slave.py in Python), so every kind pushes the same torque;
 * here its parameters, their checks and its own clock. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "model_vars.h"
#include "operator.h"
#include "problems.h"
#include "slave.h"

#define MAX_DELAY_STEPS 1000

struct Model {
    double stiffness, damping, delay, torque_limit, feedforward_inertia, amplitude, frequency, ramp;
    double lift_from, lift_to, lift_start, lift_duration, sample_period;
    char target[8]; /* "sine" or "lift" (a longer value is refused at once) */
    double theta, tau, start_time;
    long delay_steps, count, n;
    double history[MAX_DELAY_STEPS + 2];
};

size_t model_size(void) { return sizeof(Model); }
PLAIN_MODEL_HOOKS

/* the ring buffer's size and place, the clock and the target's name: an edited state must not
 * index outside the history or divide by a zero size (found by tests/test_sanitizers.py) */
int model_state_problem(const Model *m, char *err, size_t n) {
    int fresh = m->n == 0 && m->delay_steps == 0 && m->count == 0; /* before initialisation */
    int ok = (fresh || (m->n >= 2 && m->n <= MAX_DELAY_STEPS + 2 && m->delay_steps == m->n - 2)) &&
             m->count >= 0 && memchr(m->target, 0, sizeof m->target) != NULL;
    if (!ok) snprintf(err, n, "the state's delay buffer, clock or target are out of range");
    return ok ? 0 : -1;
}

int model_restored(Model *m, int initialised, char *err, size_t n) {
    if (model_state_problem(m, err, n) != 0) return -1;
    if (initialised && !(m->n >= 2 && isfinite(m->sample_period) && m->sample_period > 0)) {
        snprintf(err, n, "the state is one of a stepping operator, but its delay buffer or sample period is not");
        return -1;
    }
    return 0;
}

void model_defaults(Model *m) {
    *m = (Model){0};
}

static double *real_of(Model *m, ValueRef vr) {
    switch (vr) {
    case VR_stiffness: return &m->stiffness;
    case VR_damping: return &m->damping;
    case VR_delay: return &m->delay;
    case VR_torque_limit: return &m->torque_limit;
    case VR_feedforward_inertia: return &m->feedforward_inertia;
    case VR_amplitude: return &m->amplitude;
    case VR_frequency: return &m->frequency;
    case VR_ramp: return &m->ramp;
    case VR_lift_from: return &m->lift_from;
    case VR_lift_to: return &m->lift_to;
    case VR_lift_start: return &m->lift_start;
    case VR_lift_duration: return &m->lift_duration;
    case VR_sample_period: return &m->sample_period;
    case VR_theta: return &m->theta;
    case VR_tau: return &m->tau;
    default: return NULL;
    }
}

int model_get_real(const Model *m, ValueRef vr, double *v) {
    const double *p = real_of((Model *)m, vr);
    if (!p) return -1;
    *v = *p;
    return 0;
}

int model_set_real(Model *m, ValueRef vr, double v, char *err, size_t n) {
    double *p = vr == VR_tau ? NULL : real_of(m, vr);
    if (!p) return -1;
    *p = v;
    return 0;
}

/* target_code: the target as a number, for tools that set no String (OMSimulator): 0 sine, 1 lift */
int model_get_integer(const Model *m, ValueRef vr, int *v) {
    if (vr != VR_target_code) return -1;
    *v = !strcmp(m->target, "sine") ? 0 : !strcmp(m->target, "lift") ? 1 : -1;
    return 0;
}

int model_set_integer(Model *m, ValueRef vr, int v, char *err, size_t n) {
    if (vr != VR_target_code) return -1;
    if (v != 0 && v != 1) {
        snprintf(err, n, "target_code = %d: allowed range is 0..1 (0 sine, 1 lift)", v);
        return -1;
    }
    snprintf(m->target, sizeof m->target, "%s", v == 0 ? "sine" : "lift");
    return 0;
}
int model_get_boolean(const Model *m, ValueRef vr, int *v) { return -1; }
int model_set_boolean(Model *m, ValueRef vr, int v, char *err, size_t n) { return -1; }

int model_get_string(const Model *m, ValueRef vr, const char **v) {
    if (vr != VR_target) return -1;
    *v = m->target;
    return 0;
}

int model_set_string(Model *m, ValueRef vr, const char *v, char *err, size_t n) {
    if (vr != VR_target) return -1;
    if (strcmp(v, "sine") != 0 && strcmp(v, "lift") != 0) {
        snprintf(err, n, "target = '%.60s': allowed values are sine, lift", v);
        return -1;
    }
    snprintf(m->target, sizeof m->target, "%s", v);
    return 0;
}

int model_initialise(Model *m, double start_time, char *err, size_t n) {
    /* each parameter's range is checked first by the FMI layer (model.toml's [ranges]); here the
     * rules of one target, and the delay's ring, which depends on the sample period */
    Problems ps = problems_in(err, n);
    double h = m->sample_period;
    if (!strcmp(m->target, "sine") && !(m->frequency > 0)) problem(&ps, "frequency = %.17g: must be > 0", m->frequency);
    if (!strcmp(m->target, "lift") && !(m->lift_duration > 0))
        problem(&ps, "lift_duration = %.17g: must be > 0", m->lift_duration);
    if (ps.used) return -1;
    double steps = nearbyint(m->delay / h); /* Python's round: half to even */
    if (!(steps <= MAX_DELAY_STEPS)) {
        snprintf(err, n, "delay = %.17g: allowed range is 0..%g s (%d samples of %g s)", m->delay,
                 MAX_DELAY_STEPS * h, MAX_DELAY_STEPS, h);
        return -1;
    }
    m->start_time = start_time;
    m->delay_steps = steps > 0 ? (long)steps : 0;
    m->n = m->delay_steps + 2;
    m->count = 0;
    memset(m->history, 0, sizeof m->history);
    m->tau = 0.0;
    return 0;
}

int model_step(Model *m, double t, double h, char *err, size_t n) {
    if (fabs(h - m->sample_period) > 1e-6 * m->sample_period) {  /* a master adding up its time is off by ~1e-9 */
        snprintf(err, n, "doStep(h = %.17g): the operator samples once per step of sample_period = %.17g s", h,
                 m->sample_period);
        return -1;
    }
    double tk = m->start_time + m->count * m->sample_period; /* its own clock: k h exactly */
    if (fabs(t - tk) > 1e-6 * m->sample_period) {
        snprintf(err, n, "doStep(t = %.17g): the operator samples every %.17g s from the start time; its next "
                 "sample is at t = %.17g", t, m->sample_period, tk);
        return -1;
    }
    if (!isfinite(m->theta)) { snprintf(err, n, "t = %.6f s: non-finite input theta = %.17g", t, m->theta); return -1; }
    OperatorLaw law = {m->stiffness, m->damping, m->feedforward_inertia, m->torque_limit, strcmp(m->target, "sine") != 0,
                       m->amplitude, m->frequency, m->ramp, m->lift_from, m->lift_to, m->lift_start, m->lift_duration};
    m->tau = operator_torque(&law, m->history, m->n, m->delay_steps, &m->count, m->sample_period, tk, m->theta);
    return 0;
}
