"""Shared checks of the FBA stream tests: the round-trip guarantee of fbacodec.fba.encoder."""

from __future__ import annotations

from paths import SHARED

import numpy as np

from fbacodec.fba import quant as Qm

REALDATA = SHARED / "realdata"


def _recon(v, step):
    """dequant(quant(v, step), step), vectorised (§6.1)."""
    v = np.asarray(v, dtype=np.int64)
    step = np.asarray(step, dtype=np.int64)
    st = np.where(step == 0, 1, step)
    a = np.abs(v)
    lev = np.where(a <= st // 2, 0, (a + st // 2) // st)
    lev = np.where(v < 0, -lev, lev)
    return np.where(step == 0, v, lev * st)


def check_track(src, dec, steps, *, ve_quant=None):
    """Every source frame's masked values decode to their quantiser reconstruction, which lies
    within half a step of the source; frames between source frames hold the previous one.

    ``steps``: per-parameter step (array); ``ve_quant``: fap_quant for FAP 1/2 (face only)."""
    rel = src.frame_numbers - src.frame_numbers[0]
    assert dec.nframes == rel[-1] + 1, (dec.nframes, rel[-1] + 1)
    assert np.array_equal(dec.frame_numbers, np.arange(dec.nframes))
    steps = np.asarray(steps, dtype=np.int64)
    # the step really is QP * quantiser: pinned by the callers; here it must be >= 0
    assert (steps >= 0).all()
    expect = _recon(src.values, steps[None, :]) * src.mask
    got = dec.values[rel]
    assert np.array_equal(dec.mask[rel], src.mask)
    bad = np.argwhere(got != expect)
    assert bad.size == 0, f"first mismatch frame/param {bad[0]}: {got[tuple(bad[0])]} != " \
                          f"{expect[tuple(bad[0])]} (source {src.values[tuple(bad[0])]})"
    err = np.abs(got - src.values * src.mask)
    assert (err * 2 <= np.maximum(steps, 0)[None, :]).all()
    # held frames between source frames
    idx = np.searchsorted(rel, np.arange(dec.nframes), side="right") - 1
    assert np.array_equal(dec.values, dec.values[rel][idx])
    if ve_quant is not None:
        fq = ve_quant
        vis = src.viseme.copy()
        vis[:, 2] = _recon(vis[:, 2], fq)
        exp = src.expression.copy()
        exp[:, 1] = _recon(exp[:, 1], fq)
        exp[:, 3] = _recon(exp[:, 3], fq)
        vis *= src.mask[:, :1]
        exp *= src.mask[:, 1:2]
        assert np.array_equal(dec.viseme[rel], vis)
        assert np.array_equal(dec.expression[rel], exp)


def fap_steps(fq):
    s = np.array(Qm.FAP_QP, dtype=np.int64) * fq
    return s


def bap_steps(bq, table="active"):
    return np.array(Qm.bap_steps(bq, table), dtype=np.int64)


def check_bits(decoded, data: bytes):
    """Bit accounting: every plane's parts sum to its extent; all parts sum to the stream."""
    total = sum(decoded.container_bits.values())
    for p in decoded.planes:
        assert all(v >= 0 for v in p.bits.values()), p.bits
        assert sum(p.bits.values()) == p.end_bit - p.start_bit, (p.index, p.bits)
        total += p.end_bit - p.start_bit
    assert total == 8 * len(data)


def peek_codes(data, planes):
    """Plane ends (all but the last) after which a peeking decoder (§2.2: skip to the next byte
    boundary, 8 bits when aligned, read 32 bits, no stuffing check) sees an end / plane code."""
    from bitarray import bitarray
    bits = bitarray(endian="big")
    bits.frombytes(data)
    out = []
    for p in planes[:-1]:
        b = p.end_bit + 8 - p.end_bit % 8
        if p.bits.get("stuffing"):
            continue                         # a real plane start code follows
        code = int(bits[b:b + 32].to01(), 2) if b + 32 <= len(bits) else None
        if code in (0x000001B1, 0x000001BB, 0x00000103):
            out.append(p.index)
    return out
