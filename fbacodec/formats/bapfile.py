"""ASCII BAP files (``.bap``, versions 3.1 / 3.2 and Greta's "2.1"): liberal reader, writers.

Layout (fba-stream.md §12.2, file-formats.md §2)::

    <version> <name> <fps> <nframes>
    <m1> ... <mN>                   one 0/1 flag per BAP 1..N (N = 186 for 3.1, 296 for 3.2,
                                    295 for Greta)
    <frame#> <one integer per masked BAP, ascending BAP number>

The reader normalises every mask line to the 296 columns of a BapTrack: 186-, 295- and 296-entry
lines are zero-padded silently (they are the three dialects in use); lines of another length are
first cut or zero-padded to the file's usual length with one warning (VREng's ``101.bap`` has
frames with 188 and 184 entries whose extra / missing entries are zeros).  The shared liberal
rules (comments, CRLF/TABs, names with spaces, advisory header counts, rounding of fractions,
strictly increasing frame numbers) are in :mod:`fbacodec.formats._asciiframes`.

Writers (:func:`write_bap`) take an explicit dialect, see :data:`BAP_DIALECTS`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ..animation import BapTrack
from ..errors import EncodeError
from ..fileio import read_input_bytes
from ..tables import NUM_BAPS
from ._asciiframes import (check_writable_frames, clean_name, decode_text, fast_records,
                           fast_warnings, format_number, frame_number,
                           frame_text, group_rows, header_count_warning, parse_int,
                           read_frame_records, value_count_error)

KNOWN_BAP_VERSIONS = ("2.1", "3.0", "3.1", "3.2")


@dataclass(frozen=True)
class BapDialect:
    name: str
    version: str
    mask_entries: int
    newline: str = "\n"


BAP_DIALECTS: dict[str, BapDialect] = {
    "3.2": BapDialect("3.2", "3.2", 296),
    "3.1": BapDialect("3.1", "3.1", 186),
    "greta": BapDialect("greta", "2.1", 295),
}


_BAP_FILE = dict(kind="BAP", example="3.2 hello.bap 15 49")
_UNKNOWN_BAP_VERSION = ("unknown BAP file version {version} (expected 3.1, 3.2 or Greta's 2.1); "
                        "read by its mask length")


def _parse_bap_fast(text: str, source: str):
    """A clean file (see :func:`._asciiframes.fast_records`) in a few numpy passes; None for
    anything else."""
    rec = fast_records(text, source, mask_entries=(186, 295, 296), columns=NUM_BAPS, **_BAP_FILE)
    if rec is None:
        return None
    n = len(rec.group)
    mask = np.array(rec.masks, dtype=bool)[rec.group] if n else np.zeros((0, NUM_BAPS), bool)
    values = np.zeros((n, NUM_BAPS), np.int64)
    for g, flags in enumerate(rec.masks):
        frames = np.flatnonzero(rec.group == g)
        on = [k for k in range(NUM_BAPS) if flags[k]]
        if (rec.counts[frames] != 1 + len(on)).any():
            return None          # a count error: the liberal reader says where
        if on:
            values[frames[:, None], np.array(on)] = rec.tokens(frames, 1 + len(on))[:, 1:]
    warn = fast_warnings(rec, source, KNOWN_BAP_VERSIONS, _UNKNOWN_BAP_VERSION)
    return rec.header, warn, rec.frame_numbers, mask, values


def parse_bap(text: str, source: str = "<bap>") -> BapTrack:
    """Read the text of a .bap file.  Raises ParseError (with line and column) on malformed
    input; issues one FormatWarning per kind of repaired oddity.  A clean file (nothing to
    repair or report) takes a vectorised path with the same result."""
    fast = _parse_bap_fast(text, source)
    if fast is not None:
        header, warn, frame_numbers, mask, values = fast
        header_count_warning(header, frame_numbers, warn)
        warn.issue()
        return BapTrack(header.fps, frame_numbers, mask, values, header.name)
    header, warn, pairs, masks = read_frame_records(
        text, source, kind="BAP", example="3.2 hello.bap 15 49", versions=KNOWN_BAP_VERSIONS,
        unknown_version="unknown BAP file version {version} (expected 3.1, 3.2 or Greta's 2.1); "
                        "read by its mask length",
        columns=NUM_BAPS, known={186: None, 295: None, 296: None},
        foreign=(range(60, 80), "FAP"))
    n = len(pairs)
    frame_numbers = np.zeros(n, np.int64)
    mask = np.zeros((n, NUM_BAPS), bool)
    values = np.zeros((n, NUM_BAPS), np.int64)
    prev = None
    for f, ((mline, vline), flags) in enumerate(zip(pairs, masks)):
        toks = vline.tokens
        frame_numbers[f] = prev = frame_number(vline, prev, source)
        on = [k for k in range(NUM_BAPS) if flags[k]]
        if len(toks) - 1 != len(on):
            raise value_count_error(vline, mline, f"{len(on)} value(s)", len(toks) - 1, len(on),
                                    source)
        mask[f, on] = True
        for j, k in enumerate(on):
            values[f, k] = parse_int(toks[1 + j], vline, 1 + j, source, f"BAP {k + 1} value", warn)
    header_count_warning(header, frame_numbers, warn)
    warn.issue()
    return BapTrack(header.fps, frame_numbers, mask, values, header.name)


def read_bap(path: str | os.PathLike, source: str | None = None) -> BapTrack:
    """Read a .bap file (``-`` = stdin); bytes are decoded as UTF-8, else Latin-1."""
    text = decode_text(read_input_bytes(path))
    return parse_bap(text, source or ("<stdin>" if str(path) == "-" else str(path)))


def write_bap(track: BapTrack, dialect: str = "3.2") -> str:
    """The text of a .bap file for ``track`` in ``dialect`` (one of :data:`BAP_DIALECTS`).

    Raises EncodeError when the dialect has too few mask entries for a masked BAP (3.1: BAPs
    187-296; greta: BAP 296).  Names: whitespace runs become one space, an empty name
    ``untitled``.
    """
    try:
        d = BAP_DIALECTS[dialect]
    except KeyError:
        raise ValueError(f"unknown BAP dialect {dialect!r}; "
                         f"choose one of {', '.join(BAP_DIALECTS)}") from None
    check_writable_frames(track.frame_numbers, ".bap")
    beyond = np.nonzero(track.mask[:, d.mask_entries:].any(axis=0))[0]
    if beyond.size:
        first = d.mask_entries + 1 + int(beyond[0])
        f = int(np.nonzero(track.mask[:, first - 1])[0][0])
        raise EncodeError(f"BAP file dialect {d.name!r} has {d.mask_entries} BAPs, but BAP {first} "
                          f"is used (frame {int(track.frame_numbers[f])}); "
                          f"use dialect '3.2'")
    out = [f"{d.version} {clean_name(track.name)} {format_number(track.frame_rate)} "
           f"{track.nframes}{d.newline}"]
    n = track.nframes
    if not n:
        return "".join(out)
    mask = np.asarray(track.mask, dtype=bool)[:, :d.mask_entries]
    uniq, groups = group_rows(mask)
    table = np.concatenate([track.frame_numbers.astype(np.int64)[:, None],
                            np.asarray(track.values, dtype=np.int64)[:, :d.mask_entries]], axis=1)
    columns = [[0] + (np.flatnonzero(m) + 1).tolist() for m in uniq]
    mlines = [" ".join("1" if b else "0" for b in m) for m in uniq]
    return "".join(out) + frame_text(groups, columns, table, mlines, d.newline)
