"""The compiled core of the predictive MF fields (``fbacodec.bifs._pmfcore``) against the
pure-Python reference (bifs.md §5): the encoder gives the same bits, segments and layout; the
decoder the same values and end position, or the same error; GPAC's vectors decode exactly on
the compiled path; a whole predictive face goes through the core (no silent fallback)."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from bitarray import bitarray
from hypothesis import HealthCheck, given, settings, strategies as st

from paths import SHARED
from fbacodec import native
from fbacodec.bits import BitReader, BitWriter
from fbacodec.errors import BitstreamError, EncodeError
from fbacodec.bifs.predictive import PmfContext, decode_predictive_mf, encode_predictive_mf

pytestmark = pytest.mark.skipif(native.pmf_core() is None,
                                reason="compiled core not built (or FBACODEC_PURE=1)")

PMF = SHARED / "vectors" / "gpac-pmf"


def contexts(nbits):
    return [PmfContext(1, nbits, 3, (-1.0,) * 3, (1.0,) * 3),      # 3 bounds, 3 models
            PmfContext(2, nbits, 2, (-1.0,) * 2, (1.0,) * 2),      # 2 bounds
            PmfContext(4, nbits, 3, (0.0,) * 3, (1.0,) * 3),       # 1 bound, 3 components
            PmfContext(13, nbits, 1, int_offset=-1)]               # integers


@st.composite
def fields(draw):
    nbits = draw(st.integers(1, 16))
    ctx = draw(st.sampled_from(contexts(nbits)))
    n = draw(st.integers(1, 250))
    top = (1 << nbits) - 1
    kind = draw(st.sampled_from(["walk", "constant", "rare", "wide"]))
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    shape = (n, ctx.ncomp)
    if kind == "walk":
        d = rng.integers(-3, 4, shape)
    elif kind == "constant":
        d = np.full(shape, draw(st.integers(-2, 2)))
    elif kind == "rare":                  # a skewed model, then its rarest symbol: zero runs
        d = np.zeros(shape, dtype=np.int64)
        d[rng.integers(0, n, 3)] = top // 2
    else:
        d = rng.integers(-top, top + 1, shape)
    codes = np.clip(top // 2 + np.cumsum(d, axis=0), 0, top)
    return ctx, codes


def encode_both(codes, ctx, mode, **kw):
    out = []
    for pure in (False, True):
        with native.pure(pure):
            w = BitWriter()
            try:
                res = encode_predictive_mf(w, codes, ctx, mode, **kw)
            except EncodeError as e:
                out.append(("error", str(e)))
                continue
            out.append((w.bits.to01(), res))
    return out


def decode_both(bits, ctx, start=0):
    out = []
    for pure in (False, True):
        with native.pure(pure):
            r = BitReader(bitarray(bits), start, what="test")
            try:
                out.append((decode_predictive_mf(r, ctx), r.pos))
            except BitstreamError as e:
                out.append((type(e).__name__, str(e), e.pos))
    return out


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fields(), st.sampled_from([None, 0, 2]), st.data())
def test_compiled_and_pure_same_bits_and_values(fc, mode, data):
    ctx, codes = fc
    n = len(codes)
    kw = {}
    if mode == 2:
        kw["intra_at"] = sorted(set(data.draw(st.lists(st.integers(1, max(1, n - 1)),
                                                       max_size=12))))
    compiled, pure = encode_both(codes, ctx, mode, **kw)
    assert compiled == pure
    if compiled[0] == "error" or compiled[1] is None:
        return
    bits = bitarray(compiled[0])
    trailing = bitarray(data.draw(st.lists(st.booleans(), max_size=40)))
    a, b = decode_both(bits + trailing, ctx)
    assert a == b
    # damaged data: the same values, or the same positioned error, on both paths
    for _ in range(3):
        bad = bits + trailing
        k = data.draw(st.integers(0, len(bad) - 1))
        bad[k] = not bad[k]
        a, b = decode_both(bad, ctx)
        assert a == b
    # cut short: the compiled path hands the field back, the errors are the reference's
    cut = data.draw(st.integers(0, len(bits)))
    a, b = decode_both(bits[:cut], ctx)
    assert a == b


@pytest.mark.parametrize("name,idx", [("pmf_fdp_small", 0), ("pmf_fdp_small", 1),
                                      ("pmf_face_mesh", 0), ("pmf_face_mesh", 1),
                                      ("pmf_body_2000", 0), ("pmf_body_2000", 1)])
def test_gpac_vectors_on_the_compiled_path(name, idx):
    j, a = PMF / f"{name}.json", PMF / f"{name}.au0.bifs"
    if not j.exists() or not a.exists():
        pytest.skip(f"vector {name} not available under {PMF}")
    f = json.loads(j.read_text())["pmf_fields"][idx]
    n = f["ncomp"]
    ctx = (PmfContext(f["Q"], f["N"], n, tuple(f["bmin"][:n]), tuple(f["bmax"][:n]))
           if f["ioff"] is None else PmfContext(f["Q"], f["N"], n, int_offset=f["ioff"]))
    want = ([tuple(x) for x in f["expect"]] if n > 1 else
            [x[0] if isinstance(x, list) else x for x in f["expect"]])
    data = a.read_bytes()
    for pure in (False, True):
        with native.pure(pure):
            r = BitReader(data, f["start_bit"], what=name)
            assert decode_predictive_mf(r, ctx) == want
            assert r.pos == f["end_bit"]


class _Counting:
    """Wraps the core: how many calls it answered (not handed back to the reference)."""

    def __init__(self, core):
        self.core = core
        self.answered = {"pmf_encode": 0, "pmf_decode": 0}
        self.calls = dict(self.answered)

    def __getattr__(self, name):
        fn = getattr(self.core, name)

        def call(*args):
            out = fn(*args)
            self.calls[name] += 1
            self.answered[name] += out is not None
            return out
        return call


def test_predictive_face_goes_through_the_core(monkeypatch):
    from fbacodec.bifs.codec import decode_stream, encode_stream
    from fbacodec.models import synthetic_face
    from fbacodec.scene.compare import scenes_equal
    stream = synthetic_face(400, quantised=True, pmf_layout=True)
    counting = _Counting(native.pmf_core())
    monkeypatch.setitem(native._modules, "fbacodec.bifs._pmfcore", counting)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        es = encode_stream(stream, predictive=True)
        dec = decode_stream(es)
        with native.pure():
            es_pure = encode_stream(stream, predictive=True)
            dec_pure = decode_stream(es)
    assert es.payloads == es_pure.payloads
    assert scenes_equal(dec, dec_pure)
    assert counting.calls["pmf_encode"] >= 5 and counting.calls["pmf_decode"] >= 5
    assert counting.answered == counting.calls
