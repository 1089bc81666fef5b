/* The human-operator model of runtime/human.py, once in C: the ArmOperator FMU (fmus/ArmOperator/
 * native/model.c) and armcosim's C stepper (cosim/native_loop.c, an operator injected without
 * tremor) both push this torque, with the same operations in the same order as the Python model.
 *
 * The operator sees the joint angle delay_steps samples late (a ring of n = delay_steps + 2
 * samples) and pushes toward its target with a stiffness, a damping on the seen rate, a feedforward
 * of the target's acceleration, and a torque limit. */
#ifndef ARMCOSIM_OPERATOR_H
#define ARMCOSIM_OPERATOR_H

#include <math.h>

#define OPERATOR_PI 3.14159265358979323846

typedef struct {
    double stiffness, damping, feedforward_inertia, torque_limit;
    int lift; /* 0: a ramped sine target, 1: a cosine-blended lift */
    double amplitude, frequency, ramp, lift_from, lift_to, lift_start, lift_duration;
} OperatorLaw;

/* the target's position, rate and acceleration at t */
static inline void operator_target(const OperatorLaw *o, double t, double *pos, double *vel, double *acc) {
    if (!o->lift) {
        double a = o->amplitude, w = 2 * OPERATOR_PI * o->frequency;
        double s = o->ramp > 0 ? fmin(t / o->ramp, 1.0) : 1.0;
        *pos = a * s * sin(w * t);
        *vel = a * s * w * cos(w * t);
        *acc = -a * s * w * w * sin(w * t);
        return;
    }
    double t0 = o->lift_start, T = o->lift_duration, a = o->lift_from, b = o->lift_to;
    double x = fmin(fmax((t - t0) / T, 0.0), 1.0);
    *pos = a + (b - a) * 0.5 * (1 - cos(OPERATOR_PI * x));
    *vel = 0 < x && x < 1 ? (b - a) * 0.5 * OPERATOR_PI / T * sin(OPERATOR_PI * x) : 0.0;
    *acc = 0 < x && x < 1 ? (b - a) * 0.5 * pow(OPERATOR_PI / T, 2.0) * cos(OPERATOR_PI * x) : 0.0;
}

/* the torque at t after seeing theta: theta goes into the ring history[n] (*count samples so far,
 * incremented), the operator reacts to what it saw delay_steps samples ago, sampled every h s */
static inline double operator_torque(const OperatorLaw *o, double *history, long n, long delay_steps, long *count,
                                     double h, double t, double theta) {
    history[*count % n] = theta;
    *count += 1;
    long lag = delay_steps < *count - 1 ? delay_steps : *count - 1;
    double seen = history[(*count - 1 - lag) % n];
    double before = *count - 1 - lag > 0 ? history[(*count - 2 - lag) % n] : seen;
    double seen_rate = (seen - before) / h;
    double ref, ref_rate, ref_acc;
    operator_target(o, t, &ref, &ref_rate, &ref_acc);
    double tau = o->stiffness * (ref - seen) + o->damping * (ref_rate - seen_rate) + o->feedforward_inertia * ref_acc;
    if (o->torque_limit > 0) tau = fmin(fmax(tau, -o->torque_limit), o->torque_limit);
    return tau;
}

#endif
