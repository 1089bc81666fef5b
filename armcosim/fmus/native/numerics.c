/* The matrix exponential of runtime/numerics.py (Higham 2005, degree-13 Padé, scaling and
 * squaring), written out for the native FMUs: the same algorithm, so both kinds discretise alike. */
#include <math.h>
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

/* X = A^-1 B by Gaussian elimination with partial pivoting (n x n, B n x n) */
static int solve(int n, const double *A_in, const double *B_in, double *X) {
    double A[NUM_MAX * NUM_MAX], B[NUM_MAX * NUM_MAX];
    memcpy(A, A_in, sizeof(double) * n * n);
    memcpy(B, B_in, sizeof(double) * n * n);
    for (int c = 0; c < n; c++) {
        int p = c;
        for (int r = c + 1; r < n; r++)
            if (fabs(A[r * n + c]) > fabs(A[p * n + c])) p = r;
        if (A[p * n + c] == 0.0) return -1;
        if (p != c)
            for (int j = 0; j < n; j++) {
                double t = A[c * n + j]; A[c * n + j] = A[p * n + j]; A[p * n + j] = t;
                t = B[c * n + j]; B[c * n + j] = B[p * n + j]; B[p * n + j] = t;
            }
        for (int r = c + 1; r < n; r++) {
            double f = A[r * n + c] / A[c * n + c];
            for (int j = c; j < n; j++) A[r * n + j] -= f * A[c * n + j];
            for (int j = 0; j < n; j++) B[r * n + j] -= f * B[c * n + j];
        }
    }
    for (int j = 0; j < n; j++)
        for (int r = n - 1; r >= 0; r--) {
            double s = B[r * n + j];
            for (int k = r + 1; k < n; k++) s -= A[r * n + k] * X[k * n + j];
            X[r * n + j] = s / A[r * n + r];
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
    if (solve(n, P, Q, E) != 0) return -1;
    for (int k = 0; k < s; k++) matmul(n, E, E, E);
    return 0;
}
