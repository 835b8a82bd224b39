"""Coding of one face (FAP) or body (BAP) part of a plane, given the part's state (fba-stream.md
§4-§8).

The FBA stream (:mod:`.decoder`, :mod:`.encoder`) frames planes around these coders; BIFS-Anim
carries exactly the same face/body data per node, each node with its own state.  Nothing here
knows about planes, start codes or skip counts.

Decoding
    :class:`PartState` is the decoder state of one part (§8): mask, quantiser, steps, the four
    range tables (levels), the reconstruction ``prev`` (levels times step, the prediction of the
    next P plane), the adaptive models of the current intra period and, for the face, the FAP 1/2
    (viseme / expression) sub-parameters.  :func:`read_part_intra_header` reads an intra plane's
    quant, masks, gender, coding_type and range tables into it; :func:`decode_face_part` /
    :func:`decode_body_part` read the arithmetic-coded data and return the part's output row.
    ``group_bits[g]`` receives the data bits per group (see :func:`charge_groups`).

Encoding
    :func:`write_part_intra_header` writes quant, masks, gender, coding_type, range flags and
    tables; :func:`encode_part_data` codes the data of one part from the levels of the frame and
    of the previous coded frame (the decoder's reconstruction), with the ranges the decoder holds
    and a dict of adaptive models that lives for one intra period.
"""

from __future__ import annotations

from ..entropy.sac import Model, intra_model
from ..errors import EndOfStreamError, UnsupportedError
from ..tables import NUM_BAPS, NUM_FAPS
from . import quant as Qm
from .syntax import (FAP_LAYOUT, read_group_masks, read_minmax_table, write_group_masks,
                     write_minmax_table)

__all__ = ["PartState", "read_part_intra_header", "decode_face_part", "decode_body_part",
           "decode_low_segment", "end_segment", "group_runs", "charge_groups",
           "write_part_intra_header", "encode_part_data", "ve_ranges", "FAP_GROUPS", "BAP_GROUPS"]

#: Size of a ``group_bits`` list: index 0 (bits outside any group) + the part's groups.
FAP_GROUPS = 11
BAP_GROUPS = 25


def ve_ranges(B: int) -> tuple[int, ...]:
    """§6.4 range of the 7 FAP 1/2 sub-parameters (viseme_select1/2, viseme_blend,
    expression_select1, expression_intensity1, expression_select2, expression_intensity2):
    selects are unquantised, blend and intensities use ``B``."""
    return (Qm.VISEME_SELECT_MAX, Qm.VISEME_SELECT_MAX, B, Qm.EXPRESSION_SELECT_MAX, B,
            Qm.EXPRESSION_SELECT_MAX, B)


class PartState:
    """Decoder state of one part (§8)."""

    __slots__ = ("layout", "seen", "mask", "active", "quant", "steps", "imin", "imax", "pmin",
                 "pmax", "inter_plan", "runs", "prev", "coding_type", "defaults_applied", "group_of",
                 "ve_B", "ve_models", "ve_prev", "ve_flags", "vis_on", "exp_on", "visage_defaults")

    def __init__(self, layout):
        n = layout.nparams
        self.layout = layout
        self.seen = False                  # an intra plane with this part was decoded
        self.mask = [False] * n
        self.active = []                   # masked parameters in coding order
        self.quant = 0
        self.steps = [0] * n
        self.imin = [0] * n                # ranges in levels (signed: imin, pmin <= 0)
        self.imax = [0] * n
        self.pmin = [0] * n
        self.pmax = [0] * n
        self.inter_plan = None             # the adaptive models of the current intra period
        self.runs = []                     # intra plan: [(group, [(i, model, lo, step)])]
        self.prev = [0] * n                # reconstruction (level * step)
        self.coding_type = 0
        self.defaults_applied = False
        self.group_of = layout.group_of
        self.ve_B = Qm.VE_VALUE_MAX
        self.ve_models = None
        self.ve_prev = [0] * 7
        self.ve_flags = [0, 0, 0]          # viseme_def, init_face, expression_def
        self.vis_on = False
        self.exp_on = False
        self.visage_defaults = False


def read_part_intra_header(r, part: PartState, is_face: bool, strict: bool,
                           bap_table: str = "active") -> int:
    """quant, masks, gender, coding_type, range flags and tables of an intra plane part; returns
    the number of bits read."""
    layout = part.layout
    pos = r.pos
    q = r.read(5, "fap_quant" if is_face else "bap_quant")
    mask, _types = read_group_masks(r, layout, strict=strict)
    r.read_bit("suggested_gender")
    ct_pos = r.pos
    ct = r.read_bit("coding_type")
    if ct == 1:
        raise UnsupportedError("DCT coding (coding_type 1) is not supported", ct_pos,
                               what=r.what)
    flags = r.read(4, "is_i_new_max/min, is_p_new_max/min")
    part.quant = q
    part.coding_type = ct
    part.mask = mask
    if is_face:
        scaler = Qm.range_scaler(q)
        part.steps = Qm.fap_steps(q)
        if not part.defaults_applied or (part.visage_defaults and part.imax[3] == 0
                                         and part.imin[3] == 0):
            for i in range(2, NUM_FAPS):
                ti, tp = Qm.FAP_DEFAULT_T[i]
                part.imax[i] = Qm.range_from_t(ti, scaler)
                part.imin[i] = -part.imax[i]
                part.pmax[i] = Qm.range_from_t(tp, scaler)
                part.pmin[i] = -part.pmax[i]
            part.defaults_applied = True
        part.ve_B = Qm.ve_blend_range(q, part.ve_B)
    else:
        scaler = Qm.range_scaler(Qm.BAP_PRED_SCALE[q])
        part.steps = Qm.bap_steps(q, bap_table)
    tables = (part.imax, part.imin, part.pmax, part.pmin)
    names = ("i_new_max", "i_new_min", "p_new_max", "p_new_min")
    for k in range(4):
        if flags & (8 >> k):
            t = [None] * layout.nparams
            read_minmax_table(r, layout, mask, t, strict=strict, what=f"{layout.name} {names[k]}")
            dst = tables[k]
            sign = -1 if k % 2 else 1
            for i in layout.coding_order:
                if t[i] is not None:
                    dst[i] = sign * Qm.range_from_t(t[i], scaler)
    part.active = [i for i in layout.coding_order if mask[i]]
    steps = part.steps
    part.runs = [(g, [(i, intra_model(part.imax[i] - part.imin[i] + 1), part.imin[i], steps[i])
                      for i in plist]) for g, plist in group_runs(part.active, part.group_of)]
    part.inter_plan = None
    part.seen = True
    if is_face:
        part.vis_on = mask[0]
        part.exp_on = mask[1]
        part.ve_models = None
    return r.pos - pos


def end_segment(r, sac) -> None:
    """Close a segment (robust 14-bit rewind).  A conforming stream has at least the stuffing
    and the 32-bit end code after every segment, so a look-ahead that ran past the end of the data
    means the stream was cut: the substituted zeros could have changed the last symbols."""
    sac.end_segment()
    if sac.skip:
        raise EndOfStreamError("truncated: arithmetic-coded segment too close to the end of the "
                               "data (look-ahead past the end)", r.end, what=r.what)


def group_runs(active, group_of):
    """The active parameters (coding order) cut into runs of one group: [(group, [i, ...]), ...]."""
    runs = []
    for i in active:
        g = group_of[i]
        if runs and runs[-1][0] == g:
            runs[-1][1].append(i)
        else:
            runs.append((g, [i]))
    return runs


def charge_groups(pbits: dict, group_bits: list, part: str) -> None:
    """Add a plane's data bits by group (``group_bits[g]``, g >= 1) to ``pbits`` as
    ``<part>_group_<g>``; ``group_bits[0]`` (bits outside any group) goes to ``<part>_header``."""
    for g in range(1, len(group_bits)):
        if group_bits[g]:
            pbits[f"{part}_group_{g}"] = group_bits[g]
    if group_bits[0]:
        pbits[f"{part}_header"] = pbits.get(f"{part}_header", 0) + group_bits[0]


def decode_face_part(r, sac, part: PartState, is_intra: bool, group_bits: list):
    """The arithmetic-coded face data of a plane (after the intra header, if any): the FAP 1
    (viseme) segment and its viseme_def bit, the FAP 2 (expression) segment and its init_face /
    expression_def bits, then the low-level segment.  Returns the output row
    ``(mask, values[68], viseme[4], expression[6])``."""
    prev = part.prev
    ve = part.ve_prev
    fq = part.quant
    R = ve_ranges(part.ve_B)
    if is_intra:
        ve_models = None
    else:
        if part.ve_models is None:
            part.ve_models = [Model(2 * R[k] + 1, True) for k in range(7)]
        ve_models = part.ve_models
    if part.vis_on:
        p0 = r.pos
        sac.start()
        for k in (0, 1, 2):
            if is_intra:
                s = sac.decode(intra_model(R[k] + 1))
                ve[k] = s if k != 2 else Qm.dequant(s, fq)
            else:
                s = sac.decode(ve_models[k]) - R[k]
                ve[k] = ve[k] + (s if k != 2 else Qm.dequant(s, fq))
        end_segment(r, sac)
        part.ve_flags[0] = r.read_bit("viseme_def")
        group_bits[1] += r.pos - p0
    if part.exp_on:
        p0 = r.pos
        sac.start()
        for k in (3, 4, 5, 6):
            quantised = k in (4, 6)
            if is_intra:
                s = sac.decode(intra_model(R[k] + 1))
                ve[k] = Qm.dequant(s, fq) if quantised else s
            else:
                s = sac.decode(ve_models[k]) - R[k]
                ve[k] = ve[k] + (Qm.dequant(s, fq) if quantised else s)
        end_segment(r, sac)
        part.ve_flags[1] = r.read_bit("init_face")
        part.ve_flags[2] = r.read_bit("expression_def")
        group_bits[1] += r.pos - p0
    decode_low_segment(r, sac, part, is_intra, group_bits)
    mask = part.mask
    values = [prev[i] if mask[i] else 0 for i in range(NUM_FAPS)]
    values[0] = values[1] = 0
    vis = [ve[0], ve[1], ve[2], part.ve_flags[0]] if part.vis_on else [0, 0, 0, 0]
    exp = ([ve[3], ve[4], ve[5], ve[6], part.ve_flags[1], part.ve_flags[2]] if part.exp_on
           else [0] * 6)
    return (mask, values, vis, exp)


def decode_body_part(r, sac, part: PartState, is_intra: bool, group_bits: list):
    """The arithmetic-coded body data of a plane: returns the output row ``(mask, values[296])``."""
    decode_low_segment(r, sac, part, is_intra, group_bits)
    mask = part.mask
    prev = part.prev
    return (mask, [prev[i] if mask[i] else 0 for i in range(NUM_BAPS)])


def decode_low_segment(r, sac, part: PartState, is_intra: bool, group_bits: list) -> None:
    """One arithmetic segment with the values of the active parameters, in coding order (intra:
    ``level = symbol + imin`` in a uniform model; P: ``level = prev + symbol + pmin`` in the
    period's adaptive model); ``prev`` becomes the reconstruction ``level * step``.

    Bits are attributed per group (groups are contiguous in coding order) from the decoder's
    fetch count; the flush bits (and any stuffing bits) go to the group of the last symbol, an
    empty segment's 2 bits to the part header (index 0)."""
    runs = part.runs
    prev = part.prev
    p0 = r.pos
    sac.start()
    f_last = sac.fetched
    g = 0
    decode = sac.decode
    if is_intra:
        # (i, model, lowest level, step) per parameter
        for g, plist in runs:
            for i, m, lo, st in plist:
                v = decode(m) + lo
                prev[i] = v * st if st else v
            f = sac.fetched
            group_bits[g] += f - f_last
            f_last = f
    else:
        plan = part.inter_plan
        if plan is None:
            pmin = part.pmin
            pmax = part.pmax
            steps = part.steps
            plan = part.inter_plan = [
                (g, [(i, Model(pmax[i] - pmin[i] + 1, True), pmin[i], steps[i]) for i, _m, _lo, _s
                     in plist]) for g, plist in runs]
        for g, plist in plan:
            for i, m, lo, st in plist:
                v = decode(m) + lo
                prev[i] += v * st if st else v
            f = sac.fetched
            group_bits[g] += f - f_last
            f_last = f
    end_segment(r, sac)
    used = (f_last - 16) if runs else 0
    group_bits[g] += (r.pos - p0) - used


# -- encoding --------------------------------------------------------------------------------

def write_part_intra_header(w, layout, q: int, mask, flags, t_tables) -> None:
    """quant, group masks, suggested_gender 0, coding_type 0 (predictive), the four
    is_*_new_* flags and the tables whose flag is set (``t_tables[k][i]``: 5-bit t numbers)."""
    w.write(q, 5)
    write_group_masks(w, layout, mask)
    w.write(0, 1)       # suggested_gender
    w.write(0, 1)       # coding_type 0 = predictive
    w.write(sum(8 >> k for k in range(4) if flags[k]), 4)
    for k in range(4):
        if flags[k]:
            write_minmax_table(w, layout, mask, t_tables[k])


def encode_part_data(w, enc, layout, act, q: int, row, prev_row, ranges, models: dict,
                     extra=None, record=None, serial: int = 0) -> None:
    """Code the data of one part of a plane.

    ``act``: the masked parameters in coding order; ``row`` / ``prev_row``: levels of this frame
    and of the previous coded frame (``prev_row`` None: an intra plane); ``ranges``: the decoder's
    ``[imax, imin, pmax, pmin]`` (levels); ``models``: the adaptive models of the intra period,
    created here on first use (keys ``(name, i)`` and ``("ve", k)``).  Face: ``extra`` =
    ``(ve_levels, ve_prev_levels, flags, mask)`` for the FAP 1/2 segments (levels of the 7
    sub-parameters, the viseme_def / init_face / expression_def bits).  ``record`` (a list)
    receives ``((model key..., serial), alphabet size, symbol, is_intra)`` per symbol."""
    encode = enc.encode
    intra = prev_row is None
    if layout is FAP_LAYOUT:
        e, e_prev, ex_flags, mask = extra
        R = ve_ranges(Qm.ve_blend_range(q))
        for sub, on, nflags, fbase in (((0, 1, 2), mask[0], 1, 0),
                                       ((3, 4, 5, 6), mask[1], 2, 1)):
            if not on:
                continue
            enc.start()
            for kk in sub:
                if intra:
                    m = intra_model(R[kk] + 1)
                    s = e[kk]
                else:
                    key = ("ve", kk)
                    m = models.get(key)
                    if m is None:
                        m = models[key] = Model(2 * R[kk] + 1, True)
                    s = e[kk] - e_prev[kk] + R[kk]
                if record is not None:
                    record.append((("fap_ve", kk, serial), m.n, s, intra))
                encode(s, m)
            enc.flush()
            for f in range(nflags):
                w.write(ex_flags[fbase + f], 1)
    enc.start()
    name = layout.name
    if intra:
        imin = ranges[1]
        imax = ranges[0]
        for i in act:
            lo = imin[i]
            m = intra_model(imax[i] - lo + 1)
            s = row[i] - lo
            if record is not None:
                record.append(((name, i, serial), m.n, s, True))
            encode(s, m)
    else:
        pmin = ranges[3]
        pmax = ranges[2]
        for i in act:
            m = models.get((name, i))
            if m is None:
                m = models[(name, i)] = Model(pmax[i] - pmin[i] + 1, True)
            s = row[i] - prev_row[i] - pmin[i]
            if record is not None:
                record.append(((name, i, serial), m.n, s, False))
            encode(s, m)
    enc.flush()


def hold_missing(rows, empty):
    """Per-frame part rows (None where a frame does not carry this part: fba_paramset_mask
    changed) with the part's last frame held, ``empty`` before the first; the FBA stream and
    BIFS-Anim decoders both output planes this way."""
    out = []
    last = empty
    for x in rows:
        if x is not None:
            last = x
        out.append(last)
    return out
