/* The five control laws of the controller FMU in C, the twins of runtime/laws/: the same
 * discretisation (exact ZOH, observers placed by Ackermann at the mapped continuous poles) and the
 * same operations per sample, so that both kinds of the FMU give the same trajectories. Every
 * structure is flat (no pointers), so that an FMU state is a plain copy. */
#ifndef ARMCOSIM_LAWS_H
#define ARMCOSIM_LAWS_H

#include <stddef.h>

#define NF_MAX 12
#define NZ_MAX (4 + NF_MAX) /* the complementary law's state: observer, admittance model, regulator */

typedef enum { LAW_COMPLEMENTARY, LAW_PD, LAW_NAC, LAW_TDA, LAW_ESO, LAW_COUNT } LawKind;

extern const char *const LAW_NAMES[LAW_COUNT];

/* every parameter of every law, as the FMU holds them (ComplementaryParams and friends) */
typedef struct {
    double m, b, k, md, bd, kd, K3, Gv, gv, observer_pole, torque_limit;
    double K1[2], L[2], K2[2];
    int nf;
    double Af[NF_MAX][NF_MAX], Bf[NF_MAX], Cf[NF_MAX];
} LawParams;

/* the outputs of every law after a sample, in the order of SampledLaw.outputs */
enum { OUT_U, OUT_U1, OUT_U2, OUT_U3, OUT_THETA_D, OUT_F, OUT_COUNT };

/* a proper SISO transfer function of order <= 2, realised in observable canonical form, ZOH'd */
typedef struct {
    int n;
    double Phi[4], Gam[2], C[2], D, x[2];
} Path;

typedef struct {
    LawKind kind;
    double h, limit, values[OUT_COUNT];
    int started;
    /* complementary and pd: z = [x̂, xd, xf, f, τ, u], z[:n] <- M z; rows u1, u2, K2 xd, θ̂, θd = Cy z */
    int n;
    double M[NZ_MAX][NZ_MAX + 3], Cy[5][NZ_MAX + 3], z[NZ_MAX + 3];
    /* eso: extended state ẑ = [θ, θ̇, w1] and the admittance model xd */
    double Phie[9], Game[3], Lde[3], ze[3], Phid[4], Gamd[2], xd[2], K1[2], K2[2], K3;
    /* nac and tda */
    Path ff, fb, desired;
    double fb_derivative, int_theta, int_tau, integral, theta_prev, theta0;
} Law;

/* the problems of the parameters for this law (LawParams.problems and its subclasses), "; "-joined
 * into err; 0 when there are none */
int law_problems(LawKind kind, const LawParams *p, char *err, size_t n);

/* discretise for sample period h; 0 on success, else a message in err */
int law_init(Law *law, LawKind kind, const LawParams *p, double h, char *err, size_t n);

/* a float as Python's repr writes it (the shortest text that reads back the same), for messages */

/* one sample: the torque to hold over the next period (after the limit); the six outputs in
 * law->values */
double law_step(Law *law, double theta, double tau, int regulator_on);

#endif
