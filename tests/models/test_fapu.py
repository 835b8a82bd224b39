"""FAPU from the neutral feature points (deformation.md §5, fba-stream.md §9.1)."""

from __future__ import annotations

import numpy as np
import pytest

from fbacodec.errors import ModelError
from fbacodec.models.fapu import fapu, fapu_of_faps
from fbacodec.models.fdp import FDP_ORDER, feature_points
from fbacodec.scene.model import Node

from test_deform_scenes import feature_point_list


def _points(**override):
    pts = dict(zip(FDP_ORDER, (np.array(p) for p in feature_point_list())))
    pts.update({k.replace("_", "."): np.array(v, float) for k, v in override.items()})
    return pts


def test_units_are_distances_over_1024():
    u = fapu(_points())
    assert u == {"IRISD": 1.0, "ES": 1.0, "ENS": 1.0, "MNS": 1.0, "MW": 2.0, "AU": 1e-5}
    # IRISD0 = 3.1.y - 3.3.y, ES0 = 3.5.x - 3.6.x, ENS0 = 3.5.y - 9.15.y, MNS0 = 9.15.y - 2.2.y,
    # MW0 = 8.3.x - 8.4.x
    u = fapu(_points(**{"3_1": (9, 30.72, 9), "3_3": (9, 10.24, 9), "9_15": (5, 1.024, 7),
                        "2_2": (0, 0.0, 0), "3_5": (51.2, 3.072, 0), "3_6": (0, 3.072, 0),
                        "8_3": (0.512, 0, 0), "8_4": (0.0, 0, 0)}))
    assert u["IRISD"] == pytest.approx(0.02) and u["ES"] == pytest.approx(0.05)
    assert u["ENS"] == pytest.approx(0.002) and u["MNS"] == pytest.approx(0.001)
    assert u["MW"] == pytest.approx(0.0005)


def test_missing_points_are_named():
    pts = _points()
    del pts["3.3"], pts["9.15"]
    with pytest.raises(ModelError, match=r"feature point\(s\) 3\.3, 9\.15 missing"):
        fapu(pts)


def test_mirrored_model_is_a_model_error_not_abs():
    with pytest.raises(ModelError, match=r"MW0 = 8\.3\.x - 8\.4\.x = -2048 is not positive"):
        fapu(_points(**{"8_3": (-1024, 0, 0), "8_4": (1024, 0, 0)}))


def test_fdp_order_and_per_fap_units():
    assert FDP_ORDER[:3] == ("2.1", "2.2", "2.3") and FDP_ORDER[13] == "2.14"
    assert FDP_ORDER[14] == "3.1" and FDP_ORDER[42] == "7.1" and FDP_ORDER[-1] == "11.6"
    assert len(FDP_ORDER) == 84
    fdp = Node("FDP", {"featurePointsCoord": Node("Coordinate", {
        "point": [(float(i), 0.0, 0.0) for i in range(84)]})})
    fp = feature_points(fdp)
    assert fp["2.10"][0] == 9 and fp["3.1"][0] == 14 and fp["9.15"][0] == 67
    per_fap = fapu_of_faps(fapu(_points()))
    assert per_fap[3] == 1.0 and per_fap[6] == 2.0 and per_fap[23] == 1e-5 and per_fap[1] == 1.0
