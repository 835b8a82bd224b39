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
from ..fba.syntax import PlaneHeader, skip_chunks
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
        if h.frame_rate is not None:
            rate, sec, off = h.frame_rate
            w.write(1, 1)
            w.write(rate, 8)
            w.write(sec, 4)
            w.write(off, 1)
        else:
            w.write(0, 1)
        if h.time_code is not None:
            hh, mm, ss = h.time_code
            w.write(1, 1)
            w.write(hh, 5)
            w.write(mm, 6)
            w.write(1, 1)
            w.write(ss, 6)
        else:
            w.write(0, 1)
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
        if r.read_bit("is_frame_rate"):
            h.frame_rate = (r.read(8, "frame_rate"), r.read(4, "seconds"),
                            r.read_bit("frequency_offset"))
        if r.read_bit("is_time_code"):
            hh = r.read(5, "time_code_hours")
            mm = r.read(6, "time_code_minutes")
            if not r.read_bit("marker_bit"):
                raise r.error("time code marker bit is 0", pos=r.pos - 1)
            h.time_code = (hh, mm, r.read(6, "time_code_seconds"))
    if r.read_bit("skip_frames"):
        total = 0
        while True:
            c = r.read(4, "number_of_frames_to_skip")
            total += c
            if c != 15:
                break
        h.skip = total
    return h
