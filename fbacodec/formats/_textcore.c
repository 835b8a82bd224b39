/* Compiled text passes of the .fap / .bap / frames JSON readers and writers (fbacodec._textcore:
 * a top-level module, so that fbacodec --version loads it without the formats package and
 * numpy).
 *
 * Loops over a whole file that numpy or the json module do in several passes, with large
 * temporaries or a Python object per value:
 *
 *   parse_int_lines(data)   the value lines of a clean file -> every integer and the count per
 *                           line, or None for anything the fast path of _asciiframes.py refuses
 *   frame_lines(...)        per frame a mask line and a value line, as the writers lay them out
 *   fill_templates(...)     per frame a "%d" template of its group filled from a table row
 *                           (frames JSON lines)
 *   parse_frames(...)       the "frames" array of a frames JSON track, or None for anything
 *                           the Python reader has to look at
 *
 * They are optional, like the FBA core: _asciiframes.py has the numpy passes (the reference)
 * and takes these only when fbacodec.native says the compiled path is on; tests compare both.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>
#include <string.h>

/* |v| >= 2**62 is refused (as _asciiframes._INT64_LIMIT): the liberal reader reports it */
#define INT_LIMIT ((uint64_t)1 << 62)

/* parse_int_lines(data: bytes-like) -> (values bytearray(int64), counts bytearray(int64)) | None
 * data: lines separated by '\n'; a line is tokens [+-]?[0-9]+ separated by spaces or
 * TABs, at least one.  None: any other byte, a sign not opening a token or not followed by a
 * digit, a line without tokens, a value out of range. */
static PyObject *parse_int_lines(PyObject *mod, PyObject *args)
{
    Py_buffer v;
    const uint8_t *p, *e;
    int64_t *vals, *counts;
    PyObject *bv = NULL, *bc = NULL;
    Py_ssize_t nv = 0, nl = 0, capv, capl;
    PyObject *res = NULL;
    if (!PyArg_ParseTuple(args, "y*", &v)) return NULL;
    p = (const uint8_t *)v.buf;
    e = p + v.len;
    /* upper bounds: a value takes at least 2 bytes with its separator, a line 2 */
    capv = v.len / 2 + 1;
    capl = v.len / 2 + 2;
    /* written in place, then cut to length (no copy) */
    bv = PyByteArray_FromStringAndSize(NULL, capv * 8);
    bc = bv ? PyByteArray_FromStringAndSize(NULL, capl * 8) : NULL;
    if (!bc) goto done;
    vals = (int64_t *)PyByteArray_AS_STRING(bv);
    counts = (int64_t *)PyByteArray_AS_STRING(bc);
    if (p == e) goto refuse;
    for (;;) {
        /* one line */
        Py_ssize_t c = 0;
        for (;;) {
            int neg = 0;
            uint64_t x = 0;
            const uint8_t *d0;
            while (p < e && (*p == ' ' || *p == '\t')) p++;
            if (p == e || *p == '\n') break;
            if (*p == '-' || *p == '+') {
                neg = *p == '-';
                p++;
            }
            d0 = p;
            while (p < e && (unsigned)(*p - '0') < 10) {
                if (x > INT_LIMIT / 10) goto refuse;            /* (no overflow below) */
                x = x * 10 + (unsigned)(*p - '0');
                if (x >= INT_LIMIT) goto refuse;
                p++;
            }
            if (p == d0) goto refuse;                         /* a lone sign, or a letter */
            if (p < e && *p != ' ' && *p != '\t' && *p != '\n') goto refuse;   /* "1-2", "3x" */
            vals[nv++] = neg ? -(int64_t)x : (int64_t)x;
            c++;
        }
        if (!c) goto refuse;
        counts[nl++] = c;
        if (p == e) break;
        p++;                            /* the '\n' (a final one opens an empty line: None) */
    }
    if (PyByteArray_Resize(bv, nv * 8) < 0 || PyByteArray_Resize(bc, nl * 8) < 0) goto done;
    res = PyTuple_Pack(2, bv, bc);
    goto done;
refuse:
    res = Py_None;
    Py_INCREF(res);
done:
    Py_XDECREF(bv);
    Py_XDECREF(bc);
    PyBuffer_Release(&v);
    return res;
}

static int get_buf(PyObject *o, Py_buffer *v, Py_ssize_t itemsize, int ndim, const char *what)
{
    if (PyObject_GetBuffer(o, v, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return -1;
    if (v->itemsize != itemsize || v->ndim != ndim) {
        PyBuffer_Release(v);
        PyErr_Format(PyExc_TypeError, "%s: expected a %d-D array of %zd-byte items", what, ndim,
                     itemsize);
        return -1;
    }
    return 0;
}

/* decimal digits of x into the end of buf (at most 20), returns the first */
static char *digits(uint64_t x, char *end)
{
    do {
        *--end = (char)('0' + x % 10);
        x /= 10;
    } while (x);
    return end;
}

/* frame_lines(table int64 (F, C), groups int64 (F,), colmask uint8 (G, C), heads [bytes] * G,
 *             end bytes) -> bytes
 * Per frame f (group g = groups[f]): heads[g], end, then table[f, c] for every c with
 * colmask[g, c] (in column order, one space between), end. */
static PyObject *frame_lines(PyObject *mod, PyObject *args)
{
    PyObject *table, *groups, *colmask, *heads, *endo, *res = NULL;
    Py_buffer tv, gv, cv, ev;
    int have_t = 0, have_g = 0, have_c = 0, have_e = 0;
    Py_ssize_t F, C, G, f, c, total, nh;
    const char **hp = NULL;
    Py_ssize_t *hl = NULL;
    int32_t **cols = NULL;      /* per group: its columns, -1 ended */
    char *out = NULL, *q;
    if (!PyArg_ParseTuple(args, "OOOOO", &table, &groups, &colmask, &heads, &endo)) return NULL;
    if (get_buf(table, &tv, 8, 2, "table")) goto done;
    have_t = 1;
    if (get_buf(groups, &gv, 8, 1, "groups")) goto done;
    have_g = 1;
    if (get_buf(colmask, &cv, 1, 2, "colmask")) goto done;
    have_c = 1;
    if (PyObject_GetBuffer(endo, &ev, PyBUF_SIMPLE) < 0) goto done;
    have_e = 1;
    F = tv.shape[0];
    C = tv.shape[1];
    G = cv.shape[0];
    if (gv.shape[0] != F || cv.shape[1] != C || !PyList_Check(heads) ||
        PyList_GET_SIZE(heads) != G) {
        PyErr_SetString(PyExc_ValueError, "frame_lines: shapes differ");
        goto done;
    }
    hp = (const char **)calloc((size_t)(G ? G : 1), sizeof(char *));
    hl = (Py_ssize_t *)calloc((size_t)(G ? G : 1), sizeof(Py_ssize_t));
    cols = (int32_t **)calloc((size_t)(G ? G : 1), sizeof(int32_t *));
    if (!hp || !hl || !cols) {
        PyErr_NoMemory();
        goto done;
    }
    nh = 0;
    for (f = 0; f < G; f++) {
        PyObject *h = PyList_GET_ITEM(heads, f);
        const uint8_t *cm = (const uint8_t *)cv.buf + f * C;
        Py_ssize_t n = 0;
        if (!PyBytes_Check(h)) {
            PyErr_SetString(PyExc_TypeError, "frame_lines: heads are bytes");
            goto done;
        }
        hp[f] = PyBytes_AS_STRING(h);
        hl[f] = PyBytes_GET_SIZE(h);
        if (hl[f] > nh) nh = hl[f];
        cols[f] = (int32_t *)malloc(sizeof(int32_t) * (size_t)(C + 1));
        if (!cols[f]) {
            PyErr_NoMemory();
            goto done;
        }
        for (c = 0; c < C; c++)
            if (cm[c]) cols[f][n++] = (int32_t)c;
        cols[f][n] = -1;
    }
    /* a bound on the length: per frame the longest head, two ends, 21 bytes per value */
    total = F * (nh + 2 * ev.len + 21 * C) + 1;
    out = (char *)malloc((size_t)total);
    if (!out) {
        PyErr_NoMemory();
        goto done;
    }
    q = out;
    for (f = 0; f < F; f++) {
        int64_t g = ((const int64_t *)gv.buf)[f];
        const int64_t *row = (const int64_t *)tv.buf + f * C;
        const int32_t *cl;
        char tmp[24];
        if (g < 0 || g >= G) {
            PyErr_SetString(PyExc_IndexError, "frame_lines: group index");
            goto done;
        }
        memcpy(q, hp[g], (size_t)hl[g]);
        q += hl[g];
        memcpy(q, ev.buf, (size_t)ev.len);
        q += ev.len;
        for (cl = cols[g]; *cl >= 0; cl++) {
            int64_t x = row[*cl];
            char *s = digits(x < 0 ? (uint64_t)0 - (uint64_t)x : (uint64_t)x, tmp + sizeof(tmp));
            if (x < 0) *--s = '-';
            if (cl != cols[g]) *q++ = ' ';
            memcpy(q, s, (size_t)(tmp + sizeof(tmp) - s));
            q += tmp + sizeof(tmp) - s;
        }
        memcpy(q, ev.buf, (size_t)ev.len);
        q += ev.len;
    }
    res = PyBytes_FromStringAndSize(out, q - out);
done:
    if (cols)
        for (f = 0; f < G; f++) free(cols[f]);
    free(cols);
    free(hp);
    free(hl);
    free(out);
    if (have_t) PyBuffer_Release(&tv);
    if (have_g) PyBuffer_Release(&gv);
    if (have_c) PyBuffer_Release(&cv);
    if (have_e) PyBuffer_Release(&ev);
    return res;
}

/* fill_templates(table int64 (F, C), groups int64 (F,), pieces [[bytes] * (k + 1)] * G,
 *                columns [[int] * k] * G) -> bytes
 * Per frame f (group g = groups[f]): pieces[g][0], table[f, columns[g][0]], pieces[g][1], ...,
 * table[f, columns[g][k - 1]], pieces[g][k]: a "%d" template per group, filled row by row
 * (what `template % tuple(row)` does in Python, for a whole table at once). */
static PyObject *fill_templates(PyObject *mod, PyObject *args)
{
    PyObject *table, *groups, *pieces, *columns, *res = NULL;
    Py_buffer tv, gv;
    int have_t = 0, have_g = 0;
    Py_ssize_t F, C, G, f, g, j, total = 0;
    Py_ssize_t *nk = NULL;          /* per group: values */
    int32_t **cols = NULL;
    const char ***lit = NULL;
    Py_ssize_t **litn = NULL;
    char *out = NULL, *q;
    if (!PyArg_ParseTuple(args, "OOOO", &table, &groups, &pieces, &columns)) return NULL;
    if (get_buf(table, &tv, 8, 2, "table")) goto done;
    have_t = 1;
    if (get_buf(groups, &gv, 8, 1, "groups")) goto done;
    have_g = 1;
    F = tv.shape[0];
    C = tv.shape[1];
    if (gv.shape[0] != F || !PyList_Check(pieces) || !PyList_Check(columns) ||
        PyList_GET_SIZE(pieces) != PyList_GET_SIZE(columns)) {
        PyErr_SetString(PyExc_ValueError, "fill_templates: shapes differ");
        goto done;
    }
    G = PyList_GET_SIZE(pieces);
    nk = (Py_ssize_t *)calloc((size_t)(G ? G : 1), sizeof(Py_ssize_t));
    cols = (int32_t **)calloc((size_t)(G ? G : 1), sizeof(int32_t *));
    lit = (const char ***)calloc((size_t)(G ? G : 1), sizeof(char **));
    litn = (Py_ssize_t **)calloc((size_t)(G ? G : 1), sizeof(Py_ssize_t *));
    if (!nk || !cols || !lit || !litn) {
        PyErr_NoMemory();
        goto done;
    }
    for (g = 0; g < G; g++) {
        PyObject *pl = PyList_GET_ITEM(pieces, g), *cl = PyList_GET_ITEM(columns, g);
        Py_ssize_t k, len = 0;
        if (!PyList_Check(pl) || !PyList_Check(cl) ||
            PyList_GET_SIZE(pl) != PyList_GET_SIZE(cl) + 1) {
            PyErr_SetString(PyExc_ValueError, "fill_templates: k columns need k + 1 pieces");
            goto done;
        }
        k = nk[g] = PyList_GET_SIZE(cl);
        cols[g] = (int32_t *)malloc(sizeof(int32_t) * (size_t)(k ? k : 1));
        lit[g] = (const char **)malloc(sizeof(char *) * (size_t)(k + 1));
        litn[g] = (Py_ssize_t *)malloc(sizeof(Py_ssize_t) * (size_t)(k + 1));
        if (!cols[g] || !lit[g] || !litn[g]) {
            PyErr_NoMemory();
            goto done;
        }
        for (j = 0; j <= k; j++) {
            PyObject *b = PyList_GET_ITEM(pl, j);
            if (!PyBytes_Check(b)) {
                PyErr_SetString(PyExc_TypeError, "fill_templates: pieces are bytes");
                goto done;
            }
            lit[g][j] = PyBytes_AS_STRING(b);
            litn[g][j] = PyBytes_GET_SIZE(b);
            len += litn[g][j];
        }
        for (j = 0; j < k; j++) {
            long c = PyLong_AsLong(PyList_GET_ITEM(cl, j));
            if (c < 0 || c >= C) {
                if (!PyErr_Occurred())
                    PyErr_SetString(PyExc_IndexError, "fill_templates: column index");
                goto done;
            }
            cols[g][j] = (int32_t)c;
        }
        /* the longest line of the group: its literals and 20 characters per value */
        len += 20 * k;
        if (len > total) total = len;
    }
    total = total * F + 1;
    out = (char *)malloc((size_t)total);
    if (!out) {
        PyErr_NoMemory();
        goto done;
    }
    q = out;
    for (f = 0; f < F; f++) {
        const int64_t *row = (const int64_t *)tv.buf + f * C;
        char tmp[24];
        g = ((const int64_t *)gv.buf)[f];
        if (g < 0 || g >= G) {
            PyErr_SetString(PyExc_IndexError, "fill_templates: group index");
            goto done;
        }
        for (j = 0; j < nk[g]; j++) {
            int64_t x = row[cols[g][j]];
            char *s = digits(x < 0 ? (uint64_t)0 - (uint64_t)x : (uint64_t)x, tmp + sizeof(tmp));
            if (x < 0) *--s = '-';
            memcpy(q, lit[g][j], (size_t)litn[g][j]);
            q += litn[g][j];
            memcpy(q, s, (size_t)(tmp + sizeof(tmp) - s));
            q += tmp + sizeof(tmp) - s;
        }
        memcpy(q, lit[g][nk[g]], (size_t)litn[g][nk[g]]);
        q += litn[g][nk[g]];
    }
    res = PyBytes_FromStringAndSize(out, q - out);
done:
    if (cols && lit && litn)
        for (g = 0; g < G; g++) {
            free(cols[g]);
            free(lit[g]);
            free(litn[g]);
        }
    free(cols);
    free(lit);
    free(litn);
    free(nk);
    free(out);
    if (have_t) PyBuffer_Release(&tv);
    if (have_g) PyBuffer_Release(&gv);
    return res;
}

/* -- frames JSON: the frames array of a track ------------------------------------------------
 *
 * parse_frames(text, pos, columns, sub_fields, pname, face, max_frames) -> tuple | None
 *   text: an ASCII str; text[pos] is the '[' of a track's "frames"; columns: [(name, column)]
 *   of the parameter object `pname` ("faps"/"baps"); sub_fields: the field names of "viseme"
 *   and "expression" (face only).
 *   -> (end, count, numbers i64, rows i64, cols i16, vals i64, vis_rows i64, vis_vals i64 (x4),
 *       exp_rows i64, exp_vals i64 (x6)), end just after the ']'
 * Only what framesjson._Track reads without a remark: objects of known keys, each once, values
 * JSON integers below 2**62 in magnitude, frame numbers >= 0 and increasing (a missing one is
 * the previous + 1, the first 0), strings without escapes; at most max_frames frames.  Anything
 * else gives None and the Python reader reads the array (its errors, warnings and roundings). */

typedef struct {
    const char *s;
    Py_ssize_t n;
    int col;
} name_slot;

#define NAME_SLOTS 2048

static uint32_t name_hash(const char *s, Py_ssize_t n)
{
    uint32_t h = 2166136261u;
    Py_ssize_t k;
    for (k = 0; k < n; k++) h = (h ^ (uint8_t)s[k]) * 16777619u;
    return h;
}

static int name_find(const name_slot *t, const char *s, Py_ssize_t n)
{
    uint32_t h = name_hash(s, n) & (NAME_SLOTS - 1);
    while (t[h].s) {
        if (t[h].n == n && !memcmp(t[h].s, s, (size_t)n)) return t[h].col;
        h = (h + 1) & (NAME_SLOTS - 1);
    }
    return -1;
}

typedef struct {
    const char *p, *e;
} jcur;

static inline void jws(jcur *c)
{
    while (c->p < c->e && (*c->p == ' ' || *c->p == '\n' || *c->p == '\t' || *c->p == '\r'))
        c->p++;
}

/* after a member or an element: 1 at ',' (another follows), 0 at ``close`` (the object or
   array ends), -1 at anything else; the separator is consumed */
static inline int jnext(jcur *c, char close)
{
    jws(c);
    if (c->p < c->e && (*c->p == ',' || *c->p == close))
        return *c->p++ == ',';
    return -1;
}

/* a JSON string without escapes (or control characters): its characters */
static int jstr(jcur *c, const char **s, Py_ssize_t *n)
{
    const char *q;
    if (c->p >= c->e || *c->p != '"') return -1;
    q = ++c->p;
    while (c->p < c->e && *c->p != '"') {
        if (*c->p == '\\' || (unsigned char)*c->p < 0x20) return -1;
        c->p++;
    }
    if (c->p >= c->e) return -1;
    *s = q;
    *n = c->p - q;
    c->p++;
    return 0;
}

/* a JSON integer (no fraction, no exponent), |v| < 2**62 */
static int jint(jcur *c, int64_t *out)
{
    int neg = 0;
    uint64_t x = 0;
    const char *d0;
    if (c->p < c->e && *c->p == '-') {
        neg = 1;
        c->p++;
    }
    d0 = c->p;
    if (c->p >= c->e || (unsigned)(*c->p - '0') >= 10) return -1;
    if (*c->p == '0') {
        c->p++;
    } else {
        while (c->p < c->e && (unsigned)(*c->p - '0') < 10) {
            if (x > INT_LIMIT / 10) return -1;
            x = x * 10 + (unsigned)(*c->p - '0');
            if (x >= INT_LIMIT) return -1;
            c->p++;
        }
    }
    if (c->p < c->e && (*c->p == '.' || *c->p == 'e' || *c->p == 'E' ||
                        (unsigned)(*c->p - '0') < 10))
        return -1;                     /* a fraction, an exponent, a leading zero */
    (void)d0;
    *out = neg ? -(int64_t)x : (int64_t)x;
    return 0;
}

typedef struct {
    int64_t *a;
    Py_ssize_t n, cap;
    size_t item;
} vec;

static int vec_push(vec *v, const void *x)
{
    if (v->n == v->cap) {
        Py_ssize_t cap = v->cap ? 2 * v->cap : 1024;
        void *na = realloc(v->a, v->item * (size_t)cap);
        if (!na) return -1;
        v->a = (int64_t *)na;
        v->cap = cap;
    }
    memcpy((char *)v->a + v->item * (size_t)v->n, x, v->item);
    v->n++;
    return 0;
}

static PyObject *vec_bytes(const vec *v)
{
    return PyBytes_FromStringAndSize(v->a ? (const char *)v->a : "",
                                     (Py_ssize_t)((size_t)v->n * v->item));
}

/* an object of integer fields by name: "{" ("name": int),* "}"; each field once */
static int jsub(jcur *c, const char *const *fields, const Py_ssize_t *flen, int nf, int64_t *out)
{
    int seen = 0, k;
    const char *s;
    Py_ssize_t n;
    for (k = 0; k < nf; k++) out[k] = 0;
    if (c->p >= c->e || *c->p != '{') return -1;
    c->p++;
    jws(c);
    if (c->p < c->e && *c->p == '}') {
        c->p++;
        return 0;
    }
    for (;;) {
        jws(c);
        if (jstr(c, &s, &n)) return -1;
        for (k = 0; k < nf; k++)
            if (flen[k] == n && !memcmp(fields[k], s, (size_t)n)) break;
        if (k == nf || (seen >> k) & 1) return -1;
        seen |= 1 << k;
        jws(c);
        if (c->p >= c->e || *c->p != ':') return -1;
        c->p++;
        jws(c);
        if (jint(c, &out[k])) return -1;
        jws(c);
        if (c->p < c->e && *c->p == ',') {
            c->p++;
            continue;
        }
        if (c->p < c->e && *c->p == '}') {
            c->p++;
            return 0;
        }
        return -1;
    }
}

static PyObject *parse_frames(PyObject *mod, PyObject *args)
{
    PyObject *text, *columns, *subf, *pnameo, *res = NULL;
    Py_ssize_t pos, max_frames, count = 0, k, ncols = 0;
    int face;
    name_slot *table = NULL;
    const char *fields[2][6];
    Py_ssize_t flen[2][6];
    int nfields[2] = {4, 6};
    const char *pname;
    Py_ssize_t pnlen;
    vec numbers = {NULL, 0, 0, 8}, rows = {NULL, 0, 0, 8}, cols = {NULL, 0, 0, 2},
        vals = {NULL, 0, 0, 8}, srows[2] = {{NULL, 0, 0, 8}, {NULL, 0, 0, 8}},
        svals[2] = {{NULL, 0, 0, 48}, {NULL, 0, 0, 48}};
    uint32_t *stamp = NULL;
    int64_t prev = -1;
    jcur c;
    if (!PyArg_ParseTuple(args, "UnOOUpn", &text, &pos, &columns, &subf, &pnameo, &face,
                          &max_frames))
        return NULL;
    if (!PyUnicode_IS_ASCII(text) || pos < 0 || pos >= PyUnicode_GET_LENGTH(text) ||
        !PyList_Check(columns) || !PyList_Check(subf) || !PyUnicode_IS_ASCII(pnameo))
        Py_RETURN_NONE;
    c.p = (const char *)PyUnicode_1BYTE_DATA(text) + pos;
    c.e = (const char *)PyUnicode_1BYTE_DATA(text) + PyUnicode_GET_LENGTH(text);
    pname = (const char *)PyUnicode_1BYTE_DATA(pnameo);
    pnlen = PyUnicode_GET_LENGTH(pnameo);
    if (face && PyList_GET_SIZE(subf) != 10) {
        PyErr_SetString(PyExc_ValueError, "parse_frames: 4 viseme and 6 expression fields");
        return NULL;
    }
    for (k = 0; face && k < 10; k++) {
        PyObject *f = PyList_GET_ITEM(subf, k);
        int w = k < 4 ? 0 : 1, j = k < 4 ? (int)k : (int)k - 4;
        if (!PyUnicode_Check(f) || !PyUnicode_IS_ASCII(f)) {
            PyErr_SetString(PyExc_TypeError, "parse_frames: field names are ASCII str");
            return NULL;
        }
        fields[w][j] = (const char *)PyUnicode_1BYTE_DATA(f);
        flen[w][j] = PyUnicode_GET_LENGTH(f);
    }
    table = (name_slot *)calloc(NAME_SLOTS, sizeof(name_slot));
    if (!table) return PyErr_NoMemory();
    for (k = 0; k < PyList_GET_SIZE(columns); k++) {
        PyObject *it = PyList_GET_ITEM(columns, k), *nm;
        long col;
        uint32_t h;
        if (!PyTuple_Check(it) || PyTuple_GET_SIZE(it) != 2 ||
            !PyUnicode_Check(nm = PyTuple_GET_ITEM(it, 0)) || !PyUnicode_IS_ASCII(nm) ||
            k >= NAME_SLOTS / 2) {
            PyErr_SetString(PyExc_ValueError, "parse_frames: columns are (ASCII name, column)");
            goto done;
        }
        col = PyLong_AsLong(PyTuple_GET_ITEM(it, 1));
        if (col < 0 || col > 32767) {
            if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "parse_frames: column");
            goto done;
        }
        if (col >= ncols) ncols = col + 1;
        h = name_hash((const char *)PyUnicode_1BYTE_DATA(nm), PyUnicode_GET_LENGTH(nm)) &
            (NAME_SLOTS - 1);
        while (table[h].s) h = (h + 1) & (NAME_SLOTS - 1);
        table[h].s = (const char *)PyUnicode_1BYTE_DATA(nm);
        table[h].n = PyUnicode_GET_LENGTH(nm);
        table[h].col = (int)col;
    }
    stamp = (uint32_t *)calloc((size_t)(ncols ? ncols : 1), sizeof(uint32_t));
    if (!stamp) {
        PyErr_NoMemory();
        goto done;
    }
    if (c.p >= c.e || *c.p != '[') goto refuse;
    c.p++;
    jws(&c);
    if (c.p < c.e && *c.p == ']') {
        c.p++;
        goto finish;
    }
    for (;;) {
        /* one frame */
        int have[4] = {0, 0, 0, 0};   /* frame, params, viseme, expression */
        int64_t fn = -1;
        jws(&c);
        if (c.p >= c.e || *c.p != '{') goto refuse;
        c.p++;
        jws(&c);
        if (c.p < c.e && *c.p == '}') {
            c.p++;
        } else {
            for (;;) {
                const char *s;
                Py_ssize_t n;
                int key;
                jws(&c);
                if (jstr(&c, &s, &n)) goto refuse;
                if (n == 5 && !memcmp(s, "frame", 5)) key = 0;
                else if (n == pnlen && !memcmp(s, pname, (size_t)n)) key = 1;
                else if (face && n == 6 && !memcmp(s, "viseme", 6)) key = 2;
                else if (face && n == 10 && !memcmp(s, "expression", 10)) key = 3;
                else goto refuse;
                if (have[key]) goto refuse;
                have[key] = 1;
                jws(&c);
                if (c.p >= c.e || *c.p != ':') goto refuse;
                c.p++;
                jws(&c);
                if (key == 0) {
                    if (jint(&c, &fn) || fn < 0) goto refuse;
                } else if (key == 1) {
                    uint32_t mark = (uint32_t)count + 1;
                    if (c.p >= c.e || *c.p != '{') goto refuse;
                    c.p++;
                    jws(&c);
                    if (c.p < c.e && *c.p == '}') {
                        c.p++;
                    } else {
                        for (;;) {
                            int col;
                            int64_t v, row = count;
                            int16_t c16;
                            jws(&c);
                            if (jstr(&c, &s, &n)) goto refuse;
                            col = name_find(table, s, n);
                            if (col < 0 || stamp[col] == mark) goto refuse;
                            stamp[col] = mark;
                            jws(&c);
                            if (c.p >= c.e || *c.p != ':') goto refuse;
                            c.p++;
                            jws(&c);
                            if (jint(&c, &v)) goto refuse;
                            c16 = (int16_t)col;
                            if (vec_push(&rows, &row) || vec_push(&cols, &c16) ||
                                vec_push(&vals, &v))
                                goto nomem;
                            int more = jnext(&c, '}');
                            if (more < 0) goto refuse;
                            if (more) continue;
                            break;
                        }
                    }
                } else {
                    int w = key - 2;
                    int64_t sv[6], row = count;
                    if (jsub(&c, fields[w], flen[w], nfields[w], sv)) goto refuse;
                    if (vec_push(&srows[w], &row)) goto nomem;
                    svals[w].item = 8 * (size_t)nfields[w];
                    if (vec_push(&svals[w], sv)) goto nomem;
                }
                int more = jnext(&c, '}');
                if (more < 0) goto refuse;
                if (more) continue;
                break;
            }
        }
        if (!have[0]) fn = prev < 0 ? 0 : prev + 1;
        if (prev >= 0 && fn <= prev) goto refuse;
        if (fn >= (int64_t)INT_LIMIT) goto refuse;
        prev = fn;
        if (vec_push(&numbers, &fn)) goto nomem;
        count++;
        if (count > max_frames) goto refuse;
        int more = jnext(&c, ']');
        if (more < 0) goto refuse;
        if (more) continue;
        break;
    }
finish:
    res = Py_BuildValue("(nnNNNNNNNN)",
                        (Py_ssize_t)(c.p - (const char *)PyUnicode_1BYTE_DATA(text)), count,
                        vec_bytes(&numbers), vec_bytes(&rows), vec_bytes(&cols),
                        vec_bytes(&vals), vec_bytes(&srows[0]), vec_bytes(&svals[0]),
                        vec_bytes(&srows[1]), vec_bytes(&svals[1]));
    goto done;
nomem:
    PyErr_NoMemory();
    goto done;
refuse:
    res = Py_None;
    Py_INCREF(res);
done:
    free(table);
    free(stamp);
    free(numbers.a);
    free(rows.a);
    free(cols.a);
    free(vals.a);
    for (k = 0; k < 2; k++) {
        free(srows[k].a);
        free(svals[k].a);
    }
    return res;
}

static PyMethodDef module_methods[] = {
    {"parse_int_lines", parse_int_lines, METH_VARARGS, "the integers of clean value lines"},
    {"frame_lines", frame_lines, METH_VARARGS, "mask and value lines of every frame"},
    {"fill_templates", fill_templates, METH_VARARGS, "a %d template per group, row by row"},
    {"parse_frames", parse_frames, METH_VARARGS, "the frames array of a frames JSON track"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef moduledef = {PyModuleDef_HEAD_INIT, "_textcore",
                                       "Compiled text passes of the .fap/.bap readers and writers",
                                       -1, module_methods};

PyMODINIT_FUNC PyInit__textcore(void)
{
    return PyModule_Create(&moduledef);
}
