"""The BIFS codec (MPEG-4 Systems scene description, bifs.md): node tables, quantisers, coding
state, BIFSConfig, decoder, encoder and predictive MF fields.

The scene model it decodes into and encodes from is :mod:`fbacodec.scene.model`; files that
carry a BIFS stream are in :mod:`fbacodec.containers`.
"""

from .codec import (DEFAULT_MAX_DEPTH, BifsDecoder, BifsEncoder, BifsStats, decode_stream,
                    encode_stream)
from .coding import CodingState
from .config import config_for_stream, decode_bifs_config, encode_bifs_config

__all__ = ["BifsDecoder", "BifsEncoder", "BifsStats", "CodingState", "DEFAULT_MAX_DEPTH",
           "decode_stream", "encode_stream", "config_for_stream", "decode_bifs_config",
           "encode_bifs_config"]
