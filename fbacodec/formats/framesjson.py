"""Animation frames as JSON, parameters by name: the editable, diff-able twin of .fap/.bap.

Structure (version 1)::

    {
      "format": "fbacodec-frames",          required: tells it from a scene ("fbacodec-scene")
      "version": 1,                         required, must be 1
      "frame_rate": 25,                     frames per second (a track may override it)
      "face": {                             optional: the FAP track
        "name": "anger",                    optional, default ""
        "frame_rate": 25,                   optional, overrides the top-level rate
        "frames": [
          {"frame": 0,                      optional: default previous + 1 (first: 0)
           "faps": {"open_jaw": 120, "head_yaw": -3000},
           "viseme": {"viseme_select1": 3, "viseme_select2": 0,
                      "viseme_blend": 63, "viseme_def": 0},
           "expression": {"expression_select1": 1, "expression_intensity1": 40,
                          "expression_select2": 0, "expression_intensity2": 0,
                          "init_face": 0, "expression_def": 0}},
          ...
        ]
      },
      "body": {                             optional: the BAP track, same layout
        "name": "wave",
        "frames": [{"frame": 0, "baps": {"r_shoulder_abduct": 90000}}, ...]
      },
      "info": {...}                         optional, free-form (Animation.info)
    }

Semantics:

* a parameter is masked (transmitted) in a frame exactly when its name appears in that frame's
  ``faps`` / ``baps`` object; FAP 1 / FAP 2 are masked when the frame has a ``viseme`` /
  ``expression`` object (missing sub-fields are 0).  Names are those of ``fbacodec.tables``
  (fba-stream.md §9.2 / §10): ``open_jaw`` ... ``pull_r_ear``, ``sacroiliac_tilt`` ...
  ``extension_bap_296``.  ``viseme`` and ``expression`` are not accepted inside ``faps``;
* values are integers (FAPU, 1e-5 rad for rotations); a number with a fraction is rounded to the
  nearest integer with one warning, anything else is a ParseError;
* frame numbers must increase (gaps allowed), as in .fap/.bap files;
* at least one of ``face`` / ``body`` is present; unknown keys are errors (a misspelt key would
  otherwise be silently ignored).  Errors name the JSON path, e.g.
  ``$.face.frames[3].faps.open_jow``.

``write_frames_json`` writes one frame per line and reads back to an equal Animation.
"""

from __future__ import annotations

import json
import math
import os
import re
import warnings
from itertools import chain

import numpy as np

from .. import native
from ..animation import EXPRESSION_FIELDS, VISEME_FIELDS, Animation, BapTrack, FapTrack
from ..errors import FormatWarning, ParseError
from ..fileio import read_input_bytes
from ..limits import LimitError, Limits, resolve
from ..tables import NUM_BAPS, NUM_FAPS, bap_by_name, baps, fap_by_name, faps
from ._asciiframes import decode_text, group_rows

FORMAT_NAME = "fbacodec-frames"
FORMAT_VERSION = 1
_MAX_ABS = 2 ** 62


class _Ctx:
    def __init__(self, source: str):
        self.source = source
        self.rounded: list[str] = []

    def error(self, path: str, message: str) -> ParseError:
        return ParseError(f"{path}: {message}", source=self.source)

    def integer(self, v, path: str, minimum: int | None = None) -> int:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.error(path, f"expected an integer, found {json.dumps(v)[:40]}")
        if isinstance(v, float):
            if not math.isfinite(v):
                raise self.error(path, f"expected an integer, found {v}")
            r = int(math.floor(abs(v) + 0.5)) * (1 if v >= 0 else -1)
            if r != v:
                self.rounded.append(path)
            v = r
        if abs(v) >= _MAX_ABS:
            raise self.error(path, f"{v} is out of range")
        if minimum is not None and v < minimum:
            raise self.error(path, f"expected an integer >= {minimum}, found {v}")
        return v

    def obj(self, v, path: str, allowed: tuple[str, ...]) -> dict:
        if not isinstance(v, dict):
            raise self.error(path, f"expected an object, found {type(v).__name__}")
        for k in v:
            if k not in allowed:
                raise self.error(f"{path}.{k}", f"unknown key (allowed: {', '.join(allowed)})")
        return v


def _frame_rate(ctx: _Ctx, v, path: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise ctx.error(path, f"expected a positive frame rate, found {json.dumps(v)[:40]}")
    return float(v)


def _frame_number(ctx: _Ctx, v, path: str) -> int:
    """A frame number: a non-negative integer (an integral float such as 3.0 is taken as 3; a
    fraction is an error, not rounded: frame numbers count frames)."""
    if isinstance(v, float) and math.isfinite(v) and not v.is_integer():
        raise ctx.error(path, f"frame number {v!r} is not an integer")
    return ctx.integer(v, path, 0)


def _named(ctx: _Ctx, d, path: str, by_name: dict, what: str, reserved: dict[str, str]):
    if not isinstance(d, dict):
        raise ctx.error(path, f"expected an object of {what} values by name")
    for name, v in d.items():
        p = f"{path}.{name}"
        if name in reserved:
            raise ctx.error(p, reserved[name])
        info = by_name.get(name)
        if info is None:
            raise ctx.error(p, f"unknown {what} name")
        yield info, ctx.integer(v, p)


def _sub(ctx: _Ctx, d, path: str, fields: tuple[str, ...]) -> list[int]:
    ctx.obj(d, path, fields)
    return [ctx.integer(d.get(k, 0), f"{path}.{k}") for k in fields]


_FACE_KEYS = ("frame", "faps", "viseme", "expression")
_BODY_KEYS = ("frame", "baps")
_RESERVED_FAPS = {"viseme": "FAP 1 goes in the frame's \"viseme\" object, not in \"faps\"",
                  "expression": "FAP 2 goes in the frame's \"expression\" object, not in \"faps\""}
_CHUNK = 4096              # frames decoded to Python objects at a time (bounded memory)
_BLOCK_CHARS = 1 << 18     # text decoded by one json.loads call (frames JSON of 256 KB)
_EMPTY: dict = {}
_MISSING = object()


class _Track:
    """One track read frame by frame: frame numbers and the transmitted values as sparse
    (row, column, value) arrays, turned into the dense track arrays only at the end, after the
    number of frames is known and checked against the limits."""

    def __init__(self, ctx: _Ctx, limits: Limits, path: str, face: bool):
        self.ctx, self.limits, self.path, self.face = ctx, limits, path, face
        self.keys = _FACE_KEYS if face else _BODY_KEYS
        self.pname = "faps" if face else "baps"
        by_name = fap_by_name() if face else bap_by_name()
        self.by_name = by_name
        # name -> column; FAP 1 and 2 have their own objects, their names are not columns
        self.column = {name: (i.fap if face else i.bap) - 1 for name, i in by_name.items()
                       if not (face and name in _RESERVED_FAPS)}
        self.n = 0
        self.prev = None
        self.numbers: list[np.ndarray] = []
        self.rows: list[np.ndarray] = []
        self.cols: list[np.ndarray] = []
        self.vals: list[np.ndarray] = []
        self.subs: dict[str, tuple[list[int], list[list[int]]]] = {"viseme": ([], []),
                                                                   "expression": ([], [])}
        self.name = ""
        self.rate = None
        self.given: set[str] = set()

    def add(self, chunk: list) -> None:
        """Frames ``self.n ..`` of the track (decoded JSON values)."""
        ctx, i0, path = self.ctx, self.n, self.path
        keys = set()
        if all(type(fr) is dict for fr in chunk):
            keys = set(chain.from_iterable(chunk))
        if not keys <= set(self.keys) or not all(type(fr) is dict for fr in chunk):
            for j, fr in enumerate(chunk):           # the first bad frame, with its path
                ctx.obj(fr, f"{path}.frames[{i0 + j}]", self.keys)
        numbers = []
        prev = self.prev
        for j, fr in enumerate(chunk):
            v = fr.get("frame", _MISSING)
            if v is _MISSING:
                fn = 0 if prev is None else prev + 1
            elif type(v) is int and 0 <= v < _MAX_ABS:
                fn = v
            else:
                fn = _frame_number(ctx, v, f"{path}.frames[{i0 + j}].frame")
            if prev is not None and fn <= prev:
                raise ctx.error(f"{path}.frames[{i0 + j}].frame",
                                f"frame number {fn} is not greater than the previous frame "
                                f"number {prev} (frame numbers must increase)")
            numbers.append(fn)
            prev = fn
        self.prev = prev
        self.numbers.append(np.array(numbers, np.int64))
        pname = self.pname
        if pname in keys:
            self._values([fr.get(pname, _EMPTY) for fr in chunk], i0)
        for sub, fields in (("viseme", VISEME_FIELDS), ("expression", EXPRESSION_FIELDS)):
            if sub in keys:
                rows, vals = self.subs[sub]
                for j, fr in enumerate(chunk):
                    if sub in fr:
                        rows.append(i0 + j)
                        vals.append(_sub(ctx, fr[sub], f"{path}.frames[{i0 + j}].{sub}", fields))
        self.n += len(chunk)

    def take(self, got: tuple) -> None:
        """The whole frames array as the compiled text core read it (``parse_frames``)."""
        _end, count, numbers, rows, cols, vals, vrows, vvals, erows, evals = got
        numbers = np.frombuffer(numbers, np.int64)
        self.numbers.append(numbers)
        self.rows.append(np.frombuffer(rows, np.int64))
        self.cols.append(np.frombuffer(cols, np.int16))
        self.vals.append(np.frombuffer(vals, np.int64))
        self.subs = {"viseme": (np.frombuffer(vrows, np.int64),
                                np.frombuffer(vvals, np.int64).reshape(-1, 4)),
                     "expression": (np.frombuffer(erows, np.int64),
                                    np.frombuffer(evals, np.int64).reshape(-1, 6))}
        self.n = count
        self.prev = int(numbers[-1]) if count else None

    def _values(self, dicts: list, i0: int) -> None:
        """The parameter objects of a chunk: vectorised when every value is a plain integer of
        a known name, else value by value (errors with their path, fractions rounded)."""
        if all(type(d) is dict for d in dicts):
            counts = np.fromiter(map(len, dicts), np.int64, len(dicts))
            total = int(counts.sum())
            try:                             # an unknown name gives None: TypeError
                cols = np.fromiter(map(self.column.__getitem__, chain.from_iterable(dicts)),
                                   np.int16, total)
            except (KeyError, TypeError):
                cols = None
            if cols is not None and set(map(type, chain.from_iterable(
                    map(dict.values, dicts)))) <= {int}:
                try:
                    v = np.fromiter(chain.from_iterable(map(dict.values, dicts)), np.int64, total)
                except OverflowError:
                    v = None
                if v is not None and not (total and np.abs(v).max() >= _MAX_ABS):
                    self.rows.append(np.repeat(np.arange(i0, i0 + len(dicts), dtype=np.int64),
                                               counts))
                    self.cols.append(cols)
                    self.vals.append(v)
                    return
        rows, cols, vals = [], [], []
        what = "FAP" if self.face else "BAP"
        reserved = _RESERVED_FAPS if self.face else {}
        for j, d in enumerate(dicts):
            p = f"{self.path}.frames[{i0 + j}].{self.pname}"
            for info, v in _named(self.ctx, d, p, self.by_name, what, reserved):
                rows.append(i0 + j)
                cols.append((info.fap if self.face else info.bap) - 1)
                vals.append(v)
        self.rows.append(np.array(rows, np.int64))
        self.cols.append(np.array(cols, np.int16))
        self.vals.append(np.array(vals, np.int64))

    def build(self, rate):
        """The FapTrack / BapTrack, after checking its size against the limits."""
        ctx, n = self.ctx, self.n
        rate = self.rate if self.rate is not None else rate
        if rate is None:
            raise ctx.error(self.path, "no frame_rate (give one at the top level or in the track)")
        width = NUM_FAPS if self.face else NUM_BAPS
        nbytes = n * (9 * width + (80 if self.face else 0))
        if nbytes > self.limits.max_decoded_bytes:
            raise LimitError("max_decoded_bytes", nbytes, self.limits.max_decoded_bytes,
                             f"bytes of the {n:,}-frame track's arrays", source=ctx.source,
                             path=self.path)
        numbers = np.concatenate(self.numbers) if self.numbers else np.zeros(0, np.int64)
        mask = np.zeros((n, width), bool)
        values = np.zeros((n, width), np.int64)
        if self.rows:
            rows, cols = np.concatenate(self.rows), np.concatenate(self.cols)
            mask[rows, cols] = True
            values[rows, cols] = np.concatenate(self.vals)
        if not self.face:
            return BapTrack(rate, numbers, mask, values, self.name)
        subs = {}
        for sub, width_ in (("viseme", 4), ("expression", 6)):
            arr = np.zeros((n, width_), np.int64)
            rows, vals = self.subs[sub]
            if len(rows):
                arr[rows] = vals
                mask[rows, 0 if sub == "viseme" else 1] = True
            subs[sub] = arr
        return FapTrack(rate, numbers, mask, values, subs["viseme"], subs["expression"],
                        self.name)


class _Reader:
    """frames JSON read as a stream: the document's structure by hand, every other value (a
    frame, a frame rate, ``info``) by the json module's own decoder from its position, so that
    a million frames never exist as Python objects at once."""

    def __init__(self, text: str, ctx: _Ctx, limits: Limits):
        self.text, self.n, self.pos = text, len(text), 0
        self.ctx, self.limits = ctx, limits
        self.ascii = None

    def json_error(self, msg: str, pos: int | None = None) -> ParseError:
        pos = self.pos if pos is None else pos
        line = self.text.count("\n", 0, pos) + 1
        return ParseError(f"not valid JSON: {msg}", source=self.ctx.source, line=line,
                          column=pos - self.text.rfind("\n", 0, pos))

    def ws(self) -> str:
        self.pos = _WS.match(self.text, self.pos).end()
        return self.text[self.pos:self.pos + 1]

    def value(self):
        try:
            v, self.pos = _DECODER.raw_decode(self.text, self.pos)
        except json.JSONDecodeError as e:
            raise self.json_error(e.msg, e.pos) from None
        except ValueError as e:     # e.g. an integer beyond Python's digit limit
            raise ParseError(f"not valid JSON: {_value_error(e)}", source=self.ctx.source) \
                from None
        except RecursionError:
            raise ParseError("JSON nested too deeply", source=self.ctx.source) from None
        return v

    def members(self):
        """The keys of the object at ``pos`` (its '{' already passed); after each key the
        caller reads the value, then asks for the next key."""
        c = self.ws()
        if c == "}":
            self.pos += 1
            return
        seen = set()
        while True:
            if c != '"':
                raise self.json_error("Expecting property name enclosed in double quotes")
            key = self.value()
            if self.ws() != ":":
                raise self.json_error("Expecting ':' delimiter")
            self.pos += 1
            self.ws()
            if key in seen:
                raise self.json_error(f"duplicate key {json.dumps(key)[:40]}")
            seen.add(key)
            yield key
            c = self.ws()
            if c == "}":
                self.pos += 1
                return
            if c != ",":
                raise self.json_error("Expecting ',' delimiter")
            self.pos += 1
            c = self.ws()

    def document(self) -> tuple[dict, dict[str, _Track]]:
        doc: dict = {}
        tracks: dict[str, _Track] = {}
        allowed = ("format", "version", "frame_rate", "face", "body", "info")
        self.pos += 1                        # '{'
        for key in self.members():
            if key not in allowed:
                raise self.ctx.error(f"$.{key}", f"unknown key (allowed: {', '.join(allowed)})")
            if key in ("face", "body") and self.text.startswith("{", self.pos):
                tracks[key] = self.track(key)
                doc[key] = True
            else:
                doc[key] = self.value()
                if key == "format":
                    _check_format(self.ctx, doc)
        if self.ws():
            raise self.json_error("Extra data")
        return doc, tracks

    def track(self, key: str) -> _Track:
        path = f"$.{key}"
        t = _Track(self.ctx, self.limits, path, key == "face")
        self.pos += 1                        # '{'
        for k in self.members():
            if k not in ("name", "frame_rate", "frames"):
                raise self.ctx.error(f"{path}.{k}", "unknown key (allowed: name, frame_rate, "
                                                    "frames)")
            t.given.add(k)
            if k == "frames" and self.text.startswith("[", self.pos):
                self.frames(t)
            elif k == "frames":
                self.value()
                raise self.ctx.error(f"{path}.frames", "expected a list of frames")
            elif k == "name":
                t.name = self.value()
                if not isinstance(t.name, str):
                    raise self.ctx.error(f"{path}.name", "expected a string")
            else:
                t.rate = _frame_rate(self.ctx, self.value(), f"{path}.frame_rate")
        if "frames" not in t.given:
            raise self.ctx.error(f"{path}.frames", "expected a list of frames")
        return t

    def frames(self, t: _Track) -> None:
        core = native.text_core()
        if core is not None:
            # a clean array in one C pass (formats/_textcore.c); None: anything to look at
            if self.ascii is None:
                self.ascii = self.text.isascii()
            got = self.ascii and core.parse_frames(
                self.text, self.pos, list(t.column.items()),
                list(VISEME_FIELDS + EXPRESSION_FIELDS) if t.face else [], t.pname, t.face,
                self.limits.max_frames)
            if got:
                t.take(got)
                self.pos = got[0]
                return
        self.pos += 1                        # '['
        if self.ws() == "]":
            self.pos += 1
            return
        chunk: list = []
        count = 0
        max_frames = self.limits.max_frames
        text = self.text
        single_until = 0                     # after a failed block: one by one up to its end
        while True:
            # a block of whole frames in one json.loads (C speed): it ends at a '}' followed by
            # ',' or ']', and parses only if that '}' ends a frame (a proper prefix of an object
            # is never JSON); else the frames up to there are taken one by one
            block = None
            span = _BLOCK_CHARS
            while block is None and self.pos >= single_until and span >= 256:
                m = _BLOCK_END.search(text, self.pos + span)  # smaller blocks near the end
                span >>= 4
                if m is not None:
                    cut = m.start()
                    try:
                        block = json.loads("[" + text[self.pos:cut + 1] + "]")
                    except (ValueError, RecursionError):
                        if span < 256:
                            single_until = cut + 1
            if block is not None:
                self.pos = cut + 1
                chunk.extend(block)
                count += len(block)
            else:
                chunk.append(self.value())
                count += 1
            if count > max_frames:
                raise LimitError("max_frames", count, max_frames, "frames of the track",
                                 source=self.ctx.source,
                                 path=f"{t.path}.frames[{max_frames}]")
            if len(chunk) >= _CHUNK:
                t.add(chunk)
                chunk = []
            c = self.ws()
            if c == "]":
                self.pos += 1
                break
            if c != ",":
                raise self.json_error("Expecting ',' delimiter")
            self.pos += 1
            self.ws()
        t.add(chunk)


_WS = re.compile(r"[ \t\n\r]*")
_BLOCK_END = re.compile(r"\}[ \t\n\r]*[,\]]")
_DECODER = json.JSONDecoder()


def _value_error(e: ValueError) -> str:
    if "integer string conversion" in str(e):
        return "an integer of more than 4,300 digits"
    return str(e)


def _check_format(ctx: _Ctx, doc: dict) -> None:
    if doc.get("format") != FORMAT_NAME:
        found = json.dumps(doc.get("format"))[:40]
        raise ctx.error("$.format", f"expected \"{FORMAT_NAME}\", found {found}")


def parse_frames_json(text: str, source: str = "<json>", *,
                      limits: Limits | None = None) -> Animation:
    """Read frames JSON text (structure in the module docstring) into an Animation.

    The frames are read one at a time and kept as sparse arrays until their number is known, so
    memory stays in proportion to the text; more frames than ``limits.max_frames``, or track
    arrays beyond ``limits.max_decoded_bytes`` (default: :func:`fbacodec.limits.current_limits`),
    is a LimitError."""
    limits = resolve(limits)
    ctx = _Ctx(source)
    reader = _Reader(text, ctx, limits)
    if reader.ws() != "{":
        try:                                 # not an object: json's own message, or the type
            doc = json.loads(text)
        except json.JSONDecodeError as e:
            raise ParseError(f"not valid JSON: {e.msg}", source=source, line=e.lineno,
                             column=e.colno) from None
        except ValueError as e:
            raise ParseError(f"not valid JSON: {_value_error(e)}", source=source) from None
        except RecursionError:
            raise ParseError("JSON nested too deeply", source=source) from None
        ctx.obj(doc, "$", ())
    doc, tracks = reader.document()
    _check_format(ctx, doc)
    if doc.get("version") != FORMAT_VERSION or isinstance(doc.get("version"), bool):
        raise ctx.error("$.version", f"expected {FORMAT_VERSION}, found "
                                     f"{json.dumps(doc.get('version'))[:40]}")
    rate = _frame_rate(ctx, doc["frame_rate"], "$.frame_rate") if "frame_rate" in doc else None
    if "face" not in doc and "body" not in doc:
        raise ctx.error("$", "expected a \"face\" or a \"body\" track (or both)")
    out = {}
    for key in ("face", "body"):
        if key in tracks:
            out[key] = tracks[key].build(rate)
        elif key in doc:
            ctx.obj(doc[key], f"$.{key}", ("name", "frame_rate", "frames"))
    info = doc.get("info", {})
    if not isinstance(info, dict):
        raise ctx.error("$.info", "expected an object")
    if ctx.rounded:
        warnings.warn(f"{source}: {len(ctx.rounded)} value(s) had a fraction and were rounded to "
                      f"the nearest integer (first at {ctx.rounded[0]})", FormatWarning,
                      stacklevel=2)
    return Animation(face=out.get("face"), body=out.get("body"), info=dict(info))


def read_frames_json(path: str | os.PathLike, source: str | None = None, *,
                     limits: Limits | None = None) -> Animation:
    """Read a frames JSON file (``-`` = stdin)."""
    text = decode_text(read_input_bytes(path))
    return parse_frames_json(text, source or ("<stdin>" if str(path) == "-" else str(path)),
                             limits=limits)


def _rate_json(r: float):
    return int(r) if float(r).is_integer() else float(r)


def _dump(v) -> str:
    return json.dumps(v, separators=(", ", ": "), ensure_ascii=False)


def _track_json(track, body: str, rate) -> str:
    head = [f'"name": {_dump(track.name)}']
    if _rate_json(track.frame_rate) != rate:
        head.append(f'"frame_rate": {_dump(_rate_json(track.frame_rate))}')
    return ("{\n    " + ",\n    ".join(head) + ',\n    "frames": [\n' + body
            + ("\n" if body else "") + "    ]\n  }")


def _template(names, m, face: bool) -> tuple[str, list[int]]:
    """The %-template of the frames with mask ``m`` and the columns that fill it, of the table
    [frame number, values, viseme (face), expression (face)]."""
    cols = [k for k in range(2 if face else 0, len(m)) if m[k]]
    params = ", ".join(f"{_dump(names[k])}: %d" for k in cols)
    parts = ['"frame": %d', f'"{"faps" if face else "baps"}": {{{params}}}']
    fill = [0] + [1 + k for k in cols]
    if face and m[0]:
        parts.append('"viseme": {' + ", ".join(f'"{f}": %d' for f in VISEME_FIELDS) + "}")
        fill += range(1 + len(m), 5 + len(m))
    if face and m[1]:
        parts.append('"expression": {' + ", ".join(f'"{f}": %d' for f in EXPRESSION_FIELDS)
                     + "}")
        fill += range(5 + len(m), 11 + len(m))
    return "      {" + ", ".join(parts) + "}", fill


def _frame_body(track, face: bool) -> str:
    """One line per frame, ``      {"frame": N, "faps": {...}, ...}`` as json.dumps writes it,
    joined by ",\n": the frames that share a mask share one %-template, filled from the arrays
    (by the compiled text core in one pass, else row by row)."""
    n = track.nframes
    if not n:
        return ""
    names = [f.name for f in faps()] if face else [b.name for b in baps()]
    core = native.text_core()
    if core is not None:
        uniq, groups = group_rows(np.asarray(track.mask, dtype=bool))
        table = [track.frame_numbers[:, None], track.values]
        if face:
            table += [track.viseme, track.expression]
        table = np.ascontiguousarray(np.concatenate(table, axis=1), dtype=np.int64)
        pieces, columns = [], []
        for m in uniq:
            template, fill = _template(names, m, face)
            pieces.append([p.encode("utf-8") for p in (template + ",\n").split("%d")])
            columns.append(fill)
        return core.fill_templates(table, groups, pieces, columns)[:-2].decode("utf-8")
    packed = np.packbits(track.mask, axis=1)
    keys = np.ascontiguousarray(packed).view(np.dtype((np.void, packed.shape[1]))).ravel()
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    order = np.argsort(inverse, kind="stable")
    bounds = np.cumsum(np.bincount(inverse.ravel()))
    lines: list = [None] * n
    start = 0
    for u, stop in enumerate(bounds.tolist()):
        rows = order[start:stop]
        start = stop
        template, fill = _template(names, track.mask[first[u]], face)
        table = [track.frame_numbers[rows][:, None], track.values[rows]]
        if face:
            table += [track.viseme[rows], track.expression[rows]]
        for r, a in zip(rows.tolist(), np.concatenate(table, axis=1)[:, fill].tolist()):
            lines[r] = template % tuple(a)
    return ",\n".join(lines)


def write_frames_json(animation: Animation | FapTrack | BapTrack) -> str:
    """Frames JSON text (structure in the module docstring) for an Animation or a single track.
    ``info`` is written when it is JSON-serialisable (it is free-form) and not empty."""
    if isinstance(animation, FapTrack):
        animation = Animation(face=animation)
    elif isinstance(animation, BapTrack):
        animation = Animation(body=animation)
    face, body = animation.face, animation.body
    if face is None and body is None:
        raise ValueError("the animation has neither a face nor a body track")
    rate = _rate_json((face or body).frame_rate)
    parts = [f'"format": "{FORMAT_NAME}"', f'"version": {FORMAT_VERSION}', f'"frame_rate": {_dump(rate)}']
    if face is not None:
        parts.append('"face": ' + _track_json(face, _frame_body(face, True), rate))
    if body is not None:
        parts.append('"body": ' + _track_json(body, _frame_body(body, False), rate))
    if animation.info:
        try:
            parts.append('"info": ' + json.dumps(animation.info, ensure_ascii=False))
        except (TypeError, ValueError):
            pass
    return "{\n  " + ",\n  ".join(parts) + "\n}\n"
