/* Small dense linear algebra for the native FMUs, the C twin of runtime/numerics.py. */
#ifndef ARMCOSIM_NUMERICS_H
#define ARMCOSIM_NUMERICS_H

#define NUM_MAX 16 /* the largest matrix the FMUs need: the controller's augmented models */

/* E = expm(M) for an n x n row-major matrix, n <= NUM_MAX (scaling and squaring, Padé 13);
 * 0 on success, -1 if the Padé denominator is singular */
int num_expm(int n, const double *M, double *E);

#endif
