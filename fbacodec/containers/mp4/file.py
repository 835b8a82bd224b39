"""MP4 (ISO base media) files with MPEG-4 Systems streams: read every track, write MP4Box's layout.

Reading (:func:`read_mp4`): the box tree, the ``iods`` (MP4_IOD), and every track with its
handler, timescale, sample entry, ES_Descriptor (from ``esds``), ``tref`` lists and samples
(sample tables expanded to :class:`~fbacodec.containers.stream.Sample` ``(time, data,
is_rap)``; time = decoding time + ``ctts`` offset, in the track's mdhd timescale; every sample is
a RAP when there is no ``stss``).  Sample entries of other media (``mp4v``, ``mp4a``, ``avc1``,
``tx3g``, ...) are read far enough to find their esds; their samples are located but not
interpreted.  Every size, count and offset is checked against the file: a problem is a
:class:`~fbacodec.errors.BitstreamError` positioned at the box (bit = 8 x byte offset).

Writing (:func:`write_mp4`): exactly the layout of mp4.md §1-2 (ftyp ``mp42``/1/``isom mp42
mp41``, moov = mvhd (timescale 600), iods, one trak per track, mdat, an optional ``free``
signature box): per track tkhd (v0), optional tref/mpod, mdia = mdhd (v0, language ``und``),
hdlr, minf = nmhd, dinf/dref/``url `` (self-contained), stbl = stsd/``mp4s``/esds, stts (last
delta 0), stss (omitted when every sample is a RAP), stsc (the last chunk its own entry), stsz
(constant form when all sizes are equal), stco; chunks of at most 0.5 s, interleaved in rounds
across tracks; esds bufferSizeDB / maxBitrate / avgBitrate by mp4.md §2's formulas.  With the
same creation time and signature, a scene-only file is byte-identical to MP4Box's.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

from ...errors import BitstreamError, EncodeError
from ..stream import EncodedStream, Sample
from .boxes import Box, box, full_box, mp4_error, parse_boxes, u16, u32
from .descriptors import (DecoderConfig, ESDescriptor, InitialObjectDescriptor, SLConfig,
                          STREAM_TYPES, parse_es_descriptor, parse_iod)

__all__ = ["Mp4File", "Mp4Track", "TrackSpec", "read_mp4", "write_mp4", "is_mp4",
           "MOVIE_TIMESCALE", "GPAC_SIGNATURE", "SCENE_HANDLER_NAME", "OD_HANDLER_NAME",
           "mp4_time_now", "chunk_samples", "bitrates"]

MOVIE_TIMESCALE = 600
#: 1904-01-01 -> 1970-01-01 in seconds (MP4 times count from 1904)
EPOCH_1904 = 2082844800
GPAC_SIGNATURE = "IsoMedia File Produced with GPAC 26.08-DEV-revrelease"
SCENE_HANDLER_NAME = "GPAC MPEG-4 Scene Description Handler"
OD_HANDLER_NAME = "GPAC MPEG-4 OD Handler"
UNITY_MATRIX = (0x10000, 0, 0, 0, 0x10000, 0, 0, 0, 0x40000000)
#: sample entry types and the size of their fixed part before the child boxes
_VISUAL = {"mp4v", "avc1", "avc3", "hvc1", "hev1", "encv", "s263", "jpeg", "png "}
_AUDIO = {"mp4a", "enca", "samr", "sawb"}
MAX_SAMPLES = 10_000_000


def mp4_time_now() -> int:
    return int(_time.time()) + EPOCH_1904


def is_mp4(data: bytes) -> bool:
    """Whether ``data`` starts like an ISO base media file (a known top-level box first)."""
    return len(data) >= 8 and data[4:8] in (b"ftyp", b"moov", b"mdat", b"free", b"skip",
                                            b"wide", b"styp")


# --- reading ------------------------------------------------------------------------------

@dataclass
class Mp4Track:
    track_id: int
    handler: str                      # hdlr handler_type: sdsm, odsm, vide, soun, ...
    handler_name: str
    timescale: int                    # mdhd
    duration: int                     # mdhd, in timescale ticks
    tkhd_flags: int
    width: float
    height: float
    sample_entry: str | None          # mp4s, mp4v, ...
    es: ESDescriptor | None           # from the esds, None if the entry has none
    samples: tuple[Sample, ...]
    tref: dict[str, list[int]] = field(default_factory=dict)
    box: Box | None = None            # the trak box
    sample_offsets: tuple[int, ...] = ()   # file offset of each sample

    @property
    def dec_config(self) -> DecoderConfig | None:
        return self.es.dec_config if self.es else None

    @property
    def stream_type(self) -> int | None:
        return self.dec_config.stream_type if self.dec_config else None

    @property
    def stream_type_name(self) -> str:
        st = self.stream_type
        return STREAM_TYPES.get(st, f"type {st}") if st is not None else self.handler

    @property
    def oti(self) -> int | None:
        if self.dec_config:
            return self.dec_config.object_type_indication
        # AVC entries carry avcC, not esds; 0x21 is AVC's objectTypeIndication in 14496-1
        return 0x21 if self.sample_entry in ("avc1", "avc3") else None

    @property
    def dsi(self) -> bytes | None:
        return self.dec_config.dsi if self.dec_config else None

    @property
    def is_bifs(self) -> bool:
        """A BIFS stream (scene or BIFS-Anim): streamType 3, OTI 1 or 2."""
        return self.stream_type == 3 and self.oti in (1, 2)

    @property
    def stream(self) -> EncodedStream:
        return EncodedStream(self.oti or 0, self.dsi or b"", self.timescale, self.samples)


@dataclass
class Mp4File:
    size: int
    boxes: list[Box]
    major_brand: str = ""
    minor_version: int = 0
    compatible_brands: list[str] = field(default_factory=list)
    creation_time: int = 0
    modification_time: int = 0
    timescale: int = 0
    duration: int = 0
    next_track_id: int = 0
    iod: InitialObjectDescriptor | None = None
    tracks: list[Mp4Track] = field(default_factory=list)

    def track(self, track_id: int) -> Mp4Track | None:
        return next((t for t in self.tracks if t.track_id == track_id), None)

    @property
    def iod_track_ids(self) -> list[int]:
        return list(self.iod.es_id_incs) if self.iod else []


def _full(b: Box):
    r = b.reader()
    v, f = r.version_flags()
    return r, v, f


def _need(parent: Box, *path: str) -> Box:
    b = parent.find(*path)
    if b is None:
        raise mp4_error(f"'{parent.type}' box has no '{'/'.join(path)}' box", parent.offset)
    return b


def _mvhd(f: Mp4File, b: Box) -> None:
    r, v, _ = _full(b)
    if v == 1:
        f.creation_time, f.modification_time = r.u64(), r.u64()
        f.timescale, f.duration = r.u32(), r.u64()
    else:
        f.creation_time, f.modification_time, f.timescale, f.duration = r.unpack(">IIII", "times")
    r.pos += 4 + 2 + 10 + 36 + 24
    f.next_track_id = r.u32("next_track_ID")


def _sample_entry(stsd: Box, data: bytes):
    r, _, _ = _full(stsd)
    count = r.u32("entry_count")
    if count == 0:
        return None, None
    entries = parse_boxes(data, r.offset, stsd.offset + stsd.size, parent="stsd")
    if not entries:
        raise mp4_error("stsd: entry_count > 0 but no sample entry", stsd.offset)
    e = entries[0]
    skip = 8 + (70 if e.type in _VISUAL else 20 if e.type in _AUDIO else 0)
    if e.type in ("mp4s", *_VISUAL, *_AUDIO):
        if e.size - e.header < skip:
            raise mp4_error(f"sample entry '{e.type}' shorter than its {skip}-byte header",
                            e.offset)
        try:
            kids = parse_boxes(data, e.payload_offset + skip, e.offset + e.size,
                               parent=e.type)
        except BitstreamError:
            if e.type == "mp4s":
                raise
            kids = []       # other media may carry boxes we do not need
        esds = next((k for k in kids if k.type == "esds"), None)
        if esds is None:
            if e.type == "mp4s":
                raise mp4_error("'mp4s' sample entry has no 'esds' box (Broken MPEG-4 track)",
                                e.offset)
            return e.type, None
        if esds.size - esds.header < 4:
            raise mp4_error("'esds' box shorter than its version/flags", esds.offset)
        return e.type, parse_es_descriptor(esds.payload[4:], esds.payload_offset + 4)
    return e.type, None


def _samples(stbl: Box, data: bytes, track_id: int):
    stts = _need(stbl, "stts")
    r, _, _ = _full(stts)
    deltas = []
    for count, delta in r.table(r.u32("entry_count"), ">II", "stts entries"):
        if len(deltas) + count > MAX_SAMPLES:
            raise mp4_error(f"stts of track {track_id}: more than {MAX_SAMPLES} samples",
                            stts.offset)
        deltas.extend([delta] * count)
    stsz = stbl.find("stsz")
    if stsz is not None:
        r, _, _ = _full(stsz)
        size, count = r.u32("sample_size"), r.u32("sample_count")
        sizes = [size] * count if size else [s for (s,) in r.table(count, ">I", "sample sizes")]
        if size and count > MAX_SAMPLES:
            raise mp4_error(f"stsz: {count} samples", stsz.offset)
    else:
        stz2 = _need(stbl, "stz2")
        r, _, _ = _full(stz2)
        r.u24()
        field_size, count = r.u8("field_size"), r.u32("sample_count")
        if field_size == 16:
            sizes = [s for (s,) in r.table(count, ">H", "sample sizes")]
        elif field_size == 8:
            sizes = list(r.bytes(count, "sample sizes"))
        elif field_size == 4:
            raw = r.bytes((count + 1) // 2, "sample sizes")
            sizes = [(raw[k // 2] >> (4 if k % 2 == 0 else 0)) & 15 for k in range(count)]
        else:
            raise mp4_error(f"stz2 field_size {field_size}", stz2.offset)
    co = stbl.find("stco") or stbl.find("co64")
    if co is None:
        raise mp4_error(f"stbl of track {track_id} has no 'stco' box", stbl.offset)
    r, _, _ = _full(co)
    n = r.u32("entry_count")
    offsets = [o for (o,) in r.table(n, ">I" if co.type == "stco" else ">Q", "chunk offsets")]
    stsc = _need(stbl, "stsc")
    r, _, _ = _full(stsc)
    runs = r.table(r.u32("entry_count"), ">III", "stsc entries")
    n_samples = len(sizes)
    if len(deltas) != n_samples:
        raise mp4_error(f"track {track_id}: stts counts {len(deltas)} samples, stsz "
                        f"{n_samples}", stts.offset)
    # expand the chunks
    where = []
    k = 0
    for i, (first, per_chunk, _sdi) in enumerate(runs):
        last = runs[i + 1][0] - 1 if i + 1 < len(runs) else len(offsets)
        if first < 1 or last > len(offsets) or (i + 1 < len(runs) and runs[i + 1][0] <= first):
            raise mp4_error(f"stsc of track {track_id}: bad first_chunk {first}", stsc.offset)
        for c in range(first - 1, last):
            p = offsets[c]
            for _ in range(per_chunk):
                if k >= n_samples:
                    break
                where.append(p)
                p += sizes[k]
                k += 1
    if k != n_samples:
        raise mp4_error(f"track {track_id}: the chunks hold {k} samples, stsz says "
                        f"{n_samples}", stsc.offset)
    cts_off = [0] * n_samples
    ctts = stbl.find("ctts")
    if ctts is not None:
        r, v, _ = _full(ctts)
        j = 0
        for count, off in r.table(r.u32("entry_count"), ">II", "ctts entries"):
            if v == 1 and off >= 2 ** 31:
                off -= 2 ** 32
            for _ in range(min(count, n_samples - j)):
                cts_off[j] = off
                j += 1
    stss = stbl.find("stss")
    rap = None
    if stss is not None:
        r, _, _ = _full(stss)
        rap = {s for (s,) in r.table(r.u32("entry_count"), ">I", "sync samples")}
    out = []
    t = 0
    for i in range(n_samples):
        p, s = where[i], sizes[i]
        if p + s > len(data):
            raise mp4_error(f"track {track_id}: sample {i + 1} ({s} bytes at offset {p}) runs "
                            f"past the end of the file ({len(data)} bytes)", co.offset,
                            found=p + s)
        out.append(Sample(t + cts_off[i], data[p:p + s], rap is None or (i + 1) in rap))
        t += deltas[i]
    return tuple(out), tuple(where)


def _track(trak: Box, data: bytes) -> Mp4Track:
    tkhd = _need(trak, "tkhd")
    r, v, flags = _full(tkhd)
    if v == 1:
        r.pos += 16
    else:
        r.pos += 8
    track_id = r.u32("track_ID")
    r.pos += (12 if v == 1 else 8) + 8 + 8 + 36
    width, height = r.u32("width") / 65536, r.u32("height") / 65536
    mdia = _need(trak, "mdia")
    mdhd = _need(mdia, "mdhd")
    r, v, _ = _full(mdhd)
    if v == 1:
        r.pos += 16
        timescale, duration = r.u32("timescale"), r.u64("duration")
    else:
        r.pos += 8
        timescale, duration = r.u32("timescale"), r.u32("duration")
    if timescale == 0:
        raise mp4_error(f"track {track_id}: mdhd timescale 0", mdhd.offset)
    hdlr = _need(mdia, "hdlr")
    r, _, _ = _full(hdlr)
    r.pos += 4
    handler = r.bytes(4, "handler_type").decode("latin-1")
    r.pos += 12
    name = r.rest().split(b"\0")[0].decode("utf-8", "replace") if r.remaining() > 0 else ""
    stbl = _need(mdia, "minf", "stbl")
    stsd = stbl.find("stsd")
    entry, es = _sample_entry(stsd, data) if stsd is not None else (None, None)
    samples, offsets = _samples(stbl, data, track_id)
    tref = {}
    t = trak.find("tref")
    if t is not None:
        for c in t.children:
            rr = c.reader()
            tref[c.type] = [x for (x,) in rr.table(rr.remaining() // 4, ">I", "track IDs")]
    return Mp4Track(track_id, handler, name, timescale, duration, flags, width, height, entry,
                    es, samples, tref, trak, offsets)


def read_mp4(data: bytes) -> Mp4File:
    """Parse an MP4 file (see the module docstring)."""
    data = bytes(data)
    if len(data) < 8:
        raise mp4_error(f"truncated: {len(data)} bytes, not an MP4 file", 0)
    boxes = parse_boxes(data)
    f = Mp4File(len(data), boxes)
    ftyp = next((b for b in boxes if b.type == "ftyp"), None)
    if ftyp is not None:
        r = ftyp.reader()
        f.major_brand = r.bytes(4, "major_brand").decode("latin-1")
        f.minor_version = r.u32("minor_version")
        f.compatible_brands = [r.bytes(4).decode("latin-1") for _ in range(r.remaining() // 4)]
    moov = next((b for b in boxes if b.type == "moov"), None)
    if moov is None:
        raise mp4_error("no 'moov' box: not an MP4 file (or truncated before its movie box)",
                        0)
    _mvhd(f, _need(moov, "mvhd"))
    iods = moov.find("iods")
    if iods is not None:
        if iods.size - iods.header < 4:
            raise mp4_error("'iods' box shorter than its version/flags", iods.offset)
        f.iod = parse_iod(iods.payload[4:], iods.payload_offset + 4)
    for trak in moov.find_all("trak"):
        f.tracks.append(_track(trak, data))
    return f


# --- writing ------------------------------------------------------------------------------

@dataclass
class TrackSpec:
    """A track to write: ``track_id`` (= the stream's ES_ID), the stream, the handler and its
    name, the DecoderConfig's streamType, tkhd flags and size, and the ``mpod`` list of an OD
    track (track IDs its ES_ID_Refs index)."""
    track_id: int
    stream: EncodedStream
    handler: str = "sdsm"
    handler_name: str = SCENE_HANDLER_NAME
    stream_type: int = 3
    tkhd_flags: int = 1
    width: float = 320.0
    height: float = 240.0
    mpod: list[int] | None = None
    buffer_size_db: int | None = None
    write_dsi: bool = True          # False: an esds without DecoderSpecificInfo (tests)


def chunk_samples(times: list[int], deltas: list[int], timescale: int) -> list[list[int]]:
    """MP4Box's 0.5 s chunking (mp4.md §2): sample indices per chunk."""
    chunks: list[list[int]] = []
    cur: list[int] = []
    chunk_dur = 0
    prev = 0
    for i, t in enumerate(times):
        # (t - prev + chunk_dur) / timescale > 0.5, exactly in integers
        if cur and 2 * (t - prev + chunk_dur) > timescale:
            chunks.append(cur)
            cur, chunk_dur = [], 0
        cur.append(i)
        chunk_dur += deltas[i]
        prev = t
    if cur:
        chunks.append(cur)
    return chunks


def bitrates(samples, timescale: int) -> tuple[int, int, int]:
    """``(bufferSizeDB, maxBitrate, avgBitrate)`` as MP4Box computes them (mp4.md §2)."""
    sizes = [len(s.data) for s in samples]
    buf = max(sizes, default=0)
    last = samples[-1].time if samples else 0
    if last <= 0:
        return buf, 0, 0
    avg = 8 * sum(sizes) * timescale // last
    mx = rate = 0
    start = 0
    for s in samples:
        rate += len(s.data)
        if s.time - start > timescale:
            mx = max(mx, rate)
            rate = 0
            start = s.time
    return buf, 8 * mx, avg


def _fixed(v: float) -> int:
    return int(round(v * 65536))


def _matrix() -> bytes:
    return b"".join(u32(x) for x in UNITY_MATRIX)


def _trak(spec: TrackSpec, ctime: int, chunk_offsets: list[int], chunks: list[list[int]]
          ) -> bytes:
    st = spec.stream
    samples = st.samples
    times = [s.time for s in samples]
    deltas = [b - a for a, b in zip(times, times[1:])] + ([0] if samples else [])
    mdhd_dur = times[-1] if times else 0
    mv_dur = mdhd_dur * MOVIE_TIMESCALE // st.timescale
    tkhd = full_box("tkhd", 0, spec.tkhd_flags, u32(ctime), u32(ctime), u32(spec.track_id),
                    u32(0), u32(mv_dur), u32(0), u32(0), u16(0), u16(0), u16(0), u16(0),
                    _matrix(), u32(_fixed(spec.width)), u32(_fixed(spec.height)))
    parts = [tkhd]
    if spec.mpod is not None:
        parts.append(box("tref", box("mpod", *(u32(t) for t in spec.mpod))))
    mdhd = full_box("mdhd", 0, 0, u32(ctime), u32(ctime), u32(st.timescale), u32(mdhd_dur),
                    u16(0x55C4), u16(0))
    hdlr = full_box("hdlr", 0, 0, u32(0), spec.handler.encode("latin-1"), u32(0), u32(0),
                    u32(0), spec.handler_name.encode("utf-8") + b"\0")
    buf, mx, avg = bitrates(samples, st.timescale)
    if spec.buffer_size_db is not None:
        buf = spec.buffer_size_db
    es = ESDescriptor(0, dec_config=DecoderConfig(
        st.oti, spec.stream_type, False, buf, mx, avg,
        st.dsi if spec.write_dsi and (spec.stream_type != 1 or st.dsi) else None),
        sl_config=SLConfig(2))
    esds = full_box("esds", 0, 0, es.to_bytes())
    stsd = full_box("stsd", 0, 0, u32(1), box("mp4s", bytes(6), u16(1), esds))
    runs: list[list[int]] = []
    for d in deltas:
        if runs and runs[-1][1] == d:
            runs[-1][0] += 1
        else:
            runs.append([1, d])
    stts = full_box("stts", 0, 0, u32(len(runs)), *(u32(c) + u32(d) for c, d in runs))
    stbl = [stsd, stts]
    if not all(s.is_rap for s in samples):
        sync = [i + 1 for i, s in enumerate(samples) if s.is_rap]
        stbl.append(full_box("stss", 0, 0, u32(len(sync)), *(u32(n) for n in sync)))
    entries: list[tuple[int, int]] = []     # (first_chunk, samples_per_chunk)
    for c, ch in enumerate(chunks):
        # GPAC merges a chunk into the previous entry only when a further chunk follows
        if entries and entries[-1][1] == len(ch) and c != len(chunks) - 1:
            continue
        entries.append((c + 1, len(ch)))
    stbl.append(full_box("stsc", 0, 0, u32(len(entries)),
                         *(u32(f) + u32(n) + u32(1) for f, n in entries)))
    sizes = [len(s.data) for s in samples]
    if sizes and sizes[0] and all(x == sizes[0] for x in sizes):   # 0 would mean "table"
        stbl.append(full_box("stsz", 0, 0, u32(sizes[0]), u32(len(sizes))))
    else:
        stbl.append(full_box("stsz", 0, 0, u32(0), u32(len(sizes)), *(u32(x) for x in sizes)))
    stbl.append(full_box("stco", 0, 0, u32(len(chunk_offsets)),
                         *(u32(o) for o in chunk_offsets)))
    minf = box("minf", full_box("nmhd", 0, 0),
               box("dinf", full_box("dref", 0, 0, u32(1), full_box("url ", 0, 1))),
               box("stbl", *stbl))
    parts.append(box("mdia", mdhd, hdlr, minf))
    return box("trak", *parts)


def write_mp4(tracks: list[TrackSpec], iod: InitialObjectDescriptor | None, *,
              creation_time: int | None = None, signature: str | None = None) -> bytes:
    """The MP4 file bytes (layout: module docstring).  ``creation_time`` in seconds since
    1904 (default: now); ``signature``: the text of a trailing ``free`` box (None: no box)."""
    if not tracks:
        raise EncodeError("an MP4 file needs at least one track")
    ids = [t.track_id for t in tracks]
    if len(set(ids)) != len(ids) or min(ids) < 1:
        raise EncodeError(f"track IDs must be distinct and >= 1, not {ids}")
    ctime = mp4_time_now() if creation_time is None else int(creation_time)
    if not 0 <= ctime < 2 ** 32:
        raise EncodeError(f"creation time {ctime} does not fit 32 bits")
    chunking = []
    for t in tracks:
        st = t.stream
        times = [s.time for s in st.samples]
        if times and times[0] != 0:
            raise EncodeError(f"track {t.track_id}: the first sample must be at time 0 "
                              f"(found {times[0]}; edit lists are not written)")
        for a, b in zip(times, times[1:]):
            if b <= a:
                raise EncodeError(f"track {t.track_id}: sample times must increase "
                                  f"({a} then {b}: MP4Box's 'Same sample time')")
        if not 0 < st.timescale < 2 ** 32:
            raise EncodeError(f"track {t.track_id}: timescale {st.timescale}")
        deltas = [b - a for a, b in zip(times, times[1:])] + ([0] if times else [])
        chunking.append(chunk_samples(times, deltas, st.timescale))
    # mdat order: rounds, one chunk of every unfinished track per round, in track order
    order: list[tuple[int, int]] = []
    for rnd in range(max(len(c) for c in chunking)):
        for k, c in enumerate(chunking):
            if rnd < len(c):
                order.append((k, rnd))
    ftyp = box("ftyp", b"mp42", u32(1), b"isom", b"mp42", b"mp41")

    def moov(offsets):
        durs = [(t.stream.samples[-1].time if t.stream.samples else 0) * MOVIE_TIMESCALE
                // t.stream.timescale for t in tracks]
        mvhd = full_box("mvhd", 0, 0, u32(ctime), u32(ctime), u32(MOVIE_TIMESCALE),
                        u32(max(durs)), u32(0x10000), u16(0x100), bytes(10), _matrix(),
                        bytes(24), u32(max(ids) + 1))
        parts = [mvhd]
        if iod is not None:
            parts.append(full_box("iods", 0, 0, iod.to_bytes()))
        parts += [_trak(t, ctime, offsets[k], chunking[k]) for k, t in enumerate(tracks)]
        return box("moov", *parts)

    offsets = [[0] * len(c) for c in chunking]
    head = len(ftyp) + len(moov(offsets)) + 8
    mdat = bytearray()
    for k, rnd in order:
        offsets[k][rnd] = head + len(mdat)
        for i in chunking[k][rnd]:
            mdat += tracks[k].stream.samples[i].data
    if head + len(mdat) >= 2 ** 32:
        raise EncodeError("file larger than 4 GiB (co64 is not written)")
    out = ftyp + moov(offsets) + box("mdat", bytes(mdat))
    if signature is not None:
        out += box("free", signature.encode("utf-8") + b"\0")
    return out
