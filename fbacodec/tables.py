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
