"""ASCII FAP files (``.fap``, versions 2.0 / 2.1): a liberal reader and dialect-explicit writers.

Layout (fba-stream.md §12.1, file-formats.md §1)::

    <version> <name> <fps> <nframes>
    <m1> ... <m68>                              one 0/1 flag per FAP 1..68
    <frame#> [FAP 1: 4 values] [FAP 2: 6 values] <one value per masked FAP 3..68>
    ... (a mask line and a value line per frame)

FAP 1 (viseme) is ``viseme_select1 viseme_select2 viseme_blend viseme_def``; FAP 2 (expression)
is ``expression_select1 expression_intensity1 expression_select2 expression_intensity2 init_face
expression_def``.

What the reader accepts beyond that (see :mod:`fbacodec.formats._asciiframes` for the shared
rules: comments, CRLF/TABs, names with spaces, advisory header counts, rounding, increasing frame
numbers):

* Greta's 69-flag mask lines: the 69th flag (Greta's unused slot) is dropped, with a warning;
  mask lines of other lengths are cut or zero-padded (warning);
* FAP 1 / FAP 2 written as a single value (Greta): chosen per value line by counting tokens
  (the 4/6-value form and the 1-value form need different counts, so the choice is never
  ambiguous); read per fba-stream-notes.md item 10 as FAP 1 = (v, 0, 63, 0) and FAP 2 =
  (v, 63, 0, 0, 0, 0), with a warning;
* version 2.0 values are kept as written (VREng's "divide by 20" is a renderer convention);
  versions other than 2.0/2.1/2.2 are read the same way, with a warning.

Writers (:func:`write_fap`) take an explicit dialect, see :data:`FAP_DIALECTS`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ..animation import FapTrack
from ..fileio import read_input_bytes
from ..tables import NUM_FAPS
from ._asciiframes import (check_writable_frames, clean_name, decode_text, fast_records,
                           fast_warnings, format_number, frame_number,
                           frame_text, group_rows, header_count_warning, parse_int,
                           read_frame_records, value_count_error)

KNOWN_FAP_VERSIONS = ("2.0", "2.1", "2.2")

# Greta's single-value FAP 1 / FAP 2, expanded per fba-stream-notes.md item 10.
GRETA_VISEME = (0, 63, 0)              # viseme_select2, viseme_blend, viseme_def
GRETA_EXPRESSION = (63, 0, 0, 0, 0)    # expression_intensity1 .. expression_def


@dataclass(frozen=True)
class FapDialect:
    """How a writer lays a FapTrack out as text."""

    name: str
    version: str
    newline: str = "\n"
    mask_entries: int = 68               # 69 for Greta (an always-0 69th flag)
    single_value_fap12: bool = False     # Greta: FAP 1 / 2 as one value when that is lossless
    trailing_space: bool = False         # Xface ends every line with a space
    name_without_spaces: bool = False    # Xface reads the name as one token
    count_is_length: bool = False        # Xface indexes frames by number: NFRAMES = last + 1


FAP_DIALECTS: dict[str, FapDialect] = {
    "2.1": FapDialect("2.1", "2.1"),
    "strict": FapDialect("strict", "2.1"),
    "2.0": FapDialect("2.0", "2.0"),
    "xface": FapDialect("xface", "2.1", newline="\r\n", trailing_space=True,
                        name_without_spaces=True, count_is_length=True),
    "greta": FapDialect("greta", "2.1", mask_entries=69, single_value_fap12=True),
}


_FAP_FILE = dict(kind="FAP", example="2.1 anger.fap 25 108")
_UNKNOWN_FAP_VERSION = "unknown FAP file version {version} (expected 2.0 or 2.1); read as 2.1"


def _parse_fap_fast(text: str, source: str):
    """A clean file (see :func:`._asciiframes.fast_records`) with FAP 1/2 in the 4/6-value form,
    in a few numpy passes; None for anything else."""
    rec = fast_records(text, source, mask_entries=(NUM_FAPS,), columns=NUM_FAPS, **_FAP_FILE)
    if rec is None:
        return None
    n = len(rec.group)
    mask = np.array(rec.masks, dtype=bool)[rec.group] if n else np.zeros((0, NUM_FAPS), bool)
    values = np.zeros((n, NUM_FAPS), np.int64)
    viseme = np.zeros((n, 4), np.int64)
    expression = np.zeros((n, 6), np.int64)
    for g, flags in enumerate(rec.masks):
        frames = np.flatnonzero(rec.group == g)
        low = [k for k in range(2, NUM_FAPS) if flags[k]]
        need = 1 + len(low) + 4 * flags[0] + 6 * flags[1]
        if (rec.counts[frames] != need).any():
            return None          # Greta's one-value FAP 1/2, or a count error: liberal reader
        t = rec.tokens(frames, need)
        pos = 1
        if flags[0]:
            viseme[frames] = t[:, 1:5]
            pos = 5
        if flags[1]:
            expression[frames] = t[:, pos:pos + 6]
            pos += 6
        if low:
            values[frames[:, None], np.array(low)] = t[:, pos:]
    warn = fast_warnings(rec, source, KNOWN_FAP_VERSIONS, _UNKNOWN_FAP_VERSION)
    return rec.header, warn, rec.frame_numbers, mask, values, viseme, expression


def parse_fap(text: str, source: str = "<fap>") -> FapTrack:
    """Read the text of a .fap file.  Raises ParseError (with line and column) on malformed
    input; issues one FormatWarning per kind of repaired oddity.  A clean file (nothing to
    repair or report) takes a vectorised path with the same result."""
    fast = _parse_fap_fast(text, source)
    if fast is not None:
        header, warn, frame_numbers, mask, values, viseme, expression = fast
        header_count_warning(header, frame_numbers, warn)
        warn.issue()
        return FapTrack(header.fps, frame_numbers, mask, values, viseme, expression, header.name)
    header, warn, pairs, masks = read_frame_records(
        text, source, kind="FAP", example="2.1 anger.fap 25 108", versions=KNOWN_FAP_VERSIONS,
        unknown_version="unknown FAP file version {version} (expected 2.0 or 2.1); read as 2.1",
        columns=NUM_FAPS, known={68: None, 69: "the 69th (Greta's unused slot) was dropped"},
        foreign=(range(150, 400), "BAP"))
    n = len(pairs)
    frame_numbers = np.zeros(n, np.int64)
    mask = np.zeros((n, NUM_FAPS), bool)
    values = np.zeros((n, NUM_FAPS), np.int64)
    viseme = np.zeros((n, 4), np.int64)
    expression = np.zeros((n, 6), np.int64)
    single = [0, 0]              # frames whose FAP 1 / FAP 2 were a single value
    prev = None
    for f, ((mline, vline), flags) in enumerate(zip(pairs, masks)):
        toks = vline.tokens
        frame_numbers[f] = prev = frame_number(vline, prev, source)
        m1, m2 = flags[0], flags[1]
        low = [k for k in range(2, NUM_FAPS) if flags[k]]
        found = len(toks) - 1
        layout = None
        for a1 in ((4, 1) if m1 else (0,)):
            for a2 in ((6, 1) if m2 else (0,)):
                if len(low) + a1 + a2 == found:
                    layout = (a1, a2)
        if layout is None:
            need = len(low) + 4 * m1 + 6 * m2
            what = f"{need} value(s)"
            if m1 or m2:
                what += (f" ({'FAP 1 as 4 values, ' if m1 else ''}"
                         f"{'FAP 2 as 6 values, ' if m2 else ''}then {len(low)} low-level FAPs;"
                         f" or {len(low) + m1 + m2} with FAP 1/2 as one value each)")
            raise value_count_error(vline, mline, what, found, need, source)
        mask[f] = np.array(flags, bool)
        pos = 1

        def take(k, what):
            return parse_int(toks[pos + k], vline, pos + k, source, what, warn)

        if m1:
            if layout[0] == 4:
                viseme[f] = [take(k, "FAP 1 (viseme)") for k in range(4)]
            else:
                viseme[f] = (take(0, "FAP 1 (viseme)"),) + GRETA_VISEME
                single[0] += 1
            pos += layout[0]
        if m2:
            if layout[1] == 6:
                expression[f] = [take(k, "FAP 2 (expression)") for k in range(6)]
            else:
                expression[f] = (take(0, "FAP 2 (expression)"),) + GRETA_EXPRESSION
                single[1] += 1
            pos += layout[1]
        for j, k in enumerate(low):
            values[f, k] = take(j, f"FAP {k + 1} value")
    if single[0]:
        warn.add(f"{single[0]} frame(s) gave FAP 1 (viseme) as a single value (Greta); read as "
                 f"viseme_select1 = value, viseme_select2 = 0, viseme_blend = 63, viseme_def = 0")
    if single[1]:
        warn.add(f"{single[1]} frame(s) gave FAP 2 (expression) as a single value (Greta); read "
                 f"as expression_select1 = value, expression_intensity1 = 63, the rest 0")
    header_count_warning(header, frame_numbers, warn)
    warn.issue()
    return FapTrack(header.fps, frame_numbers, mask, values, viseme, expression, header.name)


def read_fap(path: str | os.PathLike, source: str | None = None) -> FapTrack:
    """Read a .fap file (``-`` = stdin); bytes are decoded as UTF-8, else Latin-1."""
    text = decode_text(read_input_bytes(path))
    return parse_fap(text, source or ("<stdin>" if str(path) == "-" else str(path)))


def write_fap(track: FapTrack, dialect: str = "2.1") -> str:
    """The text of a .fap file for ``track`` in ``dialect`` (one of :data:`FAP_DIALECTS`).

    Every dialect carries every FapTrack losslessly as far as this package's reader is
    concerned; Greta's single-value FAP 1 / FAP 2 is used only where it is lossless
    (FAP 1 = (v, 0, 63, 0), FAP 2 = (v, 63, 0, 0, 0, 0)), else the full form is written.
    Names: whitespace runs become one space (``_`` for xface), an empty name ``untitled``.
    The header's frame count is the number of frames, except for xface: last frame number + 1
    (Xface stores frame FRAMENO at index FRAMENO of an NFRAMES array).
    """
    try:
        d = FAP_DIALECTS[dialect]
    except KeyError:
        raise ValueError(f"unknown FAP dialect {dialect!r}; "
                         f"choose one of {', '.join(FAP_DIALECTS)}") from None
    check_writable_frames(track.frame_numbers, ".fap")
    end = (" " if d.trailing_space else "") + d.newline
    count = track.nframes
    if d.count_is_length and count:
        count = max(count, int(track.frame_numbers[-1]) + 1)
    out = [f"{d.version} {clean_name(track.name, d.name_without_spaces)} "
           f"{format_number(track.frame_rate)} {count}{end}"]
    n = track.nframes
    if not n:
        return "".join(out)
    pad = ["0"] * (d.mask_entries - NUM_FAPS)
    mask = np.asarray(track.mask, dtype=bool)
    vis = np.asarray(track.viseme, dtype=np.int64)
    exp = np.asarray(track.expression, dtype=np.int64)
    # Greta's one-value FAP 1 / FAP 2 where lossless
    vis1 = mask[:, 0] & (vis[:, 1:] == GRETA_VISEME).all(axis=1) if d.single_value_fap12 \
        else np.zeros(n, bool)
    exp1 = mask[:, 1] & (exp[:, 1:] == GRETA_EXPRESSION).all(axis=1) if d.single_value_fap12 \
        else np.zeros(n, bool)
    # frames that print the same columns are formatted together: (mask, vis1, exp1) groups
    uniq, groups = group_rows(np.concatenate([mask, vis1[:, None], exp1[:, None]], axis=1))
    table = np.concatenate([track.frame_numbers.astype(np.int64)[:, None], vis, exp,
                            np.asarray(track.values, dtype=np.int64)[:, 2:]], axis=1)
    columns = []
    mlines = []
    for row in uniq:
        m = row[:NUM_FAPS]
        cols = [0]
        if m[0]:
            cols += [1] if row[NUM_FAPS] else [1, 2, 3, 4]
        if m[1]:
            cols += [5] if row[NUM_FAPS + 1] else [5, 6, 7, 8, 9, 10]
        cols += [11 + k - 2 for k in range(2, NUM_FAPS) if m[k]]
        columns.append(cols)
        mlines.append(" ".join(["1" if b else "0" for b in m] + pad))
    out.append(frame_text(groups, columns, table, mlines, end))
    return "".join(out)
