"""File-level BIFS scene tools: load, save, convert and measure scenes (what the CLI calls).

Scene files, by extension:

=========================  ==========================================================
``.bt``, ``.wrl``          BT text (MP4Box's scene text) or VRML97 from the same nodes
``.json``                  scene JSON (``"format": "fbacodec-scene"``, docs/scene-json.md)
``.bifs``                  fbacodec's BIFS stream file (config + timed access units)
``.nhnt``                  GPAC's NHNT triple ``base.nhnt`` + ``base.media`` + ``base.info``
=========================  ==========================================================

* :func:`load_scene` ``(path) -> (stream, config, meta)``; :func:`parse_scene` does the same from
  bytes already read (the CLI's :class:`Input`).
* :func:`save_scene` ``(stream, config, path, ...)`` encodes/writes ``.bifs``, ``.nhnt`` (the
  three files), ``.json`` or ``.bt``.  Every output is computed completely before anything is
  written, and written atomically (temporary file + rename): a failure leaves no output file, and
  the NHNT triple appears all together or not at all.
* :func:`scene_stats` ``(path) -> dict``: :func:`fbacodec.scene.stats.bifs_stats` of a
  ``.bifs``/``.nhnt`` file (a ``.bt``/``.json`` scene is encoded first, with the default options).
* :func:`cli_encode`, :func:`cli_decode`, :func:`cli_stats`: the handlers ``fbacodec encode`` /
  ``decode`` / ``stats`` dispatch to for scene inputs (contract in ``fbacodec.cli._bifs_tool``).

Every bad input raises a :class:`~fbacodec.errors.FbaCodecError` subclass (ParseError with
line/column for text, BitstreamError with the bit position for streams).
"""

from __future__ import annotations

import contextlib
import copy
import json
import os
import tempfile
from pathlib import Path
from typing import Any

from .bt import read_bt, write_bt
from ..bifs.codec import decode_stream, encode_stream
from ..containers.bifsfile import nhnt_bytes, parse_nhnt, read_bifs_file, write_bifs_file
from .model import BifsConfig, BifsStream
from .scenejson import load_scene_json, scene_from_json, scene_to_json
from ..errors import FbaCodecError, ParseError
from ..fileio import atomic_output
from .stats import bifs_stats, format_bifs_stats

__all__ = ["SCENE_EXTENSIONS", "scene_kind", "load_scene", "parse_scene", "encode_scene",
           "scene_output_files", "save_scene", "scene_stats", "stats_of_bytes",
           "cli_encode", "cli_decode", "cli_stats"]

#: extension -> kind (the CLI's kind names)
SCENE_EXTENSIONS = {".bt": "bt", ".wrl": "bt", ".json": "scene", ".bifs": "bifs",
                    ".nhnt": "nhnt"}
NHNT_PARTS = (".nhnt", ".media", ".info")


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


def _nhnt_base(path: str | os.PathLike) -> str:
    p = str(path)
    for ext in NHNT_PARTS:
        if p.lower().endswith(ext):
            return p[: -len(ext)]
    return p


def _read(path: str) -> bytes:
    try:
        return Path(path).read_bytes()
    except OSError as e:
        raise SceneFileError(f"{path}: cannot read ({e.strerror or e})") from None


def _read_nhnt_triple(base: str) -> tuple[bytes, bytes, bytes]:
    missing = [base + ext for ext in (".nhnt", ".media") if not Path(base + ext).is_file()]
    if missing:
        raise SceneFileError(f"{missing[0]}: missing (an NHNT stream is {base}.nhnt, "
                             f"{base}.media and {base}.info)")
    info = _read(base + ".info") if Path(base + ".info").is_file() else b""
    return _read(base + ".nhnt"), _read(base + ".media"), info


def _text(data: bytes, name: str) -> str:
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = data[:e.start].count(b"\n") + 1
        col = e.start - (data.rfind(b"\n", 0, e.start) + 1) + 1
        raise ParseError("not UTF-8 text", source=name, line=line, column=col) from None


def _stream_meta(kind: str, name: str, oti: int, dsi: bytes, timescale: int, aus) -> dict:
    return {"kind": kind, "source": name, "oti": oti, "dsi": bytes(dsi), "timescale": timescale,
            "au_sizes": [len(a[1]) for a in aus], "names": {}}


def raw_stream(data: bytes, kind: str, name: str = "<input>", path: str | None = None,
               extra: tuple[bytes, bytes] | None = None):
    """``(oti, dsi, timescale, aus, file_bytes)`` of a ``.bifs`` (``data``) or NHNT stream
    (``data`` = the ``.nhnt`` index; ``.media``/``.info`` from ``extra`` or beside ``path``)."""
    if kind == "bifs":
        oti, dsi, timescale, aus = read_bifs_file(data)
        return oti, dsi, timescale, aus, len(data)
    if kind == "nhnt":
        if extra is None:
            if path is None or path == "-":
                raise SceneFileError(f"{name}: an NHNT index needs its .media and .info files "
                                     f"beside it (it cannot be read from stdin)")
            base = _nhnt_base(path)
            if not Path(base + ".media").is_file():
                raise SceneFileError(f"{base}.media: missing (an NHNT stream is {base}.nhnt, "
                                     f"{base}.media and {base}.info)")
            media = _read(base + ".media")
            info = _read(base + ".info") if Path(base + ".info").is_file() else b""
        else:
            media, info = extra
        oti, dsi, timescale, aus = parse_nhnt(data, media, info)
        if oti not in (1, 2):
            raise SceneFileError(f"{name}: NHNT objectTypeIndication {oti} is not BIFS (1 or 2)")
        return oti, dsi, timescale, aus, len(data) + len(media) + len(info)
    raise SceneFileError(f"{name}: a {kind} file is not a BIFS stream")


def parse_scene(data: bytes, kind: str, name: str = "<input>", path: str | None = None,
                *, gpac_compat: bool = False) -> tuple[BifsStream, BifsConfig | None, dict]:
    """Parse scene file bytes of ``kind`` (``bt``, ``scene``, ``bifs``, ``nhnt``):
    ``(stream, config, meta)``.  ``config`` is the file's BIFSConfig (None for a BT without
    InitialObjectDescriptor or a JSON with ``"config": null``); ``meta`` says where it came from
    (``kind``, ``source``, ``names`` = DEF name -> ID for BT, ``oti``/``dsi``/``au_sizes`` for
    streams)."""
    if kind == "bt":
        doc = read_bt(_text(data, name), name)
        meta = {"kind": "bt", "source": name, "names": dict(doc.names), "iod": doc.iod,
                "vrml": doc.vrml}
        return doc.stream, doc.config, meta
    if kind == "scene":
        stream, cfg = load_scene_json(_text(data, name), name)
        return stream, cfg, {"kind": "scene", "source": name, "names": {}}
    if kind in ("bifs", "nhnt"):
        oti, dsi, timescale, aus, _ = raw_stream(data, kind, name, path)
        stream = decode_stream(dsi, oti, aus, timescale=timescale, gpac_compat=gpac_compat)
        return stream, stream.config, _stream_meta(kind, name, oti, dsi, timescale, aus)
    raise SceneFileError(f"{name}: not a scene ({kind})")


def load_scene(path: str | os.PathLike, *, gpac_compat: bool = False
               ) -> tuple[BifsStream, BifsConfig | None, dict]:
    """Load a scene from ``.bt``/``.wrl``/``.json``/``.bifs``/``.nhnt`` (for NHNT, the
    ``.nhnt`` path or the base name; ``.media`` and ``.info`` are read beside it)."""
    path = os.fspath(path)
    kind = scene_kind(path)
    if kind == "nhnt":
        base = _nhnt_base(path)
        nhnt, media, info = _read_nhnt_triple(base)
        oti, dsi, timescale, aus = parse_nhnt(nhnt, media, info)
        if oti not in (1, 2):
            raise SceneFileError(f"{base}.nhnt: objectTypeIndication {oti} is not BIFS (1 or 2)")
        stream = decode_stream(dsi, oti, aus, timescale=timescale, gpac_compat=gpac_compat)
        return stream, stream.config, _stream_meta("nhnt", base + ".nhnt", oti, dsi, timescale,
                                                   aus)
    return parse_scene(_read(path), kind, path, path, gpac_compat=gpac_compat)


# --- writing ------------------------------------------------------------------------------------

def _with_config(stream: BifsStream, config: BifsConfig | None) -> BifsStream:
    if config is None or config is stream.config:
        return stream
    out = copy.copy(stream)
    out.config = config
    return out


def encode_scene(stream: BifsStream, config: BifsConfig | None = None, *, use_names: bool = False,
                 predictive: bool = False, gpac_compat: bool = False, gpac_pad: bool = False,
                 pmf_intra_mode: int | None = None, pmf_fields=None):
    """Encode a scene: ``(oti, dsi, timescale, [(time, au_bytes, is_rap), ...])``.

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
    dsi, oti, aus = encode_stream(s, use_names=True if use_names else None,
                                  predictive=predictive, gpac_compat=gpac_compat,
                                  gpac_pad=gpac_pad, **opts)
    items = [(au.time, data, au.is_rap) for au, data in zip(s.access_units, aus)]
    return oti, dsi, s.timescale, items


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
        oti, dsi, timescale, aus = encode_scene(stream, config, use_names=use_names,
                                                predictive=predictive, gpac_compat=gpac_compat,
                                                gpac_pad=gpac_pad)
        if kind == "bifs":
            return [(path, write_bifs_file(oti, dsi, timescale, aus))]
        if path == "-":
            raise SceneFileError("an NHNT stream is three files; it cannot go to stdout")
        base = _nhnt_base(path)
        nhnt, media, info = nhnt_bytes(oti, dsi, timescale, aus)
        return [(base + ".nhnt", nhnt), (base + ".media", media), (base + ".info", info)]
    s = _with_config(stream, config)
    if kind == "scene":
        text = json.dumps(scene_to_json(s, config), indent=1, ensure_ascii=False) + "\n"
        return [(path, text.encode("utf-8"))]
    if kind == "bt":
        return [(path, write_bt(s, config=config, names=names).encode("utf-8"))]
    return [(path, _bad_output(path, kind).encode())]     # pragma: no cover - raises


def write_files_atomically(files: list[tuple[str, bytes]]) -> None:
    """Write every ``(path, bytes)``: all of them appear, or (on any failure) none of the new
    ones does.  ``-`` writes to stdout (a single output only)."""
    if len(files) == 1 and files[0][0] == "-":
        with atomic_output("-", "wb") as f:
            f.write(files[0][1])
        return
    temps: list[tuple[str, str]] = []
    done: list[str] = []
    try:
        for path, data in files:
            target = Path(path)
            directory = target.parent if str(target.parent) else Path(".")
            fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=directory)
            temps.append((tmp, path))
            with os.fdopen(fd, "wb") as f:
                f.write(data)
        for tmp, path in temps:
            os.replace(tmp, path)
            done.append(path)
    except BaseException:
        for tmp, _ in temps:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        for path in done:             # roll back the part of the set already renamed
            with contextlib.suppress(OSError):
                os.unlink(path)
        raise


def save_scene(stream: BifsStream, config: BifsConfig | None, path: str | os.PathLike, *,
               use_names: bool = False, predictive: bool = False, gpac_compat: bool = False,
               gpac_pad: bool = False, kind: str | None = None,
               names: dict[str, int] | None = None) -> list[str]:
    """Write a scene to ``path`` (``.bifs``, ``.nhnt`` = the triple, ``.json``, ``.bt``; ``kind``
    overrides the extension).  Returns the paths written.  Options as :func:`encode_scene`
    (stream outputs only); ``names`` (DEF name -> ID) names unnamed nodes in a BT output."""
    files = scene_output_files(stream, config, os.fspath(path), kind=kind, use_names=use_names,
                               predictive=predictive, gpac_compat=gpac_compat, gpac_pad=gpac_pad,
                               names=names)
    write_files_atomically(files)
    return [p for p, _ in files]


# --- statistics ---------------------------------------------------------------------------------

def stats_of_bytes(data: bytes, kind: str, name: str = "<input>", path: str | None = None, *,
                   gpac_compat: bool = False) -> dict:
    """:func:`~fbacodec.scene.stats.bifs_stats` of scene file bytes (``bt``/``scene``
    inputs are encoded first with the default options; ``total_bits`` is then the size of that
    ``.bifs``)."""
    if kind in ("bifs", "nhnt"):
        oti, dsi, timescale, aus, nbytes = raw_stream(data, kind, name, path)
    else:
        stream, cfg, _ = parse_scene(data, kind, name, path)
        oti, dsi, timescale, aus = encode_scene(stream, cfg)
        nbytes = len(write_bifs_file(oti, dsi, timescale, aus))
    st = bifs_stats(dsi, oti, aus, file_bits=8 * nbytes, timescale=timescale,
                    gpac_compat=gpac_compat)
    st["source"] = name
    st["source_kind"] = kind
    return st


def scene_stats(path: str | os.PathLike, *, gpac_compat: bool = False) -> dict:
    """Statistics of a scene file (see :mod:`fbacodec.scene.stats`); for ``.nhnt``,
    ``total_bits`` counts the three files."""
    path = os.fspath(path)
    kind = scene_kind(path)
    if kind == "nhnt":
        base = _nhnt_base(path)
        nhnt, _, _ = _read_nhnt_triple(base)
        return stats_of_bytes(nhnt, "nhnt", base + ".nhnt", base + ".nhnt",
                              gpac_compat=gpac_compat)
    return stats_of_bytes(_read(path), kind, path, path, gpac_compat=gpac_compat)


# --- CLI handlers (contract: fbacodec.cli._bifs_tool) ------------------------------------------

def _parse_input(inp, options: dict | None = None):
    return parse_scene(inp.data, inp.kind, inp.name, inp.path,
                       gpac_compat=bool((options or {}).get("gpac_compat")))


def cli_encode(inputs: list, output: str | None, options: dict | None = None) -> dict:
    """``fbacodec encode scene.bt|scene.json|scene.bifs -o out.bifs|out.nhnt|out.json|out.bt``.

    ``options``: ``use_names``, ``predictive``, ``gpac_compat``, ``gpac_pad`` (bools).  Returns
    a report: output file(s), bytes, access units, OTI, config bytes."""
    options = options or {}
    (inp,) = inputs
    if output is None:
        raise SceneFileError("give -o/--output (.bifs, .nhnt, .json or .bt) for a scene")
    if Path(output).suffix.lower() == ".fba":
        raise SceneFileError(f"{output}: a scene encodes to .bifs or .nhnt (or .json/.bt), not "
                             f".fba")
    stream, cfg, meta = _parse_input(inp, options)
    kind = _output_kind(output)
    flags = {k: bool(options.get(k)) for k in ("use_names", "predictive", "gpac_compat",
                                               "gpac_pad")}
    files = scene_output_files(stream, cfg, output, kind=kind, names=meta.get("names"), **flags)
    write_files_atomically(files)
    report: dict[str, Any] = {"input": inp.name, "output": [p for p, _ in files],
                              "bytes": sum(len(d) for _, d in files),
                              "access_units": len(stream.access_units), **flags}
    if kind in ("bifs", "nhnt"):
        if kind == "bifs":
            oti, dsi, _, aus = read_bifs_file(files[0][1])
        else:
            oti, dsi, _, aus = parse_nhnt(files[0][1], files[1][1], files[2][1])
        report.update({"oti": oti, "config_hex": bytes(dsi).hex(),
                       "au_bytes": [len(a[1]) for a in aus]})
    return report


def cli_decode(inp, output: str, fmt: str | None = None, options: dict | None = None) -> None:
    """``fbacodec decode scene.bifs|scene.nhnt -o out.json|out.bt`` (also .bifs/.nhnt, which
    re-encodes; ``-`` = scene JSON on stdout)."""
    options = options or {}
    if fmt in ("fap", "bap"):
        raise SceneFileError(f"{inp.name}: a scene decodes to .json or .bt, not .{fmt}")
    if output == "-" and fmt is None:
        fmt = "json"
    kind = _output_kind(output, fmt)
    stream, cfg, meta = _parse_input(inp, options)
    files = scene_output_files(stream, cfg, output, kind=kind, names=meta.get("names"),
                               gpac_compat=bool(options.get("gpac_compat")))
    write_files_atomically(files)


def cli_stats(inp, as_json: bool):
    """``fbacodec stats scene.bifs [--json]``: the stats dict (JSON) or the text tables."""
    st = stats_of_bytes(inp.data, inp.kind, inp.name, inp.path)
    return st if as_json else format_bifs_stats(st, inp.name)
