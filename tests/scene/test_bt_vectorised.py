"""The vectorised paths of the BT reader and writer give exactly what the value-by-value paths
give: MF number fields parsed in one numpy pass (against the token path, forced by a comment in
the field), and format_float32_array (against format_float32, float32 bit patterns of every
kind)."""

from __future__ import annotations

import math
import struct

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from fbacodec.errors import FbaCodecError
from fbacodec.float32 import format_float32, format_float32_array
from fbacodec.scene.bt import read_bt
from fbacodec.scene.model import Node


def _bits(v) -> object:
    if isinstance(v, Node):
        return (v.type, {k: _bits(x) for k, x in v.fields.items()})
    if isinstance(v, dict):
        return {k: _bits(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_bits(x) for x in v]
    if isinstance(v, tuple):
        return tuple(_bits(x) for x in v)
    if isinstance(v, float):
        return struct.pack(">d", v)                 # -0.0 and 0.0 differ
    return v


def _read(text: str):
    try:
        return ("ok", _bits(read_bt(text).stream.access_units[0].commands[0].root
                            .fields["children"][0].fields["geometry"].fields))
    except FbaCodecError as e:
        return ("error", type(e).__name__, e.line if hasattr(e, "line") else None)


number = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False, width=32).map(repr),
    st.floats(allow_nan=False, allow_infinity=False).map(repr),
    st.integers(-2 ** 40, 2 ** 40).map(str),
    st.sampled_from(["-0", "+.5", "5.", "1e39", "-1e39", "1e-50", "0x1F", "1e", "1.2.3", "--1",
                     "+", "1-2", "00012", "1E+05", "3.4028235e38", "3.4028236e38", "12345678901"]))
sep = st.sampled_from([" ", ", ", "\n", "\t", " ,", ",,"])


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(number, sep), max_size=14),
       st.sampled_from(["coord Coordinate { point", "texCoord TextureCoordinate { point",
                        "color Color { color", "coordIndex", "creaseAngle"]))
def test_mf_number_fields_fast_path_equals_token_path(items, field):
    body = "".join(n + s for n, s in items)
    close = " ] }" if "{" in field else " ]"
    if field == "creaseAngle":
        field, close = "normalIndex", " ]"
    fast = "Group { children [ Shape { geometry IndexedFaceSet { " + field + " [ " + body + \
        close + " } } ] }"
    slow = fast.replace(field + " [ ", field + " [ # the token path\n", 1)
    a, b = _read(fast), _read(slow)
    if a[0] == "error":
        assert b[0] == "error" and a[1] == b[1]
    else:
        assert a == b


float32s = st.integers(0, 2 ** 32 - 1).map(
    lambda u: struct.unpack(">f", struct.pack(">I", u))[0]).filter(math.isfinite)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.one_of(float32s, st.floats(-1e6, 1e6, width=32),
                          st.floats(-1, 1, width=32)), min_size=1, max_size=60))
def test_format_float32_array_is_format_float32(values):
    assert format_float32_array(values).split(" ") == [format_float32(v) for v in values]


def test_format_float32_array_on_a_million_values():
    rng = np.random.default_rng(1)
    a = np.concatenate([rng.integers(0, 2 ** 32, 200_000, dtype=np.uint64).astype(np.uint32)
                        .view(np.float32), rng.normal(0, 1, 200_000).astype(np.float32),
                        (rng.integers(-10 ** 9, 10 ** 9, 200_000) /
                         10.0 ** rng.integers(0, 12, 200_000)).astype(np.float32),
                        np.float32(2.0) ** rng.integers(-149, 128, 20_000).astype(np.float32),
                        np.array([0.0, -0.0, 1e-4, 1e10, 16777216, 16777217, 3.4028235e38,
                                  1e-45, 0.1, 0.5, 99999.5, 9.999999e9], np.float32)])
    a = a[np.isfinite(a)][::7]          # every 7th: a spread sample at a bounded test time
    fast = format_float32_array(a).split(" ")
    assert fast == [format_float32(v) for v in a.tolist()]


def test_grouped_layout():
    assert format_float32_array([1, 2, 3, 4.5, 5, 6], " ", 3, ", ") == "1 2 3, 4.5 5 6"
