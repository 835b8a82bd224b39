"""BIFS-Anim carriage of FAP/BAP frames (bifs-anim.md): the face/body data of the FBA stream,
per animated Face/Body node, in one byte-aligned BIFS-Anim frame per access unit.

* :mod:`.frame`: the configuration (node mask) and the frame header;
* :mod:`.encoder`: :func:`encode_bifs_anim` (reuses the FBA encoder's part bits unchanged);
* :mod:`.decoder`: :func:`decode_bifs_anim` (reuses :mod:`fbacodec.fba.parts`).
"""

from .decoder import BifsAnimDecoded, decode_bifs_anim
from .encoder import AnimNode, BifsAnimEncoded, encode_bifs_anim, timing_for_rate
from .frame import AnimConfig, anim_config_bytes, parse_anim_config

__all__ = ["AnimNode", "BifsAnimEncoded", "encode_bifs_anim", "BifsAnimDecoded",
           "decode_bifs_anim", "AnimConfig", "anim_config_bytes", "parse_anim_config",
           "timing_for_rate"]
