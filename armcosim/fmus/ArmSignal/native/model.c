/* The ArmSignal FMU in C: one column of the signal table in its resources, plus the state term and
 * the link of fmus/ArmSignal/slave.py, operation for operation (its docstring has the equation).
 * The table is loaded once per instance and kept after the model's state, so FMU states copy the
 * state alone (model_state_size). */
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model_vars.h"
#include "problems.h"
#include "slave.h"

#define TABLE_FILE "signals.bin"
#define TABLE_MAGIC "ACSTAB1"

struct Model {
    int column, rate_column, on_column, flag_column, state_sine;
    double state_amplitude, state_start, state_stop, link_gain;
    double x, link_in;        /* inputs */
    double value, rate;       /* outputs */
    int flag;
    /* not state: what was loaded */
    char resources[1024];
    double *table;
    unsigned long long rows, cols;
    double table_step;
};

size_t model_size(void) { return sizeof(Model); }
size_t model_state_size(void) { return offsetof(Model, resources); }

void model_defaults(Model *m) {
    *m = (Model){0};
}

void model_attach(Model *m, const char *resources) { snprintf(m->resources, sizeof m->resources, "%s", resources); }

void model_release(Model *m) {
    free(m->table);
    m->table = NULL;
}

int model_get_real(const Model *m, ValueRef vr, double *v) {
    switch (vr) {
    case VR_state_amplitude: *v = m->state_amplitude; return 0;
    case VR_state_start: *v = m->state_start; return 0;
    case VR_state_stop: *v = m->state_stop; return 0;
    case VR_link_gain: *v = m->link_gain; return 0;
    case VR_x: *v = m->x; return 0;
    case VR_link_in: *v = m->link_in; return 0;
    case VR_value: *v = m->value; return 0;
    case VR_rate: *v = m->rate; return 0;
    default: return -1;
    }
}

int model_set_real(Model *m, ValueRef vr, double v, char *err, size_t n) {
    switch (vr) {
    case VR_state_amplitude: m->state_amplitude = v; return 0;
    case VR_state_start: m->state_start = v; return 0;
    case VR_state_stop: m->state_stop = v; return 0;
    case VR_link_gain: m->link_gain = v; return 0;
    case VR_x: m->x = v; return 0;
    case VR_link_in: m->link_in = v; return 0;
    default: return -1;
    }
}

static int *column_of(Model *m, ValueRef vr) {
    switch (vr) {
    case VR_column: return &m->column;
    case VR_rate_column: return &m->rate_column;
    case VR_on_column: return &m->on_column;
    case VR_flag_column: return &m->flag_column;
    default: return NULL;
    }
}

int model_get_integer(const Model *m, ValueRef vr, int *v) {
    int *c = column_of((Model *)m, vr);
    if (!c) return -1;
    *v = *c;
    return 0;
}

int model_set_integer(Model *m, ValueRef vr, int v, char *err, size_t n) {
    int *c = column_of(m, vr);
    if (!c) return -1;
    *c = v;
    return 0;
}

int model_get_boolean(const Model *m, ValueRef vr, int *v) {
    if (vr == VR_state_sine) { *v = m->state_sine; return 0; }
    if (vr == VR_flag) { *v = m->flag; return 0; }
    return -1;
}

int model_set_boolean(Model *m, ValueRef vr, int v, char *err, size_t n) {
    if (vr == VR_state_sine) { m->state_sine = v != 0; return 0; }
    return -1;
}

int model_get_string(const Model *m, ValueRef vr, const char **v) { return -1; }
int model_set_string(Model *m, ValueRef vr, const char *v, char *err, size_t n) { return -1; }

static unsigned long long read_u64(const unsigned char *b) {
    unsigned long long v = 0;
    for (int i = 7; i >= 0; i--) v = (v << 8) | b[i];
    return v;
}

static double read_f64(const unsigned char *b) {
    unsigned long long bits = read_u64(b);
    double v;
    memcpy(&v, &bits, sizeof v);
    return v;
}

/* the table of resources/signals.bin (see runtime/signal_table.py); 0, or -1 with a message */
static int load_table(Model *m, const char *names, char *err, size_t n) {
    char path[1100];
    unsigned char head[32];
    snprintf(path, sizeof path, "%s/%s", m->resources, TABLE_FILE);
    FILE *f = m->resources[0] ? fopen(path, "rb") : NULL;
    if (!f) {
        snprintf(err, n, "%s name a table column, but the FMU has no signal table (%s)", names,
                 m->resources[0] ? path : "the host gave no resources folder");
        return -1;
    }
    int ok = fread(head, 1, sizeof head, f) == sizeof head && memcmp(head, TABLE_MAGIC, 8) == 0;
    unsigned long long rows = ok ? read_u64(head + 8) : 0, cols = ok ? read_u64(head + 16) : 0;
    double step = ok ? read_f64(head + 24) : 0.0;
    ok = ok && cols > 0 && cols < 100000 && rows > 0 && rows < (1ull << 40) / cols && step > 0;
    double *table = ok ? malloc(rows * cols * sizeof *table) : NULL;
    unsigned char *raw = ok ? malloc(rows * cols * 8) : NULL;
    ok = table && raw && fread(raw, 8, rows * cols, f) == rows * cols && fgetc(f) == EOF;
    fclose(f);
    if (!ok) {
        free(table);
        free(raw);
        snprintf(err, n, "%s is not an armcosim signal table (ACSTAB1 header, then rows x columns doubles)", path);
        return -1;
    }
    for (unsigned long long i = 0; i < rows * cols; i++) table[i] = read_f64(raw + 8 * i);
    free(raw);
    free(m->table);
    m->table = table;
    m->rows = rows;
    m->cols = cols;
    m->table_step = step;
    return 0;
}

/* the outputs for [t, t + h): the table's row of t, and with inputs the state term and the link */
static int sample(Model *m, double t, int inputs, char *err, size_t n) {
    const double *row = NULL;
    if (!m->table && (m->column >= 0 || m->rate_column >= 0 || m->on_column >= 0 || m->flag_column >= 0)) {
        snprintf(err, n, "t = %.6f s: the signal table is not loaded (initialise the FMU first)", t);
        return -1;
    }
    if (m->table) {
        double k = floor(t / m->table_step + 1e-6);
        if (!(k >= 0 && k < (double)m->rows)) {
            snprintf(err, n, "t = %.6f s is beyond the signal table (%llu rows of %g s)", t, m->rows, m->table_step);
            return -1;
        }
        row = m->table + (unsigned long long)k * m->cols;
        t = k * m->table_step; /* the row's time: k h exactly, however the host adds up time */
    }
    int on = m->on_column >= 0 ? row[m->on_column] != 0.0 : 1;
    double value = 0.0;
    if (on) {
        value = m->column >= 0 ? row[m->column] : 0.0;
        if (inputs && m->state_amplitude != 0.0 && m->state_start <= t && t < m->state_stop)
            value += m->state_amplitude * (m->state_sine ? sin(m->x) : m->x);
    }
    if (inputs && m->link_gain != 0.0) value = m->link_in * m->link_gain + value;
    double rate = m->rate_column >= 0 && on ? row[m->rate_column] : 0.0;
    m->flag = m->flag_column >= 0 ? row[m->flag_column] != 0.0 : 0;
    if (!isfinite(value)) {
        snprintf(err, n, "t = %.6f s: the value is not finite (x = %.17g, link_in = %.17g)", t, m->x, m->link_in);
        return -1;
    }
    m->value = value;
    m->rate = rate;
    return 0;
}

static const char *COLUMN_NAMES[] = {"column", "rate_column", "on_column", "flag_column"};

/* the names of the columns a model uses (", "-joined into used; "" when none) */
static void used_columns(const Model *m, char *used, size_t n) {
    int cols[] = {m->column, m->rate_column, m->on_column, m->flag_column};
    used[0] = 0;
    for (int i = 0; i < 4; i++)
        if (cols[i] != -1)
            snprintf(used + strlen(used), n - strlen(used), "%s%s", used[0] ? ", " : "", COLUMN_NAMES[i]);
}

int model_state_problem(const Model *m, char *err, size_t n) {
    int cols[] = {m->column, m->rate_column, m->on_column, m->flag_column};
    for (int i = 0; i < 4; i++)
        if (cols[i] < -1) {
            snprintf(err, n, "the state's table columns are out of range");
            return -1;
        }
    return 0;
}

/* a state restored after fmi2Reset, or into a fresh instance, names columns of a table this
 * instance has not loaded: load it, and check the columns against it */
int model_restored(Model *m, int initialised, char *err, size_t n) {
    int cols[] = {m->column, m->rate_column, m->on_column, m->flag_column};
    char used[80];
    if (model_state_problem(m, err, n) != 0) return -1;
    used_columns(m, used, sizeof used);
    if (!initialised || !used[0]) return 0;
    if (!m->table && load_table(m, used, err, n) != 0) return -1;
    for (int i = 0; i < 4; i++)
        if (cols[i] != -1 && (unsigned long long)cols[i] >= m->cols) {
            snprintf(err, n, "the state's %s = %d is beyond the signal table (%llu columns)", COLUMN_NAMES[i], cols[i],
                     m->cols);
            return -1;
        }
    return 0;
}

int model_initialise(Model *m, double start_time, char *err, size_t n) {
    const char **names = COLUMN_NAMES;
    int cols[] = {m->column, m->rate_column, m->on_column, m->flag_column};
    char used[80];
    used_columns(m, used, sizeof used);
    if (used[0] && load_table(m, used, err, n) != 0) return -1;
    Problems ps = problems_in(err, n);
    for (int i = 0; i < 4; i++)
        if (cols[i] != -1 && !(cols[i] >= 0 && (unsigned long long)cols[i] < m->cols))
            problem(&ps, "%s = %d: allowed range is -1..%llu (the table has %llu columns)", names[i], cols[i],
                    m->cols - 1, m->cols);
    if (ps.used) return -1;
    return sample(m, start_time, 0, err, n); /* the inputs are first sampled by the first step */
}

int model_step(Model *m, double t, double h, char *err, size_t n) {
    if (!isfinite(m->x)) { snprintf(err, n, "t = %.6f s: non-finite input x = %.17g", t, m->x); return -1; }
    if (!isfinite(m->link_in)) {
        snprintf(err, n, "t = %.6f s: non-finite input link_in = %.17g", t, m->link_in);
        return -1;
    }
    return sample(m, t, 1, err, n);
}
