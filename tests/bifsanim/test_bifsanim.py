"""BIFS-Anim carriage (bifs-anim.md): equivalence with the FBA stream, exact headers, random
access, several nodes, bad streams.

Equivalence: for the same frames and FBA encoder options, every AU's face/body data are the very
bits of the matching FBA plane's parts (located with the BIFS-Anim *decoder's* header length,
so encoder and decoder are checked against each other and against the FBA stream), and the
decoded frames equal the FBA decoder's frames and the quantiser reconstruction of the source.
"""

from __future__ import annotations

import numpy as np
import pytest
from bitarray import bitarray
from hypothesis import given, settings, strategies as st

from conftest import needs_realdata
from fba_checks import bap_steps, check_track, fap_steps
from paths import REALDATA

from fbacodec.animation import BapTrack, FapTrack
from fbacodec.bifsanim import (AnimConfig, AnimNode, anim_config_bytes, decode_bifs_anim,
                               encode_bifs_anim, parse_anim_config, timing_for_rate)
from fbacodec.containers.stream import EncodedStream, Sample
from fbacodec.errors import BitstreamError, EncodeError
from fbacodec.fba import FbaEncoderOptions, decode_fba
from fbacodec.formats import decode_text
from fbacodec.formats.bapfile import parse_bap
from fbacodec.formats.fapfile import parse_fap
from fbacodec.tables import NUM_FAPS


def _fap(name):
    return parse_fap(decode_text((REALDATA / "fap" / f"{name}.fap").read_bytes()), name)


def _bap(name):
    return parse_bap(decode_text((REALDATA / "bap" / f"{name}.bap").read_bytes()), name)


def _bits(data: bytes) -> bitarray:
    b = bitarray(endian="big")
    b.frombytes(data)
    return b


def _assert_parts_are_the_fba_bits(enc, dec, kinds):
    """One FBA stream, one AU per plane: each active node's data = that plane's part bits."""
    (fba,) = enc.fba
    planes = decode_fba(fba.data).planes
    assert len(planes) == len(enc.stream.samples) == len(dec.frames)
    fbits = _bits(fba.data)
    for p, s, fr in zip(planes, enc.stream.samples, dec.frames):
        assert fr["is_intra"] == p.is_intra
        assert s.is_rap <= p.is_intra
        face_n = sum(v for k, v in p.bits.items() if k.startswith("fap_"))
        body_n = sum(v for k, v in p.bits.items() if k.startswith("bap_"))
        src = p.start_bit + p.bits["header"]
        au = _bits(s.data)
        pos = fr["bits"]["header"]          # from the BIFS-Anim decoder
        for kind in kinds:
            n = face_n if kind == "face" else body_n
            assert au[pos:pos + n] == fbits[src:src + n]
            pos += n
            src += n
        assert len(au) - pos == fr["bits"]["padding"] < 8


@needs_realdata
@pytest.mark.parametrize("fq", [1, 4, 7])
def test_face_equivalence_xface_anger(fq):
    src = _fap("xface_anger")
    opts = FbaEncoderOptions(fap_quant=fq, intra_period=30)
    enc = encode_bifs_anim([AnimNode(1, "face", src)], opts, node_id_bits=3)
    dec = decode_bifs_anim(enc.stream, {1: "face"})
    fba = decode_fba(enc.fba[0].data).animation
    assert dec.tracks[1].equals(fba.face)
    check_track(src, dec.tracks[1], fap_steps(fq), ve_quant=fq)
    _assert_parts_are_the_fba_bits(enc, dec, ["face"])
    assert enc.stream.dsi == bytes.fromhex("1812") and enc.stream.timescale == 25
    # sample times are the frame numbers at timescale 25; sync samples = intra frames
    assert [s.time for s in enc.stream.samples] == [f["frame"] for f in dec.frames]
    assert [s.is_rap for s in enc.stream.samples] == [f["independent"] for f in dec.frames]
    assert all(f["is_intra"] for f in dec.frames if f["independent"])
    assert dec.frames[0]["independent"]


@needs_realdata
@pytest.mark.parametrize("bq", [1, 5])
def test_body_equivalence_vreng_sad(bq):
    src = _bap("vreng_epfl_u_sad_v31")
    opts = FbaEncoderOptions(bap_quant=bq)
    enc = encode_bifs_anim([AnimNode(4, "body", src)], opts, node_id_bits=3)
    dec = decode_bifs_anim(enc.stream, {4: "body"})
    assert dec.tracks[4].equals(decode_fba(enc.fba[0].data).animation.body)
    check_track(src, dec.tracks[4], bap_steps(bq))
    _assert_parts_are_the_fba_bits(enc, dec, ["body"])
    assert enc.stream.timescale == 30 and dec.frame_rate == 30.0


@needs_realdata
def test_face_and_body_nodes_share_one_fba_plane_sequence():
    face = _fap("xface_anger")
    body = _bap("vreng_epfl_u_sad_v31")
    body = BapTrack(25.0, body.frame_numbers[:face.nframes], body.mask[:face.nframes],
                    body.values[:face.nframes])
    opts = FbaEncoderOptions(intra_period=25)
    enc = encode_bifs_anim([AnimNode(1, "face", face), AnimNode(2, "body", body)], opts,
                           node_id_bits=3)
    assert enc.stream.dsi == bytes.fromhex("181340")
    dec = decode_bifs_anim(enc.stream, {1: "face", 2: "body"})
    ref = decode_fba(enc.fba[0].data).animation
    assert dec.tracks[1].equals(ref.face) and dec.tracks[2].equals(ref.body)
    assert dec.animation().face.equals(ref.face)
    _assert_parts_are_the_fba_bits(enc, dec, ["face", "body"])


@needs_realdata
def test_two_face_nodes_in_one_stream():
    a, b = _fap("xface_anger"), _fap("xface_test")
    opts = FbaEncoderOptions(intra_period=25)
    enc = encode_bifs_anim([AnimNode(1, "face", a), AnimNode(5, "face", b)], opts,
                           node_id_bits=3)
    assert enc.stream.dsi == bytes.fromhex("1813a0")     # RA 1, nodes 001 + 1, 101 + 0
    dec = decode_bifs_anim(enc.stream, {1: "face", 5: "face"})
    fa, fb = (decode_fba(e.data).animation.face for e in enc.fba)
    assert dec.tracks[1].equals(fa)
    n = fb.nframes
    t5 = dec.tracks[5]
    assert np.array_equal(t5.values[:n], fb.values) and np.array_equal(t5.mask[:n], fb.mask)
    # after its last frame the node is inactive and holds its last value
    assert all(not f["active"][1] for f in dec.frames if f["frame"] >= n)
    assert (t5.values[n:] == fb.values[-1]).all()
    with pytest.raises(BitstreamError, match="2 Face and 0 Body"):
        dec.animation()


def test_config_bytes_of_mp4_md():
    assert anim_config_bytes(AnimConfig([1], 3)) == bytes.fromhex("1812")
    assert anim_config_bytes(AnimConfig([1, 2], 3)) == bytes.fromhex("181340")
    assert anim_config_bytes(AnimConfig([1], 1)) == bytes.fromhex("0818")
    c = parse_anim_config(bytes.fromhex("181340"))
    assert (c.node_ids, c.node_id_bits, c.random_access) == ([1, 2], 3, True)
    with pytest.raises(EncodeError, match="does not fit"):
        anim_config_bytes(AnimConfig([8], 3))
    with pytest.raises(BitstreamError, match="command stream"):
        parse_anim_config(bytes.fromhex("1820"))


def test_timing_for_rates():
    assert timing_for_rate(25.0) == (25, 1)
    assert timing_for_rate(30 * 1000 / 1001) == (30000, 1001)
    assert timing_for_rate(12.5) == (12500, 1000)


def _random_face(draw_vals, n, mask_cols):
    mask = np.zeros((n, NUM_FAPS), bool)
    mask[:, mask_cols] = True
    vals = np.zeros((n, NUM_FAPS), np.int64)
    vals[:, mask_cols] = draw_vals
    return FapTrack(25.0, np.arange(n), mask, vals, np.zeros((n, 4), np.int64),
                    np.zeros((n, 6), np.int64))


@settings(max_examples=25, deadline=None)
@given(st.integers(2, 30).flatmap(lambda n: st.tuples(
    st.just(n), st.lists(st.integers(3, NUM_FAPS - 1), min_size=1, max_size=6, unique=True)
    .flatmap(lambda cols: st.tuples(st.just(sorted(cols)), st.lists(
        st.lists(st.integers(-400, 400), min_size=len(cols), max_size=len(cols)),
        min_size=n, max_size=n))))),
    st.integers(0, 12), st.sampled_from([None, 4]))
def test_random_faces_decode_like_the_fba_stream(data, fq, period):
    n, (cols, vals) = data
    src = _random_face(np.array(vals), n, cols)
    opts = FbaEncoderOptions(fap_quant=fq, intra_period=period)
    enc = encode_bifs_anim([AnimNode(2, "face", src)], opts, node_id_bits=2)
    dec = decode_bifs_anim(enc.stream, {2: "face"})
    assert dec.tracks[2].equals(decode_fba(enc.fba[0].data).animation.face)
    check_track(src, dec.tracks[2], fap_steps(fq), ve_quant=fq)
    _assert_parts_are_the_fba_bits(enc, dec, ["face"])


@needs_realdata
def test_random_access_from_every_sync_sample():
    """Sync samples are the intra frames that decode alone.  With ``ranges="tight"`` the FBA
    encoder may share range tables across intra periods (range_scope "stream"): later intra
    frames then need earlier tables and are no sync samples.  With ``ranges="default"`` every
    intra plane carries all its tables, so every intra frame is one."""
    src = _fap("xface_anger")
    tight = encode_bifs_anim([AnimNode(1, "face", src)], FbaEncoderOptions(intra_period=20),
                             node_id_bits=3)
    assert tight.fba[0].report["range_scope"] == "stream"
    assert [s.is_rap for s in tight.stream.samples].count(True) == 1
    enc = encode_bifs_anim([AnimNode(1, "face", src)],
                           FbaEncoderOptions(intra_period=20, ranges="default"), node_id_bits=3)
    full = decode_bifs_anim(enc.stream, {1: "face"}).tracks[1]
    raps = [k for k, s in enumerate(enc.stream.samples) if s.is_rap]
    assert raps == [k for k, f in enumerate(decode_bifs_anim(enc.stream, {1: "face"}).frames)
                    if f["is_intra"]]
    assert len(raps) == 6
    for k in raps[1:]:
        tail = EncodedStream(1, enc.stream.dsi, 25, enc.stream.samples[k:])
        part = decode_bifs_anim(tail, {1: "face"}).tracks[1]
        f0 = enc.stream.samples[k].time
        assert np.array_equal(part.values, full.values[f0:])
        assert np.array_equal(part.mask, full.mask[f0:])
    # a P frame first is refused
    tail = EncodedStream(1, enc.stream.dsi, 25, enc.stream.samples[1:])
    with pytest.raises(BitstreamError, match="predicted data for node 1 before any intra"):
        decode_bifs_anim(tail, {1: "face"})


@needs_realdata
def test_bad_streams():
    src = _fap("xface_anger")
    enc = encode_bifs_anim([AnimNode(1, "face", src)], node_id_bits=3)
    with pytest.raises(BitstreamError, match="animates node 1, which the scene does not define"):
        decode_bifs_anim(enc.stream, {2: "face"})
    with pytest.raises(BitstreamError, match="it is a Transform node"):
        decode_bifs_anim(enc.stream, {1: "Transform"})
    s = list(enc.stream.samples)
    cut = EncodedStream(1, enc.stream.dsi, 25, (Sample(0, s[0].data[:-3], True), *s[1:]))
    with pytest.raises(BitstreamError):
        decode_bifs_anim(cut, {1: "face"})
    extra = EncodedStream(1, enc.stream.dsi, 25, (Sample(0, s[0].data + b"\x01", True), *s[1:]))
    with pytest.raises(BitstreamError, match="bits after the frame data"):
        decode_bifs_anim(extra, {1: "face"})
    with pytest.raises(EncodeError, match="Face node: it takes FAPs"):
        encode_bifs_anim([AnimNode(1, "face", _bap("vreng_epfl_u_sad_v31"))], node_id_bits=3)


@needs_realdata
def test_sample_times_beyond_the_frame_limit():
    from fbacodec.errors import LimitError
    from fbacodec.limits import Limits
    src = _fap("xface_anger")
    enc = encode_bifs_anim([AnimNode(1, "face", src)], node_id_bits=3)
    s = enc.stream.samples
    far = EncodedStream(1, enc.stream.dsi, 25, (s[0], Sample(10 ** 9, s[1].data, False)))
    with pytest.raises(LimitError, match="max_frames"):
        decode_bifs_anim(far, {1: "face"}, limits=Limits(max_frames=10_000))
    # within the limit: the gap is held, as the container's times say (with a warning)
    ok = EncodedStream(1, enc.stream.dsi, 25, (s[0], Sample(50, s[1].data, False)))
    with pytest.warns(Warning, match="sample times are used"):
        t = decode_bifs_anim(ok, {1: "face"}).tracks[1]
    assert t.nframes == 51 and (t.values[:50] == t.values[0]).all()
