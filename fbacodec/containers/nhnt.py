"""GPAC's NHNT triple: one elementary stream as three files, as ``MP4Box -nhnt`` exports them.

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

from ..errors import BitstreamError, EncodeError, FbaCodecError
from .stream import EncodedStream, Sample

__all__ = ["NHNT_PARTS", "NhntFileError", "nhnt_bytes", "parse_nhnt", "nhnt_base",
           "read_nhnt_triple", "read_nhnt"]

#: the three files of a triple, in the order nhnt_bytes returns them
NHNT_PARTS = (".nhnt", ".media", ".info")


class NhntFileError(FbaCodecError):
    """A part of an NHNT triple is missing or unreadable."""


# --- NHNT --------------------------------------------------------------------------------------

def nhnt_bytes(stream: EncodedStream, *, stream_type: int = 3) -> tuple[bytes, bytes, bytes]:
    """``(nhnt, media, info)`` bytes as ``MP4Box -nhnt`` writes them for ``stream``."""
    oti, dsi, timescale, items = stream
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
        if len(data) >= 2 ** 24:
            raise EncodeError(f"AU {k}: {len(data)} bytes do not fit NHNT's 24-bit size")
        if not 0 <= t < 2 ** 32 or len(media) >= 2 ** 32:
            raise EncodeError(f"AU {k}: time or offset does not fit NHNT's 32 bits")
        flags = 0x60 | (0x80 if rap else 0x01)
        idx += len(data).to_bytes(3, "big") + struct.pack(">BIII", flags, len(media), t, t)
        media += data
    return bytes(idx), bytes(media), bytes(dsi)


def parse_nhnt(nhnt: bytes, media: bytes, info: bytes = b"") -> EncodedStream:
    """Parse an NHNT index, its media and its info (the DSI)."""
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
        aus.append(Sample(cts, media[off:off + size], bool(flags & 0x80)))
    return EncodedStream(oti, bytes(info), timescale, aus)


def nhnt_base(path: str | os.PathLike) -> str:
    """The base name of an NHNT triple from any of its three paths (or the base itself)."""
    p = os.fspath(path)
    for ext in NHNT_PARTS:
        if p.lower().endswith(ext):
            return p[: -len(ext)]
    return p


def read_nhnt_triple(path: str | os.PathLike) -> tuple[bytes, bytes, bytes]:
    """The bytes of ``base.nhnt``, ``base.media`` and ``base.info`` (``.info`` may be absent:
    an empty DSI).  ``path``: any of the three, or the base name.  A missing part is an
    :class:`NhntFileError` naming it."""
    base = nhnt_base(path)
    parts = []
    for ext in NHNT_PARTS:
        name = base + ext
        if not os.path.isfile(name):
            if ext == ".info":
                parts.append(b"")
                continue
            raise NhntFileError(f"{name}: missing (an NHNT stream is {base}.nhnt, {base}.media "
                                f"and {base}.info)")
        try:
            with open(name, "rb") as f:
                parts.append(f.read())
        except OSError as e:
            raise NhntFileError(f"{name}: cannot read ({e.strerror or e})") from None
    return parts[0], parts[1], parts[2]


def read_nhnt(path: str | os.PathLike) -> EncodedStream:
    """Read and parse an NHNT triple (``path``: any of its files or the base name)."""
    return parse_nhnt(*read_nhnt_triple(path))
