/* The matrix exponential of runtime/numerics.py (Higham 2005, degree-13 Padé, scaling and
 * squaring), written out for the native FMUs: the same algorithm, so both kinds discretise alike. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "numerics.h"
#include "slave.h" /* the glibc symbol versions */

static void matmul(int n, const double *A, const double *B, double *C) {
    double T[NUM_MAX * NUM_MAX];
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            double s = 0.0;
            for (int k = 0; k < n; k++) s += A[i * n + k] * B[k * n + j];
            T[i * n + j] = s;
        }
    memcpy(C, T, sizeof(double) * n * n);
}

/* X = A^-1 B by Gaussian elimination with partial pivoting (A n x n, B n x m) */
int num_solve(int n, int m, const double *A_in, const double *B_in, double *X) {
    double A[NUM_MAX * NUM_MAX], B[NUM_MAX * NUM_MAX];
    memcpy(A, A_in, sizeof(double) * n * n);
    memcpy(B, B_in, sizeof(double) * n * m);
    for (int c = 0; c < n; c++) {
        int p = c;
        for (int r = c + 1; r < n; r++)
            if (fabs(A[r * n + c]) > fabs(A[p * n + c])) p = r;
        if (A[p * n + c] == 0.0) return -1;
        if (p != c) {
            for (int j = 0; j < n; j++) { double t = A[c * n + j]; A[c * n + j] = A[p * n + j]; A[p * n + j] = t; }
            for (int j = 0; j < m; j++) { double t = B[c * m + j]; B[c * m + j] = B[p * m + j]; B[p * m + j] = t; }
        }
        for (int r = c + 1; r < n; r++) {
            double f = A[r * n + c] / A[c * n + c];
            for (int j = c; j < n; j++) A[r * n + j] -= f * A[c * n + j];
            for (int j = 0; j < m; j++) B[r * m + j] -= f * B[c * m + j];
        }
    }
    for (int j = 0; j < m; j++)
        for (int r = n - 1; r >= 0; r--) {
            double s = B[r * m + j];
            for (int k = r + 1; k < n; k++) s -= A[r * n + k] * X[k * m + j];
            X[r * m + j] = s / A[r * n + r];
        }
    return 0;
}

int num_expm(int n, const double *M, double *E) {
    static const double b[14] = {64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                                 1187353796428800.0, 129060195264000.0, 10559470521600.0, 670442572800.0,
                                 33522128640.0, 1323241920.0, 40840800.0, 960960.0, 16380.0, 182.0, 1.0};
    double A[NUM_MAX * NUM_MAX] = {0}, A2[NUM_MAX * NUM_MAX], A4[NUM_MAX * NUM_MAX], A6[NUM_MAX * NUM_MAX];
    double T[NUM_MAX * NUM_MAX], U[NUM_MAX * NUM_MAX], V[NUM_MAX * NUM_MAX], P[NUM_MAX * NUM_MAX], Q[NUM_MAX * NUM_MAX];
    double norm = 0.0;
    for (int j = 0; j < n; j++) {  /* the 1-norm: the largest column sum */
        double s = 0.0;
        for (int i = 0; i < n; i++) s += fabs(M[i * n + j]);
        if (s > norm) norm = s;
    }
    int s = norm > 0 ? (int)ceil(log2(norm / 5.371920351148152)) : 0;
    if (s < 0) s = 0;
    double scale = pow(2.0, s);
    for (int i = 0; i < n * n; i++) A[i] = M[i] / scale;
    matmul(n, A, A, A2);
    matmul(n, A2, A2, A4);
    matmul(n, A4, A2, A6);
    for (int i = 0; i < n * n; i++) T[i] = b[13] * A6[i] + b[11] * A4[i] + b[9] * A2[i];
    matmul(n, A6, T, U);
    for (int i = 0; i < n * n; i++) U[i] = U[i] + b[7] * A6[i] + b[5] * A4[i] + b[3] * A2[i] + (i % (n + 1) == 0 ? b[1] : 0.0);
    matmul(n, A, U, U);
    for (int i = 0; i < n * n; i++) T[i] = b[12] * A6[i] + b[10] * A4[i] + b[8] * A2[i];
    matmul(n, A6, T, V);
    for (int i = 0; i < n * n; i++) V[i] = V[i] + b[6] * A6[i] + b[4] * A4[i] + b[2] * A2[i] + (i % (n + 1) == 0 ? b[0] : 0.0);
    for (int i = 0; i < n * n; i++) { P[i] = V[i] - U[i]; Q[i] = V[i] + U[i]; }
    if (num_solve(n, n, P, Q, E) != 0) return -1;
    for (int k = 0; k < s; k++) matmul(n, E, E, E);
    return 0;
}

int num_zoh(int n, int m, const double *A, const double *B, double h, double *Phi, double *Gam) {
    int N = n + m;
    double M[NUM_MAX * NUM_MAX] = {0}, E[NUM_MAX * NUM_MAX];
    if (N > NUM_MAX) return -1;
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < n; j++) M[i * N + j] = A[i * n + j] * h;
        for (int j = 0; j < m; j++) M[i * N + n + j] = B[i * m + j] * h;
    }
    if (num_expm(N, M, E) != 0) return -1;
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < n; j++) Phi[i * n + j] = E[i * N + j];
        for (int j = 0; j < m; j++) Gam[i * m + j] = E[i * N + n + j];
    }
    return 0;
}

int num_acker(int n, const double *Phi, const double *coeffs, double *L) {
    double obs[NUM_MAX * NUM_MAX], power[NUM_MAX * NUM_MAX], poly[NUM_MAX * NUM_MAX] = {0};
    double en[NUM_MAX] = {0}, w[NUM_MAX];
    /* obs rows C Phi^i (C = e1: the first row of Phi^i); poly = sum c_i Phi^(n - i) */
    memset(power, 0, sizeof(double) * n * n);
    for (int i = 0; i < n; i++) power[i * n + i] = 1.0;
    for (int i = 0; i <= n; i++) {
        if (i < n)
            for (int j = 0; j < n; j++) obs[i * n + j] = power[j];
        for (int r = 0; r < n * n; r++) poly[r] += coeffs[n - i] * power[r];
        if (i < n) matmul(n, power, Phi, power);
    }
    en[n - 1] = 1.0;
    if (num_solve(n, 1, obs, en, w) != 0) return -1;
    for (int i = 0; i < n; i++) {
        double s = 0.0;
        for (int k = 0; k < n; k++) s += poly[i * n + k] * w[k];
        L[i] = s;
    }
    return 0;
}

/* Gaussian elimination with partial pivoting in place for the larger Lyapunov system; -1 singular */
static int solve_large(int N, double *K, double *rhs) {
    for (int c = 0; c < N; c++) {
        int p = c;
        for (int r = c + 1; r < N; r++)
            if (fabs(K[(size_t)r * N + c]) > fabs(K[(size_t)p * N + c])) p = r;
        if (K[(size_t)p * N + c] == 0.0) return -1;
        if (p != c) {
            for (int j = 0; j < N; j++) {
                double t = K[(size_t)c * N + j]; K[(size_t)c * N + j] = K[(size_t)p * N + j]; K[(size_t)p * N + j] = t;
            }
            double t = rhs[c]; rhs[c] = rhs[p]; rhs[p] = t;
        }
        for (int r = c + 1; r < N; r++) {
            double f = K[(size_t)r * N + c] / K[(size_t)c * N + c];
            if (f == 0.0) continue;
            for (int j = c; j < N; j++) K[(size_t)r * N + j] -= f * K[(size_t)c * N + j];
            rhs[r] -= f * rhs[c];
        }
    }
    for (int r = N - 1; r >= 0; r--) {
        double s = rhs[r];
        for (int k = r + 1; k < N; k++) s -= K[(size_t)r * N + k] * rhs[k];
        rhs[r] = s / K[(size_t)r * N + r];
    }
    return 0;
}

int num_is_hurwitz(int n, const double *A) {
    int N = n * n;
    double *K = calloc((size_t)N * N, sizeof *K), *P = calloc((size_t)N, sizeof *P);
    int verdict = 1;
    if (!K || !P) { free(K); free(P); return -1; }
    /* (A'P + PA)[i][j] = sum_k A[k][i] P[k][j] + sum_l P[i][l] A[l][j] = -delta_ij */
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            size_t row = (size_t)(i * n + j) * N;
            for (int k = 0; k < n; k++) K[row + k * n + j] += A[k * n + i];
            for (int l = 0; l < n; l++) K[row + i * n + l] += A[l * n + j];
            P[i * n + j] = i == j ? -1.0 : 0.0;
        }
    if (solve_large(N, K, P) != 0) verdict = 0; /* some eigenvalues sum to zero: not Hurwitz */
    /* Cholesky of the symmetric part: positive definite exactly when every pivot is > 0 */
    for (int j = 0; verdict && j < n; j++) {
        for (int i = 0; i < n; i++)
            if (!isfinite(P[i * n + j])) verdict = 0;
    }
    for (int i = 0; verdict && i < n; i++)
        for (int j = 0; j < i; j++) P[i * n + j] = P[j * n + i] = 0.5 * (P[i * n + j] + P[j * n + i]);
    for (int j = 0; verdict && j < n; j++) {
        double d = P[j * n + j];
        for (int k = 0; k < j; k++) d -= P[j * n + k] * P[j * n + k];
        if (!(d > 0.0)) { verdict = 0; break; }
        d = sqrt(d);
        P[j * n + j] = d;
        for (int i = j + 1; i < n; i++) {
            double s = P[i * n + j];
            for (int k = 0; k < j; k++) s -= P[i * n + k] * P[j * n + k];
            P[i * n + j] = s / d;
        }
    }
    free(K);
    free(P);
    return verdict;
}
