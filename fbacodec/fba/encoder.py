"""FBA elementary stream encoder: the choices the standard leaves to the encoder.

Stream layout: object start code, planes, stuffing + end code 0x000001B1 (fba-stream.md §13).
Only predictive coding (coding_type 0) is written.

Choices (all deterministic, so equal input gives byte-identical output):

* **Masks** come from the data: a parameter is transmitted when its mask bit in the source frame
  is set.  Per group the mask type is 3 when every parameter of the group is active, 0 when none
  is, 1 otherwise (type 2 costs the same bits as 1 but asks the decoder to interpolate).
* **Intra planes** are sent for the first frame, whenever the mask changes (the mask can only
  change in an intra plane, §4.3), every ``intra_period`` output frames (counted from the last
  non-forced intra plane; these periodic planes also repeat the frame rate), and — forced — when an
  inter level would not fit even the widest range (notes
  item 7: |level| > 1860 // scaler, e.g. a BAP wrapping from -pi to +pi).  A symbol outside the
  transmitted range is never emitted.
* **Levels**: every value is quantised with §6.1 first, ``L = quant(v, step)``, clamped to the
  widest representable level (``31 * 60 // scaler``; counted in ``report["clamps"]``).  An intra
  plane sends ``L``; a P plane sends ``L - L_prev`` where ``L_prev`` is the decoder's
  reconstruction.  So every decoded value is exactly ``dequant(quant(v, step), step)`` (no drift,
  no tie-breaking difference between intra and inter).
* **Ranges** (``ranges="tight"``): per intra period (an intra plane and the P planes up to the
  next intra plane) the tightest ``t`` numbers that hold that period's intra levels and inter
  differences.  A table is sent when the decoder's current ranges (what earlier tables set) do
  not hold what the period needs, when a range the period uses was never transmitted (the §6.3
  defaults are never relied on: decoders may differ there), or when it pays for itself: intra
  symbols cost log2(n) bits in their uniform model, a period's
  inter symbols the Laplace code length of an n-symbol adaptive model (see ``_choose_tables``).
  Notes item 4: FAP 4 (lower_t_midlip) never gets an intra t = 0/0 (t_imax is raised to 1), so a
  visage-style decoder never re-applies its defaults and
  both readings of §6.3/§8 keep the same ranges.
  With more than one intra period the encoder also tries one range set for the whole stream
  (level extremes over every masked frame, differences over consecutive frames with the same
  mask): later intra planes then omit their tables.  It keeps whichever stream is smaller
  (``report["range_scope"]`` = ``"period"`` or ``"stream"``).
  ``ranges="default"`` is the naive mode: §6.3 default ranges (BAPs, which have none, use t = 31
  as the visage frame API does), widened to t = 31 where the data do not fit (notes item 8), all
  four tables and the frame rate in every intra plane, no skipping of identical frames.
* **Frame rate** is sent in the first intra plane and in periodic (``intra_period``) intra planes.
* **Skip frames** (notes item 6): a frame whose levels equal the last reconstruction is not coded
  (``skip=True``), and gaps in the source frame numbers are skip counts; a plane's skip count
  covers the frames up to the next plane (the last plane's covers the trailing ones).  Output
  frame numbers start at 0 (the first source frame).
* **Short final plane** (notes item 3): a final plane shorter than the bits left in its byte is
  sent with ``skip_frames = 1`` and one ``0000`` chunk.
* **Start-code look-alikes** (notes item 2): where the byte boundary after a plane happens to
  hold 0x000001B1 / 0x000001BB inside the next plane, that plane gets a plane start code
  (``report["start_codes_inserted"]``; see ``_assemble``).
* **Face and body** in one stream need the same frame numbers; if they differ, the union of the
  frame numbers is coded and each track holds its previous frame (its first frame before it
  starts) where it has none.  Frame rates must agree.
* **kbps=TARGET** chooses fap_quant / bap_quant per intra period (the span from a non-forced
  intra plane to the next): the smallest quantiser (1..31; with both parts the same index for
  both) whose trial encoding of that span meets the target, else 31.  ``report["kbps"]`` says
  what it got.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from bitarray import bitarray

from .. import native
from ..animation import Animation, BapTrack, FapTrack
from ..bits import BitWriter
from ..entropy.sac import SacEncoder
from ..errors import EncodeError
from ..tables import NUM_BAPS, NUM_FAPS
from . import quant as Qm
from .decoder import MAX_OUTPUT_FRAMES
from .parts import encode_part_data, write_part_intra_header
from .report import EncodeReport
from .syntax import (BAP_LAYOUT, END_CODE, FAP_LAYOUT, FBA_OBJECT_PLANE_START_CODE,
                     FBA_OBJECT_START_CODE, LEGACY_PLANE_START_CODE, PlaneHeader,
                     encode_frame_rate, minmax_table_bits, stuffing_bits, write_plane_header)

__all__ = ["encode_fba", "FbaEncoderOptions", "FbaEncoded"]


@dataclass
class FbaEncoderOptions:
    fap_quant: int = 1
    bap_quant: int = 1
    intra_period: int | None = None
    kbps: float | None = None
    ranges: str = "tight"                # "tight" | "default"
    skip: bool = True
    bap_step_table: str = "active"       # "active" | "standard"
    plane_start_codes: bool = False      # stuffing + 0x000001BB before every intra plane
    record_symbols: bool = False


@dataclass
class FbaEncoded:
    data: bytes
    report: EncodeReport
    symbols: list | None = None


# -- per-part source preparation -------------------------------------------------------------

def _levels(values: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """Vectorised §6.1 quant over a (F, P) array with per-column steps (0 = identity)."""
    v = values.astype(np.int64)
    a = np.abs(v)
    st = np.where(steps == 0, 1, steps).astype(np.int64)
    h = st // 2
    lev = np.where(a <= h, 0, (a + h) // st)
    lev = np.where(v < 0, -lev, lev)
    return np.where(steps == 0, v, lev)


class _PartSource:
    """Levels of one track at one quantiser, as Python lists per frame."""

    def __init__(self, kind, values, mask, q, steps, scaler, extra=None):
        self.kind = kind
        maxlev = Qm.max_level(scaler)
        lev = _levels(values, np.asarray(steps, dtype=np.int64)) * mask
        clamped = np.clip(lev, -maxlev, maxlev)
        self.clamp_rows = np.count_nonzero(clamped != lev, axis=1)
        self.levels = np.ascontiguousarray(clamped, dtype=np.int64)
        self._rows = None
        self.maxlev = maxlev
        self.q = q
        self.steps = steps
        self.scaler = scaler
        self.extra = extra           # face: (F, 7) sub-parameter levels + (F, 3) flag bits
        self.mask = mask
        self._extremes = None
        # coding order columns whose level difference from the previous frame exceeds the
        # widest inter range (notes item 7: a forced intra plane)
        order = FAP_LAYOUT.coding_order if kind == "fap" else BAP_LAYOUT.coding_order
        exc = np.zeros(len(clamped), dtype=bool)
        if len(clamped) > 1:
            cols = np.asarray(order)
            d = np.abs(np.diff(clamped[:, cols], axis=0)) > maxlev
            exc[1:] = (d & mask[1:, cols]).any(axis=1)
        self.exceeds = exc

    @property
    def rows(self) -> list:
        """The levels as Python lists per frame (the pure coder's input)."""
        if self._rows is None:
            self._rows = self.levels.tolist()
        return self._rows

    def row(self, k: int) -> list:
        return self._rows[k] if self._rows is not None else self.levels[k].tolist()

    def stream_extremes(self):
        """Level max/min over every masked frame and difference max/min over consecutive frames
        with the same mask (the ranges one table set for the whole stream needs)."""
        if self._extremes is None:
            lev = self.levels
            m = self.mask
            big = np.int64(1) << 40
            imax = np.where(m, lev, -big).max(axis=0)
            imin = np.where(m, lev, big).min(axis=0)
            if len(lev) > 1:
                same = np.all(m[1:] == m[:-1], axis=1)[:, None] & m[1:]
                d = lev[1:] - lev[:-1]
                dmax = np.where(same, d, -big).max(axis=0)
                dmin = np.where(same, d, big).min(axis=0)
            else:
                dmax = dmin = np.zeros(lev.shape[1], np.int64)
            self._extremes = tuple(np.clip(a, -(1 << 20), 1 << 20).tolist()
                                   for a in (imax, imin, dmax, dmin))
        return self._extremes


class _PartState:
    """Mirror of the decoder's range state for one part (what the tables must change)."""

    def __init__(self, n):
        self.sent = [[False] * n for _ in range(4)]   # range came from a transmitted table
        self.ranges = None           # [imax, imin, pmax, pmin] lists of level magnitudes/signs
        self.intra_serial = 0


def _face_extra(track: FapTrack, fq: int):
    """(F, 7) levels of the FAP 1/2 sub-parameters and (F, 3) raw flags, clamped to legal values."""
    vis = track.viseme
    exp = track.expression
    raw = np.stack([vis[:, 0], vis[:, 1], vis[:, 2], exp[:, 0], exp[:, 1], exp[:, 2], exp[:, 3]],
                   axis=1).astype(np.int64)
    hi = np.array([14, 14, 63, 6, 63, 6, 63])
    cl = np.clip(raw, 0, hi)
    clipped = cl != raw
    quantised = np.array([False, False, True, False, True, False, True])
    if fq:
        h = fq // 2
        ql = np.where(cl <= h, 0, (cl + h) // fq)
        cl = np.where(quantised, ql, cl)
    flags = np.stack([vis[:, 3], exp[:, 4], exp[:, 5]], axis=1).astype(np.int64) & 1
    m = np.stack([track.mask[:, 0]] * 3 + [track.mask[:, 1]] * 4, axis=1)
    fm = np.stack([track.mask[:, 0], track.mask[:, 1], track.mask[:, 1]], axis=1)
    return (cl * m), (flags * fm), np.count_nonzero(clipped & m, axis=1)


# -- the encoder -----------------------------------------------------------------------------

class _Encoder:
    def __init__(self, anim: Animation, opt: FbaEncoderOptions, range_scope: str = "period"):
        self.opt = opt
        self.range_scope = range_scope
        if opt.ranges not in ("tight", "default"):
            raise EncodeError(f"ranges must be 'tight' or 'default', not {opt.ranges!r}")
        if opt.bap_step_table not in Qm.BAP_STEP_TABLES:
            raise EncodeError("bap_step_table must be 'active' or 'standard'")
        for name, q in (("fap_quant", opt.fap_quant), ("bap_quant", opt.bap_quant)):
            if not 0 <= int(q) <= 31:
                raise EncodeError(f"{name} = {q} outside 0..31")
        if opt.intra_period is not None and opt.intra_period < 1:
            raise EncodeError("intra_period must be >= 1")
        face, body = anim.face, anim.body
        if face is None and body is None:
            raise EncodeError("nothing to encode: the animation has neither FAPs nor BAPs")
        for t in (face, body):
            if t is not None and t.nframes == 0:
                raise EncodeError("a track without frames cannot be encoded")
            if t is not None and np.any(np.diff(t.frame_numbers) <= 0):
                raise EncodeError("frame numbers must be strictly increasing")
            if t is not None and t.nframes > 1:
                # a gap is sent as skipped frames (4 bits per 15): a gap beyond what the
                # decoder outputs at all is refused instead of written for minutes/gigabytes
                gaps = np.diff(t.frame_numbers)
                k = int(np.argmax(gaps))
                if gaps[k] >= MAX_OUTPUT_FRAMES:
                    raise EncodeError(
                        f"frame numbers jump from {int(t.frame_numbers[k])} to "
                        f"{int(t.frame_numbers[k + 1])}: a gap of {MAX_OUTPUT_FRAMES} frames or "
                        f"more (the decoder's output limit) cannot be sent as skipped frames")
        if face is not None and body is not None:
            if abs(face.frame_rate - body.frame_rate) > 1e-6:
                raise EncodeError(f"face and body frame rates differ ({face.frame_rate} vs "
                                  f"{body.frame_rate})")
            face, body = _align(face, body)
        self.face = face
        self.body = body
        track = face if face is not None else body
        self.frame_rate = float(track.frame_rate)
        self.warnings = []
        if self.frame_rate > 0:
            self.rate_fields = encode_frame_rate(self.frame_rate)
        else:
            # a rate of 0 (unknown) is not sent: decoders use their default (30 fps, §3.2)
            self.rate_fields = None
            self.warnings.append(f"frame rate {self.frame_rate} not sent (decoders assume 30)")
        fn = track.frame_numbers
        self.rel_array = (fn - fn[0]).astype(np.int64)
        self.rel = self.rel_array.tolist()
        self.F = len(self.rel)
        changed = np.zeros(self.F, dtype=bool)
        for t in (face, body):
            if t is not None and self.F > 1:
                changed[1:] |= (t.mask[1:] != t.mask[:-1]).any(axis=1)
        self._mask_changes = np.flatnonzero(changed)
        self.paramset = (1 if face is not None else 0) | (2 if body is not None else 0)
        self.face_mask = face.mask if face is not None else None
        self.body_mask = body.mask if body is not None else None
        self._cache = {}
        self.symbols = [] if opt.record_symbols else None
        self.stats = {"clamps": 0, "forced_intra": 0, "intra_planes": 0, "planes": 0,
                      "skipped_frames": 0, "short_final_plane_protected": 0,
                      "start_codes_inserted": 0}
        self.periods = []
        # frames whose coded content equals the previous frame's (at a given quantiser)
        self.face_state = _PartState(NUM_FAPS)
        self.body_state = _PartState(NUM_BAPS)

    # sources at a quantiser, cached
    def sources(self, fq, bq):
        key = (fq, bq)
        s = self._cache.get(key)
        if s is not None:
            return s
        fs = bs = None
        same = np.ones(self.F, dtype=bool)
        same[0] = False
        clamps = np.zeros(self.F, dtype=np.int64)
        if self.face is not None:
            t = self.face
            steps = Qm.fap_steps(fq)
            ex_lev, ex_flags, c2 = _face_extra(t, fq)
            fs = _PartSource("fap", t.values, t.mask, fq, steps, Qm.range_scaler(fq),
                             (np.ascontiguousarray(ex_lev, dtype=np.int64),
                              np.ascontiguousarray(ex_flags, dtype=np.int64)))
            clamps += fs.clamp_rows + c2
            lev = fs.levels
            same[1:] &= np.all(lev[1:] == lev[:-1], axis=1)
            same[1:] &= np.all(ex_lev[1:] == ex_lev[:-1], axis=1)
            same[1:] &= np.all(ex_flags[1:] == ex_flags[:-1], axis=1)
            same[1:] &= np.all(t.mask[1:] == t.mask[:-1], axis=1)
        if self.body is not None:
            t = self.body
            steps = Qm.bap_steps(bq, self.opt.bap_step_table)
            bs = _PartSource("bap", t.values, t.mask, bq, steps,
                             Qm.range_scaler(Qm.BAP_PRED_SCALE[bq]))
            clamps += bs.clamp_rows
            lev = bs.levels
            same[1:] &= np.all(lev[1:] == lev[:-1], axis=1)
            same[1:] &= np.all(t.mask[1:] == t.mask[:-1], axis=1)
        s = (fs, bs, same, clamps.tolist())
        self._cache[key] = s
        return s

    # -- planning ---------------------------------------------------------------------------
    def plan_period(self, k0, fq, bq, span_start):
        """Plan one intra period from frame k0 (an intra plane).  Returns (coded frame indices,
        next frame index, next_is_forced).

        The period ends at the first frame whose mask differs, at the intra_period boundary, or
        (forced) at the first coded frame whose levels differ from the last coded frame's by more
        than the widest inter range.  Frames equal to the previous one are skipped; so the last
        coded frame's levels equal the previous frame's, and "differs from the last coded frame"
        is "differs from the previous frame", which :class:`_PartSource` finds for all frames at
        once."""
        fs, bs, same, _ = self.sources(fq, bq)
        opt = self.opt
        skip_identical = opt.skip and opt.ranges == "tight"
        end = self.F
        mc = self._mask_changes
        i = int(np.searchsorted(mc, k0 + 1))
        if i < len(mc):
            end = int(mc[i])
        if opt.intra_period:
            ip = int(np.searchsorted(self.rel_array, self.rel[span_start] + opt.intra_period))
            end = min(end, max(ip, k0 + 1))
        exc = self._exceeding(fq, bq, skip_identical)
        forced = False
        i = int(np.searchsorted(exc, k0 + 1))
        if i < len(exc) and exc[i] < end:
            end = int(exc[i])
            forced = True
        js = np.arange(k0 + 1, end)
        if skip_identical:
            js = js[~same[k0 + 1:end]]
        return [k0] + js.tolist(), end, forced

    def _exceeding(self, fq, bq, skip_identical):
        """Sorted frame indices that force an intra plane if reached inside a period."""
        key = ("exc", fq, bq, skip_identical)
        x = self._cache.get(key)
        if x is None:
            fs, bs, same, _ = self.sources(fq, bq)
            exc = np.zeros(self.F, dtype=bool)
            for src in (fs, bs):
                if src is not None:
                    exc |= src.exceeds
            if skip_identical:
                exc &= ~same
            x = self._cache[key] = np.flatnonzero(exc)
        return x

    # -- writing ----------------------------------------------------------------------------
    def write_period(self, out, coded, k_next, fq, bq, periodic, first):
        """Code one intra period: append a plane per coded frame to ``out`` (:class:`_Planes`).

        The intra plane is coded here; its P planes by the compiled core when it is active
        (same bits, :mod:`fbacodec.native`), else plane by plane."""
        fs, bs, same, clamp_list = self.sources(fq, bq)
        opt = self.opt
        k0 = coded[0]
        self.stats["intra_planes"] += 1
        self.stats["planes"] += len(coded)
        self.stats["clamps"] += sum(clamp_list[k0:k_next])
        fmask = self.face_mask[k0].tolist() if fs is not None else None
        bmask = self.body_mask[k0].tolist() if bs is not None else None
        tables = {}
        if fs is not None:
            tables["fap"] = (self._wanted_t(fs, FAP_LAYOUT, fmask, coded), self._needs)
        if bs is not None:
            tables["bap"] = (self._wanted_t(bs, BAP_LAYOUT, bmask, coded), self._needs)
        serial = self.face_state.intra_serial = self.face_state.intra_serial + 1
        # number_of_frames_to_skip per plane: up to the next coded frame, the next period, or
        # the last source frame
        rel = self.rel_array
        ca = np.asarray(coded, dtype=np.int64)
        skips = np.empty(len(coded), dtype=np.int64)
        skips[:-1] = rel[ca[1:]] - rel[ca[:-1]] - 1
        skips[-1] = (rel[k_next] - rel[ca[-1]] - 1) if k_next < self.F else (rel[-1] - rel[ca[-1]])
        self.stats["skipped_frames"] += int(skips.sum())
        models = {}
        core = native.fba_core() if self.symbols is None else None
        for n, k in enumerate(coded):
            is_intra = n == 0
            if n == 1 and core is not None and self._write_p_planes(core, out, fs, bs, fmask,
                                                                     bmask, ca, skips):
                break
            skip = int(skips[n])
            data = BitWriter()
            enc = SacEncoder(data)
            if fs is not None:
                self._write_part(data, enc, fs, FAP_LAYOUT, fmask, k,
                                 coded[n - 1] if n else None, tables.get("fap"), models, serial,
                                 self.face_state)
            if bs is not None:
                self._write_part(data, enc, bs, BAP_LAYOUT, bmask, k,
                                 coded[n - 1] if n else None, tables.get("bap"), models, serial,
                                 self.body_state)
            h = PlaneHeader(is_intra, self.paramset, skip=skip)
            if is_intra and (first or periodic or opt.ranges == "default"):
                h.frame_rate = self.rate_fields
            out.add(h, data.bits, is_intra and opt.plane_start_codes)
            first = False

    def _write_p_planes(self, core, out, fs, bs, fmask, bmask, coded, skips) -> bool:
        """The P planes of a period (``coded[1:]``) in one call of the compiled core; False
        (nothing written) when the core refuses, and the caller codes them in Python."""
        args = [coded, skips, self.paramset]
        for src, layout, mask, state in ((fs, FAP_LAYOUT, fmask, self.face_state),
                                         (bs, BAP_LAYOUT, bmask, self.body_state)):
            if src is None:
                args += [None, (), (), ()]
                if layout is FAP_LAYOUT:
                    args += [None, None, 0, 0, 0]
                continue
            act = [i for i in layout.coding_order if mask[i]]
            rng = state.ranges
            args += [src.levels, act, [rng[3][i] for i in act], [rng[2][i] for i in act]]
            if layout is FAP_LAYOUT:
                ex_lev, ex_flags = src.extra
                args += [ex_lev, ex_flags, int(mask[0]), int(mask[1]),
                         Qm.ve_blend_range(src.q)]
        res = core.encode_p_planes(*args)
        if res is None:
            return False
        buf, starts, lens = res
        out.add_run(buf, np.frombuffer(starts, dtype=np.int64), np.frombuffer(lens, dtype=np.int64),
                    skips[1:], self.opt.plane_start_codes)
        return True

    def _wanted_t(self, src, layout, mask, coded):
        """Per parameter (imax, imin, pmax, pmin) t numbers for this intra period."""
        opt = self.opt
        n = layout.nparams
        act = [i for i in layout.coding_order if mask[i]]
        lev = src.levels
        if self.range_scope == "stream" and opt.ranges == "tight":
            imax_l, imin_l, dmax, dmin = src.stream_extremes()
        else:
            intra = lev[coded[0]].tolist()
            imax_l = imin_l = intra
            if len(coded) > 1:
                d = np.diff(lev[coded], axis=0)
                dmax = d.max(axis=0).tolist()
                dmin = d.min(axis=0).tolist()
            else:
                dmax = dmin = [0] * n
        s = src.scaler
        out = [[0] * n for _ in range(4)]
        # what this period needs (levels): the intra level and the inter difference extremes
        intra_p = lev[coded[0]].tolist()
        if len(coded) > 1:
            dp = np.diff(lev[coded], axis=0)
            self._needs = (intra_p, dp.max(axis=0).tolist(), dp.min(axis=0).tolist(),
                           len(coded) - 1)
        else:
            self._needs = (intra_p, [0] * n, [0] * n, 0)
        for i in act:
            need = (Qm.t_for_max(imax_l[i], s), Qm.t_for_min(imin_l[i], s), Qm.t_for_max(dmax[i], s),
                    Qm.t_for_min(dmin[i], s))
            if opt.ranges == "default":
                if layout is FAP_LAYOUT:
                    ti, tp = Qm.FAP_DEFAULT_T[i]
                    dflt = (ti, ti, tp, tp)
                else:
                    dflt = (31, 31, 31, 31)
                need = tuple(dv if nv <= dv else Qm.T_MAX for nv, dv in zip(need, dflt))
            elif layout is FAP_LAYOUT and i == 3 and need[0] == 0 and need[1] == 0:
                need = (1,) + need[1:]          # notes item 4
            for k in range(4):
                out[k][i] = need[k]
        return out

    def _write_part(self, w, enc, src, layout, mask, k, kprev, t, models, serial, state):
        """One part of a plane: the intra header (range tables chosen here) and the data."""
        is_face = layout is FAP_LAYOUT
        if t is not None:
            t, needs = t
        act = [i for i in layout.coding_order if mask[i]]
        scaler = src.scaler
        if kprev is None:
            if state.ranges is None:
                if is_face:
                    d = [[0] * NUM_FAPS for _ in range(4)]
                    for i in range(2, NUM_FAPS):
                        ti, tp = Qm.FAP_DEFAULT_T[i]
                        d[0][i] = Qm.range_from_t(ti, scaler)
                        d[1][i] = -d[0][i]
                        d[2][i] = Qm.range_from_t(tp, scaler)
                        d[3][i] = -d[2][i]
                    state.ranges = d
                else:
                    state.ranges = [[0] * NUM_BAPS for _ in range(4)]
            wanted = [[0] * layout.nparams for _ in range(4)]
            for kk in range(4):
                sign = -1 if kk % 2 else 1
                for i in act:
                    wanted[kk][i] = sign * Qm.range_from_t(t[kk][i], scaler)
            if self.opt.ranges == "default":
                flags = [True] * 4
            else:
                flags = _choose_tables(state.ranges, wanted, act, needs,
                                       minmax_table_bits(layout, mask), state.sent)
            write_part_intra_header(w, layout, src.q, mask, flags, t)
            for kk in range(4):
                if flags[kk]:
                    for i in act:
                        state.ranges[kk][i] = wanted[kk][i]
                        state.sent[kk][i] = True
        extra = None
        if is_face:
            ex_lev, ex_flags = src.extra
            extra = (ex_lev[k].tolist(), ex_lev[kprev].tolist() if kprev is not None else None,
                     ex_flags[k].tolist(), mask)
        encode_part_data(w, enc, layout, act, src.q, src.row(k),
                         src.row(kprev) if kprev is not None else None, state.ranges, models,
                         extra, self.symbols, serial)


class _Planes:
    """The coded planes of a stream, flat: plane i is ``bits[starts[i]:starts[i] + lens[i]]``
    (header and data), ``marks[i]`` asks for stuffing + a plane start code before it."""

    def __init__(self):
        self.bits = bitarray(endian="big")
        self.starts = []
        self.lens = []
        self.marks = []
        self.last_skip = None        # number_of_frames_to_skip of the last plane
        self.last_skip_bit = 0       # its header's skip_frames bit (a P or intra plane)

    def __len__(self) -> int:
        return len(self.starts)

    def total_bits(self, first: int = 0) -> int:
        return sum(self.lens[first:])

    def add(self, header: PlaneHeader, data, mark: bool) -> None:
        hw = BitWriter()
        write_plane_header(hw, header)
        self.starts.append(len(self.bits))
        self.lens.append(len(hw) + len(data))
        self.marks.append(bool(mark))
        self.last_skip = header.skip
        self.last_skip_bit = len(self.bits) + len(hw) - 1
        self.bits += hw.bits
        self.bits += data

    def add_run(self, buf: bytes, starts, lens, skips, intra_mark: bool) -> None:
        """P planes from the compiled core: header + data bits from ``starts`` in ``buf``."""
        if not len(starts):
            return
        base = len(self.bits)
        run = bitarray(endian="big")
        run.frombytes(buf)
        del run[int(starts[-1] + lens[-1]):]
        self.bits += run
        self.starts.extend((starts + base).tolist())
        self.lens.extend(lens.tolist())
        self.marks.extend([False] * len(starts))
        self.last_skip = int(skips[-1])
        # a P header is is_intra, paramset (2 bits), skip_frames
        self.last_skip_bit = base + int(starts[-1]) + 3

    def short_final_alternative(self):
        """The last plane with ``skip_frames = 1`` and one ``0000`` chunk (notes item 3), as
        (start, length) in ``bits`` (appended there), or None when its skip count is not 0."""
        if not self.starts or self.last_skip != 0:
            return None
        s, n = self.starts[-1], self.lens[-1]
        cut = self.last_skip_bit - s            # header bits before skip_frames
        alt = self.bits[s:s + cut] + bitarray("10000") + self.bits[s + cut + 1:s + n]
        start = len(self.bits)
        self.bits += alt
        return start, len(alt)


_CODES_AFTER_A_PLANE = (END_CODE, FBA_OBJECT_PLANE_START_CODE, LEGACY_PLANE_START_CODE)


def _assemble(planes: _Planes, stats: dict) -> bytes:
    """Object start code, planes, stuffing + end code.

    Two protections for decoders that look for start codes after a plane:
    * notes item 3: a final plane shorter than the bits left in its byte gets ``skip_frames = 1``
      and one ``0000`` chunk;
    * notes item 2: where the 32 bits at the byte boundary a decoder peeks at after a plane
      (the next one, or 8 bits on when aligned, §2.2) happen to read 0x000001B1 / 0x000001BB /
      0x00000103 inside the next plane, that plane is preceded by stuffing + a plane start code,
      so that neither a peeking decoder (visage) nor one that checks the stuffing pattern ends
      the object or eats the plane there.  The check runs on the assembled stream and repeats
      until no boundary is ambiguous (insertions shift the alignment of what follows)."""
    alt = planes.short_final_alternative()
    marks = np.array(planes.marks, dtype=np.uint8)
    starts = np.asarray(planes.starts, dtype=np.int64)
    lens = np.asarray(planes.lens, dtype=np.int64)
    core = native.fba_core()
    src = planes.bits.tobytes() if core is not None else None
    while True:
        if core is not None:
            data, ends, protected = core.assemble(src, starts, lens, marks,
                                                  alt[0] if alt else -1, alt[1] if alt else -1)
            ends = np.frombuffer(ends, dtype=np.int64)
        else:
            data, ends, protected = _assemble_once(planes, starts, lens, marks, alt)
        # the 32 bits at the byte boundary after each plane (but the last), where the next
        # plane has no start code
        b = (ends[:-1] + 8 - ends[:-1] % 8) // 8
        ok = (b + 4 <= len(data)) & (marks[1:] == 0)
        bad = None
        if ok.any():
            buf = np.frombuffer(data, dtype=np.uint8).astype(np.uint32)
            bi = b[ok]
            val = (buf[bi] << 24) | (buf[bi + 1] << 16) | (buf[bi + 2] << 8) | buf[bi + 3]
            hit = np.isin(val, np.array(_CODES_AFTER_A_PLANE, dtype=np.uint32))
            if hit.any():
                bad = int(np.flatnonzero(ok)[np.argmax(hit)]) + 1
        if bad is None:
            stats["short_final_plane_protected"] = int(protected)
            stats["start_codes_inserted"] = int(marks.sum()) - sum(planes.marks)
            return data
        marks[bad] = 1


def _assemble_once(planes: _Planes, starts, lens, marks, alt):
    """One assembly with the given start-code marks: (stream bytes, plane end bits, protected)."""
    w = BitWriter()
    w.write(FBA_OBJECT_START_CODE, 32)
    ends = np.zeros(len(starts), dtype=np.int64)
    protected = 0
    bits = planes.bits
    last = len(starts) - 1
    for idx in range(len(starts)):
        if marks[idx]:
            v, nb = stuffing_bits(w.pos)
            w.write(v, nb)
            w.write(FBA_OBJECT_PLANE_START_CODE, 32)
        s, n = int(starts[idx]), int(lens[idx])
        if idx == last and alt is not None and n < 8 - w.pos % 8:
            s, n = alt
            protected = 1
        w.write_bits(bits[s:s + n])
        ends[idx] = w.pos
    v, nb = stuffing_bits(w.pos)
    w.write(v, nb)
    w.write(END_CODE, 32)
    return w.getvalue(), ends, protected


def _adaptive_cost(n: int, count: int) -> float:
    """Code length (bits) of ``count`` symbols in a fresh adaptive n-symbol model, up to the part
    that does not depend on n (Laplace estimator: log2((count + n - 1)! / (n - 1)!))."""
    return (math.lgamma(count + n) - math.lgamma(n)) / math.log(2)


def _choose_tables(cur, wanted, act, needs, table_bits, sent):
    """Which of the four range tables an intra plane sends (flags for i_max, i_min, p_max, p_min).

    A table must be sent when the decoder's current ranges do not hold what this period needs,
    or when a range it would use was never transmitted (the §6.3 defaults are not relied on: other
    decoders may have other defaults, §6.3/§17 item 4; an inter table is not needed by a period
    without P planes).  Otherwise it is sent only when the bits it saves exceed its own size:
    intra symbols cost log2(n) in their uniform model, the period's inter symbols the Laplace
    code length of an adaptive model of n symbols."""
    intra, dmax, dmin, n_inter = needs
    flags = [False] * 4
    for base, lo_need, hi_need in ((0, intra, intra), (2, dmin, dmax)):
        unused = base == 2 and n_inter == 0
        best = None
        for send_hi in (False, True):
            if not send_hi and not unused and any(
                    cur[base][i] < hi_need[i] or not sent[base][i] for i in act):
                continue
            for send_lo in (False, True):
                if not send_lo and not unused and any(
                        cur[base + 1][i] > lo_need[i] or not sent[base + 1][i] for i in act):
                    continue
                hi = wanted[base] if send_hi else cur[base]
                lo = wanted[base + 1] if send_lo else cur[base + 1]
                if base == 0:
                    cost = sum(math.log2(hi[i] - lo[i] + 1) for i in act)
                elif n_inter:
                    cost = sum(_adaptive_cost(hi[i] - lo[i] + 1, n_inter) for i in act)
                else:
                    cost = 0.0
                cost += table_bits * (send_hi + send_lo)
                if best is None or cost < best[0] - 1e-6:
                    best = (cost, send_hi, send_lo)
        flags[base], flags[base + 1] = best[1], best[2]
    return flags


def _align(face: FapTrack, body: BapTrack):
    if np.array_equal(face.frame_numbers, body.frame_numbers):
        return face, body
    union = np.union1d(face.frame_numbers, body.frame_numbers)

    def idx(fn):
        # index of the last source frame <= n (the first frame before the track starts)
        return np.clip(np.searchsorted(fn, union, side="right") - 1, 0, len(fn) - 1)

    fi = idx(face.frame_numbers)
    bi = idx(body.frame_numbers)
    face2 = FapTrack(face.frame_rate, union, face.mask[fi], face.values[fi], face.viseme[fi],
                     face.expression[fi], face.name)
    body2 = BapTrack(body.frame_rate, union, body.mask[bi], body.values[bi], body.name)
    return face2, body2


def encode_fba(animation: Animation, options: FbaEncoderOptions | None = None) -> FbaEncoded:
    """Encode ``animation`` as an FBA elementary stream (choices: module docstring)."""
    opt = options or FbaEncoderOptions()
    first = _encode_once(animation, opt, "period")
    if opt.ranges != "tight" or first.report["intra_planes"] == 1:
        return first            # one intra period: its own ranges are the tightest
    second = _encode_once(animation, opt, "stream")
    return second if len(second.data) < len(first.data) else first


def _encode_once(animation: Animation, opt: FbaEncoderOptions, scope: str) -> FbaEncoded:
    e = _Encoder(animation, opt, scope)
    out = _Planes()
    k = 0
    first = True
    periods = []
    kbps_trials = 0
    while k < e.F:
        # a span: from a non-forced intra plane to the next non-forced one
        if opt.kbps is not None:
            q, trials = _choose_quant(e, k)
            kbps_trials += trials
            fq = bq = q
        else:
            fq, bq = opt.fap_quant, opt.bap_quant
        span_start = k
        periodic = opt.intra_period is not None and k > 0
        while True:
            coded, k_next, forced = e.plan_period(k, fq, bq, span_start)
            n0 = len(out)
            e.write_period(out, coded, k_next, fq, bq, periodic and k == span_start, first)
            periods.append({"frame": e.rel[k], "fap_quant": fq if e.face is not None else None,
                            "bap_quant": bq if e.body is not None else None,
                            "planes": len(coded), "bits": out.total_bits(n0),
                            "forced": k != span_start})
            first = False
            k = k_next
            if not forced or k >= e.F:
                break
            e.stats["forced_intra"] += 1
    data = _assemble(out, e.stats)
    nout = e.rel[-1] + 1
    seconds = nout / (e.frame_rate if e.frame_rate > 0 else 30.0)
    report = EncodeReport(
        frames=nout, source_frames=e.F, planes=e.stats["planes"],
        intra_planes=e.stats["intra_planes"], forced_intra=e.stats["forced_intra"],
        skipped_frames=e.stats["skipped_frames"], bits=8 * len(data), bytes=len(data),
        frame_rate=e.frame_rate, bits_per_frame=8 * len(data) / nout,
        kbps=8 * len(data) / seconds / 1000.0, clamps=e.stats["clamps"],
        short_final_plane_protected=e.stats["short_final_plane_protected"],
        start_codes_inserted=e.stats["start_codes_inserted"],
        ranges=opt.ranges, range_scope=scope, periods=periods, warnings=e.warnings,
        quantisers=[(p["frame"], p["fap_quant"], p["bap_quant"]) for p in periods
                    if not p["forced"]])
    if opt.kbps is not None:
        report.kbps_target = opt.kbps
        report.kbps_met = report.kbps <= opt.kbps
        report.kbps_trials = kbps_trials
    return FbaEncoded(data, report, e.symbols)


def _choose_quant(e: _Encoder, k: int):
    """Smallest quantiser 1..31 whose trial encoding of the span at k meets the target."""
    target = e.opt.kbps
    trials = 0

    def rate(q):
        nonlocal trials
        trials += 1
        saved = (e.face_state, e.body_state, e.stats, e.symbols, e.range_scope)
        e.face_state, e.body_state = _PartState(NUM_FAPS), _PartState(NUM_BAPS)
        e.range_scope = "period"
        e.stats = dict(saved[2])
        e.symbols = None
        try:
            out = _Planes()
            kk = k
            while True:
                coded, k_next, forced = e.plan_period(kk, q, q, k)
                e.write_period(out, coded, k_next, q, q, False, kk == 0)
                kk = k_next
                if not forced or kk >= e.F:
                    break
        finally:
            e.face_state, e.body_state, e.stats, e.symbols, e.range_scope = saved
        end = e.rel[kk] if kk < e.F else e.rel[-1] + 1
        frames = max(end - e.rel[k], 1)
        nbits = out.total_bits()
        return nbits / (frames / (e.frame_rate if e.frame_rate > 0 else 30.0)) / 1000.0

    lo, hi = 1, 31
    if rate(lo) <= target:
        return lo, trials
    if rate(hi) > target:
        return hi, trials
    while hi - lo > 1:           # rate(lo) > target >= rate(hi)
        mid = (lo + hi) // 2
        if rate(mid) <= target:
            hi = mid
        else:
            lo = mid
    return hi, trials
