"""The compiled arithmetic coder (entropy/sac_core.h, reached through fba._fbacore.sac_encode /
sac_decode) against the pure-Python reference (entropy/sac.py): the same bits for the same
symbols, the same symbols and segment end for the same bits, and a refusal exactly where the
reference raises."""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fbacodec import native
from fbacodec.bits import BitReader, BitWriter
from fbacodec.entropy.sac import MAX_FREQUENCY, Model, SacDecoder, SacEncoder
from fbacodec.errors import BitstreamError, EncodeError

pytestmark = pytest.mark.skipif(
    not native.compiled_available() or bool(os.environ.get("FBACODEC_PURE")),
    reason="the compiled core is not built (or FBACODEC_PURE=1: the pure-path run of the suite)")


def core():
    with native.pure(False):
        return native.fba_core()


def py_encode(symbols, model_of, sizes, adaptive):
    w = BitWriter()
    e = SacEncoder(w)
    e.start()
    models = [Model(n, adaptive) for n in sizes]
    for s, m in zip(symbols, model_of):
        e.encode(s, models[m])
    e.flush()
    return w.getvalue(), len(w)


def py_decode(data, nbits, model_of, sizes, adaptive):
    r = BitReader(data, end=nbits)
    d = SacDecoder(r)
    d.start()
    models = [Model(n, adaptive) for n in sizes]
    out = [d.decode(models[m]) for m in model_of]
    return out, d.end_segment()


@st.composite
def segments(draw):
    sizes = draw(st.lists(st.sampled_from([1, 2, 3, 7, 8, 16, 17, 29, 121, 512, 513, 1000, 3721]) |
                          st.integers(1, 300), min_size=1, max_size=5))
    n = draw(st.integers(0, 3000))
    model_of = draw(st.lists(st.integers(0, len(sizes) - 1), min_size=n, max_size=n))
    # mostly the symbols a predictive coder sees (near the middle or 0), sometimes anything
    skew = draw(st.sampled_from(["zero", "middle", "uniform"]))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    syms = []
    for m in model_of:
        k = sizes[m]
        if skew == "zero":
            s = 0 if rng.random() < 0.97 else int(rng.integers(k))
        elif skew == "middle":
            s = min(max(k // 2 + int(rng.normal(0, 2)), 0), k - 1)
        else:
            s = int(rng.integers(k))
        syms.append(s)
    return syms, model_of, sizes, draw(st.booleans())


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.data_too_large])
@given(segments())
def test_same_bits_and_symbols_as_the_reference(seg):
    syms, model_of, sizes, adaptive = seg
    c = core()
    data, nbits = py_encode(syms, model_of, sizes, adaptive)
    assert c.sac_encode(np.array(syms, np.int32), np.array(model_of, np.int32), sizes,
                        int(adaptive)) == (data, nbits)
    out, end = c.sac_decode(data, nbits, np.array(model_of, np.int32), sizes, int(adaptive))
    assert (np.frombuffer(out, np.int32).tolist(), end) == py_decode(data, nbits, model_of,
                                                                    sizes, adaptive)


def test_rescale_and_stuffing_are_exercised():
    # one adaptive model fed far past MAX_FREQUENCY; the last symbol of a uniform model (the
    # bottom of the interval: long zero runs, so the stuffing bit after 22 zeros)
    syms = [0] * (3 * MAX_FREQUENCY)
    data, nbits = py_encode(syms, [0] * len(syms), [2], True)
    assert core().sac_encode(np.zeros(len(syms), np.int32), np.zeros(len(syms), np.int32), [2],
                             1) == (data, nbits)
    syms = [39] * 5000
    data, nbits = py_encode(syms, [0] * len(syms), [40], False)
    bits = "".join(f"{b:08b}" for b in data)[:nbits]
    assert "0" * 22 in bits                       # stuffing happened
    out, end = core().sac_decode(data, nbits, np.zeros(5000, np.int32), [40], 0)
    assert np.frombuffer(out, np.int32).tolist() == syms


@pytest.mark.parametrize("n", [16, 121, 512, 513, 2000])
def test_both_count_layouts_through_rescales(n):
    # sac_core.h keeps a small alphabet's counts cumulatively (SIMD search and update, n <= 512)
    # and a larger one's in a Fenwick tree: both, with symbols at the top end of the alphabet
    # (the last SIMD block) and in the middle, through several rescales
    rng = np.random.default_rng(n)
    k = 4 * MAX_FREQUENCY
    syms = np.where(rng.random(k) < 0.3, n - 1,
                    np.clip(np.rint(rng.normal(n / 2, 3, k)), 0, n - 1)).astype(np.int32)
    model_of = np.zeros(k, np.int32)
    data, nbits = py_encode(syms.tolist(), model_of.tolist(), [n], True)
    assert core().sac_encode(syms, model_of, [n], 1) == (data, nbits)
    out, end = core().sac_decode(data, nbits, model_of, [n], 1)
    assert (np.frombuffer(out, np.int32).tolist(), end) == py_decode(data, nbits,
                                                                    model_of.tolist(), [n], True)


def test_symbol_outside_the_alphabet_is_refused_like_the_reference():
    with pytest.raises(EncodeError):
        py_encode([5], [0], [3], True)
    assert core().sac_encode(np.array([5], np.int32), np.array([0], np.int32), [3], 1) is None


@settings(max_examples=300, deadline=None)
@given(st.binary(min_size=0, max_size=40), st.lists(st.integers(0, 3), max_size=60),
       st.booleans())
def test_garbage_decodes_the_same_or_is_refused_where_the_reference_raises(data, model_of,
                                                                          adaptive):
    sizes = [3, 16, 121, 3721]
    nbits = 8 * len(data)
    try:
        ref = py_decode(data, nbits, model_of, sizes, adaptive)
    except BitstreamError:        # (EndOfStreamError included)
        ref = None
    out = core().sac_decode(data, nbits, np.array(model_of, np.int32), sizes, int(adaptive))
    if ref is None:
        assert out is None
    else:
        assert out is not None
        assert (np.frombuffer(out[0], np.int32).tolist(), out[1]) == ref
