/* The ArmPlant2Dof FMU in C: the planar two-link arm of Fig. 8 (right) with the load at the end of
 * link 2, RK4 sub-steps, per-joint friction, saturation and encoders. Line for line the twin of
 * runtime/plant/arm.py (Arm2Dof) and fmus/ArmPlant2Dof/slave.py: same operations, same order. */
#include <math.h>
#include <stdio.h>

#include "model_vars.h"
#include "plant.h"
#include "problems.h"
#include "slave.h"


struct Model {
    double m, b, k, lc, link1, link2, load_mass, coulomb, stribeck, v_stribeck, v_smooth, torque_limit;
    double theta1_0, theta2_0, encoder_resolution;
    int substeps;
    double u[2], tau[2], tau_rate[2], d[2], noise[2];
    double q1, q2, w1, w2, applied[2];
    double a, m11, m22, g1, g2;
    int started;
};

size_t model_size(void) { return sizeof(Model); }
PLAIN_MODEL_HOOKS

void model_defaults(Model *m) {
    *m = (Model){0};
}

static double *param(Model *m, ValueRef vr) {
    switch (vr) {
    case VR_m: return &m->m;
    case VR_b: return &m->b;
    case VR_k: return &m->k;
    case VR_lc: return &m->lc;
    case VR_link1: return &m->link1;
    case VR_link2: return &m->link2;
    case VR_load_mass: return &m->load_mass;
    case VR_coulomb: return &m->coulomb;
    case VR_stribeck: return &m->stribeck;
    case VR_v_stribeck: return &m->v_stribeck;
    case VR_v_smooth: return &m->v_smooth;
    case VR_torque_limit: return &m->torque_limit;
    case VR_theta1_0: return &m->theta1_0;
    case VR_theta2_0: return &m->theta2_0;
    case VR_encoder_resolution: return &m->encoder_resolution;
    case VR_u1: return &m->u[0];
    case VR_u2: return &m->u[1];
    case VR_tau1: return &m->tau[0];
    case VR_tau2: return &m->tau[1];
    case VR_tau_rate1: return &m->tau_rate[0];
    case VR_tau_rate2: return &m->tau_rate[1];
    case VR_d1: return &m->d[0];
    case VR_d2: return &m->d[1];
    case VR_noise_torque1: return &m->noise[0];
    case VR_noise_torque2: return &m->noise[1];
    default: return NULL;
    }
}

int model_get_real(const Model *m, ValueRef vr, double *v) {
    double q[2] = {m->started ? m->q1 : m->theta1_0, m->started ? m->q2 : m->theta2_0};
    double w[2] = {m->started ? m->w1 : 0.0, m->started ? m->w2 : 0.0};
    switch (vr) {
    case VR_theta1: *v = q[0]; return 0;
    case VR_omega1: *v = w[0]; return 0;
    case VR_theta1_meas: *v = quantise(q[0], m->encoder_resolution); return 0;
    case VR_tau1_meas: *v = m->tau[0]; return 0;
    case VR_u1_applied: *v = m->started ? m->applied[0] : 0.0; return 0;
    case VR_theta2: *v = q[1]; return 0;
    case VR_omega2: *v = w[1]; return 0;
    case VR_theta2_meas: *v = quantise(q[1], m->encoder_resolution); return 0;
    case VR_tau2_meas: *v = m->tau[1]; return 0;
    case VR_u2_applied: *v = m->started ? m->applied[1] : 0.0; return 0;
    default: {
        double *p = param((Model *)m, vr);
        if (!p) return -1;
        *v = *p;
        return 0;
    }
    }
}

int model_set_real(Model *m, ValueRef vr, double v, char *err, size_t n) {
    double *p = param(m, vr);
    if (!p) return -1;
    *p = v;
    return 0;
}

int model_get_integer(const Model *m, ValueRef vr, int *v) {
    if (vr == VR_substeps) { *v = m->substeps; return 0; }
    return -1;
}

int model_set_integer(Model *m, ValueRef vr, int v, char *err, size_t n) {
    if (vr == VR_substeps) { m->substeps = v; return 0; }
    return -1;
}

int model_get_boolean(const Model *m, ValueRef vr, int *v) { return -1; }
int model_set_boolean(Model *m, ValueRef vr, int v, char *err, size_t n) { return -1; }

/* the plants have no String variables (the FMI layer refuses a String reference before these) */
int model_get_string(const Model *m, ValueRef vr, const char **v) { return -1; }
int model_set_string(Model *m, ValueRef vr, const char *v, char *err, size_t n) { return -1; }

/* the check of Arm2Params.problems() that ties parameters together (each one's range is checked
 * first by the FMI layer, from model.toml's [ranges]); -1 when it fails */
static int parameter_problems(const Model *m, char *err, size_t n) {
    Problems ps = problems_in(err, n);
    double mass = m->k / (G * m->lc);
    if (ps.used == 0 && mass * pow(m->lc, 2.0) >= m->m)
        problem(&ps, "lc = %.17g: too long for m = %.17g and k = %.17g (link inertia would be < 0)", m->lc, m->m, m->k);
    return ps.used ? -1 : 0;
}

PARAMETER_STATE_HOOKS

int model_initialise(Model *m, double start_time, char *err, size_t n) {
    if (parameter_problems(m, err, n) != 0) return -1;
    double mass = m->k / (G * m->lc);
    m->a = mass * m->link1 * m->lc + m->load_mass * m->link1 * m->link2;
    m->m22 = m->m + m->load_mass * pow(m->link2, 2.0);
    m->m11 = m->m + m->m22 + (mass + m->load_mass) * pow(m->link1, 2.0);
    m->g1 = m->k + (mass + m->load_mass) * G * m->link1;
    m->g2 = m->k + m->load_mass * G * m->link2;
    m->q1 = m->theta1_0;
    m->q2 = m->theta2_0;
    m->w1 = m->w2 = 0.0;
    m->applied[0] = m->applied[1] = 0.0;
    m->started = 1;
    return 0;
}

static void accel(const Model *p, double q1, double q2, double w1, double w2, double t1, double t2,
                  double *o1, double *o2) {
    double a = p->a, m22 = p->m22;
    double c2 = cos(q2), s2 = sin(q2);
    double m11 = p->m11 + 2 * a * c2, m12 = m22 + a * c2;
    double g2 = p->g2 * sin(q1 + q2);
    double g1 = p->g1 * sin(q1) + g2;
    double r1 = t1 - p->b * w1 + a * s2 * (2 * w1 * w2 + w2 * w2) - g1;
    double r2 = t2 - p->b * w2 - a * s2 * w1 * w1 - g2;
    if (p->coulomb != 0.0 || p->stribeck != 0.0) {
        r1 += friction_torque(w1, p->coulomb, p->stribeck, p->v_stribeck, p->v_smooth);
        r2 += friction_torque(w2, p->coulomb, p->stribeck, p->v_stribeck, p->v_smooth);
    }
    double det = m11 * m22 - m12 * m12;
    *o1 = (m22 * r1 - m12 * r2) / det;
    *o2 = (m11 * r2 - m12 * r1) / det;
}

int model_step(Model *p, double t, double h, char *err, size_t n) {
    static const char *names[] = {"u1", "u2", "tau1", "tau2", "tau_rate1", "tau_rate2", "d1", "d2",
                                  "noise_torque1", "noise_torque2"};
    double inputs[10] = {p->u[0], p->u[1], p->tau[0], p->tau[1], p->tau_rate[0], p->tau_rate[1], p->d[0], p->d[1],
                         p->noise[0], p->noise[1]};
    size_t used = 0;
    for (int i = 0; i < 10; i++)
        if (!isfinite(inputs[i]) && used < n)
            used += snprintf(err + used, n - used, "%s%s", used ? ", " : "", names[i]);
    if (used) {
        char bad[200];
        snprintf(bad, sizeof bad, "%s", err);
        snprintf(err, n, "t = %.6f s: non-finite input %s; state kept", t, bad);
        return -1;
    }
    double limit = p->torque_limit;
    double u1 = saturate(p->u[0], limit), u2 = saturate(p->u[1], limit);
    p->applied[0] = u1;
    p->applied[1] = u2;
    double c1 = u1 + p->tau[0] + (p->d[0] + p->noise[0]), c2 = u2 + p->tau[1] + (p->d[1] + p->noise[1]);
    double r1 = p->tau_rate[0], r2 = p->tau_rate[1];
    int steps = rk4_steps(h, p->substeps);
    double dt = h / steps, half = 0.5 * dt;
    double q1 = p->q1, q2 = p->q2, w1 = p->w1, w2 = p->w2;
    for (int i = 0; i < steps; i++) {
        double s = i * dt;
        double a1 = c1 + r1 * s, a2 = c2 + r2 * s;
        double m1 = a1 + r1 * half, m2 = a2 + r2 * half;
        double e1 = a1 + r1 * dt, e2 = a2 + r2 * dt;
        double k1a, k1b, k2a, k2b, k3a, k3b, k4a, k4b;
        accel(p, q1, q2, w1, w2, a1, a2, &k1a, &k1b);
        accel(p, q1 + half * w1, q2 + half * w2, w1 + half * k1a, w2 + half * k1b, m1, m2, &k2a, &k2b);
        double v1 = w1 + half * k1a, v2 = w2 + half * k1b;
        accel(p, q1 + half * v1, q2 + half * v2, w1 + half * k2a, w2 + half * k2b, m1, m2, &k3a, &k3b);
        double x1 = w1 + half * k2a, x2 = w2 + half * k2b;
        accel(p, q1 + dt * x1, q2 + dt * x2, w1 + dt * k3a, w2 + dt * k3b, e1, e2, &k4a, &k4b);
        double y1 = w1 + dt * k3a, y2 = w2 + dt * k3b;
        q1 += dt / 6.0 * (w1 + 2 * v1 + 2 * x1 + y1);
        q2 += dt / 6.0 * (w2 + 2 * v2 + 2 * x2 + y2);
        w1 += dt / 6.0 * (k1a + 2 * k2a + 2 * k3a + k4a);
        w2 += dt / 6.0 * (k1b + 2 * k2b + 2 * k3b + k4b);
    }
    p->q1 = q1; p->q2 = q2; p->w1 = w1; p->w2 = w2;
    if (!(isfinite(q1) && isfinite(q2) && isfinite(w1) && isfinite(w2))) {
        snprintf(err, n, "t = %.6f s: the arm state diverged (non-finite)", t + h);
        return -1;
    }
    return 0;
}
