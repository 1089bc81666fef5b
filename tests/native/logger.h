/* The FMI logger of the C test hosts: each message on stderr, with the instance and the status. */
#ifndef TEST_LOGGER_H
#define TEST_LOGGER_H

#include <stdarg.h>
#include <stdio.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    va_list ap;
    (void)env; (void)category;
    va_start(ap, message);
    fprintf(stderr, "[%s %d] ", name, (int)status);
    vfprintf(stderr, message, ap);
    fprintf(stderr, "\n");
    va_end(ap);
}

#endif
