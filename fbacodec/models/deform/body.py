"""BodyDefTable interpolation and BAP joint rotations (deformation.md §4, models.md §3).

:func:`key_weights` gives, for every frame, the weight of every key row of a BodyDefTable;
the displacement of the table's vertices is then ``weights @ displacements``.  In glTF each
non-zero key row is a morph target with exactly these weights.

:data:`BAP_JOINTS`: BAP number -> (H-Anim joint, humanoid axis, DOF) from models.md §3.2
(Greta's axes for fingers and thumbs); :func:`bap_sign` gives the sign convention: ``"greta"``
(the default, models.md §3.3 decision: a positive BAP is a right-handed rotation about the
joint's +axis, identical for both sides) or ``"visage"`` (visage's signed axes: -X for flexion,
tilt and wrist pivot, -Y for twisting, -Z for wrist flexion, and its finger/thumb axes).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ...tables import baps

__all__ = ["INTERPOLATIONS", "key_weights", "BAP_JOINTS", "BAP_SIGNS", "bap_joint_axes",
           "ROTATION_ORDER"]

#: ``paper``: the rule of Capin et al. (the default); ``inverse-distance``: Shepard weights
#: 1/d^2 over the same n nearest keys, exact at every key (never the default, deformation.md §4)
INTERPOLATIONS = ("paper", "inverse-distance")
BAP_SIGNS = ("greta", "visage")

#: several BAPs of one joint compose as Rz * Ry * Rx acting on a column vector (the X rotation
#: acts first): Greta's player composes qz*qy*qx (models.md §3.3), the only public order found
ROTATION_ORDER = ("Z", "Y", "X")


def key_weights(combinations: np.ndarray, n_keys: int, posture: np.ndarray,
                mode: str = "paper") -> np.ndarray:
    """Weights (T, R) of the R key rows for the postures ``posture`` (T, k).

    ``paper`` (deformation.md §4): d_r = |P - key_r|; the n nearest keys (ties: lower row);
    D = sum of their d; f_i = (1 - d_i / D) / (n - 1); if D = 0, f_i = 1/n.  Other rows get 0.
    ``inverse-distance``: the same n keys weighted by 1/d_i^2 normalised; a key at distance 0
    takes weight 1 (exact at the keys).
    """
    if mode not in INTERPOLATIONS:
        raise ValueError(f"unknown BodyDefTable interpolation {mode!r}; choose one of "
                         f"{', '.join(INTERPOLATIONS)}")
    keys = np.asarray(combinations, dtype=np.float64)
    P = np.asarray(posture, dtype=np.float64)
    T, R = len(P), len(keys)
    d = np.sqrt(((P[:, None, :] - keys[None, :, :]) ** 2).sum(axis=2))      # (T, R)
    order = np.argsort(d, axis=1, kind="stable")[:, :n_keys]               # ties: lower row
    dn = np.take_along_axis(d, order, axis=1)                              # (T, n)
    if mode == "paper":
        D = dn.sum(axis=1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            f = np.where(D > 0, (1.0 - dn / np.where(D > 0, D, 1.0)) / (n_keys - 1),
                         1.0 / n_keys)
    else:
        hit = dn == 0
        with np.errstate(divide="ignore"):
            inv = np.where(hit, 0.0, 1.0 / np.where(hit, 1.0, dn) ** 2)
        any_hit = hit.any(axis=1, keepdims=True)
        f = np.where(any_hit, hit / np.maximum(hit.sum(axis=1, keepdims=True), 1),
                     inv / np.where(any_hit, 1.0, inv.sum(axis=1, keepdims=True)))
    w = np.zeros((T, R))
    np.put_along_axis(w, order, f, axis=1)
    return w


# --- BAP -> joint, axis ------------------------------------------------------------------------

_DOF_AXIS = {   # joint kind -> DOF -> humanoid axis (models.md §3.2, Greta)
    "sacroiliac": {"tilt": "X", "torsion": "Y", "roll": "Z"},
    "hip": {"flexion": "X", "abduct": "Z", "twisting": "Y"},
    "knee": {"flexion": "X", "twisting": "Y"},
    "ankle": {"flexion": "X", "twisting": "Y"},
    "subtalar": {"flexion": "Z"},
    "midtarsal": {"twisting": "Z"},
    "metatarsal": {"flexion": "X"},
    "sternoclavicular": {"abduct": "Z", "rotate": "Y"},
    "acromioclavicular": {"abduct": "Z", "rotate": "Y"},
    "shoulder": {"flexion": "X", "abduct": "Z", "twisting": "Y"},
    "elbow": {"flexion": "X", "twisting": "Y"},
    "wrist": {"flexion": "Z", "pivot": "X", "twisting": "Y"},
    "skullbase": {"roll": "Z", "torsion": "Y", "tilt": "X"},
    "vertebra": {"roll": "Z", "torsion": "Y", "tilt": "X"},
    "finger": {"flexion": "Z", "pivot": "X", "twisting": "Y"},
    "thumb": {"flexion": "X", "pivot": "Y", "twisting": "Z"},
    "HumanoidRoot": {"body_turn": "Y", "body_roll": "Z", "body_tilt": "X"},
}
# visage BAPs.h: fingers flexion X, pivot Z; thumbs flexion X, pivot Z, twisting Y
_VISAGE_AXES = {"finger": {"flexion": "X", "pivot": "Z", "twisting": "Y"},
                "thumb": {"flexion": "X", "pivot": "Z", "twisting": "Y"}}


def _kind(joint: str) -> str:
    base = joint[2:] if joint[:2] in ("l_", "r_") else joint
    if base.startswith(("vc", "vt", "vl")):
        return "vertebra"
    if base.startswith("thumb"):
        return "thumb"
    if base.startswith(("pinky", "ring", "middle", "index")):
        return "finger"
    return base


@lru_cache(maxsize=1)
def _bap_table() -> dict[int, tuple[str, str, str]]:
    out = {}
    for b in baps():
        if b.bap > 186:
            break
        name = b.name
        if name.startswith("HumanoidRoot_"):
            dof = name[len("HumanoidRoot_"):]
            if dof.startswith("rt_"):
                out[b.bap] = ("HumanoidRoot", dof[3:], "rotation")
            else:
                out[b.bap] = ("HumanoidRoot", dof[3:], "translation")
            continue
        joint, dof = name.rsplit("_", 1)
        out[b.bap] = (joint, dof, "rotation")
    return out


#: BAP number -> (joint, DOF, "rotation" | "translation")
BAP_JOINTS = _bap_table()

#: translation BAPs 181-183 -> humanoid axis (vertical +Y, lateral +X, frontal +Z)
TRANSLATION_AXES = {"vertical": 1, "lateral": 0, "frontal": 2}


def bap_joint_axes(signs: str = "greta") -> dict[int, tuple[str, str, float]]:
    """Rotation BAP number -> (joint, axis "X"/"Y"/"Z", sign +-1) under a sign convention."""
    if signs not in BAP_SIGNS:
        raise ValueError(f"unknown BAP sign convention {signs!r}; choose one of "
                         f"{', '.join(BAP_SIGNS)}")
    out = {}
    for bap, (joint, dof, what) in BAP_JOINTS.items():
        if what != "rotation":
            continue
        kind = _kind(joint)
        axis = _DOF_AXIS[kind][dof]
        sign = 1.0
        if signs == "visage" and kind != "HumanoidRoot":
            axis = _VISAGE_AXES.get(kind, {}).get(dof, axis)
            if (axis == "X" and dof in ("flexion", "tilt", "pivot")) or \
                    (axis == "Y" and dof == "twisting") or (kind == "wrist" and dof == "flexion"):
                sign = -1.0
        out[bap] = (joint, axis, sign)
    return out
