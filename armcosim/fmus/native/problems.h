/* A list of problems as one message, "first; second; …", in a caller's buffer: how every native
 * model reports the parameters it refuses (the way the Python checks join their problem lists). */
#ifndef ARMCOSIM_PROBLEMS_H
#define ARMCOSIM_PROBLEMS_H

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    char *text;
    size_t size, used;
} Problems;

static inline Problems problems_in(char *text, size_t size) {
    text[0] = 0;
    return (Problems){text, size, 0};
}

/* append one problem (printf-style), "; "-separated; a full buffer keeps what fitted */
static inline void problem(Problems *ps, const char *fmt, ...) {
    va_list ap;
    if (ps->used >= ps->size) return;
    if (ps->used) ps->used += snprintf(ps->text + ps->used, ps->size - ps->used, "; ");
    if (ps->used >= ps->size) return;
    va_start(ap, fmt);
    ps->used += vsnprintf(ps->text + ps->used, ps->size - ps->used, fmt, ap);
    va_end(ap);
}

/* a float as Python's repr writes it: the fewest digits that read back the same, fixed notation
 * for exponents -4..15 (with ".0" when whole), else the exponent form ("1e-05", "5e-324") */
static inline const char *repr_real(double v, char buf[32]) {
    if (isnan(v) || isinf(v) || v == 0) { /* written into buf too: a caller may print either */
        snprintf(buf, 32, "%s", isnan(v) ? "nan" : isinf(v) ? (v > 0 ? "inf" : "-inf") : signbit(v) ? "-0.0" : "0.0");
        return buf;
    }
    int digits = 1;
    for (; digits < 17; digits++) {
        snprintf(buf, 32, "%.*e", digits - 1, v);
        if (strtod(buf, NULL) == v) break;
    }
    snprintf(buf, 32, "%.*e", digits - 1, v);
    int exponent = atoi(strchr(buf, 'e') + 1);
    if (exponent >= -4 && exponent < 16) {
        snprintf(buf, 32, "%.*f", digits - 1 - exponent > 0 ? digits - 1 - exponent : 0, v);
        if (!strchr(buf, '.')) strcat(buf, ".0");
    }
    return buf;
}

#endif
