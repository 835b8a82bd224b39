"""The bundled demo animation: shape, masks, plausible and smooth values, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from fbacodec.demo import DEMO_BAPS, DEMO_FAPS, demo_animation
from fbacodec.formats import parse_bap, parse_fap, write_bap, write_fap
from fbacodec.tables import bap_by_name, fap_by_name, faps


def fcol(name):
    return fap_by_name()[name].fap - 1


def bcol(name):
    return bap_by_name()[name].bap - 1


def test_shape_and_frames():
    a = demo_animation()
    f, b = a.face, a.body
    assert f.nframes == b.nframes == 100 and f.frame_rate == b.frame_rate == 25.0
    assert np.array_equal(f.frame_numbers, np.arange(100))
    assert np.array_equal(f.frame_numbers, b.frame_numbers)
    a2 = demo_animation(seconds=2.0, fps=30)
    assert a2.face.nframes == a2.body.nframes == 60 and a2.face.frame_rate == 30.0


def test_masks_are_the_documented_parameters_in_every_frame():
    a = demo_animation()
    fap_cols = sorted(fcol(n) for n in DEMO_FAPS)
    bap_cols = sorted(bcol(n) for n in DEMO_BAPS)
    assert [int(k) for k in np.nonzero(a.face.mask[0])[0]] == fap_cols
    assert [int(k) for k in np.nonzero(a.body.mask[0])[0]] == bap_cols
    assert (a.face.mask == a.face.mask[0]).all() and (a.body.mask == a.body.mask[0]).all()
    assert not a.face.mask[:, :2].any()                 # low-level FAPs only
    # every animated parameter actually moves, and unmasked columns stay 0
    assert all(np.ptp(a.face.values[:, k]) > 0 for k in fap_cols)
    assert all(np.ptp(a.body.values[:, k]) > 0 for k in bap_cols)
    assert not a.face.values[:, ~a.face.mask[0]].any()
    assert not a.body.values[:, ~a.body.mask[0]].any()


def test_values_plausible():
    a = demo_animation()
    f, b = a.face, a.body
    # inside the default intra ranges of fba-stream.md §6.3 (QP x range, in FAPU / AU)
    for k in np.nonzero(f.mask[0])[0]:
        info = faps()[k]
        assert np.abs(f.values[:, k]).max() <= info.qp * info.default_intra_range, info.name
    # unidirectional FAPs never go negative
    for k in np.nonzero(f.mask[0])[0]:
        if faps()[k].direction == "U":
            assert f.values[:, k].min() >= 0, faps()[k].name
    # the story: blinks nearly close the eyes, the jaw opens several times, the head turns
    lid = f.values[:, fcol("close_t_l_eyelid")]
    assert lid.max() > 800 and np.array_equal(lid, f.values[:, fcol("close_t_r_eyelid")])
    jaw = f.values[:, fcol("open_jaw")]
    openings = np.sum((jaw[1:] > 150) & (jaw[:-1] <= 150))
    assert 4 <= openings <= 12 and 200 < jaw.max() < 600
    assert 5000 < f.values[:, fcol("head_yaw")].max() < 30000
    assert f.values[:, fcol("raise_l_cornerlip")].max() > 100          # the smile
    # body: rotations within +-pi (1e-5 rad), arm raised well up, gentle sway
    assert np.abs(b.values).max() < 314159
    assert b.values[:, bcol("r_shoulder_abduct")].min() < -100000     # outward: negative (models.md §3.3)
    elbow = b.values[:, bcol("r_elbow_flexion")]
    assert np.sum(np.diff(np.sign(np.diff(elbow))) != 0) >= 4         # waves back and forth
    assert np.abs(b.values[:, bcol("HumanoidRoot_rt_body_turn")]).max() <= 10000
    # starts from the neutral pose
    assert not f.values[0].any() and not b.values[0].any()


def test_smooth():
    # sampled finely, every curve is continuous: no step above 8 % of the parameter's range
    # (at 25 fps a 0.2 s blink legitimately moves the eyelid by half its range in one frame)
    a = demo_animation(fps=250)
    for vals, mask in ((a.face.values, a.face.mask[0]), (a.body.values, a.body.mask[0])):
        v = vals[:, mask].astype(float)
        span = np.ptp(v, axis=0)
        step = np.abs(np.diff(v, axis=0)).max(axis=0)
        assert np.all(step <= 0.08 * span + 1), step / span


def test_deterministic_and_integer():
    a, b = demo_animation(), demo_animation()
    assert a.face.equals(b.face) and a.body.equals(b.body)
    assert a.face.values.dtype == np.int64 and a.body.values.dtype == np.int64
    c = demo_animation(seconds=4.0, fps=25)
    assert c.face.equals(a.face)


def test_writes_to_every_dialect():
    a = demo_animation()
    assert parse_fap(write_fap(a.face, "xface")).equals(a.face)
    assert parse_bap(write_bap(a.body, "3.1")).equals(a.body)    # all demo BAPs are <= 186


@pytest.mark.parametrize("args", [(0, 25), (4, 0), (-1, 25), (0.01, 25)])
def test_bad_arguments(args):
    with pytest.raises(ValueError):
        demo_animation(*args)
