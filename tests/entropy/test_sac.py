"""The SAC arithmetic coder (fba-stream.md §5, §16; fba-stream-notes items 1, 11; bifs.md §5.3-5.5)."""

from __future__ import annotations

import random

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fbacodec.bits import BitReader, BitWriter
from fbacodec.entropy.sac import (MAX_FREQUENCY, Q1, Q2, Q3, TOP, Model, SacDecoder,
                                  SacEncoder)
from fbacodec.errors import BitstreamError, EncodeError, EndOfStreamError, FbaCodecError


# ---------------------------------------------------------------------------------------------
# A literal transcription of the spec's pseudo-code (list-based cum, per-bit stuffing) used as the
# oracle for the optimised implementation.

class RefModel:
    def __init__(self, n, adaptive=True):
        self.n = n
        self.adaptive = adaptive
        self.freq = [1] * n
        self.cum = [n - k for k in range(n + 1)]

    def update(self, s):
        if not self.adaptive:
            return
        n = self.n
        if self.cum[0] == MAX_FREQUENCY:
            total = 0
            for k in range(n - 1, -1, -1):
                self.freq[k] = (self.freq[k] + 1) // 2
                total += self.freq[k]
                self.cum[k] = total
            self.cum[n] = 0
        self.freq[s] += 1
        for k in range(s + 1):
            self.cum[k] += 1


def ref_encode(segments):
    """segments: list of (list of (symbol, RefModel)); returns (stuffed bits str, delivered bits
    str).  Each segment is followed by nothing (callers add their own fields)."""
    out = []
    raw = []
    zr = 0
    for seg in segments:
        low, high, pending, zr = 0, TOP, 0, 0

        def put(b):
            nonlocal zr
            if zr == 22:
                out.append("1")
                zr = 0
            out.append(str(b))
            raw.append(str(b))
            zr = 0 if b == 1 else zr + 1

        def emit(b):
            nonlocal pending
            put(b)
            while pending > 0:
                put(1 - b)
                pending -= 1

        for s, m in seg:
            width = high - low + 1
            high = low - 1 + (width * m.cum[s]) // m.cum[0]
            low = low + (width * m.cum[s + 1]) // m.cum[0]
            while True:
                if high < Q2:
                    emit(0)
                elif low >= Q2:
                    emit(1)
                    low -= Q2
                    high -= Q2
                elif low >= Q1 and high < Q3:
                    pending += 1
                    low -= Q1
                    high -= Q1
                else:
                    break
                low = 2 * low
                high = 2 * high + 1
            m.update(s)
        pending += 1
        emit(0 if low < Q1 else 1)
    return "".join(out), "".join(raw)


def encode_bits(symbols, n, adaptive):
    w = BitWriter()
    enc = SacEncoder(w)
    enc.start()
    m = Model(n, adaptive)
    for s in symbols:
        enc.encode(s, m)
    nbits = enc.flush()
    assert nbits == len(w)
    return w.to01()


def reader_of(bitstr, end=None):
    w = BitWriter()
    for c in bitstr:
        w.write_bit(int(c))
    r = BitReader(w.getvalue())
    r.end = len(bitstr) if end is None else end
    return r


# ---------------------------------------------------------------------------------------------
# §5.6 worked examples and §16

@pytest.mark.parametrize("symbols,n,adaptive,expected", [
    ([], 5, False, "01"),
    ([], 3721, True, "01"),
    ([2], 5, False, "0111"),
    ([1080], 2161, False, "0111111111111"),
    ([3, 0, 0, 1], 5, True, "01100101010"),
    ([360] * 6, 721, True, "0111111111111111011111111011111110111111101111111"),
])
def test_worked_examples_5_6(symbols, n, adaptive, expected):
    assert encode_bits(symbols, n, adaptive) == expected
    r = reader_of(expected + "1011")
    dec = SacDecoder(r)
    dec.start()
    m = Model(n, adaptive)
    assert [dec.decode(m) for _ in symbols] == symbols
    assert dec.end_segment() == len(expected)
    assert r.read(4) == 0b1011


SEC16_FIELDS = [
    "00000000000000000000000110111010", "1", "01", "1", "00011001", "0000", "0", "0", "0", "00001",
    "1", "00",                                   # group 1
    "1", "01", "1000000000000000",               # group 2: FAP 3 only
    "1", "00", "1", "00", "1", "00", "1", "00",  # groups 3-6
    "1", "00", "1", "00", "1", "00", "1", "00",  # groups 7-10
    "0", "0", "1", "1", "1", "1",
    "11001011111111111111111", "11001011111111111111111", "10011011111111111111111",
    "10011011111111111111111",
    "011101000010",          # AC segment 1: FAP3 intra symbol 1180 of 2161
    "0", "01", "0",
    "01111110001",           # AC segment 2: FAP3 inter symbol 365 of 721
    "01111", "00000000000000000000000110110001",
]
SEC16_HEX = ("00 00 01 BA B1 90 01 96 00 02 49 24 90 FC BF FF F9 7F FF E6 FF FF CD FF FF 74 22 7E 2F "
             "00 00 01 B1")


def test_section16_segments_bit_exact():
    bitstr = "".join(SEC16_FIELDS)
    assert len(bitstr) == 264
    assert bytes.fromhex(SEC16_HEX) == int(bitstr, 2).to_bytes(33, "big")
    assert encode_bits([1180], 2161, False) == "011101000010"
    # the P-plane model is fresh at the first P plane: symbol 365 of 721, adaptive
    assert encode_bits([365], 721, True) == "01111110001"


def test_section16_decode_in_stream():
    bitstr = "".join(SEC16_FIELDS)
    seg1 = bitstr.index("011101000010", 200)
    r = BitReader(bytes.fromhex(SEC16_HEX))
    r.pos = seg1
    dec = SacDecoder(r)
    dec.start()
    assert dec.decode(Model(2161, adaptive=False)) == 1180
    dec.end_segment()
    assert r.pos == seg1 + 12
    assert r.read(1) == 0          # is_intra of the P frame
    assert r.read(2) == 0b01       # fba_paramset_mask
    assert r.read(1) == 0          # skip_frames
    dec.start()
    assert dec.decode(Model(721)) == 365
    dec.end_segment()
    assert r.pos == seg1 + 12 + 4 + 11
    assert r.read(5) == 0b01111
    assert r.read(32) == 0x000001B1


# ---------------------------------------------------------------------------------------------
# Model

def test_model_initial_state_and_validation():
    m = Model(5)
    assert m.freq == [1] * 5
    assert m.cum == [5, 4, 3, 2, 1, 0]
    assert m.interval(0) == (4, 5) and m.interval(4) == (0, 1)
    with pytest.raises(ValueError):
        Model(0)
    with pytest.raises(EncodeError):
        m.interval(5)


def test_intra_model_never_updates():
    m = Model(7, adaptive=False)
    for s in (0, 3, 6, 6):
        m.update(s)
    assert m.freq == [1] * 7 and m.cum == [7 - k for k in range(8)]
    w = BitWriter()
    enc = SacEncoder(w)
    enc.start()
    for s in (1, 2, 3):
        enc.encode(s, m)
    assert m.total == 7


def test_model_update_matches_spec_and_reset():
    rng = random.Random(5)
    for n in (1, 2, 3, 5, 61, 100):
        m, ref = Model(n), RefModel(n)
        for _ in range(300):
            s = rng.randrange(n)
            m.update(s)
            ref.update(s)
            assert m.interval(s) == (ref.cum[s + 1], ref.cum[s])
        assert m.freq == ref.freq and m.cum == ref.cum and m.total == ref.cum[0]
        m.reset()
        assert m.freq == [1] * n and m.total == n


def test_rescale_synthetic():
    """Item 11: rescaling never happens on real data; drive > 16383 symbols into one model."""
    n = 61
    rng = random.Random(11)
    syms = [min(max(30 + int(rng.gauss(0, 4)), 0), n - 1) for _ in range(30000)]
    m, ref = Model(n), RefModel(n)
    rescales = 0
    for s in syms:
        if m.total == MAX_FREQUENCY:
            rescales += 1
        m.update(s)
        ref.update(s)
        assert m.total <= MAX_FREQUENCY
    assert rescales >= 2
    assert m.freq == ref.freq and m.cum == ref.cum
    # and the coder agrees with the oracle through the rescale, round trip included
    syms = syms[:17000]
    w = BitWriter()
    enc = SacEncoder(w)
    enc.start()
    mm = Model(n)
    for s in syms:
        enc.encode(s, mm)
    enc.flush()
    ref_m = RefModel(n)
    stuffed, _ = ref_encode([[(s, ref_m) for s in syms]])
    assert w.to01() == stuffed
    r = BitReader(w.getvalue())
    dec = SacDecoder(r)
    dec.start()
    md = Model(n)
    assert [dec.decode(md) for _ in syms] == syms
    assert dec.end_segment() == len(stuffed)


def test_rescale_large_alphabet_13_bits():
    """bifs.md 5.3: a 13-bit model fed 16,400 random symbols goes through the rescale."""
    n = 8192
    rng = random.Random(13)
    syms = [rng.randrange(n) for _ in range(16400)]
    w = BitWriter()
    enc = SacEncoder(w)
    enc.start()
    m = Model(n)
    for s in syms:
        enc.encode(s, m)
    enc.flush()
    assert m.total < MAX_FREQUENCY       # rescaled once at 16383
    r = BitReader(w.getvalue())
    dec = SacDecoder(r, past_end="zero")
    dec.start()
    md = Model(n)
    assert [dec.decode(md) for _ in syms] == syms
    assert md.freq == m.freq


# ---------------------------------------------------------------------------------------------
# Encoder against the oracle, round trips

segment_st = st.integers(1, 3721).flatmap(
    lambda n: st.tuples(
        st.just(n), st.booleans(),
        st.lists(st.one_of(st.integers(0, n - 1),
                           st.integers(max(0, n // 2 - 3), min(n - 1, n // 2 + 3))), max_size=40)))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(segment_st, min_size=1, max_size=4), st.integers(0, 2 ** 20 - 1), st.integers(0, 20))
def test_round_trip_segments_and_fixed_fields(segments, field, zeros):
    w = BitWriter()
    enc = SacEncoder(w)
    ends = []
    for n, adaptive, syms in segments:
        enc.start()
        m = Model(n, adaptive)
        for s in syms:
            enc.encode(s, m)
        nbits = enc.flush()
        assert nbits >= 2
        ends.append(w.pos)
        w.write(field, 20)
        w.write(0, zeros)        # zeros after the field: runs continuing past a segment
    # bit-exact against the spec's pseudo-code
    exp = []
    for n, adaptive, syms in segments:
        m = RefModel(n, adaptive)
        exp.append(ref_encode([[(s, m) for s in syms]])[0] + format(field, "020b") + "0" * zeros)
    assert w.to01() == "".join(exp)
    r = BitReader(w.getvalue())
    r.end = w.pos
    dec = SacDecoder(r)
    for (n, adaptive, syms), end in zip(segments, ends):
        dec.start()
        m = Model(n, adaptive)
        assert [dec.decode(m) for _ in syms] == syms
        assert dec.end_segment() == end
        assert r.read(20) == field
        assert r.read(zeros) == 0


def _no_stuffing(bits: str) -> str:
    """Remove the stuffing bit after each run of 22 zeros (decoder mirror of 5.3)."""
    out = []
    zr = 0
    i = 0
    while i < len(bits):
        if zr == 22:
            assert bits[i] == "1"
            i += 1
            zr = 0
            continue
        b = bits[i]
        out.append(b)
        zr = zr + 1 if b == "0" else 0
        i += 1
    return "".join(out)


def test_zero_run_stuffing_inserted_and_removed():
    # symbol n-1 owns the bottom of the interval: each costs ~log2(n) zeros
    n = 3721
    syms = [n - 1] * 5 + [0, n - 1, n - 1, n - 1]
    bits = encode_bits(syms, n, False)
    assert "0" * 23 not in bits
    stuffed = bits.count("0" * 22 + "1")
    assert stuffed >= 2
    ref_stuffed, raw = ref_encode([[(s, RefModel(n, False)) for s in syms]])
    assert bits == ref_stuffed
    assert _no_stuffing(bits) == raw and len(raw) == len(bits) - stuffed
    # the stuffing bit is exactly after 22 zeros
    i = bits.index("0" * 22)
    assert bits[i + 22] == "1"
    r = reader_of(bits + "110")
    dec = SacDecoder(r)
    dec.start()
    m = Model(n, False)
    assert [dec.decode(m) for _ in syms] == syms
    assert dec.end_segment() == len(bits)
    assert r.read(3) == 0b110


def test_put_bit_stuffing():
    w = BitWriter()
    enc = SacEncoder(w)
    enc.start()
    for _ in range(22):
        enc.put_bit(0)
    assert enc.zero_run == 22
    enc.put_bit(0)
    assert w.to01() == "0" * 22 + "1" + "0"
    assert enc.zero_run == 1
    enc.put_bit(1)
    assert enc.zero_run == 0


def test_clear_zero_run_after():
    w = BitWriter()
    enc = SacEncoder(w)
    enc.start()
    for _ in range(10):
        enc.put_bit(0)
    enc.clear_zero_run_after(3)
    for _ in range(3):
        enc.put_bit(0)
    assert enc.zero_run == 0
    for _ in range(22):
        enc.put_bit(0)
    assert w.to01() == "0" * 35          # no stuffing: the counter restarted after 13 zeros


def _segments_with_long_zero_tail(min_tail, count, seed):
    """Random short segments whose flush ends with >= min_tail zeros (rare: ~1/770 for 9)."""
    rng = random.Random(seed)
    found = []
    while len(found) < count:
        n = rng.choice((2, 3, 5, 61, 721))
        syms = [rng.randrange(n) for _ in range(rng.randint(1, 6))]
        w = BitWriter()
        enc = SacEncoder(w)
        enc.start()
        m = Model(n)
        for s in syms:
            enc.encode(s, m)
        enc.flush()
        if enc.tail_zeros >= min_tail:
            assert w.to01().endswith("1" + "0" * enc.tail_zeros)
            found.append((n, syms, w.to01(), enc.tail_zeros))
    return found


@pytest.mark.parametrize("follow", ["0" * 30, "0" * 13 + "1" + "0" * 16, "0" * 12 + "11" + "0" * 20])
def test_robust_rewind_after_long_zero_tail(follow):
    """Item 1: the look-ahead of a segment ending in >= 9 zeros followed by zeros hits the
    stuffing check (a 0 where stuffing is due, or a 1 swallowed as stuffing); the decoder must
    still land right after the segment."""
    cases = _segments_with_long_zero_tail(9, 4, seed=1)
    assert {c[3] for c in cases} != {9}        # some tails longer than 9 too
    for n, syms, bits, tail in cases:
        r = reader_of(bits + follow)
        dec = SacDecoder(r)
        dec.start()
        m = Model(n)
        assert [dec.decode(m) for _ in syms] == syms
        # the look-ahead really did hit the stuffing check (white box)
        lead = len(follow) - len(follow.lstrip("0"))
        assert bool(dec._viol or dec._stuffed) == (lead >= 22 - tail)
        assert dec.end_segment() == len(bits)
        assert r.read(len(follow)) == int(follow, 2)


def test_segment_in_last_14_bits_decodes_and_past_end_zero_mode():
    bits = encode_bits([3, 0, 0, 1], 5, True)
    for extra in ("", "1", "0" * 13):
        r = reader_of(bits + extra)
        dec = SacDecoder(r)                 # FBA: look-ahead past the end is fine
        dec.start()
        m = Model(5)
        assert [dec.decode(m) for _ in range(4)] == [3, 0, 0, 1]
        assert dec.end_segment() == len(bits)
        assert dec.skip == 14 - len(extra)
    r = reader_of(bits)
    dec = SacDecoder(r, past_end="zero")
    dec.start()
    m = Model(5)
    assert [dec.decode(m) for _ in range(4)] == [3, 0, 0, 1]
    assert dec.end_segment() == len(bits) and dec.skip == 14


def test_truncated_segment_raises_with_position():
    syms = [360, 10, 700, 360, 5] * 3
    bits = encode_bits(syms, 721, True)
    for cut in (1, 5, len(bits) - 16):
        r = reader_of(bits, end=len(bits) - cut)
        dec = SacDecoder(r)
        dec.start()
        m = Model(721)
        with pytest.raises(EndOfStreamError) as ei:
            for _ in syms:
                dec.decode(m)
            dec.end_segment()
        assert ei.value.pos == len(bits) - cut
    # BIFS mode: no error, the landing position is clamped to the end
    r = reader_of(bits, end=len(bits) - 1)
    dec = SacDecoder(r, past_end="zero")
    dec.start()
    m = Model(721)
    for _ in syms:
        dec.decode(m)
    assert dec.end_segment() == len(bits) - 1
    assert dec.skip == 15


def test_truncated_long_garbage_bounded():
    """Decoding many symbols past the end fails early rather than reading zeros forever."""
    r = reader_of("0110")
    dec = SacDecoder(r)
    dec.start()
    m = Model(3721, adaptive=False)
    with pytest.raises(EndOfStreamError):
        for _ in range(10_000):
            dec.decode(m)


def test_stuffing_violation_inside_segment():
    n = 3721
    syms = [n - 1] * 4 + [7, 1000]
    bits = encode_bits(syms, n, False)
    i = bits.index("0" * 22 + "1")
    stuff_pos = i + 22
    bad = bits[:stuff_pos] + "0" + bits[stuff_pos + 1:]
    r = reader_of(bad + "0" * 20)
    dec = SacDecoder(r)
    dec.start()
    m = Model(n, False)
    with pytest.raises(BitstreamError) as ei:
        for _ in syms:
            dec.decode(m)
        dec.end_segment()
    assert ei.value.pos == stuff_pos
    assert not isinstance(ei.value, EndOfStreamError)


def test_encode_errors_never_loop():
    w = BitWriter()
    enc = SacEncoder(w)
    enc.start()
    with pytest.raises(EncodeError):
        enc.encode(5, Model(5))
    with pytest.raises(EncodeError):
        enc.encode(-1, Model(5, adaptive=False))
    # a model whose total exceeds the coding range has symbols with empty sub-intervals
    big = Model(70000, adaptive=False)
    raised = 0
    for s in range(0, 70000, 7):
        e = SacEncoder(BitWriter())
        e.start()
        try:
            e.encode(s, big)
        except EncodeError:
            raised += 1
    assert raised > 0


@settings(max_examples=200, deadline=None)
@given(st.binary(min_size=0, max_size=40), st.integers(1, 3721), st.booleans(),
       st.sampled_from(["error", "zero"]), st.integers(0, 200))
def test_decoder_survives_random_bytes(data, n, adaptive, mode, count):
    r = BitReader(data)
    dec = SacDecoder(r, past_end=mode)
    m = Model(n, adaptive)
    try:
        dec.start()
        for _ in range(count):
            s = dec.decode(m)
            assert 0 <= s < n
        pos = dec.end_segment()
        assert 0 <= pos <= r.end
    except FbaCodecError:
        pass


def test_bifs_style_hooks_flag_bits():
    """bifs.md 5.4/5.5 intraMode 2 mechanics built from the public hooks: flag bits written with
    put_bit, read as bit 15 of the window followed by one fetch; AA leave = rewind 16."""
    w = BitWriter()
    enc = SacEncoder(w)
    enc.start()
    m = Model(4)
    enc.put_bit(0)                    # flag: predicted
    enc.encode(2, m)
    enc.flush(reset_zero_run=False)
    enc.put_bit(1)                    # flag: intra (raw bits follow)
    flag_end = w.pos
    w.write(0b101, 3)
    r = BitReader(w.getvalue())
    r.end = w.pos
    dec = SacDecoder(r, past_end="zero")
    dec.start()
    flags = []
    flags.append(dec.code >> 15)
    dec.code = ((dec.code << 1) | dec.fetch()) & 0xFFFF
    md = Model(4)
    assert dec.decode(md) == 2
    # AA restart: two fetches, then reset the registers (counter cleared after the fetches)
    for _ in range(2):
        dec.code = ((dec.code << 1) | dec.fetch()) & 0xFFFF
    dec.low, dec.high, dec.zero_run = 0, TOP, 0
    flags.append(dec.code >> 15)
    dec.code = ((dec.code << 1) | dec.fetch()) & 0xFFFF
    assert flags == [0, 1]
    assert dec.end_segment(lookahead=16) == flag_end
    assert r.read(3) == 0b101
