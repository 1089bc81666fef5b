/* A list of problems as one message, "first; second; …", in a caller's buffer: how every native
 * model reports the parameters it refuses (the way the Python checks join their problem lists). */
#ifndef ARMCOSIM_PROBLEMS_H
#define ARMCOSIM_PROBLEMS_H

#include <stdarg.h>
#include <stdio.h>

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

#endif
