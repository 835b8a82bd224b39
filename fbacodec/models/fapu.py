"""FAP units of a face model from its neutral feature points (deformation.md §5,
fba-stream.md §9.1, models.md §1).

IRISD0 = 3.1.y - 3.3.y, ES0 = 3.5.x - 3.6.x, ENS0 = 3.5.y - 9.15.y, MNS0 = 9.15.y - 2.2.y,
MW0 = 8.3.x - 8.4.x; each unit is its distance / 1024, AU = 1e-5 rad.  Distances are signed: a
non-positive one means a mirrored model or mislabelled points, a model error naming the points
(models.md §1 decision: no abs()).
"""

from __future__ import annotations

import numpy as np

from ..errors import ModelError

__all__ = ["FAPU_POINTS", "AU", "fapu", "fapu_of_faps"]

AU = 1e-5

#: unit -> (point a, point b, axis): distance = a[axis] - b[axis]
FAPU_POINTS = {
    "IRISD": ("3.1", "3.3", 1),
    "ES": ("3.5", "3.6", 0),
    "ENS": ("3.5", "9.15", 1),
    "MNS": ("9.15", "2.2", 1),
    "MW": ("8.3", "8.4", 0),
}
_AXES = "xyz"


def fapu(points: dict[str, np.ndarray], *,
         where: str = "FDP.featurePointsCoord") -> dict[str, float]:
    """``{"IRISD", "ES", "ENS", "MNS", "MW", "AU"}`` -> model units per FAP unit.

    ``points``: feature point name -> (3,) neutral position
    (:func:`fbacodec.models.fdp.feature_points`).
    """
    needed = sorted({p for a, b, _ in FAPU_POINTS.values() for p in (a, b)},
                    key=lambda s: tuple(int(x) for x in s.split(".")))
    missing = [p for p in needed if p not in points]
    if missing:
        raise ModelError(f"feature point(s) {', '.join(missing)} missing; the FAP units need "
                         f"{', '.join(needed)}", node=where, field="point")
    out = {}
    for unit, (a, b, axis) in FAPU_POINTS.items():
        d = float(points[a][axis] - points[b][axis])
        if not d > 0:
            raise ModelError(f"{unit}0 = {a}.{_AXES[axis]} - {b}.{_AXES[axis]} = {d:g} is not "
                             f"positive: the model is mirrored or points {a}/{b} are "
                             f"mislabelled", node=where, field="point")
        out[unit] = d / 1024.0
    out["AU"] = AU
    return out


def fapu_of_faps(units: dict[str, float]) -> np.ndarray:
    """(69,) the FAPU of FAP k at index k (index 0, 1, 2 unused: FAP 1/2 use FAPU 1,
    deformation.md §2)."""
    from ..tables import faps
    out = np.ones(69)
    out[0] = np.nan
    for f in faps():
        if f.fap >= 3:
            out[f.fap] = units[f.unit]
    return out
