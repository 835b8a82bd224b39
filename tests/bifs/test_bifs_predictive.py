"""Predictive MF fields (bifs.md §5): GPAC-decoded vectors bit for bit, round trips, stuffing,
the look-ahead failure of §5.6, error cases, speed."""

from __future__ import annotations

from paths import SHARED
import json
import random
import time

import numpy as np
import pytest
from bitarray import bitarray
from hypothesis import HealthCheck, given, settings, strategies as st

from fbacodec import native
from fbacodec.containers.stream import EncodedStream
from fbacodec.bits import BitReader, BitWriter
from fbacodec.errors import BitstreamError, EncodeError, EndOfStreamError, UnsupportedError
from fbacodec.bifs import quant as Q
from fbacodec.bifs.predictive import (PmfContext, PmfSegment, decode_predictive_mf,
                                      encode_predictive_mf, lookahead_failures, padding_fix)

PMF = SHARED / "vectors" / "gpac-pmf"


def load(name):
    j = PMF / f"{name}.json"
    a = PMF / f"{name}.au0.bifs"
    if not j.exists() or not a.exists():
        pytest.skip(f"vector {name} not available under {PMF}")
    return json.loads(j.read_text()), a.read_bytes()


def ctx_of(f) -> PmfContext:
    n = f["ncomp"]
    if f["ioff"] is None:
        return PmfContext(f["Q"], f["N"], n, tuple(f["bmin"][:n]), tuple(f["bmax"][:n]))
    return PmfContext(f["Q"], f["N"], n, int_offset=f["ioff"])


def expected(f):
    return [tuple(x) for x in f["expect"]] if f["ncomp"] > 1 else \
        [x[0] if isinstance(x, list) else x for x in f["expect"]]


def bits_of(data: bytes) -> bitarray:
    b = bitarray(endian="big")
    b.frombytes(data)
    return b


# --- (a) the worked example of bifs.md 5.5 ---------------------------------------------------

def test_worked_example_pmf_fdp_small():
    d, data = load("pmf_fdp_small")
    bits = bits_of(data)
    f = d["pmf_fields"][0]
    assert f["start_bit"] == 358
    s = bits.to01()
    # the layout of bifs.md 5.5, bit by bit
    assert s[357] == "1"                                   # isPredictive
    assert s[358:365] == "00010" + "11"                    # nbBits 2, numFields 3
    assert s[365:367] == "00"                              # intraMode 0
    assert s[367:372] == "01011"                           # compNbBits 11
    assert s[372:383] == "01010000000"                     # compMin x = 640 - 1024
    assert s[383:394] == "00111000001"                     # compMin y = 449 - 1024
    assert s[394:405] == "10000000000"                     # compMin z = 0
    assert s[405:435] == "0" * 30                          # intra value (0, 0, 0)
    r = BitReader(data, 358)
    info = {}
    vals = decode_predictive_mf(r, ctx_of(f), info)
    assert vals == expected(f) == [(-2.0, -2.0, -2.0), (2.0, 2.0, 2.0),
                                   (Q.f32(0.4985337257385254), Q.f32(-0.2482893466949463), 2.0)]
    assert r.pos == 503 == 435 + 68                        # one 68-bit segment
    assert info["comp_nbits"] == 11 and info["comp_min"] == [-384, -575, 0]
    assert info["codes"] == f["qvals"]
    # re-encode: automatic parameters give exactly these bits
    w = BitWriter()
    res = encode_predictive_mf(w, f["qvals"], ctx_of(f))
    assert res.intra_mode == 0 and res.comp_nbits == 11 and res.comp_min == (-384, -575, 0)
    assert w.bits == bits[358:503]
    assert [(sg.end, sg.window) for sg in res.segments] == [(145, 14)]
    # from the encoder inputs: quantise (4.4), code, decode (5.2)
    codes = Q.quantize_array(f["input"], f["bmin"], f["bmax"], f["N"])
    w2 = BitWriter()
    encode_predictive_mf(w2, codes, ctx_of(f))
    assert w2.bits == w.bits


# --- (b) every predictive field of the three vectors ---------------------------------------

CASES = [("pmf_fdp_small", 0), ("pmf_fdp_small", 1), ("pmf_face_mesh", 0),
         ("pmf_face_mesh", 1), ("pmf_body_2000", 0), ("pmf_body_2000", 1)]


@pytest.mark.parametrize("name,idx", CASES)
def test_vector_fields_decode_and_reencode(name, idx):
    d, data = load(name)
    bits = bits_of(data)
    f = d["pmf_fields"][idx]
    ctx = ctx_of(f)
    r = BitReader(data, f["start_bit"], what=f"{name} AU 0")
    info = {}
    vals = decode_predictive_mf(r, ctx, info)
    assert vals == expected(f)
    assert r.pos == f["end_bit"]
    assert info["intra_mode"] == f["mode"] and info["n"] == f["n"]
    assert info["comp_nbits"] == f["compNbBits"] and info["comp_min"] == f["compMin"]
    assert info["codes"] == [q if isinstance(q, list) else [q] for q in f["qvals"]]
    if f["mode"] == 2:
        assert info["intra_at"] == f["intra_at"]
    else:
        assert info["segments"] == [sg[1] for sg in f["segments"] if sg[0] == "seg"]
    assert info["updates"] == f["updates"]
    assert info["skip"] == f["bits_past_end"]
    w = BitWriter()
    encode_predictive_mf(w, f["qvals"], ctx, f["mode"], intra_interval=f["interval"],
                         intra_at=f["intra_at"] if f["mode"] == 2 else None,
                         comp_nbits=f["compNbBits"], comp_min=f["compMin"],
                         updates=f["updates"])
    assert w.bits == bits[f["start_bit"]:f["end_bit"]]


def test_vector_segment_layout():
    """The encoder's segment/flag layout equals the vectors' (offsets just after each segment
    or intra flag), for all six fields."""
    for name, idx in CASES:
        d, data = load(name)
        f = d["pmf_fields"][idx]
        w = BitWriter()
        w.write(0, f["start_bit"])
        res = encode_predictive_mf(w, f["qvals"], ctx_of(f), f["mode"],
                                   intra_interval=f["interval"],
                                   intra_at=f["intra_at"] if f["mode"] == 2 else None,
                                   comp_nbits=f["compNbBits"], comp_min=f["compMin"],
                                   updates=f["updates"])
        assert [list(x) for x in res.layout] == [sg[:2] for sg in f["segments"]]
        assert res.start == f["start_bit"] and res.end == f["end_bit"]
        # the segments whose look-ahead leaves the field: the last one only
        last = f["segments"][-1]
        if last[0] != "flag1":
            assert [(s.end, s.window) for s in res.segments][-1] == \
                (last[1], 16 if f["mode"] == 2 else 14)
        assert not lookahead_failures(bits_of(data), res.segments)


# --- (c) round trips ---------------------------------------------------------------------------

def make_ctx(kind: int, nbits: int) -> PmfContext:
    if kind == 0:
        return PmfContext(1, nbits, 3, (-2.0, -1.0, 0.0), (2.0, 3.0, 0.5))
    if kind == 1:
        return PmfContext(4, nbits, 3, (0.0,) * 3, (1.0,) * 3)
    if kind == 2:
        return PmfContext(5, nbits, 2, (0.0,) * 2, (1.0,) * 2)
    if kind == 3:
        return PmfContext(2, nbits, 2, (-5.0, 0.0), (5.0, 7.5))
    if kind == 4:
        return PmfContext(14, nbits, 1, int_offset=-1)
    return PmfContext(8, nbits, 1, (0.0,), (1.0,))


@st.composite
def fields(draw):
    kind = draw(st.integers(0, 5))
    nbits = draw(st.integers(1, 24))
    ctx = make_ctx(kind, nbits)
    n = draw(st.integers(1, 300))
    top = (1 << nbits) - 1
    step = draw(st.integers(0, min(top, 3000)))
    seed = draw(st.integers(0, 2 ** 32 - 1))
    rng = np.random.default_rng(seed)
    start = rng.integers(0, top + 1, ctx.ncomp)
    steps = rng.integers(-step, step + 1, (n, ctx.ncomp))
    steps[0] = 0
    codes = np.clip(start + np.cumsum(steps, axis=0), 0, top)
    return ctx, codes


def decode_all(w_bits, ctx, trailing=None):
    b = bitarray(w_bits)
    if trailing is not None:
        b.extend(trailing)
    r = BitReader(b, what="test")
    info = {}
    vals = decode_predictive_mf(r, ctx, info)
    return vals, info, r.pos


def check_round_trip(ctx, codes, res, w, trailing):
    b = w.bits + trailing
    bad = lookahead_failures(b, res.segments)
    if bad:
        return False
    vals, info, pos = decode_all(w.bits, ctx, trailing)
    assert pos == res.end
    assert info["codes"] == np.asarray(codes).reshape(-1, ctx.ncomp).tolist()
    assert vals == ctx.reconstruct(codes)
    if not ctx.is_int:     # the reconstruction is the scalar formula of 5.2
        k = len(codes) // 2
        for c in range(ctx.ncomp):
            v = vals[k] if ctx.ncomp == 1 else vals[k][c]
            assert v == Q.pmf_dequantize(int(np.asarray(codes).reshape(-1, ctx.ncomp)[k, c]),
                                         ctx.bmin[c], ctx.bmax[c], ctx.nbits)
    else:
        assert vals == [int(c) + ctx.int_offset for c in np.asarray(codes).ravel()]
    return True


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fields(), st.sampled_from([None, 0, 1, 2]), st.data())
def test_round_trip(fc, mode, data):
    ctx, codes = fc
    n = len(codes)
    trailing = bitarray(data.draw(st.lists(st.booleans(), max_size=20)))
    w = BitWriter()
    if mode is None:
        res = encode_predictive_mf(w, codes, ctx)
    elif mode == 0:
        try:
            res = encode_predictive_mf(w, codes, ctx, 0, comp_nbits=None, comp_min=None,
                                       intra_at=None, intra_interval=None, updates={})
        except EncodeError:
            return      # the delta range needs more than 13 bits
    elif mode == 1:
        iv = data.draw(st.integers(1, max(1, n)))
        upd_at = [k for k in range(iv, n, iv)]
        updates = {k: {"interval": data.draw(st.integers(1, max(1, n)))}
                   for k in upd_at[:1]} if upd_at and data.draw(st.booleans()) else {}
        # an interval change moves the later intra positions: let the encoder compute params
        # over the predicted values of the plan itself
        try:
            res = encode_predictive_mf(w, codes, ctx, 1, intra_interval=iv,
                                       updates=updates) if not updates else None
        except EncodeError:
            return
        if res is None:
            try:
                res = encode_predictive_mf(w, codes, ctx, 1, intra_interval=iv)
            except EncodeError:
                return
    else:
        intra_at = sorted(set(data.draw(st.lists(st.integers(1, max(1, n - 1)), max_size=10))))
        intra_at = [k for k in intra_at if k < n]
        try:
            res = encode_predictive_mf(w, codes, ctx, 2, intra_at=intra_at)
        except EncodeError:
            return
    if res is None:
        return
    assert res.end == w.pos
    check_round_trip(ctx, codes, res, w, trailing)


def test_round_trip_mode1_with_updates():
    """intraMode 1 with ArrayQPUpdates that change the interval, compNbBits and compMin."""
    rng = np.random.default_rng(5)
    ctx = make_ctx(0, 12)
    codes = np.clip(2000 + np.cumsum(rng.integers(-40, 41, (200, 3)), axis=0), 0, 4095)
    codes[:100] = np.clip(2000 + np.cumsum(rng.integers(-3, 4, (100, 3)), axis=0), 0, 4095)
    d = np.diff(codes, axis=0)
    updates = {50: {"interval": 25, "compNbBits": 4, "compMin": [int(x) for x in d[:99].min(0)]},
               100: {"interval": 10, "compNbBits": 7, "compMin": [-40, -40, -40]}}
    w = BitWriter()
    res = encode_predictive_mf(w, codes, ctx, 1, intra_interval=10, comp_nbits=4,
                               comp_min=[int(x) for x in d[:99].min(0)], updates=updates)
    assert res.intra_at == [10, 20, 30, 40, 50, 75, 100] + list(range(110, 200, 10))
    vals, info, pos = decode_all(w.bits, ctx)
    assert pos == w.pos and info["codes"] == codes.tolist()
    assert [u[0] for u in info["updates"]] == [50, 100]
    assert info["updates"][0][1] == updates[50]


def test_constant_delta_costs_only_flush_bits():
    """compNbBits 0: one-symbol models, a segment of 2 bits whatever the length (5.5)."""
    ctx = PmfContext(14, 11, 1, int_offset=-1)
    codes = list(range(1, 1001))
    w = BitWriter()
    res = encode_predictive_mf(w, codes, ctx)
    assert res.intra_mode == 0 and res.comp_nbits == 0 and res.comp_min == (1,)
    assert w.pos == 5 + 10 + 2 + 5 + 12 + 11 + 2
    vals, _, pos = decode_all(w.bits, ctx, bitarray("1" * 16))
    assert vals == list(range(0, 1000)) and pos == w.pos
    # intraMode 2 with constant deltas: flag + 2 flush bits per value
    w = BitWriter()
    res = encode_predictive_mf(w, codes[:50], ctx, 2, intra_at=[])
    assert w.pos == 5 + 6 + 2 + 5 + 12 + 11 + 49 * 3
    assert decode_all(w.bits, ctx, bitarray("1" * 16))[0] == list(range(0, 50))


@pytest.mark.parametrize("mode", [0, 1, 2])
def test_stuffing_bits(mode):
    """The top symbol of a 13-bit model sits at the bottom of the range: long zero runs, so
    stuffing bits are written and must be consumed (5.4), with the counter rules of 5.5."""
    ctx = PmfContext(13, 24, 1, int_offset=0)
    n = 400
    deltas = [8191] * n
    deltas[0] = 0
    deltas[3] = 0                      # range 0..8191: compNbBits 13, compMin 0
    codes = np.cumsum(deltas) % (1 << 24)
    # keep the deltas exact: choose codes so that no wrap happens
    codes = np.cumsum(deltas)
    assert codes.max() < (1 << 24)
    w = BitWriter()
    kw = {0: {}, 1: {"intra_interval": 97}, 2: {"intra_at": [50, 51, 200]}}[mode]
    res = encode_predictive_mf(w, codes, ctx, mode, comp_nbits=13, comp_min=[0], **kw)
    s = w.to01()
    assert "0" * 22 + "1" in s                  # a stuffing bit was needed
    trailing = bitarray("1" * 20)
    assert not lookahead_failures(w.bits + trailing, res.segments)
    vals, info, pos = decode_all(w.bits, ctx, trailing)
    assert vals == codes.tolist() and pos == w.pos


def _rare_symbol_field():
    """Category 1, 3 axes, 13-bit models trained on delta 0, then two values with the top
    delta on every axis: about 3 x 14 zero bits in a row, starting right after a flag."""
    ctx = PmfContext(1, 16, 3, (-1.0,) * 3, (1.0,) * 3)
    d = np.zeros((60, 3), dtype=np.int64)
    d[30] = 8191
    d[45] = 8191
    return ctx, np.cumsum(d, axis=0)


@pytest.mark.parametrize("mode", [0, 2])
def test_stuffing_in_long_zero_runs(mode):
    ctx, codes = _rare_symbol_field()
    w = BitWriter()
    kw = {"intra_at": []} if mode == 2 else {}
    encode_predictive_mf(w, codes, ctx, mode, comp_nbits=13, comp_min=[0, 0, 0], **kw)
    assert "0" * 22 + "1" in w.to01()
    r = BitReader(w.bits + bitarray("1" * 20))
    assert decode_predictive_mf(r, ctx) == ctx.reconstruct(codes) and r.pos == w.pos


def test_mode2_late_counter_clear_matters():
    """Clearing the encoder's zero counter at the flag (the naive rule) instead of 16 bits
    after the segment end (bifs.md 5.5) gives a stream the decoder of 5.4 misreads."""
    from fbacodec.entropy import sac
    ctx, codes = _rare_symbol_field()
    w = BitWriter()
    encode_predictive_mf(w, codes, ctx, 2, intra_at=[], comp_nbits=13, comp_min=[0, 0, 0])
    r = BitReader(w.bits + bitarray("1" * 20))
    assert decode_predictive_mf(r, ctx) == ctx.reconstruct(codes)
    orig = sac.SacEncoder.clear_zero_run_after
    try:
        sac.SacEncoder.clear_zero_run_after = lambda self, k: orig(self, 0)
        w2 = BitWriter()
        with native.pure():         # the patched rule lives in the pure-Python coder
            encode_predictive_mf(w2, codes, ctx, 2, intra_at=[], comp_nbits=13,
                                 comp_min=[0, 0, 0])
    finally:
        sac.SacEncoder.clear_zero_run_after = orig
    assert w2.bits != w.bits
    try:
        bad = decode_predictive_mf(BitReader(w2.bits + bitarray("1" * 20)), ctx)
    except BitstreamError:
        return
    assert bad != ctx.reconstruct(codes)


# --- look-ahead failure (5.6) ----------------------------------------------------------------

def _find_zero_tail_field(min_tail=9):
    """A one-segment field (intraMode 0) whose segment ends with >= min_tail zeros."""
    ctx = PmfContext(14, 8, 1, int_offset=0)
    rng = random.Random(1234)
    for _ in range(20000):
        n = rng.randint(2, 6)
        codes = [rng.randint(0, 255) for _ in range(n)]
        w = BitWriter()
        res = encode_predictive_mf(w, codes, ctx, 0, comp_nbits=None, comp_min=None,
                                   updates={})
        seg = res.segments[0]
        if seg.tail_zeros >= min_tail and seg.end == w.pos:
            return ctx, codes, w, seg
    pytest.fail("no segment with a long zero tail found")


def test_lookahead_failure_predicate_and_decoder():
    ctx, codes, w, seg = _find_zero_tail_field()
    T = seg.tail_zeros
    need = 22 - T                       # zero look-ahead bits that make GPAC trip
    # enough zeros after the field: the decoder meets a 0 where stuffing is due -> error
    zeros = bitarray("0" * (need + 3))
    assert lookahead_failures(w.bits + zeros, [seg])
    with pytest.raises(BitstreamError):
        decode_all(w.bits, ctx, zeros)
    # need - 1 zeros then a 1: the 1 is swallowed as stuffing, GPAC resumes one bit late
    late = bitarray("0" * need + "1" + "1" * 16)
    assert lookahead_failures(w.bits + late, [seg])
    vals, _, pos = decode_all(w.bits, ctx, late)
    assert pos == w.pos + 1
    # a 1 earlier: no trip, exact
    ok = bitarray("0" * (need - 1) + "1" + "0" * 20)
    assert not lookahead_failures(w.bits + ok, [seg])
    vals, _, pos = decode_all(w.bits, ctx, ok)
    assert pos == w.pos and vals == [c + ctx.int_offset for c in codes]
    # end of the AU right after the field: past the end reads 0 -> trips; one FF fixes it
    assert lookahead_failures(w.bits, [seg])
    used = w.pos
    assert padding_fix(w.bits, [seg], used) == (1 if (8 - used % 8) % 8 + T < 22 else None)


def test_padding_fix_cases():
    seg = PmfSegment(end=10, tail_zeros=10, window=14)
    b = bitarray("1" * 10 + "00")
    assert padding_fix(b, [seg], 12) == 1          # 2 zeros + 4 alignment zeros, then FF
    b = bitarray("1" * 10 + "0" * 14)
    assert padding_fix(b, [seg], 24) is None       # 10 + 12 zeros of syntax: nothing helps
    b = bitarray("1" * 10 + "01")
    assert padding_fix(b, [seg], 12) == 0
    assert PmfSegment(5, 22, 14).trips(bitarray("1" * 5 + "1"))   # stuffing due immediately
    assert not PmfSegment(5, 8, 14).trips(bitarray("1" * 5))      # 8 + 13 < 22


# --- (d) errors ---------------------------------------------------------------------------------

def header(n_bits, n, mode, extra=""):
    return f"{n_bits:05b}" + (f"{n:0{n_bits}b}" if n_bits else "") + f"{mode:02b}" + extra


def reader01(s):
    return BitReader(bitarray(s), what="t")


def test_error_zero_numfields():
    ctx = PmfContext(14, 4, 1, int_offset=-1)
    with pytest.raises(BitstreamError) as e:
        decode_predictive_mf(reader01(header(3, 0, 0) + "0" * 40), ctx)
    assert e.value.pos == 5 and "numFields" in str(e.value)


def test_error_comp_nbits_too_large():
    ctx = PmfContext(14, 4, 1, int_offset=-1)
    s = header(2, 3, 0, "01110" + "10000" + "0" * 60)
    with pytest.raises(BitstreamError) as e:
        decode_predictive_mf(reader01(s), ctx)
    assert e.value.pos == 9 and e.value.found == 14
    with pytest.raises(EncodeError):
        encode_predictive_mf(BitWriter(), [0, 100000, 0], PmfContext(14, 20, 1, int_offset=0),
                             0, comp_nbits=None, comp_min=None, updates={})


def test_error_intra_interval_zero():
    ctx = PmfContext(14, 4, 1, int_offset=-1)
    s = header(2, 3, 1, "00011" + "000" + "0" * 60)
    with pytest.raises(BitstreamError) as e:
        decode_predictive_mf(reader01(s), ctx)
    assert e.value.pos == 9 and "intraInterval" in str(e.value)
    with pytest.raises(EncodeError):
        encode_predictive_mf(BitWriter(), [1, 2, 3], ctx, 1, intra_interval=0)


def test_error_truncated_vector():
    d, data = load("pmf_face_mesh")
    f = d["pmf_fields"][0]
    ctx = ctx_of(f)
    for cut in (f["start_bit"] + 3, f["start_bit"] + 40, (f["start_bit"] + f["end_bit"]) // 2,
                f["end_bit"] - 40):
        r = BitReader(data, f["start_bit"], cut)
        with pytest.raises(EndOfStreamError) as e:
            decode_predictive_mf(r, ctx)
        assert e.value.pos is not None and e.value.pos <= cut


def test_error_numfields_limit_and_unsupported():
    ctx = PmfContext(14, 4, 1, int_offset=-1, max_fields=1000)
    with pytest.raises(BitstreamError) as e:
        decode_predictive_mf(reader01(header(20, 1 << 19, 0) + "0" * 40), ctx)
    assert e.value.found == 1 << 19
    with pytest.raises(UnsupportedError):
        decode_predictive_mf(reader01("0" * 64), PmfContext(9, 8, 2, (0, 0), (1, 1)))
    with pytest.raises(EncodeError):
        encode_predictive_mf(BitWriter(), [], ctx)
    with pytest.raises(EncodeError):
        encode_predictive_mf(BitWriter(), [16], ctx)       # code above 2^4 - 1


def test_mode3_decoded_as_gpac():
    """intraMode 3: only the intra value is read; the other elements stay 0 and the AA
    start/end pair consumes 2 bits."""
    ctx = PmfContext(14, 4, 1, int_offset=-1)
    s = header(2, 3, 3, "0101") + "1" * 30
    r = reader01(s)
    assert decode_predictive_mf(r, ctx) == [4, 0, 0]
    assert r.pos == len(header(2, 3, 3, "0101")) + 2


@settings(max_examples=150, deadline=None)
@given(st.binary(min_size=0, max_size=200), st.integers(0, 5), st.integers(0, 16))
def test_random_bytes_fail_cleanly(data, kind, nbits):
    ctx = make_ctx(kind, max(nbits, 1))
    ctx.max_fields = 5000
    r = BitReader(data, what="fuzz")
    t = time.perf_counter()
    try:
        vals = decode_predictive_mf(r, ctx)
        assert 1 <= len(vals) <= 5000
    except BitstreamError:
        pass
    assert time.perf_counter() - t < 2


# --- performance ---------------------------------------------------------------------------

def test_speed_10000_points():
    rng = np.random.default_rng(7)
    ctx = PmfContext(1, 12, 3, (-1.0,) * 3, (1.0,) * 3)
    pts = np.cumsum(rng.normal(0, 0.004, (10000, 3)), axis=0)
    pts = np.clip(pts - pts.mean(0), -1, 1)
    t0 = time.perf_counter()
    codes = Q.quantize_array(pts, ctx.bmin, ctx.bmax, 12)
    w = BitWriter()
    res = encode_predictive_mf(w, codes, ctx)
    t1 = time.perf_counter()
    r = BitReader(w.bits + bitarray("1" * 16))
    vals = decode_predictive_mf(r, ctx)
    t2 = time.perf_counter()
    assert res is not None and r.pos == w.pos
    assert vals == ctx.reconstruct(codes)
    assert w.pos < 10000 * 3 * 12 / 2            # well below plain coding
    assert t1 - t0 < 2.0 and t2 - t1 < 2.0, (t1 - t0, t2 - t1)


# --- full access units through the BIFS codec --------------------------------------------------

def _walk(n, out):
    from fbacodec.scene.model import Node
    if isinstance(n, Node):
        if n not in out:
            out.append(n)
            for v in n.fields.values():
                for x in (v if isinstance(v, (list, tuple)) else [v]):
                    _walk(x, out)


def _nodes(stream):
    out = []
    for au in stream.access_units:
        for c in au.commands:
            _walk(getattr(c, "root", None), out)
    return out


def _norm(vals):
    return [tuple(x) if isinstance(x, (list, tuple)) else x for x in vals]


@pytest.mark.parametrize("name", ["pmf_fdp_small", "pmf_face_mesh", "pmf_body_2000"])
def test_full_au_decode_and_reencode(name):
    """The whole AU through fbacodec.bifs.codec (which calls decode_field/encode_field): the
    predictive fields decode to GPAC's values, and with the vector's parameters the encoder
    gives GPAC's input bytes again (without the 00 byte appended to the vectors)."""
    codec = pytest.importorskip("fbacodec.bifs.codec")
    from fbacodec.bifs.config import decode_bifs_config
    d, data = load(name)
    dsi = bytes.fromhex(d["bifs_config_hex"])
    st_ = codec.decode_stream(EncodedStream.of(d["oti"], dsi, [(0, data, True)]))
    nodes = _nodes(st_)
    for f in d["pmf_fields"]:
        node = next(n for n in nodes if n.node_id == f["defid"])
        assert node.type == f["node"]
        assert _norm(node.fields[f["field"]]) == expected(f)
    enc = codec.BifsEncoder(decode_bifs_config(dsi, d["oti"]), predictive=True)
    fields = {(f["defid"], f["field"]): dict(
        intra_mode=f["mode"], intra_interval=f["interval"],
        intra_at=f["intra_at"] if f["mode"] == 2 else None, comp_nbits=f["compNbBits"],
        comp_min=f["compMin"], updates=f["updates"]) for f in d["pmf_fields"]}
    fields[("Coordinate", "point")] = False       # other Coordinates: plain, as in the vectors
    enc.pmf_options = {"fields": fields}
    out = enc.encode_au(st_.access_units[0])
    assert out == data[:-len(bytes.fromhex(d["trailing_pad_hex"]))]
    assert len(enc.pmf_segments) >= len(d["pmf_fields"])
    assert padding_fix(bits_of(out), enc.pmf_segments, d["au_bits_used"][0]) == 0


@pytest.mark.parametrize("name", ["pmf_fdp_small", "pmf_face_mesh", "pmf_body_2000"])
def test_full_au_automatic_round_trip(name):
    """Automatic parameters through the codec: decode(encode(scene)) keeps every value."""
    codec = pytest.importorskip("fbacodec.bifs.codec")
    from fbacodec.bifs.config import decode_bifs_config
    d, data = load(name)
    dsi = bytes.fromhex(d["bifs_config_hex"])
    st_ = codec.decode_stream(EncodedStream.of(d["oti"], dsi, [(0, data, True)]))
    cfg = decode_bifs_config(dsi, d["oti"])
    enc = codec.BifsEncoder(cfg, predictive=True)
    out = enc.encode_au(st_.access_units[0])
    bits = bits_of(out)
    k = padding_fix(bits, enc.pmf_segments, len(bits))
    assert k is not None
    out += b"\xff" * k
    st2 = codec.decode_stream(EncodedStream.of(d["oti"], dsi, [(0, out, True)]))
    n1, n2 = _nodes(st_), _nodes(st2)
    assert [n.type for n in n1] == [n.type for n in n2]
    for a, b in zip(n1, n2):
        for fname, v in a.fields.items():
            if isinstance(v, list) and v and not hasattr(v[0], "fields"):
                assert _norm(b.fields[fname]) == _norm(v), (a.type, fname)


def test_lookahead_past_the_end_of_the_data():
    """A field at the very end of the data: the final rewind's look-ahead reads past the end
    (skip > 0, read as 0) and the decoder still lands exactly after the field (5.4)."""
    ctx = PmfContext(5, 8, 2, (0.0, 0.0), (1.0, 1.0))
    codes = [[10, 200], [12, 190], [15, 170], [11, 160]]
    for mode, kw in ((0, {}), (2, {"intra_at": []})):
        w = BitWriter()
        res = encode_predictive_mf(w, codes, ctx, mode, **kw)
        assert not lookahead_failures(w.bits, res.segments)
        r = BitReader(w.bits)
        info = {}
        assert decode_predictive_mf(r, ctx, info) == ctx.reconstruct(codes)
        assert r.pos == w.pos and info["skip"] == res.segments[-1].window


def test_model_rescale_in_one_shared_model():
    """8,200 texture coordinates: 16,400 symbols in the one model shared by u and v, through
    the rescale at total 16383 (5.3)."""
    rng = np.random.default_rng(3)
    ctx = PmfContext(5, 12, 2, (0.0, 0.0), (1.0, 1.0))
    codes = np.clip(2048 + np.cumsum(rng.integers(-30, 31, (8200, 2)), axis=0), 0, 4095)
    w = BitWriter()
    res = encode_predictive_mf(w, codes, ctx)
    assert res.intra_mode == 0 and res.comp_nbits <= 13
    r = BitReader(w.bits + bitarray("1" * 16))
    info = {}
    assert decode_predictive_mf(r, ctx, info) == ctx.reconstruct(codes)
    assert info["codes"] == codes.tolist() and r.pos == w.pos


def test_automatic_fallback_to_intra_values():
    """Deltas spanning more than 13 bits: the encoder codes the outliers as intra values
    (intraMode 2) and keeps compNbBits <= 13 (5.5)."""
    rng = np.random.default_rng(11)
    ctx = PmfContext(1, 20, 3, (-1.0,) * 3, (1.0,) * 3)
    codes = np.clip(500000 + np.cumsum(rng.integers(-50, 51, (600, 3)), axis=0), 0, (1 << 20) - 1)
    codes[[100, 350]] = [[1000, 1000, 1000], [1040000, 3, 777777]]     # two far jumps
    w = BitWriter()
    res = encode_predictive_mf(w, codes, ctx)
    assert res.intra_mode == 2 and res.comp_nbits <= 13
    assert {100, 101, 350, 351} <= set(res.intra_at) and len(res.intra_at) < 30
    r = BitReader(w.bits + bitarray("1" * 16))
    info = {}
    assert decode_predictive_mf(r, ctx, info) == ctx.reconstruct(codes)
    assert info["intra_at"] == res.intra_at and r.pos == w.pos
    # forcing intraMode 0 with explicit parameters cannot carry these deltas
    with pytest.raises(EncodeError):
        encode_predictive_mf(BitWriter(), codes, ctx, 0, comp_nbits=None, comp_min=None,
                             updates={})
