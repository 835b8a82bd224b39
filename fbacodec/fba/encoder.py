"""FBA elementary stream encoder: the choices the standard leaves to the encoder.

Stream layout: object start code, planes, stuffing + end code 0x000001B1 (fba-stream.md §13).
Only predictive coding (coding_type 0) is written.

Choices (all deterministic, so equal input gives byte-identical output):

* **Masks** come from the data: a parameter is transmitted when its mask bit in the source frame
  is set.  Per group the mask type is 3 when every parameter of the group is active, 0 when none
  is, 1 otherwise (type 2 costs the same bits as 1 but asks the decoder to interpolate).
* **Intra planes** are sent for the first frame, whenever the mask changes (the mask can only
  change in an intra plane, §4.3), every ``intra_period`` output frames (counted from the last
  non-forced intra plane; these periodic planes also repeat the frame rate), and — forced — when an inter level would not fit even the widest range (notes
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
  defaults are never relied on: decoders may differ there), or when it pays for itself: intra symbols cost log2(n) bits in their uniform model, a period's
  inter symbols the Laplace code length of an n-symbol adaptive model (see ``_choose_tables``).
  Notes item 4: FAP 4 (lower_t_midlip) never gets an intra t = 0/0 (t_imax is raised to 1), so a visage-style decoder never re-applies its defaults and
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
from bitarray.util import ba2int

from ..animation import Animation, BapTrack, FapTrack
from ..bits import BitWriter
from ..entropy.sac import SacEncoder
from ..errors import EncodeError
from ..tables import NUM_BAPS, NUM_FAPS
from . import quant as Qm
from .decoder import MAX_OUTPUT_FRAMES
from .parts import encode_part_data, write_part_intra_header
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
    report: dict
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
        self.levels = clamped
        self.rows = clamped.tolist()
        self.maxlev = maxlev
        self.q = q
        self.steps = steps
        self.scaler = scaler
        self.extra = extra           # face: (F, 7) sub-parameter levels + (F, 3) flag bits
        self.mask = mask
        self._extremes = None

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
            raise EncodeError(f"bap_step_table must be 'active' or 'standard'")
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
        self.rel = (fn - fn[0]).tolist()
        self.F = len(self.rel)
        self.paramset = (1 if face is not None else 0) | (2 if body is not None else 0)
        self.face_mask = face.mask.tolist() if face is not None else None
        self.body_mask = body.mask.tolist() if body is not None else None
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
                             (ex_lev.tolist(), ex_flags.tolist()))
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
        s = (fs, bs, same.tolist(), clamps.tolist())
        self._cache[key] = s
        return s

    # -- planning ---------------------------------------------------------------------------
    def plan_period(self, k0, fq, bq, span_start):
        """Plan one intra period from frame k0 (an intra plane).  Returns (coded frame indices,
        next frame index, next_is_forced)."""
        fs, bs, same, _ = self.sources(fq, bq)
        opt = self.opt
        rel = self.rel
        coded = [k0]
        last = k0
        j = k0 + 1
        forced = False
        fmask = self.face_mask
        bmask = self.body_mask
        fact = [i for i in FAP_LAYOUT.coding_order if fmask[k0][i]] if fs else []
        bact = [i for i in BAP_LAYOUT.coding_order if bmask[k0][i]] if bs else []
        skip_identical = opt.skip and opt.ranges == "tight"
        while j < self.F:
            if fs is not None and fmask[j] != fmask[k0]:
                break
            if bs is not None and bmask[j] != bmask[k0]:
                break
            if opt.intra_period and rel[j] - rel[span_start] >= opt.intra_period:
                break
            if skip_identical and same[j]:
                j += 1
                continue
            if _exceeds(fs, fact, j, last) or _exceeds(bs, bact, j, last):
                forced = True
                break
            coded.append(j)
            last = j
            j += 1
        return coded, j, forced

    # -- writing ----------------------------------------------------------------------------
    def write_period(self, out, coded, k_next, fq, bq, periodic, first):
        """Code one intra period: append a :class:`_Plane` per coded frame to ``out``."""
        fs, bs, same, clamp_list = self.sources(fq, bq)
        opt = self.opt
        rel = self.rel
        k0 = coded[0]
        self.stats["intra_planes"] += 1
        self.stats["planes"] += len(coded)
        self.stats["clamps"] += sum(clamp_list[k0:k_next])
        tables = {}
        if fs is not None:
            tables["fap"] = (self._wanted_t(fs, FAP_LAYOUT, self.face_mask[k0], coded),
                             self._needs)
        if bs is not None:
            tables["bap"] = (self._wanted_t(bs, BAP_LAYOUT, self.body_mask[k0], coded),
                             self._needs)
        serial = self.face_state.intra_serial = self.face_state.intra_serial + 1
        models = {}
        for n, k in enumerate(coded):
            is_intra = n == 0
            if n + 1 < len(coded):
                skip = rel[coded[n + 1]] - rel[k] - 1
            elif k_next < self.F:
                skip = rel[k_next] - rel[k] - 1
            else:
                skip = rel[self.F - 1] - rel[k]
            self.stats["skipped_frames"] += skip
            data = BitWriter()
            enc = SacEncoder(data)
            if fs is not None:
                self._write_part(data, enc, fs, FAP_LAYOUT, self.face_mask[k0], k,
                                 coded[n - 1] if n else None, tables.get("fap"), models, serial,
                                 self.face_state)
            if bs is not None:
                self._write_part(data, enc, bs, BAP_LAYOUT, self.body_mask[k0], k,
                                 coded[n - 1] if n else None, tables.get("bap"), models, serial,
                                 self.body_state)
            h = PlaneHeader(is_intra, self.paramset, skip=skip)
            if is_intra and (first or periodic or opt.ranges == "default"):
                h.frame_rate = self.rate_fields
            out.append(_Plane(h, data.bits, is_intra and opt.plane_start_codes))
            first = False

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
            extra = (ex_lev[k], ex_lev[kprev] if kprev is not None else None, ex_flags[k], mask)
        encode_part_data(w, enc, layout, act, src.q, src.rows[k],
                         src.rows[kprev] if kprev is not None else None, state.ranges, models,
                         extra, self.symbols, serial)


@dataclass
class _Plane:
    header: PlaneHeader
    data: object                 # bitarray: fba_object_plane_data
    start_code: bool             # precede by stuffing + fba_object_plane_start_code

    def bits(self) -> int:
        hw = BitWriter()
        write_plane_header(hw, self.header)
        return len(hw) + len(self.data)


_CODES_AFTER_A_PLANE = (END_CODE, FBA_OBJECT_PLANE_START_CODE, LEGACY_PLANE_START_CODE)


def _assemble(planes: list, stats: dict) -> bytes:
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
    marks = [p.start_code for p in planes]
    while True:
        w = BitWriter()
        w.write(FBA_OBJECT_START_CODE, 32)
        ends = []
        protected = 0
        for idx, p in enumerate(planes):
            if marks[idx]:
                v, nb = stuffing_bits(w.pos)
                w.write(v, nb)
                w.write(FBA_OBJECT_PLANE_START_CODE, 32)
            h = p.header
            h.skip_chunks = 0
            hw = BitWriter()
            write_plane_header(hw, h)
            if idx == len(planes) - 1 and h.skip == 0 and \
                    len(hw) + len(p.data) < 8 - w.pos % 8:
                h.skip_chunks = 1
                hw = BitWriter()
                write_plane_header(hw, h)
                protected = 1
            w.write_bits(hw.bits)
            w.write_bits(p.data)
            ends.append(w.pos)
        v, nb = stuffing_bits(w.pos)
        w.write(v, nb)
        w.write(END_CODE, 32)
        bits = w.bits
        bad = None
        for idx, e in enumerate(ends[:-1]):
            if marks[idx + 1]:
                continue
            b = e + 8 - e % 8
            if b + 32 <= len(bits) and not bits.count(1, b, b + 23) and bits[b + 23] and \
                    ba2int(bits[b:b + 32]) in _CODES_AFTER_A_PLANE:
                bad = idx + 1
                break
        if bad is None:
            stats["short_final_plane_protected"] = protected
            stats["start_codes_inserted"] = sum(marks) - sum(p.start_code for p in planes)
            return w.getvalue()
        marks[bad] = True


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


def _exceeds(src, act, j, last) -> bool:
    if src is None or not act:
        return False
    a = src.rows[j]
    b = src.rows[last]
    m = src.maxlev
    for i in act:
        d = a[i] - b[i]
        if d > m or d < -m:
            return True
    return False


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
    out = []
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
                            "planes": len(coded), "bits": sum(p.bits() for p in out[n0:]),
                            "forced": k != span_start})
            first = False
            k = k_next
            if not forced or k >= e.F:
                break
            e.stats["forced_intra"] += 1
    data = _assemble(out, e.stats)
    nout = e.rel[-1] + 1
    seconds = nout / (e.frame_rate if e.frame_rate > 0 else 30.0)
    report = {
        "frames": nout, "source_frames": e.F, "planes": e.stats["planes"],
        "intra_planes": e.stats["intra_planes"], "forced_intra": e.stats["forced_intra"],
        "skipped_frames": e.stats["skipped_frames"], "bits": 8 * len(data), "bytes": len(data),
        "frame_rate": e.frame_rate, "bits_per_frame": 8 * len(data) / nout,
        "kbps": 8 * len(data) / seconds / 1000.0, "clamps": e.stats["clamps"],
        "short_final_plane_protected": e.stats["short_final_plane_protected"],
        "start_codes_inserted": e.stats["start_codes_inserted"],
        "ranges": opt.ranges, "range_scope": scope, "periods": periods, "warnings": e.warnings,
        "quantisers": [(p["frame"], p["fap_quant"], p["bap_quant"]) for p in periods
                       if not p["forced"]],
    }
    if opt.kbps is not None:
        report["kbps_target"] = opt.kbps
        report["kbps_met"] = report["kbps"] <= opt.kbps
        report["kbps_trials"] = kbps_trials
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
            out = []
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
        nbits = sum(p.bits() for p in out)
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
