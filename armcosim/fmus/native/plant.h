/* What the two native plants share, the C twins of runtime/plant/arm.py and sensors.py: the
 * encoder, the motor's torque limit and the friction law. */
#ifndef ARMCOSIM_PLANT_H
#define ARMCOSIM_PLANT_H

#include <math.h>

#include "slave.h" /* first: the glibc symbol versions of exp and pow */

#define G 9.8              /* the paper uses g = 9.8 m/s^2 */
#define MAX_RK4_STEP 1e-3  /* s: a longer step is cut into RK4 steps no longer than this */

static inline double quantise(double theta, double resolution) {
    if (resolution <= 0) return theta;
    return resolution * floor(theta / resolution + 0.5);
}

static inline double saturate(double u, double limit) { return limit <= 0 ? u : fmin(fmax(u, -limit), limit); }

static inline double friction_torque(double v, double coulomb, double stribeck, double v_stribeck, double v_smooth) {
    if (coulomb == 0.0 && stribeck == 0.0) return 0.0;
    double level = stribeck > 0 ? coulomb + (stribeck - coulomb) * exp(-pow(v / v_stribeck, 2.0)) : coulomb;
    return -level * tanh(v / v_smooth);
}

/* the RK4 steps of a communication step h: ``substeps``, more if each would exceed MAX_RK4_STEP */
static inline int rk4_steps(double h, int substeps) {
    int steps = (int)ceil(h / MAX_RK4_STEP - 1e-9);
    return steps < substeps ? substeps : steps;
}

#endif
