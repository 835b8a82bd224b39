"""float32 rounding and printing, once for every layer (BIFS stores every scene float as an
IEEE float32, as GPAC does).

* :func:`f32`: the nearest float32, as a Python float; beyond FLT_MAX it overflows to +-inf
  (what float32 arithmetic gives: the quantisers use it);
* :func:`to_float32`: the same, but a finite value beyond FLT_MAX raises OverflowError (what a
  reader of a text scene must refuse: 1e39 is not a float32);
* :func:`format_float32`: the shortest ``%g`` text that reads back to the same float32;
  :func:`format_float32_array` the same text for a whole array at once (BT and scene JSON).
"""

from __future__ import annotations

import math
import struct

import numpy as np

from .errors import EncodeError

__all__ = ["f32", "to_float32", "format_float32", "format_float32_array"]

_F = struct.Struct(">f")


def to_float32(v: float) -> float:
    """``v`` rounded to the nearest float32; OverflowError beyond FLT_MAX (NaN and infinities
    pass through)."""
    if math.isnan(v) or math.isinf(v):
        return v
    return _F.unpack(_F.pack(v))[0]


def f32(x: float) -> float:
    """``x`` rounded to the nearest float32 (as a Python float); overflow gives +-inf."""
    try:
        return _F.unpack(_F.pack(x))[0]
    except OverflowError:
        return math.copysign(math.inf, x)


def format_float32(v: float) -> str:
    """The shortest ``%g`` text that reads back to the same float32 as ``v`` (EncodeError for
    NaN and infinities, which a scene text cannot hold)."""
    f = to_float32(v)
    if math.isnan(f) or math.isinf(f):
        raise EncodeError(f"cannot write {v!r} as a BIFS float")
    for p in range(1, 10):
        s = "%.*g" % (p, f)
        try:
            if to_float32(float(s)) == f:
                return s
        except OverflowError:       # a short rounding of a value near FLT_MAX overflows
            continue
    return "%.9g" % f        # not reached: 9 digits always identify a float32


# Vectorised format_float32: the precision p that format_float32's loop would stop at, found for a
# whole array at once.  For 1e-4 <= |f| < 1e10 the decimal rounding of a float32 f to p <= 9
# digits is computed exactly in float64 / int64 (f * 10^n is exact for n <= 12; above 10^p, f is a
# multiple of 2^-24 and the quotient is taken in integers), and the rounded decimal converts back
# to the same double that float() of its "%.{p}g" text gives (one correctly rounded operation), so
# the test "reads back to f" is the loop's own.  Other values (tiny, huge) take the loop.
_DECADES = 10.0 ** np.arange(-4, 11)          # 1e-4 .. 1e10 (their comparisons with float32 are exact)
_P10 = np.array([10 ** k for k in range(19)], dtype=np.int64)
_G_PIECES = {sep: [f"%.{p}g{sep}" for p in range(10)] + [f"%s{sep}"] for sep in (" ", ", ", "")}


def _float32_precisions(a: np.ndarray) -> np.ndarray:
    """For float32 array ``a`` (finite): the precision format_float32 uses for each value, 0 where
    the value needs the per-value loop."""
    d = np.abs(a.astype(np.float64))
    prec = np.zeros(len(a), np.int8)
    prec[d == 0] = 1
    x = np.searchsorted(_DECADES, d, side="right") - 5        # decimal exponent of d
    todo = np.nonzero((d >= 1e-4) & (d < 1e10))[0]
    target = np.abs(a)
    for p in range(1, 10):
        if not len(todo):
            break
        dv, xv = d[todo], x[todo]
        n = p - 1 - xv                                         # digits after the point
        val = np.empty(len(todo))
        up = n >= 0
        if up.any():                                           # |f| < 10^p: f * 10^n is exact
            k = n[up]
            q = np.rint(dv[up] * _P10[k].astype(np.float64))
            val[up] = q / _P10[k].astype(np.float64)
        down = ~up
        if down.any():                                         # |f| >= 10^p >= 10: integers
            k = -n[down]
            num = (dv[down] * 16777216.0).astype(np.int64)     # exact: f is a multiple of 2^-24
            den = _P10[k] << 24
            q, r = np.divmod(num, den)
            q += (2 * r > den) | ((2 * r == den) & (q % 2 == 1))
            val[down] = (q * _P10[k]).astype(np.float64)
        ok = val.astype(np.float32) == target[todo]
        prec[todo[ok]] = p
        todo = todo[~ok]
    return prec


def format_float32_array(values, sep: str = " ", group: int = 1, group_sep: str = ", ") -> str:
    """``sep.join(format_float32(v) for v in values)`` for many values at once, the same text
    (values grouped by ``group``, e.g. 3 for SFVec3f, and the groups joined by ``group_sep``)."""
    a64 = np.asarray(values, dtype=np.float64).reshape(-1)
    if not len(a64):
        return ""
    with np.errstate(over="ignore", invalid="ignore"):
        a = a64.astype(np.float32)
    bad = np.nonzero(~np.isfinite(a))[0]
    if len(bad):
        raise EncodeError(f"cannot write {float(a64[bad[0]])!r} as a BIFS float")
    prec = _float32_precisions(a)
    args = a.tolist()
    for i in np.nonzero(prec == 0)[0].tolist():
        args[i] = format_float32(args[i])
        prec[i] = 10                                           # the "%s" piece
    kind = np.zeros(len(a), np.int8)                           # 0: sep, 1: group_sep, 2: last
    if group > 1:
        kind[group - 1::group] = 1
    kind[-1] = 2
    table = np.array(_G_PIECES[sep] + _G_PIECES[group_sep] + _G_PIECES[""], dtype=object)
    fmt = "".join(table[kind.astype(np.int64) * 11 + prec].tolist())
    return fmt % tuple(args)
