/* A small JSON reader for the design file (see design_json.h): it walks the text with a cursor,
 * checks the syntax of everything it skips and keeps only the numbers it is asked for. The grammar
 * is strict JSON (RFC 8259) in UTF-8, as runtime/design_file.py reads it: no NaN or Infinity, no
 * '+1', '01', '.5' or '1.', only JSON's escapes, keys compared after their escapes are decoded. */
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

static int hex(char ch) {
    if (ch >= '0' && ch <= '9') return ch - '0';
    if (ch >= 'a' && ch <= 'f') return ch - 'a' + 10;
    if (ch >= 'A' && ch <= 'F') return ch - 'A' + 10;
    return -1;
}

/* a string: on success the cursor is past its closing quote, and [*start, *stop) its raw text;
 * every escape must be one of JSON's (\" \\ \/ \b \f \n \r \t \uXXXX) */
static int string(Cursor *c, const char **start, const char **stop) {
    if (c->p >= c->end || *c->p != '"') return -1;
    c->p++;
    *start = c->p;
    while (c->p < c->end && *c->p != '"') {
        if ((unsigned char)*c->p < 0x20) return -1;
        if (*c->p == '\\') {
            if (++c->p >= c->end || !strchr("\"\\/bfnrtu", *c->p) || *c->p == 0) return -1;
            if (*c->p == 'u') {
                if (c->end - c->p < 5) return -1;
                for (int i = 1; i <= 4; i++)
                    if (hex(c->p[i]) < 0) return -1;
                c->p += 4;
            }
        }
        c->p++;
    }
    if (c->p >= c->end) return -1;
    *stop = c->p++;
    return 0;
}

/* does the raw string text [a, b) read as ``key`` (an ASCII name) once its escapes are decoded? */
static int key_is(const char *a, const char *b, const char *key) {
    const char *k = key;
    while (a < b) {
        int ch = (unsigned char)*a++;
        if (ch == '\\') {
            char e = *a++;
            if (e == 'u') {
                ch = (hex(a[0]) << 12) | (hex(a[1]) << 8) | (hex(a[2]) << 4) | hex(a[3]);
                a += 4;
            } else {
                const char *from = "\"\\/bfnrt", *to = "\"\\/\b\f\n\r\t";
                ch = (unsigned char)to[strchr(from, e) - from];
            }
        }
        if (*k == 0 || ch != (unsigned char)*k) return 0;
        k++;
    }
    return *k == 0;
}

static int digits(Cursor *c) {
    const char *start = c->p;
    while (c->p < c->end && *c->p >= '0' && *c->p <= '9') c->p++;
    return c->p > start;
}

/* a number as RFC 8259 writes one: -?(0|[1-9][0-9]*)(.[0-9]+)?([eE][+-]?[0-9]+)?, of any length */
static int number(Cursor *c, double *value) {
    const char *start = c->p;
    if (c->p < c->end && *c->p == '-') c->p++;
    if (c->p < c->end && *c->p == '0') c->p++;
    else if (!(c->p < c->end && *c->p >= '1' && *c->p <= '9') || !digits(c)) return -1;
    if (c->p < c->end && *c->p == '.') {
        c->p++;
        if (!digits(c)) return -1;
    }
    if (c->p < c->end && (*c->p == 'e' || *c->p == 'E')) {
        c->p++;
        if (c->p < c->end && (*c->p == '+' || *c->p == '-')) c->p++;
        if (!digits(c)) return -1;
    }
    size_t n = (size_t)(c->p - start);
    char small[64], *text = n < sizeof small ? small : malloc(n + 1);
    if (!text) return -1;
    memcpy(text, start, n);
    text[n] = 0;
    *value = strtod(text, NULL); /* the text is a JSON number: strtod reads all of it */
    if (text != small) free(text);
    return 0;
}

/* is the whole text valid UTF-8 (no overlong form, no surrogate, nothing past U+10FFFF), as
 * Python's decoder demands? */
static int utf8(const unsigned char *s, size_t n) {
    size_t i = 0;
    while (i < n) {
        unsigned char b = s[i];
        size_t len = b < 0x80 ? 1 : (b >> 5) == 6 ? 2 : (b >> 4) == 14 ? 3 : (b >> 3) == 30 ? 4 : 0;
        if (!len || i + len > n) return 0;
        unsigned long cp = len == 1 ? b : len == 2 ? b & 0x1F : len == 3 ? b & 0x0F : b & 0x07;
        for (size_t j = 1; j < len; j++) {
            if ((s[i + j] & 0xC0) != 0x80) return 0;
            cp = (cp << 6) | (s[i + j] & 0x3F);
        }
        if ((len == 2 && cp < 0x80) || (len == 3 && cp < 0x800) || (len == 4 && cp < 0x10000) || cp > 0x10FFFF ||
            (cp >= 0xD800 && cp <= 0xDFFF))
            return 0;
        i += len;
    }
    return 1;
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
        if (key_is(a, b, key)) {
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

/* a row of Af: '[' numbers ']' (a number, not a list, in every place) */
static int row_numbers(Cursor *c, double *out, int max, int *count) {
    blank(c);
    if (c->p >= c->end || *c->p != '[') return -1;
    c->p++;
    blank(c);
    if (c->p < c->end && *c->p == ']') { c->p++; return 0; }
    for (;;) {
        double v;
        blank(c);
        if (number(c, &v) != 0 || *count >= max) return -1;
        out[(*count)++] = v;
        blank(c);
        if (c->p < c->end && *c->p == ',') { c->p++; continue; }
        if (c->p < c->end && *c->p == ']') { c->p++; return 0; }
        return -1;
    }
}

/* a gain that is one number (K3): a list holding one is not one */
static int scalar(Cursor gains, const char *name, double *out, char *err, size_t n) {
    Cursor v;
    member(gains, name, &v);
    blank(&v);
    if (number(&v, out) != 0) {
        snprintf(err, n, "design file: gains %s must be one number", name);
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
        if (row_numbers(&c, row, NF_MAX + 1, &count) != 0) goto bad;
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
    char *text = malloc(MAX_FILE + 1);
    *size = text ? fread(text, 1, MAX_FILE + 1, fh) : 0;
    int failed = !text || ferror(fh) || *size > MAX_FILE;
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
    if (!utf8((const unsigned char *)text, size)) {
        snprintf(err, n, "design_file '%s' is not UTF-8 text", path);
        goto done;
    }
    if (skip(&check, 0) != 0 || (blank(&check), check.p != check.end)) {
        snprintf(err, n, "design_file '%s' is not valid JSON (near byte %ld)", path, (long)(check.p - text));
        goto done;
    }
    if (member(doc, "gains", &gains) != 1 || (blank(&gains), gains.p >= gains.end || *gains.p != '{')) {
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
    int c1, cl, c2, nf, cb, cc;
    if (gain(gains, "K1", K1, 3, &c1, err, n) || gain(gains, "L", L, 3, &cl, err, n) ||
        gain(gains, "K2", K2, 3, &c2, err, n) || scalar(gains, "K3", K3, err, n) || square(gains, Af, &nf, err, n) ||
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
        blank(&table);
        if (*table.p != '{') {
            snprintf(err, n, "design file: %s must be a table of numbers", tables[t]);
            goto done;
        }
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
