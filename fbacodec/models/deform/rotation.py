"""Rotations, vectorised over frames: axis-angle -> matrices, matrices -> quaternions, and the
VRML/BIFS Transform matrix.  Right-handed rotations acting on column vectors."""

from __future__ import annotations

import numpy as np

__all__ = ["axis_angle_matrix", "axis_matrix", "quaternion_from_matrix", "transform_matrix",
           "AXES"]

AXES = {"X": np.array([1.0, 0.0, 0.0]), "Y": np.array([0.0, 1.0, 0.0]),
        "Z": np.array([0.0, 0.0, 1.0])}


def axis_angle_matrix(axis, angle) -> np.ndarray:
    """Rotation matrices (..., 3, 3) about unit-normalised ``axis`` (3,) or (..., 3) by ``angle``
    (...) radians (Rodrigues)."""
    axis = np.asarray(axis, dtype=np.float64)
    angle = np.asarray(angle, dtype=np.float64)
    n = np.linalg.norm(axis, axis=-1, keepdims=True)
    k = axis / np.where(n > 0, n, 1.0)
    k = np.broadcast_to(k, angle.shape + (3,))
    c, s = np.cos(angle)[..., None, None], np.sin(angle)[..., None, None]
    x, y, z = k[..., 0], k[..., 1], k[..., 2]
    zero = np.zeros_like(x)
    K = np.stack([np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1),
                  np.stack([-y, x, zero], -1)], -2)
    kk = k[..., :, None] * k[..., None, :]
    eye = np.eye(3)
    return c * eye + s * K + (1.0 - c) * kk


def axis_matrix(axis: str, angle) -> np.ndarray:
    """Rotation about the humanoid axis ``"X"``, ``"Y"`` or ``"Z"`` by ``angle`` (...)."""
    return axis_angle_matrix(AXES[axis], angle)


def quaternion_from_matrix(m: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) as glTF orders them (x, y, z, w) of rotation matrices (..., 3, 3);
    w >= 0 and consecutive frames keep the same hemisphere (for interpolation)."""
    m = np.asarray(m, dtype=np.float64)
    shape = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    tr = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    q = np.empty((len(m), 4))
    # pick the numerically safest branch per matrix (largest of w, x, y, z)
    cand = np.stack([tr, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], 1)
    best = np.argmax(cand, axis=1)
    for b in range(4):
        sel = best == b
        if not sel.any():
            continue
        a = m[sel]
        if b == 0:
            s = np.sqrt(1.0 + tr[sel]) * 2.0
            q[sel] = np.stack([(a[:, 2, 1] - a[:, 1, 2]) / s, (a[:, 0, 2] - a[:, 2, 0]) / s,
                               (a[:, 1, 0] - a[:, 0, 1]) / s, 0.25 * s], 1)
        elif b == 1:
            s = np.sqrt(1.0 + a[:, 0, 0] - a[:, 1, 1] - a[:, 2, 2]) * 2.0
            q[sel] = np.stack([0.25 * s, (a[:, 0, 1] + a[:, 1, 0]) / s,
                               (a[:, 0, 2] + a[:, 2, 0]) / s, (a[:, 2, 1] - a[:, 1, 2]) / s], 1)
        elif b == 2:
            s = np.sqrt(1.0 + a[:, 1, 1] - a[:, 0, 0] - a[:, 2, 2]) * 2.0
            q[sel] = np.stack([(a[:, 0, 1] + a[:, 1, 0]) / s, 0.25 * s,
                               (a[:, 1, 2] + a[:, 2, 1]) / s, (a[:, 0, 2] - a[:, 2, 0]) / s], 1)
        else:
            s = np.sqrt(1.0 + a[:, 2, 2] - a[:, 0, 0] - a[:, 1, 1]) * 2.0
            q[sel] = np.stack([(a[:, 0, 2] + a[:, 2, 0]) / s, (a[:, 1, 2] + a[:, 2, 1]) / s,
                               0.25 * s, (a[:, 1, 0] - a[:, 0, 1]) / s], 1)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 3] < 0] *= -1.0
    for i in range(1, len(q)):            # same hemisphere as the previous frame
        if np.dot(q[i], q[i - 1]) < 0:
            q[i] = -q[i]
    return q.reshape(shape + (4,))


def transform_matrix(translation, rotation, scale, center, scale_orientation) -> np.ndarray:
    """The matrices (T, 4, 4) of a BIFS/VRML Transform: T(t) C R SR S SR^-1 C^-1.

    ``translation`` (T, 3), ``rotation`` (T, 3, 3), ``scale`` (T, 3), ``center`` (3,),
    ``scale_orientation`` (3, 3)."""
    T = len(translation)
    sr = np.asarray(scale_orientation)
    rs = rotation @ sr @ (scale[:, :, None] * sr.T[None])        # R SR S SR^-1
    c = np.asarray(center, dtype=np.float64)
    m = np.zeros((T, 4, 4))
    m[:, :3, :3] = rs
    m[:, :3, 3] = translation + c - rs @ c
    m[:, 3, 3] = 1.0
    return m
