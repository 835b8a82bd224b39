"""The Python API: the functions ``import fbacodec`` offers (re-exported by ``fbacodec``).

Each is a thin, typed entry to the library: the same code the command line runs.  Results are
typed objects (dataclasses and NamedTuples: :class:`~fbacodec.animation.Animation`,
:class:`~fbacodec.fba.FbaEncoded`, :class:`~fbacodec.fba.FbaDecoded`,
:class:`~fbacodec.containers.stream.EncodedStream`, :class:`~fbacodec.scene.files.Scene`), and
:func:`to_json` turns any of them into plain JSON data.  Files are written through
:func:`fbacodec.fileio.write_outputs` (all outputs or none, ``open()`` permissions).
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any

from typing import TYPE_CHECKING

from .containers.stream import EncodedStream
from .fileio import write_outputs

if TYPE_CHECKING:           # numpy and the codecs load on first use, not at import
    from .animation import Animation

__all__ = ["read_animation", "write_animation", "encode_fba", "decode_fba", "fba_stats",
           "load_scene", "save_scene", "encode_scene", "decode_scene", "scene_stats",
           "read_stream", "write_stream", "to_json"]


def read_animation(path: str | os.PathLike, kind: str | None = None) -> Animation:
    """Read a .fap, .bap, frames JSON or .fba file (``-`` = stdin) into an Animation (a .fap
    fills ``face``, a .bap ``body``).  ``kind`` forces the format (``fap``, ``bap``, ``frames``,
    ``fba``); else the registry decides (:mod:`fbacodec.io`)."""
    from .io import ANIMATION, UnknownFormatError, read_input
    inp = read_input(path, kind)
    if inp.format.domain != ANIMATION:
        raise UnknownFormatError(f"{inp.name}: {inp.format.description}, not animation frames")
    return inp.format.load(inp)


def write_animation(animation: Animation, path: str | os.PathLike, kind: str | None = None, *,
                    dialect: str | None = None) -> list[str]:
    """Write ``animation`` as .fap / .bap / frames JSON (``kind`` from the extension unless
    given); a .fap of an animation with a body puts the body beside it as a .bap (and the
    reverse).  Returns the paths written."""
    from .formats import animation_output_files
    path = os.fspath(path)
    if kind is None:
        ext = os.path.splitext(path)[1].lower()
        kind = {".fap": "fap", ".bap": "bap", ".json": "frames"}.get(ext)
        if kind is None:
            raise ValueError(f"{path}: cannot tell the animation format from the extension; "
                             f"give kind='fap', 'bap' or 'frames'")
    files = animation_output_files(animation, kind, path, dialect=dialect)
    return write_outputs(files)


def encode_fba(animation: Animation, options=None, **option_values):
    """Encode an Animation into an FBA elementary stream: an :class:`~fbacodec.fba.FbaEncoded`
    (``.data`` the stream bytes, ``.report`` what the encoder chose).  Options: a
    :class:`~fbacodec.fba.FbaEncoderOptions` or its fields as keywords (``fap_quant=4``...)."""
    from .fba import FbaEncoderOptions
    from .fba import encode_fba as _encode
    if options is None:
        options = FbaEncoderOptions(**option_values)
    elif option_values:
        options = dataclasses.replace(options, **option_values)
    return _encode(animation, options)


def decode_fba(data: bytes, *, strict: bool = False, bap_step_table: str = "active"):
    """Decode FBA stream bytes: an :class:`~fbacodec.fba.FbaDecoded` (``.animation``, the
    ``.planes``, the bit accounting)."""
    from .fba import decode_fba as _decode
    return _decode(data, strict=strict, bap_step_table=bap_step_table)


def fba_stats(data: bytes, *, strict: bool = False) -> dict:
    """Where the bits of an FBA stream go (``fbacodec stats --json``): ``total_bits`` and
    groupings that each sum to it."""
    from .fba.stats import fba_stats as _stats
    return _stats(data, strict=strict)


def load_scene(path: str | os.PathLike, *, gpac_compat: bool = False):
    """Load a scene (.bt, .wrl, scene JSON, .bifs, NHNT): a :class:`~fbacodec.scene.files.Scene`
    ``(stream, config, meta)``."""
    from .scene.files import load_scene as _load
    return _load(path, gpac_compat=gpac_compat)


def save_scene(scene, path: str | os.PathLike, **options) -> list[str]:
    """Write a scene (a Scene, or a :class:`~fbacodec.scene.model.BifsStream`) as .bifs, NHNT
    (the three files), scene JSON or BT, by extension.  Options of :func:`encode_scene` for
    streams.  Returns the paths written."""
    from .scene.files import Scene
    from .scene.files import save_scene as _save
    if isinstance(scene, Scene):
        return _save(scene.stream, scene.config, path, names=scene.meta.get("names"), **options)
    return _save(scene, None, path, **options)


def encode_scene(stream, config=None, **options) -> EncodedStream:
    """Encode a scene (a Scene or a BifsStream) into a BIFS :class:`EncodedStream` (MP4Box's
    choices; ``use_names``, ``predictive``, ``gpac_compat``, ``gpac_pad``)."""
    from .scene.files import Scene
    from .scene.files import encode_scene as _encode
    if isinstance(stream, Scene):
        stream, config = stream.stream, config or stream.config
    return _encode(stream, config, **options)


def decode_scene(encoded: EncodedStream, *, gpac_compat: bool = False):
    """Decode a BIFS :class:`EncodedStream` into a :class:`~fbacodec.scene.model.BifsStream`."""
    from .bifs.codec import decode_stream
    return decode_stream(encoded, gpac_compat=gpac_compat)


def scene_stats(path: str | os.PathLike, *, gpac_compat: bool = False) -> dict:
    """Where the bits of a scene file go (``fbacodec stats scene.bifs --json``)."""
    from .scene.files import scene_stats as _stats
    return _stats(path, gpac_compat=gpac_compat)


def read_stream(path: str | os.PathLike) -> EncodedStream:
    """The encoded BIFS stream of a ``.bifs`` file or an NHNT triple (any of its files)."""
    from .containers.bifsfile import read_bifs_file
    from .containers.nhnt import NHNT_PARTS, read_nhnt
    p = os.fspath(path)
    if p.lower().endswith(NHNT_PARTS):
        return read_nhnt(p)
    with open(p, "rb") as f:
        return read_bifs_file(f.read())


def write_stream(encoded: EncodedStream, path: str | os.PathLike) -> list[str]:
    """Write an encoded stream as ``.bifs`` or as an NHNT triple (``.nhnt``)."""
    from .containers.bifsfile import write_bifs_file
    from .containers.nhnt import NHNT_PARTS, nhnt_base, nhnt_bytes
    p = os.fspath(path)
    if p.lower().endswith(".nhnt"):
        base = nhnt_base(p)
        return write_outputs(list(zip([base + e for e in NHNT_PARTS], nhnt_bytes(encoded))))
    return write_outputs([(p, write_bifs_file(encoded))])


def to_json(obj: Any) -> Any:
    """Plain JSON data of a result: an Animation (frames JSON), a BifsStream or Scene (scene
    JSON), an EncodedStream (its config and access units, sizes and times), an FbaEncoded (the
    encoder's report), or anything made of dicts, lists, numbers and numpy values."""
    import json

    from .animation import Animation
    from .scene.files import Scene
    from .scene.model import BifsStream
    if isinstance(obj, Animation):
        from .formats import write_animation as _w
        return json.loads(_w(obj, "frames"))
    if isinstance(obj, Scene):
        from .scene.scenejson import scene_to_json
        return scene_to_json(obj.stream, obj.config)
    if isinstance(obj, BifsStream):
        from .scene.scenejson import scene_to_json
        return scene_to_json(obj)
    if isinstance(obj, EncodedStream):
        return {"oti": obj.oti, "dsi": obj.dsi.hex(), "timescale": obj.timescale,
                "samples": [{"time": s.time, "bytes": len(s.data), "is_rap": s.is_rap}
                            for s in obj.samples]}
    if hasattr(obj, "to_json") and callable(obj.to_json):
        return obj.to_json()
    from .fba import FbaDecoded, FbaEncoded
    if isinstance(obj, FbaEncoded):
        return {"bytes": len(obj.data), "report": obj.report.to_json()}
    if isinstance(obj, FbaDecoded):
        return {"frame_rate": obj.frame_rate, "total_bits": obj.total_bits,
                "planes": len(obj.planes), "frames": to_json(obj.animation)}
    return _plain(obj)


def _plain(v: Any) -> Any:
    if hasattr(v, "to_json") and callable(v.to_json):
        return v.to_json()
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, (str, int, float, bool)) or v is None:
        return v
    if hasattr(v, "item") and callable(v.item):
        try:
            return v.item()
        except (TypeError, ValueError):
            pass
    if hasattr(v, "tolist"):
        return v.tolist()
    if isinstance(v, bytes):
        return v.hex()
    return str(v)
