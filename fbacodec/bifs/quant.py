"""BIFS quantisers (bifs.md §4): pure, float32-exact functions below the node/field syntax.

GPAC is built with ``Fixed`` = C ``float``, so every quantiser step is single precision.  Here
each scalar operation is rounded to float32 with :func:`f32` (an IEEE double result of one
+, -, *, / on two float32 operands rounds to the correctly rounded float32 result, so computing
in Python floats and rounding after every operation is exact).  The vectorised versions
(``*_array``) do the same operations on ``numpy.float32`` arrays and agree bit for bit.

Quantise/unquantise pairs sit side by side:

* linear floats (categories 1-8, 11, 12): :func:`quantize` / :func:`dequantize` (§4.4);
* integers (categories 13, 14): :func:`int_code` / :func:`int_value` (offset coding, §4.4);
* the predictive-MF-field reconstruction (§5.2), which is *not* :func:`dequantize`:
  :func:`pmf_dequantize` (:func:`quantize` is its encoder);
* normals and rotations (categories 9, 10, §4.6): :func:`encode_normal` / :func:`decode_normal`,
  :func:`encode_rotation` / :func:`decode_rotation`, with ``gpac_compat`` variants reproducing
  GPAC's two bugs, and :func:`gpac_would_misread_normal` / :func:`gpac_would_misread_rotation`;
* "efficient float" (§4.8): :func:`encode_efficient_float` / :func:`decode_efficient_float`.

:func:`type_on` is GPAC's ``Q_IsTypeOn`` (§4.3): which QP flag, bit count and bounds apply.
"""

from __future__ import annotations

import json
import math
import struct
from functools import lru_cache
from importlib import resources

import numpy as np

from ..errors import BitstreamError, EncodeError
from ..float32 import f32

__all__ = [
    "FLT_MAX", "FLT_EPSILON", "GF_PI", "f32",
    "quantize", "dequantize", "quantize_array", "dequantize_array",
    "pmf_dequantize", "pmf_dequantize_array",
    "int_code", "int_value", "int_code_array",
    "QP_FLAGS", "qp_defaults", "table_bound", "type_on",
    "encode_normal", "decode_normal", "encode_rotation", "decode_rotation",
    "write_normal", "read_normal", "write_rotation", "read_rotation",
    "gpac_would_misread_normal", "gpac_would_misread_rotation",
    "encode_efficient_float", "decode_efficient_float", "efficient_float_value",
]

_F = struct.Struct(">f")
_I = struct.Struct(">I")


FLT_MAX = f32(3.4028234663852886e38)
FLT_EPSILON = 2.0 ** -23
GF_PI = f32(3.1415926535898)          # GPAC's float literal 3.1415926535898f
_PI_4 = f32(GF_PI / 4)                 # GF_PI/4 (exact: division by a power of two)
_4_PI = f32(4.0 / GF_PI)               # gf_divfix(INT2FIX(4), GF_PI)
_U32_AS_FLOAT = 4294967296.0           # (float)(u32)-1, GPAC's unsigned "sign" of -1 (4.6)


def _top(nbits: int) -> int:
    return (1 << nbits) - 1


# --- linear floats, §4.4 -------------------------------------------------------------------

def quantize(v: float, mn: float, mx: float, nbits: int) -> int:
    """GPAC ``Q_Quantize``: the code of ``v`` in [mn, mx] with ``nbits`` bits (float32 steps).

    Values at or beyond the bounds give 0 / 2^N - 1.  The result is GPAC's; for N >= 25 it can
    be 2^N (2^N - 1 is not a float32), which ``u(N)`` would write as 0, like GPAC.
    """
    v = f32(v)
    mn = f32(mn)
    mx = f32(mx)
    if v != v:
        raise EncodeError("cannot quantise NaN")
    if v <= mn:
        return 0
    if v >= mx:
        return _top(nbits)
    t = f32(v - mn)
    t = f32(t * f32(_top(nbits)))
    t = f32(t / f32(mx - mn))          # mx - mn may overflow to inf: t = 0, as in GPAC
    r = f32(t + 0.5)                   # +0.5 in double, then rounded to float
    if r == math.inf:
        # (v - mn) * (2^N - 1) overflowed float32 (ranges near FLT_MAX): C's float -> s32
        # conversion gives INT_MIN, whose low N bits GPAC writes: 0
        return 0
    return int(math.floor(r))


def dequantize(q: int, mn: float, mx: float, nbits: int) -> float:
    """GPAC ``Q_InverseQuantize``: the float32 value of code ``q`` (end points exact)."""
    mn = f32(mn)
    mx = f32(mx)
    if q == 0:
        return mn
    if nbits >= 32:
        return mx
    if q == _top(nbits):
        return mx
    return f32(mn + f32(f32(f32(mx - mn) * f32(q)) / f32(_top(nbits))))


def quantize_array(values, mn, mx, nbits: int) -> np.ndarray:
    """Vectorised :func:`quantize` (bit-identical).  ``values``: shape (n,) or (n, ncomp);
    ``mn``/``mx``: scalars or per-component sequences (broadcast on the last axis).
    Returns int64 codes of the same shape."""
    v = np.asarray(values, dtype=np.float32)
    lo = np.asarray(mn, dtype=np.float32)
    hi = np.asarray(mx, dtype=np.float32)
    if np.isnan(v).any():
        raise EncodeError("cannot quantise NaN")
    top = _top(nbits)
    with np.errstate(all="ignore"):
        t = (v - lo) * np.float32(f32(top))
        t = t / (hi - lo)
        r = np.floor((t.astype(np.float64) + 0.5).astype(np.float32))
        r = np.where(np.isfinite(r), r, 0).astype(np.int64)
    r = np.where(v >= hi, top, r)
    r = np.where(v <= lo, 0, r)
    return r


def dequantize_array(codes, mn, mx, nbits: int) -> np.ndarray:
    """Vectorised :func:`dequantize` (bit-identical); float32 array."""
    q = np.asarray(codes, dtype=np.int64)
    lo = np.asarray(mn, dtype=np.float32)
    hi = np.asarray(mx, dtype=np.float32)
    if nbits >= 32:
        res = np.broadcast_to(hi, q.shape).astype(np.float32)
    else:
        with np.errstate(all="ignore"):
            res = lo + ((hi - lo) * q.astype(np.float32)) / np.float32(_top(nbits))
        res = np.where(q == _top(nbits), hi, res)
    res = np.where(q == 0, lo, res)
    return np.asarray(res, dtype=np.float32)


# --- predictive MF field reconstruction, §5.2 ----------------------------------------------

def pmf_dequantize(cur: int, bmin: float, bmax: float, nbits: int) -> float:
    """The float32 value of a predictive-MF-field component code ``cur`` (§5.2).

    Not :func:`dequantize`: the step is computed first, there are no end-point cases and no
    clamping (a predicted code outside 0..2^N-1 gives a value outside the bounds)."""
    bmin = f32(bmin)
    width = f32(f32(bmax) - bmin)
    if not width > FLT_EPSILON:
        scale = 0.0
    elif nbits > 0:
        scale = f32(width / f32(_top(nbits)))
    else:
        scale = f32(width / 2)
    return f32(bmin + f32(scale * f32(cur)))


def pmf_dequantize_array(codes, bmin, bmax, nbits: int) -> np.ndarray:
    """Vectorised :func:`pmf_dequantize`; ``bmin``/``bmax`` per component (last axis)."""
    q = np.asarray(codes, dtype=np.int64)
    lo = np.asarray(bmin, dtype=np.float32)
    width = (np.asarray(bmax, dtype=np.float32) - lo).astype(np.float32)
    with np.errstate(all="ignore"):
        if nbits > 0:
            scale = width / np.float32(f32(_top(nbits)))
        else:
            scale = width / np.float32(2)
        scale = np.where(width > np.float32(FLT_EPSILON), scale, np.float32(0)).astype(np.float32)
        return (lo + scale * q.astype(np.float32)).astype(np.float32)


# --- integers, categories 13 and 14, §4.4 --------------------------------------------------

def int_code(value: int, offset: int, nbits: int, *, truncate: bool = False) -> int:
    """The ``u(nbits)`` code of an integer with offset ``offset`` (the node table's Q min,
    truncated to int): ``value - offset``.  Out of range raises EncodeError, unless
    ``truncate`` (GPAC's encoder silently keeps the low bits, the QP14 quirk of §4.5)."""
    code = int(value) - int(offset)
    if 0 <= code < (1 << nbits):
        return code
    if truncate:
        return code & _top(nbits)
    raise EncodeError(f"integer {value} (code {code} = value - {int(offset)}) does not fit in "
                      f"{nbits} bits")


def int_value(code: int, offset: int) -> int:
    """Decoder side of :func:`int_code`: ``code + offset``."""
    return int(code) + int(offset)


def int_code_array(values, offset: int, nbits: int, *, truncate: bool = False) -> np.ndarray:
    """Vectorised :func:`int_code` (int64)."""
    c = np.asarray(values, dtype=np.int64) - int(offset)
    bad = (c < 0) | (c >= (1 << nbits))
    if bad.any():
        if truncate:
            return c & _top(nbits)
        i = int(np.argmax(bad.ravel()))
        raise EncodeError(f"integer {int(c.ravel()[i]) + int(offset)} at index {i} does not fit "
                          f"in {nbits} bits with offset {int(offset)}")
    return c


# --- QuantizationParameter and Q_IsTypeOn, §4.2/4.3 ----------------------------------------

#: category -> (QP flag field, QP nbBits field, QP min field, QP max field); None = not a QP field
QP_FLAGS = {
    1: ("position3DQuant", "position3DNbBits", "position3DMin", "position3DMax"),
    2: ("position2DQuant", "position2DNbBits", "position2DMin", "position2DMax"),
    3: ("drawOrderQuant", "drawOrderNbBits", "drawOrderMin", "drawOrderMax"),
    4: ("colorQuant", "colorNbBits", "colorMin", "colorMax"),
    5: ("textureCoordinateQuant", "textureCoordinateNbBits", "textureCoordinateMin",
        "textureCoordinateMax"),
    6: ("angleQuant", "angleNbBits", "angleMin", "angleMax"),
    7: ("scaleQuant", "scaleNbBits", "scaleMin", "scaleMax"),
    8: ("keyQuant", "keyNbBits", "keyMin", "keyMax"),
    9: ("normalQuant", "normalNbBits", None, None),
    10: ("normalQuant", "normalNbBits", None, None),   # rotations use the normal flag and bits
    11: ("sizeQuant", "sizeNbBits", "sizeMin", "sizeMax"),
    12: ("sizeQuant", "sizeNbBits", "sizeMin", "sizeMax"),
}


def table_bound(text) -> float:
    """A bound of the node tables (``bifs-node-tables.json`` quant min/max) as a float32:
    ``FIX_MIN``/``FIX_MAX`` = -/+FLT_MAX, ``(unset=0)`` = 0 (the quirk of §4.7)."""
    if isinstance(text, (int, float)):
        return f32(text)
    s = str(text).strip()
    if s in ("FIX_MIN", "-FLT_MAX"):
        return -FLT_MAX
    if s in ("FIX_MAX", "+FLT_MAX", "FLT_MAX"):
        return FLT_MAX
    if s.startswith("(unset") or s.startswith("0 (unset"):
        return 0.0
    return f32(float(s))


def _parse_default(ftype: str, text: str):
    if ftype == "SFBool":
        return text.strip().upper() == "TRUE"
    if ftype == "SFInt32":
        return int(text)
    vals = tuple(table_bound(t) for t in text.split())
    return vals[0] if ftype == "SFFloat" else vals


@lru_cache(maxsize=1)
def _qp_defaults() -> tuple:
    data = json.loads(resources.files("fbacodec").joinpath("data/bifs-node-tables.json")
                      .read_text(encoding="utf-8"))
    fields = data["nodes"]["QuantizationParameter"]["fields"]
    return tuple((f["name"], _parse_default(f["type"], f["default_text"])) for f in fields)


def qp_defaults() -> dict:
    """The 40 QuantizationParameter fields with GPAC's defaults (parsed from the node tables'
    ``default_text``): bools, ints (``*NbBits``), floats (SFFloat) and tuples (SFVec2f/3f)."""
    return dict(_qp_defaults())


def type_on(qp_fields: dict, category: int, nbits_from_table: int, node_min: float,
            node_max: float, ncomp: int):
    """GPAC ``Q_IsTypeOn`` (§4.3) for an active QP.

    ``qp_fields``: the QP node's field values by name (§6.5 names); fields missing from the
    dict take their defaults (:func:`qp_defaults`), so a partial dict (only the fields set in
    the scene) is fine.  ``nbits_from_table``: the QT13 bit count for category 13, the QP14
    count (§4.5) for category 14, ignored otherwise.  ``node_min``/``node_max``: the node
    table's bounds (floats, or the table text, see :func:`table_bound`).

    Returns ``(on, nbits, bmin, bmax)`` with per-component tuples of length ``ncomp``.  Linear
    categories intersect the node bounds with the QP bounds (per component for 1 and 2);
    9 and 10 force [0, 1]; 13 and 14 are always on with the node bounds (their ``bmin`` is
    the integer offset).  Category 15 is "on" with 0 bits (GPAC's quantisers then fail: the
    caller must refuse it); 0 and unknown categories are off.  Category 14 with 0 bits is
    non-compliant: the caller must raise (it has the stream position).
    """
    nmin = table_bound(node_min)
    nmax = table_bound(node_max)
    bmin = [nmin] * ncomp
    bmax = [nmax] * ncomp
    if category in (13, 14):
        return True, int(nbits_from_table), tuple(bmin), tuple(bmax)
    if category == 15:
        return True, 0, tuple(bmin), tuple(bmax)
    info = QP_FLAGS.get(category)
    if info is None:
        return False, 0, tuple(bmin), tuple(bmax)
    flag, nb_name, min_name, max_name = info

    def get(name):
        if name in qp_fields:
            return qp_fields[name]
        return dict(_qp_defaults())[name]

    if not get(flag):
        return False, 0, tuple(bmin), tuple(bmax)
    nbits = int(get(nb_name))
    if min_name is None:                      # normals and rotations: bounds forced to [0, 1]
        return True, nbits, (0.0,) * ncomp, (1.0,) * ncomp
    qmin = get(min_name)
    qmax = get(max_name)
    for c in range(ncomp):
        lo = qmin[min(c, len(qmin) - 1)] if isinstance(qmin, (tuple, list)) else qmin
        hi = qmax[min(c, len(qmax) - 1)] if isinstance(qmax, (tuple, list)) else qmax
        bmin[c] = max(nmin, f32(lo))
        bmax[c] = min(nmax, f32(hi))
    return True, nbits, tuple(bmin), tuple(bmax)


# --- normals and rotations, §4.6 -----------------------------------------------------------

def _check_sphere_bits(nbits: int, exc=EncodeError):
    if not 1 <= nbits <= 32:
        raise exc(f"normal/rotation quantisation needs 1..32 bits, got {nbits}")


def _sphere_encode(comp, nbits: int, ndim: int, gpac_compat: bool):
    """``Q_EncCoordOnUnitSphere`` on a unit vector of ``ndim`` = K+1 float32 components.
    Returns (orient, codes) (K codes)."""
    orient = 0
    best = -math.inf
    for i, x in enumerate(comp):              # first maximum wins (strict >)
        if abs(x) > best:
            best = abs(x)
            orient = i
    if not comp[orient] or not math.isfinite(comp[orient]):
        raise EncodeError(f"cannot quantise {tuple(comp)} on the unit sphere: no finite largest "
                          f"component")
    half = 1 << (nbits - 1)
    codes = []
    for i in range(ndim - 1):
        other = comp[(orient + i + 1) % ndim]
        if gpac_compat:                      # GPAC's swapped atan2: |v| >= 1 for every component
            v = f32(_4_PI * f32(math.atan2(comp[orient], other)))
        else:
            v = f32(_4_PI * f32(math.atan(f32(other / comp[orient]))))
        q = quantize(abs(v), 0.0, 1.0, nbits - 1)
        codes.append(half + q if v >= 0 else half - q)
    return orient, tuple(codes)


def _sphere_decode(orient: int, codes, nbits: int, ndim: int, direction: int, gpac_compat: bool):
    """``Q_DecCoordOnUnitSphere``: K codes -> the K+1 float32 components."""
    half = 1 << (nbits - 1)
    tang = []
    delta = 1.0
    for c in codes:
        s = int(c) - half
        mag = dequantize(abs(s), 0.0, 1.0, nbits - 1)
        if s >= 0:
            m = mag
        elif gpac_compat:                    # GPAC's unsigned sign: (float)(u32)-1 * value
            m = f32(_U32_AS_FLOAT * mag)
        else:
            m = -mag
        t = f32(math.tan(f32(_PI_4 * m)))
        tang.append(t)
        delta = f32(delta + f32(t * t))
    delta = f32(direction / f32(math.sqrt(delta)))
    out = [0.0] * ndim
    out[orient % ndim] = delta
    for i, t in enumerate(tang):
        out[(orient + i + 1) % ndim] = f32(t * delta)
    return out


def _unit_scaled(v):
    """``v`` divided by its largest magnitude (same direction, components in [-1, 1]), for the
    vectors whose float32 length over- or underflows (a component of 1e20 or 1e-30); None when
    that magnitude is 0, infinite or NaN."""
    m = max(abs(f32(c)) for c in v)
    if not 0 < m < math.inf:
        return None
    return [f32(f32(c) / m) for c in v]


def _normalise3(v):
    x, y, z = (f32(c) for c in v)
    ln = f32(math.sqrt(f32(f32(f32(x * x) + f32(y * y)) + f32(z * z))))
    if ln == 0 or ln != ln:
        return None
    return (f32(x / ln), f32(y / ln), f32(z / ln))


def encode_normal(v, nbits: int, *, gpac_compat: bool = False):
    """Category 9 (§4.6): a normal (x, y, z) -> ``(dir_bit, orient, (c0, c1))``.

    ``gpac_compat=False``: the spec-consistent encoder (plain arctangent of the ratio);
    ``True``: GPAC's encoder (swapped atan2: every tangent coded as an extreme value)."""
    _check_sphere_bits(nbits)
    n = _normalise3(v)
    if n is None or not any(n):              # the float32 length over- or underflowed
        n = _normalise3(_unit_scaled(v)) if _unit_scaled(v) else None
    if n is None or not any(n) or not all(math.isfinite(c) for c in n):
        raise EncodeError(f"cannot quantise the normal {tuple(v)}: zero length, infinite or NaN")
    orient, codes = _sphere_encode(n, nbits, 3, gpac_compat)
    dir_bit = 0 if n[orient] > 0 else 1
    return dir_bit, orient, codes


def decode_normal(dir_bit: int, orient: int, codes, nbits: int, *, gpac_compat: bool = False):
    """Inverse of :func:`encode_normal`: -> (x, y, z) float32, normalised (``gf_vec_norm``).
    ``gpac_compat=True`` reproduces GPAC's decoder (unsigned sign: negative tangents garbage).
    ``orient`` 3 is non-compliant (BitstreamError without position)."""
    _check_sphere_bits(nbits, BitstreamError)
    if not 0 <= orient <= 2:
        raise BitstreamError("normal orientation 3 is not allowed", expected="0..2", found=orient)
    out = _sphere_decode(orient, codes, nbits, 3, -1 if dir_bit else 1, gpac_compat)
    n = _normalise3(out)
    return tuple(out) if n is None else n


def _quaternion(r):
    x, y, z, angle = (f32(c) for c in r)
    ln = f32(math.sqrt(f32(f32(f32(x * x) + f32(y * y)) + f32(z * z))))
    if ln == math.inf and _unit_scaled((x, y, z)):      # an axis component of 1e20
        x, y, z = _unit_scaled((x, y, z))
        ln = f32(math.sqrt(f32(f32(f32(x * x) + f32(y * y)) + f32(z * z))))
    if ln == 0 or ln != ln:
        x, y, z = 0.0, 0.0, 1.0
    elif ln != 1.0:
        x, y, z = f32(x / ln), f32(y / ln), f32(z / ln)
    half = f32(angle / 2)
    s = f32(math.sin(half))
    return [f32(math.cos(half)), f32(x * s), f32(y * s), f32(z * s)]


def encode_rotation(r, nbits: int, *, gpac_compat: bool = False):
    """Category 10 (§4.6): a rotation (axis x, y, z, angle) -> ``(orient, (c0, c1, c2))`` of
    its unit quaternion (cos(a/2), axis*sin(a/2)).  The spec-consistent encoder negates a
    quaternion whose largest component is negative (same rotation; no sign bit);
    ``gpac_compat=True`` is GPAC's encoder (swapped atan2, no negation)."""
    _check_sphere_bits(nbits)
    q = _quaternion(r)
    if any(c != c for c in q):
        raise EncodeError(f"cannot quantise the rotation {tuple(r)}: NaN")
    if not gpac_compat:
        orient = max(range(4), key=lambda i: (abs(q[i]), -i))
        if q[orient] < 0:
            q = [-c for c in q]
    return _sphere_encode(q, nbits, 4, gpac_compat)


def decode_rotation(orient: int, codes, nbits: int, *, gpac_compat: bool = False):
    """Inverse of :func:`encode_rotation`: -> (x, y, z, angle) float32."""
    _check_sphere_bits(nbits, BitstreamError)
    out = _sphere_decode(orient, codes, nbits, 4, 1, gpac_compat)
    c0 = max(-1.0, min(1.0, out[0]))
    angle = f32(2 * f32(math.acos(c0)))
    s = f32(math.sin(f32(angle / 2)))
    if abs(s) <= FLT_EPSILON:
        return (0.0, 0.0, 1.0, angle)
    return (f32(out[1] / s), f32(out[2] / s), f32(out[3] / s), angle)


def write_normal(writer, v, nbits: int, *, gpac_compat: bool = False) -> None:
    """Write a category-9 value: dirBit u(1), orient u(2), 2 x u(nbits)."""
    dir_bit, orient, codes = encode_normal(v, nbits, gpac_compat=gpac_compat)
    writer.write(dir_bit, 1)
    writer.write(orient, 2)
    for c in codes:
        writer.write(c, nbits)


def read_normal(reader, nbits: int, *, gpac_compat: bool = False):
    pos = reader.pos
    dir_bit = reader.read(1, "normal dirBit")
    orient = reader.read(2, "normal orientation")
    codes = [reader.read(nbits, "normal component") for _ in range(2)]
    try:
        return decode_normal(dir_bit, orient, codes, nbits, gpac_compat=gpac_compat)
    except BitstreamError as e:
        raise reader.error(e.message, pos=pos, expected=e.expected, found=e.found) from None


def write_rotation(writer, r, nbits: int, *, gpac_compat: bool = False) -> None:
    """Write a category-10 value: orient u(2), 3 x u(nbits)."""
    orient, codes = encode_rotation(r, nbits, gpac_compat=gpac_compat)
    writer.write(orient, 2)
    for c in codes:
        writer.write(c, nbits)


def read_rotation(reader, nbits: int, *, gpac_compat: bool = False):
    pos = reader.pos
    orient = reader.read(2, "rotation orientation")
    codes = [reader.read(nbits, "rotation component") for _ in range(3)]
    try:
        return decode_rotation(orient, codes, nbits, gpac_compat=gpac_compat)
    except BitstreamError as e:
        raise reader.error(e.message, pos=pos, expected=e.expected, found=e.found) from None


def gpac_would_misread_normal(v, nbits: int) -> bool:
    """True if GPAC's decoder would not decode the spec-consistent coding of normal ``v`` as
    the spec does: some tangent code is below 2^(N-1) (a negative tangent, which GPAC's
    unsigned sign turns into garbage).  The encoder should refuse such values unless asked
    for GPAC-compatible output."""
    _, _, codes = encode_normal(v, nbits)
    return any(c < (1 << (nbits - 1)) for c in codes)


def gpac_would_misread_rotation(r, nbits: int) -> bool:
    """As :func:`gpac_would_misread_normal`, for a rotation (category 10)."""
    _, codes = encode_rotation(r, nbits)
    return any(c < (1 << (nbits - 1)) for c in codes)


# --- "efficient float", §4.8 ---------------------------------------------------------------

def encode_efficient_float(writer, v: float) -> None:
    """Write a non-quantised float with QP.useEfficientCoding (``gf_bifs_enc_mantissa_float``).
    The low 9 mantissa bits are lost (see :func:`efficient_float_value`); -0.0 is coded as 0."""
    v = f32(v)
    if v == 0:
        writer.write(0, 4)
        return
    b = _I.unpack(_F.pack(v))[0]
    sign = b >> 31
    mant = (b & 0x7FFFFF) >> 9
    e = ((b >> 23) & 0xFF) - 127
    if e == 128:
        raise EncodeError(f"efficient float coding cannot carry {v} (infinite or NaN)")
    exp_sign = 0
    if e == 0:
        exp_len = 0
        ex = 0
    else:
        exp_sign = 1 if e < 0 else 0
        e = abs(e)
        p = e.bit_length() - 1
        exp_len = p + 1
        ex = e - (1 << p)
    nb = mant.bit_length()
    writer.write(nb + 1, 4)
    writer.write(exp_len, 3)
    writer.write(sign, 1)
    writer.write(mant, nb)
    if exp_len:
        writer.write(exp_sign, 1)
        writer.write(ex, exp_len - 1)


def decode_efficient_float(reader) -> float:
    """Read a float written by :func:`encode_efficient_float` (``gf_bifs_dec_mantissa_float``)."""
    mant_len = reader.read(4, "efficient float mantissa length")
    if mant_len == 0:
        return 0.0
    exp_len = reader.read(3, "efficient float exponent length")
    sign = reader.read(1, "efficient float sign")
    mant = reader.read(mant_len - 1, "efficient float mantissa")
    e = 127
    if exp_len > 0:
        exp_sign = reader.read(1, "efficient float exponent sign")
        ex = reader.read(exp_len - 1, "efficient float exponent")
        e += (1 - 2 * exp_sign) * ((1 << (exp_len - 1)) + ex)
    bits = (sign << 31) | ((e & 0xFF) << 23) | ((mant << 9) & 0x7FFFFF)
    return _F.unpack(_I.pack(bits))[0]


def efficient_float_value(v: float) -> float:
    """The float32 a decoder reconstructs from :func:`encode_efficient_float` of ``v``."""
    v = f32(v)
    if v == 0:
        return 0.0
    b = _I.unpack(_F.pack(v))[0] & ~0x1FF
    return _F.unpack(_I.pack(b))[0]
