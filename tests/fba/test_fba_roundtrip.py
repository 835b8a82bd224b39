"""Round-trip guarantee of the FBA encoder/decoder (real files and random animations).

Every decoded value equals the quantiser reconstruction ``dequant(quant(v, step), step)`` of the
source value and lies within half a step of it; the steps are QP x fap_quant (§6.2) and
BQP x bap_pred_scale[bap_quant] (§7.3)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from fbacodec.animation import Animation, BapTrack, FapTrack
from fbacodec.fba import FbaEncoderOptions, decode_fba, encode_fba
from fbacodec.fba import quant as Qm
from fbacodec.fba.encoder import _align
from fbacodec.tables import NUM_BAPS, NUM_FAPS

from fba_checks import (REALDATA, _recon, bap_steps, check_bits, check_track, fap_steps,
                        peek_codes)

FAP_FILES = sorted(REALDATA.glob("fap/*.fap")) if REALDATA.exists() else []
BAP_FILES = sorted(REALDATA.glob("bap/*.bap")) if REALDATA.exists() else []
needs_realdata = pytest.mark.skipif(not REALDATA.exists(),
                                    reason=f"real data not found at {REALDATA}")


def _read(path):
    from fbacodec.formats.bapfile import read_bap
    from fbacodec.formats.fapfile import read_fap
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_fap(path) if path.suffix == ".fap" else read_bap(path)


def test_steps_are_the_standards():
    assert fap_steps(1)[2] == 4 and fap_steps(3)[2] == 12 and fap_steps(2)[47] == 340
    assert bap_steps(1)[0] == 170 and bap_steps(4)[0] == 170 * 5 and bap_steps(1)[180] == 2
    assert bap_steps(1, "standard")[0] == 64


@needs_realdata
@pytest.mark.parametrize("path", FAP_FILES, ids=lambda p: p.name)
@pytest.mark.parametrize("q", [1, 2, 4, 8])
def test_real_fap_files(path, q):
    src = _read(path)
    enc = encode_fba(Animation(face=src), FbaEncoderOptions(fap_quant=q))
    assert enc.report["clamps"] == 0
    dec = decode_fba(enc.data)
    assert dec.planes[0].fap_quant == q
    check_track(src, dec.animation.face, fap_steps(q), ve_quant=q)
    check_bits(dec, enc.data)
    assert peek_codes(enc.data, dec.planes) == []
    assert dec.frame_rate == pytest.approx(src.frame_rate, abs=1 / 32)


@needs_realdata
@pytest.mark.parametrize("path", BAP_FILES, ids=lambda p: p.name)
@pytest.mark.parametrize("q", [1, 2, 4, 8])
def test_real_bap_files(path, q):
    src = _read(path)
    enc = encode_fba(Animation(body=src), FbaEncoderOptions(bap_quant=q))
    assert enc.report["clamps"] == 0
    dec = decode_fba(enc.data)
    assert dec.planes[0].bap_quant == q
    check_track(src, dec.animation.body, bap_steps(q))
    check_bits(dec, enc.data)
    assert peek_codes(enc.data, dec.planes) == []


@needs_realdata
@pytest.mark.parametrize("path", FAP_FILES[:3] + BAP_FILES[:2], ids=lambda p: p.name)
def test_real_files_default_ranges_mode(path):
    src = _read(path)
    anim = Animation(face=src) if path.suffix == ".fap" else Animation(body=src)
    enc = encode_fba(anim, FbaEncoderOptions(ranges="default"))
    tight = encode_fba(anim)
    assert len(tight.data) <= len(enc.data)
    dec = decode_fba(enc.data)
    if path.suffix == ".fap":
        check_track(src, dec.animation.face, fap_steps(1), ve_quant=1)
    else:
        check_track(src, dec.animation.body, bap_steps(1))
    # naive mode: every intra plane carries the frame rate and all four tables, nothing skipped
    assert len(dec.planes) == src.nframes


@needs_realdata
def test_real_face_and_body_in_one_stream_are_aligned():
    face = _read(REALDATA / "fap" / "xface_test.fap")
    body = _read(sorted(REALDATA.glob("bap/*.bap"))[0])
    body = BapTrack(face.frame_rate, body.frame_numbers, body.mask, body.values)
    enc = encode_fba(Animation(face=face, body=body), FbaEncoderOptions(fap_quant=2, bap_quant=3))
    dec = decode_fba(enc.data)
    assert dec.planes[0].paramset == 3
    af, ab = _align(face, body)
    check_track(af, dec.animation.face, fap_steps(2), ve_quant=2)
    check_track(ab, dec.animation.body, bap_steps(3))
    check_bits(dec, enc.data)


# -- random animations -----------------------------------------------------------------------

QUANTS = [0, 1, 2, 3, 5, 8, 31]


@st.composite
def animations(draw):
    nframes = draw(st.integers(1, 10))
    gaps = draw(st.lists(st.integers(0, 3), min_size=nframes, max_size=nframes))
    first = draw(st.integers(0, 5))
    frames = first + np.cumsum(np.array(gaps) * draw(st.booleans()) + 1) - 1
    fps = draw(st.sampled_from([25.0, 10.0, 29.97, 12.5, 30.0]))
    fq = draw(st.sampled_from(QUANTS))
    bq = draw(st.sampled_from(QUANTS))
    want_face, want_body = draw(st.sampled_from([(True, False), (False, True), (True, True)]))
    # masks change at a few frames
    nseg = draw(st.integers(1, 3))
    cuts = sorted(draw(st.lists(st.integers(0, nframes - 1), min_size=nseg - 1,
                                max_size=nseg - 1)))
    seg_of = np.searchsorted(np.array(cuts, dtype=int), np.arange(nframes), side="right")
    face = body = None
    if want_face:
        masks = [draw(st.lists(st.booleans(), min_size=NUM_FAPS, max_size=NUM_FAPS))
                 for _ in range(nseg)]
        fmask = np.array([masks[s] for s in seg_of], dtype=bool)
        qp = np.array(Qm.FAP_QP)
        lim = 1860 if fq == 0 else 1800 * qp
        small = draw(st.booleans())        # small values exercise skip and tight ranges
        raw = draw(st.lists(st.integers(-10**6, 10**6), min_size=nframes * NUM_FAPS,
                            max_size=nframes * NUM_FAPS))
        vals = np.array(raw, dtype=np.int64).reshape(nframes, NUM_FAPS)
        vals = (vals % (2 * (20 if small else lim) + 1)) - (20 if small else lim)
        if draw(st.booleans()):            # repeat frames so that skipping is exercised
            vals[1::2] = vals[0::2][: len(vals[1::2])]
        vals[:, :2] = 0
        vals *= fmask
        vis = np.array([[draw(st.integers(0, 14)), draw(st.integers(0, 14)),
                         draw(st.integers(0, 63)), draw(st.integers(0, 1))]
                        for _ in range(nframes)]) * fmask[:, :1]
        exp = np.array([[draw(st.integers(0, 6)), draw(st.integers(0, 63)), draw(st.integers(0, 6)),
                         draw(st.integers(0, 63)), draw(st.integers(0, 1)), draw(st.integers(0, 1))]
                        for _ in range(nframes)]) * fmask[:, 1:2]
        face = FapTrack(fps, frames, fmask, vals, vis, exp)
    if want_body:
        masks = []
        for _ in range(nseg):
            on = draw(st.lists(st.integers(0, NUM_BAPS - 1), max_size=12))
            m = np.zeros(NUM_BAPS, bool)
            m[on] = True
            if draw(st.booleans()):
                m[186:208] = True           # a full group (mask type 3)
            masks.append(m)
        bmask = np.array([masks[s] for s in seg_of], dtype=bool)
        table = draw(st.sampled_from(["active", "standard"]))
        bqp = np.array(Qm.BAP_STEP_TABLES[table])
        scale = Qm.BAP_PRED_SCALE[bq]
        lim = 1860 if scale == 0 else 1800 * bqp
        raw = draw(st.lists(st.integers(-10**7, 10**7), min_size=nframes * NUM_BAPS,
                            max_size=nframes * NUM_BAPS))
        vals = np.array(raw, dtype=np.int64).reshape(nframes, NUM_BAPS)
        vals = (vals % (2 * lim + 1)) - lim
        vals *= bmask
        body = BapTrack(fps, frames, bmask, vals)
    else:
        table = "active"
    opts = FbaEncoderOptions(
        fap_quant=fq, bap_quant=bq, intra_period=draw(st.sampled_from([None, 1, 2, 4])),
        ranges=draw(st.sampled_from(["tight", "tight", "default"])), skip=draw(st.booleans()),
        bap_step_table=table, plane_start_codes=draw(st.booleans()), record_symbols=True)
    return Animation(face=face, body=body), opts


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.data_too_large])
@given(animations())
def test_random_animations_round_trip(case):
    anim, opts = case
    enc = encode_fba(anim, opts)
    assert enc.report["clamps"] == 0
    assert encode_fba(anim, opts).data == enc.data           # deterministic
    dec = decode_fba(enc.data, bap_step_table=opts.bap_step_table)
    check_bits(dec, enc.data)
    assert peek_codes(enc.data, dec.planes) == []          # notes item 2
    # notes item 4: a visage-style decoder (defaults re-applied while FAP 4's intra range is
    # 0/0) reads the same stream to the same frames
    vis = decode_fba(enc.data, bap_step_table=opts.bap_step_table, default_ranges="visage")
    if anim.face is not None:
        assert vis.animation.face.equals(dec.animation.face)
    face, body = anim.face, anim.body
    if face is not None and body is not None:
        face, body = _align(face, body)
    if face is not None:
        check_track(face, dec.animation.face, fap_steps(opts.fap_quant), ve_quant=opts.fap_quant)
    else:
        assert dec.animation.face is None
    if body is not None:
        check_track(body, dec.animation.body, bap_steps(opts.bap_quant, opts.bap_step_table))
    else:
        assert dec.animation.body is None
    # every recorded symbol lies inside its alphabet; intra planes as many as reported
    assert all(0 <= s < n for _k, n, s, _i in enc.symbols)
    assert sum(p.is_intra for p in dec.planes) == enc.report["intra_planes"]
    assert len(dec.planes) == enc.report["planes"]
    if opts.intra_period is not None:
        intra_frames = [p.frame for p in dec.planes if p.is_intra]
        last = 0
        for p in dec.planes:
            if p.is_intra:
                last = p.frame
            else:
                assert p.frame - last < opts.intra_period
        assert intra_frames[0] == 0


@needs_realdata
def test_real_file_at_a_kbps_target_with_intra_period():
    src = _read(REALDATA / "fap" / "xface_anger.fap")
    enc = encode_fba(Animation(face=src), FbaEncoderOptions(kbps=3.0, intra_period=25))
    assert enc.report["kbps"] <= 3.0 and enc.report["kbps_met"]
    quants = [q for _f, q, _b in enc.report["quantisers"]]
    assert len(quants) == 5 and all(1 <= q <= 31 for q in quants) and len(set(quants)) > 1
    dec = decode_fba(enc.data)
    # every output frame at the quantiser of its plane
    rows = []
    for p in dec.planes:
        rows += [p.fap_quant] * (p.skip + 1)
    qs = np.array(rows)
    rel = src.frame_numbers - src.frame_numbers[0]
    steps = np.array(Qm.FAP_QP)[None, :] * qs[rel][:, None]
    expect = _recon(src.values, steps) * src.mask
    assert np.array_equal(dec.animation.face.values[rel], expect)
    assert (2 * np.abs(dec.animation.face.values[rel] - src.values) <= steps).all()


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                HealthCheck.data_too_large])
@given(animations(), st.floats(0.2, 20.0), st.sampled_from([None, 3]))
def test_random_animations_at_a_kbps_target(case, kbps, intra_period):
    anim, opts = case
    opts.kbps = kbps
    opts.intra_period = intra_period
    enc = encode_fba(anim, opts)
    dec = decode_fba(enc.data, bap_step_table=opts.bap_step_table)
    check_bits(dec, enc.data)
    assert enc.report["kbps_met"] == (enc.report["kbps"] <= kbps)
    face, body = anim.face, anim.body
    if face is not None and body is not None:
        face, body = _align(face, body)
    for src, out, qattr, table in ((face, dec.animation.face, "fap_quant", None),
                                   (body, dec.animation.body, "bap_quant", opts.bap_step_table)):
        if src is None:
            continue
        qs = np.repeat([getattr(p, qattr) for p in dec.planes], [p.skip + 1 for p in dec.planes])
        assert ((1 <= qs) & (qs <= 31)).all()
        rel = src.frame_numbers - src.frame_numbers[0]
        if table is None:
            steps = np.array(Qm.FAP_QP)[None, :] * qs[rel][:, None]
            scaler = qs[rel]
        else:
            scale = np.array(Qm.BAP_PRED_SCALE)[qs[rel]]
            steps = np.array(Qm.BAP_STEP_TABLES[table])[None, :] * scale[:, None]
            scaler = scale
        # levels beyond the widest range (31 * 60 // scaler) are clamped (the quantiser is the
        # encoder's choice here, so a value near the limit may round past it)
        maxlev = (1860 // scaler)[:, None]
        st_ = np.where(steps == 0, 1, steps)
        a = np.abs(src.values)
        lev = np.where(a <= st_ // 2, 0, (a + st_ // 2) // st_) * np.sign(src.values)
        clamped = np.abs(lev) > maxlev
        expect = np.clip(lev, -maxlev, maxlev) * steps * src.mask
        assert np.array_equal(out.values[rel], expect)
        assert enc.report["clamps"] >= np.count_nonzero(clamped & src.mask)
        ok = ~clamped | ~src.mask
        assert (2 * np.abs(out.values[rel] - src.values * src.mask)[ok] <= steps[ok]).all()
