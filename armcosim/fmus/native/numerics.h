/* Small dense linear algebra for the native FMUs, the C twin of runtime/numerics.py. All matrices
 * are row-major. */
#ifndef ARMCOSIM_NUMERICS_H
#define ARMCOSIM_NUMERICS_H

#define NUM_MAX 16 /* the largest matrix the FMUs need: the controller's augmented models */

/* E = expm(M) for an n x n row-major matrix, n <= NUM_MAX (scaling and squaring, Padé 13);
 * 0 on success, -1 if the Padé denominator is singular */
int num_expm(int n, const double *M, double *E);

/* exact ZOH of x' = A x + B u (A n x n, B n x m, n + m <= NUM_MAX): Phi (n x n), Gam (n x m) */
int num_zoh(int n, int m, const double *A, const double *B, double h, double *Phi, double *Gam);

/* X = A^-1 B (A n x n, B n x m, n <= NUM_MAX) by Gaussian elimination with partial pivoting;
 * -1 if A is singular */
int num_solve(int n, int m, const double *A, const double *B, double *X);

/* the gain L (n x 1) with eig(Phi - L C) the roots of the monic polynomial coeffs (n + 1 entries,
 * highest power first), C = [1 0 ... 0]: Ackermann's formula on the dual, as acker_observer */
int num_acker(int n, const double *Phi, const double *coeffs, double *L);

/* 1 if every eigenvalue of A (n x n, n <= 12) has a negative real part, 0 if not, -1 out of
 * memory: A is Hurwitz exactly when A'P + PA = -I has a positive definite solution P */
int num_is_hurwitz(int n, const double *A);

#endif
