"""ISO base media file boxes (ISO/IEC 14496-12): a small reader and writer of our own.

A box is ``u32 size, 4cc type`` (``size == 1``: a u64 ``largesize`` follows; ``size == 0``: the
box runs to the end of the file), then its payload; a *full box* starts its payload with
``u8 version, u24 flags``.  Container boxes hold only boxes; every other payload is kept as
bytes and read by the caller.  pymp4 is not used: it lacks iods, nmhd, tref and every MPEG-4
descriptor (mp4.md §5).

Reading checks every size against its parent and raises :class:`~fbacodec.errors.BitstreamError`
positioned at the box header (bit position = 8 x file offset) for a truncated header, a size
below the header, a box running past its parent (or the file), and nesting deeper than
``MAX_DEPTH``.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

from ...errors import BitstreamError

__all__ = ["Box", "CONTAINERS", "MAX_DEPTH", "parse_boxes", "box", "full_box", "u8", "u16",
           "u24", "u32", "u64", "mp4_error", "Payload"]

#: boxes whose payload is a sequence of boxes (``meta`` is a full box: 4 bytes first)
CONTAINERS = frozenset({"moov", "trak", "mdia", "minf", "dinf", "stbl", "edts", "udta",
                        "mvex", "moof", "traf", "mfra", "tref", "meta", "ilst"})
FULL_CONTAINERS = frozenset({"meta"})
MAX_DEPTH = 16


def mp4_error(message: str, offset: int, **kw) -> BitstreamError:
    """A BitstreamError at file byte ``offset``."""
    return BitstreamError(message, 8 * offset, what="MP4 file", **kw)


@dataclass(eq=False)
class Box:
    """One box: ``offset`` (of its header in the file), ``size`` (header included),
    ``header`` (8 or 16 bytes), the payload bytes and, for containers, the children."""

    type: str
    offset: int
    size: int
    header: int
    payload: bytes
    children: list["Box"] = field(default_factory=list)

    @property
    def payload_offset(self) -> int:
        return self.offset + self.header

    def find(self, *path: str) -> "Box | None":
        """The first descendant along ``path`` (box types), or None."""
        node: Box | None = self
        for t in path:
            node = next((c for c in node.children if c.type == t), None) if node else None
        return node

    def find_all(self, t: str) -> list["Box"]:
        return [c for c in self.children if c.type == t]

    def reader(self, skip: int = 0) -> "Payload":
        return Payload(self.payload, self.payload_offset, self.type, skip)

    def __repr__(self) -> str:
        return f"<Box {self.type} @{self.offset} size {self.size}>"


class Payload:
    """Sequential big-endian reads from a box payload; running past its end is a positioned
    BitstreamError naming the box."""

    __slots__ = ("data", "base", "pos", "what")

    def __init__(self, data: bytes, base: int, what: str, pos: int = 0):
        self.data, self.base, self.pos, self.what = data, base, pos, what

    def need(self, n: int, what: str = "") -> None:
        if self.pos + n > len(self.data):
            raise mp4_error(f"'{self.what}' box truncated: {what or 'field'} needs {n} bytes, "
                            f"{len(self.data) - self.pos} left", self.base + self.pos)

    def unpack(self, fmt: str, what: str = ""):
        n = struct.calcsize(fmt)
        self.need(n, what)
        v = struct.unpack_from(fmt, self.data, self.pos)
        self.pos += n
        return v

    def u8(self, what=""):
        return self.unpack(">B", what)[0]

    def u16(self, what=""):
        return self.unpack(">H", what)[0]

    def u24(self, what=""):
        self.need(3, what)
        v = int.from_bytes(self.data[self.pos:self.pos + 3], "big")
        self.pos += 3
        return v

    def u32(self, what=""):
        return self.unpack(">I", what)[0]

    def u64(self, what=""):
        return self.unpack(">Q", what)[0]

    def bytes(self, n: int, what: str = "") -> bytes:
        self.need(n, what)
        v = self.data[self.pos:self.pos + n]
        self.pos += n
        return bytes(v)

    def rest(self) -> bytes:
        v = self.data[self.pos:]
        self.pos = len(self.data)
        return bytes(v)

    def remaining(self) -> int:
        return len(self.data) - self.pos

    @property
    def offset(self) -> int:
        return self.base + self.pos

    def version_flags(self) -> tuple[int, int]:
        v = self.u8("version")
        return v, self.u24("flags")

    def table(self, count: int, fmt: str, what: str) -> list:
        """``count`` records of ``fmt``; the count is checked against the bytes left before
        anything is allocated (a hostile count cannot make us allocate)."""
        n = struct.calcsize(fmt)
        if count * n > self.remaining():
            raise mp4_error(f"'{self.what}' box: {count} {what} need {count * n} bytes, "
                            f"{self.remaining()} left", self.base + self.pos)
        out = list(struct.iter_unpack(fmt, self.data[self.pos:self.pos + count * n]))
        self.pos += count * n
        return out


def parse_boxes(data: bytes, start: int = 0, end: int | None = None, *, depth: int = 0,
                parent: str = "file") -> list[Box]:
    """The boxes of ``data[start:end]`` (recursing into containers)."""
    end = len(data) if end is None else end
    out: list[Box] = []
    if depth > MAX_DEPTH:
        raise mp4_error(f"boxes nested deeper than {MAX_DEPTH}", start)
    p = start
    while p < end:
        if end - p < 8:
            raise mp4_error(f"truncated box header in '{parent}': 8 bytes needed, {end - p} "
                            f"left", p)
        size, raw_type = struct.unpack_from(">I4s", data, p)
        btype = raw_type.decode("latin-1")
        header = 8
        if size == 1:
            if end - p < 16:
                raise mp4_error(f"truncated 64-bit size of box '{btype}'", p)
            size = struct.unpack_from(">Q", data, p + 8)[0]
            header = 16
        elif size == 0:
            size = end - p
        if size < header:
            raise mp4_error(f"box '{btype}' has size {size}, less than its {header}-byte "
                            f"header", p, found=size)
        if p + size > end:
            where = "the file" if parent == "file" else f"its parent '{parent}'"
            raise mp4_error(f"box '{btype}' of {size} bytes runs past the end of {where} "
                            f"({end - p} bytes left)", p, found=size, expected=f"<= {end - p}")
        payload = data[p + header:p + size]
        b = Box(btype, p, size, header, payload)
        if btype in CONTAINERS:
            skip = 4 if btype in FULL_CONTAINERS else 0
            if btype == "tref":
                # tref children are typed reference lists, kept as payload boxes (no recursion)
                b.children = parse_boxes(data, p + header, p + size, depth=depth + 1,
                                         parent=btype)
                for c in b.children:
                    c.children = []
            elif btype == "udta" or (btype == "meta" and size - header < 4):
                b.children = []     # user data: kept raw, never needed to decode
            else:
                b.children = parse_boxes(data, p + header + skip, p + size, depth=depth + 1,
                                         parent=btype)
        out.append(b)
        p += size
    return out


# --- writing ------------------------------------------------------------------------------

def u8(v: int) -> bytes:
    return struct.pack(">B", v)


def u16(v: int) -> bytes:
    return struct.pack(">H", v)


def u24(v: int) -> bytes:
    return int(v).to_bytes(3, "big")


def u32(v: int) -> bytes:
    return struct.pack(">I", v)


def u64(v: int) -> bytes:
    return struct.pack(">Q", v)


def box(btype: str, *payload: bytes) -> bytes:
    """A box of ``btype`` around the concatenated ``payload`` parts (32-bit size)."""
    body = b"".join(payload)
    size = 8 + len(body)
    if size >= 2 ** 32:
        return struct.pack(">I4sQ", 1, btype.encode("latin-1"), size + 8) + body
    return struct.pack(">I4s", size, btype.encode("latin-1")) + body


def full_box(btype: str, version: int, flags: int, *payload: bytes) -> bytes:
    return box(btype, u8(version), u24(flags), *payload)
