"""FBA elementary stream decoder (fba-stream.md §1-§8, fba-stream-notes items 1-12).

``decode_fba(data)`` parses the object start code (or the legacy 0x101), then planes until the end
code 0x000001B1 or the end of the data, each optionally preceded by stuffing and a plane start code
(0x1BB, legacy 0x103).  The end of the object is recognised only after a legal stuffing pattern
(notes items 2, 3): a byte-aligned 0x000001xx alone may be plane data.

Decoder state follows §8: each part (face, body) is (re)built by an intra plane that contains it;
default FAP ranges (§6.3) are applied at the first face intra plane only (notes item 4: the §8
reading); BAPs have no defaults.  Predictions use the reconstruction.  Output: one row per output
frame; a plane's ``number_of_frames_to_skip`` delays the next plane and the plane's values are held
through its skipped frames (notes item 6).  Output frame numbers start at 0.

Every error is a positioned :class:`~fbacodec.errors.BitstreamError` (EndOfStreamError for
truncation, UnsupportedError for DCT coding).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from bitarray.util import ba2int

from ..animation import Animation, BapTrack, FapTrack
from ..bits import BitReader
from ..entropy.sac import SacDecoder
from .. import native
from ..errors import EndOfStreamError, FbaCodecError, FormatWarning
from ..tables import NUM_BAPS, NUM_FAPS
from . import quant as Qm
from .parts import (BAP_GROUPS, FAP_GROUPS, PartState, charge_groups, decode_body_part,
                    decode_face_part, hold_missing, read_part_intra_header)
from .syntax import (BAP_LAYOUT, END_CODE, FAP_LAYOUT, FBA_OBJECT_PLANE_START_CODE,
                     FBA_OBJECT_START_CODE, LEGACY_OBJECT_START_CODE, LEGACY_PLANE_START_CODE,
                     read_plane_header, decode_frame_rate)

__all__ = ["decode_fba", "FbaDecoded", "PlaneInfo", "MAX_OUTPUT_FRAMES"]

#: Bound on decoded output frames (skip counts are 4 bits per 15 frames, so garbage could ask for
#: millions); 2**17 frames is 87 minutes at 25 fps.
MAX_OUTPUT_FRAMES = 1 << 17

_PLANE_CODES = (FBA_OBJECT_PLANE_START_CODE, LEGACY_PLANE_START_CODE)
_DEFAULT_FRAME_RATE = 30.0       # §3.2 when no rate was ever sent


@dataclass
class PlaneInfo:
    """One decoded plane.  ``bits`` splits ``end_bit - start_bit`` exactly into: ``header`` (plane
    header with the temporal fields), ``fap_header`` / ``bap_header`` (quantiser, masks, gender,
    coding_type, range flags and tables of an intra plane; also the 2 flush bits of an empty
    segment), ``fap_group_1..10`` / ``bap_group_1..24`` (data bits by group: each symbol gets the
    bits the arithmetic decoder fetched for it, a segment's flush and stuffing bits go to its last
    symbol's group; FAP 1/2 segments and their flag bits are group 1), and ``stuffing`` (the
    next_start_code() stuffing before a following plane start code).  Only non-zero parts appear."""

    index: int
    frame: int                     # output frame number of this plane
    is_intra: bool
    skip: int                      # number_of_frames_to_skip
    start_bit: int                 # first bit of the plane header
    # end_bit: after the plane data, or after its stuffing when a plane start code follows
    end_bit: int
    paramset: int = 0
    bits: dict = field(default_factory=dict)
    fap_quant: int | None = None
    bap_quant: int | None = None
    time_code: tuple | None = None


@dataclass
class FbaDecoded:
    """``animation``: one row per output frame (skipped frames hold the plane before them);
    ``planes``: :class:`PlaneInfo` per plane; ``container_bits``: object start code, plane start
    codes (and the stuffing before a first-plane start code), final stuffing, end code, padding —
    so that ``sum(container_bits) + sum(plane extents) == 8 * len(data)``."""

    animation: Animation
    planes: list
    container_bits: dict
    frame_rate: float
    total_bits: int


def decode_fba(data: bytes, *, strict: bool = False, bap_step_table: str = "active",
               default_ranges: str = "first_intra",
               max_frames: int = MAX_OUTPUT_FRAMES) -> FbaDecoded:
    """Decode an FBA elementary stream (see the module docstring).

    ``bap_step_table`` selects the BQP table (§7.3; not signalled in the stream).  ``strict``
    turns repairable oddities (wrong marker bits, non-zero trailing data) into errors.
    ``default_ranges``: when the §6.3 default FAP ranges are installed — ``"first_intra"`` (§8,
    the default) or ``"visage"`` (whenever lower_t_midlip's intra range is 0/0, as the visage
    decoder does; notes item 4 — for interoperability checks).  ``max_frames`` bounds the output
    (memory) against garbage skip counts.

    With the compiled core (:mod:`fbacodec.native`) the arithmetic-coded data and the runs of P
    planes are decoded in C; a stream the core does not accept (any error) is decoded again by the
    pure path, which raises the error with its warnings."""
    if bap_step_table not in Qm.BAP_STEP_TABLES:
        raise ValueError("bap_step_table must be 'active' or 'standard'")
    if default_ranges not in ("first_intra", "visage"):
        raise ValueError("default_ranges must be 'first_intra' or 'visage'")
    core = native.fba_core()
    if core is not None:
        # warnings are held back until the compiled attempt succeeds (else the pure path
        # gives them again, with its error)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                out = _decode(data, strict, bap_step_table, default_ranges, max_frames, core)
            except FbaCodecError:
                out = None
        if out is not None:
            for w in caught:
                warnings.warn(w.message, w.category, stacklevel=2)
            return out
    return _decode(data, strict, bap_step_table, default_ranges, max_frames, None)


def _decode(data, strict, bap_table, default_ranges, max_frames, core_mod):
    """The plane loop.  ``core_mod`` None: pure; else the compiled core decodes the data and the
    runs of P planes, and None is returned when it gives up."""
    def warn(message):
        warnings.warn(message, FormatWarning, stacklevel=4)
    r = BitReader(data, what="FBA stream")
    total_bits = r.end
    container = {"object_start_code": 0, "plane_start_codes": 0, "final_stuffing": 0,
                 "end_code": 0, "padding": 0}
    code = r.read(32, "fba_object_start_code")
    if code not in (FBA_OBJECT_START_CODE, LEGACY_OBJECT_START_CODE):
        raise r.error("not an FBA stream", pos=0, expected="fba_object_start_code 0x000001BA",
                      found=f"0x{code:08X}")
    container["object_start_code"] = 32
    face = PartState(FAP_LAYOUT)
    face.visage_defaults = default_ranges == "visage"
    body = PartState(BAP_LAYOUT)
    sac = SacDecoder(r, past_end="error")
    core = None
    warned = 0
    if core_mod is not None:
        core = core_mod.DecoderCore(r.bits.tobytes(), r.end)
    planes: list[PlaneInfo] = []
    nplanes = 0
    time_codes = {}
    face_rows = []       # per plane: (mask tuple, values list, viseme list, expr list) or None
    body_rows = []
    repeats = []
    frame = 0
    frame_rate = None
    paramset_seen = 0
    bits = r.bits

    while True:
        if not nplanes:
            # optional plane start code before the first plane: (stuffing +) 0x1BB; both go to
            # the container bits
            if r.remaining() >= 32 and r.peek(32) in _PLANE_CODES:
                r.pos += 32
                container["plane_start_codes"] += 32
            elif r.remaining() >= 40 and r.peek(8) == 0x7F and \
                    ba2int(bits[r.pos + 8:r.pos + 40]) in _PLANE_CODES:
                r.pos += 40
                container["plane_start_codes"] += 40
        if core is not None and r.pos + 3 <= r.end and not bits[r.pos]:
            # a run of P planes, in C; it stops where a start code, the end or an intra plane
            # may follow
            status, r.pos, frame, paramset_seen, nplanes = core.run(r.pos, frame, max_frames,
                                                                    paramset_seen)
            if status < 0:
                return None
            events = core.events()
            for _plane, bit, old, new in events[warned:]:
                # a paramset change inside the run
                warn(f"FBA stream: bit {bit}: fba_paramset_mask changes from {old} to {new}")
            warned = len(events)
        else:
            start_bit = r.pos
            hdr_start = r.pos
            h = read_plane_header(r, strict=strict)
            info = PlaneInfo(nplanes, frame, h.is_intra, h.skip, start_bit, 0, h.paramset)
            info.time_code = h.time_code
            pbits = {"header": r.pos - hdr_start}
            if paramset_seen and h.paramset != paramset_seen:
                warn(f"FBA stream: bit {hdr_start}: fba_paramset_mask changes from "
                     f"{paramset_seen} to {h.paramset}")
            paramset_seen = h.paramset
            if h.frame_rate is not None:
                fr = decode_frame_rate(*h.frame_rate)
                if fr == 0:
                    warn(f"FBA stream: bit {hdr_start}: frame rate 0 ignored")
                else:
                    frame_rate = fr
            if core is not None:
                core.begin_plane(start_bit, int(h.is_intra), h.paramset, r.pos - hdr_start,
                                 h.skip, frame)
                if h.time_code is not None:
                    time_codes[nplanes] = h.time_code
            for which, part, is_face in ((0, face, True), (1, body, False)):
                if not h.paramset & (1 << which):
                    if core is None:
                        (face_rows if is_face else body_rows).append(None)
                    continue
                name = "fap" if is_face else "bap"
                group_bits = [0] * (FAP_GROUPS if is_face else BAP_GROUPS)
                hbits = 0
                if h.is_intra:
                    hbits = pbits[f"{name}_header"] = read_part_intra_header(r, part, is_face,
                                                                             strict, bap_table)
                elif not part.seen:
                    raise r.error(f"P plane with {name.upper()} data before any intra plane with "
                                  f"{name.upper()} data", pos=hdr_start)
                if core is not None:
                    if h.is_intra:
                        core.set_part(which, part.mask, part.active, part.group_of, part.steps,
                                      part.imin, part.imax, part.pmin, part.pmax, part.quant,
                                      part.ve_B, int(part.vis_on), int(part.exp_on))
                    pos = core.decode_part(which, r.pos, int(h.is_intra), hbits)
                    if pos < 0:
                        return None
                    r.pos = pos
                    continue
                if is_face:
                    face_rows.append(decode_face_part(r, sac, face, h.is_intra, group_bits))
                    info.fap_quant = face.quant
                else:
                    body_rows.append(decode_body_part(r, sac, body, h.is_intra, group_bits))
                    info.bap_quant = body.quant
                charge_groups(pbits, group_bits, name)
            repeats.append(h.skip + 1)
            frame += h.skip + 1
            if frame > max_frames:
                raise r.error(f"more than {max_frames} output frames (max_frames)", pos=hdr_start)
            if core is not None:
                core.end_plane(r.pos)
            else:
                info.end_bit = r.pos
                info.bits = pbits
                planes.append(info)
            nplanes += 1
        # -- what follows: end code, plane start code, end of data or the next plane --------
        e = r.pos
        if e >= r.end:
            break
        k = 8 - e % 8
        rest = r.end - e
        # legal stuffing: a 0 then k-1 ones (cheap tests first: most planes are followed by a
        # P plane header, which starts with 0 but rarely with 0 + ones to the byte boundary)
        stuff_ok = rest >= k and not bits[e] and bits.count(1, e + 1, e + k) == k - 1
        if stuff_ok and rest >= k + 32 and not bits.count(1, e + k, e + k + 23) \
                and bits[e + k + 23]:
            nxt = ba2int(bits[e + k:e + k + 32])
            if nxt == END_CODE:
                container["final_stuffing"] = k
                container["end_code"] = 32
                r.pos = e + k + 32
                break
            if nxt in _PLANE_CODES:
                # the stuffing belongs to this plane (its next_start_code()), the code to the
                # container
                r.pos = e + k + 32
                if core is not None:
                    core.end_plane(e + k, k)
                else:
                    planes[-1].end_bit = e + k
                    planes[-1].bits["stuffing"] = k
                container["plane_start_codes"] += 32
                continue
        if stuff_ok and rest == k:
            container["final_stuffing"] = k      # stuffing then end of data, no end code
            r.pos = r.end
            break
        if rest < 8 and not bits[e:r.end].any():
            r.pos = r.end                        # zero padding to a byte boundary
            container["padding"] += rest
            break
        # otherwise the next plane follows directly
    if not container["end_code"]:
        if strict:
            raise r.error("no end code 0x000001B1 (truncated stream?)", cls=EndOfStreamError)
        warn(f"FBA stream: no end code 0x000001B1 after {nplanes} planes "
             "(the stream may be truncated)")
    # trailing bytes after the end code
    if r.pos < r.end:
        container["padding"] += r.end - r.pos
        if strict and bits[r.pos:r.end].any():
            raise r.error("data after the FBA end code", pos=r.pos)
    if not nplanes:
        raise r.error("FBA object without planes")
    fr = frame_rate if frame_rate is not None else _DEFAULT_FRAME_RATE
    if core is None:
        anim = _build_animation(face_rows, body_rows, repeats, fr)
        return FbaDecoded(anim, planes, container, fr, total_bits)
    res = core.result()
    rec = np.frombuffer(res[0], dtype=np.int64).reshape(-1, res[1])
    anim = _animation_from_core(res, rec, fr)
    return FbaDecoded(anim, _CorePlanes(rec, time_codes), container, fr, total_bits)


# columns of the compiled core's plane records (fba/_fbacore.c)
(_C_START, _C_END, _C_INTRA, _C_SKIP, _C_PARAMSET, _C_HEADER, _C_FAPH, _C_BAPH, _C_STUFF, _C_FQ,
 _C_BQ, _C_FROW, _C_BROW, _C_FRAME, _C_FG) = range(15)
_C_BG = _C_FG + FAP_GROUPS


class _CorePlanes(Sequence):
    """The :class:`PlaneInfo` list of a compiled decode, built on first use (most callers of
    :func:`decode_fba` want the frames only)."""

    def __init__(self, rec, time_codes):
        self._rec = rec
        self._time_codes = time_codes
        self._list = None

    def _planes(self) -> list:
        if self._list is None:
            out = []
            tcs = self._time_codes
            for idx, row in enumerate(self._rec.tolist()):
                pbits = {"header": row[_C_HEADER]}
                info = PlaneInfo(idx, row[_C_FRAME], bool(row[_C_INTRA]), row[_C_SKIP],
                                 row[_C_START], row[_C_END], row[_C_PARAMSET], pbits,
                                 time_code=tcs.get(idx))
                if row[_C_FROW] >= 0:
                    if info.is_intra:
                        pbits["fap_header"] = row[_C_FAPH]
                    charge_groups(pbits, row[_C_FG:_C_FG + FAP_GROUPS], "fap")
                    info.fap_quant = row[_C_FQ]
                if row[_C_BROW] >= 0:
                    if info.is_intra:
                        pbits["bap_header"] = row[_C_BAPH]
                    charge_groups(pbits, row[_C_BG:_C_BG + BAP_GROUPS], "bap")
                    info.bap_quant = row[_C_BQ]
                if row[_C_STUFF]:
                    pbits["stuffing"] = row[_C_STUFF]
                out.append(info)
            self._list = out
        return self._list

    def __len__(self) -> int:
        return len(self._rec)

    def __getitem__(self, i):
        return self._planes()[i]

    def __iter__(self):
        return iter(self._planes())

    def __eq__(self, other):
        return list(self) == list(other)

    def __repr__(self) -> str:
        return repr(self._planes())


def _part_rows(index, rep, arrays):
    """Per output frame rows of one part from the core's rows: planes without the part hold its
    last row (an all-zero row before the part's first plane), skipped frames repeat their plane."""
    held = np.maximum.accumulate(index)
    out = []
    for a in arrays:
        if held[0] < 0:
            a = np.vstack([a, np.zeros((1, a.shape[1]), a.dtype)])
            held = np.where(held < 0, len(a) - 1, held)
        if len(held) != len(a) or (held != np.arange(len(a))).any():
            a = a[held]
        if (rep != 1).any():
            a = np.repeat(a, rep, axis=0)
        out.append(a)
    return out


def _animation_from_core(res, rec, fr) -> Animation:
    rep = rec[:, _C_SKIP] + 1
    nout = int(rep.sum())
    frames = np.arange(nout, dtype=np.int64)
    face = body = None
    if (rec[:, _C_FROW] >= 0).any():
        vals, masks, ve = _part_rows(rec[:, _C_FROW], rep, (
            np.frombuffer(res[2], dtype=np.int64).reshape(-1, NUM_FAPS),
            np.frombuffer(res[3], dtype=np.bool_).reshape(-1, NUM_FAPS),
            np.frombuffer(res[4], dtype=np.int64).reshape(-1, 10)))
        face = FapTrack(fr, frames.copy(), masks, vals, ve[:, :4].copy(), ve[:, 4:].copy())
    if (rec[:, _C_BROW] >= 0).any():
        vals, masks = _part_rows(rec[:, _C_BROW], rep, (
            np.frombuffer(res[5], dtype=np.int64).reshape(-1, NUM_BAPS),
            np.frombuffer(res[6], dtype=np.bool_).reshape(-1, NUM_BAPS)))
        body = BapTrack(fr, frames.copy(), masks, vals)
    return Animation(face, body, {})


# -- output ----------------------------------------------------------------------------------

def _build_animation(face_rows, body_rows, repeats, fr) -> Animation:
    rep = np.asarray(repeats, dtype=np.int64)
    nout = int(rep.sum())
    frames = np.arange(nout, dtype=np.int64)
    face = body = None
    if any(x is not None for x in face_rows):
        rows = hold_missing(face_rows, ([False] * NUM_FAPS, [0] * NUM_FAPS, [0] * 4, [0] * 6))
        mask = np.repeat(np.array([x[0] for x in rows], dtype=bool), rep, axis=0)
        vals = np.repeat(np.array([x[1] for x in rows], dtype=np.int64), rep, axis=0)
        vis = np.repeat(np.array([x[2] for x in rows], dtype=np.int64), rep, axis=0)
        exp = np.repeat(np.array([x[3] for x in rows], dtype=np.int64), rep, axis=0)
        face = FapTrack(fr, frames.copy(), mask, vals, vis, exp)
    if any(x is not None for x in body_rows):
        rows = hold_missing(body_rows, ([False] * NUM_BAPS, [0] * NUM_BAPS))
        mask = np.repeat(np.array([x[0] for x in rows], dtype=bool), rep, axis=0)
        vals = np.repeat(np.array([x[1] for x in rows], dtype=np.int64), rep, axis=0)
        body = BapTrack(fr, frames.copy(), mask, vals)
    return Animation(face, body, {})
