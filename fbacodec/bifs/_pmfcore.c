/* Compiled core of the BIFS predictive MF fields (bifs.md 5.2-5.5; fbacodec.bifs.predictive).
 *
 * The arithmetic coder is sac_core.h (the one the FBA core uses); this module adds the field
 * layouts of intraModes 0 and 2 around it, bit for bit as predictive.py (the reference):
 *
 *   pmf_encode(rows, n, ncomp, bof, mode, qn, comp_nbits, comp_min, intra_flags)
 *     the bits of _encode_plan after its header (an intraMode 0 or 2 plan without
 *     ArrayQPUpdates) -> (bytes, nbits, segments, layout kinds, layout offsets) | None
 *   pmf_decode(bits, end, pos, n, ncomp, bof, mode, qn, comp_nbits, comp_min, first_row)
 *     the values after the first intra value -> (rows bytes(int64), new pos, intra_at) | None
 *
 * None: the reference must do it (an error to report with its message, or, for the decoder,
 * anything off the plain path: a stuffing bit, a bit past the end of the AU, an ArrayQPUpdate,
 * where GPAC's rewinds and look-ahead rules of predictive.py apply).  The glue then runs the
 * pure-Python code on the same input, so results and errors are always the reference's.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include "../entropy/sac_core.h"

#define W_END 14
#define W_LEAVE 16
#define MAXC 3

static int get_i64(PyObject *o, Py_buffer *v, const char *what)
{
    if (PyObject_GetBuffer(o, v, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return -1;
    if (v->itemsize != 8) {
        PyBuffer_Release(v);
        PyErr_Format(PyExc_TypeError, "%s: expected int64 items", what);
        return -1;
    }
    return 0;
}

static int get_small(PyObject *seq, int64_t *out, int n, const char *what)
{
    int k;
    if (!PySequence_Check(seq) || PySequence_Size(seq) != n) {
        PyErr_Format(PyExc_ValueError, "%s: expected %d values", what, n);
        return -1;
    }
    for (k = 0; k < n; k++) {
        PyObject *it = PySequence_GetItem(seq, k);
        if (!it) return -1;
        out[k] = PyLong_AsLongLong(it);
        Py_DECREF(it);
        if (out[k] == -1 && PyErr_Occurred()) return -1;
    }
    return 0;
}

/* -- encoder ------------------------------------------------------------------------------ */

typedef struct {
    int64_t *end, *tail, *window, *final;
    Py_ssize_t n, cap;
} seglist;

static int seg_add(seglist *s, int64_t end, int64_t tail, int64_t window, int64_t final)
{
    if (s->n == s->cap) {
        Py_ssize_t cap = s->cap ? 2 * s->cap : 16;
        int64_t *a = realloc(s->end, sizeof(int64_t) * cap);
        if (!a) return -1;
        s->end = a;
        a = realloc(s->tail, sizeof(int64_t) * cap);
        if (!a) return -1;
        s->tail = a;
        a = realloc(s->window, sizeof(int64_t) * cap);
        if (!a) return -1;
        s->window = a;
        a = realloc(s->final, sizeof(int64_t) * cap);
        if (!a) return -1;
        s->final = a;
        s->cap = cap;
    }
    s->end[s->n] = end;
    s->tail[s->n] = tail;
    s->window[s->n] = window;
    s->final[s->n] = final;
    s->n++;
    return 0;
}

static void seg_free(seglist *s)
{
    free(s->end);
    free(s->tail);
    free(s->window);
    free(s->final);
}

static PyObject *pmf_encode(PyObject *mod, PyObject *args)
{
    PyObject *rows_o, *bof_o, *cmin_o, *flags_o, *res = NULL;
    Py_ssize_t n;
    int ncomp, mode, qn, cnb, c, nb;
    int64_t bof[MAXC], cmin[MAXC], size;
    Py_buffer rv, fv;
    sac_enc e;
    sac_model models[MAXC];
    seglist segs = {0};
    int64_t *lay_pos = NULL;
    uint8_t *lay_kind = NULL;
    Py_ssize_t nlay = 0, k;
    int last_intra = 1, fail = 0;
    if (!PyArg_ParseTuple(args, "OniOiiiOO", &rows_o, &n, &ncomp, &bof_o, &mode, &qn, &cnb,
                          &cmin_o, &flags_o))
        return NULL;
    if (ncomp < 1 || ncomp > MAXC || n < 1 || (mode != 0 && mode != 2) || qn < 0 || qn > 31 ||
        cnb < 0 || cnb > 13)
        Py_RETURN_NONE;
    if (get_small(bof_o, bof, ncomp, "bof")) return NULL;
    nb = 0;
    for (c = 0; c < ncomp; c++) {
        if (bof[c] < 0 || bof[c] >= MAXC) Py_RETURN_NONE;
        if (bof[c] + 1 > nb) nb = (int)bof[c] + 1;
    }
    if (get_small(cmin_o, cmin, nb, "comp_min")) return NULL;
    if (get_i64(rows_o, &rv, "rows")) return NULL;
    if (rv.len != (Py_ssize_t)(n * ncomp * 8)) {
        PyBuffer_Release(&rv);
        return PyErr_Format(PyExc_ValueError, "rows: expected n x ncomp int64");
    }
    if (PyObject_GetBuffer(flags_o, &fv, PyBUF_SIMPLE) < 0) {
        PyBuffer_Release(&rv);
        return NULL;
    }
    if (fv.len < n) {
        PyBuffer_Release(&rv);
        PyBuffer_Release(&fv);
        return PyErr_Format(PyExc_ValueError, "intra_flags: expected n bytes");
    }
    const int64_t *rows = (const int64_t *)rv.buf;
    const uint8_t *is_intra = (const uint8_t *)fv.buf;
    size = (int64_t)1 << cnb;
    for (c = 0; c < nb; c++) sac_model_init(&models[c], (int32_t)size, 1);
    sac_enc_init(&e);
    lay_pos = malloc(sizeof(int64_t) * (size_t)(n + 1));
    lay_kind = malloc((size_t)(n + 1));
    if (!lay_pos || !lay_kind) {
        fail = 2;
        goto done;
    }
    /* intra(0): raw QNbBits values */
    for (c = 0; c < ncomp; c++) sac_write(&e, (uint64_t)rows[c], qn);
    if (n > 1) sac_enc_start(&e, 1);
    for (k = 1; k < n && !e.err; k++) {
        const int64_t *cur = rows + k * ncomp, *prev = cur - ncomp;
        if (mode == 2 && is_intra[k]) {
            sac_put_bit(&e, 1);
            lay_kind[nlay] = 2;            /* flag1 */
            lay_pos[nlay++] = e.pos;
            if (seg_add(&segs, e.pos, 0, W_LEAVE, k == n - 1)) {
                fail = 2;
                goto done;
            }
            sac_write(&e, 0, 1);           /* updateFlag 0: no ArrayQPUpdate */
            for (c = 0; c < ncomp; c++) sac_write(&e, (uint64_t)cur[c], qn);
            last_intra = 1;
            if (k < n - 1) {
                e.zero_run = 0;            /* clear_zero_run_after(0) */
                e.clear_in = -1;
            }
            continue;
        }
        int64_t sym[MAXC];
        for (c = 0; c < ncomp; c++) {
            sym[c] = cur[c] - prev[c] - cmin[bof[c]];
            if (sym[c] < 0 || sym[c] >= size) {
                fail = 1;                  /* the reference names the value */
                goto done;
            }
        }
        if (mode == 0) {
            for (c = 0; c < ncomp; c++) sac_encode(&e, (int32_t)sym[c], &models[bof[c]]);
        } else {
            sac_put_bit(&e, 0);
            sac_enc_start(&e, 0);
            for (c = 0; c < ncomp; c++) sac_encode(&e, (int32_t)sym[c], &models[bof[c]]);
            sac_enc_flush(&e, 0);
            lay_kind[nlay] = 1;            /* seg2 */
            lay_pos[nlay++] = e.pos;
            if (k == n - 1 && seg_add(&segs, e.pos, e.tail_zeros, W_LEAVE, 1)) {
                fail = 2;
                goto done;
            }
            e.clear_in = 16;               /* clear_zero_run_after(16) */
        }
        last_intra = 0;
    }
    if (!e.err && n > 1 && !last_intra && mode != 2) {
        sac_enc_flush(&e, 1);
        if (seg_add(&segs, e.pos, e.tail_zeros, W_END, 1)) {
            fail = 2;
            goto done;
        }
        lay_kind[nlay] = 0;                /* seg */
        lay_pos[nlay++] = e.pos;
    }
done:
    if (fail == 2 || e.err == SAC_ERR_MEMORY) {
        PyErr_NoMemory();
    } else if (fail || e.err) {
        res = Py_None;
        Py_INCREF(res);
    } else {
        /* segments as int64 rows (end, tail zeros, window, final); the layout as kind codes
         * (0 seg, 1 seg2, 2 flag1) and int64 offsets: the glue builds its objects in bulk */
        int64_t *flat = malloc(sizeof(int64_t) * (size_t)(4 * segs.n + 1));
        if (flat) {
            for (k = 0; k < segs.n; k++) {
                flat[4 * k] = segs.end[k];
                flat[4 * k + 1] = segs.tail[k];
                flat[4 * k + 2] = segs.window[k];
                flat[4 * k + 3] = segs.final[k];
            }
            res = Py_BuildValue("(y#Ly#y#y#)", (const char *)e.buf,
                                (Py_ssize_t)((e.pos + 7) / 8), (long long)e.pos,
                                (const char *)flat, (Py_ssize_t)(32 * segs.n),
                                (const char *)lay_kind, (Py_ssize_t)nlay,
                                (const char *)lay_pos, (Py_ssize_t)(8 * nlay));
            free(flat);
        } else {
            PyErr_NoMemory();
        }
    }
    for (c = 0; c < nb; c++) sac_model_free(&models[c]);
    sac_enc_free(&e);
    seg_free(&segs);
    free(lay_pos);
    free(lay_kind);
    PyBuffer_Release(&rv);
    PyBuffer_Release(&fv);
    return res;
}

/* -- decoder ------------------------------------------------------------------------------ */

/* the plain path only: no stuffing bit seen or due, nothing read past the end */
static inline int off_path(const sac_dec *d)
{
    return d->err || d->nstuffed || d->viol || d->skip || d->zero_run >= SAC_ZERO_RUN_LIMIT;
}

static int read_raw(const sac_dec *d, int64_t *pos, int n, int64_t *out)
{
    int64_t v = 0;
    int k;
    if (*pos + n > d->end) return -1;
    for (k = 0; k < n; k++) v = (v << 1) | sac_bit(d->buf, *pos + k);
    *pos += n;
    *out = v;
    return 0;
}

static PyObject *pmf_decode(PyObject *mod, PyObject *args)
{
    PyObject *bits_o, *bof_o, *cmin_o, *first_o, *res = NULL, *intra = NULL;
    long long end, pos0;
    Py_ssize_t n, k;
    int ncomp, mode, qn, cnb, c, nb, off = 0, last_intra = 1;
    int64_t bof[MAXC], cmin[MAXC], prev[MAXC], pos;
    Py_buffer bv;
    sac_dec d;
    sac_model models[MAXC];
    int64_t *rows;
    if (!PyArg_ParseTuple(args, "OLLniOiiiOO", &bits_o, &end, &pos0, &n, &ncomp, &bof_o, &mode,
                          &qn, &cnb, &cmin_o, &first_o))
        return NULL;
    if (ncomp < 1 || ncomp > MAXC || n < 2 || (mode != 0 && mode != 2) || qn < 0 || qn > 31 ||
        cnb < 0 || cnb > 13 || pos0 < 0 || end < pos0)
        Py_RETURN_NONE;
    if (get_small(bof_o, bof, ncomp, "bof")) return NULL;
    nb = 0;
    for (c = 0; c < ncomp; c++) {
        if (bof[c] < 0 || bof[c] >= MAXC) Py_RETURN_NONE;
        if (bof[c] + 1 > nb) nb = (int)bof[c] + 1;
    }
    if (get_small(cmin_o, cmin, nb, "comp_min")) return NULL;
    if (get_small(first_o, prev, ncomp, "first_row")) return NULL;
    if (PyObject_GetBuffer(bits_o, &bv, PyBUF_SIMPLE) < 0) return NULL;
    if (end > (long long)bv.len * 8) {
        PyBuffer_Release(&bv);
        return PyErr_Format(PyExc_ValueError, "end outside the data");
    }
    rows = malloc(sizeof(int64_t) * (size_t)n * (size_t)ncomp);
    intra = PyList_New(0);
    if (!rows || !intra) {
        free(rows);
        Py_XDECREF(intra);
        PyBuffer_Release(&bv);
        return PyErr_NoMemory();
    }
    for (c = 0; c < nb; c++) sac_model_init(&models[c], (int32_t)1 << cnb, 1);
    for (c = 0; c < ncomp; c++) rows[c] = prev[c];
    sac_dec_init(&d, (const uint8_t *)bv.buf, end, 1);
    sac_dec_start(&d, pos0);                          /* AA start */
    off = off_path(&d);
    for (k = 1; k < n && !off; k++) {
        int64_t *cur = rows + k * ncomp;
        if (mode == 2) {
            int flag = (int)(d.code >> 15);
            int64_t b, v;
            d.code = ((d.code << 1) | sac_fetch(&d)) & SAC_TOP;
            if ((off = off_path(&d))) break;
            if (flag) {
                /* AA leave: back 16 raw bits (no skip, no stuffing on this path) */
                pos = d.p - W_LEAVE;
                if (read_raw(&d, &pos, 1, &b) || b) {   /* an ArrayQPUpdate: the reference */
                    off = 1;
                    break;
                }
                for (c = 0; c < ncomp; c++) {
                    if (read_raw(&d, &pos, qn, &v)) {
                        off = 1;
                        break;
                    }
                    cur[c] = v;
                }
                if (off) break;
                PyObject *kk = PyLong_FromSsize_t(k);
                if (!kk || PyList_Append(intra, kk)) {
                    Py_XDECREF(kk);
                    off = 2;
                    break;
                }
                Py_DECREF(kk);
                last_intra = 1;
                if (k < n - 1) {
                    sac_dec_start(&d, pos);
                    if ((off = off_path(&d))) break;
                } else {
                    d.p = pos;
                }
                continue;
            }
            for (c = 0; c < ncomp; c++) cur[c] = cur[c - ncomp] + sac_decode(&d, &models[bof[c]]) +
                                                 cmin[bof[c]];
            if ((off = off_path(&d))) break;
            /* AA restart: two fetches, then reset (the zero counter too, after the fetches) */
            d.code = ((d.code << 1) | sac_fetch(&d)) & SAC_TOP;
            d.code = ((d.code << 1) | sac_fetch(&d)) & SAC_TOP;
            if ((off = off_path(&d))) break;
            d.low = 0;
            d.high = SAC_TOP;
            d.zero_run = 0;
            last_intra = 0;
            continue;
        }
        for (c = 0; c < ncomp; c++)
            cur[c] = cur[c - ncomp] + sac_decode(&d, &models[bof[c]]) + cmin[bof[c]];
        if ((off = off_path(&d))) break;
        last_intra = 0;
    }
    if (!off) {
        if (!last_intra) pos = d.p - (mode == 2 ? W_LEAVE : W_END);   /* AA leave / AA end */
        else pos = d.p;
        if (pos < pos0) off = 1;
    }
    if (off == 2 || d.err == SAC_ERR_MEMORY) {
        if (!PyErr_Occurred()) PyErr_NoMemory();
    } else if (off) {
        res = Py_None;
        Py_INCREF(res);
    } else {
        res = Py_BuildValue("(y#LO)", (const char *)rows, (Py_ssize_t)(n * ncomp * 8),
                            (long long)pos, intra);
    }
    for (c = 0; c < nb; c++) sac_model_free(&models[c]);
    sac_dec_free(&d);
    free(rows);
    Py_DECREF(intra);
    PyBuffer_Release(&bv);
    return res;
}

static PyMethodDef module_methods[] = {
    {"pmf_encode", pmf_encode, METH_VARARGS, "a predictive MF field's coded part (modes 0, 2)"},
    {"pmf_decode", pmf_decode, METH_VARARGS, "a predictive MF field's values (modes 0, 2)"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef moduledef = {PyModuleDef_HEAD_INIT, "_pmfcore",
                                       "Compiled core of BIFS predictive MF fields", -1,
                                       module_methods};

PyMODINIT_FUNC PyInit__pmfcore(void) { return PyModule_Create(&moduledef); }
