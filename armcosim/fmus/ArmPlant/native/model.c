/* The ArmPlant FMU in C: one joint with its load, eq. (1), integrated by RK4 sub-steps, or the
 * linear model (4) advanced exactly (first-order hold of the human torque), with the encoder and
 * torque-sensor models. Line for line the twin of runtime/plant/arm.py and fmus/ArmPlant/slave.py:
 * the same operations in the same order, so both kinds give the same trajectories. */
#include <math.h>
#include <stdio.h>

#include "model_vars.h"
#include "plant.h"
#include "problems.h"
#include "numerics.h"
#include "slave.h"


struct Model {
    double m, b, k, load_mass, load_arm, load_inertia, coulomb, stribeck, v_stribeck, v_smooth, torque_limit;
    double theta0, omega0, encoder_resolution, tau_offset;
    int linear, substeps;
    double u, tau, tau_rate, d, noise_torque;  /* inputs */
    double theta, omega, applied;               /* state */
    int started;
    double foh_h, Phi[4], Gam0[2], Gam1[2];
};

size_t model_size(void) { return sizeof(Model); }
PLAIN_MODEL_HOOKS

void model_defaults(Model *m) {
    *m = (Model){.foh_h = -1.0}; /* no first-order-hold step cached yet */
}

int model_get_real(const Model *m, ValueRef vr, double *v) {
    double theta = m->started ? m->theta : m->theta0;
    switch (vr) {
    case VR_m: *v = m->m; return 0;
    case VR_b: *v = m->b; return 0;
    case VR_k: *v = m->k; return 0;
    case VR_load_mass: *v = m->load_mass; return 0;
    case VR_load_arm: *v = m->load_arm; return 0;
    case VR_load_inertia: *v = m->load_inertia; return 0;
    case VR_coulomb: *v = m->coulomb; return 0;
    case VR_stribeck: *v = m->stribeck; return 0;
    case VR_v_stribeck: *v = m->v_stribeck; return 0;
    case VR_v_smooth: *v = m->v_smooth; return 0;
    case VR_torque_limit: *v = m->torque_limit; return 0;
    case VR_theta0: *v = m->theta0; return 0;
    case VR_omega0: *v = m->omega0; return 0;
    case VR_encoder_resolution: *v = m->encoder_resolution; return 0;
    case VR_tau_offset: *v = m->tau_offset; return 0;
    case VR_u: *v = m->u; return 0;
    case VR_tau: *v = m->tau; return 0;
    case VR_tau_rate: *v = m->tau_rate; return 0;
    case VR_d: *v = m->d; return 0;
    case VR_noise_torque: *v = m->noise_torque; return 0;
    case VR_theta: *v = theta; return 0;
    case VR_omega: *v = m->started ? m->omega : m->omega0; return 0;
    case VR_theta_meas: *v = quantise(theta, m->encoder_resolution); return 0;
    case VR_tau_meas: *v = m->tau + m->tau_offset; return 0;
    case VR_u_applied: *v = m->started ? m->applied : 0.0; return 0;
    default: return -1;
    }
}

int model_set_real(Model *m, ValueRef vr, double v, char *err, size_t n) {
    switch (vr) {
    case VR_m: m->m = v; return 0;
    case VR_b: m->b = v; return 0;
    case VR_k: m->k = v; return 0;
    case VR_load_mass: m->load_mass = v; return 0;
    case VR_load_arm: m->load_arm = v; return 0;
    case VR_load_inertia: m->load_inertia = v; return 0;
    case VR_coulomb: m->coulomb = v; return 0;
    case VR_stribeck: m->stribeck = v; return 0;
    case VR_v_stribeck: m->v_stribeck = v; return 0;
    case VR_v_smooth: m->v_smooth = v; return 0;
    case VR_torque_limit: m->torque_limit = v; return 0;
    case VR_theta0: m->theta0 = v; return 0;
    case VR_omega0: m->omega0 = v; return 0;
    case VR_encoder_resolution: m->encoder_resolution = v; return 0;
    case VR_tau_offset: m->tau_offset = v; return 0;
    case VR_u: m->u = v; return 0;
    case VR_tau: m->tau = v; return 0;
    case VR_tau_rate: m->tau_rate = v; return 0;
    case VR_d: m->d = v; return 0;
    case VR_noise_torque: m->noise_torque = v; return 0;
    default: return -1;
    }
}

int model_get_integer(const Model *m, ValueRef vr, int *v) {
    if (vr == VR_substeps) { *v = m->substeps; return 0; }
    return -1;
}

int model_set_integer(Model *m, ValueRef vr, int v, char *err, size_t n) {
    if (vr == VR_substeps) { m->substeps = v; return 0; }
    return -1;
}

int model_get_boolean(const Model *m, ValueRef vr, int *v) {
    if (vr == VR_linear) { *v = m->linear; return 0; }
    return -1;
}

int model_set_boolean(Model *m, ValueRef vr, int v, char *err, size_t n) {
    if (vr == VR_linear) { m->linear = v; return 0; }
    return -1;
}

/* the plants have no String variables (the FMI layer refuses a String reference before these) */
int model_get_string(const Model *m, ValueRef vr, const char **v) { return -1; }
int model_set_string(Model *m, ValueRef vr, const char *v, char *err, size_t n) { return -1; }

/* the checks of ArmParams.problems() beyond each parameter's range (the FMI layer checks those
 * first, from model.toml's [ranges]); -1 when any fails */
static int parameter_problems(const Model *m, char *err, size_t n) {
    Problems ps = problems_in(err, n);
    if (!isfinite(m->load_inertia)) problem(&ps, "load_inertia must be finite (< 0 selects a point mass)");
    if (!isfinite(m->theta0)) problem(&ps, "theta0 must be finite");
    if (!isfinite(m->omega0)) problem(&ps, "omega0 must be finite");
    return ps.used ? -1 : 0;
}

PARAMETER_STATE_HOOKS

int model_initialise(Model *m, double start_time, char *err, size_t n) {
    if (parameter_problems(m, err, n) != 0) return -1;
    m->theta = m->theta0;
    m->omega = m->omega0;
    m->applied = 0.0;
    m->started = 1;
    m->foh_h = -1.0;
    return 0;
}

static double accel(const Model *p, double theta, double omega, double torque) {
    if (p->linear) return (torque - p->b * omega - p->k * theta) / p->m;
    double tf = friction_torque(omega, p->coulomb, p->stribeck, p->v_stribeck, p->v_smooth);
    double gravity = (p->k + p->load_mass * G * p->load_arm) * sin(theta);
    double m2 = p->load_inertia < 0 ? p->load_mass * pow(p->load_arm, 2.0) : p->load_inertia;
    return (torque + tf - p->b * omega - gravity) / (p->m + m2);
}

static int linear_foh(Model *p, double h) {
    if (p->foh_h == h) return 0;
    double M[16] = {0}, E[16];
    M[0 * 4 + 1] = 1.0;
    M[1 * 4 + 0] = -p->k / p->m;
    M[1 * 4 + 1] = -p->b / p->m;
    M[1 * 4 + 2] = 1.0 / p->m;
    M[2 * 4 + 3] = 1.0;
    for (int i = 0; i < 16; i++) M[i] *= h;
    if (num_expm(4, M, E) != 0) return -1;
    p->Phi[0] = E[0]; p->Phi[1] = E[1]; p->Phi[2] = E[4]; p->Phi[3] = E[5];
    p->Gam0[0] = E[2]; p->Gam0[1] = E[6];
    p->Gam1[0] = E[3]; p->Gam1[1] = E[7];
    p->foh_h = h;
    return 0;
}

int model_step(Model *p, double t, double h, char *err, size_t n) {
    double d = p->d + p->noise_torque;
    if (!isfinite(p->u + p->tau + p->tau_rate + p->d + p->noise_torque)) {
        snprintf(err, n, "t = %.6f s: non-finite input%s%s%s%s%s; state kept", t, isfinite(p->u) ? "" : " u",
                 isfinite(p->tau) ? "" : " tau", isfinite(p->tau_rate) ? "" : " tau_rate", isfinite(p->d) ? "" : " d",
                 isfinite(p->noise_torque) ? "" : " noise_torque");
        return -1;
    }
    double u = saturate(p->u, p->torque_limit);
    p->applied = u;
    double torque = u + p->tau + d;
    if (p->linear) {
        if (linear_foh(p, h) != 0) { snprintf(err, n, "t = %.6f s: the step's matrix exponential failed", t); return -1; }
        double th = p->theta, om = p->omega;
        p->theta = p->Phi[0] * th + p->Phi[1] * om + p->Gam0[0] * torque + p->Gam1[0] * p->tau_rate;
        p->omega = p->Phi[2] * th + p->Phi[3] * om + p->Gam0[1] * torque + p->Gam1[1] * p->tau_rate;
    } else {
        int steps = rk4_steps(h, p->substeps);
        double dt = h / steps, th = p->theta, om = p->omega, rate = p->tau_rate;
        for (int i = 0; i < steps; i++) {
            double t0 = torque + rate * i * dt;
            double tm = t0 + rate * 0.5 * dt;
            double t1 = t0 + rate * dt;
            double k1t = om, k1o = accel(p, th, om, t0);
            double k2t = om + 0.5 * dt * k1o, k2o = accel(p, th + 0.5 * dt * k1t, om + 0.5 * dt * k1o, tm);
            double k3t = om + 0.5 * dt * k2o, k3o = accel(p, th + 0.5 * dt * k2t, om + 0.5 * dt * k2o, tm);
            double k4t = om + dt * k3o, k4o = accel(p, th + dt * k3t, om + dt * k3o, t1);
            th += dt / 6.0 * (k1t + 2 * k2t + 2 * k3t + k4t);
            om += dt / 6.0 * (k1o + 2 * k2o + 2 * k3o + k4o);
        }
        p->theta = th;
        p->omega = om;
    }
    if (!(isfinite(p->theta) && isfinite(p->omega))) {
        snprintf(err, n, "t = %.6f s: the arm state diverged (non-finite)", t + h);
        return -1;
    }
    return 0;
}
