"""Scene files of every kind: load, convert, encode, save and measure scenes.

=========================  ==========================================================
``.bt``, ``.wrl``          BT text (MP4Box's scene text) or VRML97 from the same nodes
``.json``                  scene JSON (``"format": "fbacodec-scene"``, docs/scene-json.md)
``.bifs``                  fbacodec's BIFS stream file (:mod:`fbacodec.containers.bifsfile`)
``.nhnt``                  GPAC's NHNT triple (:mod:`fbacodec.containers.nhnt`)
=========================  ==========================================================

* :func:`parse_scene` ``(data, kind, name, path) -> Scene``; :func:`load_scene` from a path;
* :func:`encode_scene` ``(stream, config, ...) -> EncodedStream``;
* :func:`scene_output_files` ``-> [(path, bytes), ...]`` (nothing written) and
  :func:`save_scene`, which writes them with :func:`fbacodec.fileio.write_outputs` (the NHNT
  triple appears all together or not at all);
* :func:`stats_of_bytes` / :func:`scene_stats`: :func:`fbacodec.scene.stats.bifs_stats` of a
  file (a ``.bt``/``.json`` scene is encoded first, with the default options).

Every bad input raises a :class:`~fbacodec.errors.FbaCodecError` subclass (ParseError with
line/column for text, BitstreamError with the bit position for streams).
"""

from __future__ import annotations

import copy
import dataclasses
import os
import warnings
from pathlib import Path
from typing import NamedTuple

from .bt import read_bt
from .btdump import write_bt
from ..bifs.codec import decode_stream, encode_stream
from ..containers.bifsfile import read_bifs_file, write_bifs_file
from ..containers.nhnt import nhnt_base, nhnt_bytes, parse_nhnt, read_nhnt_triple
from ..containers.stream import EncodedStream
from .model import BifsConfig, BifsStream, Node
from .scenejson import dumps as scenejson_dumps, load_scene_json, scene_to_json
from ..errors import FbaCodecError, FormatWarning, ParseError
from ..fileio import write_outputs
from .stats import bifs_stats

__all__ = ["SCENE_EXTENSIONS", "Scene", "scene_kind", "load_scene", "parse_scene",
           "encode_scene", "mp4box_config", "scene_output_files", "save_scene", "scene_stats",
           "stats_of_bytes", "raw_stream", "read_bifs_stream", "write_bifs_stream"]

#: extension -> kind (the CLI's kind names)
SCENE_EXTENSIONS = {".bt": "bt", ".wrl": "bt", ".json": "scene", ".bifs": "bifs",
                    ".nhnt": "nhnt"}


class SceneFileError(FbaCodecError):
    """A scene file is missing, unreadable or of an unknown kind."""


# --- reading ------------------------------------------------------------------------------------

def scene_kind(path: str | os.PathLike) -> str:
    """``bt``, ``scene`` (JSON), ``bifs`` or ``nhnt`` from the file name (an NHNT base name
    without extension counts as ``nhnt`` when ``base.nhnt`` exists)."""
    p = Path(path)
    ext = p.suffix.lower()
    if ext in SCENE_EXTENSIONS:
        return SCENE_EXTENSIONS[ext]
    if ext in (".media", ".info") or Path(str(p) + ".nhnt").exists():
        return "nhnt"
    raise SceneFileError(f"{path}: unknown scene file kind (use .bt, .wrl, .json, .bifs or "
                         f".nhnt)")


def _read(path: str) -> bytes:
    try:
        return Path(path).read_bytes()
    except OSError as e:
        raise SceneFileError(f"{path}: cannot read ({e.strerror or e})") from None


def _text(data: bytes, name: str) -> str:
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = data[:e.start].count(b"\n") + 1
        col = e.start - (data.rfind(b"\n", 0, e.start) + 1) + 1
        raise ParseError("not UTF-8 text", source=name, line=line, column=col) from None


class Scene(NamedTuple):
    """A loaded scene: the stream of commands, the file's BIFSConfig (None for a BT without
    InitialObjectDescriptor or a JSON with ``"config": null``) and where it came from
    (``meta``: ``kind``, ``source``, ``names`` = DEF name -> ID for BT, ``oti``/``dsi``/
    ``au_sizes`` for streams)."""

    stream: BifsStream
    config: BifsConfig | None
    meta: dict


def _stream_meta(kind: str, name: str, encoded: EncodedStream) -> dict:
    return {"kind": kind, "source": name, "oti": encoded.oti, "dsi": bytes(encoded.dsi),
            "timescale": encoded.timescale, "au_sizes": [len(d) for d in encoded.payloads],
            "names": {}}


def raw_stream(data: bytes, kind: str, name: str = "<input>", path: str | None = None,
               extra: tuple[bytes, bytes] | None = None) -> tuple[EncodedStream, int]:
    """The encoded stream of a ``.bifs`` (``data``) or NHNT file (``data`` = the ``.nhnt``
    index; ``.media``/``.info`` from ``extra`` or beside ``path``), and the file's size in bytes
    (all three files for NHNT)."""
    if kind == "bifs":
        return read_bifs_file(data), len(data)
    if kind == "nhnt":
        if extra is None:
            if path is None or path == "-":
                raise SceneFileError(f"{name}: an NHNT index needs its .media and .info files "
                                     f"beside it (it cannot be read from stdin)")
            _, media, info = read_nhnt_triple(path)
        else:
            media, info = extra
        encoded = parse_nhnt(data, media, info)
        if encoded.oti not in (1, 2):
            raise SceneFileError(f"{name}: NHNT objectTypeIndication {encoded.oti} is not BIFS "
                                 f"(1 or 2)")
        return encoded, len(data) + len(media) + len(info)
    raise SceneFileError(f"{name}: a {kind} file is not a BIFS stream")


def parse_scene(data: bytes, kind: str, name: str = "<input>", path: str | None = None,
                *, gpac_compat: bool = False) -> Scene:
    """Parse scene file bytes of ``kind`` (``bt``, ``scene``, ``bifs``, ``nhnt``)."""
    if kind == "bt":
        # gpac_compat: read the text as MP4Box's loader does (its node numbering, its string
        # escapes), so that the encoder can reproduce MP4Box's bytes
        doc = read_bt(_text(data, name), name, mp4box=gpac_compat)
        meta = {"kind": "bt", "source": name, "names": dict(doc.names), "iod": doc.iod,
                "vrml": doc.vrml}
        return Scene(doc.stream, doc.config, meta)
    if kind == "scene":
        stream, cfg = load_scene_json(_text(data, name), name)
        return Scene(stream, cfg, {"kind": "scene", "source": name, "names": {}})
    if kind in ("bifs", "nhnt"):
        encoded, _ = raw_stream(data, kind, name, path)
        stream = decode_stream(encoded, gpac_compat=gpac_compat)
        return Scene(stream, stream.config, _stream_meta(kind, name, encoded))
    raise SceneFileError(f"{name}: not a scene ({kind})")


def load_scene(path: str | os.PathLike, *, gpac_compat: bool = False) -> Scene:
    """Load a scene from ``.bt``/``.wrl``/``.json``/``.bifs``/``.nhnt`` (for NHNT, any of its
    three paths or the base name; the other files are read beside it)."""
    path = os.fspath(path)
    kind = scene_kind(path)
    if kind == "nhnt":
        base = nhnt_base(path)
        nhnt, media, info = read_nhnt_triple(base)
        return _nhnt_scene(base, nhnt, media, info, gpac_compat)
    return parse_scene(_read(path), kind, path, path, gpac_compat=gpac_compat)


def _nhnt_scene(base: str, nhnt: bytes, media: bytes, info: bytes, gpac_compat: bool) -> Scene:
    encoded, _ = raw_stream(nhnt, "nhnt", base + ".nhnt", extra=(media, info))
    stream = decode_stream(encoded, gpac_compat=gpac_compat)
    return Scene(stream, stream.config, _stream_meta("nhnt", base + ".nhnt", encoded))


# --- writing ------------------------------------------------------------------------------------

def _with_config(stream: BifsStream, config: BifsConfig | None) -> BifsStream:
    if config is None or config is stream.config:
        return stream
    out = copy.copy(stream)
    out.config = config
    return out


def mp4box_config(stream: BifsStream, config: BifsConfig | None) -> BifsConfig:
    """The config MP4Box starts from for a loaded scene: ``config`` (the source's BIFSConfig),
    or, where the source has none (``config`` None), the stream's with ``pixelMetric = 1``:
    MP4Box's scene context is pixel-metric unless a BIFSConfig says otherwise (suite:
    ``bifs-remoteiod``, ``bifs-externproto-mfurl-lib``, ``bifs-all-utf16``)."""
    if config is not None:
        return config
    return dataclasses.replace(stream.config, pixel_metric=True)


def encode_scene(stream: BifsStream, config: BifsConfig | None = None, *, use_names: bool = False,
                 predictive: bool = False, gpac_compat: bool = False, gpac_pad: bool = False,
                 pmf_intra_mode: int | None = None, pmf_fields=None) -> EncodedStream:
    """Encode a scene.

    ``config`` (e.g. a BT file's BIFSConfig) is the base of MP4Box's config choices
    (``config_for_stream``); ``use_names`` transmits DEF names (MP4Box ``-def``);
    ``predictive`` turns on usePredictiveMFField (BIFSv2Config) and codes the eligible MF fields
    predictively (``pmf_intra_mode`` forces an intraMode; ``pmf_fields`` codes exactly the given
    fields with the given parameters: ``{(node_id, field): encode_predictive_mf kwargs}`` or the
    JSON form ``[[node_id, field, kwargs], ...]``); ``gpac_compat`` reproduces GPAC's encoder
    quirks (bifs.md §4.5-4.6); ``gpac_pad`` appends a zero byte where GPAC's decoder would
    misread the AU end (§3.6)."""
    s = _with_config(stream, config)
    if isinstance(pmf_fields, list):
        pmf_fields = {(int(i), str(f)): dict(p) for i, f, p in pmf_fields}
    opts = {}
    if pmf_fields is not None:
        opts["pmf_fields"] = pmf_fields
    if pmf_intra_mode is not None:
        opts["pmf_intra_mode"] = pmf_intra_mode
    if opts and not predictive:
        raise ValueError("pmf_intra_mode / pmf_fields need predictive=True")
    if not use_names and _has_def_names(s):
        warnings.warn("the scene's DEF names are not transmitted (USE by name becomes USE by "
                      "node ID); give --use-names (use_names=True) to keep them",
                      FormatWarning, stacklevel=2)
    return encode_stream(s, use_names=True if use_names else None, predictive=predictive,
                         gpac_compat=gpac_compat, gpac_pad=gpac_pad, **opts)


def _has_def_names(stream: BifsStream) -> bool:
    """Does any node carry a DEF name that the stream would drop?  (Names of GPAC's dump form
    ``N<k>`` are only node IDs written out, so dropping them loses nothing.)"""
    import re
    auto = re.compile(r"N\d+\Z")

    seen: set[int] = set()          # each node once: a USE may sit inside its own DEF (cycle)

    def named(v) -> bool:
        if isinstance(v, Node):
            if id(v) in seen:
                return False
            seen.add(id(v))
            if v.name and not auto.match(v.name):
                return True
            return any(named(x) for x in v.fields.values())
        if isinstance(v, (list, tuple)):
            return any(named(x) for x in v)
        return False

    for au in stream.access_units:
        for c in au.commands:
            if getattr(c, "use_names", False):      # this SceneReplace transmits its names
                continue
            if any(named(x) for x in vars(c).values()):
                return True
    return False


def _output_kind(path: str, fmt: str | None = None) -> str:
    if fmt:
        return {"json": "scene", "scene": "scene", "bt": "bt", "bifs": "bifs",
                "nhnt": "nhnt"}.get(fmt) or _bad_output(path, fmt)
    if path == "-":
        return "bifs"
    ext = Path(path).suffix.lower()
    if ext in SCENE_EXTENSIONS:
        return SCENE_EXTENSIONS[ext]
    return _bad_output(path, ext or "no extension")


def _bad_output(path: str, what: str) -> str:
    raise SceneFileError(f"{path}: cannot write a scene as {what}; use .bifs, .nhnt, .json or .bt")


def scene_output_files(stream: BifsStream, config: BifsConfig | None, path: str, *,
                       kind: str | None = None, use_names: bool = False, predictive: bool = False,
                       gpac_compat: bool = False, gpac_pad: bool = False,
                       names: dict[str, int] | None = None) -> list[tuple[str, bytes]]:
    """The files :func:`save_scene` would write, as ``[(path, bytes), ...]`` (nothing written)."""
    kind = kind or _output_kind(path)
    if kind in ("bifs", "nhnt"):
        cfg = mp4box_config(stream, config) if gpac_compat else config
        encoded = encode_scene(stream, cfg, use_names=use_names, predictive=predictive,
                               gpac_compat=gpac_compat, gpac_pad=gpac_pad)
        if kind == "bifs":
            return [(path, write_bifs_file(encoded))]
        if path == "-":
            raise SceneFileError("an NHNT stream is three files; it cannot go to stdout")
        base = nhnt_base(path)
        nhnt, media, info = nhnt_bytes(encoded)
        return [(base + ".nhnt", nhnt), (base + ".media", media), (base + ".info", info)]
    s = _with_config(stream, config)
    if kind == "scene":
        text = scenejson_dumps(scene_to_json(s, config)) + "\n"
        return [(path, text.encode("utf-8"))]
    if kind == "bt":
        return [(path, write_bt(s, config=config, names=names).encode("utf-8"))]
    return [(path, _bad_output(path, kind).encode())]     # pragma: no cover - raises


def save_scene(stream: BifsStream, config: BifsConfig | None, path: str | os.PathLike, *,
               use_names: bool = False, predictive: bool = False, gpac_compat: bool = False,
               gpac_pad: bool = False, kind: str | None = None,
               names: dict[str, int] | None = None, inputs=()) -> list[str]:
    """Write a scene to ``path`` (``.bifs``, ``.nhnt`` = the triple, ``.json``, ``.bt``; ``kind``
    overrides the extension).  Returns the paths written.  Options as :func:`encode_scene`
    (stream outputs only); ``names`` (DEF name -> ID) names unnamed nodes in a BT output;
    ``inputs``: paths the outputs must not overwrite."""
    files = scene_output_files(stream, config, os.fspath(path), kind=kind, use_names=use_names,
                               predictive=predictive, gpac_compat=gpac_compat, gpac_pad=gpac_pad,
                               names=names)
    write_outputs(files, inputs=inputs)
    return [p for p, _ in files]


# --- statistics ---------------------------------------------------------------------------------

def stats_of_bytes(data: bytes, kind: str, name: str = "<input>", path: str | None = None, *,
                   gpac_compat: bool = False) -> dict:
    """:func:`~fbacodec.scene.stats.bifs_stats` of scene file bytes (``bt``/``scene`` inputs
    are encoded first with the default options; ``total_bits`` is then the size of that
    ``.bifs``)."""
    if kind in ("bifs", "nhnt"):
        encoded, nbytes = raw_stream(data, kind, name, path)
    else:
        stream, cfg, _ = parse_scene(data, kind, name, path)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FormatWarning)      # names: irrelevant to the size
            encoded = encode_scene(stream, cfg)
        nbytes = len(write_bifs_file(encoded))
    st = bifs_stats(encoded, file_bits=8 * nbytes, gpac_compat=gpac_compat)
    st["source"] = name
    st["source_kind"] = kind
    return st


def scene_stats(path: str | os.PathLike, *, gpac_compat: bool = False) -> dict:
    """Statistics of a scene file (see :mod:`fbacodec.scene.stats`); for ``.nhnt``,
    ``total_bits`` counts the three files."""
    path = os.fspath(path)
    kind = scene_kind(path)
    if kind == "nhnt":
        base = nhnt_base(path)
        nhnt, _, _ = read_nhnt_triple(base)
        return stats_of_bytes(nhnt, "nhnt", base + ".nhnt", base + ".nhnt",
                              gpac_compat=gpac_compat)
    return stats_of_bytes(_read(path), kind, path, path, gpac_compat=gpac_compat)


# --- .bifs bytes <-> scenes -------------------------------------------------------------------

def write_bifs_stream(stream: BifsStream, **encode_opts) -> bytes:
    """Encode a scene (:func:`~fbacodec.bifs.codec.encode_stream` options) into ``.bifs`` file
    bytes."""
    return write_bifs_file(encode_stream(stream, **encode_opts))


def read_bifs_stream(data: bytes, **decode_opts) -> BifsStream:
    """Decode ``.bifs`` file bytes into a scene (:func:`~fbacodec.bifs.codec.decode_stream`
    options)."""
    return decode_stream(read_bifs_file(data), **decode_opts)
