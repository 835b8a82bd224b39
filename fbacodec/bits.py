"""The one bit reader and bit writer of fbacodec (MSB first, no implicit alignment).

Both FBA and BIFS are big-endian bit streams: ``u(n)`` is an unsigned n-bit integer, most
significant bit first.  The reader raises :class:`~fbacodec.errors.EndOfStreamError` with the bit
position when a read goes past the end; every other syntax error is raised by the layer above
through :meth:`BitReader.error`, so that messages always carry a position.

The arithmetic coders work on single bits; they may use ``reader.bits`` (a ``bitarray``) and
``reader.pos`` directly in their hot loops, and must leave ``pos`` consistent.
"""

from __future__ import annotations

import struct

from bitarray import bitarray
from bitarray.util import ba2int, int2ba

from .errors import BitstreamError, EndOfStreamError

__all__ = ["BitReader", "BitWriter", "bitsize"]


def bitsize(v: int) -> int:
    """Smallest k >= 0 with v <= 2**k - 1 (BIFS ``gf_get_bit_size``): bitsize(0) = 0."""
    return int(v).bit_length() if v > 0 else 0


class BitReader:
    """Reads MSB-first fields from ``data`` (bytes or bitarray) between bit ``start`` and ``end``.

    ``what`` names the stream in error messages ("FBA stream", "BIFS AU 3", ...).
    """

    __slots__ = ("bits", "pos", "end", "what")

    def __init__(self, data, start: int = 0, end: int | None = None, *, what: str = "stream"):
        if isinstance(data, bitarray):
            bits = data
        else:
            bits = bitarray(endian="big")
            bits.frombytes(bytes(data))
        self.bits = bits
        self.pos = start
        self.end = len(bits) if end is None else end
        self.what = what

    # -- state -------------------------------------------------------------------------------
    def remaining(self) -> int:
        return self.end - self.pos

    def at_end(self) -> bool:
        return self.pos >= self.end

    def is_aligned(self) -> bool:
        return self.pos % 8 == 0

    def error(self, message: str, *, pos: int | None = None, expected=None, found=None,
              cls=BitstreamError) -> BitstreamError:
        """Build (not raise) a positioned error: ``raise reader.error("...")``."""
        return cls(message, self.pos if pos is None else pos, expected=expected, found=found,
                   what=self.what)

    def need(self, n: int, what: str = "") -> None:
        """Raise EndOfStreamError unless ``n`` more bits are available."""
        if n < 0 or self.pos + n > self.end:
            raise self.error(f"truncated: {what or 'field'} needs {n} bits, "
                             f"{max(self.end - self.pos, 0)} left", cls=EndOfStreamError)

    # -- reads -------------------------------------------------------------------------------
    def read(self, n: int, what: str = "") -> int:
        """Read ``u(n)``; ``u(0)`` is 0."""
        if n == 0:
            return 0
        p = self.pos
        q = p + n
        if q > self.end:
            self.need(n, what)
        self.pos = q
        if n == 1:
            return self.bits[p]
        if n > 1:       # (int() of the '01' text: about twice as fast as ba2int for a field)
            return int(self.bits[p:q].to01(), 2)
        return ba2int(self.bits[p:q])

    def read_bit(self, what: str = "") -> int:
        p = self.pos
        if p >= self.end:
            self.need(1, what)
        self.pos = p + 1
        return self.bits[p]

    def read_signed(self, n: int, what: str = "") -> int:
        """Read n bits as two's complement."""
        v = self.read(n, what)
        if n and v >> (n - 1):
            v -= 1 << n
        return v

    def peek(self, n: int) -> int:
        """The next n bits without consuming them; bits past the end read as 0."""
        if n == 0:
            return 0
        p = self.pos
        avail = min(n, max(self.end - p, 0))
        v = ba2int(self.bits[p:p + avail]) if avail else 0
        return v << (n - avail)

    def skip(self, n: int, what: str = "") -> None:
        self.need(n, what)
        self.pos += n

    def seek(self, pos: int) -> None:
        if not 0 <= pos <= self.end:
            raise self.error(f"seek to bit {pos} outside the stream (0..{self.end})",
                             cls=EndOfStreamError)
        self.pos = pos

    def align(self) -> None:
        """Skip to the next byte boundary (nothing if aligned)."""
        self.pos = min((self.pos + 7) // 8 * 8, max(self.end, self.pos))

    def read_bytes(self, n: int, what: str = "") -> bytes:
        self.need(8 * n, what)
        p = self.pos
        self.pos = p + 8 * n
        return self.bits[p:p + 8 * n].tobytes()

    def read_float32(self, what: str = "") -> float:
        return struct.unpack(">f", self.read(32, what).to_bytes(4, "big"))[0]

    def read_float64(self, what: str = "") -> float:
        return struct.unpack(">d", self.read(64, what).to_bytes(8, "big"))[0]

    def find(self, pattern: int, nbits: int, start: int | None = None, *, aligned: bool = True) -> int:
        """Position of the first occurrence of ``pattern`` (``nbits`` wide) at or after ``start``
        (byte-aligned positions only when ``aligned``); -1 if absent.  Does not move ``pos``."""
        p = self.pos if start is None else start
        needle = int2ba(pattern, nbits, endian="big")
        while True:
            i = self.bits.find(needle, p, self.end)
            if i < 0:
                return -1
            if not aligned or i % 8 == 0:
                return i
            p = i + 1

    def find_start_code(self, start: int | None = None, prefix: int = 0x000001) -> int:
        """Position of the next byte-aligned 24-bit start-code prefix ``0x000001``; -1 if none."""
        return self.find(prefix, 24, start, aligned=True)

    def __repr__(self) -> str:
        return f"BitReader({self.what!r}, pos={self.pos}, end={self.end})"


class BitWriter:
    """Accumulates MSB-first fields; ``getvalue()`` pads with zeros to a byte boundary."""

    __slots__ = ("bits",)

    def __init__(self):
        self.bits = bitarray(endian="big")

    @property
    def pos(self) -> int:
        return len(self.bits)

    def __len__(self) -> int:
        return len(self.bits)

    def write(self, value: int, n: int) -> None:
        """Write ``u(n)``: the low n bits of ``value`` (two's complement for negatives)."""
        if n == 0:
            return
        if n == 1:
            self.bits.append(value & 1)
            return
        # (the '0'/'1' text of the value: about twice as fast as int2ba for a field)
        self.bits.extend(format(value & ((1 << n) - 1), f"0{n}b") if n > 0
                         else int2ba(value & ((1 << n) - 1), n, endian="big"))

    def write_checked(self, value: int, n: int, what: str = "field") -> None:
        """Write ``u(n)`` after checking 0 <= value < 2**n (encoder-side guard)."""
        from .errors import EncodeError
        if not 0 <= value < (1 << n) and not (n == 0 and value == 0):
            raise EncodeError(f"{what} = {value} does not fit in {n} bits")
        self.write(value, n)

    def write_bit(self, b: int) -> None:
        self.bits.append(b)

    def write_bits(self, bits: bitarray) -> None:
        self.bits.extend(bits)

    def write_bytes(self, data: bytes) -> None:
        self.bits.frombytes(bytes(data)) if self.pos % 8 == 0 else self.bits.extend(_ba(data))

    def write_codes(self, codes, n: int) -> None:
        """Write every value of an integer array as ``u(n)`` (1 <= n <= 32), in order: the
        low n bits of each, as :meth:`write` would, in one numpy pass."""
        import numpy as np          # (here: the bit layer itself does not need numpy)
        c = np.ascontiguousarray(np.asarray(codes, dtype=np.int64).ravel() & ((1 << n) - 1),
                                 dtype=">u4")
        bits = np.unpackbits(c.view(np.uint8).reshape(-1, 32 // 8), axis=1)
        chunk = bitarray(endian="big")
        chunk.frombytes(np.packbits(bits[:, 32 - n:]).tobytes())
        del chunk[len(c) * n:]
        self.bits.extend(chunk)

    def write_float32(self, v: float) -> None:
        self.bits.extend(_ba(struct.pack(">f", v)))

    def write_float64(self, v: float) -> None:
        self.bits.extend(_ba(struct.pack(">d", v)))

    def is_aligned(self) -> bool:
        return len(self.bits) % 8 == 0

    def align(self, fill: int = 0) -> None:
        r = (-len(self.bits)) % 8
        if r:
            self.bits.extend([fill] * r)

    def getvalue(self) -> bytes:
        """The bytes written so far, zero-padded to a whole byte (does not modify the writer)."""
        return self.bits.tobytes()

    def to01(self) -> str:
        return self.bits.to01()


def _ba(data: bytes) -> bitarray:
    b = bitarray(endian="big")
    b.frombytes(data)
    return b
