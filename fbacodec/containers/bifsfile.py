"""fbacodec's ``.bifs`` file: one BIFS elementary stream (config + timed access units).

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
"""

from __future__ import annotations

import struct

from ..errors import BitstreamError, EncodeError
from .stream import EncodedStream, Sample

__all__ = ["BIFS_MAGIC", "MAX_AUS", "write_bifs_file", "read_bifs_file"]

BIFS_MAGIC = b"FBABIFS\n"
FORMAT_VERSION = 1
MAX_AUS = 1_000_000


def write_bifs_file(stream: EncodedStream) -> bytes:
    """The ``.bifs`` file bytes of ``stream``."""
    oti, dsi, timescale, items = stream
    if oti not in (1, 2):
        raise EncodeError(f"objectTypeIndication must be 1 or 2, not {oti}")
    if not 0 < timescale < 2 ** 32:
        raise EncodeError(f"timescale must be 1..2^32-1, not {timescale}")
    dsi = bytes(dsi)
    if len(dsi) > 0xFFFF:
        raise EncodeError("DSI longer than 65535 bytes")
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
        out += struct.pack(">IBI", t, 1 if rap else 0, len(data)) + data
    return bytes(out)


def _err(msg: str, pos: int, **kw) -> BitstreamError:
    return BitstreamError(msg, 8 * pos, what=".bifs file", **kw)


def read_bifs_file(data: bytes) -> EncodedStream:
    """Parse a ``.bifs`` file."""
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
        aus.append(Sample(t, data[p:p + size], bool(flags & 1)))
        p += size
    if p != n:
        raise _err(f"{n - p} bytes after the last AU", p)
    return EncodedStream(oti, dsi, timescale, aus)
