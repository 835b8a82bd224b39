"""FBA stream syntax: the §16 worked example bit for bit, the notes items, bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from bitarray import bitarray
from hypothesis import HealthCheck, given, settings, strategies as st

from fbacodec.animation import Animation, BapTrack, FapTrack
from fbacodec.bits import BitReader
from fbacodec.errors import BitstreamError, EndOfStreamError, FormatWarning, UnsupportedError
from fbacodec.fba import FbaEncoderOptions, decode_fba, encode_fba
from fbacodec.fba import quant as Qm
from fbacodec.fba.syntax import (BAP_LAYOUT, FAP_LAYOUT, read_plane_header, skip_chunks,
                                 encode_frame_rate, decode_frame_rate)

from fba_checks import REALDATA, bap_steps, check_bits, check_track, fap_steps, peek_codes

SPEC16_HEX = ("00 00 01 BA B1 90 01 96 00 02 49 24 90 FC BF FF F9 7F FF E6 FF FF CD FF FF 74 22 "
              "7E 2F 00 00 01 B1")
SPEC16 = bytes.fromhex(SPEC16_HEX)
SPEC16_BITS = "".join("""
00000000000000000000000110111010 1 01 1 00011001 0000 0 0 0 00001
1 00 1 01 1000000000000000 1 00 1 00 1 00 1 00 1 00 1 00 1 00 1 00 0 0 1 1 1 1
11001011111111111111111 11001011111111111111111 10011011111111111111111 10011011111111111111111
011101000010 0 01 0 01111110001 01111 00000000000000000000000110110001""".split())


def open_jaw(values, fps=25.0, frames=None):
    n = len(values)
    t = FapTrack.empty(n, fps)
    if frames is not None:
        t.frame_numbers = np.asarray(frames, dtype=np.int64)
    t.mask[:, 2] = True
    t.values[:, 2] = values
    return t


def flip(data: bytes, *positions) -> bytes:
    b = bitarray(endian="big")
    b.frombytes(data)
    for p in positions:
        b[p] ^= 1
    return b.tobytes()


def set_bits(data: bytes, pos: int, bits: str) -> bytes:
    b = bitarray(endian="big")
    b.frombytes(data)
    b[pos:pos + len(bits)] = bitarray(bits)
    return b.tobytes()


# -- §16 -------------------------------------------------------------------------------------

def test_spec16_bits_are_the_bytes():
    assert len(SPEC16_BITS) == 264
    assert bitarray(SPEC16_BITS).tobytes() == SPEC16


def test_spec16_encode_bit_for_bit():
    # §16 sends the §6.3 default tables (t = 18/18/6/6 for open_jaw): the naive mode
    enc = encode_fba(Animation(face=open_jaw([400, 420])), FbaEncoderOptions(ranges="default"))
    assert enc.data == SPEC16
    assert enc.report["bits"] == 264 and enc.report["planes"] == 2


def test_spec16_decode():
    dec = decode_fba(SPEC16)
    face = dec.animation.face
    assert face.values[:, 2].tolist() == [400, 420]
    assert face.mask.sum(axis=1).tolist() == [1, 1] and face.mask[:, 2].all()
    assert dec.frame_rate == 25.0
    p0, p1 = dec.planes
    assert (p0.is_intra, p1.is_intra, p0.fap_quant) == (True, False, 1)
    assert (p0.start_bit, p0.end_bit, p1.end_bit) == (32, 212, 227)
    assert p0.bits == {"header": 19, "fap_header": 149, "fap_group_2": 12}
    assert p1.bits == {"header": 4, "fap_group_2": 11}
    assert dec.container_bits == {"object_start_code": 32, "plane_start_codes": 0,
                                  "final_stuffing": 5, "end_code": 32, "padding": 0}
    check_bits(dec, SPEC16)


def test_tight_ranges_beat_the_example():
    enc = encode_fba(Animation(face=open_jaw([400, 420])))
    dec = decode_fba(enc.data)
    assert dec.animation.face.values[:, 2].tolist() == [400, 420]
    assert len(enc.data) < len(SPEC16)


# -- syntax units ----------------------------------------------------------------------------

def test_skip_chunks_rule():
    assert skip_chunks(0) == [0] and skip_chunks(14) == [14]
    assert skip_chunks(15) == [15, 0] and skip_chunks(31) == [15, 15, 1]


def test_frame_rate_fields():
    assert encode_frame_rate(25.0) == (25, 0, 0)
    assert encode_frame_rate(12.5) == (12, 8, 0)
    assert encode_frame_rate(30000 / 1001) == (30, 0, 1)
    assert decode_frame_rate(30, 0, 1) == pytest.approx(29.97002997)     # not visage's 1000/1001 = 0
    assert decode_frame_rate(23, 15, 0) == 23.9375


def test_layouts():
    assert [len(g) for g in FAP_LAYOUT.groups] == [2, 16, 12, 8, 4, 5, 3, 10, 4, 4]
    assert [len(g) for g in BAP_LAYOUT.groups] == [3, 4, 4, 6, 6, 5, 5, 7, 7, 12, 15, 18, 18, 12,
                                                   16, 16, 13, 13, 6, 22, 22, 22, 22, 22]
    assert BAP_LAYOUT.groups[1] == (3, 5, 9, 13)            # BAP 4, 6, 10, 14
    assert sum((len(g) + 3) // 4 for g in FAP_LAYOUT.table_groups) == 18
    assert sum((len(g) + 3) // 4 for g in BAP_LAYOUT.table_groups) == 83


def test_quantiser_units():
    assert [Qm.quant(x, 4) for x in (-7, -6, -3, -2, 0, 2, 3, 6, 7)] == [-2, -2, -1, 0, 0, 0, 1, 2, 2]
    assert Qm.quant(5, 0) == 5 and Qm.dequant(-3, 4) == -12
    assert Qm.FAP_DEFAULT_T[62] == (12, 3)                  # raise_nose 680 -> 720
    assert Qm.t_for_max(100, 1) == 2 and Qm.range_from_t(2, 1) == 120
    assert Qm.t_for_min(-61, 3) == 4 and Qm.range_from_t(4, 3) == 80
    assert Qm.ve_blend_range(1) == 63 and Qm.ve_blend_range(2) == 32 and Qm.ve_blend_range(31) == 2
    assert Qm.tdiv(-7, 2) == -3


# -- notes items -----------------------------------------------------------------------------

def test_note2_aligned_start_code_inside_planes_does_not_end_the_object():
    # after a plane: legal stuffing + a start code other than 0x1B1/0x1BB is *not* an end
    enc = encode_fba(Animation(face=open_jaw([400])))
    dec = decode_fba(enc.data)
    end = dec.planes[-1].end_bit
    tail = bitarray(endian="big")
    tail.frombytes(enc.data)
    del tail[end:]
    k = 8 - end % 8
    tail.extend("0" + "1" * (k - 1))
    tail.frombytes(bytes.fromhex("000001B6"))
    # the bits after the stuffing are parsed as a plane (a paramset change is only a warning),
    # and that "plane" is not a valid one
    with pytest.raises(BitstreamError), pytest.warns(FormatWarning, match="fba_paramset_mask"):
        decode_fba(tail.tobytes())
    # the same with 0x1B1 ends cleanly
    tail[-8:] = bitarray("10110001")
    assert decode_fba(tail.tobytes()).animation.face.nframes == 1


@pytest.mark.parametrize("plane_start_codes", [False, True])
def test_note2_end_detection_only_after_stuffing(plane_start_codes):
    # a long random-ish track: any byte-aligned 0x000001 inside planes must not stop decoding
    rng = np.random.default_rng(7)
    vals = np.cumsum(rng.integers(-8, 9, 300)) * 4
    enc = encode_fba(Animation(face=open_jaw(vals)),
                     FbaEncoderOptions(intra_period=20, plane_start_codes=plane_start_codes))
    dec = decode_fba(enc.data)
    assert dec.animation.face.nframes == 300
    if plane_start_codes:
        assert dec.container_bits["plane_start_codes"] == 32 * 15 + 8   # + 0x7F before the first
    check_bits(dec, enc.data)


def test_note3_short_final_plane_is_protected():
    # equal frames coded anyway (skip=False): tight inter ranges of one symbol, so a P plane is
    # 4 header bits + a 2-bit segment.  Whether the final one fits before its byte boundary
    # depends on where it starts: the encoder protects exactly those that do.
    protected = 0
    for n in range(30, 46):
        enc = encode_fba(Animation(face=open_jaw([400] * n)), FbaEncoderOptions(skip=False))
        dec = decode_fba(enc.data)
        last = dec.planes[-1]
        room = 8 - last.start_bit % 8
        assert dec.animation.face.values[:, 2].tolist() == [400] * n
        if enc.report["short_final_plane_protected"]:
            protected += 1
            assert last.skip == 0 and last.bits["header"] == 3 + 1 + 4   # skip_frames=1 + 0000
            assert 6 < room
        else:
            assert last.bits["header"] == 4 and 6 >= room
        # a decoder peeking from the plane start to the next byte boundary cannot skip it
        assert last.end_bit >= last.start_bit + room
    assert 0 < protected < 16


def _note4_track(n=12):
    # FAP 3 beyond its default intra range (1080 levels) and FAP 14 below its default (-600):
    # both intra tables must be sent; FAP 4 is masked and always 0 (tight t would be 0/0)
    t = FapTrack.empty(n, 25.0)
    t.mask[:, [2, 3, 13]] = True
    t.values[:, 2] = 5000 + (np.arange(n) % 2) * 40
    t.values[:, 13] = -700
    return t


def test_note4_fap4_never_zero_zero_and_both_readings_agree():
    t = _note4_track()
    enc = encode_fba(Animation(face=t), FbaEncoderOptions(intra_period=2))
    a = decode_fba(enc.data).animation.face
    b = decode_fba(enc.data, default_ranges="visage").animation.face
    assert a.equals(b)
    check_track(t, a, fap_steps(1))
    # the FAP 4 intra t numbers: read the first intra plane's i_new_max / i_new_min tables
    r = BitReader(enc.data)
    r.seek(32)
    read_plane_header(r)
    from fbacodec.fba.syntax import read_group_masks, read_minmax_table
    r.read(5)
    mask, _ = read_group_masks(r, FAP_LAYOUT)
    r.read(2)
    flags = r.read(4)
    assert flags & 0b1100 == 0b1100
    tmax = [None] * 68
    tmin = [None] * 68
    read_minmax_table(r, FAP_LAYOUT, mask, tmax)
    read_minmax_table(r, FAP_LAYOUT, mask, tmin)
    assert (tmax[3], tmin[3]) == (1, 0)
    # later intra planes omit tables that did not change
    intra_sizes = [p.bits["fap_header"] for p in decode_fba(enc.data).planes if p.is_intra]
    assert intra_sizes[1] < intra_sizes[0]


def test_note4_visage_reading_differs_without_the_rule():
    # a stream *we* craft with FAP 4 at t = 0/0 and an omitted table: the two readings differ,
    # which is why the encoder never sends it
    t = _note4_track(4)
    import fbacodec.fba.encoder as E
    orig = E._Encoder._wanted_t

    def no_rule(self, src, layout, mask, coded):
        out = orig(self, src, layout, mask, coded)
        if layout is FAP_LAYOUT and mask[3]:
            out[0][3] = 0
        return out
    E._Encoder._wanted_t = no_rule
    try:
        enc = encode_fba(Animation(face=t), FbaEncoderOptions(intra_period=2))
    finally:
        E._Encoder._wanted_t = orig
    a = decode_fba(enc.data).animation.face
    check_track(t, a, fap_steps(1))
    try:
        b = decode_fba(enc.data, default_ranges="visage").animation.face
    except BitstreamError:
        return
    assert not a.equals(b)


@pytest.mark.skipif(not REALDATA.exists(), reason="real data not found")
def test_note5_standard_bap_table_cannot_carry_real_data():
    from fbacodec.formats.bapfile import read_bap
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        src = read_bap(sorted(REALDATA.glob("bap/*.bap"))[0])
    big = np.abs(src.values).max()
    assert big > 64 * 1860           # beyond what BQP 64 can reach
    std = encode_fba(Animation(body=src), FbaEncoderOptions(bap_step_table="standard"))
    act = encode_fba(Animation(body=src))
    assert std.report["clamps"] > 0 and act.report["clamps"] == 0


def test_note6_skip_semantics():
    # identical frames fold into the plane before them; gaps are skip counts; trailing frames
    # fold into the last plane
    t = open_jaw([400, 400, 400, 440, 480, 480], frames=[0, 1, 2, 3, 7, 8])
    enc = encode_fba(Animation(face=t))
    dec = decode_fba(enc.data)
    assert [(p.frame, p.skip) for p in dec.planes] == [(0, 2), (3, 3), (7, 1)]
    assert dec.animation.face.values[:, 2].tolist() == [400, 400, 400, 440, 440, 440, 440, 480,
                                                        480]
    assert enc.report["skipped_frames"] == 6
    naive = decode_fba(encode_fba(Animation(face=t), FbaEncoderOptions(skip=False)).data)
    assert [(p.frame, p.skip) for p in naive.planes] == [(0, 0), (1, 0), (2, 0), (3, 3), (7, 0),
                                                          (8, 0)]


def test_note6_long_gap_uses_15_chunks():
    t = open_jaw([400, 480], frames=[0, 31])
    dec = decode_fba(encode_fba(Animation(face=t)).data)
    assert dec.planes[0].skip == 30 and dec.planes[0].bits["header"] == 19 + 12
    assert dec.animation.face.nframes == 32


def test_note7_wrap_forces_an_intra_plane():
    b = BapTrack.empty(3, 25.0)
    b.mask[:, 183] = True                        # HumanoidRoot_rt_body_turn, BQP 170
    b.values[:, 183] = [-314000, 314000, 313000]
    enc = encode_fba(Animation(body=b))
    assert enc.report["forced_intra"] == 1 and enc.report["clamps"] == 0
    dec = decode_fba(enc.data)
    assert [p.is_intra for p in dec.planes] == [True, True, False]
    check_track(b, dec.animation.body, bap_steps(1))


def test_note8_default_ranges_widen_instead_of_aborting():
    t = open_jaw([7000, -7000, 7400])            # open_jaw default range 1080 levels = 4320
    enc = encode_fba(Animation(face=t), FbaEncoderOptions(ranges="default"))
    dec = decode_fba(enc.data)
    check_track(t, dec.animation.face, fap_steps(1))
    assert enc.report["forced_intra"] == 2       # differences of 14000 exceed even t = 31


def test_note9_paramset_zero_is_an_error():
    data = set_bits(SPEC16, 33, "00")
    with pytest.raises(BitstreamError) as e:
        decode_fba(data)
    assert e.value.pos == 33


def test_note11_rescaling_at_16383():
    # an inter model of 3 symbols reaches the 16383 total after 16380 P planes
    n = 16400
    vals = (np.arange(n) % 2) * 31               # FAP 14 (QP 1) at fap_quant 31: diffs +-1
    t = FapTrack.empty(n, 25.0)
    t.mask[:, 13] = True
    t.values[:, 13] = vals
    enc = encode_fba(Animation(face=t), FbaEncoderOptions(fap_quant=31, record_symbols=True))
    inter = [s for s in enc.symbols if not s[3]]
    assert len(inter) == n - 1 and inter[0][1] == 3
    dec = decode_fba(enc.data)
    assert np.array_equal(dec.animation.face.values[:, 13], vals)


def test_note12_frame_rate_zero_is_ignored_with_a_warning():
    data = set_bits(SPEC16, 36, "00000000")
    with pytest.warns(FormatWarning, match="frame rate 0"):
        dec = decode_fba(data)
    assert dec.frame_rate == 30.0


def test_note12_wrong_marker_is_a_warning_or_strict_error():
    data = flip(SPEC16, 56)                      # marker of FAP group 1
    with pytest.warns(FormatWarning, match="marker"):
        assert decode_fba(data).animation.face.values[:, 2].tolist() == [400, 420]
    with pytest.raises(BitstreamError) as e:
        decode_fba(data, strict=True)
    assert e.value.pos == 56


def test_note12_dct_coding_type_is_unsupported():
    data = flip(SPEC16, 103)
    with pytest.raises(UnsupportedError, match=r"DCT coding \(coding_type 1\) is not supported") as e:
        decode_fba(data)
    assert e.value.pos == 103


def test_note12_bap_mask_type_2_is_an_error():
    b = BapTrack.empty(1, 25.0)
    b.mask[:, 0] = True
    enc = encode_fba(Animation(body=b))
    data = set_bits(enc.data, 57, "10")
    with pytest.raises(BitstreamError, match="bap_mask_type") as e:
        decode_fba(data)
    assert e.value.pos == 57


def test_note12_legacy_start_codes_and_time_code():
    data = bytes.fromhex("00000101") + SPEC16[4:]
    assert decode_fba(data).animation.face.values[:, 2].tolist() == [400, 420]
    # a time code (is_time_code = 1, 01:02:03) applies to its own plane only
    b = bitarray(SPEC16_BITS[:227])
    b[49:50] = bitarray("1" + "00001" + "000010" + "1" + "000011")
    k = 8 - len(b) % 8
    b.extend("0" + "1" * (k - 1) + "00000000000000000000000110110001")
    dec = decode_fba(b.tobytes())
    assert dec.planes[0].time_code == (1, 2, 3) and dec.planes[1].time_code is None
    assert dec.animation.face.values[:, 2].tolist() == [400, 420]


def test_p_plane_before_intra_is_an_error():
    with pytest.raises(BitstreamError, match="before any intra"):
        decode_fba(bytes.fromhex("000001BA") + bitarray("0010" + "01" + "0111").tobytes())


def test_bits_add_up_for_face_and_body():
    t = open_jaw([400, 420, 380])
    t.mask[:, 0] = True
    t.viseme[:] = [[3, 4, 40, 1], [3, 5, 42, 0], [3, 5, 42, 0]]
    b = BapTrack.empty(3, 25.0)
    b.mask[:, [0, 40, 200]] = True
    b.values[:, 0] = [1000, 2000, 3000]
    b.values[:, 40] = [1000, -2000, 3000]
    b.values[:, 200] = [10, 20, 35]
    enc = encode_fba(Animation(face=t, body=b), FbaEncoderOptions(plane_start_codes=True))
    dec = decode_fba(enc.data)
    check_bits(dec, enc.data)
    keys = set().union(*(p.bits for p in dec.planes))
    assert {"header", "fap_header", "fap_group_1", "fap_group_2", "bap_header", "bap_group_1",
            "bap_group_9", "bap_group_20"} <= keys
    assert dec.animation.face.viseme.tolist() == t.viseme.tolist()


# -- kbps ------------------------------------------------------------------------------------

def test_kbps_target_picks_the_smallest_quantiser_that_meets_it():
    rng = np.random.default_rng(3)
    vals = np.cumsum(rng.integers(-40, 41, 100)) * 4
    t = FapTrack.empty(100, 25.0)
    t.mask[:, 2:20] = True
    t.values[:, 2:20] = vals[:, None] // np.arange(1, 19)[None, :]
    rates = {q: encode_fba(Animation(face=t), FbaEncoderOptions(fap_quant=q)).report["kbps"]
             for q in (1, 2, 3, 4, 31)}
    target = (rates[2] + rates[3]) / 2
    enc = encode_fba(Animation(face=t), FbaEncoderOptions(kbps=target))
    assert enc.report["quantisers"] == [(0, 3, None)]
    assert enc.report["kbps"] <= target and enc.report["kbps_met"]
    hopeless = encode_fba(Animation(face=t), FbaEncoderOptions(kbps=0.01))
    assert hopeless.report["quantisers"] == [(0, 31, None)] and not hopeless.report["kbps_met"]


# -- bad input -------------------------------------------------------------------------------

def _demo_stream():
    rng = np.random.default_rng(5)
    t = FapTrack.empty(20, 25.0)
    t.mask[:, [0, 1, 2, 3, 18, 47]] = True
    t.values[:, [2, 3, 18, 47]] = np.cumsum(rng.integers(-30, 31, (20, 4)), axis=0) * [4, 2, 1, 170]
    t.viseme[:] = [5, 6, 30, 0]
    t.expression[:] = [1, 40, 2, 20, 0, 1]
    b = BapTrack.empty(20, 25.0)
    b.mask[:, :6] = True
    b.values[:, :6] = np.cumsum(rng.integers(-900, 901, (20, 6)), axis=0)
    return encode_fba(Animation(face=t, body=b), FbaEncoderOptions(intra_period=8)).data


def test_every_truncation_gives_a_positioned_error():
    data = _demo_stream()
    full = decode_fba(data)
    ends = {p.end_bit for p in full.planes}
    for n in range(len(data) - 4):
        with pytest.raises(BitstreamError) as e:
            decode_fba(data[:n], strict=True)
        assert e.value.pos is not None
        try:
            with warnings.catch_warnings(record=True) as w:
                warnings.simplefilter("always")
                dec = decode_fba(data[:n])
        except BitstreamError as e:
            assert e.pos is not None
        else:                        # cut at a plane boundary: a shorter stream, with a warning
            assert any("no end code" in str(x.message) for x in w)
            assert dec.planes[-1].end_bit in ends and dec.planes[-1].end_bit > 8 * n - 8
            nf = dec.animation.face.nframes
            assert np.array_equal(dec.animation.face.values, full.animation.face.values[:nf])


def test_cut_mid_plane_is_end_of_stream():
    data = _demo_stream()
    dec = decode_fba(data)
    p = dec.planes[5]
    cut = (p.start_bit + p.end_bit) // 16
    with pytest.raises(EndOfStreamError) as e:
        decode_fba(data[:cut])
    assert e.value.pos is not None and e.value.pos <= 8 * cut


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=300), st.booleans())
def test_random_bytes_never_crash(data, with_start_code):
    if with_start_code:
        data = bytes.fromhex("000001BA") + data
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            decode_fba(data)
        except BitstreamError as e:
            assert e.pos is not None


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_bit_flips_never_crash(d):
    data = _STREAM
    pos = d.draw(st.lists(st.integers(32, 8 * len(data) - 1), min_size=1, max_size=4))
    bad = flip(data, *pos)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            decode_fba(bad)
        except BitstreamError as e:
            assert e.pos is not None


_STREAM = _demo_stream()


@pytest.mark.skipif(not (REALDATA / "fap" / "vreng_eyes_v20.fap").exists(),
                    reason="real data not found")
def test_note1_zero_run_across_a_segment_boundary():
    # vreng eyes at fap_quant 1: the FAP segment of the plane at frame 26 ends in 15 zeros (a
    # long-pending flush); a BAP segment whose first symbol is the bottom of a 1861-symbol
    # alphabet follows with 11 zeros.  The 14-bit look-ahead of the FAP segment thus runs into a
    # zero run of 26 > 22: a decoder that treats the look-ahead as stuffed data fails here; the
    # robust rewind (land after the (N-14)-th bit) decodes it.
    from fbacodec.formats.fapfile import read_fap
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        face = read_fap(REALDATA / "fap" / "vreng_eyes_v20.fap")
    body = BapTrack.empty(face.nframes, face.frame_rate)
    body.frame_numbers = face.frame_numbers.copy()
    body.mask[:, 186] = True                          # extension BAP 187, BQP 1
    rel = face.frame_numbers - face.frame_numbers[0]
    body.values[rel >= 26, 186] = 1860
    enc = encode_fba(Animation(face=face, body=body))
    dec = decode_fba(enc.data)
    p = next(p for p in dec.planes if p.frame == 26)
    fap_bits = sum(v for k, v in p.bits.items() if k.startswith("fap_"))
    boundary = p.start_bit + p.bits["header"] + fap_bits
    bits = bitarray(endian="big")
    bits.frombytes(enc.data)
    s = bits.to01()
    assert s[boundary - 15:boundary + 11] == "0" * 26 and s[boundary - 16] == "1"
    check_track(face, dec.animation.face, fap_steps(1))
    check_track(body, dec.animation.body, bap_steps(1))


def test_clamps_are_counted_and_reconstructed_at_the_limit():
    # fap_quant 0 is lossless but the widest range is 1860 levels (= values for QP 1)
    t = FapTrack.empty(3, 25.0)
    t.mask[:, 13] = True                      # thrust_jaw, QP 1
    t.values[:, 13] = [100, 2500, -3000]
    enc = encode_fba(Animation(face=t), FbaEncoderOptions(fap_quant=0))
    assert enc.report["clamps"] == 2
    assert decode_fba(enc.data).animation.face.values[:, 13].tolist() == [100, 1860, -1860]
    assert enc.report["forced_intra"] == 1    # 1860 -> -1860 is a difference of 3720 levels


def test_unknown_frame_rate_is_not_sent():
    t = open_jaw([400, 420], fps=0.0)
    enc = encode_fba(Animation(face=t))
    assert enc.report["warnings"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        dec = decode_fba(enc.data)
    assert dec.frame_rate == 30.0 and dec.planes[0].bits["header"] == 3 + 1 + 1 + 1


def test_note3_decoder_keeps_an_unprotected_short_final_plane():
    # rebuild a protected stream without the protection: our decoder checks the stuffing
    # pattern instead of peeking, so the short final plane is not lost
    for n in range(30, 46):
        enc = encode_fba(Animation(face=open_jaw([400] * n)), FbaEncoderOptions(skip=False))
        if enc.report["short_final_plane_protected"]:
            break
    dec = decode_fba(enc.data)
    last = dec.planes[-1]
    b = bitarray(endian="big")
    b.frombytes(enc.data)
    s = b.to01()
    plane = s[last.start_bit:last.end_bit]
    assert plane[:8] == "00110000"
    bare = s[:last.start_bit] + "0010" + plane[8:]
    k = 8 - len(bare) % 8
    bare += "0" + "1" * (k - 1) + "00000000000000000000000110110001"
    assert len(plane) - 4 < 8 - last.start_bit % 8           # it is short
    out = decode_fba(bitarray(bare).tobytes())
    assert out.animation.face.nframes == n and len(out.planes) == n


def test_garbage_skip_counts_are_bounded():
    # one intra plane, then P planes that each skip 15 * 20 frames: max_frames stops it
    head = bitarray(SPEC16_BITS[:212])                       # §16 intra plane
    # the §16 P plane with skip_frames = 1 and chunks 15 x 20, 0 (300 frames)
    data = head + bitarray("0011" + "1111" * 20 + "0000") + bitarray(SPEC16_BITS[216:227])
    k = 8 - len(data) % 8
    data.extend("0" + "1" * (k - 1) + "00000000000000000000000110110001")
    assert decode_fba(data.tobytes()).animation.face.nframes == 302
    with pytest.raises(BitstreamError, match="max_frames") as e:
        decode_fba(data.tobytes(), max_frames=100)
    assert e.value.pos == 212


@pytest.mark.skipif(not (REALDATA / "fap" / "vreng_eyes_v20.fap").exists(),
                    reason="real data not found")
def test_note2_encoder_inserts_a_plane_start_code_before_a_start_code_look_alike(monkeypatch):
    # vreng eyes at fap_quant 13 with intra period 3: one plane boundary has 0x000001Bx at the
    # next byte boundary inside the following plane
    from fbacodec.formats.fapfile import read_fap
    import fbacodec.fba.encoder as E
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        src = read_fap(REALDATA / "fap" / "vreng_eyes_v20.fap")
    opt = FbaEncoderOptions(fap_quant=13, intra_period=3)
    enc = encode_fba(Animation(face=src), opt)
    assert enc.report["start_codes_inserted"] == 1
    dec = decode_fba(enc.data)
    assert peek_codes(enc.data, dec.planes) == []
    assert dec.container_bits["plane_start_codes"] == 32
    check_track(src, dec.animation.face, fap_steps(13))
    # the same stream without the protection has the look-alike
    monkeypatch.setattr(E, "_CODES_AFTER_A_PLANE", ())
    bare = encode_fba(Animation(face=src), opt)
    assert len(bare.data) < len(enc.data)
    bdec = decode_fba(bare.data)
    assert len(peek_codes(bare.data, bdec.planes)) >= 1   # (2 here: the insertion also
    # shifts the alignment of everything after it)


def test_paramset_change_warns_and_the_missing_part_holds():
    # a face+body stream whose last P plane is rewritten as face only: the body holds its last
    # frame (and the change is warned about)
    t = open_jaw([400, 420, 440])
    b = BapTrack.empty(3, 25.0)
    b.mask[:, 0] = True
    b.values[:, 0] = [1700, 3400, 3400]
    enc = encode_fba(Animation(face=t, body=b), FbaEncoderOptions(skip=False))
    dec = decode_fba(enc.data)
    last = dec.planes[-1]
    bits = bitarray(endian="big")
    bits.frombytes(enc.data)
    s = bits.to01()
    # rewrite the last P plane as face only: header 0 01 0 + its FAP segment, BAP segment dropped
    fap_len = last.bits["fap_group_2"]
    plane = "0010" + s[last.start_bit + 4:last.start_bit + 4 + fap_len]
    new = s[:last.start_bit] + plane
    k = 8 - len(new) % 8
    new += "0" + "1" * (k - 1) + "00000000000000000000000110110001"
    with pytest.warns(FormatWarning, match="fba_paramset_mask changes"):
        out = decode_fba(bitarray(new).tobytes())
    assert out.animation.face.values[:, 2].tolist() == [400, 420, 440]
    assert out.animation.body.values[:, 0].tolist() == [1700, 3400, 3400]
    assert out.animation.body.mask[:, 0].all()
