""".bifs container and NHNT triples: layout, round trips, GPAC's own files, hostile input."""

from __future__ import annotations

from paths import SHARED
import random
import struct

import pytest

from fbacodec.containers.stream import EncodedStream
from fbacodec.containers.bifsfile import BIFS_MAGIC, read_bifs_file, write_bifs_file
from fbacodec.containers.nhnt import NHNT_PARTS, nhnt_bytes, parse_nhnt, read_nhnt
from fbacodec.fileio import write_outputs
from fbacodec.scene.files import read_bifs_stream, write_bifs_stream
from fbacodec.scene.compare import diff
from fbacodec.scene.model import (AccessUnit, BifsConfig, BifsStream, FieldReplace, Node,
                                 SceneReplace)
from fbacodec.errors import BitstreamError, EncodeError

VECTOR_BASES = sorted(p.with_suffix("") for d in ("gpac", "gpac-pmf")
                      for p in (SHARED / "vectors" / d).glob("*.nhnt"))

AUS = [(0, b"\xc0\x01\x02", True), (40, b"", False), (40, b"\x90" * 300, False)]


def test_layout_is_as_documented():
    data = write_bifs_file(EncodedStream.of(1, b"\x18\x20", AUS, 1000))
    assert data[:8] == BIFS_MAGIC == b"FBABIFS\n"
    assert data[8:12] == bytes([1, 1, 0, 2]) and data[12:14] == b"\x18\x20"
    assert struct.unpack(">II", data[14:22]) == (1000, 3)
    assert data[22:31] == struct.pack(">IBI", 0, 1, 3) and data[31:34] == b"\xc0\x01\x02"
    assert len(data) == 22 + 3 * 9 + 3 + 300
    assert read_bifs_file(data) == (1, b"\x18\x20", 1000, AUS)


def test_default_rap_flags():
    data = write_bifs_file(EncodedStream.of(2, b"\x44\x00\x40", [(0, b"a"), (5, b"b")], 90000))
    assert read_bifs_file(data)[3] == [(0, b"a", True), (5, b"b", False)]


def test_truncated_and_hostile_files():
    data = write_bifs_file(EncodedStream.of(1, b"\x18\x20", AUS, 1000))
    for n in range(len(data)):
        with pytest.raises(BitstreamError):
            read_bifs_file(data[:n])
    with pytest.raises(BitstreamError, match="after the last AU"):
        read_bifs_file(data + b"\x00")
    bad = bytearray(data)
    bad[14 + 4:14 + 8] = struct.pack(">I", 0xFFFFFFFF)     # absurd AU count
    with pytest.raises(BitstreamError, match="count"):
        read_bifs_file(bytes(bad))
    bad = bytearray(data)
    bad[22 + 5:22 + 9] = struct.pack(">I", 1 << 31)          # AU size beyond the file
    with pytest.raises(BitstreamError, match="truncated"):
        read_bifs_file(bytes(bad))
    with pytest.raises(BitstreamError, match="magic"):
        read_bifs_file(b"NHnt" + data[4:])
    rng = random.Random(3)
    for _ in range(300):
        d = bytearray(data)
        for _ in range(rng.randrange(1, 4)):
            d[rng.randrange(len(d))] = rng.randrange(256)
        try:
            read_bifs_file(bytes(d))
        except BitstreamError:
            pass


def test_writer_refuses_bad_input():
    with pytest.raises(EncodeError):
        write_bifs_file(EncodedStream.of(3, b"", AUS, 1000))
    with pytest.raises(EncodeError):
        write_bifs_file(EncodedStream.of(1, b"", AUS, 0))
    with pytest.raises(EncodeError, match="before"):
        write_bifs_file(EncodedStream.of(1, b"", [(5, b"a"), (4, b"b")], 1000))


def test_stream_roundtrip_through_bifs_file():
    fap = Node("FAP", {"open_jaw": 10}, node_id=1)
    st = BifsStream(BifsConfig(), [
        AccessUnit(0, [SceneReplace(Node("Group", {"children": [Node("Face", {"fap": fap})]}))]),
        AccessUnit(40, [FieldReplace(1, "open_jaw", 20)], False)], timescale=25)
    data = write_bifs_stream(st)
    back = read_bifs_stream(data)
    assert back.timescale == 25
    assert diff(st, back, names=False, config=False) is None


@pytest.mark.skipif(not VECTOR_BASES, reason="GPAC vectors not found in ../shared/vectors")
@pytest.mark.parametrize("base", VECTOR_BASES, ids=lambda p: p.name)
def test_nhnt_read_write_identical_to_gpac(base, tmp_path):
    oti, dsi, ts, aus = read_nhnt(base)
    assert ts == 1000 and oti in (1, 2) and aus[0][2] is True and aus[0][0] == 0
    assert dsi == base.with_suffix(".info").read_bytes()
    for k, (_, au, _) in enumerate(aus):
        p = base.parent / f"{base.name}.au{k}.bifs"
        if p.exists():
            assert p.read_bytes() == au
    out = tmp_path / "x"
    write_outputs(zip([str(out) + ext for ext in NHNT_PARTS],
                      nhnt_bytes(EncodedStream.of(oti, dsi, aus, ts))))
    for ext in (".nhnt", ".media", ".info"):
        assert (tmp_path / f"x{ext}").read_bytes() == base.with_suffix(ext).read_bytes()
    # and through the .bifs container
    assert read_bifs_file(write_bifs_file(EncodedStream.of(oti, dsi, aus, ts))) == (oti, dsi, ts, aus)


def test_nhnt_hostile():
    nhnt, media, info = nhnt_bytes(EncodedStream.of(1, b"\x18\x20", AUS, 1000))
    assert parse_nhnt(nhnt, media, info) == EncodedStream.of(1, b"\x18\x20", AUS, 1000)
    with pytest.raises(BitstreamError):
        parse_nhnt(nhnt, media[:-1], info)
    with pytest.raises(BitstreamError):
        parse_nhnt(nhnt[:-3], media, info)
    with pytest.raises(BitstreamError):
        parse_nhnt(b"NHnX" + nhnt[4:], media, info)
