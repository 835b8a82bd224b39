"""The compiled core (fbacodec.native, fba/_fbacore.c) against the pure-Python reference: the same
bytes and the same decoded values, planes and warnings on every test vector, every real file,
random animations and damaged streams."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import needs_realdata
from paths import REALDATA, TESTVECTORS
from vectors import load_manifest
from test_fba_roundtrip import animations

from fbacodec import native
from fbacodec.animation import Animation, FapTrack
from fbacodec.errors import FbaCodecError, FormatWarning
from fbacodec.fba import FbaEncoderOptions, decode_fba, encode_fba
from fbacodec.formats import read_bap, read_fap
from fbacodec.formats.framesjson import parse_frames_json

pytestmark = pytest.mark.skipif(
    not native.compiled_available() or bool(os.environ.get("FBACODEC_PURE")),
    reason="the compiled core is not built (or FBACODEC_PURE=1: the pure-path run of the suite)")

VECTORS = TESTVECTORS / "fba"
MANIFEST = load_manifest("fba")


def run(fn, *args, pure: bool, **kw):
    """(result or ("error", type, message), [warning messages]) of fn on one path."""
    with native.pure(pure), warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        try:
            out = fn(*args, **kw)
        except FbaCodecError as e:
            out = ("error", type(e).__name__, str(e))
    assert all(issubclass(w.category, FormatWarning) for w in rec)
    return out, [str(w.message) for w in rec]


def track_arrays(t):
    if t is None:
        return None
    names = ("frame_numbers", "mask", "values") + (("viseme", "expression")
                                                    if isinstance(t, FapTrack) else ())
    return [t.frame_rate] + [getattr(t, n).tolist() for n in names] + \
        [str(getattr(t, n).dtype) for n in names]


def decoded_state(dec):
    if isinstance(dec, tuple):
        return dec
    return (track_arrays(dec.animation.face), track_arrays(dec.animation.body),
            [dataclasses.asdict(p) for p in dec.planes], dec.container_bits, dec.frame_rate,
            dec.total_bits)


def same_decode(data: bytes, **kw):
    """Decode on both paths; assert identical; return the compiled decode."""
    c, cw = run(decode_fba, data, pure=False, **kw)
    p, pw = run(decode_fba, data, pure=True, **kw)
    assert decoded_state(c) == decoded_state(p)
    assert cw == pw
    return c


def same_encode(anim, opts):
    c, cw = run(encode_fba, anim, opts, pure=False)
    p, pw = run(encode_fba, anim, opts, pure=True)
    if isinstance(c, tuple) or isinstance(p, tuple):
        assert c == p
        return None
    assert c.data == p.data
    assert c.report == p.report
    assert cw == pw
    return c


def test_the_compiled_core_is_in_use_here():
    assert native.fba_core() is not None
    assert native.implementation().startswith("compiled core")
    with native.pure():
        assert native.fba_core() is None


@pytest.mark.parametrize("vec", MANIFEST, ids=lambda v: v["name"])
def test_vectors_same_on_both_paths(vec):
    name = vec["name"]
    data = (VECTORS / f"{name}.fba").read_bytes()
    dec = same_decode(data, bap_step_table=vec["options"]["bap_step_table"])
    assert [[p.frame, int(p.is_intra), p.skip, p.end_bit - p.start_bit]
            for p in dec.planes] == vec["planes"]
    src = parse_frames_json((VECTORS / f"{name}.source.json").read_text())
    enc = same_encode(src, FbaEncoderOptions(**vec["options"]))
    assert enc.data == data


def _real_files():
    if not REALDATA.is_dir():
        return []
    return sorted(REALDATA.glob("fap/*.fap")) + sorted(REALDATA.glob("bap/*.bap"))


def _load(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FormatWarning)
        if path.suffix == ".fap":
            return Animation(face=read_fap(path))
        return Animation(body=read_bap(path))


@needs_realdata
@pytest.mark.parametrize("path", _real_files(), ids=lambda p: p.name)
@pytest.mark.parametrize("opts", [
    FbaEncoderOptions(),
    FbaEncoderOptions(fap_quant=4, bap_quant=4, intra_period=25),
    FbaEncoderOptions(fap_quant=8, bap_quant=8, ranges="default", skip=False),
    FbaEncoderOptions(fap_quant=2, bap_quant=2, plane_start_codes=True, intra_period=10),
], ids=["q1", "q4-period25", "q8-default", "q2-startcodes"])
def test_real_files_same_on_both_paths(path, opts):
    anim = _load(path)
    enc = same_encode(anim, opts)
    dec = same_decode(enc.data, bap_step_table=opts.bap_step_table)
    assert len(dec.planes) == enc.report["planes"]


@needs_realdata
def test_long_real_stream_same_on_both_paths():
    # the benchmark's stream: xface_anger.fap repeated to 10,800 frames
    t = _load(REALDATA / "fap" / "xface_anger.fap").face
    reps = 10800 // t.nframes
    n = t.nframes * reps
    big = FapTrack(t.frame_rate, np.arange(n), np.tile(t.mask, (reps, 1)),
                   np.tile(t.values, (reps, 1)), np.tile(t.viseme, (reps, 1)),
                   np.tile(t.expression, (reps, 1)), t.name)
    enc = same_encode(Animation(face=big), FbaEncoderOptions())
    dec = same_decode(enc.data)
    assert dec.animation.face.nframes == n


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                HealthCheck.data_too_large])
@given(animations())
def test_random_animations_same_on_both_paths(case):
    anim, opts = case
    opts = dataclasses.replace(opts, record_symbols=False)   # (recording codes in Python)
    enc = same_encode(anim, opts)
    if enc is not None:
        same_decode(enc.data, bap_step_table=opts.bap_step_table)
        same_decode(enc.data, bap_step_table=opts.bap_step_table, default_ranges="visage")


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_damaged_streams_same_errors_and_values(data):
    # a real stream cut, bit-flipped or with bytes inserted: the compiled path gives up where the
    # pure one raises, so both report the same error (or decode the same frames, warnings and all)
    vec = data.draw(st.sampled_from(MANIFEST), label="vector")
    raw = bytearray((VECTORS / f"{vec['name']}.fba").read_bytes())
    how = data.draw(st.sampled_from(["cut", "flip", "insert"]), label="how")
    if how == "cut":
        raw = raw[:data.draw(st.integers(0, len(raw)), label="at")]
    elif how == "flip":
        for _ in range(data.draw(st.integers(1, 4))):
            bit = data.draw(st.integers(32, 8 * len(raw) - 1))
            raw[bit // 8] ^= 0x80 >> (bit % 8)
    else:
        at = data.draw(st.integers(4, len(raw)))
        raw[at:at] = data.draw(st.binary(min_size=1, max_size=6))
    same_decode(bytes(raw), bap_step_table=vec["options"]["bap_step_table"])
    same_decode(bytes(raw), bap_step_table=vec["options"]["bap_step_table"], strict=True)


def test_paramset_changes_warn_in_stream_order_on_both_paths():
    # a face+body stream whose P planes 4, 5 and 9 are rewritten as face only (their BAP data
    # dropped): the changes happen inside the compiled core's P plane runs, which must report
    # them where the pure path warns, in stream order
    from bitarray import bitarray
    from fbacodec.animation import BapTrack
    rng = np.random.default_rng(5)
    n = 14
    fm = np.zeros((n, 68), bool)
    fm[:, 2:10] = True
    bm = np.zeros((n, 296), bool)
    bm[:, :6] = True
    face = FapTrack(25.0, np.arange(n), fm, rng.integers(-50, 50, (n, 68)) * fm,
                    np.zeros((n, 4), np.int64), np.zeros((n, 6), np.int64))
    body = BapTrack(25.0, np.arange(n), bm, rng.integers(-5000, 5000, (n, 296)) * bm)
    enc = encode_fba(Animation(face=face, body=body), FbaEncoderOptions(skip=False))
    planes = decode_fba(enc.data).planes
    bits = bitarray(endian="big")
    bits.frombytes(enc.data)
    s = bits.to01()
    out = s[:planes[0].start_bit]
    for i, p in enumerate(planes):
        if i in (4, 5, 9):
            fap = sum(v for k, v in p.bits.items() if k.startswith("fap_"))
            assert p.bits["header"] == 4
            out += "0010" + s[p.start_bit + 4:p.start_bit + 4 + fap]
        else:
            out += s[p.start_bit:p.end_bit]
    k = 8 - len(out) % 8
    out += "0" + "1" * (k - 1) + "00000000000000000000000110110001"
    data = bitarray(out).tobytes()
    # (the cut FAP segments read their look-ahead from what now follows them, so the stream
    # soon goes astray: what matters is that both paths go the same way, warnings included)
    dec, msgs = run(decode_fba, data, pure=False)
    assert msgs[0].endswith("fba_paramset_mask changes from 3 to 1")
    assert sum("fba_paramset_mask changes" in m for m in msgs) >= 2
    same_decode(data)
    same_decode(data, strict=True)


def test_version_names_the_active_core():
    env = dict(os.environ, FBACODEC_PURE="1")
    out = subprocess.run([sys.executable, "-m", "fbacodec", "--version"], env=env,
                         capture_output=True, text=True, check=True).stdout
    assert "pure Python" in out
    env.pop("FBACODEC_PURE")
    out = subprocess.run([sys.executable, "-m", "fbacodec", "--version"], env=env,
                         capture_output=True, text=True, check=True).stdout
    assert "compiled core" in out
