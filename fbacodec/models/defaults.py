"""The decoder's default face and body models (``deformation.md`` §1), built with numpy.

A stream may come with no FDP/BDP: the decoder then animates its own model.  These builders make
it, deterministically, from parametric surfaces and sculpted deformations (no model file):

* :func:`build_default_face`: a closed head (a latitude/longitude grid over a sculpted
  ellipsoid, a few thousand vertices) with nose, brow ridge, eye sockets, cheek bones, lips and
  chin; the mouth is a slit (the vertices of the lip line are doubled: the upper lip keeps one
  copy, the lower lip the other, in contact in the neutral state); the skin over the eyeballs
  forms the eyelids, tangent to the iris; eyeballs (Transforms ``LEYE``/``REYE``), upper teeth,
  and under the ``JAW`` Transform the lower teeth and the tongue.  All 84 feature points in
  ``featurePointsCoord``, each one a vertex of its mesh (or the head-rotation centre 7.1 and
  the hair point 11.5, which lie on no mesh).  FaceDefTables for every low-level FAP 3-68
  (FaceDefMesh regions with a raised-cosine falloff around the FAP's feature point, moving it by
  exactly F x FAPU along the FAP's direction of ``models.md`` §2; FaceDefTransforms for the
  eyeballs, the head rotation and the jaw), and for FAP 1 (visemes 1-14) and FAP 2
  (expressions 1-6) sums of those tables at the patterns of ``models.md`` §4.
* :func:`build_default_body`: an H-Anim joint hierarchy (Transforms DEF'd with H-Anim names,
  ``center`` = joint centre, ``models.md`` §3.1), rigid skin segments under the joints and
  BodyDefTables that smooth the skin at the shoulders, elbows and knees; with ``face=True`` the
  default face sits on the skullbase joint.

Quantisation: the face's QuantizationParameter is the first element of ``faceSceneGraph``
(never over ``featurePointsCoord``: the QP14 quirk of ``bifs.md`` §4.5) and each body skin
Shape has its own QP just before it, as the last element of its joint's children, so that no QP
covers a joint Transform, a FaceDefTransform or the face.  Positions are snapped to the
quantiser (``max_error`` = 1/1000 of the model's bounding-box diagonal), so that the scene
encodes and decodes to itself exactly.

:func:`default_model` loads the shipped ``.bifs`` files made by ``scripts/make_default_models.py``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import math
from functools import lru_cache
from importlib import resources

import numpy as np

from ..bits import bitsize
from ..errors import FbaCodecError
from ..scene.model import AccessUnit, BifsConfig, BifsStream, Node, SceneReplace
from ..tables import FAP_FEATURE_POINT, faps
from .exchange.qp import choose_bits, qp_node, snap
from .synthetic import FEATURE_POINTS

__all__ = ["MODEL_NAMES", "default_model", "build_default_face", "build_default_body",
           "build_default", "FAP_FEATURE_POINT", "FAP_DIRECTION", "VISEMES", "EXPRESSIONS",
           "DEFAULT_JOINTS", "UnknownModelError"]

MODEL_NAMES = ("default", "default-face", "default-body")


class UnknownModelError(FbaCodecError):
    """A default model name that does not exist."""


# ============================================================================================
# the face: dimensions (metres, face frame of models.md §0: +y up, +z front, +x face's left)

HEAD_A, HEAD_B, HEAD_C = 0.077, 0.110, 0.098     # ellipsoid half-axes x, y, z
N_ROWS, N_COLS = 70, 84                            # grid rows (latitudes) and columns
EYE_X, EYE_Y = 0.031, 0.0                          # left pupil x, eye line y
EYE_R = 0.0120                                     # eyeball radius
IRIS_R = 0.0055                                    # iris radius: IRISD0 = 11 mm
PUPIL_R = IRIS_R / 3.0                             # pupil diameter = iris diameter / 3
EYE_HW = 0.0112                                    # half-width of the eye opening
MOUTH_Y = -0.060                                   # the lip line (lips in contact)
MOUTH_HW = 0.0215                                  # x of the inner lip corners 2.4 / 2.5
BROW_Y = 0.019
_ROW_TOL = 3e-4                                    # a grid row's y after quantisation


_X, _Y, _Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
_NX, _NY = (-1.0, 0.0, 0.0), (0.0, -1.0, 0.0)
# FAP -> unit direction of a positive value (models.md §2 "+dir"); rotations: the axis
FAP_DIRECTION = {
    3: _NY, 4: _NY, 5: _Y, 6: _X, 7: _NX, 8: _NY, 9: _NY, 10: _Y, 11: _Y, 12: _Y, 13: _Y,
    14: _Z, 15: _NX, 16: _Z, 17: _Z, 18: _Y, 19: _NY, 20: _NY, 21: _Y, 22: _Y,
    23: _Y, 24: _Y, 25: _X, 26: _X, 27: _Z, 28: _Z, 31: _Y, 32: _Y, 33: _Y, 34: _Y, 35: _Y,
    36: _Y, 37: _NX, 38: _X, 39: _X, 40: _NX, 41: _Y, 42: _Y, 43: _NX, 44: _Y, 45: _Z, 46: _Y,
    48: _X, 49: _Y, 50: _Z, 51: _NY, 52: _Y, 53: _X, 54: _NX, 55: _NY, 56: _NY, 57: _Y,
    58: _Y, 59: _Y, 60: _Y, 61: _X, 62: _NX, 63: _Y, 64: _NX, 65: _Y, 66: _Y, 67: _X, 68: _NX,
}

# FaceDefMesh regions: FAP -> (shape, radius in metres, vertex selection)
#   "up"/"low": upper lip side / lower lip side of the mouth slit; "lid_up"/"lid_low": the skin
#   of the upper/lower eyelid of that eye; "brow": above the upper eyelid; "any": no restriction
_REGION = {
    3: ("FACE", 0.070, "jaw"), 14: ("FACE", 0.070, "jaw"), 15: ("FACE", 0.070, "jaw"),
    4: ("FACE", 0.0105, "up"), 8: ("FACE", 0.0105, "up"), 9: ("FACE", 0.0105, "up"),
    17: ("FACE", 0.016, "up"), 51: ("FACE", 0.011, "up"), 55: ("FACE", 0.011, "up"),
    56: ("FACE", 0.011, "up"),
    5: ("FACE", 0.0105, "low"), 10: ("FACE", 0.0105, "low"), 11: ("FACE", 0.0105, "low"),
    16: ("FACE", 0.016, "low"), 52: ("FACE", 0.011, "low"), 57: ("FACE", 0.011, "low"),
    58: ("FACE", 0.011, "low"), 18: ("FACE", 0.016, "low"),
    6: ("FACE", 0.016, "any"), 7: ("FACE", 0.016, "any"), 12: ("FACE", 0.016, "any"),
    13: ("FACE", 0.016, "any"), 53: ("FACE", 0.018, "any"), 54: ("FACE", 0.018, "any"),
    59: ("FACE", 0.018, "any"), 60: ("FACE", 0.018, "any"),
    19: ("FACE", 0.010, "lid_up"), 20: ("FACE", 0.010, "lid_up"),
    21: ("FACE", 0.007, "lid_low"), 22: ("FACE", 0.007, "lid_low"),
    29: ("LEYEBALL", 0.0, "pupil"), 30: ("REYEBALL", 0.0, "pupil"),
    31: ("FACE", 0.012, "brow"), 32: ("FACE", 0.012, "brow"), 33: ("FACE", 0.018, "brow"),
    34: ("FACE", 0.018, "brow"), 35: ("FACE", 0.016, "brow"), 36: ("FACE", 0.016, "brow"),
    37: ("FACE", 0.012, "brow_side"), 38: ("FACE", 0.012, "brow_side"),
    39: ("FACE", 0.028, "cheek"), 40: ("FACE", 0.028, "cheek"), 41: ("FACE", 0.022, "cheek"),
    42: ("FACE", 0.022, "cheek"),
    43: ("TONGUE", 0.030, "any"), 44: ("TONGUE", 0.030, "any"), 45: ("TONGUE", 0.035, "any"),
    46: ("TONGUE", 0.045, "any"), 47: ("TONGUE", 0.0, "roll"),
    61: ("FACE", 0.010, "any"), 62: ("FACE", 0.010, "any"), 63: ("FACE", 0.018, "any"),
    64: ("FACE", 0.018, "any"),
    65: ("FACE", 0.030, "ear"), 66: ("FACE", 0.030, "ear"), 67: ("FACE", 0.030, "ear"),
    68: ("FACE", 0.030, "ear"),
}

# FAPs that move neighbouring points of one contour the same way: where their regions overlap
# the weights are scaled to sum to at most 1, so that driving them together (a brow raised at
# its three points) moves the skin as one piece instead of doubling between the points.  Their
# radii keep each region off the other points, so every point still moves by exactly F x FAPU.
_PARTITIONS = ((31, 32, 33, 34, 35, 36), (4, 8, 9), (5, 10, 11), (51, 55, 56), (52, 57, 58))

# FaceDefTransforms: FAP -> (Transform, fieldId 1 rotation / 3 translation, axis or direction)
_TRANSFORMS = {
    3: ("JAW", 3, _NY), 14: ("JAW", 3, _Z), 15: ("JAW", 3, _NX),
    23: ("LEYE", 1, _Y), 24: ("REYE", 1, _Y), 25: ("LEYE", 1, _X), 26: ("REYE", 1, _X),
    27: ("LEYE", 3, _Z), 28: ("REYE", 3, _Z),
    48: ("HEAD", 1, _X), 49: ("HEAD", 1, _Y), 50: ("HEAD", 1, _Z),
}

# models.md §4.2: Greta's AU25 ("lips part") and the visemes built on it (FAP: value at 63)
_AU25 = {4: -100, 5: -206, 10: -230, 11: -230, 52: -184, 57: -160, 58: -160}


def _with(base: dict, scale: float = 1.0, **extra) -> dict:
    out = {k: v * scale for k, v in base.items()}
    for k, v in extra.items():
        out[int(k[1:])] = out.get(int(k[1:]), 0) + v
    return out


VISEMES = {
    1: {51: 320, 52: 280, 57: 210, 58: 210, 55: 140, 56: 140},                      # PP
    2: {5: 350, 52: 300, 16: -250, 3: 100, 4: -50},                                 # FF
    3: _with(_AU25, 1.0, f3=150, f45=500, f44=100),                                  # TH
    4: _with(_AU25, 1.0, f3=150, f44=400),                                           # DD
    5: _with(_AU25, 1.0, f3=250, f46=400),                                           # kk
    6: {3: 80, 16: 250, 17: 200, 53: -100, 54: -100, 6: -100, 7: -100},             # CH
    7: _with(_AU25, 0.5, f3=50, f6=65, f7=65, f53=65, f54=65),                       # SS
    8: _with(_AU25, 0.6, f3=120, f44=400),                                           # nn
    9: {3: 120, 16: 160 * 0.4, 17: 100 * 0.4, 53: -50 * 0.4, 54: -50 * 0.4},        # RR
    10: {3: 620, 5: -1140, 10: -1265, 11: -1265, 52: -675, 57: -720, 58: -720},     # aa
    11: _with(_AU25, 1.0, f3=300, f6=90, f7=90, f53=90, f54=90),                     # E
    12: _with(_AU25, 0.6, f3=150, f6=65, f7=65, f53=65, f54=65, f59=90, f60=90),     # ih
    13: {3: 400, 6: -400, 7: -400, 53: -130, 54: -130, 16: 210, 17: 100},           # oh
    14: {3: 100, 16: 400, 17: 240, 53: -100, 54: -150},                             # ou
}

# models.md §4.1, source (G) (Greta's emotion recipes); values at intensity 63
EXPRESSIONS = {
    1: {12: 156, 13: 130, 59: 300, 60: 300, 6: 80, 7: 101, 53: 150, 54: 150, 41: 400,
        42: 400, 21: 100, 22: 100},                                                  # joy
    2: {31: 175, 32: 175, 37: 150, 38: 150, 12: -220, 13: -220, 59: -350, 60: -350,
        55: 150, 56: 150},                                                           # sadness
    3: {31: -156, 32: -156, 33: -156, 34: -156, 37: 120, 38: 120, 19: -96, 20: -96,
        21: 195, 22: 195, 52: 330, 57: 609, 58: 609, 17: -330},                     # anger
    4: {31: 265, 32: 265, 33: 325, 34: 325, 35: 410, 36: 410, 37: 150, 38: 150,
        19: -450, 20: -450, 3: 220, 5: -557, 10: -620, 11: -620},                   # fear
    5: {12: -220, 13: -220, 59: -350, 60: -350, 10: -350, 11: -350, 5: -365, 16: 340,
        41: 240, 42: 240, 8: -600, 9: -600},                                         # disgust
    6: {31: 460, 32: 460, 33: 560, 34: 520, 35: 410, 36: 410, 19: -450, 20: -450,
        3: 220, 5: -557, 10: -620, 11: -620, 52: -400},                             # surprise
}

_SKIN = (0.878, 0.694, 0.588)
_LIP = (0.686, 0.353, 0.345)
_BROW = (0.353, 0.247, 0.176)
_HAIR = (0.290, 0.208, 0.157)


def _f32(a) -> np.ndarray:
    return np.asarray(a, dtype=np.float32)


def _vec_list(a) -> list[tuple[float, ...]]:
    return [tuple(r) for r in (_f32(a) + np.float32(0.0)).astype(np.float64).tolist()]


def _t3(v) -> tuple[float, float, float]:
    return tuple(float(x) for x in _f32(v).astype(np.float64))


def _face_index(tris) -> list[int]:
    tris = np.asarray(tris, dtype=np.int64)
    out = np.full((len(tris), tris.shape[1] + 1), -1, dtype=np.int64)
    out[:, :-1] = tris
    return out.ravel().tolist()


def _raised_cosine(d, radius):
    d = np.asarray(d, dtype=np.float64)
    return np.where(d < radius, 0.5 * (1.0 + np.cos(np.pi * np.clip(d / radius, 0, 1))), 0.0)


def _gauss2(x, y, cx, cy, sx, sy):
    return np.exp(-(((x - cx) / sx) ** 2 + ((y - cy) / sy) ** 2))


def _smoothstep(a, b, x):
    t = np.clip((np.asarray(x, dtype=np.float64) - a) / (b - a), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _density_samples(n: int, lo: float, hi: float, density, pinned=()) -> np.ndarray:
    """``n`` increasing samples strictly inside (lo, hi), spaced by 1/density, with the samples
    nearest to each ``pinned`` value moved onto it (features that must lie on a grid line)."""
    t = np.linspace(lo, hi, 4001)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (density(t[1:]) + density(t[:-1]))
                                           * np.diff(t))])
    s = np.interp(np.linspace(0.0, cum[-1], n + 2)[1:-1], cum, t)
    for p in pinned:
        s[int(np.argmin(np.abs(s - p)))] = p
    if np.any(np.diff(s) <= 0):
        raise AssertionError("pinned grid lines collide")
    return s


def _rows() -> np.ndarray:
    """Latitudes theta (0 = top) of the grid rows; rows have constant y = HEAD_B cos(theta)."""
    ys = (EYE_Y + IRIS_R, EYE_Y, EYE_Y - IRIS_R, MOUTH_Y)
    pins = [math.acos(y / HEAD_B) for y in ys]
    return _density_samples(N_ROWS, 0.0, math.pi,
                            lambda t: 1.0 + 4.0 * np.exp(-((t - 1.78) / 0.42) ** 2), pins)


def _cols() -> np.ndarray:
    """Longitudes phi (0 = front, +x = pi/2) of the grid columns: mirror-symmetric about the
    front (one column at 0, one at pi), so that left and right feature regions match."""
    half = _density_samples(N_COLS // 2 - 1, 0.0, math.pi,
                            lambda p: 1.0 + 4.5 * np.exp(-(p / 0.75) ** 2))
    return np.concatenate([[-math.pi], -half[::-1], [0.0], half])


def _skin_z(x, y, z0, front):
    """Sculpted front of the head: z offsets as functions of (x, y), faded out by ``front``."""
    ax = np.abs(x)
    dz = np.zeros_like(x)
    # nose: a ridge from the bridge to the tip, nostril wings, a columella
    t = np.clip((0.004 - y) / 0.038, 0.0, 1.0)                    # 0 at the bridge, 1 at the tip
    height = 0.005 + 0.019 * t ** 1.3
    width = 0.0055 + 0.0065 * t
    below = np.clip((y + 0.034) / 0.009, -1.0, 0.0)               # fall-off under the tip
    ridge = height * np.exp(-(x / width) ** 2) * (1.0 - below ** 2) * (y < 0.012)
    ridge *= _smoothstep(0.016, 0.006, y)
    dz += ridge
    dz += 0.0075 * _gauss2(ax, y, 0.0135, -0.036, 0.0065, 0.0055)  # nostril wings
    # brow ridge and forehead
    dz += 0.0055 * _gauss2(ax, y, 0.030, BROW_Y, 0.022, 0.008)
    dz += 0.003 * _gauss2(x, y, 0.0, 0.045, 0.05, 0.03)
    # eye sockets (the eyelids are put on the eyeballs afterwards)
    dz -= 0.011 * _gauss2(ax, y, EYE_X, EYE_Y, 0.016, 0.012)
    # cheek bones, cheeks
    dz += 0.0045 * _gauss2(ax, y, 0.046, -0.020, 0.014, 0.012)
    dz += 0.0025 * _gauss2(ax, y, 0.036, -0.045, 0.015, 0.015)
    # the muzzle (teeth arch), lips, the lip line, the chin
    dz += 0.012 * _gauss2(x, y, 0.0, -0.062, 0.030, 0.024)
    dz += 0.0042 * _gauss2(x, y, 0.0, MOUTH_Y + 0.0045, 0.018, 0.0035) * (y >= MOUTH_Y)
    dz += 0.0040 * _gauss2(x, y, 0.0, MOUTH_Y - 0.0050, 0.017, 0.0045) * (y <= MOUTH_Y)
    dz -= 0.0030 * _gauss2(x, y, 0.0, MOUTH_Y - 0.0125, 0.020, 0.003)   # under the lower lip
    dz -= 0.0030 * _gauss2(x, y, 0.0, -0.044, 0.004, 0.005)             # philtrum groove
    dz += 0.0090 * _gauss2(x, y, 0.0, -0.088, 0.019, 0.011)             # chin
    return z0 + front * dz


def _head_grid():
    """Vertices (n, 3), triangles (m, 3) and per-vertex labels of the closed head mesh."""
    theta = _rows()
    phi = _cols()
    T, P = np.meshgrid(theta, phi, indexing="ij")
    nx, ny, nz = np.sin(T) * np.sin(P), np.cos(T), np.sin(T) * np.cos(P)
    x, y, z = HEAD_A * nx, HEAD_B * ny, HEAD_C * nz
    # rows keep y = HEAD_B cos(theta); their horizontal size follows a superellipse, boxier than
    # the ellipsoid (a round cranium, a U-shaped jaw rather than an egg)
    yy = np.abs(ny)
    p_exp = np.where(ny > 0, 2.7, 2.3)
    s_p = np.power(np.clip(1.0 - yy ** p_exp, 0.0, 1.0), 1.0 / p_exp)
    grow = np.where(np.sin(T) > 1e-9, s_p / np.maximum(np.sin(T), 1e-9), 1.0)
    x, z = x * grow, z * grow
    # the lower back narrows into a jaw line; the back of the skull is rounder
    low = _smoothstep(-0.03, -0.10, y)
    x = x * (1.0 - 0.16 * low * (nz < 0.5) * _smoothstep(0.5, -0.2, nz))
    x = x * (1.0 - 0.10 * low * _smoothstep(-0.2, 0.6, nz))
    z = np.where(nz < 0, z * (1.0 - 0.30 * low), z)
    z = z + 0.010 * low * _smoothstep(0.3, 0.9, nz)            # chin forward
    # ears: ridged shells on the sides
    for side in (1.0, -1.0):
        e = _gauss2(y, z, -0.006, -0.012, 0.019, 0.008) * _smoothstep(0.6, 0.95, side * nx)
        x = x + side * 0.0095 * e
    front = _smoothstep(0.15, 0.65, nz)
    z = _skin_z(x, y, z, front)
    pts = np.stack([x, y, z], axis=-1)
    # eyelids: the skin near the eyes lies on the eyeball surface (+ lid thickness); inside the
    # opening it lies behind the eyeball (hidden): the mesh stays closed
    eye_centres = {}
    for side in (1.0, -1.0):
        ex = side * EYE_X
        zf = float(_skin_z(np.array([ex]), np.array([EYE_Y]),
                           np.array([HEAD_C * math.sqrt(1 - (EYE_X / HEAD_A) ** 2)]),
                           np.array([1.0]))[0] + 0.011) - 0.0035
        c = np.array([ex, EYE_Y, zf - EYE_R])
        eye_centres[side] = c
        dx, dy = pts[..., 0] - ex, pts[..., 1] - EYE_Y
        inside_ball = (dx ** 2 + dy ** 2 < (EYE_R * 0.995) ** 2) & (nz > 0.3)
        zb = c[2] + np.sqrt(np.maximum(EYE_R ** 2 - dx ** 2 - dy ** 2, 0.0))
        rho = np.sqrt((dx / EYE_HW) ** 2 + (dy / (IRIS_R * 1.0005)) ** 2)
        opening = inside_ball & (rho < 1.0)
        lid = 0.0006 + 0.004 * _smoothstep(1.0, 1.9, rho)
        on_ball = inside_ball & ~opening
        pts[..., 2] = np.where(on_ball, np.maximum(pts[..., 2], zb + lid), pts[..., 2])
        pts[..., 2] = np.where(opening, zb - 0.0045, pts[..., 2])
    nr, nc = len(theta), len(phi)
    verts = np.concatenate([[[0.0, HEAD_B, 0.0]], pts.reshape(-1, 3), [[0.0, -HEAD_B, 0.0]]])
    top, bottom = 0, nr * nc + 1

    def vid(i, j):
        return 1 + i * nc + (j % nc)

    # the mouth slit: row MOUTH_Y, columns with |x| < MOUTH_HW (the corners are shared)
    im = int(np.argmin(np.abs(theta - math.acos(MOUTH_Y / HEAD_B))))
    row_x = pts[im, :, 0]
    slit = [j for j in range(nc) if abs(row_x[j]) < MOUTH_HW and pts[im, j, 2] > 0]
    lower_copy = {}
    for j in slit:
        lower_copy[vid(im, j)] = len(verts)
        verts = np.vstack([verts, verts[vid(im, j)]])
    tris = []
    for j in range(nc):
        tris.append((top, vid(0, j + 1), vid(0, j)))
        tris.append((bottom, vid(nr - 1, j), vid(nr - 1, j + 1)))
    for i in range(nr - 1):
        for j in range(nc):
            a, b, c_, d = vid(i, j), vid(i + 1, j), vid(i + 1, j + 1), vid(i, j + 1)
            if i == im:                                  # below the lip line: lower-lip copies
                a = lower_copy.get(a, a)
                d = lower_copy.get(d, d)
            tris.append((a, b, c_))
            tris.append((a, c_, d))
    tris = np.array(tris, dtype=np.int64)
    # orientation: counter-clockwise seen from outside, checked on the undeformed sphere
    sph = np.concatenate([[[0, 1, 0]], np.stack([nx, ny, nz], -1).reshape(-1, 3), [[0, -1, 0]]])
    sph = np.vstack([sph, sph[[k for k in lower_copy]]])
    nrm = np.cross(sph[tris[:, 1]] - sph[tris[:, 0]], sph[tris[:, 2]] - sph[tris[:, 0]])
    flip = (nrm * sph[tris].sum(axis=1)).sum(axis=1) < 0
    tris[flip] = tris[flip][:, [0, 2, 1]]
    # labels
    n = len(verts)
    side_mouth = np.zeros(n, dtype=np.int8)                 # +1 upper lip side, -1 lower side
    side_mouth[verts[:, 1] > MOUTH_Y + 1e-9] = 1
    side_mouth[verts[:, 1] < MOUTH_Y - 1e-9] = -1
    side_mouth[list(lower_copy.values())] = -1
    originals = list(lower_copy.keys())
    side_mouth[originals] = 1
    # faces that lie in an eye opening (hidden behind the eyeball)
    return verts, tris, side_mouth, eye_centres, lower_copy, im


def _eyeball(n_around: int = 20):
    """An eyeball mesh (local coordinates, centre at the origin, pole 3.5/3.6 at +z), its face
    colours (pupil, iris, white) and the rings' angles."""
    ap, ai = math.asin(PUPIL_R / EYE_R), math.asin(IRIS_R / EYE_R)
    rings = [ap * 0.5, ap, (ap + ai) * 0.5, ai, ai + 0.25, 1.0, 1.4, 1.8, 2.2, 2.6, 2.9]
    pts = [(0.0, 0.0, EYE_R)]
    for k, a in enumerate(rings):
        off = 0.5 * (k % 2)
        for j in range(n_around):
            p = 2 * math.pi * (j + off) / n_around
            pts.append((EYE_R * math.sin(a) * math.cos(p), EYE_R * math.sin(a) * math.sin(p),
                        EYE_R * math.cos(a)))
    pts.append((0.0, 0.0, -EYE_R))
    tris, colour = [], []
    kinds = ["pupil", "pupil", "iris", "iris"] + ["white"] * 8
    for j in range(n_around):
        tris.append((0, 1 + j, 1 + (j + 1) % n_around))
        colour.append("pupil")
    for k in range(len(rings) - 1):
        a0, a1 = 1 + k * n_around, 1 + (k + 1) * n_around
        for j in range(n_around):
            j1 = (j + 1) % n_around
            if k % 2 == 0:
                tris += [(a0 + j, a1 + j, a0 + j1), (a0 + j1, a1 + j, a1 + j1)]
            else:
                tris += [(a0 + j, a1 + j, a1 + j1), (a0 + j, a1 + j1, a0 + j1)]
            colour += [kinds[k + 1]] * 2
    last, bottom = 1 + (len(rings) - 1) * n_around, len(pts) - 1
    for j in range(n_around):
        tris.append((bottom, last + (j + 1) % n_around, last + j))
        colour.append("white")
    pts = np.array(pts)
    tris = np.array(tris, dtype=np.int64)
    nrm = np.cross(pts[tris[:, 1]] - pts[tris[:, 0]], pts[tris[:, 2]] - pts[tris[:, 0]])
    flip = (nrm * pts[tris].sum(axis=1)).sum(axis=1) < 0
    tris[flip] = tris[flip][:, [0, 2, 1]]
    return pts, tris, colour, n_around


def _ellipsoid(centre, axes, n_rows=8, n_cols=14):
    """A closed ellipsoid mesh (poles on y)."""
    pts = [(0.0, 1.0, 0.0)]
    for i in range(1, n_rows + 1):
        t = math.pi * i / (n_rows + 1)
        for j in range(n_cols):
            p = 2 * math.pi * j / n_cols
            pts.append((math.sin(t) * math.sin(p), math.cos(t), math.sin(t) * math.cos(p)))
    pts.append((0.0, -1.0, 0.0))
    tris = []
    for j in range(n_cols):
        j1 = (j + 1) % n_cols
        tris.append((0, 1 + j, 1 + j1))
        tris.append((len(pts) - 1, 1 + (n_rows - 1) * n_cols + j1, 1 + (n_rows - 1) * n_cols + j))
    for i in range(n_rows - 1):
        for j in range(n_cols):
            j1 = (j + 1) % n_cols
            a, b = 1 + i * n_cols + j, 1 + (i + 1) * n_cols + j
            c, d = 1 + (i + 1) * n_cols + j1, 1 + i * n_cols + j1
            tris += [(a, b, c), (a, c, d)]
    u = np.array(pts)
    tris = np.array(tris, dtype=np.int64)
    nrm = np.cross(u[tris[:, 1]] - u[tris[:, 0]], u[tris[:, 2]] - u[tris[:, 0]])
    flip = (nrm * u[tris].sum(axis=1)).sum(axis=1) < 0
    tris[flip] = tris[flip][:, [0, 2, 1]]
    return np.asarray(centre) + u * np.asarray(axes), tris


def _teeth_arch(y_edge: float, height: float, z_front: float, n: int = 17):
    """A closed band of teeth along an arch (front at z_front, biting edge at y_edge, growing
    towards y_edge + height)."""
    ang = np.linspace(-1.05, 1.05, n)
    rad = 0.026
    cz = z_front - rad
    outer = np.stack([rad * np.sin(ang), np.zeros(n), cz + rad * np.cos(ang)], 1)
    r_in = rad - 0.004
    inner = np.stack([r_in * np.sin(ang), np.zeros(n), cz + r_in * np.cos(ang)], 1)
    rings = []
    for ring_y in (y_edge, y_edge + height):
        for arc in (outer, inner):
            r = arc.copy()
            r[:, 1] = ring_y
            rings.append(r)
    pts = np.concatenate(rings)          # rings: outer edge, inner edge, outer gum, inner gum
    o_e, i_e, o_g, i_g = (np.arange(n) + k * n for k in range(4))
    tris = []
    for a_, b_ in ((o_e, o_g), (o_g, i_g), (i_g, i_e), (i_e, o_e)):
        for j in range(n - 1):
            tris += [(a_[j], b_[j], b_[j + 1]), (a_[j], b_[j + 1], a_[j + 1])]
    for end in (0, n - 1):
        tris += [(o_e[end], i_e[end], i_g[end]), (o_e[end], i_g[end], o_g[end])]
    tris = np.array(tris, dtype=np.int64)
    c = pts.mean(axis=0)
    nrm = np.cross(pts[tris[:, 1]] - pts[tris[:, 0]], pts[tris[:, 2]] - pts[tris[:, 0]])
    out = pts[tris].mean(axis=1) - np.array([0.0, c[1], cz])
    out[:, 1] *= 0.2
    flip = (nrm * out).sum(axis=1) < 0
    tris[flip] = tris[flip][:, [0, 2, 1]]
    return pts, tris


def _nearest(pts, target, mask=None) -> int:
    d = np.linalg.norm(pts - np.asarray(target), axis=1)
    if mask is not None:
        d = np.where(mask, d, np.inf)
    return int(np.argmin(d))


def _nearest_xy(pts, x, y, mask) -> int:
    d = np.hypot(pts[:, 0] - x, pts[:, 1] - y)
    return int(np.argmin(np.where(mask & (pts[:, 2] > 0.03), d, np.inf)))


class _Ids:
    """DEF IDs in order of first appearance in the scene text (as MP4Box's BT loader numbers)."""

    def __init__(self, start: int = 1):
        self.next = start

    def node(self, type_: str, name: str | None = None, **fields) -> Node:
        n = Node(type_, {k: v for k, v in fields.items() if v is not None})
        if name is not None:
            n.node_id, n.name = self.next, name
            self.next += 1
        return n


def _snap_colour(c) -> np.ndarray:
    """Colours as the 8-bit colour quantiser (colorQuant, the QP default) reconstructs them."""
    return snap(np.clip(np.atleast_2d(c), 0.0, 1.0), (0.0,) * 3, (1.0,) * 3, 8).astype(np.float64)


def _colour(c) -> tuple[float, float, float]:
    return _t3(_snap_colour(c)[0])


def _face_colours(v: np.ndarray) -> np.ndarray:
    """Per-vertex colours of the head: skin, lips, brows, hair (smooth blends)."""
    x, y, z = v[:, 0], v[:, 1], v[:, 2]
    ax = np.abs(x)
    nz = z / np.linalg.norm(v, axis=1).clip(1e-9)
    out = np.tile(np.array(_SKIN), (len(v), 1))
    # lips: an ellipse-like band around the lip line, tapering to the corners
    taper = np.sqrt(np.clip(1.0 - (ax / (MOUTH_HW + 0.004)) ** 2, 0.0, 1.0))
    top = MOUTH_Y + 0.0085 * taper - 0.0012 * _gauss2(x, 0, 0, 0, 0.004, 1)  # cupid's bow dip
    bot = MOUTH_Y - 0.0100 * taper
    lip = _smoothstep(0.0012, 0.0, y - top) * _smoothstep(-0.0012, 0.0, y - bot) * (taper > 0)
    lip *= (z > 0.05)
    # brows: an arch over each eye
    arch = BROW_Y + 0.0015 - 900.0 * (ax - 0.030) ** 2
    thick = 0.0040 - 0.0016 * _smoothstep(0.02, 0.05, ax)          # thinner towards the ends
    brow = _smoothstep(thick + 0.0018, thick, np.abs(y - arch)) * _smoothstep(0.009, 0.013, ax)
    brow *= y > EYE_Y + IRIS_R + 0.004
    brow *= _smoothstep(0.052, 0.046, ax) * (z > 0.04)
    # hair: above the hairline in front, lower at the back
    front = _smoothstep(-0.3, 0.6, nz)
    hairline = 0.064 - 0.095 * (1.0 - front)
    hair = _smoothstep(hairline - 0.006, hairline + 0.008, y)
    for w, c in ((lip, _LIP), (brow, _BROW), (hair, _HAIR)):
        out = out * (1.0 - w[:, None]) + np.array(c) * w[:, None]
    return out


def _fapu(fp: dict) -> dict:
    """FAPU (deformation.md §5 / fba-stream.md §9.1) from the neutral feature points."""
    return {"IRISD": (fp["3.1"][1] - fp["3.3"][1]) / 1024.0,
            "ES": (fp["3.5"][0] - fp["3.6"][0]) / 1024.0,
            "ENS": (fp["3.5"][1] - fp["9.15"][1]) / 1024.0,
            "MNS": (fp["9.15"][1] - fp["2.2"][1]) / 1024.0,
            "MW": (fp["8.3"][0] - fp["8.4"][0]) / 1024.0,
            "AU": 1e-5}


def _fap_limit(row) -> int:
    return int(row.default_intra_range) * int(row.qp)


def build_default_face(*, max_error: float | None = None, quantised: bool = True) -> BifsStream:
    """The default face model (see the module doc) as a one-AU BIFS stream."""
    ids = _Ids()
    face = _face_node(ids, max_error=max_error, quantised=quantised)
    return _stream(Node("Group", {"children": [face]}), ids)


def _stream(root: Node, ids: _Ids) -> BifsStream:
    cfg = BifsConfig(node_id_bits=max(1, bitsize(ids.next - 1)))
    return BifsStream(cfg, [AccessUnit(0, [SceneReplace(root, use_names=True)])])


def _face_node(ids: _Ids, *, max_error: float | None = None, quantised: bool = True,
               info: dict | None = None) -> Node:
    verts, tris, side_mouth, eye_centres, lower_copy, _ = _head_grid()
    # --- the inner parts ---
    eye_pts, eye_tris, eye_kind, _ = _eyeball()
    i22 = _nearest_xy(verts, 0.0, MOUTH_Y, side_mouth == 1)
    z_lip = float(verts[i22, 2])
    z_teeth = z_lip - 0.0080
    up_teeth, up_teeth_tris = _teeth_arch(MOUTH_Y, 0.0095, z_teeth)
    low_teeth, low_teeth_tris = _teeth_arch(MOUTH_Y, -0.0085, z_teeth)
    tongue_axes = np.array([0.017, 0.0042, 0.026])
    tongue_c = np.array([0.0, MOUTH_Y - 0.0040, z_teeth - 0.0046 - tongue_axes[2]])
    tongue, tongue_tris = _ellipsoid(tongue_c, tongue_axes, 9, 16)
    spine = np.array([0.0, -0.078, -0.028])              # 7.1: top of the spine
    hinge = np.array([0.0, -0.030, -0.045])              # the jaw's hinge (JAW centre)
    eye_c = {s: eye_centres[s] for s in (1.0, -1.0)}

    # --- quantisation: everything category 1 under the QP, snapped to the chosen quantiser ---
    cat1 = [verts, up_teeth, low_teeth, tongue, eye_pts, spine[None], hinge[None],
            eye_c[1.0][None], eye_c[-1.0][None]]
    allp = np.concatenate(cat1)
    qp = None
    if quantised:
        if max_error is None:
            max_error = float(np.linalg.norm(allp.max(0) - allp.min(0))) / 5000.0
        choice = choose_bits(allp, max_error)
        cat1 = [snap(a, choice.lo, choice.hi, choice.bits).astype(np.float64) for a in cat1]
        qp = qp_node(choice, colour=True)
    else:
        cat1 = [_f32(a).astype(np.float64) for a in cat1]
    verts, up_teeth, low_teeth, tongue, eye_pts = cat1[:5]
    spine, hinge = cat1[5][0], cat1[6][0]
    eye_c = {1.0: cat1[7][0], -1.0: cat1[8][0]}
    eye_world = {s: _f32(eye_pts + eye_c[s]).astype(np.float64) for s in (1.0, -1.0)}

    # --- feature points (each the vertex of its mesh nearest to its place) ---
    front = verts[:, 2] > 0.03
    up, low = side_mouth >= 0, side_mouth <= 0
    fp_index: dict[str, tuple[str, int]] = {}

    def on_face(name, x, y, mask=None):
        fp_index[name] = ("FACE", _nearest_xy(verts, x, y, front if mask is None else mask))

    def on_face3(name, p, side=None):
        m = np.ones(len(verts), bool) if side is None else (verts[:, 0] * side > 0)
        fp_index[name] = ("FACE", _nearest(verts, p, m))

    on_face3("2.1", (0.0, -0.103, 0.06))
    for name, x, y, m in (("2.2", 0, MOUTH_Y, up), ("2.3", 0, MOUTH_Y, low),
                          ("2.4", MOUTH_HW, MOUTH_Y, None), ("2.5", -MOUTH_HW, MOUTH_Y, None),
                          ("2.6", MOUTH_HW / 2, MOUTH_Y, up), ("2.7", -MOUTH_HW / 2, MOUTH_Y, up),
                          ("2.8", MOUTH_HW / 2, MOUTH_Y, low),
                          ("2.9", -MOUTH_HW / 2, MOUTH_Y, low),
                          ("2.10", 0, -0.088, None), ("2.11", 0.019, -0.086, None),
                          ("2.12", -0.019, -0.086, None)):
        on_face(name, x, y, None if m is None else (m & front))
    # the corners of the inner contour are the shared vertices at the ends of the slit
    slit_x = verts[list(lower_copy), 0]
    for name, s in (("2.4", 1), ("2.5", -1)):
        cx = (slit_x.max() if s > 0 else slit_x.min())
        on_face(name, cx, MOUTH_Y, front & (verts[:, 0] * s > abs(cx) * 1.0001)
                & (np.abs(verts[:, 1] - MOUTH_Y) < _ROW_TOL))
    on_face3("2.13", (0.062, -0.070, -0.010), 1)
    on_face3("2.14", (-0.062, -0.070, -0.010), -1)
    for s, (up_n, low_n, pup, outer, inner, low_o, up_o) in (
            (1.0, ("3.1", "3.3", "3.5", "3.7", "3.11", "3.9", "3.13")),
            (-1.0, ("3.2", "3.4", "3.6", "3.12", "3.8", "3.10", "3.14"))):
        ex = s * EYE_X
        row = lambda yy: np.abs(verts[:, 1] - yy) < _ROW_TOL
        on_face(up_n, ex, EYE_Y + IRIS_R, front & row(EYE_Y + IRIS_R))
        on_face(low_n, ex, EYE_Y - IRIS_R, front & row(EYE_Y - IRIS_R))
        beside = front & row(EYE_Y) & (np.abs(verts[:, 0] - ex) >= EYE_HW)
        on_face(outer, ex + s * EYE_HW, EYE_Y, beside)
        on_face(inner, ex - s * EYE_HW, EYE_Y, beside)
        on_face(low_o, ex, EYE_Y - IRIS_R - 0.0045)
        on_face(up_o, ex, EYE_Y + IRIS_R + 0.0050)
        fp_index[pup] = ("LEYEBALL" if s > 0 else "REYEBALL", 0)
    for name, x, y in (("4.1", 0.012, 0.0155), ("4.2", -0.012, 0.0155), ("4.3", 0.030, 0.0205),
                       ("4.4", -0.030, 0.0205), ("4.5", 0.048, 0.0135), ("4.6", -0.048, 0.0135),
                       ("5.1", 0.040, -0.050), ("5.2", -0.040, -0.050), ("5.3", 0.045, -0.020),
                       ("5.4", -0.045, -0.020),
                       ("8.1", 0.0, MOUTH_Y + 0.0085), ("8.2", 0.0, MOUTH_Y - 0.0100),
                       ("8.3", MOUTH_HW + 0.0035, MOUTH_Y), ("8.4", -MOUTH_HW - 0.0035, MOUTH_Y),
                       ("8.5", 0.0115, MOUTH_Y + 0.0075), ("8.6", -0.0115, MOUTH_Y + 0.0075),
                       ("8.7", 0.0115, MOUTH_Y - 0.0088), ("8.8", -0.0115, MOUTH_Y - 0.0088),
                       ("8.9", -0.0055, MOUTH_Y + 0.0090), ("8.10", 0.0055, MOUTH_Y + 0.0090),
                       ("9.1", 0.0175, -0.036), ("9.2", -0.0175, -0.036), ("9.3", 0.0, -0.031),
                       ("9.4", -0.009, -0.041), ("9.5", 0.009, -0.041), ("9.6", -0.0065, 0.002),
                       ("9.7", 0.0065, 0.002), ("9.12", 0.0, -0.012), ("9.13", 0.008, -0.016),
                       ("9.14", -0.008, -0.016), ("9.15", 0.0, -0.0425),
                       ("11.1", 0.0, 0.064), ("11.2", -0.045, 0.056), ("11.3", 0.045, 0.056)):
        on_face(name, x, y)
    # 8.3/8.4 on the lip line, beyond the inner corners
    for name, s in (("8.3", 1), ("8.4", -1)):
        on_face(name, s * (MOUTH_HW + 0.0035), MOUTH_Y,
                front & (np.abs(verts[:, 1] - MOUTH_Y) < _ROW_TOL)
                & (verts[:, 0] * s > abs(verts[fp_index["2.4" if s > 0 else "2.5"][1], 0]) + 1e-6))
    ear_x = HEAD_A + 0.010
    for name, p in (("10.1", (0.020, -0.012)), ("10.3", (-0.004, -0.030)),
                    ("10.5", (-0.030, -0.012)), ("10.7", (-0.024, -0.002)),
                    ("10.9", (0.010, -0.002))):
        on_face3(name, (ear_x, p[0], p[1]), 1)
        right = {"10.1": "10.2", "10.3": "10.4", "10.5": "10.6", "10.7": "10.8",
                 "10.9": "10.10"}[name]
        on_face3(right, (-ear_x, p[0], p[1]), -1)
    fp_index["11.4"] = ("FACE", 0)
    on_face3("11.6", (0.0, 0.0, -HEAD_C))
    fp_index["9.8"] = ("UPPER_TEETH", _nearest(up_teeth, (0, MOUTH_Y + 0.0095, z_teeth)))
    fp_index["9.10"] = ("UPPER_TEETH", _nearest(up_teeth, (0, MOUTH_Y, z_teeth)))
    fp_index["9.9"] = ("LOWER_TEETH", _nearest(low_teeth, (0, MOUTH_Y - 0.0085, z_teeth)))
    fp_index["9.11"] = ("LOWER_TEETH", _nearest(low_teeth, (0, MOUTH_Y, z_teeth)))
    fp_index["6.1"] = ("TONGUE", _nearest(tongue, tongue_c + (0, 0, tongue_axes[2])))
    fp_index["6.2"] = ("TONGUE", 0)
    fp_index["6.3"] = ("TONGUE", _nearest(tongue, tongue_c + (tongue_axes[0], 0, 0)))
    fp_index["6.4"] = ("TONGUE", _nearest(tongue, tongue_c - (tongue_axes[0], 0, 0)))

    shape_pts = {"FACE": verts, "UPPER_TEETH": up_teeth, "LOWER_TEETH": low_teeth,
                 "TONGUE": tongue, "LEYEBALL": eye_pts, "REYEBALL": eye_pts}
    shape_world = dict(shape_pts, LEYEBALL=eye_world[1.0], REYEBALL=eye_world[-1.0])
    fp = {}
    for name in FEATURE_POINTS:
        if name == "7.1":
            fp[name] = spine
        elif name == "11.5":
            fp[name] = verts[0] + np.array([0.0, 0.008, 0.0])
        else:
            shape, k = fp_index[name]
            fp[name] = shape_world[shape][k]
    fapu = _fapu(fp)
    if info is not None:
        info.update(fp_index=dict(fp_index), fp=dict(fp), face_vertices=verts, face_triangles=tris)

    # --- scene nodes ---
    fap_node = ids.node("FAP", "FAP")
    head = ids.node("Transform", "HEAD", center=_t3(spine))

    def shape(name, pts, tris_, colour, **ifs):
        s = ids.node("Shape", name)
        s.fields["appearance"] = Node("Appearance", {"material": Node("Material", {
            "diffuseColor": _colour(colour), "specularColor": _colour((0.08, 0.08, 0.08)),
            "shininess": float(_snap_colour((0.125,) * 3)[0, 0])})})
        s.fields["geometry"] = Node("IndexedFaceSet", {
            "coord": Node("Coordinate", {"point": _vec_list(pts)}), **ifs,
            "coordIndex": _face_index(tris_)})
        return s

    face_shape = shape("FACE", verts, tris, _SKIN,
                       color=Node("Color", {"color": _vec_list(
                           _snap_colour(_face_colours(verts)))}),
                       creaseAngle=1.0)
    upper_teeth = shape("UPPER_TEETH", up_teeth, up_teeth_tris, (0.941, 0.929, 0.878),
                        creaseAngle=0.5)
    jaw = ids.node("Transform", "JAW", center=_t3(hinge))
    lower_teeth = shape("LOWER_TEETH", low_teeth, low_teeth_tris, (0.941, 0.929, 0.878),
                        creaseAngle=0.5)
    tongue_shape = shape("TONGUE", tongue, tongue_tris, (0.796, 0.412, 0.420), creaseAngle=1.0)
    jaw.fields["children"] = [lower_teeth, tongue_shape]
    palette = {"pupil": (0.031, 0.031, 0.039), "iris": (0.259, 0.392, 0.529),
               "white": (0.957, 0.949, 0.933)}
    eyes = {}
    for s, tname, sname in ((1.0, "LEYE", "LEYEBALL"), (-1.0, "REYE", "REYEBALL")):
        t = ids.node("Transform", tname, translation=_t3(eye_c[s]))
        ball = shape(sname, eye_pts, eye_tris, (0.957, 0.949, 0.933),
                     color=Node("Color", {"color": _vec_list(_snap_colour(
                         [palette[k] for k in ("pupil", "iris", "white")]))}),
                     colorPerVertex=False,
                     colorIndex=[{"pupil": 0, "iris": 1, "white": 2}[k] for k in eye_kind],
                     creaseAngle=1.0)
        t.fields["children"] = [ball]
        eyes[s] = (t, ball)
    head.fields["children"] = [face_shape, upper_teeth, jaw, eyes[1.0][0], eyes[-1.0][0]]
    scene_graph = ([qp] if qp is not None else []) + [head]
    shapes = {"FACE": face_shape, "UPPER_TEETH": upper_teeth, "LOWER_TEETH": lower_teeth,
              "TONGUE": tongue_shape, "LEYEBALL": eyes[1.0][1], "REYEBALL": eyes[-1.0][1]}
    transforms = {"HEAD": head, "JAW": jaw, "LEYE": eyes[1.0][0], "REYE": eyes[-1.0][0]}

    # --- low-level tables ---
    rows = {r.fap: r for r in faps()}
    # fap -> {"mesh": {shape: (idx, Dpos, Dneg)}, "tr": transform entry or None}
    low_level: dict[int, dict] = {}
    for k in range(3, 69):
        entry: dict = {"mesh": {}, "tr": None}
        if k in _REGION:
            sname, radius, sel = _REGION[k]
            pts = shape_pts[sname]
            fp_shape, fp_k = fp_index.get(FAP_FEATURE_POINT[k], (sname, 0))
            centre = pts[fp_k]
            group = next((g for g in _PARTITIONS if k in g), None)
            if group is not None:
                # reach the nearest other point of the contour (and no further): the weights
                # then share the skin between neighbouring points with no gap
                radius = min(float(_region_distance(sel, 1.0, fp[FAP_FEATURE_POINT[o]],
                                                    centre)[0])
                             for o in group if o != k) * 0.999
            idx, dpos = _region_displacements(k, sname, sel, radius, pts, centre, side_mouth,
                                              fp[FAP_FEATURE_POINT[k]])
            dneg = -dpos
            entry["mesh"][sname] = (idx, dpos, dneg)
        if k in _TRANSFORMS:
            entry["tr"] = _TRANSFORMS[k]
        low_level[k] = entry
    for group in _PARTITIONS:
        sname = _REGION[group[0]][0]
        total = np.zeros(len(shape_pts[sname]))
        for k in group:
            idx, dpos, _ = low_level[k]["mesh"][sname]
            total[idx] += np.linalg.norm(dpos, axis=1)
        scale = 1.0 / np.maximum(total, 1.0)
        for k in group:
            idx, dpos, _ = low_level[k]["mesh"][sname]
            dpos = dpos * scale[idx, None]
            low_level[k]["mesh"][sname] = (idx, dpos, -dpos)

    tables = []
    for k in range(3, 69):
        row = rows[k]
        fields: dict = {"fapID": k}
        e = low_level[k]
        meshes = []
        for sname, (idx, dpos, dneg) in e["mesh"].items():
            limit = _fap_limit(row)
            if row.direction == "U" or k == 47:
                borders, disp = [0, limit], dpos
            else:
                borders = [-limit, 0, limit]
                disp = np.stack([dneg, dpos], axis=1).reshape(-1, 3)
            meshes.append(Node("FaceDefMesh", {"faceSceneGraphNode": shapes[sname],
                                               "intervalBorders": borders,
                                               "coordIndex": idx.tolist(),
                                               "displacements": _vec_list(disp)}))
        if meshes:
            fields["faceDefMesh"] = meshes
        if e["tr"] is not None:
            tname, field_id, axis = e["tr"]
            if field_id == 1:
                tr = {"faceSceneGraphNode": transforms[tname], "rotationDef": axis + (1.0,)}
            else:
                tr = {"faceSceneGraphNode": transforms[tname], "fieldId": 3,
                      "translationDef": axis}
            fields["faceDefTransform"] = [Node("FaceDefTransform", tr)]
        tables.append(Node("FaceDefTables", fields))

    # --- FAP 1 and 2: sums of the low-level tables at the patterns' amplitudes (per unit) ---
    for fap_id, patterns in ((1, VISEMES), (2, EXPRESSIONS)):
        for select, pattern in patterns.items():
            tables.append(_high_level_table(fap_id, select, pattern, low_level, rows, fapu,
                                            shapes, shape_pts, transforms))

    fdp = Node("FDP", {"featurePointsCoord": Node("Coordinate", {
        "point": _vec_list([fp[n] for n in FEATURE_POINTS])}),
        "faceSceneGraph": scene_graph, "faceDefTables": tables})
    return Node("Face", {"fap": fap_node, "fdp": fdp})


def _region_displacements(k, sname, sel, radius, pts, centre, side_mouth, fp_pos):
    """(vertex indices, displacement per FAP unit for a positive value) of FAP k's region."""
    direction = np.array(FAP_DIRECTION.get(k, (0.0, 0.0, 0.0)))
    if sel == "pupil":
        ap = math.asin(PUPIL_R / EYE_R)
        ang = np.arccos(np.clip(pts[:, 2] / EYE_R, -1, 1))
        idx = np.nonzero(ang < ap * 1.01)[0]
        radial = pts[idx].copy()
        radial[:, 2] = 0.0
        # diameter += F x IRISD: the rim moves by half of it, the inside proportionally
        return idx, radial / PUPIL_R * 0.5
    if sel == "roll":
        idx = np.nonzero(np.abs(pts[:, 0] - centre[0] * 0) > 1e-6)[0]
        d = np.zeros((len(idx), 3))
        d[:, 1] = np.abs(pts[idx, 0])          # per unit of AU: the side rises by |x| x angle
        return idx, d
    dist = _region_distance(sel, radius, pts, centre)
    if sel == "jaw":
        w = _raised_cosine(dist, radius) * _smoothstep(MOUTH_Y - 0.003, MOUTH_Y - 0.024, pts[:, 1])
        w = w * (side_mouth <= 0)
    else:
        w = _raised_cosine(dist, radius)
    return _select(k, sname, sel, w, pts, side_mouth, fp_pos, direction)


def _region_distance(sel, radius, pts, centre) -> np.ndarray:
    """The distance a region's falloff is a function of (anisotropic for lids and brows)."""
    pts = np.atleast_2d(pts)
    dist = np.linalg.norm(pts - centre, axis=1)
    if sel in ("lid_up", "lid_low"):
        # the lid is a wide band: distance scaled down along x, so the whole margin follows
        dist = np.sqrt(((pts[:, 0] - centre[0]) / (EYE_HW * 1.25 / radius)) ** 2
                       + (pts[:, 1] - centre[1]) ** 2 + (pts[:, 2] - centre[2]) ** 2)
    if sel in ("brow", "brow_side"):
        # the forehead rises with the brow (frontalis): the region reaches further up
        dy = pts[:, 1] - centre[1]
        dist = np.sqrt((pts[:, 0] - centre[0]) ** 2 + (np.where(dy > 0, 0.4, 1.0) * dy) ** 2
                       + (pts[:, 2] - centre[2]) ** 2)
    return dist


def _select(k, sname, sel, w, pts, side_mouth, fp_pos, direction):
    if sel != "jaw":
        x_side = np.sign(fp_pos[0])
        if sel == "up":
            w = w * (side_mouth == 1)
        elif sel == "low":
            w = w * (side_mouth == -1)
        elif sel == "lid_up":
            w = w * (pts[:, 1] > EYE_Y + _ROW_TOL) * (pts[:, 0] * x_side > 0)
        elif sel == "lid_low":
            w = w * (pts[:, 1] < EYE_Y - _ROW_TOL) * (pts[:, 0] * x_side > 0)
        elif sel in ("brow", "brow_side"):
            w = w * _smoothstep(EYE_Y + IRIS_R + 0.002, BROW_Y - 0.005, pts[:, 1])
            if sel == "brow_side":                  # squeezing: towards the midline, one side
                w = w * (pts[:, 0] * x_side > 0)
        elif sel == "cheek":
            w = w * _smoothstep(EYE_Y - IRIS_R - 0.001, EYE_Y - IRIS_R - 0.006, pts[:, 1])
            w = w * (pts[:, 0] * x_side > 0)
        elif sel == "ear":
            w = w * (pts[:, 0] * x_side > HEAD_A * 0.75)
        if sname == "FACE" and sel != "ear":
            w = w * (pts[:, 2] > 0.0)
    idx = np.nonzero(w > 1e-4)[0]
    return idx, w[idx, None] * direction[None, :]


def _high_level_table(fap_id, select, pattern, low_level, rows, fapu, shapes, shape_pts,
                      transforms) -> Node:
    per_shape: dict[str, np.ndarray] = {}
    translation: dict[str, np.ndarray] = {}
    for k, value in sorted(pattern.items()):
        unit = fapu[rows[k].unit]
        amount = unit * abs(value) / 63.0
        e = low_level[k]
        for sname, (idx, dpos, dneg) in e["mesh"].items():
            acc = per_shape.setdefault(sname, np.zeros((len(shape_pts[sname]), 3)))
            acc[idx] += amount * (dpos if (value > 0 or rows[k].direction == "U") and value > 0
                                  else (dneg if rows[k].direction != "U" else -dpos))
        if e["tr"] is not None and e["tr"][1] == 3:
            tname, _, axis = e["tr"]
            acc = translation.setdefault(tname, np.zeros(3))
            acc += unit * value / 63.0 * np.array(axis)
    fields: dict = {"fapID": fap_id} if fap_id != 1 else {}       # 1 is the default
    if select != 1:
        fields["highLevelSelect"] = select
    meshes = []
    for sname, acc in per_shape.items():
        idx = np.nonzero(np.abs(acc).max(axis=1) > 0)[0]
        meshes.append(Node("FaceDefMesh", {"faceSceneGraphNode": shapes[sname],
                                           "intervalBorders": [0, 63],
                                           "coordIndex": idx.tolist(),
                                           "displacements": _vec_list(acc[idx])}))
    fields["faceDefMesh"] = meshes
    if translation:
        fields["faceDefTransform"] = [Node("FaceDefTransform", {
            "faceSceneGraphNode": transforms[t], "fieldId": 3, "translationDef": _t3(v)})
            for t, v in translation.items()]
    return Node("FaceDefTables", fields)


# ============================================================================================
# loading and writing

def default_face_points() -> dict:
    """The default face's feature points for model import (``default-face-points.json``): the
    FACE mesh's vertex count and a digest of its triangles (to recognise the default topology
    in an imported mesh) and, per feature point, its coordinates and its FACE vertex index
    (None for points on other meshes or on none)."""
    import hashlib
    info: dict = {}
    _face_node(_Ids(), info=info)
    tris = np.ascontiguousarray(info["face_triangles"], dtype="<i8")
    return {"format": "fbacodec-feature-points",
            "about": "feature points of fbacodec's default face (scripts/make_default_models.py)",
            "vertex_count": int(len(info["face_vertices"])),
            "triangles_sha256": hashlib.sha256(tris.tobytes()).hexdigest(),
            "points": {n: ({"vertex": int(info["fp_index"][n][1])}
                           if info["fp_index"].get(n, ("", 0))[0] == "FACE" else {})
                       | {"xyz": [float(v) for v in _f32(info["fp"][n])]}
                       for n in FEATURE_POINTS}}


def build_model(name: str) -> BifsStream:
    """Build a default model from scratch (what the shipped files hold)."""
    if name == "default-face":
        return build_default_face()
    if name == "default-body":
        from .default_body import build_default_body
        return build_default_body()
    if name == "default":
        from .default_body import build_default
        return build_default()
    raise UnknownModelError(f"unknown default model {name!r} (known: {', '.join(MODEL_NAMES)})")


def model_bytes(stream: BifsStream) -> bytes:
    """The ``.bifs`` file of a model (encoded with its own useNames choice)."""
    from ..containers.bifsfile import write_bifs_file
    from ..scene.files import encode_scene
    return write_bifs_file(encode_scene(stream, stream.config))


@lru_cache(maxsize=None)
def _shipped(name: str) -> bytes:
    try:
        return resources.files("fbacodec.models").joinpath(f"data/{name}.bifs").read_bytes()
    except (FileNotFoundError, OSError):
        raise UnknownModelError(f"default model {name!r} is not installed (run "
                                f"scripts/make_default_models.py)") from None


def default_model(name: str = "default") -> tuple[BifsStream, BifsConfig]:
    """A default model by name (``default``, ``default-face``, ``default-body``), decoded from
    the shipped ``.bifs``: ``(stream, config)``."""
    if name not in MODEL_NAMES:
        raise UnknownModelError(f"unknown default model {name!r} (known: "
                                f"{', '.join(MODEL_NAMES)})")
    from ..scene.files import parse_scene
    scene = parse_scene(_shipped(name), "bifs", f"<{name}>")
    return scene.stream, scene.config


#: names this module re-exports from :mod:`.default_body` (which builds the body, and the
#: default = body with face, on this module's face and helpers: so it is imported on use)
_BODY_NAMES = ("DEFAULT_JOINTS", "build_default", "build_default_body")

if TYPE_CHECKING:      # pragma: no cover
    from .default_body import DEFAULT_JOINTS, build_default, build_default_body  # noqa: F401


def __getattr__(name: str):
    if name in _BODY_NAMES:
        from . import default_body
        return getattr(default_body, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
