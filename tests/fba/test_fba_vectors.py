"""The FBA stream vectors of testvectors/fba/ (written by scripts/make_fba_vectors.py):
each stream decodes to its expected decode, and each source re-encodes to the same bytes."""

from __future__ import annotations

from paths import TESTVECTORS
from vectors import load_manifest

import numpy as np
import pytest

from fba_checks import _recon, bap_steps, check_track, fap_steps
from fbacodec.fba import FbaEncoderOptions, decode_fba, encode_fba
from fbacodec.formats.framesjson import parse_frames_json

VECTORS = TESTVECTORS / "fba"
MANIFEST = load_manifest("fba")


def _same(a, b):
    assert (a.face is None) == (b.face is None) and (a.body is None) == (b.body is None)
    if a.face is not None:
        assert a.face.equals(b.face)
        assert a.face.frame_rate == pytest.approx(b.face.frame_rate)
    if a.body is not None:
        assert a.body.equals(b.body)


def test_the_vector_set_covers_the_features():
    names = {v["name"] for v in MANIFEST}
    assert {"face", "body", "both", "both_intra_period", "skip_frames", "visemes",
            "mask_change", "face_default_ranges"} <= names
    skip = next(v for v in MANIFEST if v["name"] == "skip_frames")
    assert any(p[2] > 0 for p in skip["planes"])
    periodic = next(v for v in MANIFEST if v["name"] == "both_intra_period")
    assert sum(p[1] for p in periodic["planes"]) == 5
    masks = next(v for v in MANIFEST if v["name"] == "mask_change")
    assert sum(p[1] for p in masks["planes"]) >= 4     # start, 2 mask changes, wrap (forced)


@pytest.mark.parametrize("vec", MANIFEST, ids=lambda v: v["name"])
def test_vector_decodes_to_expected(vec):
    name = vec["name"]
    data = (VECTORS / f"{name}.fba").read_bytes()
    assert len(data) == vec["bytes"]
    dec = decode_fba(data, bap_step_table=vec["options"]["bap_step_table"])
    expected = parse_frames_json((VECTORS / f"{name}.decoded.json").read_text())
    _same(dec.animation, expected)
    assert [[p.frame, int(p.is_intra), p.skip, p.end_bit - p.start_bit]
            for p in dec.planes] == vec["planes"]


@pytest.mark.parametrize("vec", MANIFEST, ids=lambda v: v["name"])
def test_vector_source_reencodes_byte_identical(vec):
    name = vec["name"]
    src = parse_frames_json((VECTORS / f"{name}.source.json").read_text())
    enc = encode_fba(src, FbaEncoderOptions(**vec["options"]))
    assert enc.data == (VECTORS / f"{name}.fba").read_bytes()


@pytest.mark.parametrize("vec", [v for v in MANIFEST if v["options"]["ranges"] == "tight"],
                         ids=lambda v: v["name"])
def test_streams_do_not_rely_on_untransmitted_ranges(vec, monkeypatch):
    # a decoder with other default ranges (FAP defaults all t = 31/1, BAP "defaults" 930/-930
    # instead of 0/0) reads our tight streams to the same frames: every range a period uses was
    # transmitted (fba-stream.md §6.3: "then no decoder depends on defaults")
    import fbacodec.fba.decoder as D
    data = (VECTORS / f"{vec['name']}.fba").read_bytes()
    table = vec["options"]["bap_step_table"]
    normal = decode_fba(data, bap_step_table=table)
    monkeypatch.setattr(D.Qm, "FAP_DEFAULT_T", tuple((31, 1) for _ in range(68)))

    class OtherPart(D.PartState):
        def __init__(self, layout):
            super().__init__(layout)
            n = layout.nparams
            self.imax, self.imin = [930] * n, [-930] * n
            self.pmax, self.pmin = [930] * n, [-930] * n
    monkeypatch.setattr(D, "PartState", OtherPart)
    other = decode_fba(data, bap_step_table=table)
    _same(normal.animation, other.animation)


@pytest.mark.parametrize("vec", MANIFEST, ids=lambda v: v["name"])
def test_vector_decode_is_the_quantiser_reconstruction_of_its_source(vec):
    # the expected decodes above were written by the codec itself; this ties them to the
    # source: every value is dequant(quant(v)) within half a step (fba_checks, §6.1), except
    # the values the encoder reports as clamped to the widest representable level
    name, o = vec["name"], vec["options"]
    src = parse_frames_json((VECTORS / f"{name}.source.json").read_text())
    clamps = encode_fba(src, FbaEncoderOptions(**o)).report["clamps"]
    dec = decode_fba((VECTORS / f"{name}.fba").read_bytes(), bap_step_table=o["bap_step_table"])
    if clamps == 0:
        if src.face is not None:
            check_track(src.face, dec.animation.face, fap_steps(o["fap_quant"]),
                        ve_quant=o["fap_quant"])
        if src.body is not None:
            check_track(src.body, dec.animation.body,
                        bap_steps(o["bap_quant"], o["bap_step_table"]))
        return
    assert src.face is None, "only the body vector is expected to clamp"
    steps = bap_steps(o["bap_quant"], o["bap_step_table"])
    rel = src.body.frame_numbers - src.body.frame_numbers[0]
    got = dec.animation.body.values[rel]
    expect = _recon(src.body.values, steps[None, :]) * src.body.mask
    off = got != expect
    assert int(off.sum()) == clamps
    # a clamped value keeps its sign and is smaller in magnitude than the reconstruction
    assert (np.sign(got[off]) == np.sign(expect[off])).all()
    assert (np.abs(got[off]) < np.abs(expect[off])).all()
