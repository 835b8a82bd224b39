"""The MPEG-4 FBA elementary stream (.fba): syntax, decoder and encoder (fba-stream.md).

Layers: :mod:`.quant` (quantisers, step sizes, ranges) -> :mod:`.syntax` (fixed-length fields,
masks, range tables) -> :mod:`.decoder` / :mod:`.encoder` (planes, arithmetic-coded segments).

The names below are imported on first use (PEP 562): loading the compiled core
(``fbacodec.fba._fbacore``, which ``fbacodec --version`` does to say which core is active) does
not import the codec and numpy with it.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__all__ = ["decode_fba", "FbaDecoded", "PlaneInfo", "encode_fba", "FbaEncoderOptions",
           "FbaEncoded"]

_HOME = {"decode_fba": ".decoder", "FbaDecoded": ".decoder", "PlaneInfo": ".decoder",
         "encode_fba": ".encoder", "FbaEncoderOptions": ".encoder", "FbaEncoded": ".encoder"}


def __getattr__(name: str) -> Any:
    if name not in _HOME:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(_HOME[name], __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


if TYPE_CHECKING:
    from .decoder import FbaDecoded, PlaneInfo, decode_fba
    from .encoder import FbaEncoded, FbaEncoderOptions, encode_fba
