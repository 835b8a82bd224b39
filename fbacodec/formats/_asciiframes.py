"""What the ASCII .fap and .bap readers share: lines, tokens, header, mask-line lengths, warnings.

Both formats are "header line, then per frame a mask line and a value line"
(fba-stream.md §12, file-formats.md §1-§3).  The rules here are the liberal-reader rules of
file-formats.md §3 and fba-stream-notes.md item 10:

* lines whose first non-blank character is ``#`` are comments, anywhere; blank lines are skipped;
  LF, CRLF and lone CR end lines; tokens are separated by any whitespace (TABs occur);
* the header is ``VERSION NAME... FPS NFRAMES``, parsed from both ends (a name may hold spaces);
  NFRAMES is advisory: it may count the frame records or give the sequence length (last frame
  number + 1); anything else is a warning;
* the length of a mask line is tolerated: every line is first brought to the file's usual length
  (the most common one), then the usual length is mapped to the track's column count.  A flag
  that would have to be cut away but is 1 cannot be repaired and is a ParseError;
* a value written with a fraction is rounded to the nearest integer (half away from zero), with
  one warning per file: the format is integers (fba-stream.md §12.1 "Low-level values are
  integers in FAPU"), and a fraction can only come from a tool that computed in floats;
* frame numbers must be non-negative integers and strictly increasing (gaps allowed): the visage
  encoder reads frames forward by number (fba-stream.md §12.1) and the FBA stream's skip counts
  need increasing numbers, so a repeated or decreasing number is a ParseError rather than
  something a reader could repair without guessing the order.

Repaired oddities are collected and issued at the end as one ``FormatWarning`` each (never one
per frame).
"""

from __future__ import annotations

import math
import re
import warnings
from collections import Counter
from dataclasses import dataclass

import numpy as np

from .. import native
from ..errors import FormatWarning, ParseError

_LINE_SPLIT = re.compile(r"\r\n|\n|\r")
_TOKEN = re.compile(r"\S+")
_INT = re.compile(r"[+-]?[0-9]+\Z")
_FLOAT = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?\Z")
_INT64_LIMIT = 2 ** 62   # far beyond any FAP/BAP value; keeps numpy int64 arithmetic safe


@dataclass
class Line:
    """One non-comment, non-blank line: its 1-based physical number, tokens and their columns."""

    number: int
    tokens: list[str]
    columns: list[int]       # 1-based column of each token

    def end_column(self, text_len: int | None = None) -> int:
        if not self.tokens:
            return 1
        return self.columns[-1] + len(self.tokens[-1])


def decode_text(data: bytes) -> str:
    """Bytes of a text file -> str: UTF-8 (a BOM is dropped), falling back to Latin-1."""
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def content_lines(text: str) -> tuple[list[Line], int]:
    """The lines that carry data, and the line number just past the end (for end-of-file errors)."""
    if text.startswith("\ufeff"):
        text = text[1:]
    physical = _LINE_SPLIT.split(text)
    if physical and physical[-1] == "":
        physical.pop()
    out = []
    for i, raw in enumerate(physical, start=1):
        stripped = raw.lstrip()
        if not stripped or stripped.startswith("#"):
            continue
        toks, cols = [], []
        for m in _TOKEN.finditer(raw):
            toks.append(m.group())
            cols.append(m.start() + 1)
        out.append(Line(i, toks, cols))
    return out, len(physical) + 1


class Warnings:
    """Collects repaired oddities of one file and issues each kind once."""

    def __init__(self, source: str):
        self.source = source
        self.rounded: list[tuple[int, int]] = []      # (line, column) of values given with a fraction
        self.messages: list[str] = []

    def add(self, message: str) -> None:
        self.messages.append(message)

    def issue(self, stacklevel: int = 3) -> None:
        msgs = list(self.messages)
        if self.rounded:
            line, col = self.rounded[0]
            msgs.append(f"{len(self.rounded)} value(s) were written with a fraction and were rounded "
                        f"to the nearest integer (first at line {line}, column {col})")
        for m in msgs:
            warnings.warn(f"{self.source}: {m}", FormatWarning, stacklevel=stacklevel)


def parse_int(tok: str, line: Line, i: int, source: str, what: str, warn: Warnings | None,
              minimum: int | None = None) -> int:
    """Token ``i`` of ``line`` as an integer.  Fractions are rounded (and recorded in ``warn``) when
    ``warn`` is given, else they are an error."""
    col = line.columns[i]
    if len(tok) > 40:          # also keeps int() clear of Python's digit limit for huge tokens
        raise ParseError(f"{what}: expected an integer, found a {len(tok)}-character token",
                         source=source, line=line.number, column=col)
    if _INT.match(tok):
        v = int(tok)
    elif _FLOAT.match(tok) and warn is not None:
        x = float(tok)
        if not math.isfinite(x):
            raise ParseError(f"{what}: expected an integer, found {tok!r}", source=source,
                             line=line.number, column=col)
        v = int(math.floor(abs(x) + 0.5)) * (1 if x >= 0 else -1)
        if v != x:
            warn.rounded.append((line.number, col))
    else:
        raise ParseError(f"{what}: expected an integer, found {tok!r}", source=source,
                         line=line.number, column=col)
    if abs(v) >= _INT64_LIMIT:
        raise ParseError(f"{what}: {tok} is out of range", source=source, line=line.number, column=col)
    if minimum is not None and v < minimum:
        raise ParseError(f"{what}: expected an integer >= {minimum}, found {tok!r}", source=source,
                         line=line.number, column=col)
    return v


@dataclass
class Header:
    version: str
    name: str
    fps: float
    nframes: int
    line: Line


def _looks_like_mask(line: Line) -> bool:
    return len(line.tokens) >= 20 and all(t in ("0", "1") for t in line.tokens)


def parse_header(lines: list[Line], eof_line: int, source: str, kind: str, example: str) -> Header:
    """``VERSION NAME... FPS NFRAMES`` from the first data line (parsed from both ends)."""
    expected = f"a header line '<version> <name> <fps> <nframes>' (e.g. '{example}')"
    if not lines:
        raise ParseError(f"empty {kind} file: expected {expected}", source=source, line=eof_line)
    h = lines[0]
    if _looks_like_mask(h):
        raise ParseError(f"missing header: expected {expected}, found a mask line of "
                         f"{len(h.tokens)} flags", source=source, line=h.number, column=1)
    if len(h.tokens) < 3:
        raise ParseError(f"header: expected {expected}, found {len(h.tokens)} token(s)",
                         source=source, line=h.number, column=h.columns[0])
    version, fps_tok, count_tok = h.tokens[0], h.tokens[-2], h.tokens[-1]
    if not _FLOAT.match(version):
        raise ParseError(f"header: expected a version number such as {example.split()[0]}, "
                         f"found {version!r}", source=source, line=h.number, column=h.columns[0])
    if not _FLOAT.match(fps_tok) or not (0 < float(fps_tok) < 1e6):
        raise ParseError(f"header: expected a positive frame rate before the frame count, found "
                         f"{fps_tok!r}", source=source, line=h.number, column=h.columns[-2])
    if not _INT.match(count_tok) or len(count_tok) > 18 or int(count_tok) < 0:
        raise ParseError(f"header: expected the number of frames (a non-negative integer) at the "
                         f"end, found {count_tok!r}", source=source, line=h.number,
                         column=h.columns[-1])
    name = " ".join(h.tokens[1:-2])
    return Header(version, name, float(fps_tok), int(count_tok), h)


def frame_pairs(lines: list[Line], eof_line: int, source: str) -> list[tuple[Line, Line]]:
    """Lines after the header, paired as (mask line, value line)."""
    body = lines[1:]
    if len(body) % 2:
        raise ParseError("the file ends after a mask line: expected a value line "
                         "'<frame number> <values...>'", source=source, line=eof_line)
    return [(body[i], body[i + 1]) for i in range(0, len(body), 2)]


def _flags(line: Line, source: str) -> list[int]:
    out = []
    for i, t in enumerate(line.tokens):
        if t == "0":
            out.append(0)
        elif t == "1":
            out.append(1)
        else:
            raise ParseError(f"mask line: entry {i + 1} should be 0 or 1, found {t!r} (is a mask or "
                             f"value line missing before this line?)", source=source,
                             line=line.number, column=line.columns[i])
    return out


def _fit(flags: list[int], n: int, line: Line, source: str, why: str) -> list[int]:
    """Cut or zero-pad ``flags`` to ``n`` entries; cutting away a 1 is an error."""
    if len(flags) > n:
        for i in range(n, len(flags)):
            if flags[i]:
                raise ParseError(f"mask line has {len(flags)} entries; {why}, but entry {i + 1} "
                                 f"is 1, so the line cannot be repaired", source=source,
                                 line=line.number, column=line.columns[i])
        return flags[:n]
    return flags + [0] * (n - len(flags))


def normalise_masks(pairs: list[tuple[Line, Line]], *, columns: int, known: dict[int, str | None],
                    source: str, warn: Warnings, kind: str,
                    foreign: tuple[range, str] | None = None) -> list[list[int]]:
    """Mask flags of every frame, ``columns`` wide.

    ``known`` maps tolerated mask lengths to None (silent) or to a warning text (a known dialect
    whose extra entries are dropped, e.g. Greta's 69th FAP flag).  Lines of another length than
    the file's usual one are cut or zero-padded to it (one warning for all of them); a usual
    length not in ``known`` is cut or padded to ``columns`` with a warning, unless it lies in
    ``foreign`` = (lengths, other kind): then the file is the other kind and that is an error.
    """
    raw = [_flags(m, source) for m, _ in pairs]
    if not raw:
        return []
    counts = Counter(len(f) for f in raw)
    usual = max(counts, key=lambda n: (counts[n], n in known))
    if foreign is not None and usual in foreign[0]:
        first = next(m for f, (m, _) in zip(raw, pairs) if len(f) == usual)
        raise ParseError(f"mask lines have {usual} entries: this looks like a {foreign[1]} file, "
                         f"not a {kind} file", source=source, line=first.number, column=1)
    odd = [(m.number, len(f)) for f, (m, _) in zip(raw, pairs) if len(f) != usual]
    if odd:
        detail = ", ".join(f"line {ln}: {k}" for ln, k in odd[:5]) + (", ..." if len(odd) > 5 else "")
        warn.add(f"{len(odd)} mask line(s) had another number of entries than the file's usual "
                 f"{usual} ({detail}); they were cut or zero-padded to {usual}")
    fitted = [_fit(f, usual, m, source, f"the file's usual length is {usual}")
              if len(f) != usual else f for f, (m, _) in zip(raw, pairs)]
    if usual in known:
        if known[usual]:
            warn.add(f"{len(fitted)} frame(s) had {usual} mask entries; {known[usual]}")
    else:
        accepted = " or ".join(str(n) for n in known)
        warn.add(f"mask lines have {usual} entries ({kind} files have {accepted}); "
                 f"they were {'cut' if usual > columns else 'zero-padded'} to {columns}")
    why = f"only {columns} {kind} parameters exist"
    return [_fit(f, columns, m, source, why) if len(f) != columns else f
            for f, (m, _) in zip(fitted, pairs)]


def check_frame_number(fn: int, prev: int | None, line: Line, source: str) -> None:
    if prev is not None and fn <= prev:
        raise ParseError(f"frame number {fn} is not greater than the previous frame number {prev} "
                         f"(frame numbers must increase; gaps are allowed)", source=source,
                         line=line.number, column=line.columns[0])


def read_frame_records(text: str, source: str, *, kind: str, example: str, versions,
                       unknown_version: str, columns: int, known: dict[int, str | None],
                       foreign: tuple[range, str]):
    """The part of a .fap/.bap reader both kinds share: header, version check (an unknown
    version adds the warning ``unknown_version``, formatted with ``version``), frame records
    and their masks normalised to ``columns`` flags (:func:`normalise_masks`).  Returns
    ``(header, warn, pairs, masks)``."""
    lines, eof_line = content_lines(text)
    header = parse_header(lines, eof_line, source, kind, example)
    warn = Warnings(source)
    if header.version not in versions:
        warn.add(unknown_version.format(version=repr(header.version)))
    pairs = frame_pairs(lines, eof_line, source)
    masks = normalise_masks(pairs, columns=columns, source=source, warn=warn, kind=kind,
                            foreign=foreign, known=known)
    return header, warn, pairs, masks


def frame_number(vline: Line, prev: int | None, source: str) -> int:
    """The frame number opening value line ``vline``; it must exceed ``prev``."""
    fn = parse_int(vline.tokens[0], vline, 0, source, "frame number", None, minimum=0)
    check_frame_number(fn, prev, vline, source)
    return fn


def header_count_warning(header: Header, frame_numbers, warn: Warnings) -> None:
    """The header's NFRAMES is advisory.  It may count the frame records or give the sequence
    length (last frame number + 1, the EPFL header's "Sequence length", what Xface needs since it
    indexes frames by number); anything else is a warning."""
    nframes = len(frame_numbers)
    length = int(frame_numbers[-1]) + 1 if nframes else 0
    if header.nframes not in (nframes, length):
        warn.add(f"the header says {header.nframes} frame(s) but the file holds {nframes}; "
                 f"the header count was ignored")


def check_writable_frames(frame_numbers, kind: str) -> None:
    """A writer refuses what its reader would reject: negative or non-increasing frame numbers."""
    from ..errors import EncodeError
    fn = np.asarray(frame_numbers, dtype=np.int64)
    bad = (fn < 0)
    bad[1:] |= fn[1:] <= fn[:-1]
    if bad.any():
        i = int(np.argmax(bad))
        x = int(fn[i])
        raise EncodeError(f"cannot write a {kind} file: frame {i} has frame number {x}"
                          + (f" after {int(fn[i - 1])}" if i else "")
                          + " (frame numbers must be >= 0 and increasing)")


def format_number(x: float) -> str:
    """A frame rate as the files write it: ``25`` rather than ``25.0``; otherwise shortest repr."""
    if float(x).is_integer():
        return str(int(x))
    return repr(float(x))


def clean_name(name: str, no_spaces: bool = False) -> str:
    """A track name fit for a header line: whitespace runs become one space (``_`` when the
    dialect's readers take a single token); an empty name becomes ``untitled``."""
    parts = name.split()
    out = ("_" if no_spaces else " ").join(parts)
    return out or "untitled"


def value_count_error(value_line: Line, mask_line: Line, expected: str, found: int,
                      need: int, source: str) -> ParseError:
    """The value line does not hold as many values as its mask line asks for."""
    if found > need:
        col = value_line.columns[1 + need]
        detail = f"found {found}: the first extra value is at column {col}"
    else:
        col = value_line.end_column()
        detail = f"found only {found}"
    return ParseError(f"the mask line (line {mask_line.number}) asks for {expected} after the "
                      f"frame number; {detail}", source=source, line=value_line.number, column=col)


# -- fast path ---------------------------------------------------------------------------------
#
# A file with nothing to repair (no comments or blank lines, mask lines of the expected length,
# integer values, increasing frame numbers, values in the full layout) is read with a few numpy
# passes over the whole text instead of a token at a time.  Anything else returns None and the
# liberal reader above reads the file: its warnings and line:column errors stay the only ones.

_SPACE_BYTE = np.zeros(256, dtype=bool)
_SPACE_BYTE[[32, 9, 10]] = True
_SENTINEL = 2 ** 62
_SENTINEL_SEP = f" {_SENTINEL}\n"


@dataclass
class FastRecords:
    """What :func:`fast_records` found: ``header`` (parsed), per frame the mask row
    (``masks[group[f]]``), the frame's first value index in ``values`` (``offsets``) and its
    token count (``counts``, frame number included)."""

    header: Header
    masks: list                  # distinct mask rows (lists of 0/1, ``columns`` wide)
    group: np.ndarray            # (F,) index into masks
    values: np.ndarray           # every value token of every value line, in order
    offsets: np.ndarray          # (F,)
    counts: np.ndarray           # (F,)

    @property
    def frame_numbers(self) -> np.ndarray:
        return self.values[self.offsets]

    def tokens(self, frames: np.ndarray, count: int) -> np.ndarray:
        """(len(frames), count) tokens of the given frames (which all have ``count`` tokens)."""
        return self.values[self.offsets[frames][:, None] + np.arange(count)]


def fast_records(text: str, source: str, *, kind: str, example: str,
                 mask_entries: tuple[int, ...], columns: int) -> FastRecords | None:
    """The header and frame records of a clean file, or None (use the liberal reader).  Mask
    lines must have one of ``mask_entries`` 0/1 entries (zero-padded to ``columns``)."""
    if not text or text[0] == "\ufeff" or "#" in text:
        return None
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    body = text[:-1] if text.endswith("\n") else text
    # (a blank line shows up below as a mask line without flags or a value line without tokens)
    lines = body.split("\n")
    if len(lines) < 3 or len(lines) % 2 == 0:
        return None
    head, _eof = content_lines(lines[0])
    try:
        header = parse_header(head, 2, source, kind, example)
    except ParseError:
        return None                  # the liberal reader gives the error

    # mask lines: each distinct line parsed once
    seen: dict[str, int] = {}
    masks: list[list[int]] = []
    mlines = lines[1::2]
    group = np.empty(len(mlines), dtype=np.int64)
    width = None                 # the liberal reader fits odd lengths to the usual one: not here
    for f, m in enumerate(mlines):
        g = seen.get(m)
        if g is None:
            toks = m.split()
            if width is None:
                width = len(toks)
            if len(toks) != width or width not in mask_entries or \
                    any(t not in ("0", "1") for t in toks):
                return None
            g = seen[m] = len(masks)
            masks.append([1 if t == "1" else 0 for t in toks] + [0] * (columns - len(toks)))
        group[f] = g
    # every value line ends in a sentinel token the liberal reader would refuse (|v| >= 2**62),
    # so one parse of the whole text also gives the token count of each line
    vlines = lines[2::2]
    core = native.text_core()
    if core is not None:
        # the same test and parse in one C pass (formats/_textcore.c)
        got = core.parse_int_lines("\n".join(vlines).encode("ascii", "replace"))
        if got is None:
            return None
        values = np.frombuffer(got[0], dtype=np.int64)
        counts = np.frombuffer(got[1], dtype=np.int64)
        return _records(header, masks, group, values, counts)
    vtext = _SENTINEL_SEP.join(vlines) + _SENTINEL_SEP
    vb = vtext.encode("ascii", "replace")
    if vb.translate(None, b"0123456789+- \t\n"):
        return None                  # a fraction, a letter, another kind of space...
    raw = np.frombuffer(vb, dtype=np.uint8)
    signs = np.flatnonzero((raw == 43) | (raw == 45))
    if len(signs):
        # a sign opens a token and is followed by a digit (else fromstring reads "-" as 0)
        before = raw[signs - 1] if signs[0] > 0 else np.r_[32, raw[signs[1:] - 1]]
        after = raw[signs + 1]
        if not (_SPACE_BYTE[before].all() and ((after >= 48) & (after <= 57)).all()):
            return None
    try:
        values = np.fromstring(vtext, dtype=np.int64, sep=" ")
    except ValueError:
        return None
    ends = np.flatnonzero(values == _SENTINEL)
    if len(ends) != len(vlines):
        return None
    counts = np.diff(ends, prepend=-1) - 1
    if (counts < 1).any():
        return None
    values = np.delete(values, ends)
    if (np.abs(values) >= _INT64_LIMIT).any():
        return None                  # out of range (fromstring saturates): the reader says so
    return _records(header, masks, group, values, counts)


def _records(header, masks, group, values, counts) -> FastRecords | None:
    """FastRecords from every value token and the token count per value line; None unless the
    frame numbers are >= 0 and increasing."""
    offsets = np.zeros(len(counts), dtype=np.int64)
    np.cumsum(counts[:-1], out=offsets[1:])
    fn = values[offsets]
    if (fn < 0).any() or (len(fn) > 1 and (np.diff(fn) <= 0).any()):
        return None
    return FastRecords(header, masks, group, values, offsets, counts)


def fast_warnings(rec: FastRecords, source: str, versions, unknown_version: str) -> Warnings:
    """The warnings a clean file can still give (what :func:`read_frame_records` and
    :func:`header_count_warning` say about the header)."""
    warn = Warnings(source)
    if rec.header.version not in versions:
        warn.add(unknown_version.format(version=repr(rec.header.version)))
    return warn


_SMALL = 10000
_small_table = None


def _digit_slots(a: np.ndarray, ndigits: int) -> np.ndarray:
    """(n, ndigits + 1) bytes per value: a sign slot (NUL, or "-" set by the caller) and the
    digits right-aligned, leading positions NUL."""
    n = len(a)
    nd = np.ones(n, dtype=np.int64)
    p = 10
    for _ in range(ndigits - 1):
        nd += a >= p
        p *= 10
    m = np.zeros((n, ndigits + 1), dtype=np.uint8)
    x = a.copy()
    for k in range(ndigits):
        m[:, ndigits - k] = np.where(k < nd, 48 + x % 10, 0)
        x //= 10
    return m, nd


def _small():
    """Byte slots of every value in (-_SMALL, _SMALL), built once: a gather replaces the digit
    loop for the values animation files hold."""
    global _small_table
    if _small_table is None:
        v = np.arange(-_SMALL + 1, _SMALL, dtype=np.int64)
        m, nd = _digit_slots(np.abs(v), len(str(_SMALL - 1)))
        rows = np.flatnonzero(v < 0)
        m[rows, m.shape[1] - 1 - nd[rows]] = 45
        _small_table = m
    return _small_table


def format_int_lines(values: np.ndarray, counts: np.ndarray) -> list[str]:
    """Integers as text lines: ``counts[i]`` values per line (>= 1), one space between values.

    One numpy pass instead of ``str()`` per value: every value gets a fixed-width slot of bytes,
    right-aligned, whose unused leading positions are NUL bytes (dropped at the end), followed by
    the separator (a space, a newline after a line's last value)."""
    v = np.asarray(values, dtype=np.int64)
    n = len(v)
    if not n:
        return []
    a = np.abs(v)
    top = int(a.max())
    table = _small()
    w = max(table.shape[1], len(str(top)) + 1)
    m = np.zeros((n, w + 1), dtype=np.uint8)
    big = np.flatnonzero(a >= _SMALL)        # (frame numbers of long files, say)
    m[:, w - table.shape[1]:w] = table[np.clip(v, 1 - _SMALL, _SMALL - 1) + (_SMALL - 1)]
    if len(big):
        slots, nd = _digit_slots(a[big], w - 1)
        neg = np.flatnonzero(v[big] < 0)
        slots[neg, w - 1 - nd[neg]] = 45
        m[big, :w] = slots
    m[:, -1] = 32
    m[np.cumsum(counts) - 1, -1] = 10
    flat = m.reshape(-1)
    text = flat[flat != 0].tobytes().decode("ascii")
    return text[:-1].split("\n")


def frame_value_table(groups: np.ndarray, columns: list, table: np.ndarray):
    """Flatten the printed values of every frame: frame f prints ``table[f, columns[groups[f]]]``
    (``columns[g]`` increasing).  Returns (values in frame order, count per frame) for
    :func:`format_int_lines`."""
    colmask = np.zeros((len(columns), table.shape[1]), dtype=bool)
    for g, cols in enumerate(columns):
        colmask[g, cols] = True
    sel = colmask[groups]
    return table[sel], sel.sum(axis=1)


def frame_text(groups: np.ndarray, columns: list, table: np.ndarray, mlines: list,
               end: str) -> str:
    """The frame records of a .fap/.bap file: per frame f its mask line ``mlines[g]`` and its
    value line ``table[f, columns[g]]`` (g = ``groups[f]``), each line followed by ``end``.
    One C pass when the compiled text core is on, else numpy (:func:`format_int_lines`)."""
    core = native.text_core()
    if core is not None:
        colmask = np.zeros((len(columns), table.shape[1]), dtype=np.uint8)
        for g, cols in enumerate(columns):
            colmask[g, cols] = 1
        return core.frame_lines(np.ascontiguousarray(table, dtype=np.int64),
                                np.ascontiguousarray(groups, dtype=np.int64), colmask,
                                [m.encode("ascii") for m in mlines],
                                end.encode("ascii")).decode("ascii")
    lines = [None] * (2 * len(groups))
    lines[0::2] = [mlines[g] for g in groups.tolist()]
    lines[1::2] = format_int_lines(*frame_value_table(groups, columns, table))
    return end.join(lines) + end


def group_rows(key: np.ndarray):
    """Distinct rows of a 2-D bool array and each row's group index, in order of first use
    (numpy.unique over the rows packed into fixed-width byte strings; a file usually has one
    mask, which is tested first)."""
    n = len(key)
    if not n:
        return key[:0], np.zeros(0, dtype=np.int64)
    packed = np.ascontiguousarray(np.packbits(key, axis=1))
    if (packed == packed[0]).all():
        return key[:1], np.zeros(n, dtype=np.int64)
    rows = packed.view(np.dtype((np.void, packed.shape[1]))).ravel()
    _, first, inverse = np.unique(rows, return_index=True, return_inverse=True)
    order = np.argsort(first)                  # groups numbered in order of first use
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return key[first[order]], rank[inverse.ravel()].astype(np.int64)
