"""The MPEG-4 FBA elementary stream (.fba): syntax, decoder and encoder (fba-stream.md).

Layers: :mod:`.quant` (quantisers, step sizes, ranges) -> :mod:`.syntax` (fixed-length fields,
masks, range tables) -> :mod:`.decoder` / :mod:`.encoder` (planes, arithmetic-coded segments).
"""

from .decoder import FbaDecoded, PlaneInfo, decode_fba
from .encoder import FbaEncoded, FbaEncoderOptions, encode_fba

__all__ = ["decode_fba", "FbaDecoded", "PlaneInfo", "encode_fba", "FbaEncoderOptions",
           "FbaEncoded"]
