"""BIFS decoder: MF fields read as one numpy block (BifsDecoder._mf_block) give exactly what the
per-value path gives (values, float32 bits, bit statistics, errors) on the benchmark faces, the
GPAC vectors' streams and random scenes, quantised or not."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bifs_scene_strategies import streams
from test_bifs_codec_props import quantised_scene

from fbacodec.bifs import decoder as D
from fbacodec.bifs.codec import decode_stream, encode_stream
from fbacodec.errors import FbaCodecError
from fbacodec.models import synthetic_face


def decode_both(encoded, **kw):
    """(block result, per-value result) of decode_stream, each a repr or an error."""
    def go():
        try:
            return repr(decode_stream(encoded, **kw))
        except FbaCodecError as e:
            return (type(e).__name__, str(e))
    block = go()
    saved = D.BifsDecoder._mf_block
    D.BifsDecoder._mf_block = lambda self, r, f, count: None
    try:
        per_value = go()
    finally:
        D.BifsDecoder._mf_block = saved
    return block, per_value


@pytest.mark.parametrize("kw", [{}, {"quantised": True}, {"quantised": True, "pmf_layout": True}],
                         ids=["plain", "quantised", "pmf"])
def test_synthetic_faces_decode_the_same(kw):
    encoded = encode_stream(synthetic_face(800, **kw), predictive="pmf_layout" in kw)
    a, b = decode_both(encoded)
    assert a == b and not isinstance(a, tuple)


def test_the_block_path_reads_the_big_fields():
    calls = []
    saved = D.BifsDecoder._mf_block

    def spy(self, r, f, count):
        out = saved(self, r, f, count)
        calls.append((f.name, out is not None))
        return out
    D.BifsDecoder._mf_block = spy
    try:
        decode_stream(encode_stream(synthetic_face(300, quantised=True)))
    finally:
        D.BifsDecoder._mf_block = saved
    taken = {name for name, ok in calls if ok}
    assert {"point", "coordIndex"} <= taken


SETTINGS = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


@SETTINGS
@given(streams(with_commands=True))
def test_random_scenes_decode_the_same(s):
    try:
        encoded = encode_stream(s)
    except FbaCodecError:
        return
    a, b = decode_both(encoded)
    assert a == b


@SETTINGS
@given(quantised_scene())
def test_random_quantised_scenes_decode_the_same(case):
    encoded = encode_stream(case[0])
    a, b = decode_both(encoded)
    assert a == b


@SETTINGS
@given(quantised_scene(), st.data())
def test_damaged_quantised_scenes_same_values_or_errors(case, data):
    encoded = encode_stream(case[0])
    sample = encoded.samples[0]
    raw = bytearray(sample.data)
    if data.draw(st.booleans(), label="cut"):
        raw = raw[:data.draw(st.integers(0, len(raw)))]
    elif raw:
        bit = data.draw(st.integers(0, 8 * len(raw) - 1))
        raw[bit // 8] ^= 0x80 >> (bit % 8)
    damaged = type(encoded)(encoded.oti, encoded.dsi, encoded.timescale,
                            [type(sample)(sample.time, bytes(raw), sample.is_rap)])
    a, b = decode_both(damaged)
    assert a == b
