"""The one typed form of an encoded elementary stream, shared by every container.

A ``.bifs`` file, an NHNT triple and an MP4 track all carry the same thing: the decoder
configuration of one elementary stream (objectTypeIndication and DecoderSpecificInfo, e.g. a
BIFSConfig), a timescale, and timed access units.  Readers return an :class:`EncodedStream`,
writers take one, and the codecs produce and consume it, so no layer passes tuples whose order
or length has to be remembered.

Both types are NamedTuples: immutable, typed, and cheap (an access unit is one tuple).
"""

from __future__ import annotations

from typing import Iterable, NamedTuple

__all__ = ["Sample", "EncodedStream"]


class Sample(NamedTuple):
    """One access unit: its composition time in timescale ticks, its bytes, and whether a
    decoder may start there (a random access point, MP4's sync sample)."""

    time: int
    data: bytes
    is_rap: bool


class EncodedStream(NamedTuple):
    """An elementary stream: ``oti`` (objectTypeIndication: 1 = BIFSConfig, 2 = BIFSv2Config for
    BIFS), ``dsi`` (the DecoderSpecificInfo bytes), ``timescale`` (ticks per second) and the
    access units in decoding order."""

    oti: int
    dsi: bytes
    timescale: int
    samples: list[Sample]

    @classmethod
    def of(cls, oti: int, dsi: bytes, samples: Iterable[Sample | tuple], timescale: int = 1000
           ) -> "EncodedStream":
        """Build one from Samples, ``(time, data, is_rap)`` triples or ``(time, data)`` pairs (a
        pair is a random access point when it is the first access unit, as a stream starts)."""
        out = []
        for k, item in enumerate(samples):
            t, d, *rest = item
            out.append(Sample(int(t), bytes(d), bool(rest[0]) if rest else k == 0))
        return cls(int(oti), bytes(dsi), int(timescale), out)

    @property
    def payloads(self) -> list[bytes]:
        """The access units' bytes, in order."""
        return [s.data for s in self.samples]

    @property
    def total_bytes(self) -> int:
        return sum(len(s.data) for s in self.samples)
