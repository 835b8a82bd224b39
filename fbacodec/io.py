"""The format registry: what kind of file an input is, and how each kind is read and written.

Every file format fbacodec speaks is one :class:`Format` here (in the style of mutagen's
per-format ``score()`` and trimesh's loader dicts): its ``kind``, what it is (``description``),
its ``domain`` (``"animation"``: frames of FAPs/BAPs; ``"scene"``: a BIFS scene or model),
its ``extensions``, a content ``score`` and the functions that load and dump it.  The CLI and
the Python API both decide through :func:`detect`; nothing else guesses a kind.

How a kind is decided (:func:`detect`): a forced kind; else the extension when exactly one
format claims it; else the content — the format with the highest score (``.json`` files always
go by content: frames and scenes are both JSON); else the caller's ``default`` (the command's
natural input, whose reader then says precisely what is wrong); else an error naming the kinds.
:func:`sniff` decides from the content alone (``fbacodec info``).

Formats register themselves with :func:`register`; MP4, glTF/OBJ and BIFS-Anim plug in the same
way.  Loaders are imported when first used, so that ``import fbacodec`` stays light.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from .errors import FbaCodecError
from .fileio import read_input_bytes

__all__ = ["Format", "Input", "FORMATS", "register", "formats", "detect", "sniff", "read_input",
           "UnknownFormatError", "ANIMATION", "SCENE", "NAMED_INPUTS", "register_name"]

ANIMATION = "animation"
SCENE = "scene"


class UnknownFormatError(FbaCodecError):
    """The kind of an input cannot be told (or is not what the command takes)."""


@dataclass(frozen=True)
class Input:
    """An input read whole: ``path`` as given (``-`` = stdin), ``name`` for messages, its bytes,
    and its :class:`Format`."""

    path: str
    name: str
    data: bytes
    format: "Format"

    @property
    def kind(self) -> str:
        return self.format.kind


@dataclass(frozen=True)
class Format:
    """One file format.

    * ``score(data, name) -> int``: 0 (not this format) to 100 (its magic number); ``name`` is
      the file name or None (stdin), for formats whose content alone is ambiguous;
    * ``load(inp: Input, **options)``: an :class:`~fbacodec.animation.Animation` for animation
      formats, a :class:`~fbacodec.scene.files.Scene` for scene formats;
    * ``dump(obj, path, **options) -> [(path, bytes | str), ...]``: the files that hold ``obj``
      (computed, not written: :func:`fbacodec.fileio.write_outputs` writes them), or None when
      fbacodec does not write this format.
    """

    kind: str
    description: str
    domain: str
    extensions: tuple[str, ...]
    score: Callable[[bytes, str | None], int]
    load: Callable[..., Any]
    dump: Callable[..., list] | None = None
    json_format: str | None = None      # the top-level "format" value of a JSON format
    extra: dict = field(default_factory=dict)


FORMATS: dict[str, Format] = {}
#: inputs named by a word instead of a file (``default`` -> the default model), name -> kind
NAMED_INPUTS: dict[str, str] = {}


def register(fmt: Format) -> Format:
    """Add (or replace) a format."""
    FORMATS[fmt.kind] = fmt
    return fmt


def register_name(name: str, kind: str) -> None:
    """Let ``name`` (when no such file exists) stand for an input of ``kind`` with no bytes."""
    NAMED_INPUTS[name] = kind


def formats(domain: str | None = None) -> list[Format]:
    return [f for f in FORMATS.values() if domain is None or f.domain == domain]


def _by_extension(ext: str) -> list[Format]:
    return [f for f in FORMATS.values() if ext in f.extensions]


def _known_extensions() -> str:
    exts = sorted({e for f in FORMATS.values() for e in f.extensions})
    return ", ".join(exts)


def sniff(data: bytes, name: str | None = None) -> Format | None:
    """The format whose content score is highest (None when every score is 0)."""
    best, best_score = None, 0
    for f in FORMATS.values():
        s = f.score(data, name)
        if s > best_score:
            best, best_score = f, s
    return best


def detect(path: str, data: bytes, forced: str | None = None, default: str | None = None
           ) -> Format:
    """The format of an input (see the module notes for the order of the rules)."""
    name = "<stdin>" if path == "-" else path
    if forced:
        if forced not in FORMATS:
            raise UnknownFormatError(f"unknown input format {forced!r}; choose one of "
                                     f"{', '.join(FORMATS)}")
        return FORMATS[forced]
    ext = Path(path).suffix.lower() if path != "-" else ""
    claimed = _by_extension(ext) if ext else []
    if len(claimed) == 1:
        return claimed[0]
    fmt = sniff(data, None if path == "-" else path)
    if fmt is not None and (not claimed or fmt in claimed):
        return fmt
    if ext == ".json" or _looks_like_json(data):
        _json_error(data, name)
    if default:
        return FORMATS[default]
    raise UnknownFormatError(f"{name}: cannot tell what kind of file this is; name it with one "
                             f"of {_known_extensions()}, or use --input-format")


def read_input(path: str | os.PathLike, forced: str | None = None, default: str | None = None
               ) -> Input:
    """Read ``path`` (``-`` = stdin) whole and decide its format."""
    path = os.fspath(path)
    name = "<stdin>" if path == "-" else path
    if path in NAMED_INPUTS and not forced and not Path(path).exists():
        return Input(path, name, b"", FORMATS[NAMED_INPUTS[path]])
    if path != "-" and Path(path).is_dir():
        raise UnknownFormatError(f"{path}: is a directory, not an input file")
    data = read_input_bytes(path)
    return Input(path, name, data, detect(path, data, forced, default))


# --- content scores --------------------------------------------------------------------------

_FORMAT_KEY = re.compile(rb'"format"\s*:\s*"([^"\\]{0,64})"')
#: a "format" key first in the object, as fbacodec writes it: read without parsing the whole
#: input (a 44 MB frames JSON need not be loaded twice)
_LEADING_FORMAT = re.compile(rb'(?:\xef\xbb\xbf)?\s*\{\s*"format"\s*:\s*"([^"\\]{0,64})"\s*[,}]')


def _looks_like_json(data: bytes) -> bool:
    return data.lstrip(b"\xef\xbb\xbf \t\r\n")[:1] == b"{"


def _json_format_key(data: bytes) -> str | None:
    """The top-level ``"format"`` value of JSON ``data``; for invalid JSON, the first
    ``"format": "..."`` in its first 4 KB (so that the format's own reader reports the error
    with its line and column)."""
    m = _LEADING_FORMAT.match(data)
    if m:
        return m.group(1).decode("utf-8", "replace")
    try:
        doc = json.loads(data.decode("utf-8-sig"))
    except UnicodeDecodeError:
        return None
    except (ValueError, RecursionError):
        m = _FORMAT_KEY.search(data[:4096])
        return m.group(1).decode("utf-8", "replace") if m else None
    return doc.get("format") if isinstance(doc, dict) else None


def _json_error(data: bytes, name: str) -> None:
    try:
        doc = json.loads(data.decode("utf-8-sig"))
    except UnicodeDecodeError:
        raise UnknownFormatError(f"{name}: not valid JSON (not UTF-8 text)") from None
    except (ValueError, RecursionError) as e:
        where = f" at line {e.lineno} column {e.colno}" if hasattr(e, "lineno") else ""
        raise UnknownFormatError(f"{name}: not valid JSON{where}") from None
    fmt = doc.get("format") if isinstance(doc, dict) else None
    known = ", ".join(f'"{f.json_format}"' for f in FORMATS.values() if f.json_format)
    raise UnknownFormatError(f"{name}: JSON without a known \"format\" key (expected one of "
                             f"{known}, found {json.dumps(fmt)[:60]})")


def json_score(json_format: str) -> Callable[[bytes, str | None], int]:
    """The score of a JSON format told by its top-level ``"format"`` key."""
    def score(data: bytes, name: str | None) -> int:
        if not _looks_like_json(data):
            return 0
        return 100 if _json_format_key(data) == json_format else 0
    return score


def magic_score(*magics: bytes) -> Callable[[bytes, str | None], int]:
    def score(data: bytes, name: str | None) -> int:
        return 100 if any(data.startswith(m) for m in magics) else 0
    return score


def _ascii_frames_kind(data: bytes, name: str | None) -> str | None:
    if _looks_like_json(data) or b"\x00" in data[:4096]:
        return None
    from .formats import ascii_kind, decode_text
    try:
        text = decode_text(data[:65536])
    except FbaCodecError:
        return None
    return ascii_kind(text, name)


def _ascii_score(kind: str) -> Callable[[bytes, str | None], int]:
    def score(data: bytes, name: str | None) -> int:
        return 60 if _ascii_frames_kind(data, name) == kind else 0
    return score


_BT_START = re.compile(rb"\s*(?:#VRML|InitialObjectDescriptor\b|(?:DEF\s+\S+\s+)?"
                       rb"(?:Group|OrderedGroup|Transform|Transform2D|Layer2D|Layer3D|Face|Body|"
                       rb"Switch|Collision|Anchor|Billboard|LOD)\s*\{|AT\s+\d|RAP\s+AT)")


def _bt_score(data: bytes, name: str | None) -> int:
    body = re.sub(rb"^(\s*#(?!VRML)[^\n]*\n)+", b"", data[:4096])
    return 50 if _BT_START.match(body) else 0


# --- the built-in formats ----------------------------------------------------------------------

def _load_animation(inp: Input):
    from .animation import Animation
    from .formats import decode_text
    text = decode_text(inp.data)
    if inp.kind == "fap":
        from .formats.fapfile import parse_fap
        return Animation(face=parse_fap(text, inp.name), info={"source": inp.name, "kind": "fap"})
    if inp.kind == "bap":
        from .formats.bapfile import parse_bap
        return Animation(body=parse_bap(text, inp.name), info={"source": inp.name, "kind": "bap"})
    from .formats.framesjson import parse_frames_json
    return parse_frames_json(text, inp.name)


def _dump_animation(kind: str):
    def dump(animation, path: str, dialect: str | None = None) -> list:
        from .formats import write_animation
        return [(path, write_animation(animation, kind, dialect))]
    return dump


def _load_fba(inp: Input, strict: bool = False, bap_step_table: str = "active"):
    from .fba import decode_fba
    return decode_fba(inp.data, strict=strict, bap_step_table=bap_step_table).animation


def _load_scene(inp: Input, gpac_compat: bool = False):
    from .scene.files import parse_scene
    return parse_scene(inp.data, inp.kind, inp.name, inp.path, gpac_compat=gpac_compat)


def _dump_scene(kind: str):
    def dump(scene, path: str, **options) -> list:
        from .scene.files import scene_output_files
        return scene_output_files(scene.stream, scene.config, path, kind=kind,
                                  names=scene.meta.get("names"), **options)
    return dump


def _nhnt_score(data: bytes, name: str | None) -> int:
    return 100 if data.startswith(b"NHnt") else 0


for _f in (
    Format("fap", "an ASCII FAP file", ANIMATION, (".fap",), _ascii_score("fap"),
           _load_animation, _dump_animation("fap")),
    Format("bap", "an ASCII BAP file", ANIMATION, (".bap",), _ascii_score("bap"),
           _load_animation, _dump_animation("bap")),
    Format("frames", "an animation frames JSON file", ANIMATION, (".json",),
           json_score("fbacodec-frames"), _load_animation, _dump_animation("frames"),
           json_format="fbacodec-frames"),
    Format("fba", "an FBA stream", ANIMATION, (".fba",),
           magic_score(b"\x00\x00\x01\xba", b"\x00\x00\x01\x01"), _load_fba),
    Format("bt", "a BIFS text scene", SCENE, (".bt", ".wrl"), _bt_score, _load_scene,
           _dump_scene("bt")),
    Format("scene", "a scene JSON file", SCENE, (".json",), json_score("fbacodec-scene"),
           _load_scene, _dump_scene("scene"), json_format="fbacodec-scene"),
    Format("bifs", "a BIFS stream", SCENE, (".bifs",), magic_score(b"FBABIFS\n"), _load_scene,
           _dump_scene("bifs")),
    Format("nhnt", "an NHNT BIFS stream", SCENE, (".nhnt",), _nhnt_score, _load_scene,
           _dump_scene("nhnt")),
):
    register(_f)

# model inputs (glTF/GLB, OBJ, PLY meshes; the named default models) register themselves
from .models.exchange import formats as _model_formats  # noqa: E402,F401
from .containers.mp4 import format as _mp4_format  # noqa: E402,F401  registers "mp4"
