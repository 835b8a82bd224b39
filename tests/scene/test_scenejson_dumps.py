"""scenejson.dumps (the scene JSON file's text, written with one join per MF field) gives
exactly ``json.dumps(obj, indent=1, ensure_ascii=False)``: on random JSON values (hypothesis,
with the number rows of MF fields, NaN/inf, bools among numbers, non-string keys) and on the
scene JSON of the synthetic faces."""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import given, settings, strategies as st

from fbacodec.models import synthetic_face
from fbacodec.scene.scenejson import dumps, scene_to_json

numbers = st.one_of(st.integers(-2 ** 70, 2 ** 70), st.floats(allow_nan=True, allow_infinity=True),
                    st.booleans())
rows = st.lists(st.lists(numbers, min_size=0, max_size=4), max_size=6)
keys = st.one_of(st.text(max_size=5), st.integers(0, 9), st.none())
values = st.recursive(
    st.one_of(st.none(), numbers, st.text(max_size=8), rows, st.lists(numbers, max_size=8)),
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.tuples(inner, inner),
                            st.dictionaries(keys, inner, max_size=4)),
    max_leaves=30)


@settings(max_examples=400, deadline=None)
@given(values)
def test_same_text_as_json(obj):
    try:
        want = json.dumps(obj, indent=1, ensure_ascii=False)
    except (TypeError, ValueError) as e:
        with pytest.raises(type(e)):
            dumps(obj)
        return
    assert dumps(obj) == want


def test_rows_of_equal_width_and_not():
    for obj in ([[1.5, -0.0, 3]] * 3, [[1, 2], [3]], [[1, math.nan]], [[0.1] * 4, [1e300] * 4],
                {"a": [[1, True]]}, [["%s", 1]]):
        assert dumps(obj) == json.dumps(obj, indent=1, ensure_ascii=False)


@pytest.mark.parametrize("kw", [{}, {"quantised": True}, {"quantised": True, "pmf_layout": True}])
def test_scene_json_of_faces(kw):
    s = synthetic_face(300, **kw)
    obj = scene_to_json(s, s.config)
    assert dumps(obj) == json.dumps(obj, indent=1, ensure_ascii=False)
