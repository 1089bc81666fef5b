/* A small JSON reader for the design file (see design_json.h): it walks the text with a cursor,
 * checks the syntax of everything it skips (Python's json module accepts the same documents,
 * NaN and Infinity included) and keeps only the numbers it is asked for. */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "design_json.h"

#define MAX_FILE (16 * 1024 * 1024) /* a design file is a few kB; refuse anything absurd */
#define MAX_DEPTH 64

typedef struct {
    const char *p, *end;
} Cursor;

static void blank(Cursor *c) {
    while (c->p < c->end && (*c->p == ' ' || *c->p == '\t' || *c->p == '\n' || *c->p == '\r')) c->p++;
}

static int literal(Cursor *c, const char *word) {
    size_t n = strlen(word);
    if ((size_t)(c->end - c->p) < n || strncmp(c->p, word, n) != 0) return 0;
    c->p += n;
    return 1;
}

/* a string: on success the cursor is past its closing quote, and [*start, *stop) its raw text */
static int string(Cursor *c, const char **start, const char **stop) {
    if (c->p >= c->end || *c->p != '"') return -1;
    c->p++;
    *start = c->p;
    while (c->p < c->end && *c->p != '"') {
        if ((unsigned char)*c->p < 0x20) return -1;
        if (*c->p == '\\') c->p++;
        c->p++;
    }
    if (c->p >= c->end) return -1;
    *stop = c->p++;
    return 0;
}

static int number(Cursor *c, double *value) {
    char text[64];
    const char *start = c->p;
    if (literal(c, "NaN")) { *value = NAN; return 0; }
    if (literal(c, "Infinity")) { *value = INFINITY; return 0; }
    if (literal(c, "-Infinity")) { *value = -INFINITY; return 0; }
    while (c->p < c->end && strchr("+-0123456789.eE", *c->p)) c->p++;
    size_t n = (size_t)(c->p - start);
    if (n == 0 || n >= sizeof text) return -1;
    memcpy(text, start, n);
    text[n] = 0;
    char *rest;
    *value = strtod(text, &rest);
    return *rest == 0 ? 0 : -1;
}

static int skip(Cursor *c, int depth);

static int skip_container(Cursor *c, int depth, char close, int keyed) {
    c->p++;
    blank(c);
    if (c->p < c->end && *c->p == close) { c->p++; return 0; }
    for (;;) {
        if (keyed) {
            const char *a, *b;
            blank(c);
            if (string(c, &a, &b) != 0) return -1;
            blank(c);
            if (c->p >= c->end || *c->p++ != ':') return -1;
        }
        if (skip(c, depth + 1) != 0) return -1;
        blank(c);
        if (c->p < c->end && *c->p == ',') { c->p++; continue; }
        if (c->p < c->end && *c->p == close) { c->p++; return 0; }
        return -1;
    }
}

/* past one value of any kind, checking its syntax */
static int skip(Cursor *c, int depth) {
    const char *a, *b;
    double v;
    blank(c);
    if (depth > MAX_DEPTH || c->p >= c->end) return -1;
    switch (*c->p) {
    case '{': return skip_container(c, depth, '}', 1);
    case '[': return skip_container(c, depth, ']', 0);
    case '"': return string(c, &a, &b);
    case 't': return literal(c, "true") ? 0 : -1;
    case 'f': return literal(c, "false") ? 0 : -1;
    case 'n': return literal(c, "null") ? 0 : -1;
    default: return number(c, &v);
    }
}

/* the value of ``key`` in the object at the cursor (the last one if repeated, as Python keeps);
 * 1 found, 0 not found, -1 not an object */
static int member(Cursor object, const char *key, Cursor *value) {
    Cursor c = object;
    int found = 0;
    blank(&c);
    if (c.p >= c.end || *c.p != '{') return -1;
    c.p++;
    blank(&c);
    if (c.p < c.end && *c.p == '}') return 0;
    for (;;) {
        const char *a, *b;
        blank(&c);
        if (string(&c, &a, &b) != 0) return -1;
        blank(&c);
        if (c.p >= c.end || *c.p++ != ':') return -1;
        blank(&c);
        if ((size_t)(b - a) == strlen(key) && strncmp(a, key, (size_t)(b - a)) == 0) {
            *value = c;
            found = 1;
        }
        if (skip(&c, 1) != 0) return -1;
        blank(&c);
        if (c.p < c.end && *c.p == ',') { c.p++; continue; }
        return c.p < c.end && *c.p == '}' ? found : -1;
    }
}

/* every number in a number or a nested array of numbers, row by row (design_file._flat);
 * -1 when something else is found or there are more than max */
static int flat(Cursor *c, double *out, int max, int *count, int depth) {
    blank(c);
    if (depth > MAX_DEPTH || c->p >= c->end) return -1;
    if (*c->p != '[') {
        double v;
        if (number(c, &v) != 0 || *count >= max) return -1;
        out[(*count)++] = v;
        return 0;
    }
    c->p++;
    blank(c);
    if (c->p < c->end && *c->p == ']') { c->p++; return 0; }
    for (;;) {
        if (flat(c, out, max, count, depth + 1) != 0) return -1;
        blank(c);
        if (c->p < c->end && *c->p == ',') { c->p++; continue; }
        if (c->p < c->end && *c->p == ']') { c->p++; return 0; }
        return -1;
    }
}

static int gain(Cursor gains, const char *name, double *out, int max, int *count, char *err, size_t n) {
    Cursor v;
    *count = 0;
    member(gains, name, &v);
    if (flat(&v, out, max, count, 0) != 0) {
        snprintf(err, n, "design file: gains %s must be a number or nested lists of numbers (at most %d)", name, max);
        return -1;
    }
    return 0;
}

/* Af: nf rows of nf numbers each */
static int square(Cursor gains, double *out, int *nf, char *err, size_t n) {
    Cursor c;
    member(gains, "Af", &c);
    blank(&c);
    *nf = 0;
    if (c.p >= c.end || *c.p != '[') goto bad;
    c.p++;
    blank(&c);
    int rows = 0, widths[NF_MAX + 1];
    double row[NF_MAX + 1];
    if (c.p < c.end && *c.p == ']') return 0;
    for (;;) {
        int count = 0;
        if (rows >= NF_MAX) { /* a row beyond the 12th has no room: refused before it is read */
            snprintf(err, n, "design_file regulator order exceeds %d", NF_MAX);
            return -1;
        }
        blank(&c);
        if (c.p >= c.end || *c.p != '[' || flat(&c, row, NF_MAX + 1, &count, 1) != 0) goto bad;
        widths[rows] = count;
        for (int j = 0; j < count && j < NF_MAX; j++) out[rows * NF_MAX + j] = row[j];
        rows++;
        blank(&c);
        if (c.p < c.end && *c.p == ',') { c.p++; continue; }
        if (c.p < c.end && *c.p == ']') break;
        goto bad;
    }
    if (rows > NF_MAX) {
        snprintf(err, n, "design_file regulator order %d exceeds %d", rows, NF_MAX);
        return -1;
    }
    for (int i = 0; i < rows; i++)
        if (widths[i] != rows) {
            snprintf(err, n, "design file: Af must be nf x nf, Bf nf x 1, Cf 1 x nf (nf = %d)", rows);
            return -1;
        }
    *nf = rows;
    return 0;
bad:
    snprintf(err, n, "design file: gains Af must be a list of rows of numbers");
    return -1;
}

static char *slurp(const char *path, size_t *size, char *err, size_t n) {
    FILE *fh = fopen(path, "rb");
    if (!fh) {
        snprintf(err, n, "design_file '%s' cannot be read: %s", path, strerror(errno));
        return NULL;
    }
    char *text = malloc(MAX_FILE);
    *size = text ? fread(text, 1, MAX_FILE, fh) : 0;
    int failed = !text || ferror(fh) || !feof(fh);
    fclose(fh);
    if (failed) {
        snprintf(err, n, "design_file '%s' cannot be read (%s)", path, text ? "larger than 16 MiB or unreadable" : "out of memory");
        free(text);
        return NULL;
    }
    return text;
}

int design_file_read(const char *path, LawParams *p, char *err, size_t n) {
    size_t size;
    char *text = slurp(path, &size, err, n);
    if (!text) return -1;
    Cursor doc = {text, text + size}, check = doc, gains;
    int status = -1;
    if (skip(&check, 0) != 0 || (blank(&check), check.p != check.end)) {
        snprintf(err, n, "design_file '%s' is not valid JSON (near byte %ld)", path, (long)(check.p - text));
        goto done;
    }
    if (member(doc, "gains", &gains) != 1 || (blank(&gains), *gains.p != '{')) {
        snprintf(err, n, "design file: no 'gains' table (write it with 'armcosim design')");
        goto done;
    }
    const char *names[] = {"K1", "L", "K2", "K3", "Af", "Bf", "Cf"};
    char missing[64] = "";
    for (int i = 0; i < 7; i++) {
        Cursor v;
        if (member(gains, names[i], &v) != 1)
            snprintf(missing + strlen(missing), sizeof missing - strlen(missing), "%s%s", missing[0] ? ", " : "", names[i]);
    }
    if (missing[0]) {
        snprintf(err, n, "design file: gains %s missing", missing);
        goto done;
    }
    double K1[3], L[3], K2[3], K3[1], Af[NF_MAX * NF_MAX], Bf[NF_MAX + 1], Cf[NF_MAX + 1];
    int c1, cl, c2, c3, nf, cb, cc;
    if (gain(gains, "K1", K1, 3, &c1, err, n) || gain(gains, "L", L, 3, &cl, err, n) ||
        gain(gains, "K2", K2, 3, &c2, err, n) || gain(gains, "K3", K3, 1, &c3, err, n) || square(gains, Af, &nf, err, n) ||
        gain(gains, "Bf", Bf, NF_MAX + 1, &cb, err, n) || gain(gains, "Cf", Cf, NF_MAX + 1, &cc, err, n))
        goto done;
    if (cb != nf || cc != nf) {
        snprintf(err, n, "design file: Af must be nf x nf, Bf nf x 1, Cf 1 x nf (nf = %d)", nf);
        goto done;
    }
    const char *vectors[] = {"K1", "L", "K2"};
    int counts[] = {c1, cl, c2};
    for (int i = 0; i < 3; i++)
        if (counts[i] != 2) {
            snprintf(err, n, "%s must hold 2 finite numbers", vectors[i]);
            goto done;
        }
    if (c3 != 1) {
        snprintf(err, n, "design file: gains K3 must be one number");
        goto done;
    }
    for (int i = 0; i < 2; i++) {
        p->K1[i] = K1[i];
        p->L[i] = L[i];
        p->K2[i] = K2[i];
    }
    p->K3 = K3[0];
    p->nf = nf;
    for (int i = 0; i < nf; i++) {
        p->Bf[i] = Bf[i];
        p->Cf[i] = Cf[i];
        for (int j = 0; j < nf; j++) p->Af[i][j] = Af[i * NF_MAX + j];
    }
    /* the model: plant, then desired (a key in both: desired wins, as {**plant, **desired}) */
    const char *tables[] = {"plant", "desired"};
    const char *keys[] = {"m", "b", "k", "md", "bd", "kd"};
    double *slots[] = {&p->m, &p->b, &p->k, &p->md, &p->bd, &p->kd};
    for (int t = 0; t < 2; t++) {
        Cursor table, v;
        if (member(doc, tables[t], &table) != 1) continue;
        for (int i = 0; i < 6; i++) {
            double value;
            if (member(table, keys[i], &v) != 1) continue;
            blank(&v);
            if (number(&v, &value) != 0) {
                snprintf(err, n, "design file: %s.%s must be a number", tables[t], keys[i]);
                goto done;
            }
            *slots[i] = value;
        }
    }
    status = 0;
done:
    free(text);
    return status;
}
