"""ASCII .bap reader/writer: real files, liberal-reader repairs, errors, round trips."""

from __future__ import annotations

from paths import SHARED
import hashlib
import re
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fbacodec.animation import BapTrack
from fbacodec.errors import EncodeError, FormatWarning, ParseError
from fbacodec.formats.bapfile import BAP_DIALECTS, parse_bap, read_bap, write_bap
from fbacodec.tables import bap_by_name

REALDATA = SHARED / "realdata"
BAP_DIR = REALDATA / "bap"
needs_realdata = pytest.mark.skipif(not BAP_DIR.is_dir(),
                                    reason=f"shared real data not found at {BAP_DIR}")

SHA256 = {
    "vreng_epfl_u_sad_v31.bap": "56b03dede449f14f2d41de47e9d5dab3813909b4fd0fa72737b1022ef39dc968",
    "vreng_sweep_bap101_v31.bap": "0baa918eec5278cb9621709ef74a772fb1d71aa7378dacef85de36b2d877c6c2",
    "greta_frame_incrementality.bap":
        "ee1955bfe714ce80f8cea8bbc84e882bf514dd5ec37f629b6c747c7e29a45b52",
}


def read_recording(fn, *args):
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        out = fn(*args)
    assert all(issubclass(w.category, FormatWarning) for w in rec), [str(w.message) for w in rec]
    return out, [str(w.message) for w in rec]


def masked(track: BapTrack, f=None) -> list[int]:
    m = track.mask.any(axis=0) if f is None else track.mask[f]
    return [int(k) + 1 for k in np.nonzero(m)[0]]


# ---------------------------------------------------------------- real files

@needs_realdata
@pytest.mark.parametrize("name", sorted(SHA256))
def test_realdata_unmodified(name):
    assert hashlib.sha256((BAP_DIR / name).read_bytes()).hexdigest() == SHA256[name]


@needs_realdata
def test_epfl_sad():
    t, msgs = read_recording(read_bap, BAP_DIR / "vreng_epfl_u_sad_v31.bap")
    assert msgs == []                          # 25 comment lines, 186 masks, empty frames: all legal
    assert t.name == "u_sad.TRK" and t.frame_rate == 30.0 and t.nframes == 194
    assert np.array_equal(t.frame_numbers, np.arange(194))
    assert len(masked(t)) == 49 and max(masked(t)) <= 186
    # frame 0: BAPs 32 33 38 39 = "-8726 -8726 8726 8726"
    assert masked(t, 0) == [32, 33, 38, 39]
    assert list(t.values[0, [31, 32, 37, 38]]) == [-8726, -8726, 8726, 8726]
    assert masked(t, 1) == [] and not t.values[1].any()            # "1 " alone
    assert sum(not t.mask[f].any() for f in range(194)) == 48
    # last frame: "193 -14841 14612 -44868 ..." on BAPs 26 27 30 ..., last value -19941 on BAP 122
    assert masked(t, 193) == [26, 27, 30, 32, 33, 34, 35, 36, 37, 38, 39, 62, 101, 107, 113, 122]
    assert list(t.values[193, [25, 26, 29]]) == [-14841, 14612, -44868]
    assert t.values[193, 121] == -19941


@needs_realdata
def test_vreng_sweep_101_malformed_mask_lines_repaired():
    t, msgs = read_recording(read_bap, BAP_DIR / "vreng_sweep_bap101_v31.bap")
    assert len(msgs) == 1
    assert ("2 mask line(s) had another number of entries than the file's usual 186 "
            "(line 2: 188, line 4: 184); they were cut or zero-padded to 186") in msgs[0]
    assert t.name == "101.bap" and t.frame_rate == 5.0 and t.nframes == 37
    assert masked(t) == [101] and t.mask[:, 100].all()
    v = t.values[:, bap_by_name()["vt10_tilt"].bap - 1]
    assert v[0] == 0 and v[1] == -17453 and v[17] == -296705 and v[18] == 314159 and v[36] == 0
    assert np.all(np.diff(v[:18]) < 0) and np.all(np.diff(v[18:]) < 0)      # the 1-degree sweep


@needs_realdata
def test_greta_frame_incrementality():
    t, msgs = read_recording(read_bap, BAP_DIR / "greta_frame_incrementality.bap")
    assert msgs == [f"{BAP_DIR / 'greta_frame_incrementality.bap'}: the header says 1 frame(s) "
                    f"but the file holds 240; the header count was ignored"]
    assert t.name == "1-Welcome_4170" and t.frame_rate == 25.0 and t.nframes == 240
    fn = t.frame_numbers
    assert fn[0] == 3 and np.all(np.diff(fn) > 0)
    assert set(np.diff(fn).tolist()) == {1, 5, 23, 25}
    assert len(masked(t)) == 98 and max(masked(t)) <= 186          # 295 entries, none past 186
    assert masked(t, 0) == []
    # second frame, "4 -10223 -13097 6023 ..." on BAPs 32 33 34 ...
    assert masked(t, 1)[:3] == [32, 33, 34]
    assert list(t.values[1, 31:34]) == [-10223, -13097, 6023]


@needs_realdata
@pytest.mark.parametrize("name", sorted(SHA256))
@pytest.mark.parametrize("dialect", sorted(BAP_DIALECTS))
def test_realdata_round_trip(name, dialect):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FormatWarning)
        t = read_bap(BAP_DIR / name)
    back, msgs = read_recording(parse_bap, write_bap(t, dialect))
    assert msgs == []
    assert back.equals(t) and back.frame_rate == t.frame_rate and back.name == t.name


# ---------------------------------------------------------------- liberal reading

def bap_text(frames, header="3.2 test.bap 25 {n}", masklen=296, nl="\n"):
    lines = [header.format(n=len(frames))]
    for fn, vals in frames:
        m = ["0"] * masklen
        for k in vals:
            m[k - 1] = "1"
        lines += [" ".join(m), " ".join([str(fn)] + [str(vals[k]) for k in sorted(vals)])]
    return nl.join(lines) + nl


@pytest.mark.parametrize("masklen", [186, 295, 296])
def test_the_three_mask_lengths_are_silent(masklen):
    t, msgs = read_recording(parse_bap, bap_text([(0, {1: 5, 186: -7}), (1, {})], masklen=masklen))
    assert msgs == [] and t.mask.shape == (2, 296)
    assert masked(t, 0) == [1, 186] and list(t.values[0, [0, 185]]) == [5, -7]


def test_comments_crlf_tabs():
    lines = bap_text([(0, {33: 100}), (1, {33: 200})], masklen=186).split("\n")
    text = "\r\n".join(["#c", lines[0], "# after header (as htdocs/bap/38.bap)", lines[1],
                        lines[2].replace(" ", "\t"), "", lines[3], lines[4], ""])
    t, msgs = read_recording(parse_bap, text)
    assert msgs == [] and list(t.values[:, 32]) == [100, 200]


def test_greta_21_version_and_name_with_spaces():
    t, msgs = read_recording(parse_bap, bap_text([(3, {32: 9})], header="2.1 a b c 25 {n}",
                                                 masklen=295))
    assert msgs == [] and t.name == "a b c" and t.frame_numbers[0] == 3


def test_unknown_version_warns():
    t, msgs = read_recording(parse_bap, bap_text([(0, {1: 1})], header="4.0 x 25 {n}"))
    assert len(msgs) == 1 and "unknown BAP file version '4.0'" in msgs[0]


def test_odd_usual_length_padded_with_warning():
    t, msgs = read_recording(parse_bap, bap_text([(0, {1: 1}), (1, {2: 2})], masklen=169))
    assert msgs == ["<bap>: mask lines have 169 entries (BAP files have 186 or 295 or 296); "
                    "they were zero-padded to 296"]
    assert masked(t) == [1, 2]


def test_fractional_values_rounded():
    t, msgs = read_recording(parse_bap, bap_text([(0, {1: "1.5", 2: "-8726.4"})]))
    assert list(t.values[0, :2]) == [2, -8726]
    assert len(msgs) == 1 and "2 value(s) were written with a fraction" in msgs[0]


# ---------------------------------------------------------------- errors

def expect_error(text, line, column=None, match=None):
    with pytest.raises(ParseError) as ei:
        parse_bap(text, "bad.bap")
    e = ei.value
    assert e.source == "bad.bap" and e.line == line, str(e)
    if column is not None:
        assert e.column == column, str(e)
    if match:
        assert re.search(match, str(e)), str(e)


def test_error_value_count():
    expect_error(bap_text([(0, {1: 1, 2: 2})]).replace("\n0 1 2\n", "\n0 1\n"), 3, 4,
                 r"\(line 2\) asks for 2 value\(s\).*found only 1")
    expect_error(bap_text([(0, {1: 1})]).replace("\n0 1\n", "\n0 1 5\n"), 3, 5,
                 "first extra value is at column 5")


def test_error_non_integer():
    expect_error(bap_text([(0, {1: 1, 2: 2})]).replace("\n0 1 2\n", "\n0 1 two\n"), 3, 5,
                 r"BAP 2 value: expected an integer, found 'two'")


def test_error_missing_header_and_empty():
    text = "\n".join(bap_text([(0, {1: 1})]).split("\n")[1:])
    expect_error(text, 1, 1, "missing header: .* found a mask line of 296 flags")
    expect_error("", 1, None, "empty BAP file")


def test_error_non_increasing():
    expect_error(bap_text([(4, {1: 1}), (4, {1: 2})]), 5, 1, "not greater")


def test_error_cut_flag_one_in_malformed_line():
    lines = bap_text([(0, {1: 1}), (1, {1: 1}), (2, {1: 1})], masklen=186).split("\n")
    lines[3] += " 0 1"
    expect_error("\n".join(lines), 4, match="entry 188 is 1")


# ---------------------------------------------------------------- writers

def test_write_dialects_exact():
    t = BapTrack.empty(2, 15.0, "hello.bap")
    t.mask[0, [31, 185]] = True
    t.values[0, [31, 185]] = [-10223, 400]
    t.frame_numbers[:] = [0, 2]
    for dialect, version, n in (("3.2", "3.2", 296), ("3.1", "3.1", 186), ("greta", "2.1", 295)):
        lines = write_bap(t, dialect).split("\n")
        assert lines[0] == f"{version} hello.bap 15 2"
        assert len(lines[1].split()) == n and len(lines[3].split()) == n
        assert lines[2] == "0 -10223 400" and lines[4] == "2" and lines[5] == ""


def test_write_refuses_baps_the_dialect_cannot_carry():
    t = BapTrack.empty(3, 25.0, "x")
    t.mask[2, 199] = True
    t.frame_numbers[:] = [0, 1, 7]
    with pytest.raises(EncodeError, match=r"dialect '3.1' has 186 BAPs, but BAP 200 .*frame 7"):
        write_bap(t, "3.1")
    t.mask[2, 199] = False
    t.mask[1, 295] = True
    with pytest.raises(EncodeError, match="BAP 296"):
        write_bap(t, "greta")
    assert parse_bap(write_bap(t, "3.2")).equals(t)
    with pytest.raises(ValueError, match="unknown BAP dialect"):
        write_bap(t, "3.0")


# ---------------------------------------------------------------- round-trip property

@st.composite
def bap_tracks(draw, width):
    n = draw(st.integers(0, 5))
    gaps = draw(st.lists(st.integers(1, 30), min_size=n, max_size=n))
    fn = np.cumsum([draw(st.integers(0, 10))] + gaps[:-1]) if n else np.zeros(0, np.int64)
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    mask = np.zeros((n, 296), bool)
    mask[:, :width] = rng.random((n, width)) < draw(st.sampled_from([0.0, 0.05, 0.3, 1.0]))
    values = rng.integers(-320000, 320000, (n, 296)) * mask
    rate = draw(st.sampled_from([25.0, 30.0, 5.0, 15.0, 23.976]))
    name = draw(st.text(alphabet="ab1_. -", min_size=1, max_size=10).filter(lambda s: s.strip()))
    return BapTrack(rate, fn, mask, values, " ".join(name.split()))


@settings(max_examples=25, deadline=None)
@given(st.data())
def test_round_trip_property(data):
    dialect = data.draw(st.sampled_from(sorted(BAP_DIALECTS)))
    track = data.draw(bap_tracks(BAP_DIALECTS[dialect].mask_entries))
    back, msgs = read_recording(parse_bap, write_bap(track, dialect))
    assert msgs == []
    assert back.equals(track) and back.frame_rate == track.frame_rate and back.name == track.name


def test_writers_refuse_frame_numbers_the_reader_would_reject():
    from fbacodec.animation import FapTrack
    from fbacodec.formats.fapfile import write_fap
    b = BapTrack.empty(3, 25.0)
    b.frame_numbers[:] = [0, 5, 5]
    with pytest.raises(EncodeError, match="frame 2 has frame number 5 after 5"):
        write_bap(b)
    f = FapTrack.empty(2, 25.0)
    f.frame_numbers[:] = [-1, 0]
    with pytest.raises(EncodeError, match=r"\.fap file: frame 0 has frame number -1"):
        write_fap(f, "greta")
