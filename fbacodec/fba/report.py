"""What the FBA encoder chose and measured: :class:`EncodeReport` (``FbaEncoded.report``)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Iterator


@dataclass
class EncodeReport:
    """The encoder's report of one stream (``fbacodec encode --json`` prints :meth:`to_json`).

    Sizes: ``bits`` / ``bytes`` of the stream, ``bits_per_frame`` and ``kbps`` over the
    ``frames`` it decodes to (``source_frames`` were given; gaps and identical frames are
    ``skipped_frames``).  Planes: ``planes``, ``intra_planes``, ``forced_intra`` (a difference
    beyond every range forced a new intra plane).  Choices: ``ranges`` and ``range_scope``
    (``period`` or ``stream``), the quantiser of every intra period (``quantisers`` =
    ``(frame, fap_quant, bap_quant)``; ``periods`` with their bits), and for ``--kbps`` the
    ``kbps_target``, whether it was met and how many trial encodings it took.  ``clamps``:
    values beyond what the syntax can carry (clamped; the CLI warns).

    Mapping access (``report["kbps"]``, ``report.get("clamps")``) reads the same fields, for
    code that treats the report as the dict it once was.
    """

    frames: int
    source_frames: int
    planes: int
    intra_planes: int
    forced_intra: int
    skipped_frames: int
    bits: int
    bytes: int
    frame_rate: float
    bits_per_frame: float
    kbps: float
    clamps: int
    short_final_plane_protected: int
    start_codes_inserted: int
    ranges: str
    range_scope: str
    periods: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    quantisers: list = field(default_factory=list)
    kbps_target: float | None = None
    kbps_met: bool | None = None
    kbps_trials: int | None = None

    def to_json(self) -> dict:
        """Plain JSON data (numbers as Python numbers, tuples as lists; the ``kbps_*`` keys only
        when a target was given)."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name.startswith("kbps_") and v is None:
                continue
            out[f.name] = _plain(v)
        return out

    # -- mapping access ---------------------------------------------------------------------
    def __getitem__(self, key: str) -> Any:
        if key not in self._keys():
            raise KeyError(key)
        return getattr(self, key)

    def get(self, key: str, default: Any = None) -> Any:
        return getattr(self, key) if key in self._keys() else default

    def __contains__(self, key: object) -> bool:
        return key in self._keys()

    def keys(self) -> list[str]:
        return self._keys()

    def __iter__(self) -> Iterator[str]:
        return iter(self._keys())

    def _keys(self) -> list[str]:
        return [f.name for f in dataclasses.fields(self)
                if not (f.name.startswith("kbps_") and getattr(self, f.name) is None)]


def _plain(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if hasattr(v, "item") and callable(v.item):
        return v.item()
    return v
