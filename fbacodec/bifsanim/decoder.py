"""BIFS-Anim decoder: access units -> FAP/BAP frames per animated node.

Each node of the configuration keeps its own part state (:class:`fbacodec.fba.parts.PartState`:
mask, ranges, models, prediction), built only by an intra frame in which it is active; the part
data are read by the FBA part decoders (:mod:`fbacodec.fba.parts`).  The node's kind (Face or
Body) comes from the scene: ``node_kinds`` maps node ID -> ``"face"`` / ``"body"``; a configured
node the scene lacks (or that is no Face/Body node) is a BitstreamError.

Time comes from the container: frame number = sample time x frame rate / timescale, rounded
(the frame rate of the first intra frame's temporal header, else ``timescale / first delta``).
A frame holds until the next access unit; the last one lasts ``1 + its skip count``.  Where the
skip count of an earlier frame disagrees with the sample times, the sample times win (a
FormatWarning says so).

Every frame must end within its access unit, followed only by zero padding to the byte
(the part decoders' look-ahead reads 32 appended zero bits).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from ..animation import Animation, BapTrack, FapTrack
from ..bits import BitReader
from ..containers.stream import EncodedStream
from ..entropy.sac import SacDecoder
from ..errors import BitstreamError, EndOfStreamError, FbaCodecError, FormatWarning
from ..fba.parts import (BAP_GROUPS, FAP_GROUPS, PartState, decode_body_part,
                         decode_face_part, hold_missing, read_part_intra_header)
from ..fba.syntax import BAP_LAYOUT, FAP_LAYOUT, decode_frame_rate
from ..tables import NUM_BAPS, NUM_FAPS
from .frame import AnimConfig, parse_anim_config, read_frame_header

__all__ = ["BifsAnimDecoded", "decode_bifs_anim"]


@dataclass
class BifsAnimDecoded:
    config: AnimConfig
    kinds: dict[int, str]
    tracks: dict[int, FapTrack | BapTrack]        # node ID -> its frames
    frame_rate: float
    #: per AU: time, frame, is_intra, active, bits {"header", "padding", "<id>:fap_header", ...}
    frames: list = field(default_factory=list)

    def animation(self) -> Animation:
        """One Animation: the Face node and the Body node (at most one of each)."""
        faces = [n for n, k in self.kinds.items() if k == "face" and n in self.tracks]
        bodies = [n for n, k in self.kinds.items() if k == "body" and n in self.tracks]
        if len(faces) > 1 or len(bodies) > 1:
            raise BitstreamError(f"the stream animates {len(faces)} Face and {len(bodies)} Body "
                                 f"nodes; a .fap/.bap/frames file holds one of each",
                                 what="BIFS-Anim")
        return Animation(self.tracks[faces[0]] if faces else None,
                         self.tracks[bodies[0]] if bodies else None, {})


def decode_bifs_anim(stream: EncodedStream, node_kinds: dict[int, str], *,
                     bap_step_table: str = "active", strict: bool = False,
                     limits=None) -> BifsAnimDecoded:
    """Decode ``stream`` (see the module docstring); ``limits``: a
    :class:`fbacodec.limits.Limits` (default: the current ones), whose ``max_frames`` bounds the
    output frames (sample times and skip counts could ask for millions)."""
    from ..limits import resolve
    max_frames = resolve(limits).max_frames
    cfg = parse_anim_config(stream.dsi, stream.oti)
    kinds = {}
    for nid in cfg.node_ids:
        k = node_kinds.get(nid)
        if k not in ("face", "body"):
            raise BitstreamError(f"the BIFS-Anim configuration animates node {nid}, which the "
                                 f"scene does not define as a Face or Body node"
                                 + (f" (it is a {k} node)" if k else ""), 0,
                                 what="BIFS-Anim config")
        kinds[nid] = k
    if len(set(cfg.node_ids)) != len(cfg.node_ids):
        raise BitstreamError(f"node IDs repeated in the configuration: {cfg.node_ids}", 0,
                             what="BIFS-Anim config")
    def fresh():
        return [PartState(FAP_LAYOUT if kinds[n] == "face" else BAP_LAYOUT)
                for n in cfg.node_ids]

    states = fresh()
    rows: list[list] = [[] for _ in cfg.node_ids]       # per node: row per AU (None = hold)
    frames = []
    fps = None
    times = [s.time for s in stream.samples]
    for k, s in enumerate(stream.samples):
        h, got, bits = _decode_au(s.data, k, cfg.node_ids, kinds, states, strict,
                                  bap_step_table)
        if h.frame_rate is not None and fps is None:
            fr = decode_frame_rate(*h.frame_rate)
            if fr > 0:
                fps = fr
        if k == 0 and not h.is_intra:
            raise BitstreamError("the first BIFS-Anim frame is not intra", 0,
                                 what=f"BIFS-Anim AU {k}")
        independent = False
        if h.is_intra and all(h.active):
            # a random access point: the frame decodes alone to the same rows and state
            alone = fresh()
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", FormatWarning)   # a trial, not the decode
                    _, rows_alone, _ = _decode_au(s.data, k, cfg.node_ids, kinds, alone,
                                                  strict, bap_step_table)
                independent = rows_alone == got and all(
                    _same_state(a, b) for a, b in zip(alone, states))
            except FbaCodecError:
                independent = False
        for j in range(len(cfg.node_ids)):
            rows[j].append(got[j])
        frames.append({"time": s.time, "is_intra": h.is_intra, "active": list(h.active),
                       "skip": h.skip, "is_rap": s.is_rap, "independent": independent,
                       "bits": bits})
    if not frames:
        raise BitstreamError("BIFS-Anim stream without access units", 0, what="BIFS-Anim")
    if fps is None:
        fps = stream.timescale / (times[1] - times[0]) if len(times) > 1 and times[1] > times[0] \
            else 25.0
    fnum = [int(round(t * fps / stream.timescale)) for t in times]
    f0 = fnum[0]
    repeats = []
    for k in range(len(frames)):
        if k + 1 < len(frames):
            rep = fnum[k + 1] - fnum[k]
            if rep <= 0:
                raise BitstreamError(f"AU {k + 1}: sample time {times[k + 1]} is not after the "
                                     f"previous frame", None, what="BIFS-Anim")
            if rep != frames[k]["skip"] + 1:
                warnings.warn(f"BIFS-Anim AU {k}: skip count {frames[k]['skip']} disagrees with "
                              f"the sample times ({rep - 1} frames to the next AU); the sample "
                              f"times are used", FormatWarning, stacklevel=2)
        else:
            rep = frames[k]["skip"] + 1
        repeats.append(rep)
        frames[k]["frame"] = fnum[k] - f0
    if sum(repeats) > max_frames:
        from ..errors import LimitError
        raise LimitError("max_frames", sum(repeats), max_frames, "BIFS-Anim output frames")
    tracks = {}
    for j, nid in enumerate(cfg.node_ids):
        tracks[nid] = _track(kinds[nid], rows[j], repeats, fps)
    return BifsAnimDecoded(cfg, kinds, tracks, fps, frames)


def _same_state(a: PartState, b: PartState) -> bool:
    """The same decoding state for what follows: masked parameters only (unmasked ones are
    neither coded nor output until an intra frame sets them)."""
    if a.mask != b.mask or a.quant != b.quant or a.ve_B != b.ve_B or a.ve_prev != b.ve_prev:
        return False
    on = [i for i, m in enumerate(a.mask) if m]
    return all(getattr(a, t)[i] == getattr(b, t)[i] for t in ("steps", "imin", "imax", "pmin",
                                                              "pmax", "prev") for i in on)


def _decode_au(data: bytes, k: int, ids, kinds, states, strict, bap_step_table):
    """One access unit: ``(header, rows, bits)``; ``rows[j]`` None for an inactive node."""
    # The FBA part decoders expect data after a segment (an FBA stream always has the
    # stuffing and the end code there): their 14-bit look-ahead reads these 32 appended
    # zero bits, which the arithmetic code makes irrelevant to the symbols.  A frame that
    # really needs them ends past the AU: truncated.
    end = 8 * len(data)
    r = BitReader(data + bytes(4), what=f"BIFS-Anim AU {k}")
    sac = SacDecoder(r, past_end="error")
    h = read_frame_header(r, len(ids))
    bits = {"header": r.pos}
    rows = []
    for j, nid in enumerate(ids):
        if not h.active[j]:
            rows.append(None)
            continue
        face = kinds[nid] == "face"
        st = states[j]
        p0 = r.pos
        part = "fap" if face else "bap"
        if h.is_intra:
            bits[f"{nid}:{part}_header"] = read_part_intra_header(r, st, face, strict,
                                                                  bap_step_table)
        elif not st.seen:
            raise r.error(f"predicted data for node {nid} before any intra frame in which "
                          f"it is active", pos=p0)
        group_bits = [0] * (FAP_GROUPS if face else BAP_GROUPS)
        row = (decode_face_part if face else decode_body_part)(r, sac, st, h.is_intra,
                                                               group_bits)
        for g in range(1, len(group_bits)):
            if group_bits[g]:
                bits[f"{nid}:{part}_group_{g}"] = group_bits[g]
        if group_bits[0]:
            key = f"{nid}:{part}_header"
            bits[key] = bits.get(key, 0) + group_bits[0]
        rows.append(row)
    if r.pos > end:
        raise EndOfStreamError(f"truncated: the frame data end at bit {r.pos}, after the "
                               f"{len(data)}-byte access unit", end, what=r.what)
    rest = end - r.pos
    if rest >= 8 or (rest and r.bits[r.pos:end].any()):
        raise r.error(f"{rest} bits after the frame data (a frame is padded with fewer "
                      f"than 8 zero bits)")
    bits["padding"] = rest
    return h, rows, bits


def _track(kind: str, rows: list, repeats: list[int], fps: float):
    face = kind == "face"
    empty = (([False] * NUM_FAPS, [0] * NUM_FAPS, [0] * 4, [0] * 6) if face
             else ([False] * NUM_BAPS, [0] * NUM_BAPS))
    held = hold_missing(rows, empty)
    rep = np.asarray(repeats, dtype=np.int64)
    frames = np.arange(int(rep.sum()), dtype=np.int64)
    mask = np.repeat(np.array([x[0] for x in held], dtype=bool), rep, axis=0)
    vals = np.repeat(np.array([x[1] for x in held], dtype=np.int64), rep, axis=0)
    if face:
        vis = np.repeat(np.array([x[2] for x in held], dtype=np.int64), rep, axis=0)
        exp = np.repeat(np.array([x[3] for x in held], dtype=np.int64), rep, axis=0)
        return FapTrack(fps, frames, mask, vals, vis, exp)
    return BapTrack(fps, frames, mask, vals)
