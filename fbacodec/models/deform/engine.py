"""The deformation engine: a face/body model (a decoded scene) + FAP/BAP frames -> vertices.

Built once per model (:class:`Deformer`), evaluated for all frames at once
(:meth:`Deformer.evaluate`), vectorised with numpy over vertices and frames:

* every deformed Coordinate gets a set of *targets* (vertex indices + displacement vectors) and
  one weight per target and frame; its local points are ``neutral + weights @ targets``:
  - a FaceDefMesh gives one target per interval, weight ``FAPU * covered length``
    (:func:`.face.interval_weights`; FAP 1/2 tables: the high-level amplitude, FAPU 1);
  - a BodyDefTable gives one target per non-zero key row, weight ``f_i`` of the paper's
    interpolation (:func:`.body.key_weights`); tables on one vertex add up;
  displacements are in the Coordinate's own frame (the IndexedFaceSet's), before the Transforms
  above it: "the tables correct the skin on top of that rigid motion" (deformation.md §4);
* every Transform of the scene graph gets per-frame translation / rotation / scale:
  ``R = R_neutral * R_BAP * R_FAP_a * R_FAP_b ...`` (BAP joint rotation first, then the
  FaceDefTransform rotations in increasing FAP number, models.md §3.3 and deformation.md §3),
  scales multiply relative to the neutral scale, translations add;
* world positions follow the scene graph (Transform = T C R SR S SR^-1 C^-1, as VRML).

The same decomposition (targets x weights, Transforms per frame) is what the glTF export
writes, so the export is exact by construction; the test suite checks it against the file.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...animation import Animation
from ...errors import ModelError
from ...scene.model import BifsStream, Node
from ..fapu import fapu as compute_fapu
from ..fdp import (body_def_tables, body_nodes, corner_colours, face_def_tables, face_nodes,
                   feature_points, field_value, joints, node_label, nodes_by_name,
                   polygon_triangles, scene_root, shape_coordinate)
from .body import INTERPOLATIONS, ROTATION_ORDER, TRANSLATION_AXES, BAP_JOINTS, bap_joint_axes, \
    key_weights
from .face import high_level_amplitudes, interval_weights
from .rotation import axis_angle_matrix, axis_matrix, transform_matrix

__all__ = ["Deformer", "Frames", "GraphNode", "MeshInstance", "CoordTargets"]

_CHILD_FIELDS = {"Group": ("children",), "Transform": ("children",), "Face": ("fdp",),
                 "FDP": ("faceSceneGraph",), "Body": ("bdp",), "BDP": ("bodySceneGraph",),
                 "Switch": ("choice",), "LOD": ("level",), "Anchor": ("children",),
                 "Billboard": ("children",), "Collision": ("children",)}


@dataclass
class GraphNode:
    """A node of the drawn scene graph that places its children: a Transform (animated or not)
    or a pure grouping node (identity)."""
    node: Node
    parent: int                      # index in Deformer.graph, -1 for the root
    translation: np.ndarray          # neutral (3,)
    rotation: np.ndarray             # neutral axis-angle (4,)
    scale: np.ndarray                # neutral (3,)
    center: np.ndarray               # (3,)
    scale_orientation: np.ndarray    # axis-angle (4,)

    @property
    def is_transform(self) -> bool:
        return self.node.type == "Transform"


@dataclass
class MeshInstance:
    """A Shape with an IndexedFaceSet at one place of the scene graph."""
    parent: int                      # GraphNode index
    shape: Node
    coordinate: Node
    triangles: np.ndarray            # (n, 3)
    colour: np.ndarray               # diffuse colour (3,)
    name: str
    corner_colours: np.ndarray | None = None   # (n, 3, 3) from a Color node, else None
    colours_per_vertex: bool = False  # the Color node is indexed by vertex (no colorIndex)


@dataclass
class CoordTargets:
    """The deformation of one Coordinate: neutral points and its targets."""
    coordinate: Node
    neutral: np.ndarray              # (N, 3)
    labels: list[str] = field(default_factory=list)
    indices: list[np.ndarray] = field(default_factory=list)       # per target (M,)
    vectors: list[np.ndarray] = field(default_factory=list)       # per target (M, 3)
    _sources: list = field(default_factory=list)   # (kind, data, first target, n targets)
    _dense: tuple | None = None

    def dense(self) -> tuple[np.ndarray, np.ndarray]:
        """(affected vertex indices (A,), targets (n_targets, A*3)): duplicates summed."""
        if self._dense is None:
            if not self.indices:
                self._dense = (np.zeros(0, np.int64), np.zeros((0, 0)))
            else:
                aff = np.unique(np.concatenate(self.indices))
                B = np.zeros((len(self.indices), len(aff), 3))
                for t, (idx, vec) in enumerate(zip(self.indices, self.vectors)):
                    np.add.at(B[t], np.searchsorted(aff, idx), vec)
                self._dense = (aff, B.reshape(len(self.indices), -1))
        return self._dense

    def blocks(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """The targets as dense blocks over vertex groups: the affected vertices grouped by the
        set of targets that move them; per group (flat xyz rows (3g,), target numbers (k,),
        block (3g, k)).  Their products cost exactly the non-zero entries (a FaceDefMesh region
        is small), where one dense matrix over every affected vertex costs about ten times more."""
        if getattr(self, "_blocks", None) is None:
            aff, B = self.dense()
            self._blocks = []
            if len(aff):
                n_t = len(self.indices)
                B3 = B.reshape(n_t, len(aff), 3)
                moved = np.zeros((n_t, len(aff)), bool)
                for t, idx in enumerate(self.indices):
                    moved[t, np.searchsorted(aff, idx)] = True
                keys = np.packbits(moved, axis=0).T
                _, group = np.unique(keys, axis=0, return_inverse=True)
                group = group.reshape(-1)
                for g in range(group.max() + 1):
                    rows = np.nonzero(group == g)[0]
                    tg = np.nonzero(moved[:, rows[0]])[0]
                    block = B3[tg][:, rows].transpose(1, 2, 0).reshape(len(rows) * 3, len(tg))
                    cols = (aff[rows][:, None] * 3 + np.arange(3)).ravel()
                    self._blocks.append((cols, tg, np.ascontiguousarray(block)))
        return self._blocks

    def columns(self) -> np.ndarray:
        """Flat (x, y, z) rows of the affected vertices, (A*3,)."""
        aff, _ = self.dense()
        return (aff[:, None] * 3 + np.arange(3)).ravel()

    def dense_t(self) -> np.ndarray:
        """The transposed targets (A*3, n_targets), contiguous."""
        if getattr(self, "_dense_t", None) is None:
            self._dense_t = np.ascontiguousarray(self.dense()[1].T)
        return self._dense_t


@dataclass
class Frames:
    """The result of :meth:`Deformer.evaluate`: everything per frame."""
    deformer: "Deformer"
    times: np.ndarray                         # (T,) seconds from the first frame
    frame_rate: float
    weights: dict[int, np.ndarray]            # id(Coordinate) -> (T, n_targets)
    translations: dict[int, np.ndarray]       # graph index -> (T, 3)  (Transforms only)
    rotations: dict[int, np.ndarray]          # graph index -> (T, 3, 3)
    scales: dict[int, np.ndarray]             # graph index -> (T, 3)
    world: list[np.ndarray]                   # graph index -> (T, 4, 4) world matrix
    _local: dict = field(default_factory=dict)

    @property
    def nframes(self) -> int:
        return len(self.times)

    def local_points(self, coordinate: Node) -> np.ndarray:
        """(T, N, 3) points of ``coordinate`` in its own frame (a strided view of a vertex-major
        array; do not write to it)."""
        key = id(coordinate)
        if key not in self._local:
            ct = self.deformer.coords.get(key)
            if ct is None:
                raise KeyError(f"{node_label(coordinate)} is not a Coordinate of the model")
            T, N = self.nframes, len(ct.neutral)
            # vertex-major layout (N*3, T): the scatter of the affected rows is then a copy of
            # whole rows, several times faster than scattering along the vertex axis
            out = np.empty((N * 3, T))
            out[:] = ct.neutral.reshape(-1, 1)
            if ct.indices:
                wt = np.ascontiguousarray(self.weights[key].T)          # (n_targets, T)
                for cols, tg, block in ct.blocks():
                    out[cols] += block @ wt[tg]
            self._local[key] = out.reshape(N, 3, T)
        return self._local[key].transpose(2, 0, 1)
        return self._local[key]

    def world_points(self, instance: int | MeshInstance) -> np.ndarray:
        """(T, N, 3) points of a mesh instance in world coordinates (a strided view of a
        vertex-major (N, 3, T) array)."""
        inst = self.deformer.instances[instance] if isinstance(instance, int) else instance
        self.local_points(inst.coordinate)
        p = self._local[id(inst.coordinate)]                 # (N, 3, T)
        m = self.world[inst.parent]
        if np.array_equal(m[:, :3, :3], np.broadcast_to(np.eye(3), m[:, :3, :3].shape)):
            return (p + m[:, :3, 3].T[None]).transpose(2, 0, 1)      # translation only
        out = np.empty(p.shape)
        tmp = np.empty(p.shape[::2])
        # out[n, i, t] = sum_j R[t, i, j] p[n, j, t] + tr[t, i]: nine (N, T) multiply-adds in
        # the vertex-major layout, far cheaper than T tiny (N x 3) @ (3 x 3) products
        for i in range(3):
            o = out[:, i, :]
            np.multiply(p[:, 0, :], m[:, i, 0], out=o)
            for j in (1, 2):
                np.multiply(p[:, j, :], m[:, i, j], out=tmp)
                o += tmp
            o += m[:, i, 3]
        return out.transpose(2, 0, 1)


def _rotation_matrix(axis_angle) -> np.ndarray:
    r = np.asarray(axis_angle, dtype=np.float64)
    return axis_angle_matrix(r[:3], np.float64(r[3])) if np.linalg.norm(r[:3]) > 0 else np.eye(3)


class Deformer:
    """A model ready to deform.  ``model``: a BifsStream (its first SceneReplace) or a root Node.

    Options: ``bap_signs`` ``"greta"`` (default, models.md §3.3) or ``"visage"``;
    ``body_interpolation`` ``"paper"`` (default, deformation.md §4) or ``"inverse-distance"``
    (exact at the keys); ``translation_unit``: model units per unit of BAP 181-183 (default 1e-3:
    millimetres in a model in metres, as Greta reads them, fba-stream.md §10).
    """

    def __init__(self, model: BifsStream | Node, *, bap_signs: str = "greta",
                 body_interpolation: str = "paper", translation_unit: float = 1e-3):
        if body_interpolation not in INTERPOLATIONS:
            raise ValueError(f"unknown BodyDefTable interpolation {body_interpolation!r}")
        self.root = scene_root(model) if isinstance(model, BifsStream) else model
        self.bap_axes = bap_joint_axes(bap_signs)
        self.body_interpolation = body_interpolation
        self.translation_unit = float(translation_unit)
        self.graph: list[GraphNode] = []
        self.instances: list[MeshInstance] = []
        self.coords: dict[int, CoordTargets] = {}
        self._build_graph()
        self.names = nodes_by_name(self.root)
        self.joints = joints(self.root)
        self._graph_index = {id(g.node): i for i, g in enumerate(self.graph)}
        # face: FaceDefTransforms by Transform, targets by Coordinate
        self.fapu: dict[str, float] | None = None
        self.face_transforms: dict[int, list] = {}
        self.faces = face_nodes(self.root)
        self.bodies = body_nodes(self.root)
        for face in self.faces:
            fdp = face.fields.get("fdp")
            if fdp is not None:
                self._add_face(fdp)
        for body in self.bodies:
            bdp = body.fields.get("bdp")
            if bdp is not None:
                self._add_body(bdp)

    # --- building ------------------------------------------------------------------------------
    def _build_graph(self) -> None:
        def visit(node: Node, parent: int, path: tuple) -> None:
            if id(node) in path:
                raise ModelError("is its own ancestor (a USE cycle)", node=node_label(node))
            if node.type == "Shape":
                geom = node.fields.get("geometry")
                if geom is not None and geom.type == "IndexedFaceSet" and geom.fields.get("coord"):
                    ifs, coord = shape_coordinate(node, node_label(node), "geometry")
                    pts = np.asarray(coord.fields.get("point", []), dtype=np.float64).reshape(-1, 3)
                    label = f"{node_label(node)} IndexedFaceSet"
                    tris, pos, face_of = polygon_triangles(ifs.fields.get("coordIndex", []),
                                                           len(pts), label, corners=True)
                    self._coord(coord)
                    self.instances.append(MeshInstance(
                        parent, node, coord, tris, _colour(node), node.name or node.type,
                        corner_colours(ifs, pos, face_of, label),
                        bool(field_value(ifs, "colorPerVertex"))
                        and not ifs.fields.get("colorIndex")))
                return
            fields = _CHILD_FIELDS.get(node.type)
            if fields is None:
                return
            if node.type == "Transform":
                g = GraphNode(node, parent,
                              np.asarray(field_value(node, "translation"), np.float64),
                              np.asarray(field_value(node, "rotation"), np.float64),
                              np.asarray(field_value(node, "scale"), np.float64),
                              np.asarray(field_value(node, "center"), np.float64),
                              np.asarray(field_value(node, "scaleOrientation"), np.float64))
            else:
                g = GraphNode(node, parent, np.zeros(3), np.array([0.0, 0.0, 1.0, 0.0]),
                              np.ones(3), np.zeros(3), np.array([0.0, 0.0, 1.0, 0.0]))
            self.graph.append(g)
            me = len(self.graph) - 1
            for f in fields:
                v = node.fields.get(f)
                kids = v if isinstance(v, list) else ([v] if isinstance(v, Node) else [])
                if node.type == "Switch":
                    which = node.fields.get("whichChoice", -1)
                    kids = [kids[which]] if 0 <= which < len(kids) else []
                elif node.type == "LOD":
                    kids = kids[:1]
                for k in kids:
                    if isinstance(k, Node):
                        visit(k, me, path + (id(node),))
        visit(self.root, -1, ())

    def _coord(self, coord: Node) -> CoordTargets:
        ct = self.coords.get(id(coord))
        if ct is None:
            pts = np.asarray(coord.fields.get("point", []), dtype=np.float64).reshape(-1, 3)
            ct = CoordTargets(coord, pts)
            self.coords[id(coord)] = ct
        return ct

    def _add_face(self, fdp: Node) -> None:
        meshes, transforms = face_def_tables(fdp)
        if any(t.fap >= 3 for t in meshes + transforms):
            self.fapu = compute_fapu(feature_points(fdp))
        from ..fapu import fapu_of_faps
        unit = fapu_of_faps(self.fapu) if self.fapu else np.ones(69)
        for m in meshes:
            ct = self._coord(m.coordinate)
            first = len(ct.indices)
            for k in range(len(m.borders) - 1):
                ct.labels.append(f"FAP {m.fap}" + (f" #{m.high_level_select}" if m.fap < 3 else "")
                                 + f" interval [{m.borders[k]}, {m.borders[k + 1]}]")
                ct.indices.append(m.coord_index)
                ct.vectors.append(m.displacements[:, k])
            ct._sources.append(("fdm", (m, float(unit[m.fap])), first, len(m.borders) - 1))
        for t in transforms:
            self.face_transforms.setdefault(id(t.transform), []).append((t, float(unit[t.fap])))
        for lst in self.face_transforms.values():
            lst.sort(key=lambda x: (x[0].fap, x[0].high_level_select))

    def _add_body(self, bdp: Node) -> None:
        for t in body_def_tables(bdp, nodes_by_name(self.root)):
            ct = self._coord(t.coordinate)
            rows = [r for r in range(len(t.combinations)) if np.any(t.displacements[r] != 0)]
            first = len(ct.indices)
            for r in rows:
                ct.labels.append(f"{t.label} key {r} {t.combinations[r].tolist()}")
                ct.indices.append(t.vertex_ids)
                ct.vectors.append(t.displacements[r])
            ct._sources.append(("bdt", (t, rows), first, len(rows)))

    # --- evaluation ----------------------------------------------------------------------------
    def evaluate(self, animation: Animation) -> Frames:
        """Deform the model for every frame of ``animation`` (face and/or body track)."""
        face, body = animation.face, animation.body
        tracks = [t for t in (face, body) if t is not None]
        if not tracks:
            raise ModelError("the animation has neither a face nor a body track", node="animation")
        T = max(t.nframes for t in tracks)
        main = max(tracks, key=lambda t: t.nframes)
        rate = float(main.frame_rate) or 25.0
        times = (main.frame_numbers - main.frame_numbers[0]) / rate if T else np.zeros(0)
        fap = np.zeros((T, 69))
        if face is not None and face.nframes:
            fap[:, 1:] = _hold(face.values.astype(np.float64), T)
        bap = np.zeros((T, 297))
        if body is not None and body.nframes:
            bap[:, 1:] = _hold(body.values.astype(np.float64), T)
        face_h = _pad_track(face, T) if face is not None else None

        weights: dict[int, np.ndarray] = {}
        for key, ct in self.coords.items():
            w = np.zeros((T, len(ct.indices)))
            for kind, data, first, n in ct._sources:
                if kind == "fdm":
                    m, unit = data
                    if m.fap >= 3:
                        amp = fap[:, m.fap]
                    elif face_h is None:
                        amp = np.zeros(T)
                    else:
                        amp = high_level_amplitudes(face_h, m.fap, m.high_level_select)
                    w[:, first:first + n] = unit * interval_weights(m.borders, amp)
                else:
                    t, rows = data
                    kw = key_weights(t.combinations, t.n_keys, bap[:, t.bap_ids],
                                     self.body_interpolation)
                    w[:, first:first + n] = kw[:, rows]
            weights[key] = w

        translations, rotations, scales, world = {}, {}, {}, []
        joint_baps = self._joint_baps()
        for gi, g in enumerate(self.graph):
            if not g.is_transform:
                local = None
            else:
                tr = np.broadcast_to(g.translation, (T, 3)).copy()
                rot = np.broadcast_to(_rotation_matrix(g.rotation), (T, 3, 3)).copy()
                sc = np.broadcast_to(g.scale, (T, 3)).copy()
                # BAP joint rotation first (skeleton), Rz * Ry * Rx
                for axis in ROTATION_ORDER:
                    for bap_no, sign in joint_baps.get((id(g.node), axis), ()):
                        rot = rot @ axis_matrix(axis, sign * bap[:, bap_no] * 1e-5)
                if g.node.name == "HumanoidRoot" and self.joints.get("HumanoidRoot") is g.node:
                    for bap_no in (181, 182, 183):
                        tr[:, TRANSLATION_AXES[BAP_JOINTS[bap_no][1]]] += \
                            bap[:, bap_no] * self.translation_unit
                # then the FaceDefTransforms, in increasing FAP number
                for t, unit in self.face_transforms.get(id(g.node), ()):
                    if t.fap >= 3:
                        amp = fap[:, t.fap]
                    elif face_h is None:
                        amp = np.zeros(T)
                    else:
                        amp = high_level_amplitudes(face_h, t.fap, t.high_level_select)
                    a = amp * unit
                    if t.field_id == 1:
                        rot = rot @ axis_angle_matrix(t.rotation[:3], a * t.rotation[3])
                    elif t.field_id == 2:
                        s_new = g.scale + a[:, None] * t.scale
                        with np.errstate(divide="ignore", invalid="ignore"):
                            ratio = np.where(g.scale != 0, s_new / np.where(g.scale != 0,
                                                                             g.scale, 1.0), 1.0)
                        sc = np.where(g.scale != 0, sc * ratio, s_new)
                    else:
                        tr = tr + a[:, None] * t.translation
                translations[gi], rotations[gi], scales[gi] = tr, rot, sc
                local = transform_matrix(tr, rot, sc, g.center,
                                         _rotation_matrix(g.scale_orientation))
            if g.parent < 0:
                w_m = local if local is not None else np.broadcast_to(np.eye(4), (T, 4, 4)).copy()
            else:
                w_m = world[g.parent] if local is None else world[g.parent] @ local
            world.append(w_m)
        return Frames(self, times, rate, weights, translations, rotations, scales, world)

    def _joint_baps(self) -> dict:
        out: dict = {}
        for bap_no, (joint, axis, sign) in self.bap_axes.items():
            node = self.joints.get(joint)
            if node is not None:
                out.setdefault((id(node), axis), []).append((bap_no, sign))
        return out

    def neutral(self) -> Frames:
        """One frame at FAP = 0 / BAP = 0."""
        from ...animation import BapTrack, FapTrack
        return self.evaluate(Animation(face=FapTrack.empty(1), body=BapTrack.empty(1)))


def _hold(values: np.ndarray, T: int) -> np.ndarray:
    """Pad a shorter track to T frames by holding its last frame."""
    if len(values) >= T:
        return values[:T]
    return np.concatenate([values, np.repeat(values[-1:], T - len(values), axis=0)])


def _pad_track(track, T: int):
    if track.nframes == T:
        return track
    from ...animation import FapTrack
    return FapTrack(track.frame_rate, np.arange(T), _hold(track.mask, T), _hold(track.values, T),
                    _hold(track.viseme, T), _hold(track.expression, T), track.name)


def _colour(shape: Node) -> np.ndarray:
    app = shape.fields.get("appearance")
    mat = app.fields.get("material") if app is not None else None
    if mat is None:
        return np.array([0.8, 0.8, 0.8])
    return np.asarray(field_value(mat, "diffuseColor"), dtype=np.float64)
