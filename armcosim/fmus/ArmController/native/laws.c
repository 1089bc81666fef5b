/* The control laws in C (see laws.h): line for line runtime/laws/complementary.py, eso.py and
 * transfer.py, with the checks of their parameter classes and the same messages. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "laws.h"
#include "numerics.h"
#include "problems.h"
#include "slave.h" /* first: the glibc symbol versions of exp and pow */

const char *const LAW_NAMES[LAW_COUNT] = {"complementary", "pd", "nac", "tda", "eso"};

/* "name = value: rule", the value as Python's repr writes it */
static void value_problem(Problems *ps, const char *name, double v, const char *rule) {
    char buf[32];
    problem(ps, "%s = %s: %s", name, repr_real(v, buf), rule);
}

static void positive(Problems *ps, const char *name, double v) {
    if (!(isfinite(v) && v > 0)) value_problem(ps, name, v, "must be finite and > 0");
}

/* the effective regulator: nf = 0 runs as Af = [-1], Bf = [0], Cf = [0], as the pythonfmu FMU does */
static int regulator(const LawParams *p, LawKind kind, double *Af, double *Bf, double *Cf) {
    int nf = p->nf ? p->nf : 1;
    for (int i = 0; i < nf; i++) {
        Bf[i] = p->nf ? p->Bf[i] : 0.0;
        Cf[i] = p->nf && kind != LAW_PD ? p->Cf[i] : 0.0;
        for (int j = 0; j < nf; j++) Af[i * nf + j] = p->nf ? p->Af[i][j] : -1.0;
    }
    return nf;
}

int law_problems(LawKind kind, const LawParams *p, char *err, size_t n) {
    Problems ps = problems_in(err, n);
    positive(&ps, "m", p->m);
    positive(&ps, "b", p->b);
    positive(&ps, "k", p->k);
    positive(&ps, "md", p->md);
    positive(&ps, "bd", p->bd);
    positive(&ps, "kd", p->kd);
    if (!(isfinite(p->torque_limit) && p->torque_limit >= 0))
        value_problem(&ps, "torque_limit", p->torque_limit, "must be finite and >= 0");
    if (kind == LAW_COMPLEMENTARY || kind == LAW_PD) {
        const char *names[] = {"K1", "L", "K2"};
        const double *vectors[] = {p->K1, p->L, p->K2};
        for (int i = 0; i < 3; i++) {
            if (kind == LAW_PD && i == 2) continue; /* pd: K2 = -K1, K3 = 0 (Remark 4) */
            if (!(isfinite(vectors[i][0]) && isfinite(vectors[i][1])))
                problem(&ps, "%s must hold 2 finite numbers", names[i]);
        }
        if (kind == LAW_COMPLEMENTARY && !isfinite(p->K3)) value_problem(&ps, "K3", p->K3, "must be finite");
        double Af[NF_MAX * NF_MAX], Bf[NF_MAX], Cf[NF_MAX];
        int nf = regulator(p, kind, Af, Bf, Cf), finite = 1;
        for (int i = 0; i < nf * nf; i++) finite = finite && isfinite(Af[i]);
        int hurwitz = finite ? num_is_hurwitz(nf, Af) : 0;
        if (hurwitz < 0)
            problem(&ps, "out of memory checking Af");
        else if (!hurwitz)
            problem(&ps, "Af must be finite and Hurwitz (all eigenvalues in the open left half-plane)");
    } else if (kind == LAW_NAC) {
        positive(&ps, "Gv", p->Gv);
    } else if (kind == LAW_TDA) {
        positive(&ps, "gv", p->gv);
    } else if (kind == LAW_ESO) {
        if (!(isfinite(p->observer_pole) && p->observer_pole < 0))
            value_problem(&ps, "observer_pole", p->observer_pole, "must be finite and < 0 (rad/s)");
    }
    return ps.used ? -1 : 0;
}

/* the monic polynomial with these roots, highest power first, by the convolutions of np.poly */
static void poly_of_real_roots(int n, const double *roots, double *c) {
    c[0] = 1.0;
    for (int k = 0; k < n; k++) {
        c[k + 1] = 0.0;
        for (int i = k + 1; i >= 1; i--) c[i] = c[i] + c[i - 1] * -roots[k];
    }
}

/* the observer's poles exp(eig(A - L C) h) for the 2 x 2 [[a, b], [c, d]], as a monic polynomial */
static void mapped_poles_2x2(double a, double b, double c, double d, double h, double coeffs[3]) {
    double half = 0.5 * (a + d), disc = 0.25 * (a - d) * (a - d) + b * c;
    if (disc >= 0) {
        double roots[2] = {exp((half + sqrt(disc)) * h), exp((half - sqrt(disc)) * h)};
        poly_of_real_roots(2, roots, coeffs);
    } else {
        double r = exp(half * h), w = sqrt(-disc) * h, x = r * cos(w), y = r * sin(w);
        coeffs[0] = 1.0;
        coeffs[1] = -x - x;
        coeffs[2] = x * x + y * y;
    }
}

static int fail_numeric(char *err, size_t n, const char *what) {
    snprintf(err, n, "the discretisation of %s failed (a singular matrix)", what);
    return -1;
}

static int desired_model(const LawParams *p, double h, double *Phid, double *Gamd) {
    double Ad[4] = {0.0, 1.0, -p->kd / p->md, -p->bd / p->md}, Bd[2] = {0.0, 1.0 / p->md};
    return num_zoh(2, 1, Ad, Bd, h, Phid, Gamd);
}

static int init_complementary(Law *law, const LawParams *p, double h, char *err, size_t n) {
    double A[4] = {0.0, 1.0, -p->k / p->m, -p->b / p->m}, B[2] = {0.0, 1.0 / p->m};
    double Phi[4], Gam[2], Ld[2], coeffs[3], Phid[4], Gamd[2];
    double Af[NF_MAX * NF_MAX], Bf[NF_MAX], Cf[NF_MAX], Phif[NF_MAX * NF_MAX], Gamf[NF_MAX];
    int pd = law->kind == LAW_PD;
    if (num_zoh(2, 1, A, B, h, Phi, Gam) != 0) return fail_numeric(err, n, "the plant model");
    /* A - L C with C = [1 0] */
    mapped_poles_2x2(A[0] - p->L[0] * 1.0, A[1] - p->L[0] * 0.0, A[2] - p->L[1] * 1.0, A[3] - p->L[1] * 0.0, h,
                     coeffs);
    if (num_acker(2, Phi, coeffs, Ld) != 0) return fail_numeric(err, n, "the observer");
    if (desired_model(p, h, Phid, Gamd) != 0) return fail_numeric(err, n, "the admittance model");
    int nf = regulator(p, law->kind, Af, Bf, Cf);
    if (num_zoh(nf, 1, Af, Bf, h, Phif, Gamf) != 0) return fail_numeric(err, n, "the regulator");
    int N = 4 + nf;
    law->n = N;
    memset(law->M, 0, sizeof law->M);
    memset(law->Cy, 0, sizeof law->Cy);
    for (int i = 0; i < 2; i++)
        for (int j = 0; j < 2; j++) {
            law->M[i][j] = Phi[i * 2 + j];
            law->M[2 + i][2 + j] = Phid[i * 2 + j];
        }
    for (int i = 0; i < nf; i++)
        for (int j = 0; j < nf; j++) law->M[4 + i][4 + j] = Phif[i * nf + j];
    for (int i = 0; i < 2; i++) {
        law->M[i][N] = Ld[i];
        law->M[i][N + 1] = Gam[i];
        law->M[i][N + 2] = Gam[i];
        law->M[2 + i][N + 1] = Gamd[i];
    }
    for (int i = 0; i < nf; i++) law->M[4 + i][N] = Gamf[i];
    double K2[2] = {pd ? -p->K1[0] : p->K2[0], pd ? -p->K1[1] : p->K2[1]};
    for (int j = 0; j < 2; j++) {
        law->Cy[0][j] = p->K1[j];
        law->Cy[2][2 + j] = K2[j];
    }
    for (int j = 0; j < nf; j++) law->Cy[1][4 + j] = Cf[j];
    law->Cy[3][0] = law->Cy[4][2] = 1.0;
    law->K3 = pd ? 0.0 : p->K3;
    return 0;
}

static int init_eso(Law *law, const LawParams *p, double h, char *err, size_t n) {
    double Ae[9] = {0.0, 1.0, 0.0, -p->k / p->m, -p->b / p->m, 1.0 / p->m, 0.0, 0.0, 0.0};
    double Be[3] = {0.0, 1.0 / p->m, 0.0}, coeffs[4], pole = exp(p->observer_pole * h);
    double roots[3] = {pole, pole, pole};
    if (num_zoh(3, 1, Ae, Be, h, law->Phie, law->Game) != 0) return fail_numeric(err, n, "the extended model");
    poly_of_real_roots(3, roots, coeffs);
    if (num_acker(3, law->Phie, coeffs, law->Lde) != 0) return fail_numeric(err, n, "the observer");
    if (desired_model(p, h, law->Phid, law->Gamd) != 0) return fail_numeric(err, n, "the admittance model");
    memcpy(law->K1, p->K1, sizeof law->K1);
    memcpy(law->K2, p->K2, sizeof law->K2);
    law->K3 = p->K3;
    return 0;
}

/* companion_row + ZOH of num/den (highest power first, deg num <= deg den = nd - 1 <= 2) */
static int path_init(Path *path, const double *num, int nn, const double *den, int nd, double h) {
    double lead = den[0], d[3], q[3] = {0};
    int n = nd - 1;
    for (int i = 0; i < nd; i++) d[i] = den[i] / lead;
    for (int i = 0; i < nn; i++) q[n + 1 - nn + i] = num[i] / lead;
    memset(path, 0, sizeof *path);
    path->n = n;
    path->D = q[0];
    if (n == 0) return 0;
    double A[4] = {0}, B[2];
    for (int i = 0; i < n; i++) {
        A[i * n + 0] = -d[1 + i];
        if (i + 1 < n) A[i * n + i + 1] = 1.0;
        B[i] = q[1 + i] - q[0] * d[1 + i];
    }
    path->C[0] = 1.0;
    return num_zoh(n, 1, A, B, h, path->Phi, path->Gam);
}

static double path_output(const Path *path, double v) {
    double s = 0.0;
    for (int i = 0; i < path->n; i++) s += path->C[i] * path->x[i];
    return s + path->D * v;
}

static void path_advance(Path *path, double v) {
    double x[2];
    for (int i = 0; i < path->n; i++) {
        double s = 0.0;
        for (int j = 0; j < path->n; j++) s += path->Phi[i * path->n + j] * path->x[j];
        x[i] = s + path->Gam[i] * v;
    }
    for (int i = 0; i < path->n; i++) path->x[i] = x[i];
}

static int init_transfer(Law *law, const LawParams *p, double h, char *err, size_t n) {
    double ff_num[3], ff_den[3] = {p->md, p->bd, p->kd}, fb_num[1], fb_den[1] = {1.0}, one[1] = {1.0};
    if (law->kind == LAW_NAC) {
        ff_num[0] = p->m - p->md;
        ff_num[1] = p->b - p->bd + p->Gv;
        ff_num[2] = p->k - p->kd;
        fb_num[0] = 0.0;
        law->fb_derivative = -p->Gv;
        law->int_theta = law->int_tau = 0.0;
    } else { /* tda: TdaParams.spec */
        double scale = p->gv / p->kd;
        double rest[3] = {scale * 0.0, scale * (p->kd * p->m - p->k * p->md), scale * (p->kd * p->b - p->k * p->bd)};
        ff_num[0] = (p->m - p->md) + rest[0];
        ff_num[1] = (p->b - p->bd) + rest[1];
        ff_num[2] = (p->k - p->kd) + rest[2];
        fb_num[0] = -p->gv * p->b;
        law->fb_derivative = -p->gv * p->m;
        law->int_theta = -p->gv * p->k;
        law->int_tau = p->gv * p->k / p->kd;
    }
    if (path_init(&law->ff, ff_num, 3, ff_den, 3, h) != 0 || path_init(&law->fb, fb_num, 1, fb_den, 1, h) != 0 ||
        path_init(&law->desired, one, 1, ff_den, 3, h) != 0)
        return fail_numeric(err, n, "the transfer functions");
    return 0;
}

int law_init(Law *law, LawKind kind, const LawParams *p, double h, char *err, size_t n) {
    memset(law, 0, sizeof *law);
    law->kind = kind;
    law->h = h;
    law->limit = p->torque_limit;
    if (law_problems(kind, p, err, n) != 0) return -1;
    switch (kind) {
    case LAW_COMPLEMENTARY:
    case LAW_PD: return init_complementary(law, p, h, err, n);
    case LAW_ESO: return init_eso(law, p, h, err, n);
    default: return init_transfer(law, p, h, err, n);
    }
}

static double limited(const Law *law, double u) { return law->limit > 0 ? fmin(fmax(u, -law->limit), law->limit) : u; }

static double step_complementary(Law *law, double theta, double tau, int regulator_on) {
    double *z = law->z, y[5], next[NZ_MAX];
    int N = law->n;
    if (!law->started) { /* start observer and admittance model where the arm is, at rest */
        z[0] = z[2] = theta;
        law->started = 1;
    }
    for (int r = 0; r < 5; r++) {
        double s = 0.0;
        for (int j = 0; j < N + 3; j++) s += law->Cy[r][j] * z[j];
        y[r] = s;
    }
    double u1 = y[0], u2 = regulator_on ? y[1] : 0.0, u3 = y[2] + law->K3 * tau, f = theta - y[3];
    double u = limited(law, u1 + u2 + u3);
    z[N] = f;
    z[N + 1] = tau;
    z[N + 2] = u;
    for (int r = 0; r < N; r++) {
        double s = 0.0;
        for (int j = 0; j < N + 3; j++) s += law->M[r][j] * z[j];
        next[r] = s;
    }
    memcpy(z, next, sizeof(double) * N);
    double *v = law->values;
    v[OUT_U] = u; v[OUT_U1] = u1; v[OUT_U2] = u2; v[OUT_U3] = u3; v[OUT_THETA_D] = y[4]; v[OUT_F] = f;
    return u;
}

static double step_eso(Law *law, double theta, double tau, int regulator_on) {
    double *z = law->ze, *xd = law->xd, next[3], nd[2];
    if (!law->started) {
        z[0] = xd[0] = theta;
        law->started = 1;
    }
    double f = theta - z[0];
    double u1 = law->K1[0] * z[0] + law->K1[1] * z[1];
    double u2 = regulator_on ? -z[2] : 0.0;
    double u3 = (law->K2[0] * xd[0] + law->K2[1] * xd[1]) + law->K3 * tau;
    double u = limited(law, u1 + u2 + u3), theta_d = xd[0];
    for (int i = 0; i < 3; i++)
        next[i] = (law->Phie[i * 3] * z[0] + law->Phie[i * 3 + 1] * z[1] + law->Phie[i * 3 + 2] * z[2]) +
                  law->Game[i] * (u + tau) + law->Lde[i] * f;
    for (int i = 0; i < 2; i++) nd[i] = (law->Phid[i * 2] * xd[0] + law->Phid[i * 2 + 1] * xd[1]) + law->Gamd[i] * tau;
    memcpy(z, next, sizeof next);
    memcpy(xd, nd, sizeof nd);
    double *v = law->values;
    v[OUT_U] = u; v[OUT_U1] = u1; v[OUT_U2] = u2; v[OUT_U3] = u3; v[OUT_THETA_D] = theta_d; v[OUT_F] = f;
    return u;
}

static double step_transfer(Law *law, double theta, double tau) {
    double h = law->h;
    if (!law->started) law->theta0 = theta; /* θd is reported about the starting angle */
    double prev = law->started ? law->theta_prev : theta;
    double u1 = path_output(&law->fb, theta) + law->fb_derivative * (theta - prev) / h;
    double u2 = law->integral, u3 = path_output(&law->ff, tau);
    double u = limited(law, u1 + u2 + u3);
    double theta_d = path_output(&law->desired, tau) + law->theta0;
    path_advance(&law->fb, theta);
    path_advance(&law->ff, tau);
    path_advance(&law->desired, tau);
    law->integral += h * (law->int_theta * theta + law->int_tau * tau);
    law->theta_prev = theta;
    law->started = 1;
    double *v = law->values;
    v[OUT_U] = u; v[OUT_U1] = u1; v[OUT_U2] = u2; v[OUT_U3] = u3; v[OUT_THETA_D] = theta_d; v[OUT_F] = 0.0;
    return u;
}

double law_step(Law *law, double theta, double tau, int regulator_on) {
    switch (law->kind) {
    case LAW_COMPLEMENTARY:
    case LAW_PD: return step_complementary(law, theta, tau, regulator_on);
    case LAW_ESO: return step_eso(law, theta, tau, regulator_on);
    default: return step_transfer(law, theta, tau);
    }
}
