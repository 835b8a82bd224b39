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
import warnings

import numpy as np

from ..animation import EXPRESSION_FIELDS, VISEME_FIELDS, Animation, BapTrack, FapTrack
from ..errors import FormatWarning, ParseError
from ..fileio import read_input_bytes
from ..tables import NUM_BAPS, NUM_FAPS, bap_by_name, baps, fap_by_name, faps
from ._asciiframes import decode_text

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


def _frames(ctx: _Ctx, track: dict, path: str) -> list:
    frames = track.get("frames")
    if not isinstance(frames, list):
        raise ctx.error(f"{path}.frames", "expected a list of frames")
    return frames


def _frame_numbers(ctx: _Ctx, frames: list, path: str, frame_keys: tuple[str, ...]):
    out, prev = [], None
    for i, fr in enumerate(frames):
        p = f"{path}.frames[{i}]"
        ctx.obj(fr, p, frame_keys)
        fn = ctx.integer(fr["frame"], f"{p}.frame", 0) if "frame" in fr else \
            (0 if prev is None else prev + 1)
        if prev is not None and fn <= prev:
            raise ctx.error(f"{p}.frame", f"frame number {fn} is not greater than the previous "
                                          f"frame number {prev} (frame numbers must increase)")
        out.append(fn)
        prev = fn
    return np.array(out, np.int64)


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


def _track_head(ctx: _Ctx, track, rate, path: str, frame_keys: tuple[str, ...]):
    """What a face and a body track share: their keys, frame rate (the track's, else the
    top-level ``rate``), frames and frame numbers -> ``(rate, frames, frame_numbers)``."""
    ctx.obj(track, path, ("name", "frame_rate", "frames"))
    if "frame_rate" in track:
        rate = _frame_rate(ctx, track["frame_rate"], f"{path}.frame_rate")
    if rate is None:
        raise ctx.error(path, "no frame_rate (give one at the top level or in the track)")
    frames = _frames(ctx, track, path)
    return rate, frames, _frame_numbers(ctx, frames, path, frame_keys)


def _face(ctx: _Ctx, face, rate, path: str = "$.face") -> FapTrack:
    rate, frames, fn = _track_head(ctx, face, rate, path, ("frame", "faps", "viseme", "expression"))
    n = len(frames)
    t = FapTrack(rate, fn, np.zeros((n, NUM_FAPS), bool), np.zeros((n, NUM_FAPS), np.int64),
                 np.zeros((n, 4), np.int64), np.zeros((n, 6), np.int64), _name(ctx, face, path))
    reserved = {"viseme": "FAP 1 goes in the frame's \"viseme\" object, not in \"faps\"",
                "expression": "FAP 2 goes in the frame's \"expression\" object, not in \"faps\""}
    for i, fr in enumerate(frames):
        p = f"{path}.frames[{i}]"
        for info, v in _named(ctx, fr.get("faps", {}), f"{p}.faps", fap_by_name(), "FAP", reserved):
            t.mask[i, info.fap - 1] = True
            t.values[i, info.fap - 1] = v
        if "viseme" in fr:
            t.mask[i, 0] = True
            t.viseme[i] = _sub(ctx, fr["viseme"], f"{p}.viseme", VISEME_FIELDS)
        if "expression" in fr:
            t.mask[i, 1] = True
            t.expression[i] = _sub(ctx, fr["expression"], f"{p}.expression", EXPRESSION_FIELDS)
    return t


def _body(ctx: _Ctx, body, rate, path: str = "$.body") -> BapTrack:
    rate, frames, fn = _track_head(ctx, body, rate, path, ("frame", "baps"))
    n = len(frames)
    t = BapTrack(rate, fn, np.zeros((n, NUM_BAPS), bool), np.zeros((n, NUM_BAPS), np.int64),
                 _name(ctx, body, path))
    for i, fr in enumerate(frames):
        p = f"{path}.frames[{i}].baps"
        for info, v in _named(ctx, fr.get("baps", {}), p, bap_by_name(), "BAP", {}):
            t.mask[i, info.bap - 1] = True
            t.values[i, info.bap - 1] = v
    return t


def _name(ctx: _Ctx, track: dict, path: str) -> str:
    name = track.get("name", "")
    if not isinstance(name, str):
        raise ctx.error(f"{path}.name", "expected a string")
    return name


def parse_frames_json(text: str, source: str = "<json>") -> Animation:
    """Read frames JSON text (structure in the module docstring) into an Animation."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise ParseError(f"not valid JSON: {e.msg}", source=source, line=e.lineno,
                         column=e.colno) from None
    except ValueError as e:     # e.g. an integer beyond Python's digit limit
        raise ParseError(f"not valid JSON: {e}", source=source) from None
    except RecursionError:
        raise ParseError("JSON nested too deeply", source=source) from None
    ctx = _Ctx(source)
    ctx.obj(doc, "$", ("format", "version", "frame_rate", "face", "body", "info"))
    if doc.get("format") != FORMAT_NAME:
        found = json.dumps(doc.get("format"))[:40]
        raise ctx.error("$.format", f"expected \"{FORMAT_NAME}\", found {found}")
    if doc.get("version") != FORMAT_VERSION or isinstance(doc.get("version"), bool):
        raise ctx.error("$.version", f"expected {FORMAT_VERSION}, found "
                                     f"{json.dumps(doc.get('version'))[:40]}")
    rate = _frame_rate(ctx, doc["frame_rate"], "$.frame_rate") if "frame_rate" in doc else None
    if "face" not in doc and "body" not in doc:
        raise ctx.error("$", "expected a \"face\" or a \"body\" track (or both)")
    face = _face(ctx, doc["face"], rate) if "face" in doc else None
    body = _body(ctx, doc["body"], rate) if "body" in doc else None
    info = doc.get("info", {})
    if not isinstance(info, dict):
        raise ctx.error("$.info", "expected an object")
    if ctx.rounded:
        warnings.warn(f"{source}: {len(ctx.rounded)} value(s) had a fraction and were rounded to "
                      f"the nearest integer (first at {ctx.rounded[0]})", FormatWarning,
                      stacklevel=2)
    return Animation(face=face, body=body, info=dict(info))


def read_frames_json(path: str | os.PathLike, source: str | None = None) -> Animation:
    """Read a frames JSON file (``-`` = stdin)."""
    text = decode_text(read_input_bytes(path))
    return parse_frames_json(text, source or ("<stdin>" if str(path) == "-" else str(path)))


def _rate_json(r: float):
    return int(r) if float(r).is_integer() else float(r)


def _dump(v) -> str:
    return json.dumps(v, separators=(", ", ": "), ensure_ascii=False)


def _track_json(track, frames: list[dict], rate) -> str:
    head = [f'"name": {_dump(track.name)}']
    if _rate_json(track.frame_rate) != rate:
        head.append(f'"frame_rate": {_dump(_rate_json(track.frame_rate))}')
    body = ",\n".join("      " + _dump(fr) for fr in frames)
    return ("{\n    " + ",\n    ".join(head) + ',\n    "frames": [\n' + body
            + ("\n" if frames else "") + "    ]\n  }")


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
    fap_names = [f.name for f in faps()]
    bap_names = [b.name for b in baps()]
    if face is not None:
        frames = []
        for i in range(face.nframes):
            fr: dict = {"frame": int(face.frame_numbers[i])}
            m = face.mask[i]
            fr["faps"] = {fap_names[k]: int(face.values[i, k]) for k in range(2, NUM_FAPS) if m[k]}
            if m[0]:
                fr["viseme"] = dict(zip(VISEME_FIELDS, (int(x) for x in face.viseme[i])))
            if m[1]:
                fr["expression"] = dict(zip(EXPRESSION_FIELDS, (int(x) for x in face.expression[i])))
            frames.append(fr)
        parts.append('"face": ' + _track_json(face, frames, rate))
    if body is not None:
        frames = []
        for i in range(body.nframes):
            on = np.nonzero(body.mask[i])[0]
            frames.append({"frame": int(body.frame_numbers[i]),
                           "baps": {bap_names[k]: int(body.values[i, k]) for k in on}})
        parts.append('"body": ' + _track_json(body, frames, rate))
    if animation.info:
        try:
            parts.append('"info": ' + json.dumps(animation.info, ensure_ascii=False))
        except (TypeError, ValueError):
            pass
    return "{\n  " + ",\n  ".join(parts) + "\n}\n"
