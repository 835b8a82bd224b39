"""MP4 files: box/descriptor I/O, MP4Box's layout byte for byte, every shared .mp4 read back.

* every ``vectors/gpac/*.mp4`` is rebuilt byte for byte, from its NHNT triple and from its
  ``.bt`` through the scene encoder (MP4Box's creation time and ``free`` signature given);
* every ``.mp4`` of both shared folders reads into tracks equal to the manifest's list, and its
  main BIFS track is the NHNT stream exactly (times, RAP flags, bytes, config);
* the scene decoded from the MP4 equals the scene decoded from the NHNT triple, for every scene
  the scene codec decodes (the ones it refuses are counted);
* bad files: truncated anywhere, a box past the file, an esds without BIFSConfig, no BIFS track.
"""

from __future__ import annotations

import json
import struct

import pytest
from hypothesis import given, settings, strategies as st

from conftest import needs_gpac, needs_gpac_suite
from paths import GPAC, GPAC_SUITE

from fbacodec.containers.nhnt import read_nhnt
from fbacodec.containers.mp4 import TrackSpec, read_mp4, write_mp4
from fbacodec.containers.mp4.boxes import parse_boxes
from fbacodec.containers.mp4.descriptors import (InitialObjectDescriptor, descriptor,
                                                 parse_es_descriptor, read_descriptor,
                                                 size_bytes)
from fbacodec.containers.mp4.file import chunk_samples
from fbacodec.containers.mp4.scene import iod_from_bt, scene_mp4, scene_tracks
from fbacodec.containers.stream import EncodedStream, Sample
from fbacodec.errors import BitstreamError, FbaCodecError

VECTORS = ["fba_body", "fba_face_noqp", "fba_face_def", "fba_face_qp", "qp_normals"]


def _nhnt_stream(base) -> EncodedStream:
    s = read_nhnt(str(base) + ".nhnt")
    return EncodedStream(s.oti, s.dsi, s.timescale, tuple(s.samples))


# --- byte-exact MP4Box layout -----------------------------------------------------------

@needs_gpac
@pytest.mark.parametrize("name", VECTORS)
def test_vector_rebuilt_from_nhnt_byte_for_byte(name):
    data = (GPAC / f"{name}.mp4").read_bytes()
    f = read_mp4(data)
    out = scene_mp4(_nhnt_stream(GPAC / name), creation_time=f.creation_time)
    assert out == data


@needs_gpac
@pytest.mark.parametrize("name", VECTORS)
def test_vector_rebuilt_from_bt_byte_for_byte(name):
    from fbacodec.scene.files import encode_scene, load_scene
    data = (GPAC / f"{name}.mp4").read_bytes()
    src = "fba_face_noqp" if name == "fba_face_def" else name
    stream, cfg, meta = load_scene(GPAC / f"{src}.bt")
    encoded = encode_scene(stream, cfg, gpac_compat=True, use_names=name == "fba_face_def")
    other = read_mp4(data).creation_time + 12345
    out = scene_mp4(encoded, creation_time=other,
                    **iod_from_bt(meta["iod"]))
    assert len(out) == len(data)
    # times aside: creation and modification of mvhd, tkhd and mdhd are the only differences
    ours, theirs = struct.pack(">I", other), struct.pack(">I", read_mp4(data).creation_time)
    assert out.count(ours) == 6 and data.count(theirs) == 6
    assert out.replace(ours, theirs) == data


def test_chunking_rule_examples_of_mp4_md():
    def chunks(times, ts=1000):
        deltas = [b - a for a, b in zip(times, times[1:])] + [0]
        return [[times[i] for i in c] for c in chunk_samples(times, deltas, ts)]
    assert [len(c) for c in chunks(list(range(0, 1501, 100)))] == [5, 5, 5, 1]
    assert chunks([0, 400, 600, 1000, 1100, 1499, 1500]) == [[0], [400, 600], [1000, 1100],
                                                              [1499, 1500]]
    assert chunks([0, 1000, 2000]) == [[0], [1000], [2000]]
    assert {len(c) for c in chunks(list(range(50)), 25)[:-1]} == {12}


def _stbl_values(f, track_id):
    trak = f.track(track_id).box
    stbl = trak.find("mdia", "minf", "stbl")
    stsc = stbl.find("stsc").payload
    n = struct.unpack_from(">I", stsc, 4)[0]
    return [struct.unpack_from(">III", stsc, 8 + 12 * k) for k in range(n)]


def test_stsc_last_chunk_has_its_own_entry():
    samples = [Sample(t, bytes([t % 256]) * 3, t == 0) for t in range(0, 1501, 100)]
    f = read_mp4(write_mp4([TrackSpec(1, EncodedStream(1, b"\x18\x20", 1000, tuple(samples)))],
                           InitialObjectDescriptor(es_id_incs=[1]), creation_time=0))
    assert _stbl_values(f, 1) == [(1, 5, 1), (4, 1, 1)]
    assert f.track(1).samples == tuple(samples)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(1, 700), st.binary(min_size=0, max_size=40),
                          st.booleans()), min_size=1, max_size=30),
       st.sampled_from([25, 30, 1000, 90000]))
def test_write_read_round_trip(items, timescale):
    t = 0
    samples = []
    for k, (dt, data, rap) in enumerate(items):
        samples.append(Sample(t, data, rap or k == 0))
        t += dt
    s = EncodedStream(1, b"\x18\x20", timescale, tuple(samples))
    anim = EncodedStream(1, b"\x18\x12", 25, tuple(Sample(k, bytes([k]), k % 3 == 0)
                                                  for k in range(7)))
    data = scene_mp4(s, animation=anim, creation_time=1)
    st_ = scene_tracks(data)
    assert st_.scene.stream == s
    assert [a.stream for a in st_.animations] == [anim]
    assert st_.track_for_od(10).track_id == 3
    f = st_.file
    # stss present iff some sample is not a RAP; constant-size stsz iff all sizes are equal
    stbl = f.track(1).box.find("mdia", "minf", "stbl")
    assert (stbl.find("stss") is None) == all(x.is_rap for x in samples)
    # mvhd duration: the longest track in movie ticks (the anim's last frame is at 6/25 s)
    assert f.duration == max(samples[-1].time * 600 // timescale, 6 * 600 // 25)


@given(st.integers(0, 2 ** 28 - 1))
def test_descriptor_size_shortest_form_round_trips(n):
    b = size_bytes(n)
    assert len(b) == max(1, (n.bit_length() + 6) // 7)
    data = bytes([0x05]) + b + bytes(min(n, 3))
    if n <= 3:
        assert read_descriptor(data, 0, len(data)) == (0x05, 1 + len(b), 1 + len(b) + n)
    else:
        with pytest.raises(BitstreamError, match="runs past"):
            read_descriptor(data, 0, len(data))


def test_padded_descriptor_size_form_is_read():
    """GPAC reads 1-4 size bytes: the 4-byte ``80 80 80 xx`` form parses like the short one."""
    def pad(tag, payload):
        return bytes([tag, 0x80, 0x80, 0x80, len(payload)]) + payload
    dcd = bytes.fromhex("010d0001c40000000000000ea8")
    short = descriptor(3, b"\0\0\0" + descriptor(4, dcd + descriptor(5, b"\x18\x20"))
                       + descriptor(6, b"\x02"))
    assert short.hex() == "0319000000041101" "0d0001c40000000000000ea8" "05021820060102"
    padded = pad(3, b"\0\0\0" + pad(4, dcd + pad(5, b"\x18\x20")) + pad(6, b"\x02"))
    a, b = parse_es_descriptor(short), parse_es_descriptor(padded)
    assert a == b
    assert (a.dec_config.object_type_indication, a.dec_config.stream_type,
            a.dec_config.buffer_size_db, a.dec_config.avg_bitrate, a.dec_config.dsi,
            a.sl_config.predefined) == (1, 3, 452, 3752, b"\x18\x20", 2)
    assert a.to_bytes() == short
    with pytest.raises(BitstreamError, match="longer than 4 bytes"):
        read_descriptor(bytes([5, 0x80, 0x80, 0x80, 0x80, 1, 0]), 0, 7)


# --- the shared folders -------------------------------------------------------------------

def _manifest():
    return {e["name"]: e for e in json.loads((GPAC_SUITE / "manifest.json").read_text())["scenes"]}


@needs_gpac_suite
def test_every_suite_mp4_reads_into_the_manifest_tracks_and_the_nhnt_stream():
    man = _manifest()
    checked = 0
    for name, e in sorted(man.items()):
        f = read_mp4((GPAC_SUITE / f"{name}.mp4").read_bytes())
        got = sorted((t.track_id, f"{t.handler}:{t.sample_entry}", len(t.samples),
                      t.track_id in f.iod_track_ids) for t in f.tracks)
        exp = sorted((s["es_id"], s["media_type"], s["samples"], s["in_iod"])
                     for s in e["streams"])
        assert got == exp, name
        for s in e["streams"]:
            if s["oti"] is not None:      # bifs-remoteiod: the manifest gives no OTI
                assert f.track(s["es_id"]).oti == s["oti"], (name, s)
        main = f.track(e["es_id"])
        assert main.stream == _nhnt_stream(GPAC_SUITE / name), name
        assert [len(x.data) for x in main.samples] == e["au_sizes"]
        assert [x.time for x in main.samples] == e["au_cts"]
        assert [x.is_rap for x in main.samples] == e["au_rap"]
        assert scene_tracks(f).scene.track_id == e["es_id"], name
        checked += 1
    assert checked == 192


def _scene_pairs():
    if GPAC.is_dir():
        for n in VECTORS:
            yield GPAC, n
    if GPAC_SUITE.is_dir():
        for n in sorted(_manifest()):
            yield GPAC_SUITE, n


@pytest.mark.skipif(not (GPAC.is_dir() or GPAC_SUITE.is_dir()), reason="no shared vectors")
def test_mp4_decodes_to_the_same_scene_as_its_nhnt_triple():
    from fbacodec.bifs.codec import decode_stream
    from fbacodec.scene.compare import diff
    decoded = refused = 0
    for folder, name in _scene_pairs():
        nh = _nhnt_stream(folder / name)
        try:
            a = decode_stream(nh)
        except FbaCodecError:
            refused += 1
            continue
        tr = scene_tracks((folder / f"{name}.mp4").read_bytes()).scene.stream
        b = decode_stream(tr)
        assert diff(a, b) is None, name
        decoded += 1
    print(f"\nMP4 vs NHNT: {decoded} scenes decode identically, {refused} refused by the "
          f"scene codec")
    assert decoded >= 5
    assert decoded + refused == (5 if GPAC.is_dir() else 0) + (192 if GPAC_SUITE.is_dir() else 0)


# --- bad files ---------------------------------------------------------------------------

@needs_gpac
def test_every_truncation_is_a_positioned_error():
    data = (GPAC / "fba_face_noqp.mp4").read_bytes()
    free = data.index(b"free") - 4       # cut before the free box: a complete file
    assert scene_tracks(data[:free]).scene.stream == scene_tracks(data).scene.stream
    for n in range(len(data)):
        if n == free:
            continue
        with pytest.raises(BitstreamError) as ei:
            scene_tracks(data[:n])
        assert ei.value.pos is not None and 0 <= ei.value.pos <= 8 * n, n


@needs_gpac
def test_box_size_past_the_file():
    data = bytearray((GPAC / "fba_face_noqp.mp4").read_bytes())
    moov = data.index(b"moov") - 4
    data[moov:moov + 4] = struct.pack(">I", 100000)
    with pytest.raises(BitstreamError, match="'moov' of 100000 bytes runs past the end of "
                                             "the file") as ei:
        read_mp4(bytes(data))
    assert ei.value.pos == 8 * moov
    # a child past its parent
    data = bytearray((GPAC / "fba_face_noqp.mp4").read_bytes())
    stsz = data.index(b"stsz") - 4
    data[stsz:stsz + 4] = struct.pack(">I", 5000)
    with pytest.raises(BitstreamError, match="'stsz'.*runs past the end of its parent 'stbl'"):
        read_mp4(bytes(data))


def test_esds_without_bifsconfig_and_no_bifs_track():
    s = EncodedStream(1, b"\x18\x20", 1000, (Sample(0, b"\xc0\x00", True),))
    no_dsi = write_mp4([TrackSpec(1, s, write_dsi=False)], InitialObjectDescriptor(
        es_id_incs=[1]), creation_time=0)
    assert read_mp4(no_dsi).track(1).dsi is None
    with pytest.raises(BitstreamError, match="track 1: the esds .* has no DecoderSpecificInfo"):
        scene_tracks(no_dsi)
    od_only = write_mp4([TrackSpec(2, EncodedStream(1, b"", 1000, (Sample(0, b"", True),)),
                                   "odsm", stream_type=1)], None, creation_time=0)
    with pytest.raises(BitstreamError, match="no BIFS scene track"):
        scene_tracks(od_only)


def test_hostile_counts_do_not_allocate():
    s = EncodedStream(1, b"\x18\x20", 1000, (Sample(0, b"\xc0\x00", True),))
    data = bytearray(write_mp4([TrackSpec(1, s)], None, creation_time=0))
    stts = data.index(b"stts")
    data[stts + 8:stts + 12] = struct.pack(">I", 0xFFFFFFF0)
    with pytest.raises(BitstreamError, match="stts entries need"):
        read_mp4(bytes(data))


def test_boxes_parse_nested_and_report_offsets():
    s = EncodedStream(1, b"\x18\x20", 1000, (Sample(0, b"ab", True),))
    data = write_mp4([TrackSpec(1, s)], None, creation_time=0, signature="x")
    top = parse_boxes(data)
    assert [b.type for b in top] == ["ftyp", "moov", "mdat", "free"]
    assert sum(b.size for b in top) == len(data)
    stbl = top[1].find("trak", "mdia", "minf", "stbl")
    assert [c.type for c in stbl.children] == ["stsd", "stts", "stsc", "stsz", "stco"]
    assert descriptor(5, b"\x18\x20") == b"\x05\x02\x18\x20"
