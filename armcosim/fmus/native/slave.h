/* What a native model supplies to the FMI layers (fmi2.c for FMI 2.0, fmi3.c for FMI 3.0, over the
 * life cycle they share in core.c): its variable table (model_vars.h, generated from the pythonfmu
 * FMU's modelDescription so every kind has the same interface) and the hooks below. Nothing here
 * names an FMI version: the model's code is the same in both. */
#ifndef ARMCOSIM_SLAVE_H
#define ARMCOSIM_SLAVE_H

#include <stddef.h>

/* glibc 2.29 gave exp, pow and log2 new symbol versions; binding to the old ones (the same code in
 * newer glibc) keeps the binary loadable on glibc 2.28 (Ubuntu 18.10+, RHEL 8). armcosim's build
 * asks for it (-DARMCOSIM_GLIBC_2_28) and links libm; another build of sources/ (e.g. fmpy's
 * build_platform_binary) gets the default versions. */
#if defined(ARMCOSIM_GLIBC_2_28) && defined(__linux__) && defined(__x86_64__) && defined(__GLIBC__)
__asm__(".symver exp,exp@GLIBC_2.2.5");
__asm__(".symver pow,pow@GLIBC_2.2.5");
__asm__(".symver log2,log2@GLIBC_2.2.5");
#endif

/* a value reference, as FMI 2.0 (unsigned int) and FMI 3.0 (uint32) both have it */
typedef unsigned int ValueRef;

typedef enum { KIND_REAL, KIND_INTEGER, KIND_BOOLEAN, KIND_STRING } VarKind;
typedef enum { CAUS_PARAMETER, CAUS_INPUT, CAUS_OUTPUT, CAUS_OTHER } VarCausality;

typedef struct {
    ValueRef vr;
    VarKind kind;
    VarCausality causality;
    const char *name;
    double start;           /* the start value of a Real, Integer or Boolean (0 when it has none) */
    const char *start_text; /* the start value of a String */
    /* its range, from its model's [ranges] (model.toml): checked by the FMI layer before
     * model_initialise, with the rule's text as the Python checks word it (NULL: none) */
    const char *rule;
    double low, high;       /* -HUGE_VAL / HUGE_VAL: that end is open-ended */
    int low_open, high_open;
} VarInfo;

typedef struct Model Model;

/* what each model implements */
size_t model_size(void);
/* the leading bytes of the model that are its state, which FMU states copy (model_size() when the
 * whole model is; a model that loads data, such as a table, keeps the pointer after them) */
size_t model_state_size(void);
/* the model's fields that are not variables (zero the rest): the FMI layer then sets every
 * parameter and input to its start value of the table, through the setters below, so the defaults
 * are the modelDescription's (the pythonfmu kind's), written once */
void model_defaults(Model *m);
/* after model_defaults: the FMU's resources folder as a local path ("" when the host gave none);
 * and before the model's memory is freed or reset: release what it loaded */
void model_attach(Model *m, const char *resources);
void model_release(Model *m);
/* a value by reference: 0 on success; else -1, with a message in err when the value is refused
 * (err left empty: the reference is not a variable of this kind) */
int model_get_real(const Model *m, ValueRef vr, double *value);
int model_set_real(Model *m, ValueRef vr, double value, char *err, size_t n);
int model_get_integer(const Model *m, ValueRef vr, int *value);
int model_set_integer(Model *m, ValueRef vr, int value, char *err, size_t n);
int model_get_boolean(const Model *m, ValueRef vr, int *value);
int model_set_boolean(Model *m, ValueRef vr, int value, char *err, size_t n);
int model_get_string(const Model *m, ValueRef vr, const char **value);
int model_set_string(Model *m, ValueRef vr, const char *value, char *err, size_t n);
/* 0 on success, else a message in err; start_time is the experiment's (0 unless set up) */
int model_initialise(Model *m, double start_time, char *err, size_t n);
int model_step(Model *m, double t, double h, char *err, size_t n);

/* an FMU state's model bytes, from another instance or from a host's buffer: 0 when every index,
 * size and string in them is in range (so stepping from them cannot read out of bounds), else -1
 * with a message; and once such a state is the instance's own (fmi2SetFMUstate, fmi3SetFMUState):
 * load again what the state needs and the instance lacks (after a reset, or in a fresh instance) */
int model_state_problem(const Model *m, char *err, size_t n);
int model_restored(Model *m, int initialised, char *err, size_t n);

/* the three hooks of a model that is its state and loads nothing */
#define PLAIN_MODEL_HOOKS                                                        \
    size_t model_state_size(void) { return sizeof(Model); }                      \
    void model_attach(Model *m, const char *resources) { (void)m; (void)resources; } \
    void model_release(Model *m) { (void)m; }

/* the two restore hooks of a model whose state holds no index, size or string: a restored state
 * that was initialised steps with its own parameters, so they pass the model's own checks, its
 * static parameter_problems (defined before this; an edited substeps of 2^31 - 1 made one doStep
 * of a plant run for 90 s) */
#define PARAMETER_STATE_HOOKS                                                                 \
    int model_state_problem(const Model *m, char *err, size_t n) {                            \
        return m->started ? parameter_problems(m, err, n) : 0;                                \
    }                                                                                         \
    int model_restored(Model *m, int initialised, char *err, size_t n) {                      \
        (void)m; (void)initialised; (void)err; (void)n;                                       \
        return 0;                                                                             \
    }

/* the variable with this value reference, or NULL */
const VarInfo *slave_variable(ValueRef vr);

extern const VarInfo MODEL_VARS[];
extern const size_t MODEL_NVARS;
extern const char MODEL_GUID[];

#endif
