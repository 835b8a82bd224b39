"""Animation file formats: ASCII .fap / .bap files and fbacodec frames JSON.

* :mod:`.fapfile`: :func:`parse_fap`, :func:`read_fap`, :func:`write_fap` (dialects
  :data:`FAP_DIALECTS`: ``2.1`` (default), ``strict``, ``2.0``, ``xface``, ``greta``);
* :mod:`.bapfile`: :func:`parse_bap`, :func:`read_bap`, :func:`write_bap` (dialects
  :data:`BAP_DIALECTS`: ``3.2`` (default), ``3.1``, ``greta``);
* :mod:`.framesjson`: :func:`parse_frames_json`, :func:`read_frames_json`,
  :func:`write_frames_json` (structure documented in that module).

:func:`read_animation` / :func:`write_animation` dispatch on an explicit ``kind`` (``"fap"``,
``"bap"``, ``"frames"``), else on the content (file-formats.md §3 item 7: sniff content, not
extension; ``.fap`` also names Flipper Zero apps), the extension serving only to break a tie.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
from pathlib import Path

import numpy as np

from ..animation import Animation, BapTrack, FapTrack
from ..errors import EncodeError, ParseError
from ..fileio import read_input_bytes
from ._asciiframes import content_lines, decode_text
from .bapfile import BAP_DIALECTS, parse_bap, read_bap, write_bap
from .fapfile import FAP_DIALECTS, parse_fap, read_fap, write_fap
from .framesjson import FORMAT_NAME, parse_frames_json, read_frames_json, write_frames_json

__all__ = ["BAP_DIALECTS", "FAP_DIALECTS", "KINDS", "decode_text", "parse_bap", "parse_fap",
           "parse_frames_json", "read_animation", "read_bap", "read_fap", "read_frames_json",
           "rebase_frames", "sniff_kind", "ascii_kind", "write_animation",
           "animation_output_files", "write_bap", "write_fap", "write_frames_json"]

KINDS = ("fap", "bap", "frames")
_LEADING_FORMAT = re.compile(r'\{\s*"format"\s*:\s*"fbacodec-frames"\s*[,}]')
_EXTENSIONS = {".fap": "fap", ".bap": "bap", ".json": "frames"}


def ascii_kind(text: str, filename: str | None = None) -> str | None:
    """``"fap"`` or ``"bap"`` for text laid out as an ASCII FAP/BAP file, else None.

    A text file's kind is decided by its first mask line: FAP files have 68/69 flags, BAP files
    186/295/296 (any count up to 120 reads as FAP, more as BAP: the liberal reader then says
    what is wrong); without frames, by the header's version (3.x: BAP, 2.0/2.2: FAP); Greta
    writes "2.1" for both, so a frame-less 2.1 file falls back on the extension, then on FAP.
    The header must start with a version number.
    """
    lines, _ = content_lines(text)
    if not lines or not lines[0].tokens:
        return None
    if not re.fullmatch(r"\d+(\.\d+)*", lines[0].tokens[0]):
        return None
    if len(lines) >= 2:
        return "fap" if len(lines[1].tokens) <= 120 else "bap"
    v = lines[0].tokens[0]
    if v.startswith("3."):
        return "bap"
    if v in ("2.0", "2.2"):
        return "fap"
    if filename and Path(filename).suffix.lower() == ".bap":
        return "bap"
    return "fap"


def sniff_kind(text: str, filename: str | None = None) -> str:
    """``"fap"``, ``"bap"`` or ``"frames"`` from the content of a file (:func:`ascii_kind` for
    text; JSON with ``"format": "fbacodec-frames"`` is frames, other JSON a ParseError: a scene
    JSON says ``"fbacodec-scene"``).  Text that is neither reads as FAP (the FAP reader then
    says where it goes wrong)."""
    src = filename or "<input>"
    stripped = text.lstrip("\ufeff \t\r\n")
    if stripped.startswith("{"):
        if _LEADING_FORMAT.match(stripped):   # "format" first, as written: no json.loads of it all
            return "frames"
        try:
            doc = json.loads(stripped)
        except (ValueError, RecursionError):      # JSONDecodeError is a ValueError
            doc = None
        fmt = doc.get("format") if isinstance(doc, dict) else None
        if fmt == FORMAT_NAME or doc is None:
            return "frames"       # invalid JSON: let the frames reader say where
        raise ParseError(f"JSON with \"format\": {json.dumps(fmt)[:40]} is not animation frames "
                         f"(expected \"format\": \"{FORMAT_NAME}\")", source=src)
    kind = ascii_kind(text, filename)
    if kind is None and filename:
        kind = _EXTENSIONS.get(Path(filename).suffix.lower())
        kind = kind if kind in ("fap", "bap") else None
    return kind or "fap"


def _is_path(path_or_text) -> bool:
    if isinstance(path_or_text, os.PathLike):
        return True
    s = str(path_or_text)
    return not ("\n" in s or "\r" in s or s.lstrip().startswith("{"))


def read_animation(path_or_text, kind: str | None = None, source: str | None = None) -> Animation:
    """Read a .fap, .bap or frames JSON into an Animation (a .fap fills ``face``, a .bap
    ``body``).  ``path_or_text``: a path (``-`` = stdin), or the text itself (anything holding a
    line break or starting with ``{``).  ``kind`` forces the format; else it is sniffed."""
    if kind is not None and kind not in KINDS:
        raise ValueError(f"unknown animation kind {kind!r}; choose one of {', '.join(KINDS)}")
    if _is_path(path_or_text):
        path = str(path_or_text)
        text = decode_text(read_input_bytes(path))
        src = source or ("<stdin>" if path == "-" else path)
        filename = None if path == "-" else path
    else:
        text = str(path_or_text)
        src = source or "<input>"
        filename = None
    kind = kind or sniff_kind(text, filename)
    if kind == "fap":
        return Animation(face=parse_fap(text, src), info={"source": src, "kind": "fap"})
    if kind == "bap":
        return Animation(body=parse_bap(text, src), info={"source": src, "kind": "bap"})
    return parse_frames_json(text, src)


def write_animation(animation: Animation | FapTrack | BapTrack, kind: str,
                    dialect: str | None = None) -> str:
    """The text of ``animation`` as ``kind`` (``fap``: the face track, ``bap``: the body track,
    ``frames``: both).  ``dialect`` is passed to :func:`write_fap` / :func:`write_bap`."""
    if isinstance(animation, FapTrack):
        animation = Animation(face=animation)
    elif isinstance(animation, BapTrack):
        animation = Animation(body=animation)
    if kind == "fap":
        if animation.face is None:
            raise EncodeError("the animation has no face track to write as a .fap file")
        return write_fap(animation.face, dialect or "2.1")
    if kind == "bap":
        if animation.body is None:
            raise EncodeError("the animation has no body track to write as a .bap file")
        return write_bap(animation.body, dialect or "3.2")
    if kind == "frames":
        if dialect is not None:
            raise ValueError("frames JSON has no dialects")
        return write_frames_json(animation)
    raise ValueError(f"unknown animation kind {kind!r}; choose one of {', '.join(KINDS)}")


def rebase_frames(track: FapTrack | BapTrack) -> FapTrack | BapTrack:
    """A copy of ``track`` whose frame numbers start at 0 (gaps kept) — file-formats.md §3 item 5
    ("offer --rebase")."""
    copies = {f.name: getattr(track, f.name).copy() for f in dataclasses.fields(track)
              if isinstance(getattr(track, f.name), np.ndarray)}
    copies["frame_numbers"] = track.frame_numbers - (track.frame_numbers[0] if track.nframes else 0)
    return dataclasses.replace(track, **copies)


def animation_output_files(animation: Animation, kind: str, path: str, *,
                           dialect: str | None = None, bap_path: str | None = None,
                           fap_path: str | None = None, bap_dialect: str = "3.2"
                           ) -> list[tuple[str, str]]:
    """The files that hold a decoded animation written as ``kind`` at ``path``:
    ``[(path, text), ...]``, the main output first (nothing written).

    ``frames`` holds face and body in one file.  A ``fap`` output of an animation that also has
    a body puts the body beside it as a ``.bap`` (``bap_path``, default: the same name with
    ``.bap``; dialect ``bap_dialect``), a ``bap`` output the face beside it as a ``.fap``
    (``fap_path``).  On stdout (``-``) such an animation needs ``frames`` or an explicit path
    for the other track."""
    if kind == "frames":
        return [(path, write_animation(animation, "frames", dialect))]
    if kind not in ("fap", "bap"):
        raise ValueError(f"unknown animation kind {kind!r}")
    main, other = ((animation.face, animation.body) if kind == "fap"
                   else (animation.body, animation.face))
    if main is None:
        has = "body (BAPs)" if kind == "fap" else "face (FAPs)"
        want = "face (FAPs)" if kind == "fap" else "body (BAPs)"
        raise EncodeError(f"the stream has no {want} track, only a {has} one: write "
                          f".{'bap' if kind == 'fap' else 'fap'} or .json")
    outputs = [(path, write_animation(main, kind, dialect))]
    if other is not None:
        other_ext = ".bap" if kind == "fap" else ".fap"
        other_path = bap_path if kind == "fap" else fap_path
        if other_path is None:
            if path == "-":
                raise EncodeError(f"the stream has face and body: on stdout write JSON "
                                  f"(--format json) or give --{other_ext[1:]}-out FILE{other_ext}")
            other_path = str(Path(path).with_suffix(other_ext))
        if other_path == path:
            raise EncodeError(f"{other_path}: the face and the body cannot go to the same file")
        outputs.append((other_path, write_animation(other, other_ext[1:],
                                                    bap_dialect if kind == "fap" else "2.1")))
    return outputs
