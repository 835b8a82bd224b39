"""Animation data as plain objects: what file readers produce and the FBA codec consumes.

A :class:`FapTrack` holds F frames of the 68 FAPs, a :class:`BapTrack` F frames of the 296 BAPs,
as numpy arrays (one row per frame).  Column ``k - 1`` is parameter ``k`` (FAP 1..68, BAP 1..296).
Values are the integers of the standard (FAPU units, 1e-5 rad for BAP rotations); a value whose
mask bit is 0 is not transmitted and is stored as 0.  FAP 1 (viseme) and FAP 2 (expression) are
structured: their sub-parameters live in ``viseme`` and ``expression`` and their columns in
``values`` stay 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .tables import NUM_BAPS, NUM_FAPS

# Sub-parameter order of FAP 1 and FAP 2 (fba-stream.md §6.4, file-formats.md §1).
VISEME_FIELDS = ("viseme_select1", "viseme_select2", "viseme_blend", "viseme_def")
EXPRESSION_FIELDS = ("expression_select1", "expression_intensity1", "expression_select2",
                     "expression_intensity2", "init_face", "expression_def")


def _int_array(a, shape) -> np.ndarray:
    a = np.asarray(a, dtype=np.int64)
    if a.shape != shape:
        raise ValueError(f"expected an array of shape {shape}, got {a.shape}")
    return a


@dataclass
class FapTrack:
    """Face animation: F frames of FAPs."""

    frame_rate: float
    frame_numbers: np.ndarray          # (F,) int64, the source's frame numbers (gaps allowed)
    mask: np.ndarray                   # (F, 68) bool
    values: np.ndarray                 # (F, 68) int64; columns 0 and 1 unused (see viseme/expression)
    viseme: np.ndarray                 # (F, 4) int64, VISEME_FIELDS
    expression: np.ndarray             # (F, 6) int64, EXPRESSION_FIELDS
    name: str = ""

    @classmethod
    def empty(cls, nframes: int, frame_rate: float = 25.0, name: str = "") -> "FapTrack":
        return cls(frame_rate, np.arange(nframes, dtype=np.int64),
                   np.zeros((nframes, NUM_FAPS), bool), np.zeros((nframes, NUM_FAPS), np.int64),
                   np.zeros((nframes, 4), np.int64), np.zeros((nframes, 6), np.int64), name)

    def __post_init__(self):
        n = len(self.frame_numbers)
        self.frame_numbers = _int_array(self.frame_numbers, (n,))
        self.mask = np.asarray(self.mask, dtype=bool).reshape(n, NUM_FAPS)
        self.values = _int_array(self.values, (n, NUM_FAPS))
        self.viseme = _int_array(self.viseme, (n, 4))
        self.expression = _int_array(self.expression, (n, 6))

    @property
    def nframes(self) -> int:
        return len(self.frame_numbers)

    def equals(self, other: "FapTrack") -> bool:
        return (self.nframes == other.nframes and np.array_equal(self.frame_numbers, other.frame_numbers)
                and np.array_equal(self.mask, other.mask) and np.array_equal(self.values, other.values)
                and np.array_equal(self.viseme, other.viseme)
                and np.array_equal(self.expression, other.expression))


@dataclass
class BapTrack:
    """Body animation: F frames of BAPs."""

    frame_rate: float
    frame_numbers: np.ndarray          # (F,) int64
    mask: np.ndarray                   # (F, 296) bool
    values: np.ndarray                 # (F, 296) int64
    name: str = ""

    @classmethod
    def empty(cls, nframes: int, frame_rate: float = 25.0, name: str = "") -> "BapTrack":
        return cls(frame_rate, np.arange(nframes, dtype=np.int64),
                   np.zeros((nframes, NUM_BAPS), bool), np.zeros((nframes, NUM_BAPS), np.int64), name)

    def __post_init__(self):
        n = len(self.frame_numbers)
        self.frame_numbers = _int_array(self.frame_numbers, (n,))
        self.mask = np.asarray(self.mask, dtype=bool).reshape(n, NUM_BAPS)
        self.values = _int_array(self.values, (n, NUM_BAPS))

    @property
    def nframes(self) -> int:
        return len(self.frame_numbers)

    def equals(self, other: "BapTrack") -> bool:
        return (self.nframes == other.nframes and np.array_equal(self.frame_numbers, other.frame_numbers)
                and np.array_equal(self.mask, other.mask) and np.array_equal(self.values, other.values))


@dataclass
class Animation:
    """What one FBA stream carries: a face track, a body track, or both (same frames)."""

    face: FapTrack | None = None
    body: BapTrack | None = None
    info: dict = field(default_factory=dict)   # free-form: source names, warnings, etc.

    @property
    def frame_rate(self) -> float:
        t = self.face or self.body
        return t.frame_rate if t is not None else 25.0


def merge_animations(parts: list[tuple[str, Animation]]) -> Animation:
    """One Animation from several ``(source name, animation)`` inputs: at most one face track and
    one body track in all (a stream carries one of each)."""
    from .errors import EncodeError
    tracks: dict[str, tuple[object, str]] = {}
    info: dict = {}
    for name, anim in parts:
        for attr in ("face", "body"):
            track = getattr(anim, attr)
            if track is None:
                continue
            if attr in tracks:
                raise EncodeError(f"two {attr} tracks given ({tracks[attr][1]} and {name}); "
                                  f"a stream carries one face and one body")
            tracks[attr] = (track, name)
        info.update(getattr(anim, "info", {}) or {})
    info["sources"] = [name for name, _ in parts]
    return Animation(face=tracks.get("face", (None,))[0], body=tracks.get("body", (None,))[0],
                     info=info)
