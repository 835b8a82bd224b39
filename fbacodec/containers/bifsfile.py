"""Files that carry a BIFS elementary stream: fbacodec's ``.bifs`` layout and GPAC's NHNT triple.

``.bifs`` (fbacodec's own container; all integers big-endian)::

    offset     size  field
    0          8     magic  b"FBABIFS\\n"  (46 42 41 42 49 46 53 0A)
    8          1     format version = 1
    9          1     objectTypeIndication: 1 (BIFSConfig) or 2 (BIFSv2Config)
    10         2     L = length of the DecoderSpecificInfo
    12         L     DecoderSpecificInfo = the BIFSConfig bytes (bifs.md §1)
    12+L       4     timescale (ticks per second, > 0)
    16+L       4     N = number of access units
    then N times:
               4     composition time of the AU, in timescale ticks (non-decreasing)
               1     flags: bit 0 (0x01) = random access point; other bits 0
               4     S = size of the AU in bytes
               S     the AU: one BIFSCommandFrame (bifs.md §2.1)

The reader checks the magic, the version, every size against the bytes left, and that nothing
follows the last AU; it raises :class:`~fbacodec.errors.BitstreamError` (positioned in bits)
otherwise.  Limits: at most ``MAX_AUS`` (1,000,000) AUs; AU sizes are bounded by the file.

NHNT (GPAC's "NHNT" import/export format, bifs.md §8): ``base.nhnt`` (index), ``base.media``
(the AUs concatenated) and ``base.info`` (the DSI).  Index header (24 bytes): ``"NHnt"``,
version u8 = 0, streamType u8 (3), objectTypeIndication u8, reserved u16, bufferSizeDB u24,
avgBitrate u32, maxBitrate u32, timescale u32; then 16 bytes per AU: size u24, flags u8
(RAP 0x80 | AUstart 0x40 | AUend 0x20 | frameType in the low 2 bits: 0 for a RAP, 1 otherwise),
offset in ``.media`` u32, CTS u32, DTS u32.  :func:`nhnt_bytes` writes what ``MP4Box -nhnt``
writes for the same AUs (bufferSizeDB 0, maxBitrate 0, avgBitrate = 8 * total bytes * timescale
/ last CTS, 0 for a single AU at time 0), so that the triple is byte-identical to GPAC's and
MP4Box imports it back (wrapper in bifs.md §8).
"""

from __future__ import annotations

import os
import struct

from ..errors import BitstreamError, EncodeError
from ..fileio import write_bytes_atomic

__all__ = ["BIFS_MAGIC", "MAX_AUS", "write_bifs_file", "read_bifs_file", "nhnt_bytes",
           "parse_nhnt", "write_nhnt", "read_nhnt", "write_bifs_stream", "read_bifs_stream"]

BIFS_MAGIC = b"FBABIFS\n"
FORMAT_VERSION = 1
MAX_AUS = 1_000_000


def _au_items(aus):
    for item in aus:
        if len(item) == 2:
            t, data = item
            rap = None
        else:
            t, data, rap = item[0], item[1], item[2]
        yield int(t), bytes(data), rap


def write_bifs_file(oti: int, dsi: bytes, timescale: int, aus) -> bytes:
    """The ``.bifs`` file bytes.  ``aus``: ``(time, au_bytes[, is_rap])`` in decoding order
    (is_rap defaults to True for the first AU, False for the others)."""
    if oti not in (1, 2):
        raise EncodeError(f"objectTypeIndication must be 1 or 2, not {oti}")
    if not 0 < timescale < 2 ** 32:
        raise EncodeError(f"timescale must be 1..2^32-1, not {timescale}")
    dsi = bytes(dsi)
    if len(dsi) > 0xFFFF:
        raise EncodeError("DSI longer than 65535 bytes")
    items = list(_au_items(aus))
    if len(items) > MAX_AUS:
        raise EncodeError(f"more than {MAX_AUS} access units")
    out = bytearray(BIFS_MAGIC)
    out += struct.pack(">BBH", FORMAT_VERSION, oti, len(dsi)) + dsi
    out += struct.pack(">II", timescale, len(items))
    last = 0
    for k, (t, data, rap) in enumerate(items):
        if not 0 <= t < 2 ** 32:
            raise EncodeError(f"AU {k}: time {t} does not fit 32 bits")
        if t < last:
            raise EncodeError(f"AU {k}: time {t} before the previous AU's {last}")
        last = t
        if len(data) >= 2 ** 32:
            raise EncodeError(f"AU {k} too large")
        rap = (k == 0) if rap is None else bool(rap)
        out += struct.pack(">IBI", t, 1 if rap else 0, len(data)) + data
    return bytes(out)


def _err(msg: str, pos: int, **kw) -> BitstreamError:
    return BitstreamError(msg, 8 * pos, what=".bifs file", **kw)


def read_bifs_file(data: bytes):
    """Parse a ``.bifs`` file -> ``(oti, dsi, timescale, [(time, au_bytes, is_rap), ...])``."""
    data = bytes(data)
    n = len(data)
    if n < 12 or data[:8] != BIFS_MAGIC:
        raise _err("not an fbacodec .bifs file (bad magic)", 0, expected=BIFS_MAGIC,
                   found=data[:8])
    version, oti, dsi_len = struct.unpack_from(">BBH", data, 8)
    if version != FORMAT_VERSION:
        raise _err(f"unsupported .bifs format version {version}", 8, expected=FORMAT_VERSION,
                   found=version)
    if oti not in (1, 2):
        raise _err(f"bad objectTypeIndication {oti}", 9, expected="1 or 2", found=oti)
    p = 12
    if p + dsi_len + 8 > n:
        raise _err(f"truncated: DSI of {dsi_len} bytes and the stream header need "
                   f"{dsi_len + 8} bytes, {n - p} left", p)
    dsi = data[p:p + dsi_len]
    p += dsi_len
    timescale, count = struct.unpack_from(">II", data, p)
    if timescale == 0:
        raise _err("timescale 0", p)
    if count > MAX_AUS or count * 9 > n - p - 8:
        raise _err(f"AU count {count} does not fit the {n - p - 8} bytes left", p + 4)
    p += 8
    aus = []
    last = 0
    for k in range(count):
        if p + 9 > n:
            raise _err(f"truncated: header of AU {k} needs 9 bytes, {n - p} left", p)
        t, flags, size = struct.unpack_from(">IBI", data, p)
        if t < last:
            raise _err(f"AU {k}: time {t} before the previous AU's {last}", p)
        if flags & ~1:
            raise _err(f"AU {k}: reserved flag bits set ({flags:#04x})", p + 4)
        last = t
        p += 9
        if size > n - p:
            raise _err(f"truncated: AU {k} of {size} bytes, {n - p} left", p - 4)
        aus.append((t, data[p:p + size], bool(flags & 1)))
        p += size
    if p != n:
        raise _err(f"{n - p} bytes after the last AU", p)
    return oti, dsi, timescale, aus


# --- NHNT --------------------------------------------------------------------------------------

def nhnt_bytes(oti: int, dsi: bytes, timescale: int, aus, *, stream_type: int = 3):
    """``(nhnt, media, info)`` bytes as ``MP4Box -nhnt`` writes them for these AUs."""
    items = list(_au_items(aus))
    media = bytearray()
    total = sum(len(d) for _, d, _ in items)
    last_cts = items[-1][0] if items else 0
    avg = (8 * total * timescale) // last_cts if last_cts > 0 else 0
    if not (0 <= avg < 2 ** 32 and 0 < timescale < 2 ** 32):
        raise EncodeError("NHNT bitrate/timescale out of range")
    idx = bytearray(b"NHnt")
    idx += struct.pack(">BBBH", 0, stream_type, oti, 0)
    idx += (0).to_bytes(3, "big")                    # bufferSizeDB
    idx += struct.pack(">III", avg, 0, timescale)
    for k, (t, data, rap) in enumerate(items):
        rap = (k == 0) if rap is None else bool(rap)
        if len(data) >= 2 ** 24:
            raise EncodeError(f"AU {k}: {len(data)} bytes do not fit NHNT's 24-bit size")
        if not 0 <= t < 2 ** 32 or len(media) >= 2 ** 32:
            raise EncodeError(f"AU {k}: time or offset does not fit NHNT's 32 bits")
        flags = 0x60 | (0x80 if rap else 0x01)
        idx += len(data).to_bytes(3, "big") + struct.pack(">BIII", flags, len(media), t, t)
        media += data
    return bytes(idx), bytes(media), bytes(dsi)


def parse_nhnt(nhnt: bytes, media: bytes, info: bytes = b""):
    """Parse an NHNT index and its media -> ``(oti, dsi, timescale, [(cts, au, is_rap)])``."""
    nhnt = bytes(nhnt)
    media = bytes(media)
    if len(nhnt) < 24 or nhnt[:4] != b"NHnt":
        raise BitstreamError("not an NHNT index (bad magic)", 0, what="NHNT", expected=b"NHnt",
                             found=nhnt[:4])
    version, stream_type, oti = nhnt[4], nhnt[5], nhnt[6]
    if version != 0:
        raise BitstreamError(f"unsupported NHNT version {version}", 32, what="NHNT")
    if stream_type != 3:
        raise BitstreamError(f"NHNT stream type {stream_type} is not a scene description "
                             f"stream", 40, what="NHNT", expected=3, found=stream_type)
    timescale = struct.unpack_from(">I", nhnt, 20)[0]
    if timescale == 0:
        raise BitstreamError("NHNT timescale 0", 160, what="NHNT")
    if (len(nhnt) - 24) % 16:
        raise BitstreamError(f"NHNT index of {len(nhnt)} bytes is not 24 + 16*k", 8 * len(nhnt),
                             what="NHNT")
    aus = []
    for k, o in enumerate(range(24, len(nhnt), 16)):
        size = int.from_bytes(nhnt[o:o + 3], "big")
        flags = nhnt[o + 3]
        off, cts, _dts = struct.unpack_from(">III", nhnt, o + 4)
        if off + size > len(media):
            raise BitstreamError(f"AU {k}: {size} bytes at offset {off} exceed the media's "
                                 f"{len(media)} bytes", 8 * o, what="NHNT")
        aus.append((cts, media[off:off + size], bool(flags & 0x80)))
    return oti, bytes(info), timescale, aus


def write_nhnt(base_path, oti: int, dsi: bytes, timescale: int, aus) -> None:
    """Write ``base.nhnt``, ``base.media`` and ``base.info`` (MP4Box can import them)."""
    nhnt, media, info = nhnt_bytes(oti, dsi, timescale, aus)
    base = os.fspath(base_path)
    write_bytes_atomic(base + ".media", media)
    write_bytes_atomic(base + ".info", info)
    write_bytes_atomic(base + ".nhnt", nhnt)


def read_nhnt(base_path):
    """Read ``base.nhnt`` / ``base.media`` / ``base.info`` (``.info`` may be absent: DSI b"")."""
    base = os.fspath(base_path)
    with open(base + ".nhnt", "rb") as f:
        nhnt = f.read()
    with open(base + ".media", "rb") as f:
        media = f.read()
    info = b""
    if os.path.exists(base + ".info"):
        with open(base + ".info", "rb") as f:
            info = f.read()
    return parse_nhnt(nhnt, media, info)


# --- whole streams -------------------------------------------------------------------------

def write_bifs_stream(stream, **encode_opts) -> bytes:
    """Encode a :class:`~fbacodec.scene.model.BifsStream` (``encode_stream`` options) into
    ``.bifs`` file bytes."""
    from ..bifs.codec import encode_stream
    dsi, oti, aus = encode_stream(stream, **encode_opts)
    return write_bifs_file(oti, dsi, stream.timescale,
                           [(au.time, data, au.is_rap)
                            for au, data in zip(stream.access_units, aus)])


def read_bifs_stream(data: bytes, **decode_opts):
    """Decode ``.bifs`` file bytes into a :class:`~fbacodec.scene.model.BifsStream`."""
    from ..bifs.codec import decode_stream
    oti, dsi, timescale, aus = read_bifs_file(data)
    return decode_stream(dsi, oti, aus, timescale=timescale, **decode_opts)
