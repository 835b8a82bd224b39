"""fbacodec: MPEG-4 Face and Body Animation codec (FBA streams, BIFS scenes, .fap/.bap files).

The public API (see the README's "Python" section)::

    import fbacodec
    anim = fbacodec.read_animation("anger.fap")
    enc = fbacodec.encode_fba(anim, fap_quant=2)
    back = fbacodec.decode_fba(enc.data).animation

Names are imported on first use (PEP 562), so ``import fbacodec`` and the command line start
fast.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.2.0"

#: public name -> module that defines it
_EXPORTS = {
    # animation data and files
    "Animation": ".animation", "FapTrack": ".animation", "BapTrack": ".animation",
    "read_animation": ".api", "write_animation": ".api",
    # the FBA stream
    "encode_fba": ".api", "decode_fba": ".api", "fba_stats": ".api",
    "FbaEncoderOptions": ".fba", "FbaEncoded": ".fba", "FbaDecoded": ".fba",
    # BIFS scenes
    "load_scene": ".api", "save_scene": ".api", "encode_scene": ".api", "decode_scene": ".api",
    "scene_stats": ".api", "Scene": ".scene.files", "BifsStream": ".scene.model",
    "Node": ".scene.model",
    # encoded streams and containers
    "EncodedStream": ".containers.stream", "Sample": ".containers.stream",
    "read_stream": ".api", "write_stream": ".api",
    # formats and files
    "detect": ".io", "read_input": ".io", "write_outputs": ".fileio", "to_json": ".api",
    # errors
    "FbaCodecError": ".errors", "BitstreamError": ".errors", "EndOfStreamError": ".errors",
    "UnsupportedError": ".errors", "EncodeError": ".errors", "ParseError": ".errors",
    "OutputError": ".errors", "LimitError": ".errors", "FormatWarning": ".errors",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'fbacodec' has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


if TYPE_CHECKING:      # pragma: no cover - for type checkers and IDEs
    from .animation import Animation, BapTrack, FapTrack
    from .api import (decode_fba, decode_scene, encode_fba, encode_scene, fba_stats,
                      load_scene, read_animation, read_stream, save_scene, scene_stats,
                      to_json, write_animation, write_stream)
    from .containers.stream import EncodedStream, Sample
    from .errors import (BitstreamError, EncodeError, EndOfStreamError, FbaCodecError,
                         FormatWarning, LimitError, OutputError, ParseError, UnsupportedError)
    from .fba import FbaDecoded, FbaEncoded, FbaEncoderOptions
    from .fileio import write_outputs
    from .io import detect, read_input
    from .scene.files import Scene
    from .scene.model import BifsStream, Node
