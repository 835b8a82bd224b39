"""FAP/BAP quantisers, step sizes and symbol ranges (fba-stream.md §4.4, §6, §7.3).

Everything here is integer arithmetic on plain ints; the syntax layer (:mod:`.syntax`) and the
codec (:mod:`.decoder`, :mod:`.encoder`) build on it.

* :func:`quant` / :func:`dequant` — §6.1 (round to nearest, ties toward zero for even steps;
  ``step == 0`` means no quantisation).
* ``FAP_QP`` — §6.2, the FAP step sizes at ``fap_quant`` 1 (index ``fap - 1``).
* ``BAP_PRED_SCALE`` and :func:`bap_steps` — §7.3; the "active" BQP table by default (notes item 5:
  the table labelled "standard" cannot carry real data), the "standard" one as option.
* :func:`range_from_t`, :func:`t_for_max`, :func:`t_for_min` — §4.4, the 5-bit range numbers ``t``
  (magnitude ``t * RANGE_DELTA`` before division by the scaler).
* ``FAP_DEFAULT_T`` — §6.3 default FAP ranges as ``t`` numbers (rounded up to a multiple of 60).
* :func:`ve_blend_range` — §6.4, the range ``B`` of viseme_blend and the expression intensities.
"""

from __future__ import annotations

from ..tables import NUM_BAPS, NUM_FAPS, baps, faps

__all__ = [
    "RANGE_DELTA", "T_MAX", "FAP_QP", "BAP_PRED_SCALE", "BAP_STEP_TABLES", "tdiv", "quant",
    "dequant", "bap_steps", "range_scaler", "range_from_t", "t_for_max", "t_for_min",
    "FAP_DEFAULT_T", "VE_SELECT_RANGE", "ve_blend_range", "VISEME_SELECT_MAX",
    "EXPRESSION_SELECT_MAX", "VE_VALUE_MAX",
]

RANGE_DELTA = 60          # §4.4: one unit of a transmitted range number t
T_MAX = 31                # 5-bit field

#: §6.2 step sizes of FAP 1..68 (index fap-1); FAP 1/2 entries unused (their fields use fap_quant).
FAP_QP: tuple[int, ...] = tuple(f.qp for f in faps())

#: §7.3 ``bap_pred_scale[bap_quant]`` for bap_quant 0..31.
BAP_PRED_SCALE: tuple[int, ...] = (0, 1, 2, 3, 5, 7, 9, 11, 14, 17, 20, 23, 27, 31, 35, 39,
                                   43, 47, 52, 57, 62, 67, 72, 77, 82, 88, 94, 100, 106, 113,
                                   120, 127)

#: §7.3 / §10 BQP tables (index bap-1): "active" (the one the reference codec compiles and
#: uses; default here, notes item 5) and "standard" (the disabled table so labelled).
BAP_STEP_TABLES: dict[str, tuple[int, ...]] = {
    "active": tuple(b.bqp_active for b in baps()),
    "standard": tuple(b.bqp_standard_label for b in baps()),
}

#: §6.4: selects are coded unquantised; their inter range is [-max, max].
VISEME_SELECT_MAX = 14
EXPRESSION_SELECT_MAX = 6
VE_VALUE_MAX = 63         # viseme_blend and expression intensities: 0..63
#: per sub-parameter k (0..6 = vsel1, vsel2, vblend, esel1, eint1, esel2, eint2): None = uses B
VE_SELECT_RANGE = (14, 14, None, 6, None, 6, None)

assert len(FAP_QP) == NUM_FAPS and all(len(t) == NUM_BAPS for t in BAP_STEP_TABLES.values())


def tdiv(a: int, b: int) -> int:
    """C integer division (truncates toward zero)."""
    q = abs(a) // abs(b)
    return q if (a >= 0) == (b > 0) else -q


def quant(x: int, step: int) -> int:
    """§6.1 quantiser: nearest level, |x| <= step//2 gives 0; step 0 = identity."""
    if step == 0:
        return x
    h = step >> 1
    a = -x if x < 0 else x
    level = 0 if a <= h else (a + h) // step
    return -level if x < 0 else level


def dequant(q: int, step: int) -> int:
    """§6.1 reconstruction ``q * step`` (identity for step 0)."""
    return q if step == 0 else q * step


def bap_steps(bap_quant: int, table: str = "active") -> list[int]:
    """Step of every BAP (index bap-1) at quantiser index ``bap_quant`` (0..31)."""
    try:
        bqp = BAP_STEP_TABLES[table]
    except KeyError:
        raise ValueError(f"bap_step_table must be 'active' or 'standard', not {table!r}") from None
    s = BAP_PRED_SCALE[bap_quant]
    return [b * s for b in bqp]


def fap_steps(fap_quant: int) -> list[int]:
    """Step of every FAP (index fap-1) at ``fap_quant`` (0..31): ``QP * fap_quant``."""
    return [q * fap_quant for q in FAP_QP]


def range_scaler(quant_scale: int) -> int:
    """§4.4: ranges are divided by the quantiser scale, or by 1 when it is 0."""
    return quant_scale if quant_scale != 0 else 1


def range_from_t(t: int, scaler: int) -> int:
    """Magnitude (in levels) of the range a transmitted ``t`` gives: ``(t * 60) // scaler``."""
    return (t * RANGE_DELTA) // scaler


def t_for_max(level_max: int, scaler: int) -> int:
    """Smallest t (0..31, clamped) with ``range_from_t(t, scaler) >= level_max``."""
    if level_max <= 0:
        return 0
    t = (level_max * scaler + RANGE_DELTA - 1) // RANGE_DELTA
    return t if t <= T_MAX else T_MAX


def t_for_min(level_min: int, scaler: int) -> int:
    """Smallest t (0..31, clamped) with ``-range_from_t(t, scaler) <= level_min``."""
    return t_for_max(-level_min, scaler)


def max_level(scaler: int) -> int:
    """Largest level magnitude any range can hold at this scaler (t = 31)."""
    return range_from_t(T_MAX, scaler)


def _default_t(magnitude: int | None) -> int:
    if magnitude is None:
        return 0
    return (magnitude + RANGE_DELTA - 1) // RANGE_DELTA


#: §6.3 / §9.2 default FAP ranges as t numbers (index fap-1; 0 for FAP 1/2):
#: (intra t, inter t).  Rounding to a multiple of 60 changes only raise_nose (680 -> 720).
FAP_DEFAULT_T: tuple[tuple[int, int], ...] = tuple(
    (_default_t(f.default_intra_range), _default_t(f.default_inter_range)) for f in faps())


def ve_blend_range(fap_quant: int, previous: int = VE_VALUE_MAX) -> int:
    """§6.4 ``B = (63 + fap_quant//2) // fap_quant``; fap_quant 0 keeps the previous B."""
    if fap_quant == 0:
        return previous
    return (VE_VALUE_MAX + fap_quant // 2) // fap_quant
