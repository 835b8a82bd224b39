/* The 16-bit adaptive arithmetic coder of fbacodec.entropy.sac, in C.
 *
 * Bit for bit the algorithm of sac.py (the reference): the same frequency model (exact rescale
 * at MAX_FREQUENCY; counts kept cumulatively or in a Fenwick tree, see sac_model), the same
 * coding step and the same zero-run stuffing.  Errors are not described here: a failing call sets `err` and the Python glue falls back to the pure
 * implementation, which raises the positioned error (so messages exist once, in Python).
 *
 * Header-only (static functions) so that each extension module that codes symbols compiles its
 * own copy and the compiler can inline the hot paths.
 */
#ifndef FBACODEC_SAC_CORE_H
#define FBACODEC_SAC_CORE_H

#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#define SAC_TOP 65535
#define SAC_Q1 16384
#define SAC_Q2 32768
#define SAC_Q3 49152
#define SAC_MAX_FREQUENCY 16383
#define SAC_ZERO_RUN_LIMIT 22

/* error codes (err fields): the Python reference re-runs and raises the real error */
#define SAC_OK 0
#define SAC_ERR_RANGE 1      /* decoder out of range / encoder symbol outside the alphabet */
#define SAC_ERR_STUFFING 2   /* missing stuffing bit inside a segment */
#define SAC_ERR_PAST_END 3   /* segment needs bits past the end of the data */
#define SAC_ERR_MEMORY 4
#define SAC_ERR_SYNTAX 5     /* anything the glue refuses (truncated header, ...) */

/* -- model ------------------------------------------------------------------------------ */

/* Two layouts of the counts once a model has adapted (both give the same intervals):
 *  - small alphabets (n <= SAC_CUM_MAX, most FAP/BAP inter models): `cum`, the cumulative
 *    counts cum[i] = freq[0] + ... + freq[i-1] as 16-bit integers (the total never exceeds
 *    16383), padded to a multiple of 16 entries that are above any target (SAC_CUM_PAD, raised
 *    with the real entries: at most 16383 updates separate two rescales, so they stay below
 *    32768).  The search counts the entries <= the target and the update adds 1 to the entries
 *    above the symbol: 8-lane SIMD compares and adds over a few cache lines (SSE2: every
 *    x86-64), instead of the tree's chain of dependent loads;
 *  - larger ones: `tree`, a 1-based Fenwick tree (O(log n) search and update). */
#if defined(__SSE2__)
#define SAC_CUM_MAX 512
#else
#define SAC_CUM_MAX 0      /* the plain loops (kept, tested with -U__SSE2__) lose to the tree */
#endif
#define SAC_CUM_PAD 16384

typedef struct {
    int32_t n, size, top, total;
    int uniform, adaptive;
    int32_t *freq;     /* n entries, NULL while uniform */
    int32_t *tree;     /* size + 1 entries (1-based Fenwick tree); NULL in the cum layout */
    int16_t *cum;      /* npad entries (cum layout), else NULL */
    int32_t npad;
} sac_model;

static int sac_model_init(sac_model *m, int32_t n, int adaptive)
{
    int32_t size = 1;
    while (size < n) size <<= 1;
    m->n = n;
    m->size = size;
    m->top = size >> 1;
    m->total = n;
    m->uniform = 1;
    m->adaptive = adaptive;
    m->freq = NULL;
    m->tree = NULL;
    m->cum = NULL;
    m->npad = (n + 15) & ~15;
    return n >= 1 ? 0 : -1;
}

static void sac_model_free(sac_model *m)
{
    free(m->freq);
    free(m->tree);
    free(m->cum);
    m->freq = NULL;
    m->tree = NULL;
    m->cum = NULL;
}

static void sac_model_reset(sac_model *m)
{
    sac_model_free(m);
    m->total = m->n;
    m->uniform = 1;
}

static inline int sac_model_cum_layout(const sac_model *m)
{
    return m->n <= SAC_CUM_MAX;
}

static int sac_model_materialise(sac_model *m)
{
    int32_t n = m->n, size = m->size, i;
    m->freq = (int32_t *)malloc(sizeof(int32_t) * (size_t)n);
    if (!m->freq) return -1;
    for (i = 0; i < n; i++) m->freq[i] = 1;
    if (sac_model_cum_layout(m)) {
        m->cum = (int16_t *)malloc(sizeof(int16_t) * (size_t)m->npad);
        if (!m->cum) {
            sac_model_free(m);
            return -1;
        }
        for (i = 0; i < m->npad; i++) m->cum[i] = (int16_t)(i < n ? i : SAC_CUM_PAD);
        m->uniform = 0;
        return 0;
    }
    m->tree = (int32_t *)malloc(sizeof(int32_t) * (size_t)(size + 1));
    if (!m->tree) {
        sac_model_free(m);
        return -1;
    }
    m->tree[0] = 0;
    for (i = 1; i <= size; i++) {
        /* tree[i] covers (i - lowbit(i), i]: count the real symbols among them */
        int32_t lb = i & -i;
        int32_t v = (i < n ? i : n) - i + lb;
        m->tree[i] = v > 0 ? v : 0;
    }
    m->uniform = 0;
    return 0;
}

static void sac_model_rescale(sac_model *m)
{
    int32_t n = m->n, size = m->size, i, total = 0;
    if (m->cum) {
        for (i = 0; i < n; i++) {
            m->cum[i] = (int16_t)total;
            m->freq[i] = (m->freq[i] + 1) >> 1;
            total += m->freq[i];
        }
        for (; i < m->npad; i++) m->cum[i] = SAC_CUM_PAD;
        m->total = total;
        return;
    }
    for (i = 0; i < n; i++) {
        m->freq[i] = (m->freq[i] + 1) >> 1;
        total += m->freq[i];
    }
    m->total = total;
    memset(m->tree, 0, sizeof(int32_t) * (size_t)(size + 1));
    for (i = 0; i < n; i++) m->tree[i + 1] = m->freq[i];
    for (i = 1; i <= size; i++) {
        int32_t j = i + (i & -i);
        if (j <= size) m->tree[j] += m->tree[i];
    }
}

static inline int sac_model_update(sac_model *m, int32_t s)
{
    int32_t i, size;
    if (!m->adaptive) return 0;
    if (m->uniform && sac_model_materialise(m)) return -1;
    if (m->total == SAC_MAX_FREQUENCY) sac_model_rescale(m);
    m->freq[s] += 1;
    m->total += 1;
    if (m->cum) {
        /* cum[i] += 1 for every entry i > s (the padding too, see SAC_CUM_PAD) */
        int16_t *c = m->cum;
        int32_t np = m->npad;
        i = (s + 1) & ~7;
#if defined(__SSE2__)
        {
            /* the block holding s + 1: only its lanes above s (lane > s - i) */
            const __m128i lane = _mm_set_epi16(7, 6, 5, 4, 3, 2, 1, 0);
            const __m128i one = _mm_set1_epi16(1);
            if (i < np) {
                __m128i v = _mm_loadu_si128((const __m128i *)(c + i));
                __m128i above = _mm_cmpgt_epi16(lane, _mm_set1_epi16((int16_t)(s - i)));
                _mm_storeu_si128((__m128i *)(c + i), _mm_sub_epi16(v, above));
            }
            for (i += 8; i < np; i += 8) {
                __m128i w = _mm_loadu_si128((const __m128i *)(c + i));
                _mm_storeu_si128((__m128i *)(c + i), _mm_add_epi16(w, one));
            }
        }
#else
        for (i = s + 1; i < np; i++) c[i] = (int16_t)(c[i] + 1);
#endif
        return 0;
    }
    size = m->size;
    for (i = s + 1; i <= size; i += i & -i) m->tree[i] += 1;
    return 0;
}

/* (cum[s+1], cum[s]) of symbol s: the sub-interval [clo, chi) */
static inline void sac_model_interval(const sac_model *m, int32_t s, int64_t *clo, int64_t *chi)
{
    if (m->uniform) {
        *chi = m->n - s;
        *clo = *chi - 1;
    } else if (m->cum) {
        *chi = m->total - m->cum[s];
        *clo = *chi - m->freq[s];
    } else {
        int64_t a = 0;
        int32_t i = s;
        while (i) {
            a += m->tree[i];
            i &= i - 1;
        }
        *chi = m->total - a;
        *clo = *chi - m->freq[s];
    }
}

/* The symbol s with cum[s] <= u < cum[s + 1] of an adapted model, and cum[s] */
static inline int32_t sac_model_find(const sac_model *m, int64_t u, int64_t *below)
{
    if (m->cum) {
        /* count the entries <= u (entry 0 is 0, so the count is >= 1); the padding (0x7fff)
         * never counts.  A sum of comparisons: no branch, vectorised */
        const int16_t *c = m->cum;
        int32_t np = m->npad, i, cnt = 0;
#if defined(__SSE2__)
        __m128i uv = _mm_set1_epi16((int16_t)u), acc = _mm_setzero_si128();
        for (i = 0; i < np; i += 8)      /* -1 per entry > u */
            acc = _mm_add_epi16(acc, _mm_cmpgt_epi16(_mm_loadu_si128((const __m128i *)(c + i)),
                                                     uv));
        acc = _mm_madd_epi16(acc, _mm_set1_epi16(1));
        acc = _mm_add_epi32(acc, _mm_shuffle_epi32(acc, 0x4e));
        acc = _mm_add_epi32(acc, _mm_shuffle_epi32(acc, 0xb1));
        cnt = np + _mm_cvtsi128_si32(acc);
#else
        for (i = 0; i < np; i++) cnt += c[i] <= u;
#endif
        *below = c[cnt - 1];
        return cnt - 1;
    } else {
        int64_t rem = u;
        int32_t pos = 0, step = m->top;
        const int32_t *tree = m->tree;
        while (step) {
            /* branch-free descent: the comparison is data-dependent (unpredictable) */
            int32_t t = tree[pos + step];
            int32_t take = -(int32_t)(t <= rem);
            pos += step & take;
            rem -= t & take;
            step >>= 1;
        }
        *below = u - rem;
        return pos;
    }
}

/* -- decoder ---------------------------------------------------------------------------- */

typedef struct {
    const uint8_t *buf;
    int64_t end;          /* bits */
    int64_t p;            /* raw position of the next bit */
    int64_t start;        /* raw position of the segment start */
    int64_t low, high, code;
    int64_t zero_run;
    int64_t fetched, skip;
    int64_t *stuffed;     /* fetch indices (1-based) that consumed a stuffing bit */
    int64_t nstuffed, capstuffed;
    int64_t viol, past, check_at;
    int past_end_zero;
    int err;
} sac_dec;

static inline int sac_bit(const uint8_t *buf, int64_t p)
{
    return (buf[p >> 3] >> (7 - (p & 7))) & 1;
}

static void sac_dec_reset(sac_dec *d, int64_t pos)
{
    d->low = 0;
    d->high = SAC_TOP;
    d->code = 0;
    d->zero_run = 0;
    d->fetched = 0;
    d->p = pos;
    d->start = pos;
    d->nstuffed = 0;
    d->viol = 0;
    d->past = 0;
    d->check_at = (int64_t)1 << 62;
}

static void sac_dec_init(sac_dec *d, const uint8_t *buf, int64_t end, int past_end_zero)
{
    memset(d, 0, sizeof(*d));
    d->buf = buf;
    d->end = end;
    d->past_end_zero = past_end_zero;
    sac_dec_reset(d, 0);
}

static void sac_dec_free(sac_dec *d)
{
    free(d->stuffed);
    d->stuffed = NULL;
    d->capstuffed = 0;
}

static inline void sac_dec_check(sac_dec *d, int64_t j)
{
    if (d->viol && d->viol <= j) d->err = SAC_ERR_STUFFING;
    else if (d->past && d->past <= j && !d->past_end_zero) d->err = SAC_ERR_PAST_END;
}

static inline int sac_raw(sac_dec *d, int64_t p)
{
    if (p < d->end) return sac_bit(d->buf, p);
    d->skip += 1;
    if (!d->past) {
        d->past = d->fetched;
        if (d->fetched + 16 < d->check_at) d->check_at = d->fetched + 16;
    }
    return 0;
}

static inline int sac_fetch(sac_dec *d)
{
    int b;
    int64_t p = d->p;
    d->fetched += 1;
    b = sac_raw(d, p);
    p += 1;
    if (d->zero_run == SAC_ZERO_RUN_LIMIT) {
        if (b) {
            if (d->nstuffed == d->capstuffed) {
                int64_t cap = d->capstuffed ? 2 * d->capstuffed : 16;
                int64_t *ns = (int64_t *)realloc(d->stuffed, sizeof(int64_t) * (size_t)cap);
                if (!ns) {
                    d->err = SAC_ERR_MEMORY;
                    return 0;
                }
                d->stuffed = ns;
                d->capstuffed = cap;
            }
            d->stuffed[d->nstuffed++] = d->fetched;
            b = sac_raw(d, p);
            p += 1;
        } else {
            if (!d->viol) {
                d->viol = d->fetched;
                if (d->fetched + 16 < d->check_at) d->check_at = d->fetched + 16;
            }
            b = 0;
        }
        d->zero_run = b ? 0 : 1;
    } else if (b) {
        d->zero_run = 0;
    } else {
        d->zero_run += 1;
    }
    d->p = p;
    if (d->fetched >= d->check_at) sac_dec_check(d, d->fetched - 16);
    return b;
}

/* start(): reset at raw position pos and fetch the 16 look-ahead bits */
static void sac_dec_start(sac_dec *d, int64_t pos)
{
    int k;
    sac_dec_reset(d, pos);
    if (pos + 16 <= d->end) {
        int64_t code = 0;
        for (k = 0; k < 16; k++) code = (code << 1) | sac_bit(d->buf, pos + k);
        d->code = code;
        d->fetched = 16;
        d->p = pos + 16;
        if (code == 0) d->zero_run = 16;
        else {
            int64_t z = 0;
            while (!((code >> z) & 1)) z++;
            d->zero_run = z;
        }
    } else {
        int64_t code = 0;
        for (k = 0; k < 16; k++) code = (code << 1) | sac_fetch(d);
        d->code = code;
    }
}

/* end_segment(lookahead): the raw position just after the (N - lookahead)-th fetched bit */
static int64_t sac_dec_end_segment(sac_dec *d, int64_t lookahead)
{
    int64_t j = d->fetched - lookahead, pos, extra = 0, k;
    if (j < 0) j = 0;
    sac_dec_check(d, j);
    for (k = 0; k < d->nstuffed; k++)
        if (d->stuffed[k] <= j) extra++;
    pos = d->start + j + extra;
    if (pos > d->end) pos = d->end;
    sac_dec_reset(d, pos);
    return pos;
}

static inline int32_t sac_decode(sac_dec *d, sac_model *m)
{
    int64_t low = d->low, high = d->high, code = d->code;
    int64_t width = high - low + 1, total = m->total, target, chi, clo;
    int64_t p = d->p, zr = d->zero_run, fetched = d->fetched;
    int32_t s;
    /* width <= 2^16 and total <= 2^14 (the model rescales at 16383; an intra alphabet is at
     * most 3721 wide): the products fit 32 bits, and 32-bit division is the cheap one */
    if (code < low || width <= 0) {
        d->err = SAC_ERR_RANGE;      /* corrupt data: a negative target */
        return 0;
    }
    if (total <= 32768)
        target = (uint32_t)((code - low + 1) * total - 1) / (uint32_t)width;
    else
        target = ((code - low + 1) * total - 1) / width;
    if (target >= total) {
        d->err = SAC_ERR_RANGE;
        return 0;
    }
    if (m->uniform) {
        s = (int32_t)(total - 1 - target);
        chi = total - s;
        clo = chi - 1;
    } else {
        int64_t u = total - 1 - target, below;
        s = sac_model_find(m, u, &below);
        chi = total - below;
        clo = chi - m->freq[s];
    }
    if (total <= 32768) {
        high = low - 1 + (int64_t)((uint32_t)(width * chi) / (uint32_t)total);
        low = low + (int64_t)((uint32_t)(width * clo) / (uint32_t)total);
    } else {
        high = low - 1 + (width * chi) / total;
        low = low + (width * clo) / total;
    }
#if defined(__GNUC__)
    if (code >= low && code <= high && p + 24 <= d->end) {
        /* All the renormalisation of this symbol at once (the loop below does one bit per
         * pass, on unpredictable branches).  The loop first shifts out the k1 leading bits low
         * and high share (E1/E2: low < Q2 <= high after them), then k3 times drops bit 14 while
         * low's top bits are 01 and high's 10 (E3: which leaves low < Q2 <= high, so no E1/E2
         * can follow).  code lies in [low, high] (tested above), so it shares those bits and
         * takes the same steps; its k1 + k3 new bits come from the data in one read when no
         * stuffing bit can be due among them (zero run), and no check is due. */
        int64_t x = (low ^ high) & 0xFFFF, k1 = x ? __builtin_clz((unsigned)x) - 16 : 16;
        int64_t l1 = (low << k1) & 0xFFFF, h1 = ((high << k1) | ((1 << k1) - 1)) & 0xFFFF;
        int64_t y = ~(l1 & ~h1) & 0x7FFF, k3 = y ? __builtin_clz((unsigned)y) - 17 : 15;
        int64_t k = k1 + k3;
        if (zr + k <= SAC_ZERO_RUN_LIMIT && fetched + k < d->check_at) {
            const uint8_t *b = d->buf + (p >> 3);
            uint32_t w = ((uint32_t)b[0] << 16) | ((uint32_t)b[1] << 8) | b[2];
            uint32_t bits = k ? (w >> (24 - (p & 7) - k)) & ((1u << k) - 1) : 0;
            int64_t c1 = ((code << k1) | (bits >> k3)) & 0xFFFF;
            int64_t m3 = (1 << k3) - 1;
            d->p = p + k;
            d->fetched = fetched + k;
            d->zero_run = bits ? __builtin_ctz(bits) : zr + k;
            d->low = (l1 & 0x8000) | ((l1 << k3) & 0x7FFF);
            d->high = (h1 & 0x8000) | ((h1 << k3) & 0x7FFF) | m3;
            d->code = (c1 & 0x8000) | ((c1 << k3) & 0x7FFF) | (bits & m3);
            if (m->adaptive && sac_model_update(m, s)) d->err = SAC_ERR_MEMORY;
            return s;
        }
    }
#endif
    for (;;) {
        if (high < SAC_Q2) {
        } else if (low >= SAC_Q2) {
            code -= SAC_Q2;
            low -= SAC_Q2;
            high -= SAC_Q2;
        } else if (low >= SAC_Q1 && high < SAC_Q3) {
            code -= SAC_Q1;
            low -= SAC_Q1;
            high -= SAC_Q1;
        } else {
            break;
        }
        low <<= 1;
        high = (high << 1) | 1;
        if (zr < SAC_ZERO_RUN_LIMIT && p < d->end && fetched + 1 < d->check_at) {
            /* the common case of sac_fetch: no stuffing due, inside the data, no check due */
            int b = sac_bit(d->buf, p);
            p++;
            fetched++;
            zr = b ? 0 : zr + 1;
            code = (code << 1) | b;
        } else {
            int b;
            d->p = p;
            d->zero_run = zr;
            d->fetched = fetched;
            b = sac_fetch(d);
            p = d->p;
            zr = d->zero_run;
            fetched = d->fetched;
            code = (code << 1) | b;
        }
    }
    d->p = p;
    d->zero_run = zr;
    d->fetched = fetched;
    d->low = low;
    d->high = high;
    d->code = code;
    if (m->adaptive && sac_model_update(m, s)) d->err = SAC_ERR_MEMORY;
    return s;
}

/* -- encoder ---------------------------------------------------------------------------- */

typedef struct {
    uint8_t *buf;
    int64_t pos;          /* bits written */
    int64_t cap;          /* bytes allocated */
    int64_t low, high, pending, zero_run;
    int64_t segment_start, segment_bits, tail_zeros;
    int64_t clear_in;
    int err;
} sac_enc;

static void sac_enc_init(sac_enc *e)
{
    memset(e, 0, sizeof(*e));
    e->high = SAC_TOP;
    e->clear_in = -1;
}

static void sac_enc_free(sac_enc *e)
{
    free(e->buf);
    e->buf = NULL;
    e->cap = 0;
}

static int sac_enc_reserve(sac_enc *e, int64_t nbits)
{
    int64_t need = (e->pos + nbits + 7) / 8 + 1;
    if (need > e->cap) {
        int64_t cap = e->cap ? e->cap : 256;
        uint8_t *nb;
        while (cap < need) cap *= 2;
        nb = (uint8_t *)realloc(e->buf, (size_t)cap);
        if (!nb) {
            e->err = SAC_ERR_MEMORY;
            return -1;
        }
        memset(nb + e->cap, 0, (size_t)(cap - e->cap));
        e->buf = nb;
        e->cap = cap;
    }
    return 0;
}

/* raw bit append (no stuffing): the buffer is zero-filled, so a 0 only advances */
static inline void sac_append(sac_enc *e, int b)
{
    if ((e->pos >> 3) + 1 >= e->cap && sac_enc_reserve(e, 64)) return;
    if (b) e->buf[e->pos >> 3] |= (uint8_t)(0x80 >> (e->pos & 7));
    e->pos += 1;
}

static void sac_write(sac_enc *e, uint64_t v, int n)
{
    int k;
    for (k = n - 1; k >= 0; k--) sac_append(e, (int)((v >> k) & 1));
}

static inline void sac_put_bit(sac_enc *e, int b)
{
    if (e->zero_run == SAC_ZERO_RUN_LIMIT) {
        sac_append(e, 1);
        e->zero_run = 0;
    }
    if (b) {
        sac_append(e, 1);
        e->zero_run = 0;
    } else {
        sac_append(e, 0);
        e->zero_run += 1;
    }
    if (e->clear_in > 0) {
        e->clear_in -= 1;
        if (e->clear_in == 0) {
            e->zero_run = 0;
            e->clear_in = -1;
        }
    }
}

static inline void sac_emit(sac_enc *e, int b, int64_t pending)
{
    sac_put_bit(e, b);
    while (pending-- > 0) sac_put_bit(e, !b);
}

static void sac_enc_start(sac_enc *e, int reset_zero_run)
{
    e->low = 0;
    e->high = SAC_TOP;
    e->pending = 0;
    if (reset_zero_run) {
        e->zero_run = 0;
        e->clear_in = -1;
    }
    e->segment_start = e->pos;
}

static inline void sac_encode(sac_enc *e, int32_t s, sac_model *m)
{
    int64_t total = m->total, clo, chi, low, high, width, pending;
    if (s < 0 || s >= m->n) {
        e->err = SAC_ERR_RANGE;
        return;
    }
    sac_model_interval(m, s, &clo, &chi);
    low = e->low;
    width = e->high - low + 1;
    high = low - 1 + (width * chi) / total;
    low = low + (width * clo) / total;
    if (high < low) {
        e->err = SAC_ERR_RANGE;
        return;
    }
    pending = e->pending;
    for (;;) {
        if (high < SAC_Q2) {
            sac_emit(e, 0, pending);
            pending = 0;
        } else if (low >= SAC_Q2) {
            sac_emit(e, 1, pending);
            pending = 0;
            low -= SAC_Q2;
            high -= SAC_Q2;
        } else if (low >= SAC_Q1 && high < SAC_Q3) {
            pending += 1;
            low -= SAC_Q1;
            high -= SAC_Q1;
        } else {
            break;
        }
        low <<= 1;
        high = (high << 1) | 1;
    }
    e->low = low;
    e->high = high;
    e->pending = pending;
    if (m->adaptive && sac_model_update(m, s)) e->err = SAC_ERR_MEMORY;
}

static int64_t sac_enc_flush(sac_enc *e, int reset_zero_run)
{
    int b;
    e->pending += 1;
    b = e->low < SAC_Q1 ? 0 : 1;
    sac_emit(e, b, e->pending);
    e->tail_zeros = e->zero_run;
    e->pending = 0;
    e->low = 0;
    e->high = SAC_TOP;
    if (reset_zero_run) {
        e->zero_run = 0;
        e->clear_in = -1;
    }
    e->segment_bits = e->pos - e->segment_start;
    return e->segment_bits;
}

#endif
