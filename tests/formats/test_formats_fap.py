"""ASCII .fap reader/writer: real files, liberal-reader repairs, errors, round trips."""

from __future__ import annotations

from paths import SHARED
import hashlib
import io
import re
import sys
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fbacodec.animation import FapTrack
from fbacodec.errors import FormatWarning, ParseError
from fbacodec.formats.fapfile import FAP_DIALECTS, parse_fap, read_fap, write_fap
from fbacodec.tables import fap_by_name

REALDATA = SHARED / "realdata"
FAP_DIR = REALDATA / "fap"
needs_realdata = pytest.mark.skipif(not FAP_DIR.is_dir(),
                                    reason=f"shared real data not found at {FAP_DIR}")

SHA256 = {
    "xface_anger.fap": "715d7217a48cbf8c3fbec684f6d09a979e76792b3505a2b409cf3c56b20f1c9a",
    "xface_test.fap": "c8a61b911e9b6d1f94fcfbc6d24758f7a2fdb0f9ab17eff9510df58dd956304b",
    "vreng_eyes_v20.fap": "cfb71f4625dddc0d6c9f1d72af478db35c0625de81fe9528595587fc6302e878",
    "greta_AU_Interpolation_1130.fap":
        "848e2fcf57afe6492177a7b43facb875324440daaa7cf4cc0ce769ee3e1953e9",
    "greta_1-Welcome_1.fap": "8197615b22a638d92f8e0439a10db59bc8e29e5ad51f1948e444224928103248",
}


def col(name: str) -> int:
    return fap_by_name()[name].fap - 1


def read_recording(fn, *args):
    """Call fn, return (result, [warning messages]); every warning must be a FormatWarning."""
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        out = fn(*args)
    assert all(issubclass(w.category, FormatWarning) for w in rec), [str(w.message) for w in rec]
    return out, [str(w.message) for w in rec]


def masked(track: FapTrack) -> list[int]:
    return [int(k) + 1 for k in np.nonzero(track.mask.any(axis=0))[0]]


# ---------------------------------------------------------------- real files

@needs_realdata
@pytest.mark.parametrize("name", sorted(SHA256))
def test_realdata_unmodified(name):
    assert hashlib.sha256((FAP_DIR / name).read_bytes()).hexdigest() == SHA256[name]


XFACE_FAPS = list(range(3, 21)) + list(range(23, 27)) + list(range(31, 43)) + list(range(48, 61)) + [63]


@needs_realdata
def test_xface_anger():
    t, msgs = read_recording(read_fap, FAP_DIR / "xface_anger.fap")
    assert msgs == []                                  # CRLF and a backslashed name are normal
    assert t.name == r"C:\Users\balci\Work\FACE\exml2fap\files\TempFile"
    assert t.frame_rate == 25.0 and t.nframes == 108
    assert np.array_equal(t.frame_numbers, np.arange(108))
    assert masked(t) == XFACE_FAPS and len(XFACE_FAPS) == 48
    assert t.mask.all(axis=0).sum() == 48                # the same mask in every frame
    # frame 0: "0 0 10 10 0 0 10 ..." -> open_jaw 0, lower_t_midlip 10, raise_b_midlip 10
    assert t.values[0, col("open_jaw")] == 0
    assert t.values[0, col("lower_t_midlip")] == 10
    assert t.values[0, col("raise_b_midlip")] == 10
    assert t.values[0, col("stretch_l_cornerlip")] == 0
    # frame 1: "1 0 8 10 1 1 8 8 10 10 ..."
    assert list(t.values[1, 2:10]) == [0, 8, 10, 1, 1, 8, 8, 10]
    # the largest magnitude in the file, -3830, is head_yaw (36th masked FAP)
    assert t.values[:, col("head_yaw")].min() == -3830 == t.values.min()
    assert not t.mask[:, :2].any() and not t.viseme.any() and not t.expression.any()


@needs_realdata
def test_xface_test_is_a_truncation_of_anger():
    anger = read_fap(FAP_DIR / "xface_anger.fap")
    t, msgs = read_recording(read_fap, FAP_DIR / "xface_test.fap")
    assert msgs == [] and t.nframes == 43
    assert np.array_equal(t.values, anger.values[:43]) and np.array_equal(t.mask, anger.mask[:43])


@needs_realdata
def test_vreng_eyes_v20():
    t, msgs = read_recording(read_fap, FAP_DIR / "vreng_eyes_v20.fap")
    assert msgs == []
    assert t.name == "eyes.fap" and t.frame_rate == 2.0 and t.nframes == 52
    assert np.array_equal(t.frame_numbers, np.arange(1, 53))       # starts at 1
    assert masked(t) == list(range(19, 27))
    # last line: "52 -500 -500 100 100 0 0 -100 -100" -- version 2.0 values kept as written
    assert list(t.values[-1, 18:26]) == [-500, -500, 100, 100, 0, 0, -100, -100]
    assert not t.values[0].any()


@needs_realdata
def test_greta_au_interpolation_69_masks_and_name_with_space():
    t, msgs = read_recording(read_fap, FAP_DIR / "greta_AU_Interpolation_1130.fap")
    assert len(msgs) == 1 and "1 frame(s) had 69 mask entries; the 69th" in msgs[0]
    assert t.name == "AU Interpolation_1130.fap" and t.nframes == 1 and t.frame_rate == 25.0
    assert masked(t) == [19, 20, 21, 22]
    assert list(t.values[0, 18:22]) == [313, 313, 66, 66]


@needs_realdata
def test_greta_welcome_single_value_viseme():
    t, msgs = read_recording(read_fap, FAP_DIR / "greta_1-Welcome_1.fap")
    assert len(msgs) == 2
    assert "69 mask entries" in msgs[0]
    assert "FAP 1 (viseme) as a single value" in msgs[1]
    assert masked(t) == [1]
    assert list(t.viseme[0]) == [0, 0, 63, 0]          # fba-stream-notes.md item 10
    assert t.frame_numbers[0] == 0


@needs_realdata
@pytest.mark.parametrize("name", sorted(SHA256))
@pytest.mark.parametrize("dialect", sorted(FAP_DIALECTS))
def test_realdata_round_trip(name, dialect):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FormatWarning)
        t = read_fap(FAP_DIR / name)
        back = parse_fap(write_fap(t, dialect))
    assert back.equals(t) and back.frame_rate == t.frame_rate
    assert back.name == (t.name if dialect != "xface" else "_".join(t.name.split()))


# ---------------------------------------------------------------- liberal reading

def fap_text(frames, header="2.1 test.fap 25 {n}", nl="\n", masklen=68):
    """frames: list of (frame number, {fap: value or tuple}, extra tokens)."""
    lines = [header.format(n=len(frames))]
    for fn, vals in frames:
        m = ["0"] * masklen
        toks = [str(fn)]
        for k in sorted(vals):
            m[k - 1] = "1"
            v = vals[k]
            toks += [str(x) for x in (v if isinstance(v, tuple) else (v,))]
        lines += [" ".join(m), " ".join(toks)]
    return nl.join(lines) + nl


def test_comments_crlf_tabs_blank_lines_anywhere():
    base = fap_text([(0, {3: 100, 48: -2000}), (1, {3: 120, 48: -1900})])
    lines = base.split("\n")
    text = "\r\n".join(["# first comment", "", lines[0], "   # indented comment",
                        lines[1].replace(" ", "\t"), "", lines[2], "#between frames",
                        lines[3], lines[4].replace(" ", " \t "), "\t", "# last"])
    t, msgs = read_recording(parse_fap, text)
    assert msgs == []
    assert t.nframes == 2 and list(t.values[:, col("open_jaw")]) == [100, 120]
    assert list(t.values[:, col("head_pitch")]) == [-2000, -1900]


def test_lone_cr_line_ends_and_bom():
    text = "\ufeff" + fap_text([(0, {3: 5})], nl="\r")
    t, msgs = read_recording(parse_fap, text)
    assert msgs == [] and t.values[0, 2] == 5


def test_name_with_spaces_parsed_from_both_ends():
    t = parse_fap(fap_text([(0, {3: 1})], header="2.1 my face  take 2.fap 30 {n}"))
    assert t.name == "my face take 2.fap" and t.frame_rate == 30.0
    t = parse_fap(fap_text([(0, {3: 1})], header="2.1 25 12.5 {n}"))     # numeric name
    assert t.name == "25" and t.frame_rate == 12.5
    t = parse_fap(fap_text([(0, {3: 1})], header="2.1 25 {n}"))          # no name at all
    assert t.name == "" and t.frame_rate == 25.0


def test_wrong_header_count_warns():
    text = fap_text([(0, {3: 1}), (1, {3: 2})], header="2.1 x 25 7")
    t, msgs = read_recording(parse_fap, text)
    assert t.nframes == 2
    assert msgs == ["<fap>: the header says 7 frame(s) but the file holds 2; "
                    "the header count was ignored"]


def test_unknown_version_warns_once():
    t, msgs = read_recording(parse_fap, fap_text([(0, {3: 1})], header="1.9 x 25 {n}"))
    assert len(msgs) == 1 and "unknown FAP file version '1.9'" in msgs[0]
    assert t.values[0, 2] == 1


def test_header_count_may_be_the_sequence_length():
    # 3 records, last frame 9: "3" and "10" are both consistent, "5" is not
    for count, warned in ((3, False), (10, False), (5, True)):
        text = fap_text([(0, {3: 1}), (4, {3: 2}), (9, {3: 3})], header=f"2.1 x 25 {count}")
        t, msgs = read_recording(parse_fap, text)
        assert bool(msgs) == warned and list(t.frame_numbers) == [0, 4, 9]


def test_xface_header_count_is_last_frame_plus_one():
    t = FapTrack.empty(2, 25.0, "x")
    t.frame_numbers[:] = [1, 52]
    assert write_fap(t, "xface").startswith("2.1 x 25 53 \r\n")
    assert write_fap(t, "2.1").startswith("2.1 x 25 2\n")


def test_gaps_and_start_above_zero_kept():
    t, msgs = read_recording(parse_fap, fap_text([(5, {3: 1}), (6, {3: 2}), (30, {3: 3})]))
    assert msgs == [] and list(t.frame_numbers) == [5, 6, 30]


def test_empty_frames_are_legal():
    t, msgs = read_recording(parse_fap, fap_text([(0, {}), (1, {3: 9}), (2, {})]))
    assert msgs == [] and t.nframes == 3
    assert not t.mask[0].any() and t.mask[1, 2] and not t.mask[2].any()


def test_fap1_fap2_full_form():
    text = fap_text([(0, {1: (3, 7, 40, 1), 2: (1, 50, 4, 20, 1, 0), 3: 77})])
    t, msgs = read_recording(parse_fap, text)
    assert msgs == []
    assert list(t.viseme[0]) == [3, 7, 40, 1]
    assert list(t.expression[0]) == [1, 50, 4, 20, 1, 0]
    assert t.values[0, 2] == 77 and t.values[0, 0] == 0 and t.values[0, 1] == 0


def test_fap1_fap2_single_values_and_mixed_forms():
    text = fap_text([(0, {1: 4, 2: 3, 3: 77}),              # both single (Greta)
                     (1, {1: (4, 5, 30, 0), 2: 2, 3: 78}),  # viseme full, expression single
                     (2, {1: 6, 2: (1, 2, 3, 4, 0, 1)})])  # viseme single, expression full
    t, msgs = read_recording(parse_fap, text)
    assert len(msgs) == 2
    assert msgs[0].startswith("<fap>: 2 frame(s) gave FAP 1 (viseme) as a single value")
    assert msgs[1].startswith("<fap>: 2 frame(s) gave FAP 2 (expression) as a single value")
    assert [list(v) for v in t.viseme] == [[4, 0, 63, 0], [4, 5, 30, 0], [6, 0, 63, 0]]
    assert [list(e) for e in t.expression] == [[3, 63, 0, 0, 0, 0], [2, 63, 0, 0, 0, 0],
                                               [1, 2, 3, 4, 0, 1]]
    assert list(t.values[:, 2]) == [77, 78, 0]


def test_greta_69_masks_aggregated_into_one_warning():
    frames = [(i, {19: i, 20: -i}) for i in range(12)]
    t, msgs = read_recording(parse_fap, fap_text(frames, masklen=69))
    assert msgs == ["<fap>: 12 frame(s) had 69 mask entries; the 69th (Greta's unused slot) "
                    "was dropped"]
    assert list(t.values[:, 19]) == [-i for i in range(12)]


def test_odd_mask_lengths_cut_or_padded_to_the_usual_length():
    lines = fap_text([(0, {3: 1}), (1, {3: 2}), (2, {3: 3}), (3, {4: 4})]).split("\n")
    lines[1] += " 0 0"                                  # 70 entries
    lines[5] = " ".join(lines[5].split()[:60])         # 60 entries (FAPs 61..68 absent = 0)
    t, msgs = read_recording(parse_fap, "\n".join(lines))
    assert len(msgs) == 1
    assert "2 mask line(s) had another number of entries than the file's usual 68 " \
           "(line 2: 70, line 6: 60)" in msgs[0]
    assert list(t.values[:, 2]) == [1, 2, 3, 0] and t.values[3, 3] == 4


def test_uniformly_long_mask_lines_cut_with_warning():
    t, msgs = read_recording(parse_fap, fap_text([(0, {3: 1}), (1, {3: 2})], masklen=72))
    assert msgs == ["<fap>: mask lines have 72 entries (FAP files have 68 or 69); "
                    "they were cut to 68"]
    assert list(t.values[:, 2]) == [1, 2]


def test_fractional_values_rounded_with_one_warning():
    text = fap_text([(0, {3: "10.4", 4: "-2.5"}), (1, {3: "7.0", 4: "1e2"})])
    t, msgs = read_recording(parse_fap, text)
    assert list(t.values[0, 2:4]) == [10, -3] and list(t.values[1, 2:4]) == [7, 100]
    assert msgs == ["<fap>: 2 value(s) were written with a fraction and were rounded to the "
                    "nearest integer (first at line 3, column 3)"]


# ---------------------------------------------------------------- errors

def expect_error(text, line, column=None, match=None):
    with pytest.raises(ParseError) as ei:
        parse_fap(text, "bad.fap")
    e = ei.value
    assert e.source == "bad.fap" and e.line == line, str(e)
    if column is not None:
        assert e.column == column, str(e)
    if match:
        assert re.search(match, str(e)), str(e)
    return e


def test_error_too_few_values():
    text = fap_text([(0, {3: 1, 4: 2}), (1, {3: 1, 4: 2})])
    text = text.replace("\n1 1 2\n", "\n1 1\n")
    e = expect_error(text, 5, match=r"line 4\) asks for 2 value\(s\).*found only 1")
    assert e.column == 4


def test_error_too_many_values():
    text = fap_text([(0, {3: 1, 4: 2})]).replace("\n0 1 2\n", "\n0 1 2 3\n")
    expect_error(text, 3, column=7, match="found 3: the first extra value is at column 7")


def test_error_fap1_count_names_both_forms():
    text = fap_text([(0, {1: (1, 2, 3), 3: 5})])        # 3 viseme values: neither form
    expect_error(text, 3, match=r"FAP 1 as 4 values.*or 2 with FAP 1/2 as one value")


def test_error_non_integer_token():
    text = fap_text([(0, {3: 1, 4: 2})]).replace("\n0 1 2\n", "\n0 1 x2\n")
    expect_error(text, 3, column=5, match=r"FAP 4 value: expected an integer, found 'x2'")


def test_error_infinite_value():
    text = fap_text([(0, {3: 1})]).replace("\n0 1\n", "\n0 inf\n")
    expect_error(text, 3, column=3, match="expected an integer")


def test_error_bad_mask_token():
    text = fap_text([(0, {3: 1})]).replace("0 0 1 0", "0 0 2 0", 1)
    expect_error(text, 2, column=5, match="entry 3 should be 0 or 1, found '2'")


def test_error_missing_header():
    text = "\n".join(fap_text([(0, {3: 1})]).split("\n")[1:])
    expect_error(text, 1, column=1, match="missing header")


def test_error_empty_file_and_comments_only():
    expect_error("", 1, match="empty FAP file")
    expect_error("# nothing\n\n# here\n", 4, match="empty FAP file")


def test_error_bad_header_fields():
    expect_error("2.1 x\n", 1, match="expected a header line")
    expect_error("v2 x 25 1\n", 1, column=1, match="version number")
    expect_error("2.1 x fast 1\n", 1, column=7, match="positive frame rate")
    expect_error("2.1 x 0 1\n", 1, column=7, match="positive frame rate")
    expect_error("2.1 x 25 many\n", 1, column=10, match="number of frames")


def test_error_file_ends_after_mask_line():
    text = fap_text([(0, {3: 1})]) + "0 " * 68 + "\n"
    expect_error(text, 5, match="ends after a mask line")


def test_error_non_increasing_frame_numbers():
    expect_error(fap_text([(0, {3: 1}), (2, {3: 1}), (2, {3: 1})]), 7, column=1,
                 match="frame number 2 is not greater than the previous frame number 2")
    expect_error(fap_text([(3, {3: 1}), (1, {3: 1})]), 5, match="not greater")


def test_error_bad_frame_number():
    expect_error(fap_text([(-1, {3: 1})]), 3, column=1, match="frame number")
    expect_error(fap_text([(0.5, {3: 1})]), 3, column=1, match="frame number")


def test_error_cut_flag_is_one():
    lines = fap_text([(0, {3: 1}), (1, {3: 1}), (2, {3: 1})]).split("\n")
    lines[3] += " 0 1"                                  # a 70-entry line with a 1 at entry 70
    expect_error("\n".join(lines), 4, match="entry 70 is 1")


def test_error_greta_dummy_flag_set():
    lines = fap_text([(0, {3: 1})], masklen=69).split("\n")
    lines[1] = lines[1][:-1] + "1"
    expect_error("\n".join(lines), 2, match="entry 69 is 1")


# ---------------------------------------------------------------- files, stdin, encodings

def test_read_fap_path_stdin_and_latin1(tmp_path, monkeypatch):
    text = fap_text([(0, {3: 42})], header="2.1 caf\u00e9 25 {n}")
    p = tmp_path / "a.fap"
    p.write_bytes(text.encode("latin-1"))
    assert read_fap(p).name == "caf\u00e9"
    p.write_bytes(text.encode("utf-8"))
    assert read_fap(p).name == "caf\u00e9"
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(text.encode("utf-8"))))
    t = read_fap("-")
    assert t.values[0, 2] == 42


def test_error_message_names_the_file(tmp_path):
    p = tmp_path / "broken.fap"
    p.write_text("2.1 x 25 1\n" + "0 " * 68 + "\n0 5\n")
    with pytest.raises(ParseError, match=r"broken\.fap:3:3: .*found 1"):
        read_fap(p)


# ---------------------------------------------------------------- writers

def small_track():
    t = FapTrack.empty(2, 25.0, "my anim")
    t.mask[0, [0, 2, 47]] = True
    t.viseme[0] = [5, 0, 63, 0]
    t.values[0, 2] = 120
    t.values[0, 47] = -3000
    t.mask[1, [1, 2]] = True
    t.expression[1] = [2, 63, 0, 0, 0, 0]
    t.values[1, 2] = 100
    t.frame_numbers[:] = [0, 3]
    return t


def test_write_21_exact_text():
    text = write_fap(small_track())
    lines = text.split("\n")
    assert lines[0] == "2.1 my anim 25 2"
    assert lines[1].split() == ["1", "0", "1"] + ["0"] * 44 + ["1"] + ["0"] * 20
    assert lines[2] == "0 5 0 63 0 120 -3000"
    assert lines[4] == "3 2 63 0 0 0 0 100"
    assert text.endswith("\n") and "\r" not in text and len(lines) == 6


def test_write_xface_crlf_and_one_token_name():
    text = write_fap(small_track(), "xface")
    assert text.startswith("2.1 my_anim 25 4 \r\n")       # frames 0 and 3: length 4
    assert text.count("\r\n") == 5 and text.count("\n") == 5
    assert "\r\n0 5 0 63 0 120 -3000 \r\n" in text


def test_write_greta_69_masks_single_values_when_lossless():
    t = small_track()
    text = write_fap(t, "greta")
    lines = text.split("\n")
    assert len(lines[1].split()) == 69 and lines[1].split()[-1] == "0"
    assert lines[2] == "0 5 120 -3000" and lines[4] == "3 2 100"
    t.viseme[0] = [5, 1, 63, 0]                        # not (v, 0, 63, 0): full form kept
    assert write_fap(t, "greta").split("\n")[2] == "0 5 1 63 0 120 -3000"


def test_write_20_and_unknown_dialect():
    assert write_fap(small_track(), "2.0").startswith("2.0 my anim 25 2\n")
    with pytest.raises(ValueError, match="unknown FAP dialect"):
        write_fap(small_track(), "visage")


def test_write_fractional_frame_rate_and_empty_name():
    t = small_track()
    t.frame_rate, t.name = 29.97, ""
    text = write_fap(t)
    assert text.startswith("2.1 untitled 29.97 2\n")
    assert parse_fap(text).frame_rate == 29.97


# ---------------------------------------------------------------- round-trip property

names = st.text(alphabet="abcXYZ019_.-\\:é", min_size=1, max_size=12).filter(lambda s: s.strip())


@st.composite
def fap_tracks(draw):
    n = draw(st.integers(0, 6))
    gaps = draw(st.lists(st.integers(1, 5), min_size=n, max_size=n))
    start = draw(st.integers(0, 100))
    fn = np.cumsum([start] + gaps[:-1]) if n else np.zeros(0, np.int64)
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    mask = rng.random((n, 68)) < draw(st.sampled_from([0.0, 0.1, 0.5, 1.0]))
    values = rng.integers(-70000, 70000, (n, 68)) * mask
    values[:, :2] = 0
    viseme = rng.integers(0, 64, (n, 4)) * mask[:, :1]
    expression = rng.integers(0, 64, (n, 6)) * mask[:, 1:2]
    # Greta's lossless single-value forms appear now and then
    for f in range(n):
        if rng.random() < 0.3:
            viseme[f, 1:] = (0, 63, 0) if mask[f, 0] else 0
        if rng.random() < 0.3:
            expression[f, 1:] = (63, 0, 0, 0, 0) if mask[f, 1] else 0
    rate = draw(st.sampled_from([25.0, 30.0, 2.0, 29.97, 12.5, 1000.0]))
    return FapTrack(rate, fn, mask, values, viseme, expression, draw(names))


@settings(max_examples=60, deadline=None)
@given(fap_tracks(), st.sampled_from(sorted(FAP_DIALECTS)))
def test_round_trip_property(track, dialect):
    text = write_fap(track, dialect)
    back, msgs = read_recording(parse_fap, text)
    assert back.equals(track)
    assert back.frame_rate == track.frame_rate
    assert back.name == ("_".join(track.name.split()) if dialect == "xface" else track.name)
    if dialect != "greta":
        assert msgs == []                              # our own files need no repair
    else:
        assert all("69 mask entries" in m or "single value" in m for m in msgs)
