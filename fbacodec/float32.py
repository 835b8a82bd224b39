"""float32 rounding and printing, once for every layer (BIFS stores every scene float as an
IEEE float32, as GPAC does).

* :func:`f32`: the nearest float32, as a Python float; beyond FLT_MAX it overflows to +-inf
  (what float32 arithmetic gives: the quantisers use it);
* :func:`to_float32`: the same, but a finite value beyond FLT_MAX raises OverflowError (what a
  reader of a text scene must refuse: 1e39 is not a float32);
* :func:`format_float32`: the shortest ``%g`` text that reads back to the same float32.
"""

from __future__ import annotations

import math
import struct

__all__ = ["f32", "to_float32", "format_float32"]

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
    """The shortest ``%g`` text that reads back to the same float32 as ``v`` (ValueError for
    NaN and infinities, which BT cannot write)."""
    f = to_float32(v)
    if math.isnan(f) or math.isinf(f):
        raise ValueError(f"cannot write {v!r} as a BIFS float")
    for p in range(1, 10):
        s = "%.*g" % (p, f)
        try:
            if to_float32(float(s)) == f:
                return s
        except OverflowError:       # a short rounding of a value near FLT_MAX overflows
            continue
    return "%.9g" % f        # not reached: 9 digits always identify a float32
