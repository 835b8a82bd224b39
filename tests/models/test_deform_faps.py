"""Every low-level FAP on the default face moves its feature point's region in the positive
direction of models.md §2; FAP = 0 gives the neutral mesh exactly."""

from __future__ import annotations

import numpy as np
import pytest

from fbacodec.animation import Animation, FapTrack
from fbacodec.models.deform import Deformer
from fbacodec.models.fdp import feature_points

# models.md §2: FAP -> (feature point, +dir) for the translational FAPs
X, Y, Z = np.eye(3)
TRANSLATIONAL = {
    3: ("2.1", -Y), 4: ("2.2", -Y), 5: ("2.3", Y), 6: ("2.4", X), 7: ("2.5", -X), 8: ("2.6", -Y),
    9: ("2.7", -Y), 10: ("2.8", Y), 11: ("2.9", Y), 12: ("2.4", Y), 13: ("2.5", Y),
    14: ("2.1", Z), 15: ("2.1", -X), 16: ("2.3", Z), 17: ("2.2", Z), 18: ("2.10", Y),
    19: ("3.1", -Y), 20: ("3.2", -Y), 21: ("3.3", Y), 22: ("3.4", Y), 27: ("3.5", Z),
    28: ("3.6", Z), 31: ("4.1", Y), 32: ("4.2", Y), 33: ("4.3", Y), 34: ("4.4", Y),
    35: ("4.5", Y), 36: ("4.6", Y), 37: ("4.1", -X), 38: ("4.2", X), 39: ("5.1", X),
    40: ("5.2", -X), 41: ("5.3", Y), 42: ("5.4", Y), 43: ("6.1", -X), 44: ("6.1", Y),
    45: ("6.1", Z), 46: ("6.2", Y), 51: ("8.1", -Y), 52: ("8.2", Y), 53: ("8.3", X),
    54: ("8.4", -X), 55: ("8.5", -Y), 56: ("8.6", -Y), 57: ("8.7", Y), 58: ("8.8", Y),
    59: ("8.3", Y), 60: ("8.4", Y), 61: ("9.1", X), 62: ("9.2", -X), 63: ("9.3", Y),
    64: ("9.3", -X), 65: ("10.1", Y), 66: ("10.2", Y), 67: ("10.3", X), 68: ("10.4", -X),
}
# models.md §2 test oracles for the rotations: (FAP, point that moves, direction)
ROTATIONAL = {23: ("3.5", X), 24: ("3.6", X), 25: ("3.5", -Y), 26: ("3.6", -Y),
              48: ("9.3", -Y), 49: ("9.3", X), 50: ("11.4", -X)}


def _model():
    from fbacodec import models
    if getattr(models, "default_model", None) is not None:
        return models.default_model("default-face")[0]
    return models.synthetic_face(3000)      # until the default models are in the build


@pytest.fixture(scope="module")
def face():
    d = Deformer(_model())
    fp = feature_points(d.faces[0].fields["fdp"])
    # the FDP frame in world coordinates: the graph node holding faceSceneGraph
    gi = next(i for i, g in enumerate(d.graph) if g.node is d.faces[0].fields["fdp"])
    neutral = d.neutral()
    m = neutral.world[gi][0]
    fp_world = {k: m[:3, :3] @ v + m[:3, 3] for k, v in fp.items()}
    return d, fp_world, neutral


def _one_fap(fap: int, value: int, nframes: int = 1) -> Animation:
    tr = FapTrack.empty(nframes + 1)
    tr.mask[:, fap - 1] = True
    tr.values[:nframes, fap - 1] = value            # the last frame stays at 0
    return Animation(face=tr)


def _motion_near(d, frames, centre, radius):
    """Displacements (frame 0 minus the neutral last frame) of every vertex within ``radius``
    of ``centre`` (world), over all meshes."""
    out = []
    for i in range(len(d.instances)):
        w = frames.world_points(i)
        near = np.linalg.norm(w[-1] - centre, axis=1) < radius
        out.append(w[0][near] - w[-1][near])
    return np.concatenate(out)


@pytest.mark.parametrize("fap", sorted(TRANSLATIONAL))
def test_positive_translational_fap_moves_its_region_along_its_direction(face, fap):
    d, fp, _ = face
    point, direction = TRANSLATIONAL[fap]
    mns0 = d.fapu["MNS"] * 1024
    frames = d.evaluate(_one_fap(fap, 200))
    disp = _motion_near(d, frames, fp[point], 0.6 * mns0)
    moving = disp[np.linalg.norm(disp, axis=1) > 1e-9]
    assert len(moving), f"FAP {fap}: nothing moves near {point}"
    mean = moving.mean(axis=0)
    along = mean @ direction
    assert along > 0 and along >= 0.5 * np.linalg.norm(mean), (fap, mean)


@pytest.mark.parametrize("fap", sorted(ROTATIONAL))
def test_positive_rotational_fap_oracles(face, fap):
    d, fp, _ = face
    point, direction = ROTATIONAL[fap]
    frames = d.evaluate(_one_fap(fap, 20000))           # 0.2 rad
    disp = _motion_near(d, frames, fp[point], 0.3 * d.fapu["ES"] * 1024)
    moving = disp[np.linalg.norm(disp, axis=1) > 1e-9]
    assert len(moving)
    assert moving.mean(axis=0) @ direction > 0.5 * np.linalg.norm(moving.mean(axis=0))


def test_pupil_dilation_and_tongue_roll(face):
    d, fp, _ = face
    for fap, point in ((29, "3.5"), (30, "3.6")):
        frames = d.evaluate(_one_fap(fap, 300))
        for i in range(len(d.instances)):
            w = frames.world_points(i)
            moved = np.linalg.norm(w[0] - w[-1], axis=1) > 1e-9
            if moved.any():
                # rim vertices move away from the pupil centre (in the eye's x-y plane)
                before = np.linalg.norm((w[-1][moved] - fp[point])[:, :2], axis=1)
                after = np.linalg.norm((w[0][moved] - fp[point])[:, :2], axis=1)
                assert (after > before).mean() > 0.9
    frames = d.evaluate(_one_fap(47, 20000))
    lift = {}
    for p in ("6.2", "6.3", "6.4"):
        disp = _motion_near(d, frames, fp[p], 0.004)
        lift[p] = disp[:, 1].mean() if len(disp) else 0.0
    assert lift["6.3"] > lift["6.2"] and lift["6.4"] > lift["6.2"]


def test_fap_zero_is_the_neutral_mesh_exactly(face):
    d, _, neutral = face
    tr = FapTrack.empty(3)
    tr.mask[:, 2:] = True                                # every low-level FAP sent, all 0
    frames = d.evaluate(Animation(face=tr))
    for inst in d.instances:
        p = frames.local_points(inst.coordinate)
        assert np.array_equal(p, np.broadcast_to(d.coords[id(inst.coordinate)].neutral, p.shape))
    for gi, r in frames.rotations.items():
        assert np.array_equal(r, np.broadcast_to(neutral.rotations[gi][0], r.shape))
        assert np.array_equal(frames.translations[gi][0], neutral.translations[gi][0])


def test_every_low_level_fap_moves_something(face):
    d, _, _ = face
    tr = FapTrack.empty(67)
    tr.mask[:, 2:] = True
    for k in range(3, 69):
        tr.values[k - 3, k - 1] = 300 if k not in (23, 24, 25, 26, 47, 48, 49, 50) else 20000
    frames = d.evaluate(Animation(face=tr))
    for k in range(3, 69):
        moved = max(np.abs(frames.world_points(i)[k - 3] - frames.world_points(i)[-1]).max()
                    for i in range(len(d.instances)))
        assert moved > 1e-6, f"FAP {k} moves nothing"
