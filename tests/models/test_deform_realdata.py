"""Real .bap/.fap files on the default models: the BAP sign convention against real data
(models.md §3.3) and what a VREng 3.1 file looks like under each convention."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from conftest import needs_realdata
from paths import REALDATA

from fbacodec.formats import read_animation
from fbacodec.models.deform import Deformer

pytestmark = needs_realdata


def _body():
    from fbacodec import models
    if getattr(models, "default_model", None) is None:
        pytest.skip("no default body in this build")
    return models.default_model("default-body")[0]


@pytest.fixture(scope="module")
def body():
    return _body()


def _read(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_animation(REALDATA / name)


def _forearm(body, anim, signs, side):
    """Direction of the forearm in the upper arm's frame, per frame (the elbow's own rotation
    applied to the hanging direction -y), and the elbow flexion values."""
    d = Deformer(body, bap_signs=signs)
    frames = d.evaluate(anim)
    gi = next(i for i, g in enumerate(d.graph) if g.node is d.joints[f"{side}_elbow"])
    bap = 38 if side == "l" else 39
    return frames.rotations[gi] @ np.array([0.0, -1.0, 0.0]), anim.body.values[:, bap - 1]


@pytest.mark.parametrize("side", ["l", "r"])
def test_greta_elbows_bend_the_anatomical_way(body, side):
    anim = _read("bap/greta_frame_incrementality.bap")
    fore, flex = _forearm(body, anim, "greta", side)
    bent = flex < -20000                       # the elbow runs -0.28 .. -2.22 rad
    assert bent.sum() > 10
    assert (fore[bent, 2] > 0).all()           # forearm forward of the upper arm: a real bend
    np.testing.assert_allclose(np.arccos(np.clip(-fore[bent, 1], -1, 1)),
                               -flex[bent] * 1e-5, atol=1e-9)
    fore_v, _ = _forearm(body, anim, "visage", side)
    assert (fore_v[bent, 2] < 0).all()         # visage's signs hyperextend them


@pytest.mark.parametrize("side", ["l", "r"])
def test_vreng_elbows_small_positive_flexion(body, side):
    anim = _read("bap/vreng_epfl_u_sad_v31.bap")
    fore, flex = _forearm(body, anim, "greta", side)
    on = flex > 10000                          # up to 17493 = 10 degrees
    assert on.sum() > 10
    assert (fore[on, 2] < 0).all()             # Greta's convention: a 10 degree hyperextension
    fore_v, _ = _forearm(body, anim, "visage", side)
    assert (fore_v[on, 2] > 0).all()           # visage's: a 10 degree bend


def test_vreng_sad_spine_bends_forward_only_with_visage_signs(body):
    anim = _read("bap/vreng_epfl_u_sad_v31.bap")
    assert anim.body.values[:, 62 - 1].min() < -50000          # vc4_tilt down to -0.55 rad
    heads = {}
    for signs in ("greta", "visage"):
        d = Deformer(body, bap_signs=signs)
        frames = d.evaluate(anim)
        gi = next(i for i, g in enumerate(d.graph) if g.node is d.joints["skullbase"])
        c = d.graph[gi].center
        m = frames.world[gi]
        heads[signs] = (m[:, :3, :3] @ c + m[:, :3, 3])[:, 2] - c[2]   # skullbase z shift
    assert heads["greta"][-1] < -0.02            # head goes back: not a sad posture
    assert heads["visage"][-1] > 0.02            # head goes forward and down


def test_anger_fap_on_the_default_face_moves_brows_down(tmp_path):
    from fbacodec import models
    if getattr(models, "default_model", None) is None:
        pytest.skip("no default face in this build")
    anim = _read("fap/xface_anger.fap")
    d = Deformer(models.default_model("default-face")[0])
    frames = d.evaluate(anim)
    assert frames.nframes == 108 and frames.frame_rate == 25.0
    # the file lowers the inner brows (31/32 < 0 at its apex): the brow vertices go down
    apex = int(np.argmin(anim.face.values[:, 30]))
    assert anim.face.values[apex, 30] < 0
    from fbacodec.models.fdp import feature_points
    fp = feature_points(d.faces[0].fields["fdp"])["4.1"]       # FDP frame = world here
    face = next(i for i, m in enumerate(d.instances) if m.shape.name == "FACE")
    w = frames.world_points(face)[apex]
    w0 = d.neutral().world_points(face)[0]
    near = np.linalg.norm(w0 - fp, axis=1) < 0.01
    assert near.sum() > 5 and (w - w0)[near, 1].mean() < -1e-4
