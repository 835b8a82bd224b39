""".fap/.bap vectorised reading and writing (formats/_asciiframes fast path) against the liberal
per-token reader and a per-frame reference writer: the same tracks, warnings, errors and text."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import needs_realdata
from paths import REALDATA

import fbacodec.formats.bapfile as B
import fbacodec.formats.fapfile as F
from fbacodec.animation import BapTrack, FapTrack
from fbacodec.errors import FbaCodecError, FormatWarning


def outcome(parse, text, liberal_only: bool, monkeypatch_target):
    """(track arrays or error, warnings) of one parse, with or without the fast path."""
    mod, name = monkeypatch_target
    saved = getattr(mod, name)
    if liberal_only:
        setattr(mod, name, lambda *a: None)
    try:
        with warnings.catch_warnings(record=True) as rec:
            warnings.simplefilter("always")
            try:
                t = parse(text, "f")
                res = [t.name, t.frame_rate] + [a.tolist() for a in _arrays(t)]
            except FbaCodecError as e:
                res = (type(e).__name__, str(e))
    finally:
        setattr(mod, name, saved)
    assert all(issubclass(w.category, FormatWarning) for w in rec)
    return res, [str(w.message) for w in rec]


def _arrays(t):
    if isinstance(t, FapTrack):
        return t.frame_numbers, t.mask, t.values, t.viseme, t.expression
    return t.frame_numbers, t.mask, t.values


def same_fap(text):
    fast = outcome(F.parse_fap, text, False, (F, "_parse_fap_fast"))
    assert fast == outcome(F.parse_fap, text, True, (F, "_parse_fap_fast"))
    return fast


def same_bap(text):
    fast = outcome(B.parse_bap, text, False, (B, "_parse_bap_fast"))
    assert fast == outcome(B.parse_bap, text, True, (B, "_parse_bap_fast"))
    return fast


def _real(kind):
    return sorted(REALDATA.glob(f"{kind}/*.{kind}")) if REALDATA.is_dir() else []


@needs_realdata
@pytest.mark.parametrize("path", _real("fap") + _real("bap"), ids=lambda p: p.name)
def test_real_files_read_the_same(path):
    text = F.decode_text(path.read_bytes())
    (same_fap if path.suffix == ".fap" else same_bap)(text)


def test_the_fast_path_is_taken_for_clean_files():
    text = "2.1 x 25 2\n" + " ".join(["1"] * 68) + "\n0 " + " ".join(["1"] * 76) + "\n" + \
        " ".join(["0"] * 68) + "\n1\n"
    assert F._parse_fap_fast(text, "f") is not None
    assert same_fap(text)[1] == []


@pytest.mark.parametrize("text", [
    "2.1 x 25 1\n# comment\n" + " ".join(["0"] * 68) + "\n0\n",
    "2.1 x 25 1\r\n" + " ".join(["0"] * 68) + "\r\n0\r\n",
    "2.1 x 25 1\n\n" + " ".join(["0"] * 68) + "\n0\n",
    "2.1 x 25 1\n" + " ".join(["0"] * 69) + "\n0\n",
    "2.1 x 25 1\n" + " ".join(["0"] * 67 + ["1"]) + "\n0 2.5\n",
    "2.1 x 25 1\n" + " ".join(["0"] * 67 + ["1"]) + "\n0 - \n",
    "2.1 x 25 1\n" + " ".join(["0"] * 67 + ["1"]) + "\n0 + 5\n",
    "2.1 x 25 1\n" + " ".join(["0"] * 67 + ["1"]) + "\n0 5-3\n",
    "2.1 x 25 1\n" + " ".join(["0"] * 67 + ["1"]) + "\n0 99999999999999999999\n",
    "2.1 x 25 1\n" + " ".join(["0"] * 67 + ["1"]) + "\n0 4611686018427387904\n",
    "2.1 x 25 2\n" + " ".join(["0"] * 68) + "\n3\n" + " ".join(["0"] * 68) + "\n3\n",
    "2.1 x 25 1\n" + " ".join(["1"] * 2 + ["0"] * 66) + "\n0 5 63\n",      # Greta one-value
    "3.0 x 25 1\n" + " ".join(["0"] * 68) + "\n0\n",                        # unknown version
    "2.1 x 25 7\n" + " ".join(["0"] * 68) + "\n0\n",                        # header count
    "2.1 x 25 1\n" + " ".join(["0"] * 68) + "\n0\u00a01\n",
], ids=range(15))
def test_odd_files_read_the_same(text):
    same_fap(text)


ALPHABET = [" ", "\t", "\n", "\r", "#", ".", "-", "+", "0", "1", "7", "x", "\u00a0",
            "9" * 19, "\n\n", "\r\n"]


@st.composite
def fap_tracks(draw):
    n = draw(st.integers(1, 6))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    mask = rng.random((n, 68)) < draw(st.sampled_from([0.0, 0.3, 1.0]))
    values = rng.integers(-20000, 20000, (n, 68)) * mask
    values[:, :2] = 0                              # FAP 1/2 live in viseme / expression
    vis = np.stack([rng.integers(0, 15, n), rng.integers(0, 15, n), rng.integers(0, 64, n),
                    rng.integers(0, 2, n)], axis=1)
    if draw(st.booleans()):
        vis[:, 1:] = (0, 63, 0)                    # Greta's one-value form applies
    exp = np.stack([rng.integers(0, 7, n), rng.integers(0, 64, n), rng.integers(0, 7, n),
                    rng.integers(0, 64, n), rng.integers(0, 2, n), rng.integers(0, 2, n)], axis=1)
    fn = np.cumsum(rng.integers(1, draw(st.sampled_from([2, 5000])), n)) - 1
    return FapTrack(draw(st.sampled_from([25.0, 29.97, 12.5])), fn, mask, values,
                    vis * mask[:, :1], exp * mask[:, 1:2], draw(st.sampled_from(["a b", "x"])))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fap_tracks(), st.sampled_from(sorted(F.FAP_DIALECTS)), st.data())
def test_mutated_fap_files_read_the_same(track, dialect, data):
    text = F.write_fap(track, dialect)
    res, _w = same_fap(text)
    assert res[2:] == [a.tolist() for a in _arrays(track)]
    for _ in range(data.draw(st.integers(1, 3), label="edits")):
        at = data.draw(st.integers(0, len(text)), label="at")
        if data.draw(st.booleans(), label="delete"):
            text = text[:at] + text[at + 1:]
        else:
            text = text[:at] + data.draw(st.sampled_from(ALPHABET), label="insert") + text[at:]
    same_fap(text)


def reference_write_fap(track, dialect):
    """The per-frame writer (the implementation before the vectorised one)."""
    d = F.FAP_DIALECTS[dialect]
    end = (" " if d.trailing_space else "") + d.newline
    count = track.nframes
    if d.count_is_length and count:
        count = max(count, int(track.frame_numbers[-1]) + 1)
    out = [f"{d.version} {F.clean_name(track.name, d.name_without_spaces)} "
           f"{F.format_number(track.frame_rate)} {count}{end}"]
    pad = ["0"] * (d.mask_entries - 68)
    for f in range(track.nframes):
        m = track.mask[f]
        out.append(" ".join(["1" if b else "0" for b in m] + pad) + end)
        vals = [str(int(track.frame_numbers[f]))]
        if m[0]:
            vis = [int(x) for x in track.viseme[f]]
            vals += vis[:1] if d.single_value_fap12 and tuple(vis[1:]) == F.GRETA_VISEME else vis
        if m[1]:
            exp = [int(x) for x in track.expression[f]]
            vals += exp[:1] if d.single_value_fap12 and tuple(exp[1:]) == F.GRETA_EXPRESSION \
                else exp
        vals += [str(int(track.values[f, k])) for k in range(2, 68) if m[k]]
        out.append(" ".join(str(v) for v in vals) + end)
    return "".join(out)


@settings(max_examples=100, deadline=None)
@given(fap_tracks(), st.sampled_from(sorted(F.FAP_DIALECTS)))
def test_fap_writer_equals_the_per_frame_writer(track, dialect):
    assert F.write_fap(track, dialect) == reference_write_fap(track, dialect)


@st.composite
def bap_tracks(draw):
    n = draw(st.integers(1, 5))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    width = draw(st.sampled_from([186, 295, 296]))
    mask = np.zeros((n, 296), bool)
    mask[:, :width] = rng.random((n, width)) < draw(st.sampled_from([0.0, 0.05, 1.0]))
    values = rng.integers(-10**6, 10**6, (n, 296)) * mask
    fn = np.cumsum(rng.integers(1, 40, n))
    return BapTrack(15.0, fn, mask, values, "b"), width


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(bap_tracks(), st.data())
def test_bap_files_write_and_read_the_same(case, data):
    track, width = case
    dialect = {186: "3.1", 295: "greta", 296: "3.2"}[width]
    text = B.write_bap(track, dialect)
    ref = [B.BAP_DIALECTS[dialect].version + f" b 15 {track.nframes}"]
    for f in range(track.nframes):
        m = track.mask[f, :width]
        ref.append(" ".join("1" if b else "0" for b in m))
        ref.append(" ".join([str(int(track.frame_numbers[f]))] +
                            [str(int(v)) for v in track.values[f, np.nonzero(m)[0]]]))
    assert text == "\n".join(ref) + "\n"
    res, _w = same_bap(text)
    assert res[2:] == [a.tolist() for a in _arrays(track)]
    at = data.draw(st.integers(0, len(text)))
    same_bap(text[:at] + data.draw(st.sampled_from(ALPHABET)) + text[at:])
