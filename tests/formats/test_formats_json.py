"""Frames JSON (fbacodec-frames v1) and the read_animation / write_animation dispatcher."""

from __future__ import annotations

from paths import SHARED
import json
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fbacodec.animation import Animation, BapTrack, FapTrack
from fbacodec.errors import EncodeError, FormatWarning, ParseError
from fbacodec.formats import (parse_frames_json, read_animation,
                              read_frames_json, rebase_frames, sniff_kind, write_animation,
                              write_bap, write_fap, write_frames_json)

REALDATA = SHARED / "realdata"
needs_realdata = pytest.mark.skipif(not (REALDATA / "fap").is_dir(),
                                    reason=f"shared real data not found at {REALDATA}")
REAL_FILES = ["fap/xface_anger.fap", "fap/vreng_eyes_v20.fap", "fap/greta_1-Welcome_1.fap",
              "fap/greta_AU_Interpolation_1130.fap", "fap/xface_test.fap",
              "bap/vreng_epfl_u_sad_v31.bap", "bap/vreng_sweep_bap101_v31.bap",
              "bap/greta_frame_incrementality.bap"]


def quiet(fn, *args, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FormatWarning)
        return fn(*args, **kw)


def doc(**tracks):
    d = {"format": "fbacodec-frames", "version": 1, "frame_rate": 25}
    d.update(tracks)
    return json.dumps(d)


def expect_error(text, match):
    with pytest.raises(ParseError) as ei:
        parse_frames_json(text, "x.json")
    assert ei.value.source == "x.json"
    assert match in str(ei.value), str(ei.value)
    return ei.value


# ---------------------------------------------------------------- reading

def test_read_documented_example():
    text = doc(face={"name": "anger", "frames": [
        {"frame": 0, "faps": {"open_jaw": 120, "head_yaw": -3000},
         "viseme": {"viseme_select1": 3, "viseme_blend": 63},
         "expression": {"expression_select1": 1, "expression_intensity1": 40}},
        {"faps": {}}, {"frame": 7, "faps": {"pull_r_ear": 5}}]},
        body={"name": "wave", "frame_rate": 30,
              "frames": [{"frame": 2, "baps": {"r_shoulder_abduct": 90000,
                                               "extension_bap_296": -1}}]})
    a = parse_frames_json(text)
    f, b = a.face, a.body
    assert f.name == "anger" and f.frame_rate == 25.0 and list(f.frame_numbers) == [0, 1, 7]
    assert [int(k) + 1 for k in np.nonzero(f.mask[0])[0]] == [1, 2, 3, 49]
    assert f.values[0, 2] == 120 and f.values[0, 48] == -3000
    assert list(f.viseme[0]) == [3, 0, 63, 0] and list(f.expression[0]) == [1, 40, 0, 0, 0, 0]
    assert not f.mask[1].any() and f.mask[2, 67] and f.values[2, 67] == 5
    assert b.name == "wave" and b.frame_rate == 30.0 and list(b.frame_numbers) == [2]
    assert b.values[0, 34] == 90000 and b.values[0, 295] == -1
    assert [int(k) + 1 for k in np.nonzero(b.mask[0])[0]] == [35, 296]


def test_unknown_names_give_the_json_path():
    expect_error(doc(face={"frames": [{}, {"faps": {"open_jow": 1}}]}),
                 "$.face.frames[1].faps.open_jow: unknown FAP name")
    expect_error(doc(body={"frames": [{"baps": {"r_knee": 1}}]}),
                 "$.body.frames[0].baps.r_knee: unknown BAP name")
    expect_error(doc(face={"frames": [{"faps": {"viseme": 1}}]}),
                 "$.face.frames[0].faps.viseme: FAP 1 goes in the frame's \"viseme\" object")
    expect_error(doc(face={"frames": [{"viseme": {"blend": 1}}]}),
                 "$.face.frames[0].viseme.blend: unknown key")
    expect_error(doc(face={"frames": [{"fap": {}}]}), "$.face.frames[0].fap: unknown key")
    expect_error(doc(face={"frames": []}, extra=1), "$.extra: unknown key")


def test_bad_values_and_structure():
    expect_error(doc(face={"frames": [{"faps": {"open_jaw": "1"}}]}),
                 "$.face.frames[0].faps.open_jaw: expected an integer, found \"1\"")
    expect_error(doc(face={"frames": [{"faps": {"open_jaw": True}}]}), "expected an integer")
    expect_error(doc(face={"frames": [{"frame": 3}, {"frame": 3}]}),
                 "$.face.frames[1].frame: frame number 3 is not greater")
    expect_error(doc(face={"frames": [{"frame": -1}]}), "expected an integer >= 0")
    expect_error(doc(face={"frames": {}}), "$.face.frames: expected a list")
    expect_error(doc(), "$: expected a \"face\" or a \"body\" track")
    expect_error(json.dumps({"format": "fbacodec-frames", "version": 1,
                             "face": {"frames": []}}), "$.face: no frame_rate")
    expect_error(doc(face={"frame_rate": 0, "frames": []}), "$.face.frame_rate: expected a positive")
    expect_error(json.dumps({"format": "fbacodec-scene", "version": 1}),
                 "$.format: expected \"fbacodec-frames\", found \"fbacodec-scene\"")
    expect_error(json.dumps({"format": "fbacodec-frames", "version": 2}), "$.version: expected 1")
    expect_error("[1, 2]", "$: expected an object")


def test_invalid_json_has_line_and_column():
    e = expect_error('{\n  "format": "fbacodec-frames",\n  "version": 1,,\n}', "not valid JSON")
    assert e.line == 3 and e.column == 16      # the second comma


def test_fractions_rounded_with_one_warning():
    text = doc(face={"frames": [{"faps": {"open_jaw": 10.6, "head_yaw": -2.5}},
                                {"faps": {"open_jaw": 3.0}}]})
    with pytest.warns(FormatWarning, match=r"2 value\(s\) had a fraction .* "
                                           r"\$\.face\.frames\[0\]\.faps\.open_jaw") as rec:
        a = parse_frames_json(text)
    assert len(rec) == 1
    assert list(a.face.values[:, 2]) == [11, 3] and a.face.values[0, 48] == -3


# ---------------------------------------------------------------- writing and round trips

def test_written_structure_is_documented_one():
    t = FapTrack.empty(1, 25.0, "n")
    t.mask[0, [0, 2]] = True
    t.viseme[0] = [1, 2, 3, 0]
    t.values[0, 2] = -5
    b = BapTrack.empty(1, 10.0, "m")
    text = write_frames_json(Animation(face=t, body=b, info={"source": "test"}))
    d = json.loads(text)
    assert d["format"] == "fbacodec-frames" and d["version"] == 1 and d["frame_rate"] == 25
    assert d["face"] == {"name": "n", "frames": [{"frame": 0, "faps": {"open_jaw": -5},
                                                  "viseme": {"viseme_select1": 1,
                                                             "viseme_select2": 2,
                                                             "viseme_blend": 3,
                                                             "viseme_def": 0}}]}
    assert d["body"] == {"name": "m", "frame_rate": 10, "frames": [{"frame": 0, "baps": {}}]}
    assert d["info"] == {"source": "test"}
    lines = text.split("\n")                           # one frame per line
    assert '      {"frame": 0, "baps": {}}' in lines
    assert ('      {"frame": 0, "faps": {"open_jaw": -5}, "viseme": {"viseme_select1": 1, '
            '"viseme_select2": 2, "viseme_blend": 3, "viseme_def": 0}}') in lines


@needs_realdata
@pytest.mark.parametrize("rel", REAL_FILES)
def test_realdata_json_round_trip(rel):
    a = quiet(read_animation, REALDATA / rel)
    back = parse_frames_json(write_frames_json(a))
    for t, u in ((a.face, back.face), (a.body, back.body)):
        assert (t is None) == (u is None)
        if t is not None:
            assert u.equals(t) and u.frame_rate == t.frame_rate and u.name == t.name


@st.composite
def animations(draw):
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    n = draw(st.integers(0, 5))
    fn = np.cumsum(rng.integers(1, 4, n)) + draw(st.integers(-1, 50)) if n else np.zeros(0, int)
    face = body = None
    if draw(st.booleans()):
        mask = rng.random((n, 68)) < 0.3
        vals = rng.integers(-5000, 5000, (n, 68)) * mask
        vals[:, :2] = 0
        face = FapTrack(draw(st.sampled_from([25.0, 29.97])), fn, mask, vals,
                        rng.integers(0, 64, (n, 4)) * mask[:, :1],
                        rng.integers(0, 64, (n, 6)) * mask[:, 1:2], draw(st.text(max_size=8)))
    if face is None or draw(st.booleans()):
        mask = rng.random((n, 296)) < 0.1
        body = BapTrack(draw(st.sampled_from([25.0, 30.0])), fn, mask,
                        rng.integers(-320000, 320000, (n, 296)) * mask, draw(st.text(max_size=8)))
    return Animation(face=face, body=body)


@settings(max_examples=40, deadline=None)
@given(animations())
def test_json_round_trip_property(a):
    back = parse_frames_json(write_frames_json(a))
    for t, u in ((a.face, back.face), (a.body, back.body)):
        assert (t is None) == (u is None)
        if t is not None:
            assert u.equals(t) and u.frame_rate == t.frame_rate and u.name == t.name


def test_read_frames_json_file(tmp_path):
    p = tmp_path / "a.json"
    p.write_text(doc(body={"frames": [{"baps": {"vl5_roll": 3}}]}), encoding="utf-8")
    assert read_frames_json(p).body.values[0, 119] == 3


# ---------------------------------------------------------------- dispatcher

@needs_realdata
@pytest.mark.parametrize("rel", REAL_FILES)
def test_sniff_real_files_by_content(rel):
    text = (REALDATA / rel).read_text(encoding="latin-1")
    assert sniff_kind(text) == rel.split("/")[0]       # no file name needed
    a = quiet(read_animation, text)
    assert (a.face is not None) == rel.startswith("fap/")
    assert (a.body is not None) == rel.startswith("bap/")


def test_sniff_headers_without_frames_and_json():
    assert sniff_kind("3.1 x 30 0\n") == "bap"
    assert sniff_kind("2.0 x 30 0\n") == "fap"
    assert sniff_kind("2.1 x 30 0\n", "greta.bap") == "bap"
    assert sniff_kind("2.1 x 30 0\n") == "fap"
    assert sniff_kind(doc(face={"frames": []})) == "frames"
    with pytest.raises(ParseError, match="fbacodec-scene.*not animation frames"):
        sniff_kind(json.dumps({"format": "fbacodec-scene"}))


def test_read_animation_paths_text_and_forced_kind(tmp_path):
    t = FapTrack.empty(2, 25.0, "a")
    t.mask[:, 2] = True
    t.values[:, 2] = [1, 2]
    fap = write_fap(t)
    p = tmp_path / "weird.bap"                         # wrong extension: content wins
    p.write_text(fap)
    assert read_animation(p).face.equals(t)
    assert read_animation(str(p)).face.equals(t)
    assert read_animation(fap, source="mem").info == {"source": "mem", "kind": "fap"}
    with pytest.raises(ParseError, match="mem:2:1: mask lines have 68 entries: this looks like a "
                                         "FAP file, not a BAP file"):
        read_animation(fap, kind="bap", source="mem")
    with pytest.raises(ValueError):
        read_animation(fap, kind="bvh")


def test_write_animation():
    t = FapTrack.empty(1, 25.0, "a")
    b = BapTrack.empty(1, 25.0, "b")
    assert write_animation(t, "fap") == write_fap(t)
    assert write_animation(Animation(face=t, body=b), "bap", "3.1") == write_bap(b, "3.1")
    assert json.loads(write_animation(Animation(face=t, body=b), "frames"))["body"]["name"] == "b"
    with pytest.raises(EncodeError, match="no body track"):
        write_animation(t, "bap")
    with pytest.raises(EncodeError, match="no face track"):
        write_animation(b, "fap")
    with pytest.raises(ValueError):
        write_animation(t, "frames", "greta")


def test_rebase_frames_copies():
    b = BapTrack.empty(3, 25.0)
    b.frame_numbers[:] = [3, 8, 31]
    r = rebase_frames(b)
    assert list(r.frame_numbers) == [0, 5, 28] and list(b.frame_numbers) == [3, 8, 31]
    r.mask[0, 0] = True
    assert not b.mask[0, 0]


# ---------------------------------------------------------------- robustness

@settings(max_examples=150, deadline=None)
@given(st.text(alphabet='{}[]":,0123456789.-e \nabcfrmatspvio_', max_size=120))
def test_garbage_json_gives_only_parse_errors(text):
    try:
        parse_frames_json(text)
    except ParseError:
        pass


def test_huge_json_integer():
    with pytest.raises(ParseError):
        parse_frames_json(doc(face={"frames": [{"faps": {"open_jaw": 10 ** 60}}]}))
    with pytest.raises(ParseError):
        parse_frames_json('{"format": "fbacodec-frames", "version": ' + "9" * 5000 + "}")
    with pytest.raises(ParseError):
        parse_frames_json("[" * 100000 + "]" * 100000)
