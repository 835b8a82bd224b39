"""BIFS quantisers (bifs.md §4, §5.2 reconstruction): float32-exact formulas, vectors, QP rules."""

from __future__ import annotations

from paths import SHARED
import json
import math
import struct
import time
from pathlib import Path

import numpy as np
import pytest
from bitarray import bitarray
from hypothesis import given, settings, strategies as st

from fbacodec.bits import BitReader, BitWriter
from fbacodec.errors import BitstreamError, EncodeError
from fbacodec.bifs import quant as Q

PMF = SHARED / "vectors" / "gpac-pmf"
GPAC = SHARED / "vectors" / "gpac"


def need(p: Path) -> Path:
    if not p.exists():
        pytest.skip(f"reference vector {p} not available")
    return p


def f32s(x):
    return struct.unpack(">f", struct.pack(">f", x))[0]


floats32 = st.floats(width=32, allow_nan=False, allow_infinity=False)


# --- §4.4 linear formulas ----------------------------------------------------------------

def test_quantize_formula_and_end_points():
    # pmf_fdp_small inputs (position3D 10 bits in [-2, 2]): 0.5 -> 639.375 -> 639, -0.25 -> 448
    assert Q.quantize(0.5, -2, 2, 10) == 639
    assert Q.quantize(-0.25, -2, 2, 10) == 448
    assert Q.quantize(1.999, -2, 2, 10) == 1023
    assert Q.quantize(-2, -2, 2, 10) == 0 and Q.quantize(-7, -2, 2, 10) == 0
    assert Q.quantize(2, -2, 2, 10) == 1023 and Q.quantize(1e30, -2, 2, 10) == 1023
    assert Q.quantize(math.inf, 0, 1, 8) == 255 and Q.quantize(-math.inf, 0, 1, 8) == 0
    # the +0.5 is added in double then rounded to float32: with N = 1 over [0, 1], t = v;
    # v = 0.5 - 2^-25 gives 1 - 2^-25 in double, a tie that rounds to 1.0 in float32
    t = f32s(0.5 - 2.0 ** -25)
    assert t == 0.5 - 2.0 ** -25 and math.floor(t + 0.5) == 0
    assert Q.quantize(t, 0.0, 1.0, 1) == 1
    assert Q.quantize_array([t], 0.0, 1.0, 1).tolist() == [1]
    assert Q.quantize(f32s(0.5 - 2.0 ** -24), 0.0, 1.0, 1) == 0
    with pytest.raises(EncodeError):
        Q.quantize(math.nan, 0, 1, 8)


def test_dequantize_end_points():
    assert Q.dequantize(0, -2, 2, 10) == -2.0
    assert Q.dequantize(1023, -2, 2, 10) == 2.0
    assert Q.dequantize(5, -0.2, 0.9, 32) == f32s(0.9)        # N >= 32: max
    assert Q.dequantize(0, -0.2, 0.9, 32) == f32s(-0.2)
    # the two formulas differ (bifs.md 5.2): N = 6 over [0, 1], code 6
    assert Q.dequantize(6, 0, 1, 6) == f32s(0.0952381)
    assert Q.pmf_dequantize(6, 0, 1, 6) == f32s(0.095238104)
    assert Q.dequantize(6, 0, 1, 6) != Q.pmf_dequantize(6, 0, 1, 6)
    # N = 8 over [-1, 1], code 126: -0.0117647 (4.4) vs -0.0117646 (5.2) at 6 digits
    assert f"{Q.dequantize(126, -1, 1, 8):.6g}" == "-0.0117647"
    assert f"{Q.pmf_dequantize(126, -1, 1, 8):.6g}" == "-0.0117646"


def test_pmf_dequantize_top_code_and_no_clamping():
    assert Q.pmf_dequantize(1023, -0.2, 0.9, 10) == f32s(0.90000004)
    assert Q.pmf_dequantize(1023, -3.1, 3.3, 10) == f32s(3.2999997)
    assert Q.pmf_dequantize(1023, -1, 1, 10) == 1.0
    assert Q.pmf_dequantize(255, 0, 1, 8) == 1.0
    # no clamping: codes outside 0..2^N-1 give values outside the bounds
    assert Q.pmf_dequantize(-1, 0, 1, 8) < 0 and Q.pmf_dequantize(300, 0, 1, 8) > 1
    # width <= FLT_EPSILON: scale 0; N = 0: width / 2
    assert Q.pmf_dequantize(77, 0.5, 0.5, 8) == 0.5
    assert Q.pmf_dequantize(1, 0.0, 1.0, 0) == 0.5


@pytest.mark.parametrize("name", ["pmf_fdp_small", "pmf_face_mesh", "pmf_body_2000"])
def test_vectors_quantize_and_reconstruct(name):
    """The encoder inputs quantise (4.4) to the vectors' qvals; the qvals reconstruct (5.2) to
    the float32 values GPAC decoded (``expect``); scalar and array versions agree."""
    d = json.loads(need(PMF / f"{name}.json").read_text())
    for f in d["pmf_fields"]:
        n, N = f["ncomp"], f["N"]
        if f["ioff"] is None:
            inp = np.array(f["input"], dtype=np.float64).reshape(-1, n)
            qv = np.array(f["qvals"]).reshape(-1, n)
            lo, hi = f["bmin"][:n], f["bmax"][:n]
            q = Q.quantize_array(inp, lo, hi, N)
            assert (q == qv).all()
            assert [Q.quantize(x, lo[c], hi[c], N) for x, c in zip(inp[:50].ravel(),
                    list(range(n)) * 50)] == qv[:50].ravel().tolist()
            rec = Q.pmf_dequantize_array(qv, lo, hi, N)
            exp = np.array(f["expect"], dtype=np.float32).reshape(-1, n)
            assert rec.tobytes() == exp.tobytes()
            assert [Q.pmf_dequantize(int(x), lo[c], hi[c], N) for x, c in
                    zip(qv[:50].ravel(), list(range(n)) * 50)] == exp[:50].ravel().tolist()
        else:
            vals = [v if isinstance(v, int) else v[0] for v in f["input"]]
            codes = Q.int_code_array(vals, f["ioff"], N)
            assert codes.tolist() == [q[0] if isinstance(q, list) else q for q in f["qvals"]]
            assert [Q.int_value(c, f["ioff"]) for c in codes] == f["expect"]


@settings(max_examples=300, deadline=None)
@given(st.lists(floats32, min_size=1, max_size=40), floats32, floats32,
       st.integers(0, 31))
def test_quantize_array_matches_scalar(vals, a, b, nbits):
    mn, mx = min(a, b), max(a, b)
    arr = Q.quantize_array(vals, mn, mx, nbits)
    assert arr.tolist() == [Q.quantize(v, mn, mx, nbits) for v in vals]


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 32), floats32, floats32, st.data())
def test_dequantize_array_matches_scalar(nbits, a, b, data):
    mn, mx = min(a, b), max(a, b)
    codes = data.draw(st.lists(st.integers(0, (1 << nbits) - 1), min_size=1, max_size=40))
    arr = Q.dequantize_array(codes, mn, mx, nbits)
    exp = [Q.dequantize(c, mn, mx, nbits) for c in codes]
    assert arr.tobytes() == np.array(exp, dtype=np.float32).tobytes()
    pm = Q.pmf_dequantize_array(codes, mn, mx, nbits)
    assert pm.tobytes() == np.array([Q.pmf_dequantize(c, mn, mx, nbits) for c in codes],
                                    dtype=np.float32).tobytes()


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 24), st.floats(-1000, 1000, width=32), st.floats(0.0009765625, 1000, width=32),
       st.data())
def test_quantize_step(nbits, mn, width, data):
    """Round trip error of 4.4 is at most half a step (plus float32 slack)."""
    mx = Q.f32(mn + width)
    if not mx > mn:
        return
    v = data.draw(st.floats(mn, mx, width=32))
    q = Q.quantize(v, mn, mx, nbits)
    assert 0 <= q <= (1 << nbits) - 1
    step = (mx - mn) / ((1 << nbits) - 1)
    assert abs(Q.dequantize(q, mn, mx, nbits) - v) <= step / 2 + 4e-7 * max(1, abs(mn), abs(mx))


def test_array_speed_10000_vertices():
    rng = np.random.default_rng(1)
    pts = rng.uniform(-1.2, 1.2, (10000, 3)).astype(np.float32)
    t = time.perf_counter()
    q = Q.quantize_array(pts, (-1, -1, -1), (1, 1, 1), 12)
    r = Q.dequantize_array(q, (-1, -1, -1), (1, 1, 1), 12)
    p = Q.pmf_dequantize_array(q, (-1, -1, -1), (1, 1, 1), 12)
    dt = time.perf_counter() - t
    assert q.shape == (10000, 3) and r.dtype == np.float32 and p.shape == (10000, 3)
    assert dt < 0.05, dt
    assert q[0].tolist() == [Q.quantize(float(x), -1, 1, 12) for x in pts[0]]


# --- integers ----------------------------------------------------------------------------

def test_int_offset_coding():
    assert Q.int_code(-1, -1, 7) == 0 and Q.int_value(0, -1) == -1      # FIT.FAPs
    assert Q.int_code(4, -1, 6) == 5 and Q.int_value(5, -1) == 4        # coordIndex k -> k+1
    with pytest.raises(EncodeError):
        Q.int_code(4, -1, 2)
    assert Q.int_code(4, 0, 2, truncate=True) == 0                     # GPAC's silent truncation
    assert Q.int_code_array([0, 1, 4, -1], 0, 2, truncate=True).tolist() == [0, 1, 0, 3]
    with pytest.raises(EncodeError):
        Q.int_code_array([0, 1, 4, -1], -1, 2)


# --- §4.3 type_on --------------------------------------------------------------------------

def test_qp_defaults():
    d = Q.qp_defaults()
    assert len(d) == 40
    assert d["colorQuant"] and d["normalQuant"] and not d["position3DQuant"]
    assert d["position3DNbBits"] == 16 and d["normalNbBits"] == 8
    assert d["position3DMin"] == (-Q.FLT_MAX,) * 3 and d["position2DMax"] == (Q.FLT_MAX,) * 2
    assert d["angleMax"] == f32s(6.2831853) and d["keyMax"] == 1.0


def test_type_on():
    qp = {"position3DQuant": True, "position3DMin": (-2, -1, -3), "position3DMax": (2, 5, 3),
          "position3DNbBits": 10, "normalQuant": False}
    assert Q.type_on(qp, 1, 0, "FIX_MIN", "FIX_MAX", 3) == (True, 10, (-2, -1, -3), (2, 5, 3))
    # node bounds intersect per component
    assert Q.type_on(qp, 1, 0, -1.5, 4, 3) == (True, 10, (-1.5, -1, -1.5), (2, 4, 3))
    # colour on by default, 8 bits, [0,1]
    assert Q.type_on(qp, 4, 0, 0, 1, 3) == (True, 8, (0.0,) * 3, (1.0,) * 3)
    # normals/rotations follow normalQuant and force [0, 1]
    assert Q.type_on(qp, 9, 0, 0, 0, 3)[0] is False
    assert Q.type_on({}, 10, 0, "(unset=0)", "(unset=0)", 4) == (True, 8, (0.0,) * 4, (1.0,) * 4)
    assert Q.type_on({"normalNbBits": 5}, 9, 0, 0, 0, 3)[:2] == (True, 5)
    # 13 and 14: always on with the table / QP14 count, node bounds (offset)
    assert Q.type_on({"colorQuant": False}, 13, 7, -1, 68, 1) == (True, 7, (-1.0,), (68.0,))
    assert Q.type_on({}, 14, 6, -1, "FIX_MAX", 1) == (True, 6, (-1.0,), (Q.FLT_MAX,))
    assert Q.type_on({}, 0, 5, 0, 1, 1)[0] is False
    assert Q.type_on({}, 15, 5, 0, 1, 1)[:2] == (True, 0)
    # position3D off by default; unset bounds (4.7) collapse
    assert Q.type_on({}, 1, 0, 0, 0, 3)[0] is False
    assert Q.type_on(qp, 1, 0, "(unset=0)", "(unset=0)", 3) == (True, 10, (0.0,) * 3, (0.0,) * 3)
    assert Q.type_on({"scaleQuant": True}, 7, 0, 0, "FIX_MAX", 3) == (True, 8, (0.0,) * 3,
                                                                          (Q.FLT_MAX,) * 3)
    # 2D positions: two components
    assert Q.type_on({"position2DQuant": True, "position2DMin": (0, -1)}, 2, 0, "FIX_MIN",
                     "FIX_MAX", 2) == (True, 16, (0.0, -1.0), (Q.FLT_MAX,) * 2)


# --- §4.6 normals and rotations ------------------------------------------------------------

def _au_bits(p: Path) -> BitReader:
    return BitReader(need(p).read_bytes(), what="qp_normals AU 0")


def test_qp_normals_vector_gpac_compat():
    """GPAC's bytes (qp_normals, normalNbBits 8): our gpac_compat encoder writes exactly GPAC's
    bits, and our gpac_compat decoder reads them as GPAC's decode (qp_normals_dec.bt).
    Offsets: the three Normal.vector elements (list-coded: an endFlag before each) at bits
    374, 394, 414; Transform.rotation at 462."""
    data = need(GPAC / "qp_normals.au0.bifs").read_bytes()
    bits = bitarray(endian="big")
    bits.frombytes(data)
    expect_normals = ["0.57735 0.57735 0.57735", "0.57735 0.57735 0.57735",
                      "0.346453 -0.871746 0.346453"]
    for pos, v, exp in zip((374, 394, 414), [(0, 0, 1), (0.6, 0, 0.8), (0, -1, 0)],
                           expect_normals):
        assert bits[pos - 1] == 0                      # list endFlag 0 before each element
        w = BitWriter()
        Q.write_normal(w, v, 8, gpac_compat=True)
        assert w.bits == bits[pos:pos + 19]
        r = BitReader(data, pos)
        got = Q.read_normal(r, 8, gpac_compat=True)
        assert r.pos == pos + 19
        assert " ".join(f"{x:.6g}" for x in got) == exp
    assert bits[433] == 1                             # end of the list
    w = BitWriter()
    Q.write_rotation(w, (0, 1, 0, 0.5), 8, gpac_compat=True)
    assert w.bits == bits[462:462 + 26]
    got = Q.read_rotation(BitReader(data, 462), 8, gpac_compat=True)
    assert " ".join(f"{x:.6g}" for x in got) == "0.57735 0.57735 0.57735 2.0944"
    # the correct coder differs from GPAC on these (this is the bug)
    assert Q.encode_normal((0.6, 0, 0.8), 8) != Q.encode_normal((0.6, 0, 0.8), 8,
                                                                gpac_compat=True)


def test_normal_correct_coder_examples():
    assert Q.encode_normal((0, 0, 1), 8) == (0, 2, (128, 128))
    d, o, c = Q.encode_normal((0.6, 0, 0.8), 8)
    assert (d, o) == (0, 2)
    x, y, z = Q.decode_normal(d, o, c, 8)
    assert abs(x - 0.6) < 0.01 and y == 0 and abs(z - 0.8) < 0.01
    assert Q.encode_normal((0, -1, 0), 8)[:2] == (1, 1)
    assert Q.decode_normal(*Q.encode_normal((0, -1, 0), 8), 8)[1] == -1.0
    # negative tangent: the correct coding is misread by GPAC's decoder
    v = (-0.6, 0, 0.8)
    assert Q.gpac_would_misread_normal(v, 8)
    dec_ok = Q.decode_normal(*Q.encode_normal(v, 8), 8)
    dec_gpac = Q.decode_normal(*Q.encode_normal(v, 8), 8, gpac_compat=True)
    assert abs(dec_ok[0] + 0.6) < 0.01 and abs(dec_gpac[0] + 0.6) > 0.05
    assert not Q.gpac_would_misread_normal((0.6, 0, 0.8), 8)
    with pytest.raises(EncodeError):
        Q.encode_normal((0, 0, 0), 8)
    with pytest.raises(BitstreamError):
        Q.decode_normal(0, 3, (1, 1), 8)
    with pytest.raises(BitstreamError) as e:
        Q.read_normal(BitReader(bytes([0b01100000, 0, 0])), 8)
    assert e.value.pos == 0


unit = st.floats(-1, 1, width=32)


@settings(max_examples=300, deadline=None)
@given(unit, unit, unit, st.integers(6, 20))
def test_normal_round_trip(x, y, z, nbits):
    if x * x + y * y + z * z < 1e-6:
        return
    ln = math.sqrt(x * x + y * y + z * z)
    n = (x / ln, y / ln, z / ln)
    d, o, c = Q.encode_normal(n, nbits)
    assert all(0 <= ci < (1 << nbits) for ci in c) and 0 <= o <= 2
    got = Q.decode_normal(d, o, c, nbits)
    tol = 3.0 / (1 << (nbits - 1)) + 1e-5
    assert max(abs(a - b) for a, b in zip(got, n)) <= tol
    if not Q.gpac_would_misread_normal(n, nbits):
        assert Q.decode_normal(d, o, c, nbits, gpac_compat=True) == got


@settings(max_examples=300, deadline=None)
@given(unit, unit, unit, st.floats(0, 6.25, width=32), st.integers(8, 20))
def test_rotation_round_trip(x, y, z, angle, nbits):
    if x * x + y * y + z * z < 1e-4:
        return
    o, c = Q.encode_rotation((x, y, z, angle), nbits)
    got = Q.decode_rotation(o, c, nbits)
    # compare as quaternions (q and -q are the same rotation)
    def quat(r):
        ax = np.array(r[:3], dtype=float)
        ax /= np.linalg.norm(ax)
        return np.concatenate([[math.cos(r[3] / 2)], ax * math.sin(r[3] / 2)])
    q1, q2 = quat((x, y, z, angle)), quat(got)
    err = min(np.abs(q1 - q2).max(), np.abs(q1 + q2).max())
    # the float32 reconstruction angle = 2 acos(q0) (§4.6, as GPAC) cannot resolve half-angles
    # below sqrt(2 * 2^-24) ~ 3.5e-4: q0 within one float32 ulp of 1 reads as angle 0
    # (hypothesis found angle 7.7e-4 at nbits 15 coming back as 0)
    acos_floor = math.sqrt(2 * 2.0 ** -24)
    assert err <= 4.0 / (1 << (nbits - 1)) + 1e-4 + acos_floor


# --- §4.8 efficient float ------------------------------------------------------------------

def test_efficient_float_bits():
    w = BitWriter()
    Q.encode_efficient_float(w, 0.0)
    assert w.to01() == "0000"
    w = BitWriter()
    Q.encode_efficient_float(w, 1.0)        # E = 0, mantissa 0: mantLen 1, expLen 0, sign 0
    assert w.to01() == "0001" + "000" + "0"
    w = BitWriter()
    Q.encode_efficient_float(w, -3.0)       # 1.5 * 2^1: mant 0x2000 (14 bits), E = 1
    assert w.to01() == "1111" + "001" + "1" + "10000000000000" + "0"
    assert Q.decode_efficient_float(BitReader(w.bits)) == -3.0
    w = BitWriter()
    Q.encode_efficient_float(w, 0.25)       # E = -2: expLen 2, expSign 1, ex 0
    assert w.to01() == "0001" + "010" + "0" + "1" + "0"
    with pytest.raises(EncodeError):
        Q.encode_efficient_float(BitWriter(), math.inf)


@settings(max_examples=500, deadline=None)
@given(floats32)
def test_efficient_float_round_trip(v):
    w = BitWriter()
    Q.encode_efficient_float(w, v)
    r = BitReader(w.bits)
    got = Q.decode_efficient_float(r)
    assert r.pos == len(w.bits)
    exp = Q.efficient_float_value(v)
    assert struct.pack(">f", got) == struct.pack(">f", exp)
    if v != 0:
        assert abs(got - v) <= abs(v) * 2.0 ** -14 or abs(v) < 1e-37
