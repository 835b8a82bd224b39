"""The compiled text passes (formats/_textcore.c) against the numpy / json passes of
formats/_asciiframes.py and framesjson.py (the reference, taken on the pure path): the same
records (or the same refusal) for any value-line text, the same .fap/.bap/frames JSON text for
any track and dialect, the same tracks, errors and warnings for any frames JSON text."""

from __future__ import annotations

import os
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import fbacodec.formats.bapfile as B
import fbacodec.formats.fapfile as F
import fbacodec.formats.framesjson as FJ
from fbacodec import native
from fbacodec.animation import Animation, BapTrack
from fbacodec.errors import FbaCodecError
from fbacodec.formats._asciiframes import fast_records

from test_formats_fast_path import ALPHABET, fap_tracks

pytestmark = [pytest.mark.skipif(
    not native.compiled_available() or native.text_core() is None
    or bool(os.environ.get("FBACODEC_PURE")),
    reason="the compiled text core is not built (or FBACODEC_PURE=1)"),
    pytest.mark.filterwarnings("ignore::fbacodec.errors.FormatWarning")]


def records(text, pure):
    with native.pure(pure):
        r = fast_records(text, "f", kind="FAP", example="2.1 a 25 1", mask_entries=(3,),
                         columns=3)
    if r is None:
        return None
    return r.group.tolist(), r.values.tolist(), r.offsets.tolist(), r.counts.tolist()


def test_a_clean_file_takes_the_compiled_pass():
    text = "2.1 a 25 2\n1 0 1\n0 5 -3\n1 0 1\n4\t+6  -0\n"
    assert records(text, False) == records(text, True) == ([0, 0], [0, 5, -3, 4, 6, 0], [0, 3],
                                                           [3, 3])


TOKENS = ["0", "1", "-1", "+7", "12", "-", "+", "1-2", "x", "4611686018427387903",
          "4611686018427387904", "-4611686018427387904", "9" * 19, "0.5", "\u00e9"]


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.lists(st.sampled_from(TOKENS), max_size=5), min_size=1, max_size=4),
       st.lists(st.sampled_from([" ", "  ", "\t", " \t"]), min_size=1, max_size=3),
       st.booleans(), st.data())
def test_value_lines_parse_the_same(lines, seps, final_newline, data):
    body = []
    for f, toks in enumerate(lines):
        sep = seps[f % len(seps)]
        body += ["1 0 1", sep.join([str(f)] + toks) + (sep if data.draw(st.booleans()) else "")]
    text = "2.1 a 25 1\n" + "\n".join(body) + ("\n" if final_newline else "")
    assert records(text, False) == records(text, True)
    # and with a character or two inserted anywhere
    for _ in range(data.draw(st.integers(1, 2))):
        at = data.draw(st.integers(0, len(text)))
        text = text[:at] + data.draw(st.sampled_from(ALPHABET)) + text[at:]
    assert records(text, False) == records(text, True)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fap_tracks(), st.sampled_from(sorted(F.FAP_DIALECTS)))
def test_fap_text_is_the_same(track, dialect):
    text = F.write_fap(track, dialect)
    with native.pure():
        assert text == F.write_fap(track, dialect)
        ref = F.parse_fap(text)
    assert F.parse_fap(text).equals(ref)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(1, 8), st.integers(0, 2**32 - 1), st.sampled_from(sorted(B.BAP_DIALECTS)))
def test_bap_text_is_the_same(n, seed, dialect):
    rng = np.random.default_rng(seed)
    cols = B.BAP_DIALECTS[dialect].mask_entries
    mask = np.zeros((n, 296), bool)
    mask[:, :cols] = rng.random((n, cols)) < rng.random()
    values = rng.integers(-(2**40), 2**40, (n, 296)) * mask
    track = BapTrack(25.0, np.cumsum(rng.integers(1, 4, n)) - 1, mask, values, "b")
    text = B.write_bap(track, dialect)
    with native.pure():
        assert text == B.write_bap(track, dialect)
        ref = B.parse_bap(text)
    assert B.parse_bap(text).equals(ref)


# -- frames JSON ---------------------------------------------------------------------------

def json_outcome(text, pure):
    """(tracks or error, warnings) of one frames JSON parse on one path."""
    import warnings as w_
    with native.pure(pure), w_.catch_warnings(record=True) as rec:
        w_.simplefilter("always")
        try:
            a = FJ.parse_frames_json(text, "f")
            res = [(t.name, t.frame_rate, [x.tolist() for x in _track_arrays(t)])
                   if t is not None else None for t in (a.face, a.body)] + [a.info]
        except FbaCodecError as e:
            res = (type(e).__name__, str(e))
    return res, [str(x.message) for x in rec]


def _track_arrays(t):
    if hasattr(t, "viseme"):
        return t.frame_numbers, t.mask, t.values, t.viseme, t.expression
    return t.frame_numbers, t.mask, t.values


JSON_BITS = [" ", "\n", ",", "{", "}", "[", "]", ":", '"', "-", "0", "01", "1.5", "2e3", "1.0",
             "true", "null", '"frame": 3, ', '"faps": {}, ', '"open_jaw": 5, ', '"viseme": {}, ',
             '"viseme_blend": 7, ', '"x": 1, ', "\\u0041", "\u00e9", "9" * 20]


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fap_tracks(), st.booleans(), st.data())
def test_frames_json_reads_the_same(track, with_body, data):
    body = None
    if with_body:
        rng = np.random.default_rng(track.nframes)
        mask = rng.random((track.nframes, 296)) < 0.05
        body = BapTrack(track.frame_rate, track.frame_numbers, mask,
                        rng.integers(-(2**40), 2**40, (track.nframes, 296)) * mask, "b")
    text = FJ.write_frames_json(Animation(face=track, body=body))
    with native.pure():
        assert text == FJ.write_frames_json(Animation(face=track, body=body))
    res = json_outcome(text, False)
    assert res == json_outcome(text, True)
    assert res[0][0][2] == [x.tolist() for x in _track_arrays(track)]
    if data.draw(st.booleans()):                 # frame numbers left out: previous + 1
        text = re.sub(r'"frame": \d+, ', "", text, count=data.draw(st.integers(1, 3)))
        assert json_outcome(text, False) == json_outcome(text, True)
    for _ in range(data.draw(st.integers(1, 3))):
        at = data.draw(st.integers(0, len(text)))
        if data.draw(st.booleans()):
            text = text[:at] + text[at + 1:]
        else:
            text = text[:at] + data.draw(st.sampled_from(JSON_BITS)) + text[at:]
    assert json_outcome(text, False) == json_outcome(text, True)
