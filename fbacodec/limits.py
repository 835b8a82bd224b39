"""Resource limits of the readers: one place for every bound a hostile input could push against.

A reader given ``limits=None`` uses :func:`current_limits` (the defaults below, or what
:func:`use_limits` / :func:`set_limits` installed, e.g. the CLI's ``--max-frames``).  Every limit
is checked *before* the memory it guards is allocated: a text reader counts as it goes (frames,
nodes, DEF names, nesting) and sizes an MF field or the frame arrays before it builds them.
Exceeding one raises :class:`LimitError`, which names the limit, the number found and the bound,
so that a user who really has such an input knows which knob to turn.

The defaults are far above every real FBA input seen (a 10,000-vertex face has 235 nodes and MF
fields of 30,000 values; a real .fap of seven minutes has 10,800 frames) and low enough that the
largest input they admit stays within about 20 x its size + 100 MB of memory.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
from dataclasses import dataclass
from typing import Iterator

from .errors import LimitError  # noqa: F401  (defined with the other errors; re-exported here)

__all__ = ["Limits", "LimitError", "DEFAULT_LIMITS", "current_limits", "set_limits", "use_limits",
           "resolve"]


@dataclass(frozen=True)
class Limits:
    """Upper bounds on what one input may make a reader build (all counts inclusive)."""

    #: frames of one animation track (frames JSON): 1,000,000 frames = 11 hours at 25 fps.
    max_frames: int = 1_000_000
    #: values (SF elements: a number, a vector, a string, a node) of one MF field.
    max_mf_values: int = 1_000_000
    #: nodes of one scene text (BT, scene JSON), USEs not counted.
    max_nodes: int = 1_000_000
    #: distinct DEF names (nodes and routes) of one scene text.
    max_def_names: int = 262_144
    #: nesting depth of nodes (and IOD descriptors) in a scene text.
    max_depth: int = 200
    #: characters of one string (SFString, SFURL, DEF name, node or field name).
    max_string_length: int = 1 << 20
    #: bytes of the arrays a reader allocates for its result (frames JSON: the frame arrays;
    #: BT / scene JSON: 8 bytes per number of the MF fields), 1 GiB.
    max_decoded_bytes: int = 1 << 30

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"limit {f.name} must be a positive integer, not {v!r}")

    def replace(self, **changes) -> "Limits":
        """A copy with some limits changed (``limits.replace(max_frames=5_000_000)``)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))


DEFAULT_LIMITS = Limits()
_current: contextvars.ContextVar[Limits] = contextvars.ContextVar("fbacodec_limits",
                                                                  default=DEFAULT_LIMITS)


def current_limits() -> Limits:
    """The limits a reader called with ``limits=None`` applies."""
    return _current.get()


def set_limits(limits: Limits | None) -> None:
    """Install ``limits`` (None: the defaults) as the current limits of this context."""
    _current.set(DEFAULT_LIMITS if limits is None else limits)


@contextlib.contextmanager
def use_limits(limits: Limits) -> Iterator[Limits]:
    """``with use_limits(Limits(max_frames=10)): ...``: the limits of the readers in the block."""
    token = _current.set(limits)
    try:
        yield limits
    finally:
        _current.reset(token)


def resolve(limits: Limits | None) -> Limits:
    """``limits``, or the current limits when None (what every reader does first)."""
    if limits is None:
        return _current.get()
    if not isinstance(limits, Limits):
        raise TypeError(f"limits must be a fbacodec.limits.Limits, not {type(limits).__name__}")
    return limits
