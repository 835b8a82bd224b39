/* Compiled core of the FBA stream codec (fbacodec.fba._fbacore).
 *
 * The same algorithms as fbacodec/fba/parts.py, decoder.py and encoder.py (the reference),
 * moved to C where Python spends its time: the arithmetic-coded data of a part (masks, ranges,
 * prediction, reconstruction), the loop over consecutive P planes, and the assembly of a stream
 * from coded planes.  Everything unusual (intra headers, range tables, start codes, warnings,
 * errors) stays in Python: on any failure a call returns an error status and the caller re-runs
 * the pure implementation, which raises the positioned error.
 *
 *   DecoderCore(data)               decoder state of both parts + per-plane records
 *   encode_p_planes(...)            the P planes of one intra period (header + data bits)
 *   assemble(...)                   object start code, planes, start codes, stuffing, end code
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include "../entropy/sac_core.h"

#define MAXP 296
#define NFAPS 68
#define NBAPS 296
#define FAP_G 11
#define BAP_G 25

static const uint32_t END_CODE = 0x000001B1u;
static const uint32_t PLANE_CODE = 0x000001BBu;
static const uint32_t LEGACY_PLANE_CODE = 0x00000103u;

/* plane record columns */
enum {
    C_START, C_END, C_INTRA, C_SKIP, C_PARAMSET, C_HEADER, C_FAPH, C_BAPH, C_STUFF, C_FQ, C_BQ,
    C_FROW, C_BROW, C_FRAME, C_FG, C_BG = C_FG + FAP_G, NCOL = C_BG + BAP_G
};

typedef struct {
    int np, is_face, seen, quant;
    uint8_t mask[MAXP];
    int nact;
    int act[MAXP], grp[MAXP];
    int64_t step[MAXP], ilo[MAXP], plo[MAXP];
    int32_t in_[MAXP], pn[MAXP];
    sac_model pmod[MAXP];
    int pready;
    int64_t prev[MAXP];
    int vis_on, exp_on, B;
    sac_model vem[7];
    int veready;
    int64_t ve_prev[7], ve_flags[3];
    /* output rows, in bytearrays that result() hands to numpy as they are (no copy) */
    int64_t *vals;        /* np per row */
    uint8_t *masks;       /* np per row */
    int64_t *ve;          /* 10 per row (face) */
    PyObject *ba_vals, *ba_masks, *ba_ve;
    int64_t nrows, caprows;
} part_t;

typedef struct {
    PyObject_HEAD
    PyObject *data;
    Py_buffer view;
    int have_view;
    sac_dec d;
    part_t part[2];
    int64_t *rec;         /* NCOL per plane, in ba_rec */
    PyObject *ba_rec;
    int64_t nplanes, capplanes;
    PyObject *events;     /* paramset changes in P planes: (plane, bit, old, new) */
} DecoderCore;

static void part_free_models(part_t *p)
{
    int k;
    if (p->pready) {
        for (k = 0; k < p->nact; k++) sac_model_free(&p->pmod[p->act[k]]);
        p->pready = 0;
    }
    if (p->veready) {
        for (k = 0; k < 7; k++) sac_model_free(&p->vem[k]);
        p->veready = 0;
    }
}

/* (re)size the bytearray *ba to nbytes; *ptr: its storage */
static int grow(PyObject **ba, void **ptr, int64_t nbytes)
{
    if (!*ba) {
        *ba = PyByteArray_FromStringAndSize(NULL, (Py_ssize_t)nbytes);
        if (!*ba) return -1;
    } else if (PyByteArray_Resize(*ba, (Py_ssize_t)nbytes) < 0) {
        return -1;
    }
    *ptr = PyByteArray_AS_STRING(*ba);
    return 0;
}

static int part_row(part_t *p)
{
    if (p->nrows == p->caprows) {
        int64_t cap = p->caprows ? 2 * p->caprows : 256;
        if (grow(&p->ba_vals, (void **)&p->vals, 8 * cap * p->np) ||
            grow(&p->ba_masks, (void **)&p->masks, cap * p->np) ||
            grow(&p->ba_ve, (void **)&p->ve, 8 * cap * 10)) {
            PyErr_Clear();     /* the caller reports SAC_ERR_MEMORY: the pure path re-runs */
            return -1;
        }
        p->caprows = cap;
    }
    return 0;
}

static void DecoderCore_dealloc(DecoderCore *self)
{
    int w;
    for (w = 0; w < 2; w++) {
        part_free_models(&self->part[w]);
        Py_XDECREF(self->part[w].ba_vals);
        Py_XDECREF(self->part[w].ba_masks);
        Py_XDECREF(self->part[w].ba_ve);
    }
    Py_XDECREF(self->ba_rec);
    sac_dec_free(&self->d);
    if (self->have_view) PyBuffer_Release(&self->view);
    Py_XDECREF(self->data);
    Py_XDECREF(self->events);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static int DecoderCore_init(DecoderCore *self, PyObject *args, PyObject *kw)
{
    PyObject *data;
    long long nbits = -1;
    if (self->have_view) {
        PyErr_SetString(PyExc_RuntimeError, "DecoderCore is initialised once");
        return -1;
    }
    if (!PyArg_ParseTuple(args, "O|L", &data, &nbits)) return -1;
    if (PyObject_GetBuffer(data, &self->view, PyBUF_SIMPLE) < 0) return -1;
    self->have_view = 1;
    Py_INCREF(data);
    self->data = data;
    if (nbits < 0 || nbits > (long long)self->view.len * 8) nbits = (long long)self->view.len * 8;
    /* (the data's bit length: a bitarray input need not fill its last byte) */
    sac_dec_init(&self->d, (const uint8_t *)self->view.buf, (int64_t)nbits, 0);
    memset(self->part, 0, sizeof(self->part));
    self->part[0].np = NFAPS;
    self->part[0].is_face = 1;
    self->part[0].B = 63;
    self->part[1].np = NBAPS;
    self->events = PyList_New(0);
    if (!self->events) return -1;
    return 0;
}

static int64_t *new_plane(DecoderCore *self)
{
    int64_t *r;
    if (self->nplanes == self->capplanes) {
        int64_t cap = self->capplanes ? 2 * self->capplanes : 1024;
        if (grow(&self->ba_rec, (void **)&self->rec, 8 * cap * NCOL)) return NULL;
        self->capplanes = cap;
    }
    r = self->rec + self->nplanes * NCOL;
    memset(r, 0, sizeof(int64_t) * NCOL);
    r[C_FROW] = r[C_BROW] = -1;
    r[C_FQ] = r[C_BQ] = -1;
    self->nplanes++;
    return r;
}

static int read_bits(const sac_dec *d, int64_t *pos, int n, int64_t *out)
{
    int64_t v = 0;
    int k;
    if (*pos + n > d->end) return -1;
    for (k = 0; k < n; k++) v = (v << 1) | sac_bit(d->buf, *pos + k);
    *pos += n;
    *out = v;
    return 0;
}

/* the 2 flush/segment-end checks of parts.end_segment: the rewind and "look-ahead past the end" */
static int end_seg(sac_dec *d, int64_t *pos)
{
    *pos = sac_dec_end_segment(d, 14);
    if (d->err) return -1;
    if (d->skip) {
        d->err = SAC_ERR_PAST_END;
        return -1;
    }
    return 0;
}

/* parts.decode_low_segment */
static int low_segment(sac_dec *d, part_t *p, int is_intra, int64_t *pos, int64_t *gbits)
{
    int64_t p0 = *pos, f_last, f;
    int k, g = 0;
    sac_dec_start(d, *pos);
    f_last = d->fetched;
    if (!is_intra && !p->pready) {
        for (k = 0; k < p->nact; k++) {
            int i = p->act[k];
            sac_model_init(&p->pmod[i], p->pn[i], 1);
        }
        p->pready = 1;
    }
    for (k = 0; k < p->nact; k++) {
        int i = p->act[k];
        int64_t v, st = p->step[i];
        if (k && p->grp[i] != g) {
            f = d->fetched;
            gbits[g] += f - f_last;
            f_last = f;
        }
        g = p->grp[i];
        if (is_intra) {
            sac_model m;
            sac_model_init(&m, p->in_[i], 0);
            v = sac_decode(d, &m) + p->ilo[i];
            p->prev[i] = st ? v * st : v;
        } else {
            v = sac_decode(d, &p->pmod[i]) + p->plo[i];
            p->prev[i] += st ? v * st : v;
        }
        if (d->err) return -1;
    }
    if (p->nact) {
        f = d->fetched;
        gbits[g] += f - f_last;
        f_last = f;
    }
    if (end_seg(d, pos)) return -1;
    gbits[g] += (*pos - p0) - (p->nact ? f_last - 16 : 0);
    return 0;
}

/* parts.decode_face_part / decode_body_part: the data of one part; appends the output row */
static int decode_part(sac_dec *d, part_t *p, int is_intra, int64_t *pos, int64_t *gbits,
                       int64_t *row_index)
{
    int64_t *vals, *ve;
    uint8_t *mrow;
    int i, k;
    if (p->is_face) {
        int64_t R[7];
        int64_t fq = p->quant;
        R[0] = R[1] = 14;
        R[3] = R[5] = 6;
        R[2] = R[4] = R[6] = p->B;
        if (!is_intra && !p->veready) {
            for (k = 0; k < 7; k++) sac_model_init(&p->vem[k], (int32_t)(2 * R[k] + 1), 1);
            p->veready = 1;
        }
        for (int seg = 0; seg < 2; seg++) {
            int k0 = seg ? 3 : 0, k1 = seg ? 7 : 3, nflags = seg ? 2 : 1;
            int64_t p0 = *pos, b;
            if (!(seg ? p->exp_on : p->vis_on)) continue;
            sac_dec_start(d, *pos);
            for (k = k0; k < k1; k++) {
                int quantised = seg ? (k == 4 || k == 6) : (k == 2);
                int64_t s;
                if (is_intra) {
                    sac_model m;
                    sac_model_init(&m, (int32_t)(R[k] + 1), 0);
                    s = sac_decode(d, &m);
                    p->ve_prev[k] = quantised && fq ? s * fq : s;
                } else {
                    s = sac_decode(d, &p->vem[k]) - R[k];
                    p->ve_prev[k] += quantised && fq ? s * fq : s;
                }
                if (d->err) return -1;
            }
            if (end_seg(d, pos)) return -1;
            for (k = 0; k < nflags; k++) {
                if (read_bits(d, pos, 1, &b)) {
                    d->err = SAC_ERR_SYNTAX;
                    return -1;
                }
                p->ve_flags[seg + k] = b;
            }
            gbits[1] += *pos - p0;
        }
    }
    if (low_segment(d, p, is_intra, pos, gbits)) return -1;
    if (part_row(p)) {
        d->err = SAC_ERR_MEMORY;
        return -1;
    }
    vals = p->vals + p->nrows * p->np;
    mrow = p->masks + p->nrows * p->np;
    ve = p->ve + p->nrows * 10;
    for (i = 0; i < p->np; i++) {
        vals[i] = p->mask[i] ? p->prev[i] : 0;
        mrow[i] = p->mask[i];
    }
    memset(ve, 0, sizeof(int64_t) * 10);
    if (p->is_face) {
        vals[0] = vals[1] = 0;
        if (p->vis_on) {
            ve[0] = p->ve_prev[0];
            ve[1] = p->ve_prev[1];
            ve[2] = p->ve_prev[2];
            ve[3] = p->ve_flags[0];
        }
        if (p->exp_on) {
            for (k = 0; k < 4; k++) ve[4 + k] = p->ve_prev[3 + k];
            ve[8] = p->ve_flags[1];
            ve[9] = p->ve_flags[2];
        }
    }
    *row_index = p->nrows++;
    return 0;
}

static int get_int_list(PyObject *seq, int64_t *out, int n, const char *what)
{
    PyObject *f = PySequence_Fast(seq, what);
    Py_ssize_t k, len;
    if (!f) return -1;
    len = PySequence_Fast_GET_SIZE(f);
    if (len > n) {
        Py_DECREF(f);
        PyErr_Format(PyExc_ValueError, "%s: too many entries", what);
        return -1;
    }
    for (k = 0; k < len; k++) {
        long long v = PyLong_AsLongLong(PySequence_Fast_GET_ITEM(f, k));
        if (v == -1 && PyErr_Occurred()) {
            Py_DECREF(f);
            return -1;
        }
        out[k] = v;
    }
    Py_DECREF(f);
    return (int)len;
}

/* set_part(which, mask, active, groups, steps, imin, imax, pmin, pmax, quant, B, vis, exp):
 * the state an intra header left in parts.PartState */
static PyObject *DecoderCore_set_part(DecoderCore *self, PyObject *args)
{
    int which, quant, B, vis_on, exp_on, k, nact;
    PyObject *mask, *active, *groups, *steps, *imin, *imax, *pmin, *pmax;
    int64_t tmp[MAXP], lo[MAXP], hi[MAXP];
    part_t *p;
    if (!PyArg_ParseTuple(args, "iOOOOOOOOiiii", &which, &mask, &active, &groups, &steps, &imin,
                          &imax, &pmin, &pmax, &quant, &B, &vis_on, &exp_on))
        return NULL;
    if (which < 0 || which > 1) return PyErr_Format(PyExc_ValueError, "part 0 or 1");
    p = &self->part[which];
    part_free_models(p);
    if (get_int_list(mask, tmp, p->np, "mask") != p->np) return NULL;
    for (k = 0; k < p->np; k++) p->mask[k] = tmp[k] ? 1 : 0;
    nact = get_int_list(active, tmp, p->np, "active");
    if (nact < 0) return NULL;
    for (k = 0; k < nact; k++) {
        if (tmp[k] < 0 || tmp[k] >= p->np) return PyErr_Format(PyExc_ValueError, "active index");
        p->act[k] = (int)tmp[k];
    }
    p->nact = nact;
    if (get_int_list(groups, tmp, p->np, "groups") != p->np) return NULL;
    for (k = 0; k < p->np; k++) p->grp[k] = (int)tmp[k];
    if (get_int_list(steps, p->step, p->np, "steps") != p->np) return NULL;
    if (get_int_list(imin, lo, p->np, "imin") != p->np) return NULL;
    if (get_int_list(imax, hi, p->np, "imax") != p->np) return NULL;
    for (k = 0; k < p->np; k++) {
        p->ilo[k] = lo[k];
        p->in_[k] = (int32_t)(hi[k] - lo[k] + 1);
    }
    if (get_int_list(pmin, lo, p->np, "pmin") != p->np) return NULL;
    if (get_int_list(pmax, hi, p->np, "pmax") != p->np) return NULL;
    for (k = 0; k < p->np; k++) {
        p->plo[k] = lo[k];
        p->pn[k] = (int32_t)(hi[k] - lo[k] + 1);
    }
    for (k = 0; k < nact; k++) {
        int i = p->act[k];
        if (p->in_[i] < 1 || p->pn[i] < 1) return PyErr_Format(PyExc_ValueError, "empty range");
    }
    p->quant = quant;
    p->B = B;
    p->vis_on = vis_on;
    p->exp_on = exp_on;
    p->seen = 1;
    Py_RETURN_NONE;
}

/* begin_plane(start_bit, is_intra, paramset, header_bits, skip, frame) */
static PyObject *DecoderCore_begin_plane(DecoderCore *self, PyObject *args)
{
    long long start, hdr, skip, frame;
    int intra, paramset;
    int64_t *r;
    if (!PyArg_ParseTuple(args, "LiiLLL", &start, &intra, &paramset, &hdr, &skip, &frame))
        return NULL;
    r = new_plane(self);
    if (!r) return PyErr_NoMemory();
    r[C_START] = start;
    r[C_INTRA] = intra;
    r[C_PARAMSET] = paramset;
    r[C_HEADER] = hdr;
    r[C_SKIP] = skip;
    r[C_FRAME] = frame;
    Py_RETURN_NONE;
}

/* decode_part(which, pos, is_intra, part_header_bits) -> new pos, or -1 on any failure */
static PyObject *DecoderCore_decode_part(DecoderCore *self, PyObject *args)
{
    int which, intra;
    long long pos0, hbits;
    int64_t pos, *r, row;
    part_t *p;
    if (!PyArg_ParseTuple(args, "iLiL", &which, &pos0, &intra, &hbits)) return NULL;
    if (!self->nplanes || which < 0 || which > 1)
        return PyErr_Format(PyExc_RuntimeError, "decode_part outside a plane");
    p = &self->part[which];
    r = self->rec + (self->nplanes - 1) * NCOL;
    pos = pos0;
    if (decode_part(&self->d, p, intra, &pos, r + (which ? C_BG : C_FG), &row))
        return PyLong_FromLong(-1);
    r[which ? C_BAPH : C_FAPH] = hbits;
    r[which ? C_BROW : C_FROW] = row;
    r[which ? C_BQ : C_FQ] = p->quant;
    return PyLong_FromLongLong(pos);
}

/* end_plane(end_bit) / set_stuffing(end_bit, k): of the last plane */
static PyObject *DecoderCore_end_plane(DecoderCore *self, PyObject *args)
{
    long long end, k = -1;
    if (!PyArg_ParseTuple(args, "L|L", &end, &k)) return NULL;
    if (!self->nplanes) return PyErr_Format(PyExc_RuntimeError, "no plane");
    self->rec[(self->nplanes - 1) * NCOL + C_END] = end;
    if (k >= 0) self->rec[(self->nplanes - 1) * NCOL + C_STUFF] = k;
    Py_RETURN_NONE;
}

/* Would decoder.py's end-of-plane logic at bit e go on with the next plane directly (no end
 * code, no plane start code, not the end of the data)? */
static int follows_directly(const sac_dec *d, int64_t e)
{
    int64_t k = 8 - e % 8, rest = d->end - e, i;
    int stuff_ok;
    const uint8_t *b = d->buf;
    if (e >= d->end) return 0;
    stuff_ok = rest >= k && !sac_bit(b, e);
    for (i = e + 1; stuff_ok && i < e + k; i++)
        if (!sac_bit(b, i)) stuff_ok = 0;
    if (stuff_ok && rest >= k + 32) {
        int64_t q = e + k;   /* byte aligned */
        uint32_t nxt = ((uint32_t)b[q >> 3] << 24) | ((uint32_t)b[(q >> 3) + 1] << 16) |
                       ((uint32_t)b[(q >> 3) + 2] << 8) | (uint32_t)b[(q >> 3) + 3];
        if (nxt == END_CODE || nxt == PLANE_CODE || nxt == LEGACY_PLANE_CODE) return 0;
    }
    if (stuff_ok && rest == k) return 0;
    if (rest < 8) {
        int any = 0;
        for (i = e; i < d->end; i++)
            if (sac_bit(b, i)) any = 1;
        if (!any) return 0;
    }
    return 1;
}

/* run(pos, frame, max_frames, paramset_seen) -> (status, pos, frame, paramset_seen, planes)
 * Decodes consecutive P planes from pos; stops (status 0) after a plane that is not followed
 * directly by another P plane; status -1: a failure (the caller re-runs the pure decoder). */
static PyObject *DecoderCore_run(DecoderCore *self, PyObject *args)
{
    long long pos0, frame0, maxf;
    int seen_ps;
    int64_t pos, frame;
    sac_dec *d = &self->d;
    if (!PyArg_ParseTuple(args, "LLLi", &pos0, &frame0, &maxf, &seen_ps)) return NULL;
    pos = pos0;
    frame = frame0;
    for (;;) {
        int64_t hdr = pos, v, skip = 0, *r, row, ps;
        int w;
        if (pos + 3 > d->end || sac_bit(d->buf, pos)) break;   /* not a P plane: Python */
        ps = (sac_bit(d->buf, pos + 1) << 1) | sac_bit(d->buf, pos + 2);
        pos += 3;
        if (ps == 0) goto fail;
        if (read_bits(d, &pos, 1, &v)) goto fail;
        if (v) {
            for (;;) {
                if (read_bits(d, &pos, 4, &v)) goto fail;
                skip += v;
                if (v != 15) break;
            }
        }
        if (seen_ps && ps != seen_ps) {
            PyObject *ev = Py_BuildValue("(LLii)", (long long)self->nplanes, (long long)hdr,
                                         seen_ps, (int)ps);
            if (!ev || PyList_Append(self->events, ev)) {
                Py_XDECREF(ev);
                return NULL;
            }
            Py_DECREF(ev);
        }
        seen_ps = (int)ps;
        for (w = 0; w < 2; w++)
            if ((ps >> w) & 1 && !self->part[w].seen) goto fail;
        r = new_plane(self);
        if (!r) return PyErr_NoMemory();
        r[C_START] = hdr;
        r[C_PARAMSET] = ps;
        r[C_HEADER] = pos - hdr;
        r[C_SKIP] = skip;
        r[C_FRAME] = frame;
        for (w = 0; w < 2; w++) {
            if (!((ps >> w) & 1)) continue;
            r = self->rec + (self->nplanes - 1) * NCOL;
            if (decode_part(d, &self->part[w], 0, &pos, r + (w ? C_BG : C_FG), &row)) goto fail;
            r = self->rec + (self->nplanes - 1) * NCOL;
            r[w ? C_BROW : C_FROW] = row;
            r[w ? C_BQ : C_FQ] = self->part[w].quant;
        }
        frame += skip + 1;
        if (frame > maxf) goto fail;
        r[C_END] = pos;
        if (!follows_directly(d, pos)) break;
    }
    return Py_BuildValue("(iLLiL)", 0, (long long)pos, (long long)frame, seen_ps,
                         (long long)self->nplanes);
fail:
    return Py_BuildValue("(iLLiL)", -1, (long long)pos, (long long)frame, seen_ps,
                         (long long)self->nplanes);
}

static PyObject *bytes_of(const void *p, int64_t n)
{
    return PyBytes_FromStringAndSize(n ? (const char *)p : "", (Py_ssize_t)n);
}

/* the bytearray *ba cut to nbytes (an empty one if never made), handed over: *ba is NULL */
static PyObject *take(PyObject **ba, int64_t nbytes)
{
    void *ptr;
    PyObject *out;
    if (grow(ba, &ptr, nbytes)) return NULL;
    out = *ba;
    *ba = NULL;
    return out;
}

/* result() -> (records, NCOL, face vals, face masks, face ve, body vals, body masks, events):
 * bytearrays (writable for numpy.frombuffer), cut to their length; called once, at the end */
static PyObject *DecoderCore_result(DecoderCore *self, PyObject *noargs)
{
    part_t *f = &self->part[0], *b = &self->part[1];
    PyObject *r = take(&self->ba_rec, self->nplanes * NCOL * 8);
    PyObject *fv = r ? take(&f->ba_vals, f->nrows * f->np * 8) : NULL;
    PyObject *fm = fv ? take(&f->ba_masks, f->nrows * f->np) : NULL;
    PyObject *fe = fm ? take(&f->ba_ve, f->nrows * 10 * 8) : NULL;
    PyObject *bv = fe ? take(&b->ba_vals, b->nrows * b->np * 8) : NULL;
    PyObject *bm = bv ? take(&b->ba_masks, b->nrows * b->np) : NULL;
    if (!bm) {
        Py_XDECREF(r);
        Py_XDECREF(fv);
        Py_XDECREF(fm);
        Py_XDECREF(fe);
        Py_XDECREF(bv);
        return NULL;
    }
    /* the rows are the caller's now: anything decoded later starts new arrays */
    self->rec = NULL;
    self->nplanes = self->capplanes = 0;
    f->vals = b->vals = f->ve = b->ve = NULL;
    f->masks = b->masks = NULL;
    f->nrows = f->caprows = b->nrows = b->caprows = 0;
    return Py_BuildValue("(NiNNNNNO)", r, NCOL, fv, fm, fe, bv, bm, self->events);
}

static PyObject *DecoderCore_events(DecoderCore *self, PyObject *noargs)
{
    Py_INCREF(self->events);
    return self->events;
}

static PyMethodDef DecoderCore_methods[] = {
    {"events", (PyCFunction)DecoderCore_events, METH_NOARGS, "paramset changes seen in runs"},
    {"set_part", (PyCFunction)DecoderCore_set_part, METH_VARARGS, "install an intra header's state"},
    {"begin_plane", (PyCFunction)DecoderCore_begin_plane, METH_VARARGS, "record a plane"},
    {"decode_part", (PyCFunction)DecoderCore_decode_part, METH_VARARGS, "decode one part's data"},
    {"end_plane", (PyCFunction)DecoderCore_end_plane, METH_VARARGS, "set the last plane's end"},
    {"run", (PyCFunction)DecoderCore_run, METH_VARARGS, "decode consecutive P planes"},
    {"result", (PyCFunction)DecoderCore_result, METH_NOARGS, "the records and rows"},
    {NULL, NULL, 0, NULL}};

static PyTypeObject DecoderCoreType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "fbacodec.fba._fbacore.DecoderCore",
    .tp_basicsize = sizeof(DecoderCore),
    .tp_dealloc = (destructor)DecoderCore_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "FBA decoder state (both parts) and per-plane records",
    .tp_methods = DecoderCore_methods,
    .tp_init = (initproc)DecoderCore_init,
    .tp_new = PyType_GenericNew,
};

/* -- encoder -------------------------------------------------------------------------------- */

static int get_buffer(PyObject *o, Py_buffer *v, Py_ssize_t itemsize, const char *what)
{
    if (PyObject_GetBuffer(o, v, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return -1;
    if (v->itemsize != itemsize) {
        PyBuffer_Release(v);
        PyErr_Format(PyExc_TypeError, "%s: expected items of %zd bytes", what, itemsize);
        return -1;
    }
    return 0;
}

static void write_skip(sac_enc *e, int64_t skip)
{
    if (skip) {
        sac_write(e, 1, 1);
        for (;;) {
            int64_t c = skip < 15 ? skip : 15;
            sac_write(e, (uint64_t)c, 4);
            skip -= c;
            if (c != 15) break;
        }
    } else {
        sac_write(e, 0, 1);
    }
}

typedef struct {
    int on;
    const int64_t *lev;       /* F x np levels */
    int np;
    int nact;
    int64_t act[MAXP];
    int64_t pmin[MAXP];
    int32_t pn[MAXP];
    sac_model mod[MAXP];
    /* face */
    const int64_t *ex;        /* F x 7 */
    const int64_t *exf;       /* F x 3 */
    int vis_on, exp_on, B;
    sac_model vem[7];
} enc_part_t;

/* parts.encode_part_data for a P plane */
static int encode_p_part(sac_enc *e, enc_part_t *p, int64_t k, int64_t kp)
{
    int j, kk;
    if (p->ex) {
        int64_t R[7];
        R[0] = R[1] = 14;
        R[3] = R[5] = 6;
        R[2] = R[4] = R[6] = p->B;
        for (int seg = 0; seg < 2; seg++) {
            int k0 = seg ? 3 : 0, k1 = seg ? 7 : 3, nflags = seg ? 2 : 1;
            if (!(seg ? p->exp_on : p->vis_on)) continue;
            sac_enc_start(e, 1);
            for (kk = k0; kk < k1; kk++) {
                int64_t s = p->ex[k * 7 + kk] - p->ex[kp * 7 + kk] + R[kk];
                sac_encode(e, (int32_t)(s < 0 || s > 0x7fffffff ? -1 : s), &p->vem[kk]);
            }
            sac_enc_flush(e, 1);
            for (j = 0; j < nflags; j++) sac_write(e, (uint64_t)(p->exf[k * 3 + seg + j] & 1), 1);
        }
    }
    sac_enc_start(e, 1);
    for (j = 0; j < p->nact; j++) {
        int64_t i = p->act[j];
        int64_t s = p->lev[k * p->np + i] - p->lev[kp * p->np + i] - p->pmin[j];
        sac_encode(e, (int32_t)(s < 0 || s > 0x7fffffff ? -1 : s), &p->mod[j]);
    }
    sac_enc_flush(e, 1);
    return e->err ? -1 : 0;
}

static int enc_part_setup(enc_part_t *p, PyObject *lev, PyObject *act, PyObject *pmin,
                          PyObject *pmax, Py_buffer *lv)
{
    int64_t lo[MAXP], hi[MAXP];
    int j, n;
    memset(p, 0, sizeof(*p));
    if (lev == Py_None) return 0;
    if (get_buffer(lev, lv, 8, "levels")) return -1;
    if (lv->ndim != 2) {
        PyErr_SetString(PyExc_ValueError, "levels must be 2-D");
        return -1;
    }
    p->on = 1;
    p->lev = (const int64_t *)lv->buf;
    p->np = (int)lv->shape[1];
    n = get_int_list(act, p->act, MAXP, "active");
    if (n < 0) return -1;
    p->nact = n;
    if (get_int_list(pmin, lo, MAXP, "pmin") != n || get_int_list(pmax, hi, MAXP, "pmax") != n) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "pmin/pmax per active index");
        return -1;
    }
    for (j = 0; j < n; j++) {
        if (p->act[j] < 0 || p->act[j] >= p->np || hi[j] < lo[j]) {
            PyErr_SetString(PyExc_ValueError, "bad active index or range");
            return -1;
        }
        p->pmin[j] = lo[j];
        p->pn[j] = (int32_t)(hi[j] - lo[j] + 1);
        sac_model_init(&p->mod[j], p->pn[j], 1);
    }
    return 0;
}

/* encode_p_planes(coded, skips, paramset, face_levels|None, face_act, face_pmin, face_pmax,
 *                 face_ex|None, face_exf, vis_on, exp_on, B,
 *                 body_levels|None, body_act, body_pmin, body_pmax)
 *   -> (bytes, starts bytes(int64), lengths bytes(int64)) or None on an encoding failure.
 * coded[0] is the period's intra plane (not coded here); one P plane per coded[n], n >= 1,
 * with skips[n]: header (is_intra 0, paramset, skip) + data, each plane starting on a fresh
 * bit in one buffer. */
static PyObject *encode_p_planes(PyObject *mod, PyObject *args)
{
    PyObject *coded, *skips, *flev, *fact, *fpmin, *fpmax, *fex, *fexf, *blev, *bact, *bpmin, *bpmax;
    int paramset, vis_on, exp_on, B;
    Py_buffer cv, sv, flv, fxv, ffv, blv;
    int have_c = 0, have_s = 0, have_fx = 0, have_ff = 0;
    enc_part_t *fp = NULL, *bp = NULL;
    sac_enc e;
    PyObject *res = NULL;
    int64_t *starts = NULL, *lens = NULL, n, ncoded, kk;
    memset(&flv, 0, sizeof(flv));
    memset(&blv, 0, sizeof(blv));
    if (!PyArg_ParseTuple(args, "OOiOOOOOOiiiOOOO", &coded, &skips, &paramset, &flev, &fact,
                          &fpmin, &fpmax, &fex, &fexf, &vis_on, &exp_on, &B, &blev, &bact,
                          &bpmin, &bpmax))
        return NULL;
    sac_enc_init(&e);
    fp = (enc_part_t *)calloc(1, sizeof(enc_part_t));
    bp = (enc_part_t *)calloc(1, sizeof(enc_part_t));
    if (!fp || !bp) {
        PyErr_NoMemory();
        goto done;
    }
    if (get_buffer(coded, &cv, 8, "coded")) goto done;
    have_c = 1;
    if (get_buffer(skips, &sv, 8, "skips")) goto done;
    have_s = 1;
    ncoded = cv.len / 8;
    if (sv.len / 8 != ncoded) {
        PyErr_SetString(PyExc_ValueError, "coded and skips differ in length");
        goto done;
    }
    if (enc_part_setup(fp, flev, fact, fpmin, fpmax, &flv)) goto done;
    if (enc_part_setup(bp, blev, bact, bpmin, bpmax, &blv)) goto done;
    if (fp->on && fex != Py_None) {
        if (get_buffer(fex, &fxv, 8, "ve levels")) goto done;
        have_fx = 1;
        if (get_buffer(fexf, &ffv, 8, "ve flags")) goto done;
        have_ff = 1;
        fp->ex = (const int64_t *)fxv.buf;
        fp->exf = (const int64_t *)ffv.buf;
        fp->vis_on = vis_on;
        fp->exp_on = exp_on;
        fp->B = B;
        sac_model_init(&fp->vem[0], 29, 1);
        sac_model_init(&fp->vem[1], 29, 1);
        sac_model_init(&fp->vem[3], 13, 1);
        sac_model_init(&fp->vem[5], 13, 1);
        sac_model_init(&fp->vem[2], 2 * B + 1, 1);
        sac_model_init(&fp->vem[4], 2 * B + 1, 1);
        sac_model_init(&fp->vem[6], 2 * B + 1, 1);
    }
    n = ncoded > 0 ? ncoded - 1 : 0;
    starts = (int64_t *)malloc(sizeof(int64_t) * (size_t)(n + 1));
    lens = (int64_t *)malloc(sizeof(int64_t) * (size_t)(n + 1));
    if (!starts || !lens) {
        PyErr_NoMemory();
        goto done;
    }
    {
        const int64_t *c = (const int64_t *)cv.buf, *sk = (const int64_t *)sv.buf;
        int64_t F = fp->on ? flv.shape[0] : (bp->on ? blv.shape[0] : 0);
        for (kk = 1; kk < ncoded; kk++) {
            int64_t k = c[kk], kp = c[kk - 1];
            if (k < 0 || k >= F || kp < 0 || kp >= F) {
                PyErr_SetString(PyExc_IndexError, "coded frame index");
                goto done;
            }
            starts[kk - 1] = e.pos;
            sac_write(&e, 0, 1);
            sac_write(&e, (uint64_t)paramset, 2);
            write_skip(&e, sk[kk]);
            if (fp->on && encode_p_part(&e, fp, k, kp)) break;
            if (bp->on && encode_p_part(&e, bp, k, kp)) break;
            lens[kk - 1] = e.pos - starts[kk - 1];
        }
    }
    if (e.err) {
        res = Py_None;
        Py_INCREF(res);
    } else {
        res = Py_BuildValue("(NNN)", bytes_of(e.buf, (e.pos + 7) / 8), bytes_of(starts, n * 8),
                            bytes_of(lens, n * 8));
    }
done:
    if (fp) {
        for (kk = 0; kk < MAXP; kk++) sac_model_free(&fp->mod[kk]);
        for (kk = 0; kk < 7; kk++) sac_model_free(&fp->vem[kk]);
    }
    if (bp)
        for (kk = 0; kk < MAXP; kk++) sac_model_free(&bp->mod[kk]);
    free(fp);
    free(bp);
    if (have_c) PyBuffer_Release(&cv);
    if (have_s) PyBuffer_Release(&sv);
    if (flv.obj) PyBuffer_Release(&flv);
    if (blv.obj) PyBuffer_Release(&blv);
    if (have_fx) PyBuffer_Release(&fxv);
    if (have_ff) PyBuffer_Release(&ffv);
    free(starts);
    free(lens);
    sac_enc_free(&e);
    return res;
}

/* copy nbits from src (bit offset so) to the encoder's buffer */
static void copy_bits(sac_enc *e, const uint8_t *src, int64_t so, int64_t nbits)
{
    int64_t k = 0;
    if (sac_enc_reserve(e, nbits + 64)) return;
    if ((so & 7) == 0 && (e->pos & 7) == 0) {
        memcpy(e->buf + (e->pos >> 3), src + (so >> 3), (size_t)(nbits >> 3));
        k = nbits & ~(int64_t)7;
        e->pos += k;
    }
    for (; k < nbits; k++) sac_append(e, sac_bit(src, so + k));
}

/* assemble(bits, starts, lens, marks, alt_start, alt_len) -> (stream bytes, ends bytes(int64),
 * protected): FBA object start code; per plane (stuffing + plane start code if marked) its
 * bits; stuffing + end code.  The last plane is replaced by its alternative (alt_start/alt_len,
 * skip_frames = 1 with one 0000 chunk) when alt_len >= 0 and it is shorter than the bits left
 * in its byte (fba-stream-notes item 3). */
static PyObject *assemble(PyObject *mod, PyObject *args)
{
    PyObject *bits, *starts, *lens, *marks;
    long long alt_start, alt_len;
    Py_buffer bv, sv, lv, mv;
    sac_enc e;
    int64_t n, i, *ends = NULL;
    int protected_ = 0;
    PyObject *res = NULL;
    if (!PyArg_ParseTuple(args, "OOOOLL", &bits, &starts, &lens, &marks, &alt_start, &alt_len))
        return NULL;
    if (PyObject_GetBuffer(bits, &bv, PyBUF_SIMPLE) < 0) return NULL;
    if (get_buffer(starts, &sv, 8, "starts")) {
        PyBuffer_Release(&bv);
        return NULL;
    }
    if (get_buffer(lens, &lv, 8, "lens")) {
        PyBuffer_Release(&bv);
        PyBuffer_Release(&sv);
        return NULL;
    }
    if (get_buffer(marks, &mv, 1, "marks")) {
        PyBuffer_Release(&bv);
        PyBuffer_Release(&sv);
        PyBuffer_Release(&lv);
        return NULL;
    }
    n = sv.len / 8;
    sac_enc_init(&e);
    ends = (int64_t *)malloc(sizeof(int64_t) * (size_t)(n ? n : 1));
    if (!ends) {
        PyErr_NoMemory();
        goto done;
    }
    {
        const int64_t *st = (const int64_t *)sv.buf, *ln = (const int64_t *)lv.buf;
        const uint8_t *mk = (const uint8_t *)mv.buf, *src = (const uint8_t *)bv.buf;
        int64_t total = (int64_t)bv.len * 8;
        sac_write(&e, 0x000001BA, 32);
        for (i = 0; i < n; i++) {
            int64_t s0 = st[i], l0 = ln[i];
            if (mk[i]) {
                int64_t k = 8 - e.pos % 8;
                sac_write(&e, ((uint64_t)1 << (k - 1)) - 1, (int)k);
                sac_write(&e, PLANE_CODE, 32);
            }
            if (i == n - 1 && alt_len >= 0 && l0 < 8 - e.pos % 8) {
                s0 = alt_start;
                l0 = alt_len;
                protected_ = 1;
            }
            if (s0 < 0 || l0 < 0 || s0 + l0 > total) {
                PyErr_SetString(PyExc_IndexError, "plane bits outside the buffer");
                goto done;
            }
            copy_bits(&e, src, s0, l0);
            ends[i] = e.pos;
        }
        {
            int64_t k = 8 - e.pos % 8;
            sac_write(&e, ((uint64_t)1 << (k - 1)) - 1, (int)k);
            sac_write(&e, END_CODE, 32);
        }
    }
    if (e.err) {
        PyErr_NoMemory();
        goto done;
    }
    res = Py_BuildValue("(NNi)", bytes_of(e.buf, (e.pos + 7) / 8), bytes_of(ends, n * 8),
                        protected_);
done:
    free(ends);
    sac_enc_free(&e);
    PyBuffer_Release(&bv);
    PyBuffer_Release(&sv);
    PyBuffer_Release(&lv);
    PyBuffer_Release(&mv);
    return res;
}

/* -- the coder alone (tests and benchmarks) ---------------------------------------------- */

static int models_from(PyObject *sizes, int adaptive, sac_model **out, Py_ssize_t *n)
{
    int64_t tmp[4096];
    int k, len = get_int_list(sizes, tmp, 4096, "sizes");
    if (len < 0) return -1;
    *out = (sac_model *)calloc((size_t)(len ? len : 1), sizeof(sac_model));
    if (!*out) {
        PyErr_NoMemory();
        return -1;
    }
    for (k = 0; k < len; k++)
        if (sac_model_init(&(*out)[k], (int32_t)tmp[k], adaptive)) {
            free(*out);
            PyErr_SetString(PyExc_ValueError, "a model needs at least one symbol");
            return -1;
        }
    *n = len;
    return 0;
}

static void models_free(sac_model *m, Py_ssize_t n)
{
    Py_ssize_t k;
    for (k = 0; k < n; k++) sac_model_free(&m[k]);
    free(m);
}

/* sac_encode(symbols int32[], model_of int32[], sizes, adaptive) -> (bytes, nbits) | None:
 * one segment (start, the symbols, flush) as SacEncoder codes it */
static PyObject *sac_encode_symbols(PyObject *mod, PyObject *args)
{
    PyObject *syms, *which, *sizes, *res = NULL;
    int adaptive;
    Py_buffer sv, wv;
    sac_model *models;
    Py_ssize_t nm, k, n;
    sac_enc e;
    if (!PyArg_ParseTuple(args, "OOOi", &syms, &which, &sizes, &adaptive)) return NULL;
    if (get_buffer(syms, &sv, 4, "symbols")) return NULL;
    if (get_buffer(which, &wv, 4, "model_of")) {
        PyBuffer_Release(&sv);
        return NULL;
    }
    if (models_from(sizes, adaptive, &models, &nm)) {
        PyBuffer_Release(&sv);
        PyBuffer_Release(&wv);
        return NULL;
    }
    n = sv.len / 4;
    sac_enc_init(&e);
    sac_enc_start(&e, 1);
    for (k = 0; k < n && !e.err; k++) {
        int32_t m = ((const int32_t *)wv.buf)[k];
        if (m < 0 || m >= nm || k >= wv.len / 4) {
            e.err = SAC_ERR_RANGE;
            break;
        }
        sac_encode(&e, ((const int32_t *)sv.buf)[k], &models[m]);
    }
    if (!e.err) sac_enc_flush(&e, 1);
    if (e.err) {
        res = Py_None;
        Py_INCREF(res);
    } else {
        res = Py_BuildValue("(NL)", bytes_of(e.buf, (e.pos + 7) / 8), (long long)e.pos);
    }
    sac_enc_free(&e);
    models_free(models, nm);
    PyBuffer_Release(&sv);
    PyBuffer_Release(&wv);
    return res;
}

/* sac_decode(data, nbits, model_of int32[], sizes, adaptive) -> (symbols bytes(int32), end) |
 * None: one segment (start, one symbol per model_of entry, end_segment(14)) */
static PyObject *sac_decode_symbols(PyObject *mod, PyObject *args)
{
    PyObject *data, *which, *sizes, *res = NULL;
    long long nbits;
    int adaptive;
    Py_buffer dv, wv;
    sac_model *models;
    Py_ssize_t nm, k, n;
    sac_dec d;
    int32_t *out;
    int64_t end;
    if (!PyArg_ParseTuple(args, "OLOOi", &data, &nbits, &which, &sizes, &adaptive)) return NULL;
    if (PyObject_GetBuffer(data, &dv, PyBUF_SIMPLE) < 0) return NULL;
    if (nbits < 0 || nbits > (long long)dv.len * 8) {
        PyBuffer_Release(&dv);
        return PyErr_Format(PyExc_ValueError, "nbits outside the data");
    }
    if (get_buffer(which, &wv, 4, "model_of")) {
        PyBuffer_Release(&dv);
        return NULL;
    }
    if (models_from(sizes, adaptive, &models, &nm)) {
        PyBuffer_Release(&dv);
        PyBuffer_Release(&wv);
        return NULL;
    }
    n = wv.len / 4;
    out = (int32_t *)malloc(sizeof(int32_t) * (size_t)(n ? n : 1));
    if (!out) {
        models_free(models, nm);
        PyBuffer_Release(&dv);
        PyBuffer_Release(&wv);
        return PyErr_NoMemory();
    }
    sac_dec_init(&d, (const uint8_t *)dv.buf, nbits, 0);
    sac_dec_start(&d, 0);
    for (k = 0; k < n && !d.err; k++) {
        int32_t m = ((const int32_t *)wv.buf)[k];
        if (m < 0 || m >= nm) {
            d.err = SAC_ERR_RANGE;
            break;
        }
        out[k] = sac_decode(&d, &models[m]);
    }
    end = d.err ? 0 : sac_dec_end_segment(&d, 14);
    if (d.err) {
        res = Py_None;
        Py_INCREF(res);
    } else {
        res = Py_BuildValue("(NL)", bytes_of(out, n * 4), (long long)end);
    }
    free(out);
    sac_dec_free(&d);
    models_free(models, nm);
    PyBuffer_Release(&dv);
    PyBuffer_Release(&wv);
    return res;
}

static PyMethodDef module_methods[] = {
    {"sac_encode", sac_encode_symbols, METH_VARARGS, "one arithmetic-coded segment"},
    {"sac_decode", sac_decode_symbols, METH_VARARGS, "decode one arithmetic-coded segment"},
    {"encode_p_planes", encode_p_planes, METH_VARARGS, "the P planes of one intra period"},
    {"assemble", assemble, METH_VARARGS, "an FBA object from coded planes"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef moduledef = {PyModuleDef_HEAD_INIT, "_fbacore",
                                       "Compiled core of the FBA stream codec", -1, module_methods};

PyMODINIT_FUNC PyInit__fbacore(void)
{
    PyObject *m;
    if (PyType_Ready(&DecoderCoreType) < 0) return NULL;
    m = PyModule_Create(&moduledef);
    if (!m) return NULL;
    Py_INCREF(&DecoderCoreType);
    if (PyModule_AddObject(m, "DecoderCore", (PyObject *)&DecoderCoreType) < 0) {
        Py_DECREF(&DecoderCoreType);
        Py_DECREF(m);
        return NULL;
    }
    PyModule_AddIntConstant(m, "NCOL", NCOL);
    return m;
}
