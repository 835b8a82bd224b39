"""Deterministic synthetic FBA models built with the scene model (no file, no codec).

:func:`synthetic_face` builds a plausible MPEG-4 face model::

    Group { children [
      Face {
        fap DEF FAP FAP {}
        fdp FDP {
          featurePointsCoord Coordinate { the 84 MPEG-4 feature points 2.1 ... 11.6 }
          textureCoord TextureCoordinate { their texture coordinates }
          faceSceneGraph [
            [QuantizationParameter { position3D over the bounds, normalQuant FALSE, texture coords }]
            DEF HEAD Transform { center = feature point 7.1, children [
              DEF FACE Shape { IndexedFaceSet { Coordinate (n_vertices points on a deformed
                               ellipsoid), TextureCoordinate, coordIndex (triangles) } }
              DEF JAW Transform { children [ DEF TONGUE Shape { ... } ] }
              DEF LEYE Transform { children [ DEF LEYEBALL Shape { ... } ] }
              DEF REYE Transform { children [ DEF REYEBALL Shape { ... } ] } ] } ]
          faceDefTables [ FaceDefTables { fapID k ... } for k = 3 .. 68 ] }
        [fit FIT { ... }] } ] }

Deformation tables follow ``deformation.md``: a FaceDefMesh moves the vertices of a Shape that lie
within a radius of the FAP's feature point along the FAP's positive direction (``intervalBorders``
``[-R, 0, R]`` for bidirectional FAPs, ``[0, R]`` for unidirectional ones, R = the FAP's default
intra range in FAPU; ``displacements`` vertex-major, one vector per interval); a FaceDefTransform
rotates the eye Transforms (FAPs 23-26), the head (48-50) and the jaw (3, with its FaceDefMesh).
Every FaceDefMesh/FaceDefTransform points with USE at a DEF'd Shape/Transform (SF3DNode, as
GPAC requires, ``bifs.md`` §6.4).

Quantised variant (``quantised=True``): the QuantizationParameter is the *first element of
faceSceneGraph*, not a sibling of Face.  Under a QP active over the whole FDP, the FDP's
featurePointsCoord would store its 84-point count for the QP14 state machine and every coordIndex
of the face meshes would be coded with bitsize(84) = 7 bits (``bifs.md`` §4.5; GPAC silently
truncates).  Scoped to faceSceneGraph, the QP starts after featurePointsCoord (coded plainly) and
each IndexedFaceSet's own Coordinate sets the count.  normalQuant is FALSE (GPAC's quantised
normals/rotations are broken, §4.6) and no QP covers a FaceDefTransform (unset scale/translation
bounds, §4.7).  The deformation tables themselves have no quantisation category (FaceDefMesh
fields are category 0), so they are coded raw in both variants.

Everything is deterministic: ``seed`` only selects the small surface noise, and the same
arguments give the same scene, value for value.  Floats are float32 values.
"""

from __future__ import annotations

import math

import numpy as np

from ..bits import bitsize
from ..scene.model import AccessUnit, BifsConfig, BifsStream, Node, SceneReplace
from ..tables import FAP_FEATURE_POINT, bap_by_name, faps

__all__ = ["FEATURE_POINTS", "synthetic_face", "synthetic_body", "feature_points",
           "ring_sphere", "LOW_LEVEL_FAPS", "TRANSFORM_FAPS"]

# head half-sizes in metres: x (ear to ear), y (chin to skull top), z (depth)
HEAD_AXES = np.array([0.075, 0.10, 0.09])

LOW_LEVEL_FAPS = tuple(range(3, 69))                  # the 66 low-level FAPs
TRANSFORM_FAPS = (3, 23, 24, 25, 26, 48, 49, 50)       # FAPs with a FaceDefTransform

# --- feature points ---------------------------------------------------------------------------
# (name, kind, args): "uv" = a point of the front surface at normalised (x/A, y/B); "dir" = the
# surface point in a direction; "eye"/"tongue"/"mouth" = relative to those parts; "spine".
_FP_SPEC: tuple = (
    ("2.1", "uv", (0.0, -0.97)), ("2.2", "uv", (0.0, -0.455)), ("2.3", "uv", (0.0, -0.495)),
    ("2.4", "uv", (0.2, -0.475)), ("2.5", "uv", (-0.2, -0.475)), ("2.6", "uv", (0.1, -0.46)),
    ("2.7", "uv", (-0.1, -0.46)), ("2.8", "uv", (0.1, -0.49)), ("2.9", "uv", (-0.1, -0.49)),
    ("2.10", "uv", (0.0, -0.82)), ("2.11", "uv", (0.2, -0.84)), ("2.12", "uv", (-0.2, -0.84)),
    ("2.13", "dir", (0.85, -0.5, 0.1)), ("2.14", "dir", (-0.85, -0.5, 0.1)),
    ("3.1", "uv", (0.33, 0.22)), ("3.2", "uv", (-0.33, 0.22)), ("3.3", "uv", (0.33, 0.14)),
    ("3.4", "uv", (-0.33, 0.14)), ("3.5", "eye", (1,)), ("3.6", "eye", (-1,)),
    ("3.7", "uv", (0.47, 0.18)), ("3.8", "uv", (-0.19, 0.18)), ("3.9", "uv", (0.33, 0.11)),
    ("3.10", "uv", (-0.33, 0.11)), ("3.11", "uv", (0.19, 0.18)), ("3.12", "uv", (-0.47, 0.18)),
    ("3.13", "uv", (0.33, 0.25)), ("3.14", "uv", (-0.33, 0.25)),
    ("4.1", "uv", (0.14, 0.33)), ("4.2", "uv", (-0.14, 0.33)), ("4.3", "uv", (0.33, 0.38)),
    ("4.4", "uv", (-0.33, 0.38)), ("4.5", "uv", (0.5, 0.32)), ("4.6", "uv", (-0.5, 0.32)),
    ("5.1", "uv", (0.45, -0.28)), ("5.2", "uv", (-0.45, -0.28)), ("5.3", "uv", (0.55, -0.02)),
    ("5.4", "uv", (-0.55, -0.02)),
    ("6.1", "tongue", (0.0, 0.0, 1.0)), ("6.2", "tongue", (0.0, 1.0, 0.0)),
    ("6.3", "tongue", (1.0, 0.0, 0.0)), ("6.4", "tongue", (-1.0, 0.0, 0.0)),
    ("7.1", "spine", ()),
    ("8.1", "uv", (0.0, -0.42)), ("8.2", "uv", (0.0, -0.55)), ("8.3", "uv", (0.24, -0.475)),
    ("8.4", "uv", (-0.24, -0.475)), ("8.5", "uv", (0.12, -0.43)), ("8.6", "uv", (-0.12, -0.43)),
    ("8.7", "uv", (0.12, -0.535)), ("8.8", "uv", (-0.12, -0.535)), ("8.9", "uv", (-0.04, -0.41)),
    ("8.10", "uv", (0.04, -0.41)),
    ("9.1", "uv", (0.1, -0.2)), ("9.2", "uv", (-0.1, -0.2)), ("9.3", "uv", (0.0, -0.12)),
    ("9.4", "uv", (-0.07, -0.25)), ("9.5", "uv", (0.07, -0.25)), ("9.6", "uv", (-0.06, -0.02)),
    ("9.7", "uv", (0.06, -0.02)), ("9.8", "mouth", (0.0, 0.002, -0.008)),
    ("9.9", "mouth", (0.0, -0.002, -0.008)), ("9.10", "mouth", (0.0, 0.006, -0.01)),
    ("9.11", "mouth", (0.0, -0.006, -0.01)), ("9.12", "uv", (0.0, 0.04)),
    ("9.13", "uv", (0.05, 0.1)), ("9.14", "uv", (-0.05, 0.1)), ("9.15", "uv", (0.0, -0.26)),
    ("10.1", "dir", (1.0, 0.3, -0.1)), ("10.2", "dir", (-1.0, 0.3, -0.1)),
    ("10.3", "dir", (1.0, 0.1, -0.35)), ("10.4", "dir", (-1.0, 0.1, -0.35)),
    ("10.5", "dir", (1.0, -0.15, -0.05)), ("10.6", "dir", (-1.0, -0.15, -0.05)),
    ("10.7", "dir", (0.95, -0.1, 0.05)), ("10.8", "dir", (-0.95, -0.1, 0.05)),
    ("10.9", "dir", (0.95, 0.25, 0.05)), ("10.10", "dir", (-0.95, 0.25, 0.05)),
    ("11.1", "uv", (0.0, 0.62)), ("11.2", "uv", (-0.45, 0.58)), ("11.3", "uv", (0.45, 0.58)),
    ("11.4", "dir", (0.0, 1.0, 0.0)), ("11.5", "hair", (0.0, 1.0, 0.0)),
    ("11.6", "dir", (0.0, 0.1, -1.0)),
)
FEATURE_POINTS: tuple[str, ...] = tuple(name for name, _, _ in _FP_SPEC)


_DIRECTIONS = {"down": (0.0, -1.0, 0.0), "up": (0.0, 1.0, 0.0), "left": (1.0, 0.0, 0.0),
               "right": (-1.0, 0.0, 0.0), "forward": (0.0, 0.0, 1.0)}

# (axis of the FaceDefTransform rotation, angle factor): the face looks along +Z, its left is +X;
# positive yaw turns the gaze to the left, positive pitch down, positive roll to the right
_TRANSFORM_AXES = {23: (0.0, 1.0, 0.0), 24: (0.0, 1.0, 0.0), 25: (1.0, 0.0, 0.0),
                   26: (1.0, 0.0, 0.0), 48: (1.0, 0.0, 0.0), 49: (0.0, 1.0, 0.0),
                   50: (0.0, 0.0, 1.0), 3: (1.0, 0.0, 0.0)}

EYE_RADIUS = 0.0115
TONGUE_AXES = np.array([0.018, 0.005, 0.025])


def _f32(a) -> np.ndarray:
    return np.asarray(a, dtype=np.float32)


def _vec_list(a) -> list[tuple[float, ...]]:
    """float32 array (n, k) -> list of tuples of Python floats (exact float32 values; -0.0 is
    written as 0.0, as an author would)."""
    return [tuple(row) for row in (_f32(a) + np.float32(0.0)).astype(np.float64).tolist()]


def _normalise(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _gauss(n: np.ndarray, centre, width: float) -> np.ndarray:
    c = _normalise(centre)
    return np.exp(-(1.0 - n @ c) / (width * width))


def _uv_dir(u: float, v: float) -> np.ndarray:
    return _normalise((u, v, math.sqrt(max(1.0 - u * u - v * v, 0.02))))


def _head_surface(n: np.ndarray) -> np.ndarray:
    """Point of the (deformed ellipsoid) head surface in unit direction(s) ``n`` (..., 3)."""
    n = np.atleast_2d(n)
    base = n * HEAD_AXES
    bump = np.zeros(len(n))
    for centre, width, amp in (
            (_uv_dir(0.0, -0.1), 0.12, 0.020),      # nose
            (_uv_dir(0.0, 0.08), 0.07, 0.008),      # nose bridge
            (_uv_dir(0.33, 0.18), 0.12, -0.006),    # eye sockets
            (_uv_dir(-0.33, 0.18), 0.12, -0.006),
            (_uv_dir(0.3, 0.33), 0.12, 0.004),      # brow ridge
            (_uv_dir(-0.3, 0.33), 0.12, 0.004),
            (_uv_dir(0.55, -0.02), 0.15, 0.004),    # cheekbones
            (_uv_dir(-0.55, -0.02), 0.15, 0.004),
            (_uv_dir(0.0, -0.85), 0.12, 0.006),     # chin
            (_uv_dir(0.0, -0.475), 0.10, 0.004),    # lips
            (_uv_dir(0.0, -0.475), 0.03, -0.002),   # mouth line
            ((1.0, 0.1, -0.1), 0.10, 0.012),        # ears
            ((-1.0, 0.1, -0.1), 0.10, 0.012)):
        bump += amp * _gauss(n, centre, width)
    p = base + n * bump[:, None]
    # neck: narrow the lower back part of the head
    low = np.clip((-n[:, 1] - 0.6) / 0.4, 0.0, 1.0)
    p[:, 0] *= 1.0 - 0.35 * low * low
    p[:, 2] *= 1.0 - 0.25 * low * low
    return p


def _sphere_uv(n: np.ndarray) -> np.ndarray:
    """Texture coordinates of unit directions: u around the head (0.5 = front), v bottom to top."""
    n = np.atleast_2d(n)
    u = 0.5 + np.arctan2(n[:, 0], n[:, 2]) / (2.0 * math.pi)
    v = 1.0 - np.arccos(np.clip(n[:, 1], -1.0, 1.0)) / math.pi
    return np.stack([u, v], axis=1)


def ring_sphere(n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """A closed triangle mesh of the unit sphere with exactly ``n_vertices`` (>= 8) vertices.

    Two poles on the y axis and rings of latitude whose point counts follow the ring
    circumference; neighbouring rings are zipped with triangles.  Returns (unit directions
    (n, 3), triangles (2n - 4, 3)) with counter-clockwise triangles seen from outside.
    """
    if n_vertices < 8:
        raise ValueError("a ring sphere needs at least 8 vertices")
    inner = n_vertices - 2
    rings = max(2, int(round(math.sqrt(math.pi * inner / 4.0))))
    theta = math.pi * (np.arange(1, rings + 1) / (rings + 1))
    weight = np.sin(theta)
    exact = inner * weight / weight.sum()
    counts = np.maximum(np.floor(exact).astype(int), 3)
    # largest remainders get the leftover points (deterministic: ties by ring index)
    while counts.sum() < inner:
        k = int(np.argmax(exact - counts))
        counts[k] += 1
    while counts.sum() > inner:
        k = int(np.argmax(np.where(counts > 3, counts - exact, -np.inf)))
        counts[k] -= 1
    dirs = [(0.0, 1.0, 0.0)]
    ring_idx, ring_phi = [], []
    for i, (t, c) in enumerate(zip(theta, counts)):
        offset = 0.5 * (i % 2)
        phi = 2.0 * math.pi * (np.arange(c) + offset) / c - math.pi
        start = len(dirs)
        dirs.extend(zip(np.sin(t) * np.sin(phi), np.full(c, math.cos(t)), np.sin(t) * np.cos(phi)))
        ring_idx.append(np.arange(start, start + c))
        ring_phi.append(phi)
    bottom = len(dirs)
    dirs.append((0.0, -1.0, 0.0))
    tris = []
    first = ring_idx[0]
    for j in range(len(first)):
        tris.append((0, first[j], first[(j + 1) % len(first)]))
    for a_idx, a_phi, b_idx, b_phi in zip(ring_idx, ring_phi, ring_idx[1:], ring_phi[1:]):
        i = j = 0
        na, nb = len(a_idx), len(b_idx)
        while i < na or j < nb:
            next_a = a_phi[i + 1] if i + 1 < na else a_phi[0] + 2 * math.pi
            next_b = b_phi[j + 1] if j + 1 < nb else b_phi[0] + 2 * math.pi
            if j >= nb or (i < na and next_a <= next_b):
                tris.append((a_idx[i % na], b_idx[j % nb], a_idx[(i + 1) % na]))
                i += 1
            else:
                tris.append((a_idx[i % na], b_idx[j % nb], b_idx[(j + 1) % nb]))
                j += 1
    last = ring_idx[-1]
    for j in range(len(last)):
        tris.append((bottom, last[(j + 1) % len(last)], last[j]))
    d = np.array(dirs)
    t = np.array(tris, dtype=np.int64)
    # orient every triangle counter-clockwise seen from outside
    normal = np.cross(d[t[:, 1]] - d[t[:, 0]], d[t[:, 2]] - d[t[:, 0]])
    flip = (normal * d[t].sum(axis=1)).sum(axis=1) < 0
    t[flip] = t[flip][:, [0, 2, 1]]
    return d, t


def _face_index(tris: np.ndarray) -> list[int]:
    tris = np.asarray(tris)
    out = np.full((len(tris), tris.shape[1] + 1), -1, dtype=np.int64)
    out[:, :-1] = tris
    return out.ravel().tolist()


class _Ids:
    """Node IDs in order of first appearance in the scene text (as MP4Box's BT loader numbers)."""

    def __init__(self):
        self.next = 1

    def node(self, type_: str, name: str | None = None, **fields) -> Node:
        n = Node(type_, {k: v for k, v in fields.items() if v is not None})
        if name is not None:
            n.node_id, n.name = self.next, name
            self.next += 1
        return n


def _parts():
    """Positions of the head parts (head coordinates, metres)."""
    mouth = _head_surface(_uv_dir(0.0, -0.475))[0]
    eyes = {}
    for side in (1, -1):
        n = _uv_dir(0.33 * side, 0.18)
        eyes[side] = _head_surface(n)[0] - n * 0.010
    tongue_centre = mouth + np.array([0.0, -0.012, -0.028])
    spine = np.array([0.0, -0.06, -0.02])
    jaw_hinge = np.array([0.0, -0.03, -0.02])
    return mouth, eyes, tongue_centre, spine, jaw_hinge


def feature_points() -> dict[str, np.ndarray]:
    """The neutral positions (head coordinates) of the 84 MPEG-4 feature points, in standard order."""
    mouth, eyes, tongue_centre, spine, _ = _parts()
    out = {}
    for name, kind, args in _FP_SPEC:
        if kind == "uv":
            p = _head_surface(_uv_dir(*args))[0]
        elif kind == "dir":
            p = _head_surface(_normalise(args))[0]
        elif kind == "hair":
            p = _head_surface(_normalise(args))[0] + np.array([0.0, 0.008, 0.0])
        elif kind == "eye":
            p = eyes[args[0]] + np.array([0.0, 0.0, EYE_RADIUS])
        elif kind == "tongue":
            p = tongue_centre + TONGUE_AXES * np.array(args)
        elif kind == "mouth":
            p = mouth + np.array(args)
        else:
            p = spine
        out[name] = p
    return out


def _fp_uv(p: np.ndarray) -> np.ndarray:
    return _sphere_uv(_normalise(p / HEAD_AXES))[0]


def _weights(points: np.ndarray, centre: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices within ``radius`` of ``centre`` and their smooth fall-off weights (3 decimals)."""
    d = np.linalg.norm(points - centre, axis=1)
    idx = np.nonzero(d < radius)[0]
    if len(idx) == 0:
        idx = np.array([int(np.argmin(d))])
    w = np.round((1.0 - (d[idx] / radius) ** 2) ** 2, 3)
    keep = w > 0
    if not keep.any():
        keep[np.argmin(d[idx])] = True
        w = np.where(keep, 0.001, w)
    return idx[keep], w[keep]


def _fap_region(fap: int, group: int) -> tuple[str, float]:
    """(which Shape the FaceDefMesh deforms, radius of the influenced region)."""
    if fap in (3, 14, 15, 18):
        return "FACE", 0.05                     # jaw movements: the whole chin
    if 19 <= fap <= 22:
        return "FACE", 0.012                    # eyelids
    if 27 <= fap <= 30:
        return ("LEYEBALL" if fap % 2 else "REYEBALL"), (1.0 if fap <= 28 else 0.0055)
    if 43 <= fap <= 47:
        return "TONGUE", 0.03
    if group == 5:
        return "FACE", 0.03                     # cheeks
    if group == 10:
        return "FACE", 0.025                    # ears
    if group == 9:
        return "FACE", 0.015                    # nose
    return "FACE", 0.018                        # lips, eyebrows


def _face_def_mesh(fap_row, points: np.ndarray, centre: np.ndarray,
                   radius: float, use: Node) -> Node | None:
    fap = fap_row.fap
    idx, w = _weights(points, centre, radius)
    motion = fap_row.positive_motion
    if motion in _DIRECTIONS:
        direction = np.tile(np.array(_DIRECTIONS[motion]), (len(idx), 1))
        if fap == 3:                             # the chin opens down and slightly back
            direction = np.tile(_normalise((0.0, -1.0, -0.25)), (len(idx), 1))
    elif motion == "growing":                    # pupil dilation: radial in the eye's x-y plane
        off = points[idx] - centre
        off[:, 2] = 0.0
        norm = np.linalg.norm(off, axis=1, keepdims=True)
        direction = np.where(norm > 1e-9, off / np.maximum(norm, 1e-12), 0.0)
    else:                                        # tongue roll, "concave upward": sides rise
        lateral = np.abs(points[idx, 0] - centre[0]) / TONGUE_AXES[0]
        direction = np.stack([np.zeros(len(idx)), np.clip(lateral, 0, 1), np.zeros(len(idx))], 1)
    # a FAP in FAPU moves by about one unit distance at 1024; angle units (AU = 1e-5 rad) less
    scale = 0.005 if fap_row.unit == "AU" else 1.0
    pos = np.round(direction * (w * scale)[:, None], 4)
    limit = int(fap_row.default_intra_range) * int(fap_row.qp)
    if fap_row.direction == "U":
        borders = [0, limit]
        disp = pos
    else:
        # negative side: displacement per unit moved towards negative values (deformation.md §2)
        borders = [-limit, 0, limit]
        neg = np.round(-direction * (w * scale * 0.8)[:, None], 4)
        disp = np.stack([neg, pos], axis=1).reshape(-1, 3)
    return Node("FaceDefMesh", {"faceSceneGraphNode": use,
                                "intervalBorders": borders,
                                "coordIndex": idx.tolist(),
                                "displacements": _vec_list(disp)})


def _qp(bounds_min, bounds_max, position_bits: int, texture_bits: int) -> Node:
    lo = np.floor(np.asarray(bounds_min) * 1000.0 - 1.0) / 1000.0
    hi = np.ceil(np.asarray(bounds_max) * 1000.0 + 1.0) / 1000.0
    fields = {"position3DQuant": True,
              "position3DMin": tuple(_f32(lo).astype(float).tolist()),
              "position3DMax": tuple(_f32(hi).astype(float).tolist()),
              "position3DNbBits": position_bits,
              "textureCoordinateNbBits": texture_bits,
              "normalQuant": False}
    if position_bits == 16:
        del fields["position3DNbBits"]          # default value: not written, keep the scene canonical
    if texture_bits == 16:
        del fields["textureCoordinateNbBits"]
    return Node("QuantizationParameter", fields)


def _stream(root: Node, max_id: int) -> BifsStream:
    cfg = BifsConfig(node_id_bits=max(1, bitsize(max_id)))
    return BifsStream(cfg, [AccessUnit(0, [SceneReplace(root)])])


def synthetic_face(n_vertices: int = 10000, *, with_tables: bool = True, quantised: bool = False,
                   seed: int = 0, position_bits: int = 14, texture_bits: int = 12,
                   with_fit: bool = False, pmf_layout: bool = False) -> BifsStream:
    """A plausible MPEG-4 face model as a one-AU BIFS stream (SceneReplace); see the module doc.

    ``n_vertices``: exact vertex count of the face mesh (>= 8); ``with_tables``: one FaceDefTables
    per low-level FAP 3..68; ``quantised``: a QuantizationParameter (position3D ``position_bits``
    over the bounds of everything it covers, texture coordinates ``texture_bits``, normalQuant
    FALSE) as the first element of faceSceneGraph; ``seed``: the surface noise; ``pmf_layout``
    (with ``quantised``): every mesh Coordinate is DEF'd in a face-less carrier IndexedFaceSet
    and USE'd by its mesh, so that predictive MF coding can code the points too (the layout of
    GPAC-checked vector ``pmf_body_2000``, bifs.md 5.1).
    """
    if pmf_layout and not quantised:
        raise ValueError("pmf_layout needs quantised=True (predictive fields are quantised)")
    if not 8 <= n_vertices <= 1_000_000:
        raise ValueError("n_vertices must be in 8 .. 1000000")
    if not 1 <= position_bits <= 31 or not 1 <= texture_bits <= 31:
        raise ValueError("quantiser bit counts must be in 1 .. 31")
    rng = np.random.default_rng(seed)
    _, eyes, tongue_centre, spine, jaw_hinge = _parts()
    ids = _Ids()

    # --- geometry (computed first: the QP bounds and the tables need it) ---
    dirs, tris = ring_sphere(n_vertices)
    face_pts = _head_surface(dirs) + dirs * rng.normal(0.0, 0.0002, (len(dirs), 1))
    face_pts = _f32(face_pts).astype(np.float64)
    face_uv = _f32(np.round(_sphere_uv(dirs), 5)).astype(np.float64)
    # the eyes and the tongue scale down with small face meshes (at most 122 / 82 vertices)
    eye_dirs, eye_tris = ring_sphere(max(26, min(122, n_vertices // 40)))
    eye_local = _f32(eye_dirs * EYE_RADIUS).astype(np.float64)
    eye_uv = _f32(np.round(_sphere_uv(eye_dirs), 5)).astype(np.float64)
    tongue_dirs, tongue_tris = ring_sphere(max(18, min(82, n_vertices // 60)))
    tongue_pts = _f32(tongue_centre + tongue_dirs * TONGUE_AXES).astype(np.float64)
    fps = feature_points()
    fp_arr = _f32(np.array([fps[k] for k in FEATURE_POINTS])).astype(np.float64)
    fp_uv = _f32(np.round(np.array([_fp_uv(fps[k]) for k in FEATURE_POINTS]), 5))

    eye_centres = {s: _f32(eyes[s]).astype(np.float64) for s in (1, -1)}
    spine32 = tuple(_f32(spine).astype(float).tolist())
    hinge32 = tuple(_f32(jaw_hinge).astype(float).tolist())

    # --- scene, in text order (node IDs follow first appearance) ---
    def coord(name: str, pts) -> tuple[list[Node], Node]:
        """(carrier shapes to put before the mesh's Shape, the Coordinate for its IFS)."""
        c = Node("Coordinate", {"point": _vec_list(pts)})
        if not pmf_layout:
            return [], c
        # bifs.md 5.1: a predictively coded Coordinate.point stores a QP14 count of 0, so it is
        # DEF'd in a carrier IndexedFaceSet without faces and reached by USE from the real one
        c.node_id, c.name = ids.next, name + "_COORD"
        ids.next += 1
        return [Node("Shape", {"geometry": Node("IndexedFaceSet", {"coord": c})})], c

    fap = ids.node("FAP", "FAP")
    head = ids.node("Transform", "HEAD", center=spine32)
    face_carrier, face_coord = coord("FACE", face_pts)
    face_shape = ids.node("Shape", "FACE")
    face_shape.fields["appearance"] = Node("Appearance", {
        "material": Node("Material", {"diffuseColor": (0.875, 0.71875, 0.625)}),
        "texture": Node("ImageTexture", {"url": ["face_texture.png"]})})
    face_shape.fields["geometry"] = Node("IndexedFaceSet", {
        "coord": face_coord,
        "texCoord": Node("TextureCoordinate", {"point": _vec_list(face_uv)}),
        "coordIndex": _face_index(tris),
        "creaseAngle": float(np.float32(0.5))})
    jaw = ids.node("Transform", "JAW", center=hinge32)
    tongue_carrier, tongue_coord = coord("TONGUE", tongue_pts)
    tongue_shape = ids.node("Shape", "TONGUE")
    tongue_shape.fields["appearance"] = Node("Appearance", {
        "material": Node("Material", {"diffuseColor": (0.75, 0.375, 0.375)})})
    tongue_shape.fields["geometry"] = Node("IndexedFaceSet", {
        "coord": tongue_coord,
        "coordIndex": _face_index(tongue_tris)})
    jaw.fields["children"] = tongue_carrier + [tongue_shape]
    eye_nodes = {}
    for side, tname, sname in ((1, "LEYE", "LEYEBALL"), (-1, "REYE", "REYEBALL")):
        t = ids.node("Transform", tname, translation=tuple(eye_centres[side].tolist()))
        carrier, eye_coord = coord(sname, eye_local)
        s = ids.node("Shape", sname)
        s.fields["appearance"] = Node("Appearance", {
            "material": Node("Material", {"diffuseColor": (0.9375, 0.9375, 0.9375)})})
        s.fields["geometry"] = Node("IndexedFaceSet", {
            "coord": eye_coord,
            "texCoord": Node("TextureCoordinate", {"point": _vec_list(eye_uv)}),
            "coordIndex": _face_index(eye_tris)})
        t.fields["children"] = carrier + [s]
        eye_nodes[side] = (t, s)
    head.fields["children"] = face_carrier + [face_shape, jaw, eye_nodes[1][0], eye_nodes[-1][0]]

    scene_graph: list[Node] = [head]
    if quantised:
        cat1 = np.concatenate([face_pts, tongue_pts, eye_local,
                               np.array([spine32, hinge32, eye_centres[1], eye_centres[-1]])])
        scene_graph.insert(0, _qp(cat1.min(axis=0), cat1.max(axis=0), position_bits, texture_bits))

    tables: list[Node] = []
    if with_tables:
        shapes = {"FACE": (face_shape, face_pts), "TONGUE": (tongue_shape, tongue_pts),
                  "LEYEBALL": (eye_nodes[1][1], eye_local + eye_centres[1]),
                  "REYEBALL": (eye_nodes[-1][1], eye_local + eye_centres[-1])}
        transforms = {23: eye_nodes[1][0], 24: eye_nodes[-1][0], 25: eye_nodes[1][0],
                      26: eye_nodes[-1][0], 48: head, 49: head, 50: head, 3: jaw}
        rows = {r.fap: r for r in faps()}
        for k in LOW_LEVEL_FAPS:
            row = rows[k]
            fields: dict = {"fapID": k}
            if k in _TRANSFORM_AXES:
                angle = 10.0 if k == 3 else 1.0
                fields["faceDefTransform"] = [Node("FaceDefTransform", {
                    "faceSceneGraphNode": transforms[k],
                    "rotationDef": _TRANSFORM_AXES[k] + (angle,)})]
            if k not in (23, 24, 25, 26, 48, 49, 50):
                shape_name, radius = _fap_region(k, row.group)
                shape, pts = shapes[shape_name]
                centre = fps[FAP_FEATURE_POINT[k]]
                fields["faceDefMesh"] = [_face_def_mesh(row, pts, centre, radius, shape)]
            tables.append(Node("FaceDefTables", fields))

    fdp = Node("FDP", {"featurePointsCoord": Node("Coordinate", {"point": _vec_list(fp_arr)}),
                       "textureCoord": Node("TextureCoordinate", {"point": _vec_list(fp_uv)}),
                       "faceSceneGraph": scene_graph})
    if tables:
        fdp.fields["faceDefTables"] = tables
    face = Node("Face", {"fap": fap, "fdp": fdp})
    if with_fit:
        # FIT: open_jaw (3) drives thrust_jaw (14) with a first-order polynomial (ISO 14496-2 FIT)
        face.fields["fit"] = Node("FIT", {"FAPs": [3, 14, -1], "Graph": [0, 1],
                                          "numeratorExp": [1, 0], "denominatorExp": [0, 0],
                                          "numeratorImpulse": [1], "numeratorTerms": [1],
                                          "denominatorTerms": [1], "numeratorCoefs": [0.25],
                                          "denominatorCoefs": [1.0]})
    root = Node("Group", {"children": [face]})
    return _stream(root, ids.next - 1)


def _tube(n_rings: int, n_around: int, radius: float, length: float) -> tuple[np.ndarray, np.ndarray]:
    """An open cylinder along -Y from the origin: points (n_rings*n_around, 3) and quads."""
    t = np.linspace(0.0, 1.0, n_rings)
    phi = 2.0 * math.pi * np.arange(n_around) / n_around
    r = radius * (1.0 - 0.25 * t)                          # tapering limb
    pts = np.stack([np.outer(r, np.sin(phi)).ravel(), np.repeat(-length * t, n_around),
                    np.outer(r, np.cos(phi)).ravel()], axis=1)
    quads = []
    for i in range(n_rings - 1):
        for j in range(n_around):
            a, b = i * n_around + j, i * n_around + (j + 1) % n_around
            quads.append((a, a + n_around, b + n_around, b))
    return pts, np.array(quads, dtype=np.int64)


def synthetic_body(n_rings: int = 12, n_around: int = 10, *, quantised: bool = False,
                   seed: int = 0, position_bits: int = 12) -> BifsStream:
    """A small body model: Body { BDP { bodySceneGraph [segments], bodyDefTables [...] }, BAP {} }.

    The segments are a torso and two arms (DEF'd Transforms with tube meshes whose IndexedFaceSets
    are DEF'd: ``bodySceneGraphNodeName`` names them, deformation.md §4).  Each arm has a
    BodyDefTable over its shoulder and elbow flexion BAPs: key row 0 is the neutral posture with
    zero displacements, the other rows bulge the elbow vertices.  With ``quantised`` a
    QuantizationParameter (position3D over the bounds, normalQuant FALSE) precedes the Body in
    the Group, as in GPAC's ``fba_body`` vector (a BDP has no featurePointsCoord, so the QP14
    count of each IndexedFaceSet is its own).
    """
    if n_rings < 2 or n_around < 3:
        raise ValueError("a tube needs at least 2 rings of 3 points")
    rng = np.random.default_rng(seed)
    ids = _Ids()
    body = ids.node("Body", "BODY")
    root_t = ids.node("Transform", "HUMANOIDROOT", translation=(0.0, 1.0, 0.0))
    segments, tables, all_pts = [], [], []
    for _seg, (name, translation, radius, length) in enumerate((
            ("TORSO", (0.0, 0.5, 0.0), 0.16, 0.55), ("L_ARM", (0.2, 0.45, 0.0), 0.05, 0.6),
            ("R_ARM", (-0.2, 0.45, 0.0), 0.05, 0.6))):
        pts, quads = _tube(n_rings, n_around, radius, length)
        pts = _f32(pts + rng.normal(0.0, 0.0005, pts.shape)).astype(np.float64)
        all_pts.append(pts)
        all_pts.append(np.array([translation]))
        translation = tuple(_f32(translation).astype(float).tolist())
        t = ids.node("Transform", name, translation=translation)
        ifs = ids.node("IndexedFaceSet", name + "_SKIN",
                       coord=Node("Coordinate", {"point": _vec_list(pts)}),
                       coordIndex=_face_index(quads))
        t.fields["children"] = [Node("Shape", {"geometry": ifs})]
        segments.append(t)
        if name == "TORSO":
            continue
        side = "l" if name == "L_ARM" else "r"
        baps = [bap_by_name()[f"{side}_shoulder_flexion"].bap,
                bap_by_name()[f"{side}_elbow_flexion"].bap]
        elbow = np.array([0.0, -length / 2, 0.0])
        idx, w = _weights(pts, elbow, length / 4)
        keys = [(0, 0), (50000, 0), (0, 100000), (50000, 100000)]
        disp = []
        for s_flex, e_flex in keys:
            bulge = 0.01 * (e_flex / 100000.0) + 0.002 * (s_flex / 50000.0)
            out = pts[idx] * np.array([1.0, 0.0, 1.0])
            norm = np.linalg.norm(out, axis=1, keepdims=True)
            d = np.round(out / np.maximum(norm, 1e-9) * (w * bulge)[:, None], 4)
            disp.extend(_vec_list(d))
        tables.append(Node("BodyDefTable", {
            "bodySceneGraphNodeName": name + "_SKIN", "bapIDs": baps, "vertexIds": idx.tolist(),
            "bapCombinations": [v for row in keys for v in row], "displacements": disp,
            "numInterpolateKeys": 3}))
    root_t.fields["children"] = segments
    bap = ids.node("BAP", "BAP")
    body.fields["bdp"] = Node("BDP", {"bodySceneGraph": [root_t], "bodyDefTables": tables})
    body.fields["bap"] = bap
    children: list[Node] = [body]
    if quantised:
        # the segment translations are category 1 too: the bounds cover them (in their own frame)
        cat1 = np.concatenate(all_pts + [np.array([(0.0, 1.0, 0.0)])])
        qp = _qp(cat1.min(axis=0), cat1.max(axis=0), position_bits, 16)
        children.insert(0, qp)
    return _stream(Node("Group", {"children": children}), ids.next - 1)
