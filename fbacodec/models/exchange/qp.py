"""Choosing a model's QuantizationParameter from an error bound (``--max-error``).

The encoder picks, per quantisation category, the fewest bits that keep every value of that
category within ``max_error`` of the model's value after GPAC's float32 quantiser and
dequantiser (``bifs.md`` §4.4): position3D (category 1: vertex positions and the Transform
centres/translations the QP covers) and textureCoordinate (category 5).  Normals are never
quantised: GPAC's normal quantiser is broken on both sides (``bifs.md`` §4.6), so the QP says
``normalQuant FALSE`` and normals stay exact floats.  Angles are left unquantised
(``angleQuant`` FALSE) and colours too unless asked for (``colour=True``: the default 8-bit
colour quantiser, whose values the default models use as they are): the error bound is a
length, which says nothing about a colour.  FaceDefMesh and BodyDefTable displacements have no
category and stay exact.

The chosen values are *snapped*: :func:`snap` returns the dequantised values, so that a scene
built from them encodes and decodes to itself, value for value.
"""

from __future__ import annotations

import numpy as np

from ...bifs.quant import dequantize_array, quantize_array
from ...errors import EncodeError
from ...scene.model import Node

__all__ = ["QuantChoice", "choose_bits", "bounds", "snap", "qp_node", "MAX_BITS"]

MAX_BITS = 24      # beyond 24 bits float32 itself is the limit: no gain in precision


class QuantChoice:
    """One category's choice: bounds (per component), bit count and the worst error reached."""

    def __init__(self, lo, hi, bits: int, error: float):
        self.lo = tuple(float(v) for v in lo)
        self.hi = tuple(float(v) for v in hi)
        self.bits = int(bits)
        self.error = float(error)

    def __repr__(self) -> str:
        return f"QuantChoice(bits={self.bits}, error={self.error:.3g}, lo={self.lo}, hi={self.hi})"


def bounds(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """float32 bounds (per component) enclosing ``values`` (n, k).  A component whose values are
    all equal gets a tiny non-empty range (GPAC refuses an empty one, ``bifs.md`` §4.7)."""
    v = np.asarray(values, dtype=np.float32)
    lo = v.min(axis=0)
    hi = v.max(axis=0)
    flat = hi <= lo
    lo = np.where(flat, lo - np.float32(1e-3), lo).astype(np.float32)
    hi = np.where(flat, hi + np.float32(1e-3), hi).astype(np.float32)
    return lo, hi


def snap(values, lo, hi, bits: int) -> np.ndarray:
    """The values a decoder reconstructs (float32) after quantisation with ``bits``."""
    return dequantize_array(quantize_array(values, lo, hi, bits), lo, hi, bits)


def choose_bits(values, max_error: float, *, what: str = "positions",
                scalar_bounds: bool = False) -> QuantChoice:
    """Fewest bits (1..24) keeping every row of ``values`` (n, k) within ``max_error``
    (Euclidean distance per row) of its reconstruction.  ``scalar_bounds``: one bound for all
    components (textureCoordinateMin/Max are SFFloat)."""
    if not max_error > 0:
        raise EncodeError(f"--max-error must be > 0 (got {max_error})")
    v = np.asarray(values, dtype=np.float32)
    lo, hi = bounds(v.reshape(-1, 1) if scalar_bounds else v)
    if scalar_bounds:
        lo = np.repeat(lo, v.shape[1])
        hi = np.repeat(hi, v.shape[1])
    ref = v.astype(np.float64)
    for bits in range(1, MAX_BITS + 1):
        err = float(np.sqrt(((snap(v, lo, hi, bits).astype(np.float64) - ref) ** 2)
                            .sum(axis=1)).max()) if len(v) else 0.0
        if err <= max_error:
            return QuantChoice(lo, hi, bits, err)
    raise EncodeError(f"{what}: no quantiser of at most {MAX_BITS} bits keeps every value "
                      f"within --max-error {max_error:g} (worst {err:.3g}); raise --max-error")


def qp_node(position: QuantChoice | None, texture: QuantChoice | None = None, *,
            colour: bool = False) -> Node:
    """A QuantizationParameter for the choices (unquantised categories switched off;
    ``colour``: colours on the default 8-bit quantiser over [0, 1])."""
    f: dict = {"normalQuant": False, "angleQuant": False}
    if not colour:
        f["colorQuant"] = False
    if position is not None:
        f.update({"position3DQuant": True, "position3DMin": position.lo,
                  "position3DMax": position.hi})
        if position.bits != 16:
            f["position3DNbBits"] = position.bits
    if texture is not None:
        f["textureCoordinateMin"] = texture.lo[0]
        f["textureCoordinateMax"] = texture.hi[0]
        if texture.bits != 16:
            f["textureCoordinateNbBits"] = texture.bits
    else:
        f["textureCoordinateQuant"] = False
    return Node("QuantizationParameter", f)
