"""Hostile input for every decoder and reader: only FbaCodecError escapes, in bounded time/memory.

For each entry point (FBA stream, BIFSConfig, BIFS access units, .bifs container, NHNT, BT text,
scene JSON, .fap/.bap/frames JSON): truncation at every position of real inputs (the project's
test vectors and GPAC's), seeded bit flips, random bytes (hypothesis), and crafted cases whose
counts claim far more than the input holds.  Each case must end within ``CASE_SECONDS``; crafted
cases are also run under tracemalloc and must stay below ``PEAK_BYTES``.  The helpers (``survive``,
``bounded``, ``flips``) are the fuzzing harness's (tests/fuzz/harness.py).
"""

from __future__ import annotations

from paths import ROOT, SHARED
import json
import random
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from bitarray import bitarray
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fbacodec.containers.stream import EncodedStream
from fbacodec.animation import Animation, FapTrack
from fbacodec.bifs import (BifsDecoder, BifsEncoder, config_for_stream, decode_bifs_config,
                           decode_stream)
from fbacodec.containers.bifsfile import read_bifs_file, write_bifs_file
from fbacodec.containers.nhnt import parse_nhnt
from fbacodec.scene.files import read_bifs_stream
from fbacodec.scene.bt import read_bt
from fbacodec.bifs.predictive import PmfContext, decode_predictive_mf
from fbacodec.scene.model import AccessUnit, BifsConfig, BifsStream, Node, SceneReplace
from fbacodec.scene.scenejson import scene_from_json, scene_to_json
from fbacodec.bits import BitReader, BitWriter
from fbacodec.errors import (BitstreamError, EncodeError, EndOfStreamError, FormatWarning, ParseError)
from fbacodec.fba import decode_fba, encode_fba
from fbacodec.fba.syntax import read_plane_header
from fbacodec.formats import parse_bap, parse_fap, parse_frames_json
from fbacodec.limits import LimitError

sys.path.insert(0, str(Path(__file__).resolve().parent))
from harness import CASE_SECONDS, STATS, bounded, flips, survive  # noqa: E402

GPAC = SHARED / "vectors" / "gpac"
GPAC_PMF = SHARED / "vectors" / "gpac-pmf"
REALDATA = SHARED / "realdata"

FBA_VECTORS = sorted((ROOT / "testvectors" / "fba").glob("*.fba"))
BIFS_VECTORS = sorted((ROOT / "testvectors" / "bifs").glob("*.bifs"))


def bits_of(data: bytes) -> bitarray:
    b = bitarray(endian="big")
    b.frombytes(data)
    return b


def splice(data: bytes, old: str, new: str) -> bytes:
    """Replace the one occurrence of bit string ``old`` in ``data`` by ``new`` (zero-padded)."""
    b = bits_of(data)
    hits = list(b.search(bitarray(old)))
    assert len(hits) == 1, f"pattern found {len(hits)} times"
    p = hits[0]
    out = b[:p] + bitarray(new) + b[p + len(old):]
    out.fill()
    return out.tobytes()


def f32_bits(v: float) -> str:
    return bits_of(np.float32(v).astype(">f4").tobytes()).to01()


# ============================================================================================
# FBA stream

@pytest.mark.parametrize("path", FBA_VECTORS, ids=lambda p: p.name)
def test_fba_truncated_at_every_byte_and_flipped(path):
    data = path.read_bytes()
    step = 1 if len(data) <= 600 else 4          # every byte of the small vectors (time bound)
    for n in range(0, len(data), step):
        survive(decode_fba, data[:n], f"{path.name}[:{n}]")
    for k, d in enumerate(flips(data, 50, seed=len(data))):
        survive(decode_fba, d, f"{path.name} flip {k}")


def test_fba_truncation_is_an_end_of_stream_error():
    data = (ROOT / "testvectors" / "fba" / "face.fba").read_bytes()
    err = survive(decode_fba, data[:len(data) // 2], "half")
    assert isinstance(err, EndOfStreamError)
    assert 0 < err.pos <= 8 * (len(data) // 2)
    assert "truncated" in str(err) and "bit" in str(err)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from([b"\x00\x00\x01\xba", b"\x00\x00\x01\xb0", b""]), st.binary(max_size=300))
def test_fba_random_bytes(head, body):
    survive(decode_fba, head + body, "random")


def _face_anim(frames: int) -> Animation:
    m = np.zeros((frames, 68), bool)
    m[:, 2:10] = True
    v = np.zeros((frames, 68), np.int64)
    v[:, 2:10] = 5
    return Animation(face=FapTrack(25.0, np.arange(frames), m, v, np.zeros((frames, 4), np.int64),
                                   np.zeros((frames, 6), np.int64), "still"))


def _with_skip_chunks(extra_chunks: int) -> bytes:
    """A real one-plane stream (3 identical frames: skip 2) with ``extra_chunks`` chunks of 15
    inserted before its skip count."""
    data = encode_fba(_face_anim(3)).data
    plane = decode_fba(data).planes[0]
    assert plane.skip == 2
    r = BitReader(data, plane.start_bit)
    read_plane_header(r)
    b = bits_of(data)
    out = b[:r.pos - 4] + bitarray("1111" * extra_chunks) + b[r.pos - 4:]
    out.fill()
    return out.tobytes()


def test_fba_huge_skip_counts():
    # a legitimate 1 KB of skip chunks: about 30,000 held frames, decoded in bounded memory
    data = _with_skip_chunks(2000)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FormatWarning)
        assert decode_fba(data).animation.face.nframes == 3 + 15 * 2000
    bounded(decode_fba, data, "30k skipped frames")
    # skip chunks for more frames than the decoder's output bound: a positioned error
    big = _with_skip_chunks(9000)
    err = bounded(decode_fba, big, "135k skipped frames")
    assert isinstance(err, BitstreamError) and "max_frames" in str(err)
    # skip chunks of 15 running to the end of the data: truncation
    b = bits_of(_with_skip_chunks(1))
    r = BitReader(b.tobytes(), 32)
    read_plane_header(r)
    cut = b[:r.pos - 8] + bitarray("1111" * 4000)
    err = bounded(decode_fba, cut.tobytes(), "endless skip")
    assert isinstance(err, EndOfStreamError)


def test_fba_extreme_frame_rates():
    # frame_rate 255 + 15/16 and 0 in a crafted intra header: decoded or refused, never a crash
    data = encode_fba(_face_anim(3)).data
    hdr = bits_of(data)[32:32 + 4 + 13]
    assert hdr[:4].to01() == "1011", "intra, face, is_frame_rate"
    for rate in ("11111111" "1111" "1", "00000000" "0000" "0"):
        d = splice(data, bits_of(data)[32:36 + 13].to01(), "1011" + rate)
        survive(decode_fba, d, f"frame rate {rate}")
    d = splice(data, bits_of(data)[32:49].to01(), "1011" + "00000000" "0000" "0")
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        out = decode_fba(d)
    assert out.frame_rate == 30.0 and any("frame rate 0" in str(x.message) for x in w)


# ============================================================================================
# BIFSConfig, access units

def _gpac_streams():
    out = []
    for d in (GPAC, GPAC_PMF):
        for nh in sorted(d.glob("*.nhnt")):
            base = str(nh)[:-5]
            oti, dsi, ts, aus = parse_nhnt(nh.read_bytes(), Path(base + ".media").read_bytes(),
                                           Path(base + ".info").read_bytes())
            out.append((nh.stem, oti, dsi, aus))
    return out


needs_gpac = pytest.mark.skipif(not GPAC.is_dir() or not GPAC_PMF.is_dir(),
                                reason=f"GPAC vectors not found at {GPAC}")


@needs_gpac
def test_bifs_config_truncated_flipped_random():
    rng = random.Random(7)
    seen = 0
    for name, oti, dsi, _ in _gpac_streams():
        for n in range(len(dsi)):
            err = survive(lambda d: decode_bifs_config(d, oti), dsi[:n], f"{name} dsi[:{n}]")
            assert err is not None, "a truncated config is an error"
        for d in flips(dsi, 40, seed=len(dsi)):
            survive(lambda d: decode_bifs_config(d, oti), d, f"{name} dsi flip")
        seen += 1
    for _ in range(300):
        survive(lambda d: decode_bifs_config(d, rng.choice((1, 2, 3, 0))),
                rng.randbytes(rng.randrange(12)), "random dsi")
    assert seen >= 6


@needs_gpac
def test_bifs_access_units_truncated_flipped():
    for name, oti, dsi, aus in _gpac_streams():
        for t, au, _ in aus:
            def dec(d):
                decode_stream(EncodedStream.of(oti, dsi, [(t, d, True)]))
            step = max(1, len(au) // 60)
            for n in range(0, len(au), step):
                survive(dec, au[:n], f"{name} AU@{t}[:{n}]")
            for k, d in enumerate(flips(au, 30 if len(au) < 1000 else 8, seed=len(au))):
                survive(dec, d, f"{name} AU@{t} flip {k}")


@needs_gpac
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=200), st.booleans())
def test_bifs_access_unit_random_bytes(data, compat):
    name, oti, dsi, _ = _gpac_streams()[-1]          # a v2 config with predictive fields
    cfg = decode_bifs_config(dsi, oti)
    survive(lambda d: BifsDecoder(cfg, gpac_compat=compat).decode_au(d), data, "random AU")


def _encode_one(root: Node, max_depth: int | None = None) -> tuple:
    stream = BifsStream(BifsConfig(), access_units=[AccessUnit(0, [SceneReplace(root, [], False)])])
    cfg = config_for_stream(stream)
    stream.config = cfg
    kw = {} if max_depth is None else {"max_depth": max_depth}
    au = BifsEncoder(cfg, **kw).encode_au(stream.access_units[0])
    return cfg, au


def test_bifs_mf_vector_count_2_31():
    root = Node("Group", {"children": [Node("WorldInfo", {"info": ["QQQQQ"] * 20})]})
    cfg, au = _encode_one(root)
    assert BifsDecoder(cfg).decode_au(au).commands[0].root.fields["children"][0] \
        .fields["info"] == ["QQQQQ"] * 20                # the crafted base decodes
    first = "00011" "101" + "01010001" * 5               # the first string: length 5, "QQQQQ"
    d = splice(au, "00101" "10100" + first, "11111" + "1" * 31 + first)  # 20 -> 2^31-1
    err = bounded(lambda x: BifsDecoder(cfg).decode_au(x), d, "MF count 2^31-1")
    assert isinstance(err, BitstreamError) and "count 2147483647" in str(err)
    assert err.pos is not None and err.pos > 0 and err.found == 2 ** 31 - 1


def test_bifs_sfstring_length_2_31():
    root = Node("Group", {"children": [Node("WorldInfo", {"title": "QQQQQ"})]})
    cfg, au = _encode_one(root)
    assert BifsDecoder(cfg).decode_au(au).commands[0].root.fields["children"][0] \
        .fields["title"] == "QQQQQ"
    q5 = "01010001" * 5
    d = splice(au, "00011" "101" + q5, "11111" + "1" * 31 + q5)
    err = bounded(lambda x: BifsDecoder(cfg).decode_au(x), d, "SFString 2^31-1")
    assert isinstance(err, BitstreamError) and "SFString" in str(err)
    assert err.found == 2 ** 31 - 1 and "bits left" in str(err)


def test_bifs_deep_nesting():
    root = leaf = Node("Group")
    for _ in range(150):
        child = Node("Group")
        leaf.fields["children"] = [child]
        leaf = child
    cfg, au = _encode_one(root, max_depth=400)
    err = bounded(lambda x: BifsDecoder(cfg).decode_au(x), au, "150 nested Groups")
    assert isinstance(err, BitstreamError) and "nested deeper than 64" in str(err)
    assert BifsDecoder(cfg, max_depth=400).decode_au(au).commands   # legal with a higher limit


def _pmf_bits(n: int, mode: int, comp_nbits: int = 0) -> bytes:
    w = BitWriter()
    nb = n.bit_length()
    w.write(nb, 5)
    w.write(n, nb)
    w.write(mode, 2)
    if mode != 3:
        w.write(comp_nbits, 5)
        for _ in range(3):
            w.write(256, 9)              # compMin 0 (QNbBits 8 + 1 bits, offset 2^8)
    for _ in range(3):
        w.write(5, 8)                    # the first (intra) value
    w.write(0, 64)
    return w.getvalue()


@pytest.mark.parametrize("mode,n,comp_nbits", [(3, 1 << 21, 0), (0, 1 << 21, 0),
                                               (0, (1 << 31) - 1, 1), (3, 65536, 0)])
def test_pmf_num_fields_with_zero_bit_values(mode, n, comp_nbits):
    ctx = PmfContext(1, 8, 3, bmin=(0.0, 0.0, 0.0), bmax=(1.0, 1.0, 1.0))

    def dec(d):
        return decode_predictive_mf(BitReader(d, what="PMF"), ctx)
    data = _pmf_bits(n, mode, comp_nbits)
    err = bounded(dec, data, f"PMF numFields {n} mode {mode}")
    if n <= 65536:
        assert err is None and len(dec(data)) == n      # legal: 0-bit elements up to the limit
    else:
        assert isinstance(err, BitstreamError) and "numFields" in str(err)
        assert err.pos == 5 and err.found == n


# ============================================================================================
# containers

@pytest.mark.parametrize("path", BIFS_VECTORS, ids=lambda p: p.name)
def test_bifs_file_truncated_and_flipped(path):
    data = path.read_bytes()
    step = max(1, len(data) // 150)
    for n in range(0, len(data), step):
        err = survive(read_bifs_stream, data[:n], f"{path.name}[:{n}]")
        assert err is not None, f"{path.name} truncated to {n} bytes decoded"
    for k, d in enumerate(flips(data, 50, seed=len(data))):
        survive(read_bifs_stream, d, f"{path.name} flip {k}")


def test_bifs_file_sizes_beyond_the_file():
    good = write_bifs_file(EncodedStream.of(1, b"\x00\x10\x00\x00", [(0, b"\x40\x00", True)], 1000))
    assert read_bifs_file(good)[3] == [(0, b"\x40\x00", True)]
    dsi_huge = good[:10] + b"\xff\xff" + good[12:]
    count_huge = bytearray(good)
    count_huge[20:24] = b"\x7f\xff\xff\xff"
    size_huge = bytearray(good)
    size_huge[29:33] = b"\xff\xff\xff\xff"
    for label, d in (("dsi", dsi_huge), ("count", bytes(count_huge)), ("size", bytes(size_huge))):
        err = bounded(read_bifs_file, d, f".bifs {label} beyond the file")
        assert isinstance(err, BitstreamError) and err.pos is not None, label


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=100))
def test_bifs_file_random(data):
    survive(read_bifs_stream, b"fbacBIFS" + data, "random .bifs")
    survive(read_bifs_stream, data, "random .bifs")


def test_nhnt_offsets_and_sizes_beyond_the_media():
    from fbacodec.containers.nhnt import nhnt_bytes
    nhnt, media, info = nhnt_bytes(EncodedStream.of(1, b"\x00\x10\x00\x00", [(0, b"\x40\x00", True)], 1000))
    assert parse_nhnt(nhnt, media, info)[3][0][1] == b"\x40\x00"
    for label, off, patch in (("size", 24, b"\xff\xff\xff"), ("offset", 28, b"\xff\xff\xff\xf0")):
        bad = nhnt[:off] + patch + nhnt[off + len(patch):]
        err = bounded(lambda d: parse_nhnt(d, media, info), bad, f"NHNT {label}")
        assert isinstance(err, BitstreamError) and "exceed the media" in str(err)
        assert err.pos == 8 * 24
    survive(lambda d: parse_nhnt(d, media, info), nhnt[:30], "NHNT not 24+16k")


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=120), st.binary(max_size=40))
def test_nhnt_random(index, media):
    survive(lambda d: parse_nhnt(d, media), b"NHnt" + index, "random NHNT")


# ============================================================================================
# text: BT, scene JSON, .fap/.bap, frames JSON

def _bt_sources():
    out = sorted((ROOT / "testvectors" / "bifs").glob("*.source.bt"))
    if GPAC.is_dir():
        out += sorted(p for p in GPAC.glob("*.bt") if not p.name.endswith("_dec.bt"))
    return out


@pytest.mark.parametrize("path", _bt_sources(), ids=lambda p: p.name)
def test_bt_truncated(path):
    text = path.read_text(encoding="utf-8", errors="replace")
    step = max(1, len(text) // 50)
    for n in range(0, len(text), step):
        err = survive(read_bt, text[:n], f"{path.name}[:{n}]")
        if isinstance(err, ParseError):
            assert err.line is not None and 1 <= err.line <= text[:n].count("\n") + 1


def test_bt_hostile_text():
    deep = "Group { children [ " * 5000
    err = bounded(read_bt, deep, "BT deep nesting")
    assert isinstance(err, LimitError) and err.limit == "max_depth" and err.line == 1
    assert err.column is not None
    err = bounded(read_bt, "PixelTexture { image 4095 4095 4 0x00 }", "SFImage 4095x4095x4")
    assert isinstance(err, ParseError)
    err = bounded(read_bt, "Coordinate { point [ " + "1 " * 8000, "unterminated MF")
    assert isinstance(err, ParseError) and err.line == 1


@settings(max_examples=200, deadline=None)
@given(st.lists(st.sampled_from(["Group", "{", "}", "[", "]", "children", "DEF", "USE", "N1",
                                 "AT", "0", "REPLACE", "Coordinate", "point", "1.5", "\"s",
                                 "ROUTE", ".", "TO", "#", "\n", "Face", "fdp", "NULL"]),
                max_size=40).map(" ".join))
def test_bt_random_tokens(text):
    survive(read_bt, text, "random BT")


def test_scene_json_hostile():
    deep: dict = {"node": "Group", "fields": {}}
    cur = deep
    for _ in range(3000):
        nxt = {"node": "Group", "fields": {}}
        cur["fields"]["children"] = [nxt]
        cur = nxt
    doc = {"format": "fbacodec-scene", "version": 1, "timescale": 1000,
           "access_units": [{"time": 0, "commands": [{"command": "SceneReplace", "root": deep}]}]}
    err = bounded(scene_from_json, doc, "scene JSON deep nesting")
    assert isinstance(err, LimitError) and err.limit == "max_depth" and "$" in str(err)
    for bad in (None, [], {"format": "fbacodec-scene"}, {"format": "x"}, "text", 1e308,
                {"format": "fbacodec-scene", "version": 1, "access_units": [{"time": -1}]},
                {"format": "fbacodec-scene", "version": 1, "access_units": "x" * 10000}):
        err = survive(scene_from_json, bad, f"scene JSON {bad!r:.30}")
        assert isinstance(err, ParseError)


@pytest.mark.parametrize("path", BIFS_VECTORS[:3], ids=lambda p: p.name)
def test_scene_json_mutated(path):
    good = scene_to_json(read_bifs_stream(path.read_bytes()))
    text = json.dumps(good)
    rng = random.Random(len(text))
    for _ in range(60):
        t = list(text)
        for _ in range(rng.randrange(1, 4)):
            t[rng.randrange(len(t))] = rng.choice('0123456789-.,[]{}":e')
        try:
            obj = json.loads("".join(t))
        except ValueError:
            continue
        survive(scene_from_json, obj, "mutated scene JSON")


def _animation_texts():
    out = []
    for kind in ("fap", "bap"):
        d = REALDATA / kind
        if d.is_dir():
            for p in sorted(d.glob(f"*.{kind}"))[:2]:
                out.append((kind, p.read_text(encoding="latin-1")[:6000]))
    return out


@pytest.mark.skipif(not REALDATA.is_dir(), reason=f"shared real data not found at {REALDATA}")
def test_fap_bap_truncated_and_mutated():
    texts = _animation_texts()
    assert texts
    rng = random.Random(3)
    for kind, text in texts:
        fn = parse_fap if kind == "fap" else parse_bap
        step = max(1, len(text) // 120)
        for n in range(0, len(text), step):
            survive(fn, text[:n], f"{kind}[:{n}]")
        for _ in range(40):
            t = list(text)
            for _ in range(3):
                t[rng.randrange(len(t))] = rng.choice("0123456789-. \n#x\t")
            survive(fn, "".join(t), f"mutated {kind}")
    # advisory header count far beyond the data, huge frame rate and frame numbers
    err = survive(parse_fap, "2.1 x 1e300 999999999\n" + "1 " * 68 + "\n0 " + "5 " * 68,
                  "huge header")
    assert err is None or isinstance(err, ParseError)
    err = survive(parse_fap, "2.1 x 25 1\n" + "1 " * 68 + "\n" + "9" * 5000 + " " + "5 " * 68,
                  "huge frame number")
    assert isinstance(err, ParseError) and err.line == 3


def test_frames_json_hostile():
    nested = "[" * 100000 + "]" * 100000
    err = bounded(parse_frames_json, nested, "frames JSON deep nesting")
    assert isinstance(err, ParseError)
    base = {"format": "fbacodec-frames", "version": 1,
            "face": {"frame_rate": 25, "frames": [{"frame": 0, "faps": {"open_jaw": 3}}]}}
    assert parse_frames_json(json.dumps(base)).face.nframes == 1
    # a huge frame rate is a valid JSON number: read, then refused by the FBA encoder
    doc = json.loads(json.dumps(base))
    doc["face"]["frame_rate"] = 1e308
    anim = parse_frames_json(json.dumps(doc))
    with pytest.raises(EncodeError, match="frame rate"):
        encode_fba(anim)
    for label, patch in (("rate0", {"frame_rate": 0}), ("rate-", {"frame_rate": -1e308}),
                         ("frame", {"frames": [{"frame": 2 ** 70, "faps": {}}]}),
                         ("value", {"frames": [{"frame": 0, "faps": {"open_jaw": 2 ** 80}}]}),
                         ("frames", {"frames": {"x": 1}})):
        doc = json.loads(json.dumps(base))
        doc["face"].update(patch)
        err = survive(parse_frames_json, json.dumps(doc), f"frames JSON {label}")
        assert isinstance(err, ParseError), label
    for k in range(len(json.dumps(base))):
        survive(parse_frames_json, json.dumps(base)[:k], "frames JSON truncated")


def test_report_numbers():
    """Runs last in this file (pytest keeps definition order): prints what the file measured."""
    print(f"\nhostile inputs: {STATS['cases']} cases, slowest {STATS['slowest']:.3f} s "
          f"({STATS['slowest_case']}), peak {STATS['peak'] / 2 ** 20:.1f} MB")
    assert STATS["slowest"] < CASE_SECONDS


def test_fba_encoder_refuses_absurd_frame_gaps():
    # a .fap whose frame numbers jump by 10^12 would be sent as ~6.7e10 skip chunks: refused
    mask = "0 0 1 " + "0 " * 65 + "\n"
    text = "2.1 x 25 2\n" + mask + "0 5\n" + mask + "1000000000000 7\n"
    anim = Animation(face=parse_fap(text))
    err = bounded(encode_fba, anim, "frame gap 10^12")
    assert isinstance(err, EncodeError) and "1000000000000" in str(err)
    # the largest gap the decoder outputs is still encoded, in bounded time and size
    ok = Animation(face=parse_fap(text.replace("1000000000000", "131071")))
    enc = encode_fba(ok)
    assert len(enc.data) < 5000
    assert decode_fba(enc.data).animation.face.nframes == 131072
    err = survive(encode_fba, Animation(face=parse_fap(text.replace("1000000000000", "131072"))),
                  "frame gap 2^17")
    assert isinstance(err, EncodeError)
