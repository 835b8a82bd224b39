"""Which implementation codes symbols: the compiled core (C extensions built by ``pip install``
when a compiler is present) or the pure-Python reference.

``FBACODEC_PURE=1`` in the environment (read at import) forces the pure path; :func:`pure` does
the same for a block of code (tests compare both paths in one process).  Both paths give the same
bytes and the same decoded values; the compiled one hands anything unusual (errors, hostile data)
back to the pure code, so errors and warnings are the pure path's.
"""

from __future__ import annotations

import contextlib
import importlib
import os

__all__ = ["fba_core", "text_core", "pmf_core", "implementation", "pure", "compiled_available"]

_FORCED_PURE = os.environ.get("FBACODEC_PURE", "").strip() not in ("", "0")
_forced = _FORCED_PURE
_modules: dict[str, object] = {}


def _load(name: str):
    if name not in _modules:
        try:
            _modules[name] = importlib.import_module(name)
        except ImportError:
            _modules[name] = None
    return _modules[name]


def compiled_available() -> bool:
    """True when the compiled core was built (whether or not it is in use)."""
    return _load("fbacodec.fba._fbacore") is not None


def _core(name: str):
    """Extension ``name`` (loaded once), or None on the pure path or when it is not built."""
    if _forced:
        return None
    m = _modules.get(name, False)
    return _load(name) if m is False else m


def fba_core():
    """The ``fbacodec.fba._fbacore`` extension, or None on the pure path."""
    return _core("fbacodec.fba._fbacore")


def pmf_core():
    """The ``fbacodec.bifs._pmfcore`` extension (BIFS predictive MF fields), or None on the
    pure path."""
    return _core("fbacodec.bifs._pmfcore")


def text_core():
    """The ``fbacodec._textcore`` extension (the .fap/.bap text passes), or None on the
    pure path."""
    return _core("fbacodec._textcore")


def implementation() -> str:
    """A line for ``fbacodec --version``."""
    if _forced:
        return "pure Python core, FBACODEC_PURE=1" if _FORCED_PURE else "pure Python core, forced"
    if compiled_available():
        text = "" if text_core() is not None else " (text passes: numpy, not built)"
        return "compiled core: C extension" + text
    return "pure Python core: the C extension is not built"


@contextlib.contextmanager
def pure(enabled: bool = True):
    """Force (or, with ``enabled=False``, allow) the compiled core inside the block."""
    global _forced
    saved = _forced
    _forced = enabled
    try:
        yield
    finally:
        _forced = saved
