/* The ArmController FMU in C: the twin of fmus/ArmController/slave.py. It samples its inputs at
 * its own clock (sample_period) and holds u in between; the law is one of laws.c, discretised
 * inside the FMU when initialisation ends. Its defaults are the pythonfmu FMU's start values (the
 * paper's case-1 design, from the generated variable table: written once, in runtime/paper.py);
 * a design_file or the individual parameters override them. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "design_json.h"
#include "laws.h"
#include "model_vars.h"
#include "slave.h"

#define SAMPLE_PERIOD_MIN 1e-5 /* s; a shorter period would make a 1 ms step take 100+ law samples */
#define PATH_MAX_CHARS 4096

struct Model {
    LawParams p;
    double sample_period;
    LawKind law_kind;
    char design_file[PATH_MAX_CHARS];
    double theta_meas, tau_meas; /* inputs */
    int regulator_on;
    double held[OUT_COUNT]; /* the last sample's outputs, held between samples */
    int fault;
    Law law;
    double start_time;
    long long samples;
};

size_t model_size(void) { return sizeof(Model); }
PLAIN_MODEL_HOOKS

int model_state_problem(const Model *m, char *err, size_t n) {
    const Law *law = &m->law;
    const Path *paths[] = {&law->ff, &law->fb, &law->desired};
    int bad = !((unsigned)m->law_kind < LAW_COUNT) || !((unsigned)law->kind < LAW_COUNT) ||
              !(m->p.nf >= 0 && m->p.nf <= NF_MAX) || !(law->n >= 0 && law->n <= NZ_MAX) ||
              memchr(m->design_file, 0, sizeof m->design_file) == NULL || m->samples < 0 || !isfinite(m->start_time);
    for (int i = 0; i < 3; i++) bad = bad || !(paths[i]->n >= 0 && paths[i]->n <= 2);
    if (bad) snprintf(err, n, "the state's law, regulator order, sizes or design_file are out of range");
    return bad ? -1 : 0;
}

/* an initialised state's sample_period is checked against its range by the FMI layer (core.c's
 * state_problem, from model.toml's [ranges]) before the state is taken */
int model_restored(Model *m, int initialised, char *err, size_t n) {
    return model_state_problem(m, err, n) != 0 ? -1 : 0;
}

/* the storage of a Real parameter or input, found by name for the vectors and matrices */
static double *real_slot(Model *m, ValueRef vr) {
    LawParams *p = &m->p;
    switch (vr) {
    case VR_m: return &p->m;
    case VR_b: return &p->b;
    case VR_k: return &p->k;
    case VR_md: return &p->md;
    case VR_bd: return &p->bd;
    case VR_kd: return &p->kd;
    case VR_K3: return &p->K3;
    case VR_Gv: return &p->Gv;
    case VR_gv: return &p->gv;
    case VR_observer_pole: return &p->observer_pole;
    case VR_torque_limit: return &p->torque_limit;
    case VR_sample_period: return &m->sample_period;
    case VR_theta_meas: return &m->theta_meas;
    case VR_tau_meas: return &m->tau_meas;
    default: break;
    }
    const VarInfo *v = slave_variable(vr);
    int i, j;
    char tail;
    if (!v || v->kind != KIND_REAL) return NULL;
    if (sscanf(v->name, "Af[%d,%d%c", &i, &j, &tail) == 3 && tail == ']' && i >= 1 && i <= NF_MAX && j >= 1 &&
        j <= NF_MAX)
        return &p->Af[i - 1][j - 1];
    if (sscanf(v->name, "Bf[%d%c", &i, &tail) == 2 && tail == ']' && i >= 1 && i <= NF_MAX) return &p->Bf[i - 1];
    if (sscanf(v->name, "Cf[%d%c", &i, &tail) == 2 && tail == ']' && i >= 1 && i <= NF_MAX) return &p->Cf[i - 1];
    if (sscanf(v->name, "K1[%d%c", &i, &tail) == 2 && tail == ']' && i >= 1 && i <= 2) return &p->K1[i - 1];
    if (sscanf(v->name, "L[%d%c", &i, &tail) == 2 && tail == ']' && i >= 1 && i <= 2) return &p->L[i - 1];
    if (sscanf(v->name, "K2[%d%c", &i, &tail) == 2 && tail == ']' && i >= 1 && i <= 2) return &p->K2[i - 1];
    return NULL;
}

static int output_index(ValueRef vr) {
    switch (vr) {
    case VR_u: return OUT_U;
    case VR_u1: return OUT_U1;
    case VR_u2: return OUT_U2;
    case VR_u3: return OUT_U3;
    case VR_theta_d: return OUT_THETA_D;
    case VR_f: return OUT_F;
    default: return -1;
    }
}

int model_get_real(const Model *m, ValueRef vr, double *v) {
    int out = output_index(vr);
    if (out >= 0) { *v = m->held[out]; return 0; }
    const double *slot = real_slot((Model *)m, vr);
    if (!slot) return -1;
    *v = *slot;
    return 0;
}

int model_set_real(Model *m, ValueRef vr, double v, char *err, size_t n) {
    double *slot = real_slot(m, vr);
    if (!slot) return -1;
    *slot = v;
    return 0;
}

int model_get_integer(const Model *m, ValueRef vr, int *v) {
    if (vr == VR_nf) { *v = m->p.nf; return 0; }
    if (vr == VR_fault) { *v = m->fault; return 0; }
    if (vr == VR_law_code) { *v = (int)m->law_kind; return 0; }
    return -1;
}

int model_set_integer(Model *m, ValueRef vr, int v, char *err, size_t n) {
    if (vr == VR_law_code) { /* the law as a number: for tools that set no String (OMSimulator) */
        if (v < 0 || v >= LAW_COUNT) {
            snprintf(err, n, "law_code = %d: allowed range is 0..%d (0 complementary, 1 pd, 2 nac, 3 tda, 4 eso)", v,
                     LAW_COUNT - 1);
            return -1;
        }
        m->law_kind = (LawKind)v;
        return 0;
    }
    if (vr != VR_nf) return -1;
    if (v < 0 || v > NF_MAX) {
        snprintf(err, n, "nf = %d: allowed range is 0..%d", v, NF_MAX);
        return -1;
    }
    m->p.nf = v;
    return 0;
}

int model_get_boolean(const Model *m, ValueRef vr, int *v) {
    if (vr == VR_regulator_on) { *v = m->regulator_on; return 0; }
    return -1;
}

int model_set_boolean(Model *m, ValueRef vr, int v, char *err, size_t n) {
    if (vr == VR_regulator_on) { m->regulator_on = v; return 0; }
    return -1;
}

int model_get_string(const Model *m, ValueRef vr, const char **v) {
    if (vr == VR_law) { *v = LAW_NAMES[m->law_kind]; return 0; }
    if (vr == VR_design_file) { *v = m->design_file; return 0; }
    return -1;
}

int model_set_string(Model *m, ValueRef vr, const char *v, char *err, size_t n) {
    if (vr == VR_law) {
        for (int i = 0; i < LAW_COUNT; i++)
            if (strcmp(v, LAW_NAMES[i]) == 0) { m->law_kind = (LawKind)i; return 0; }
        snprintf(err, n, "law = '%.100s': allowed values are complementary, pd, nac, tda, eso", v);
        return -1;
    }
    if (vr == VR_design_file) {
        if (strlen(v) >= sizeof m->design_file) {
            snprintf(err, n, "design_file: a path of %zu characters; at most %zu", strlen(v), sizeof m->design_file - 1);
            return -1;
        }
        snprintf(m->design_file, sizeof m->design_file, "%s", v);
        return 0;
    }
    return -1;
}

void model_defaults(Model *m) {
    memset(m, 0, sizeof *m);
}

int model_initialise(Model *m, double start_time, char *err, size_t n) {
    if (m->design_file[0] && design_file_read(m->design_file, &m->p, err, n) != 0) return -1;
    double h = m->sample_period; /* within its range: the FMI layer checked it first ([ranges]) */
    if (law_init(&m->law, m->law_kind, &m->p, h, err, n) != 0) return -1;
    m->start_time = start_time;
    m->samples = 0;
    m->fault = 0;
    return 0;
}

int model_step(Model *m, double t, double step, char *err, size_t n) {
    double theta = m->theta_meas, tau = m->tau_meas, h = m->sample_period;
    if (!(isfinite(theta) && isfinite(tau))) {
        m->fault = 1;
        snprintf(err, n, "t = %.6f s: non-finite input (theta_meas = %g, tau_meas = %g); u is held at %.17g", t, theta,
                 tau, m->held[OUT_U]);
        return -1;
    }
    double end = t + step - 1e-6 * h;
    /* the samples due in this step: at most step / h + 1 (a state whose sample count or clock was
     * edited must not make a step run for ever: found by tests/test_sanitizers.py) */
    double due = ceil((end - m->start_time) / h) - (double)m->samples;
    if (!(due <= step / fmax(h, SAMPLE_PERIOD_MIN) + 2.0)) {
        snprintf(err, n, "t = %.6f s: the controller's clock (%lld samples from t = %.17g) does not match the step",
                 t, m->samples, m->start_time);
        return -1;
    }
    while (m->start_time + (double)m->samples * h < end) { /* every sample instant inside this step */
        law_step(&m->law, theta, tau, m->regulator_on);
        m->samples++;
    }
    if (!isfinite(m->law.values[OUT_U])) { /* an overflowing gain or state: never hand out NaN with OK */
        m->fault = 2;
        snprintf(err, n, "t = %.6f s: the control law's output u = %g is not finite (theta_meas = %g, tau_meas = %g); "
                 "u is held at %.17g", t, m->law.values[OUT_U], theta, tau, m->held[OUT_U]);
        return -1;
    }
    memcpy(m->held, m->law.values, sizeof m->held);
    return 0;
}
