"""The BIFS-Anim frame header and configuration (bifs-anim.md).

::

    AnimationFrame:
      is_intra                 u(1)
      active                   u(1) per node of the configuration's mask
      temporal header          fba-stream.md §3.2 rows a-k (frame rate / time code only if intra)
      per active node, in configuration order: face or body data (fba-stream.md §4 / §7)
      zero padding to a byte   (one frame = one access unit)

Configuration: a BIFSConfig with ``isCommandStream = 0`` (bifs.md §1): ``randomAccess``, then
each animated node ID (the ID itself, not ID - 1: bifs-anim.md's decision, as GPAC's encoder)
with ``moreMasks``.  The node IDs use the scene stream's ``nodeIDbits``.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..bifs.config import decode_bifs_config, encode_bifs_config
from ..errors import BitstreamError, EncodeError
from ..fba.syntax import (PlaneHeader, read_intra_timing, read_skip_frames, skip_chunks,
                          write_intra_timing)
from ..scene.model import BifsConfig

__all__ = ["AnimConfig", "anim_config_bytes", "parse_anim_config", "FrameHeader",
           "read_frame_header", "write_frame_header"]


@dataclass
class AnimConfig:
    node_ids: list[int]
    node_id_bits: int
    random_access: bool = True
    route_id_bits: int = 0
    version: int = 1


def anim_config_bytes(cfg: AnimConfig) -> bytes:
    """The DSI: e.g. nodeIDbits 3, RA 1, node 1 -> ``18 12``; nodes 1 and 2 -> ``18 13 40``."""
    if not cfg.node_ids:
        raise EncodeError("a BIFS-Anim stream animates at least one node")
    for n in cfg.node_ids:
        if not 0 <= n < 2 ** cfg.node_id_bits:
            raise EncodeError(f"node ID {n} does not fit nodeIDbits {cfg.node_id_bits}")
    return encode_bifs_config(BifsConfig(version=cfg.version, node_id_bits=cfg.node_id_bits,
                                         route_id_bits=cfg.route_id_bits,
                                         is_command_stream=False,
                                         random_access=cfg.random_access,
                                         anim_node_ids=list(cfg.node_ids)))


def parse_anim_config(dsi: bytes, oti: int = 1) -> AnimConfig:
    cfg = decode_bifs_config(dsi, oti)
    if cfg.is_command_stream:
        raise BitstreamError("this BIFSConfig is a command stream's, not a BIFS-Anim "
                             "configuration (isCommandStream 1)", 0, what="BIFS-Anim config")
    return AnimConfig(list(cfg.anim_node_ids), cfg.node_id_bits, cfg.random_access,
                      cfg.route_id_bits, cfg.version)


@dataclass
class FrameHeader:
    is_intra: bool
    active: list[bool]
    frame_rate: tuple[int, int, int] | None = None
    time_code: tuple[int, int, int] | None = None
    skip: int = 0

    @classmethod
    def from_plane(cls, h: PlaneHeader, active: list[bool], skip: int) -> "FrameHeader":
        return cls(h.is_intra, active, h.frame_rate, h.time_code, skip)


def write_frame_header(w, h: FrameHeader) -> None:
    w.write(int(h.is_intra), 1)
    for a in h.active:
        w.write(int(a), 1)
    if h.is_intra:
        write_intra_timing(w, h.frame_rate, h.time_code)
    if h.skip:
        w.write(1, 1)
        for c in skip_chunks(h.skip):
            w.write(c, 4)
    else:
        w.write(0, 1)


def read_frame_header(r, nodes: int) -> FrameHeader:
    h = FrameHeader(bool(r.read_bit("is_intra")),
                    [bool(r.read_bit("active")) for _ in range(nodes)])
    if h.is_intra:
        # a zero time-code marker is an error here (strict): BIFS-Anim has no legacy writers
        h.frame_rate, h.time_code = read_intra_timing(r, strict=True)
    h.skip, _ = read_skip_frames(r)
    return h
