"""fbacodec.fba.check: the reconstruction check used by `fbacodec demo` and the benchmark."""

from __future__ import annotations

import copy

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from fbacodec.animation import Animation, BapTrack, FapTrack
from fbacodec.demo import demo_animation
from fbacodec.fba import FbaEncoderOptions, decode_fba, encode_fba
from fbacodec.fba.quant import dequant, quant
from fbacodec.fba.check import check_reconstruction, reconstruct


@settings(max_examples=200, deadline=None)
@given(v=st.integers(-10 ** 7, 10 ** 7), step=st.integers(0, 5000))
def test_reconstruct_is_the_scalar_quantiser(v, step):
    assert int(reconstruct(np.array([v]), np.array([step]))[0]) == dequant(quant(v, step), step)
    if step:
        assert 2 * abs(int(reconstruct(np.array([v]), np.array([step]))[0]) - v) <= step


def _round_trip(anim, **opts):
    o = FbaEncoderOptions(**opts)
    return decode_fba(encode_fba(anim, o).data).animation, o


def test_demo_round_trip_passes_and_reports_errors():
    anim = demo_animation(seconds=1.0)
    dec, o = _round_trip(anim, fap_quant=2, bap_quant=3)
    res = check_reconstruction(anim, dec, fap_quant=2, bap_quant=3)
    assert res.ok, res.problems
    assert res.values_checked == int(anim.face.mask.sum() + anim.body.mask.sum())
    assert 0 < res.max_error["face"] and 0 < res.max_error["body"]
    assert res.max_error_in_steps["face"] <= 0.5 and res.max_error_in_steps["body"] <= 0.5
    # checking with the wrong quantiser must fail
    assert not check_reconstruction(anim, dec, fap_quant=1, bap_quant=3).ok


def test_detects_a_wrong_value_mask_and_frame_count():
    anim = demo_animation(seconds=0.5)
    dec, _ = _round_trip(anim)
    bad = copy.deepcopy(dec)
    f, k = 3, int(np.nonzero(anim.face.mask[3])[0][0])
    bad.face.values[f, k] += 1
    res = check_reconstruction(anim, bad)
    assert not res.ok and f"parameter {k + 1}" in res.problem
    bad = copy.deepcopy(dec)
    bad.body.mask[2, :] = False
    assert "mask" in check_reconstruction(anim, bad).problem
    short = Animation(face=FapTrack(dec.face.frame_rate, dec.face.frame_numbers[:-1],
                                    dec.face.mask[:-1], dec.face.values[:-1],
                                    dec.face.viseme[:-1], dec.face.expression[:-1]),
                      body=dec.body)
    assert "decoded frames" in check_reconstruction(anim, short).problem
    assert "no body" in check_reconstruction(anim, Animation(face=dec.face)).problem


def test_source_frame_numbers_with_gaps():
    t = BapTrack.empty(3)
    t.frame_numbers = np.array([3, 4, 9])
    t.mask[:, 31] = True
    t.values[:, 31] = [1000, 2000, -5000]
    anim = Animation(body=t)
    dec, _ = _round_trip(anim)
    assert dec.body.nframes == 7            # frames 3..9 -> 0..6, the gap held
    res = check_reconstruction(anim, dec)
    assert res.ok, res.problems


def test_viseme_and_expression():
    t = FapTrack.empty(4)
    t.mask[:, 0] = t.mask[:, 1] = True
    t.viseme[:] = [[3, 5, 40, 0], [3, 5, 41, 1], [4, 6, 10, 0], [4, 6, 11, 0]]
    t.expression[:] = [[1, 60, 2, 7, 0, 0]] * 4
    anim = Animation(face=t)
    dec, _ = _round_trip(anim, fap_quant=4)
    assert check_reconstruction(anim, dec, fap_quant=4).ok
    bad = copy.deepcopy(dec)
    bad.face.viseme[1, 0] = 9
    assert "viseme" in check_reconstruction(anim, bad, fap_quant=4).problem
