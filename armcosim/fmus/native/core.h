/* What armcosim's FMI 2.0 and FMI 3.0 layers (fmi2.c, fmi3.c) share, in the Reference-FMUs way:
 * one model (slave.h) under a thin layer per version. The core keeps the instance's life cycle
 * (its phase, clock, first failure and model), decides whether a call is allowed in a phase,
 * checks values before the model sees them, and copies and serialises FMU states; a layer turns
 * its version's calls and types into these and logs through its own callback. */
#ifndef ARMCOSIM_CORE_H
#define ARMCOSIM_CORE_H

#include <stddef.h>

#include "slave.h"

typedef enum { PHASE_INSTANTIATED, PHASE_INITIALIZING, PHASE_STEPPING, PHASE_TERMINATED, PHASE_FAILED } Phase;

/* a set of phases, for the table of the phases each call may be made in */
#define IN(phase) (1u << (phase))
#define S_I IN(PHASE_INSTANTIATED)
#define S_INIT IN(PHASE_INITIALIZING)
#define S_STEP IN(PHASE_STEPPING)
#define S_TERM IN(PHASE_TERMINATED)
#define S_ERR IN(PHASE_FAILED)
#define S_ANY (S_I | S_INIT | S_STEP | S_TERM | S_ERR)

typedef struct Core Core;

/* how a layer hands the core's messages to its host (error: 1 for an error, 0 for information) */
typedef void (*CoreLog)(Core *core, int error, const char *text);

typedef struct {
    const char *set_state;       /* the call that restores a state ("fmi2SetFMUstate") */
    const char *type_names[4];   /* the names of KIND_REAL, ... in this version ("Real", "Float64") */
} CoreNames;

struct Core {
    char name[256];
    Phase phase;
    char failure[512];
    double t_next;
    double start_time;
    char resources[1024]; /* the resources folder as a local path ("" if none) */
    Model *model;
    CoreLog log;
    const CoreNames *names;
};

/* a variable of the FMI 3.0 interface: one scalar of the model's table (n = 1), or an array of
 * them (the FMI 2.0 interface's K1[1,1], K1[1,2], ... as one K1 with dimensions), its elements in
 * row-major order; generated into an FMI 3.0 build's model_vars.h, with the value reference of
 * the independent variable, time */
typedef struct {
    ValueRef vr;
    VarKind kind;
    VarCausality causality;
    const char *name;
    size_t n;
    const ValueRef *elements;
} Fmi3Var;

extern const Fmi3Var MODEL_VARS3[];
extern const size_t MODEL_NVARS3;
extern const int MODEL_VARS3_INDEX[]; /* by value reference: the row of MODEL_VARS3, or -1 */
extern const size_t MODEL_NINDEX3;
extern const ValueRef MODEL_TIME_VR;

/* the model made and given its defaults and resources: 0, or -1 when out of memory */
int core_open(Core *core, const char *resources);
void core_close(Core *core);
/* back to the state after instantiation (defaults, no failure, clock unset) */
void core_reset(Core *core);

/* log `text` as an error, put the instance in the error state (its first failure kept): -1 */
int core_fail(Core *core, const char *fmt, ...);
/* may `call` be made now (its phases `states`)? If not, an error naming the call, the phase and
 * the phases it may be made in, and 0 */
int core_allowed(Core *core, const char *call, unsigned states);

/* the variable `vr` of kind `kind` that `call` may set now, else NULL (an error logged) */
const VarInfo *core_settable(Core *core, const char *call, ValueRef vr, VarKind kind);
/* set one value through the model, after the checks every version makes: 0, else -1 (logged) */
int core_set_real(Core *core, const char *call, ValueRef vr, double value);
int core_set_integer(Core *core, const char *call, ValueRef vr, int value);
int core_set_boolean(Core *core, const char *call, ValueRef vr, int value);
int core_set_string(Core *core, const char *call, ValueRef vr, const char *value);

int core_start(Core *core, double start_time);  /* the experiment's start: 0, else -1 */
int core_initialise(Core *core);                /* the model's parameters checked: 0, else -1 */
int core_step(Core *core, double t, double h);  /* one communication step: 0, else -1 */

/* FMU states: an opaque copy of the instance (phase, clock, failure, model) */
void *core_state_get(Core *core, void *reuse);   /* NULL when out of memory (logged) */
int core_state_set(Core *core, const void *state, const char *call);
void core_state_free(void *state);
size_t core_state_bytes(void);
int core_state_serialise(Core *core, const void *state, unsigned char *bytes, size_t n, const char *call);
void *core_state_deserialise(Core *core, const unsigned char *bytes, size_t n, void *reuse, const char *call);

#endif
