"""Fixed-length syntax of the FBA elementary stream (fba-stream.md §1-§4, §7).

Start codes, the plane header with its temporal fields (§3.2), the FAP/BAP group masks and mask
types (§4.3, §7.1), the new_minmax range tables (§4.4, §7.1), and the group layouts that the
decoder and encoder share.  Arithmetic-coded data is handled in :mod:`.decoder`/:mod:`.encoder`.

Indices here are 0-based parameter indices (``fap - 1``, ``bap - 1``).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

from ..errors import FormatWarning
from ..tables import NUM_BAPS, NUM_FAPS

__all__ = [
    "FBA_OBJECT_START_CODE", "FBA_OBJECT_PLANE_START_CODE", "END_CODE", "LEGACY_OBJECT_START_CODE",
    "LEGACY_PLANE_START_CODE", "PartLayout", "FAP_LAYOUT", "BAP_LAYOUT", "BAP_CODING_ORDER",
    "FAP_MASK_INDEX", "PlaneHeader", "read_plane_header", "write_plane_header", "read_group_masks",
    "write_group_masks", "read_minmax_table", "write_minmax_table", "encode_frame_rate",
    "decode_frame_rate", "stuffing_bits",
]

FBA_OBJECT_START_CODE = 0x000001BA
FBA_OBJECT_PLANE_START_CODE = 0x000001BB
END_CODE = 0x000001B1                     # visual_object_sequence_end_code, written by visage
LEGACY_OBJECT_START_CODE = 0x00000101     # early drafts; accepted on input (notes item 12)
LEGACY_PLANE_START_CODE = 0x00000103

#: §4.3 group start table (0-based FAP index of the first FAP of groups 1..10, then 68).
FAP_MASK_INDEX = (0, 2, 18, 30, 38, 42, 47, 50, 60, 64, 68)

#: §7.2 BAP groups 1..24, BAP numbers in **coding order** (mask bits, range tables, data).
BAP_CODING_ORDER: tuple[tuple[int, ...], ...] = (
    (1, 2, 3),
    (4, 6, 10, 14),
    (5, 7, 11, 15),
    (8, 12, 16, 18, 20, 22),
    (9, 13, 17, 19, 21, 23),
    (32, 34, 36, 38, 42),
    (33, 35, 37, 39, 43),
    (24, 26, 28, 30, 40, 44, 46),
    (25, 27, 29, 31, 41, 45, 47),
    (48, 49, 50, 60, 61, 62, 87, 88, 89, 114, 115, 116),
    (54, 55, 56, 72, 73, 74, 99, 100, 101, 108, 109, 110, 120, 121, 122),
    (57, 58, 59, 66, 67, 68, 81, 82, 83, 93, 94, 95, 105, 106, 107, 117, 118, 119),
    (63, 64, 65, 69, 70, 71, 75, 76, 77, 90, 91, 92, 102, 103, 104, 111, 112, 113),
    (51, 52, 53, 78, 79, 80, 84, 85, 86, 96, 97, 98),
    (125, 131, 133, 137, 143, 145, 149, 155, 157, 161, 167, 169, 171, 173, 177, 179),
    (126, 132, 134, 138, 144, 146, 150, 156, 158, 162, 168, 170, 172, 174, 178, 180),
    (123, 127, 129, 135, 139, 141, 147, 151, 153, 159, 163, 165, 175),
    (124, 128, 130, 136, 140, 142, 148, 152, 154, 160, 164, 166, 176),
    (181, 182, 183, 184, 185, 186),
    tuple(range(187, 209)), tuple(range(209, 231)), tuple(range(231, 253)),
    tuple(range(253, 275)), tuple(range(275, 297)),
)
assert sorted(b for g in BAP_CODING_ORDER for b in g) == list(range(1, NUM_BAPS + 1))


@dataclass(frozen=True)
class PartLayout:
    """How one part (face or body) lays out its masks, range tables and data."""

    name: str                                   # "fap" / "bap"
    nparams: int
    groups: tuple[tuple[int, ...], ...]         # 0-based indices per group, mask/coding order
    table_groups: tuple[tuple[int, ...], ...]   # groups walked by a new_minmax table
    coding_order: tuple[int, ...]               # order of the values in the data segment
    mask_type_2_allowed: bool
    group_of: tuple[int, ...]                   # 1-based group of each parameter index


def _layout(name, nparams, groups, table_groups, coding_order, mt2) -> PartLayout:
    group_of = [0] * nparams
    for g, members in enumerate(groups, 1):
        for i in members:
            group_of[i] = g
    return PartLayout(name, nparams, groups, table_groups, coding_order, mt2, tuple(group_of))


_fap_groups = tuple(tuple(range(FAP_MASK_INDEX[g], FAP_MASK_INDEX[g + 1])) for g in range(10))
#: Face: 10 groups; tables and the low-level segment walk FAPs 3..68 in ascending order.
FAP_LAYOUT = _layout("fap", NUM_FAPS, _fap_groups, _fap_groups[1:], tuple(range(2, NUM_FAPS)), True)
_bap_groups = tuple(tuple(b - 1 for b in g) for g in BAP_CODING_ORDER)
#: Body: 24 groups in coding order; mask type 2 is invalid.
BAP_LAYOUT = _layout("bap", NUM_BAPS, _bap_groups, _bap_groups,
                     tuple(i for g in _bap_groups for i in g), False)


def _marker(r, strict: bool, what: str) -> None:
    pos = r.pos
    if r.read_bit(what) != 1:
        if strict:
            raise r.error(f"{what} must be 1", pos=pos, expected=1, found=0)
        warnings.warn(f"{r.what}: bit {pos}: {what} is 0 (should be 1); ignored", FormatWarning,
                      stacklevel=3)


# -- plane header (§3.2) ---------------------------------------------------------------------

@dataclass
class PlaneHeader:
    is_intra: bool
    paramset: int                                  # fba_paramset_mask 1 face, 2 body, 3 both
    frame_rate: tuple[int, int, int] | None = None  # (frame_rate, seconds, frequency_offset)
    time_code: tuple[int, int, int] | None = None   # (hours, minutes, seconds)
    skip: int = 0                                  # number_of_frames_to_skip
    skip_chunks: int = 0                           # 4-bit chunks sent (0 = skip_frames bit 0)


def read_plane_header(r, *, strict: bool = False) -> PlaneHeader:
    pos = r.pos
    if pos + 4 <= r.end:          # fast path: is_intra and fba_paramset_mask
        bits = r.bits
        is_intra = bool(bits[pos])
        paramset = (bits[pos + 1] << 1) | bits[pos + 2]
        r.pos = pos + 3
    else:
        is_intra = bool(r.read_bit("is_intra"))
        paramset = r.read(2, "fba_paramset_mask")
    if paramset == 0:
        raise r.error("fba_paramset_mask is 0 (neither FAP nor BAP data)", pos=pos + 1,
                      expected="1, 2 or 3", found=0)
    h = PlaneHeader(is_intra, paramset)
    if is_intra:
        h.frame_rate, h.time_code = read_intra_timing(r, strict=strict)
    h.skip, h.skip_chunks = read_skip_frames(r)
    return h


def read_intra_timing(r, *, strict: bool = False):
    """``(frame_rate, time_code)`` of an intra header (each None when its flag is 0):
    ``frame_rate`` = (rate, seconds, frequency_offset), ``time_code`` = (h, m, s).  The FBA
    plane header and the BIFS-Anim frame header share this syntax."""
    frame_rate = time_code = None
    if r.read_bit("is_frame_rate"):
        frame_rate = (r.read(8, "frame_rate"), r.read(4, "seconds"),
                      r.read_bit("frequency_offset"))
    if r.read_bit("is_time_code"):
        hours = r.read(5, "time_code_hours")
        minutes = r.read(6, "time_code_minutes")
        _marker(r, strict, "time code marker_bit")
        time_code = (hours, minutes, r.read(6, "time_code_seconds"))
    return frame_rate, time_code


def write_intra_timing(w, frame_rate, time_code) -> None:
    """The inverse of :func:`read_intra_timing`."""
    if frame_rate is not None:
        rate, sec, off = frame_rate
        w.write(1, 1)
        w.write(rate, 8)
        w.write(sec, 4)
        w.write(off, 1)
    else:
        w.write(0, 1)
    if time_code is not None:
        hh, mm, ss = time_code
        w.write(1, 1)
        w.write(hh, 5)
        w.write(mm, 6)
        w.write(1, 1)
        w.write(ss, 6)
    else:
        w.write(0, 1)


def read_skip_frames(r) -> tuple[int, int]:
    """``(frames skipped, 4-bit chunks read)`` after the skip_frames flag (0, 0 without it)."""
    if not r.read_bit("skip_frames"):
        return 0, 0
    total = chunks = 0
    while True:          # each chunk consumes 4 bits, so this ends at the end of the data
        c = r.read(4, "number_of_frames_to_skip")
        total += c
        chunks += 1
        if c != 15:
            return total, chunks


def skip_chunks(n: int) -> list[int]:
    """§3.2 4-bit chunks of a skip count: 15, 15, ..., r with r < 15."""
    out = []
    while True:
        c = min(n, 15)
        out.append(c)
        n -= c
        if c != 15:
            return out


def write_plane_header(w, h: PlaneHeader) -> None:
    w.write(1 if h.is_intra else 0, 1)
    w.write(h.paramset, 2)
    if h.is_intra:
        write_intra_timing(w, h.frame_rate, h.time_code)
    if h.skip or h.skip_chunks:
        w.write(1, 1)
        for c in skip_chunks(h.skip):
            w.write(c, 4)
    else:
        w.write(0, 1)


def decode_frame_rate(rate: int, seconds: int, offset: int) -> float:
    """§3.2: ``(frame_rate + seconds/16)``, times 1000/1001 when frequency_offset (as a float,
    not visage's integer 1000/1001)."""
    fr = rate + seconds / 16.0
    return fr * 1000.0 / 1001.0 if offset else fr


def encode_frame_rate(fps: float) -> tuple[int, int, int]:
    """Nearest representable (frame_rate, seconds, frequency_offset) for ``fps``."""
    from ..errors import EncodeError
    if not (fps > 0) or fps >= 256:
        raise EncodeError(f"frame rate {fps} cannot be sent (0 < rate < 256)")
    best = None
    for off in (0, 1):
        base = fps * 1001.0 / 1000.0 if off else fps
        sixteenths = round(base * 16)
        if not 1 <= sixteenths <= 255 * 16 + 15:
            continue
        cand = (sixteenths // 16, sixteenths % 16, off)
        err = abs(decode_frame_rate(*cand) - fps)
        if best is None or err < best[0] - 1e-12:
            best = (err, cand)
    if best is None:
        raise EncodeError(f"frame rate {fps} cannot be sent")
    return best[1]


# -- masks (§4.3, §7.1) ----------------------------------------------------------------------

def read_group_masks(r, layout: PartLayout, *, strict: bool = False):
    """Read ``marker, mask_type, [mask bits]`` per group: returns (mask list, mask types)."""
    mask = [False] * layout.nparams
    types = []
    for g, members in enumerate(layout.groups, 1):
        _marker(r, strict, f"{layout.name}_group_{g} marker_bit")
        pos = r.pos
        t = r.read(2, f"{layout.name}_mask_type")
        if t == 2 and not layout.mask_type_2_allowed:
            raise r.error(f"bap_mask_type of group {g} is 2 (invalid)", pos=pos,
                          expected="0, 1 or 3", found=2)
        types.append(t)
        if t == 3:
            for i in members:
                mask[i] = True
        elif t:
            n = len(members)
            r.need(n, f"{layout.name}_group_mask")
            bits = r.bits
            p = r.pos
            for k, i in enumerate(members):
                mask[i] = bool(bits[p + k])
            r.pos = p + n
    return mask, types


def choose_mask_types(layout: PartLayout, mask) -> list[int]:
    """Encoder choice per group: 3 when the whole group is active, 0 when idle, 1 otherwise
    (type 2 would cost the same bits as 1 and asks the decoder to interpolate; 1 is the plain
    choice)."""
    types = []
    for members in layout.groups:
        n_on = sum(1 for i in members if mask[i])
        types.append(3 if n_on == len(members) else 0 if n_on == 0 else 1)
    return types


def write_group_masks(w, layout: PartLayout, mask, types=None) -> list[int]:
    if types is None:
        types = choose_mask_types(layout, mask)
    for members, t in zip(layout.groups, types):
        w.write(1, 1)
        w.write(t, 2)
        if t in (1, 2):
            for i in members:
                w.write(1 if mask[i] else 0, 1)
    return types


# -- new_minmax tables (§4.4, §7.1) ----------------------------------------------------------

def read_minmax_table(r, layout: PartLayout, mask, out, *, strict: bool = False,
                      what: str = "") -> None:
    """Read one table into ``out[i]`` (5-bit t) for every masked parameter."""
    for members in layout.table_groups:
        for j, i in enumerate(members):
            if j % 4 == 0:
                _marker(r, strict, f"{what or layout.name + ' range table'} marker_bit")
            if mask[i]:
                out[i] = r.read(5, what or "range t")


def write_minmax_table(w, layout: PartLayout, mask, t) -> None:
    for members in layout.table_groups:
        for j, i in enumerate(members):
            if j % 4 == 0:
                w.write(1, 1)
            if mask[i]:
                w.write(t[i], 5)


def minmax_table_bits(layout: PartLayout, mask) -> int:
    markers = sum((len(m) + 3) // 4 for m in layout.table_groups)
    return markers + 5 * sum(1 for m in layout.table_groups for i in m if mask[i])


# -- stuffing (§2.2) -------------------------------------------------------------------------

def stuffing_bits(pos: int) -> tuple[int, int]:
    """next_start_code() stuffing at bit ``pos``: (value, nbits) — ``0`` then ones to the byte
    boundary, or a whole ``0111 1111`` when aligned."""
    k = 8 - pos % 8
    return (1 << (k - 1)) - 1, k


def is_stuffing_at(r, pos: int) -> int:
    """Length of a legal stuffing pattern at ``pos`` followed by at least 32 bits, else 0."""
    val, k = stuffing_bits(pos)
    if pos + k + 32 > r.end:
        return 0
    from bitarray.util import ba2int
    if ba2int(r.bits[pos:pos + k]) != val:
        return 0
    return k




