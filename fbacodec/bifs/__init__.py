"""BIFS (MPEG-4 Systems scene description) for FBA models: scene model, node tables, codec.

Re-exports the codec's public API; the scene model lives in :mod:`fbacodec.scene.model`, the node
tables in :mod:`fbacodec.bifs.nodetables`, the quantisers in :mod:`fbacodec.bifs.quant`.
"""

from .codec import (DEFAULT_MAX_DEPTH, BifsDecoder, BifsEncoder, BifsStats, decode_stream,
                    encode_stream)
from .config import config_for_stream, decode_bifs_config, encode_bifs_config
from ..containers.bifsfile import (nhnt_bytes, parse_nhnt, read_bifs_file, read_bifs_stream, read_nhnt,
                        write_bifs_file, write_bifs_stream, write_nhnt)

__all__ = ["BifsDecoder", "BifsEncoder", "BifsStats", "DEFAULT_MAX_DEPTH", "decode_stream",
           "encode_stream", "config_for_stream", "decode_bifs_config", "encode_bifs_config",
           "read_bifs_file", "write_bifs_file", "read_nhnt", "write_nhnt", "nhnt_bytes",
           "parse_nhnt", "read_bifs_stream", "write_bifs_stream"]
