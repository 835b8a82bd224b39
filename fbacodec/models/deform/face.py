"""FaceDefMesh trajectories and high-level FAP amplitudes (deformation.md §2).

A FaceDefMesh is linear inside each interval, so its displacement is a sum over intervals of a
*weight* (how much of the interval the FAP value covers) times that interval's displacement
vector: ``P' = P + FAPU * sum_k w_k(F) * D[k]``.  :func:`interval_weights` gives the w_k for
every frame at once; the engine and the glTF export both use them (in glTF each interval is a
morph target and its weight is ``FAPU * w_k``: the export is exact).
"""

from __future__ import annotations

import numpy as np

__all__ = ["interval_weights", "high_level_amplitudes"]


def interval_weights(borders, values) -> np.ndarray:
    """Covered length of each interval, (T, K-1), for FAP values ``values`` (T,).

    ``borders`` I_1 < ... < I_K (K >= 2; K > 2 contains 0), as deformation.md §2:

    * K = 2 (one interval): strictly linear, w_1 = F whatever the borders;
    * F >= 0: every interval [I_j, I_j+1] at or above 0 gets ``clip(F - I_j, 0, I_j+1 - I_j)``;
      the last interval is not clipped above (F > I_K extrapolates it);
    * F < 0: every interval at or below 0 gets ``clip(I_j+1 - F, 0, I_j+1 - I_j)``, a positive
      length (the negative-side D is per unit moved *towards negative values*); the first
      interval is not clipped (F < I_1 extrapolates it).

    Intervals on the far side of 0 get 0; so does everything at F = 0 (the neutral mesh).

    **decision** (the page is silent): when 0 is the first border (no interval below 0), a
    negative F extrapolates the first interval linearly, w_1 = F < 0 (the positive-side formula
    read below I_1, as the single-interval rule does for [0, R]); when 0 is the last border, a
    positive F extrapolates the last interval, w_K-1 = -F.  Both keep the motion continuous.
    """
    b = np.asarray(borders, dtype=np.float64)
    f = np.asarray(values, dtype=np.float64).reshape(-1, 1)
    if len(b) == 2:
        return f.copy()
    lo, hi = b[:-1][None, :], b[1:][None, :]
    length = hi - lo
    pos = lo >= 0                          # intervals on the positive side
    neg = hi <= 0
    w_pos = np.clip(f - lo, 0.0, length)
    w_neg = np.clip(hi - f, 0.0, length)
    last, first = len(b) - 2, 0
    if pos[0, last]:
        w_pos[:, last] = np.maximum(f[:, 0] - lo[0, last], 0.0)
    if neg[0, first]:
        w_neg[:, first] = np.maximum(hi[0, first] - f[:, 0], 0.0)
    w = np.where(pos & (f >= 0), w_pos, 0.0) + np.where(neg & (f < 0), w_neg, 0.0)
    if b[0] == 0:
        w[:, 0] += np.minimum(f[:, 0], 0.0)
    if b[-1] == 0:
        w[:, last] -= np.maximum(f[:, 0], 0.0)
    return w


def high_level_amplitudes(face_track, fap: int, select: int) -> np.ndarray:
    """Amplitude (T,) of viseme (``fap`` 1) or expression (``fap`` 2) number ``select``.

    deformation.md §2 decision: the amplitude is viseme_blend / expression_intensity as decoded;
    the two selected visemes are weighted by blend/63 and 1 - blend/63, i.e. viseme_select1 gets
    amplitude ``blend`` and viseme_select2 ``63 - blend`` (the tables describe the motion per
    unit of amplitude, full at 63); expression_select1 gets ``intensity1``, expression_select2
    ``intensity2``.  Number 0 (sil / neutral) never moves; a select named twice adds up.
    """
    T = face_track.nframes
    out = np.zeros(T)
    if select == 0:
        return out
    if fap == 1:
        v = face_track.viseme
        on = face_track.mask[:, 0]
        blend = v[:, 2].astype(np.float64)
        out += np.where(on & (v[:, 0] == select), blend, 0.0)
        out += np.where(on & (v[:, 1] == select), 63.0 - blend, 0.0)
    elif fap == 2:
        e = face_track.expression
        on = face_track.mask[:, 1]
        out += np.where(on & (e[:, 0] == select), e[:, 1].astype(np.float64), 0.0)
        out += np.where(on & (e[:, 2] == select), e[:, 3].astype(np.float64), 0.0)
    else:
        raise ValueError("high-level amplitudes exist for FAP 1 and 2 only")
    return out
