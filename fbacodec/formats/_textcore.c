/* Compiled text passes of the .fap / .bap readers and writers (fbacodec.formats._textcore).
 *
 * Two loops over a whole file that numpy can only do in several passes with large temporaries:
 *
 *   parse_int_lines(data)   the value lines of a clean file -> every integer and the count per
 *                           line, or None for anything the fast path of _asciiframes.py refuses
 *   frame_lines(...)        per frame a mask line and a value line, as the writers lay them out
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

static PyMethodDef module_methods[] = {
    {"parse_int_lines", parse_int_lines, METH_VARARGS, "the integers of clean value lines"},
    {"frame_lines", frame_lines, METH_VARARGS, "mask and value lines of every frame"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef moduledef = {PyModuleDef_HEAD_INIT, "_textcore",
                                       "Compiled text passes of the .fap/.bap readers and writers",
                                       -1, module_methods};

PyMODINIT_FUNC PyInit__textcore(void)
{
    return PyModule_Create(&moduledef);
}
