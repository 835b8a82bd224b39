"""FAP and BAP tables (fba-stream.md §9.2 and §10) as data: the one place every layer uses.

The numbers come from ``data/fap-bap-tables.json`` (facts of the standard as tabulated in the
spec).  Indices in this package are the standard's numbers: FAP 1..68, BAP 1..296.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

NUM_FAPS = 68
NUM_BAPS = 296
NUM_FAP_GROUPS = 10
NUM_BAP_GROUPS = 24


@dataclass(frozen=True)
class FapInfo:
    fap: int                    # 1..68
    name: str                   # e.g. "open_jaw"
    unit: str                   # FAPU: MNS, MW, ENS, ES, IRISD, AU, "-" for FAP 1/2
    direction: str              # U (unidirectional) / B (bidirectional) / "-"
    positive_motion: str
    group: int                  # 1..10
    qp: int                     # step size at fap_quant 1 (§6.2)
    default_intra_range: int | None   # magnitude of the default intra symbol range (§6.3)
    default_inter_range: int | None   # magnitude of the default inter symbol range (§6.3)


@dataclass(frozen=True)
class BapInfo:
    bap: int                    # 1..296
    name: str                   # e.g. "sacroiliac_tilt"
    group: int                  # 1..24
    bqp_active: int             # step table the reference codec uses (default here, notes §5)
    bqp_standard_label: int     # the table labelled "standard" (option)


@lru_cache(maxsize=1)
def _raw() -> dict:
    with resources.files("fbacodec").joinpath("data/fap-bap-tables.json").open("rb") as f:
        return json.load(f)


@lru_cache(maxsize=1)
def faps() -> tuple[FapInfo, ...]:
    """FAP 1..68 in order (``faps()[k - 1].fap == k``)."""
    out = tuple(FapInfo(**d) for d in _raw()["faps"])
    assert len(out) == NUM_FAPS and all(f.fap == i + 1 for i, f in enumerate(out))
    return out


@lru_cache(maxsize=1)
def baps() -> tuple[BapInfo, ...]:
    """BAP 1..296 in order (``baps()[k - 1].bap == k``)."""
    out = tuple(BapInfo(**d) for d in _raw()["baps"])
    assert len(out) == NUM_BAPS and all(b.bap == i + 1 for i, b in enumerate(out))
    return out


@lru_cache(maxsize=1)
def fap_by_name() -> dict[str, FapInfo]:
    return {f.name: f for f in faps()}


@lru_cache(maxsize=1)
def bap_by_name() -> dict[str, BapInfo]:
    return {b.name: b for b in baps()}


@lru_cache(maxsize=1)
def fap_groups() -> tuple[tuple[int, ...], ...]:
    """For group g (1..10) at index g-1: the FAP numbers of that group, in increasing order."""
    return tuple(tuple(f.fap for f in faps() if f.group == g) for g in range(1, NUM_FAP_GROUPS + 1))


@lru_cache(maxsize=1)
def bap_groups() -> tuple[tuple[int, ...], ...]:
    """For group g (1..24) at index g-1: the BAP numbers of that group, in increasing order."""
    return tuple(tuple(b.bap for b in baps() if b.group == g) for g in range(1, NUM_BAP_GROUPS + 1))


#: the feature point each low-level FAP 3-68 moves (models.md §2, the FAP table of
#: ISO/IEC 14496-2): one table for the default and the synthetic models
FAP_FEATURE_POINT = {
    3: "2.1", 4: "2.2", 5: "2.3", 6: "2.4", 7: "2.5", 8: "2.6", 9: "2.7", 10: "2.8", 11: "2.9",
    12: "2.4", 13: "2.5", 14: "2.1", 15: "2.1", 16: "2.3", 17: "2.2", 18: "2.10", 19: "3.1",
    20: "3.2", 21: "3.3", 22: "3.4", 23: "3.5", 24: "3.6", 25: "3.5", 26: "3.6", 27: "3.5",
    28: "3.6", 29: "3.5", 30: "3.6", 31: "4.1", 32: "4.2", 33: "4.3", 34: "4.4", 35: "4.5",
    36: "4.6", 37: "4.1", 38: "4.2", 39: "5.1", 40: "5.2", 41: "5.3", 42: "5.4", 43: "6.1",
    44: "6.1", 45: "6.1", 46: "6.2", 47: "6.3", 48: "7.1", 49: "7.1", 50: "7.1", 51: "8.1",
    52: "8.2", 53: "8.3", 54: "8.4", 55: "8.5", 56: "8.6", 57: "8.7", 58: "8.8", 59: "8.3",
    60: "8.4", 61: "9.1", 62: "9.2", 63: "9.3", 64: "9.3", 65: "10.1", 66: "10.2", 67: "10.3",
    68: "10.4",
}
