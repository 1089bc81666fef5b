/* The controller FMU's design_file in C: the JSON written by 'armcosim design', read the way
 * runtime/design_file.py reads it (the gains table, then the plant and desired models). */
#ifndef ARMCOSIM_DESIGN_JSON_H
#define ARMCOSIM_DESIGN_JSON_H

#include <stddef.h>

#include "laws.h"

/* overwrite the gains (K1, L, K2, K3, nf, Af, Bf, Cf) and the model entries the file holds
 * (m, b, k, md, bd, kd) of p; 0 on success, else a message naming what is wrong in err */
int design_file_read(const char *path, LawParams *p, char *err, size_t n);

#endif
