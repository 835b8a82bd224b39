"""Accessors over a decoded scene: the Face and Body nodes and what a deformer needs of them.

Everything here reads the scene model (:mod:`fbacodec.scene.model`) and returns plain numpy
data, validated against ``deformation.md``: a model that cannot be deformed as that page says
raises :class:`~fbacodec.errors.ModelError` naming the node and the field, before anything is
deformed.

* :func:`scene_root`, :func:`walk`, :func:`find_nodes`: the scene graph;
* :func:`face_nodes` / :func:`body_nodes`: the Face and Body nodes; :func:`feature_points`: the
  FDP's ``featurePointsCoord`` by feature point name (``"2.1"`` ...), in the FDP order of
  ``models.md`` §1 (by group, then by index: 2.1 ... 2.14, 3.1 ... 11.6);
* :func:`nodes_by_name`: DEF'd nodes by name (and by ID); :func:`joints`: the H-Anim joints
  (Transforms DEF'd with an H-Anim joint name, ``deformation.md`` §4);
* :func:`face_def_tables` -> :class:`FaceDefMeshTable` / :class:`FaceDefTransformTable`;
  :func:`body_def_tables` -> :class:`BodyDefTableData`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np

from ..errors import ModelError
from ..scene.model import BifsStream, Node, SceneReplace

__all__ = ["FDP_ORDER", "FDP_GROUP_SIZES", "FaceDefMeshTable", "FaceDefTransformTable",
           "BodyDefTableData", "HANIM_JOINTS", "scene_root", "walk", "find_nodes",
           "face_nodes", "body_nodes", "feature_points", "nodes_by_name", "joints",
           "face_def_tables", "body_def_tables", "node_label", "field_value",
           "shape_coordinate", "polygon_triangles", "corner_colours"]

#: feature points per group (models.md §1), and the FDP order: by group, then by integer index
FDP_GROUP_SIZES = {2: 14, 3: 14, 4: 6, 5: 4, 6: 4, 7: 1, 8: 10, 9: 15, 10: 10, 11: 6}
FDP_ORDER: tuple[str, ...] = tuple(f"{g}.{i}" for g, n in FDP_GROUP_SIZES.items()
                                   for i in range(1, n + 1))

#: H-Anim 1.1 joint names the BAPs drive (models.md §3.1/3.2)
_FINGERS = tuple(f"{f}{i}" for f in ("pinky", "ring", "middle", "index") for i in range(4))
HANIM_JOINTS: tuple[str, ...] = (
    ("HumanoidRoot", "sacroiliac", "skullbase")
    + tuple(f"{s}_{j}" for j in ("hip", "knee", "ankle", "subtalar", "midtarsal", "metatarsal",
                                 "sternoclavicular", "acromioclavicular", "shoulder", "elbow",
                                 "wrist") for s in "lr")
    + tuple(f"vc{i}" for i in range(1, 8)) + tuple(f"vt{i}" for i in range(1, 13))
    + tuple(f"vl{i}" for i in range(1, 6))
    + tuple(f"{s}_{f}" for f in _FINGERS + ("thumb1", "thumb2", "thumb3") for s in "lr"))

# fields through which the scene graph (what is drawn) continues; table references such as
# faceSceneGraphNode are not scene graph
_GRAPH_FIELDS = ("children", "fdp", "bdp", "faceSceneGraph", "bodySceneGraph", "renderedFace",
                 "renderedBody", "choice", "level")


def node_label(node: Node) -> str:
    """``Type DEF-name`` (or ``Type #id``, or ``Type``) for messages."""
    if node.name:
        return f"{node.type} {node.name}"
    if node.node_id is not None:
        return f"{node.type} #{node.node_id}"
    return node.type


def field_value(node: Node, name: str):
    """The value of a field, its node-table default when not set."""
    if name in node.fields:
        return node.fields[name]
    from ..bifs.nodetables import node_def
    return node_def(node.type).field(name).default


def scene_root(stream: BifsStream) -> Node:
    """The root node of the first SceneReplace of ``stream`` (a model is one scene)."""
    for au in stream.access_units:
        for cmd in au.commands:
            if isinstance(cmd, SceneReplace) and cmd.root is not None:
                return cmd.root
    raise ModelError("the scene has no SceneReplace with a root node: nothing to animate",
                     node="scene")


def walk(node: Node | None, *, all_fields: bool = True) -> Iterator[Node]:
    """Every node reachable from ``node`` once (a USE'd node is the same object), depth first.
    With ``all_fields`` False only the scene-graph fields are followed."""
    seen: set[int] = set()
    stack = [node] if node is not None else []
    while stack:
        n = stack.pop()
        if id(n) in seen:
            continue
        seen.add(id(n))
        yield n
        items = n.fields.items() if all_fields else (
            (k, n.fields[k]) for k in _GRAPH_FIELDS if k in n.fields)
        kids = []
        for _, v in items:
            if isinstance(v, Node):
                kids.append(v)
            elif isinstance(v, list):
                kids.extend(x for x in v if isinstance(x, Node))
        stack.extend(reversed(kids))


def find_nodes(root: Node, type_: str) -> list[Node]:
    return [n for n in walk(root) if n.type == type_]


def face_nodes(root: Node) -> list[Node]:
    return find_nodes(root, "Face")


def body_nodes(root: Node) -> list[Node]:
    return find_nodes(root, "Body")


def nodes_by_name(root: Node) -> dict[str, Node]:
    """DEF'd nodes by DEF name; a node DEF'd without a name (a decoded stream coded without
    names) is listed by its ID as ``"#id"``."""
    out: dict[str, Node] = {}
    for n in walk(root):
        if n.name:
            out.setdefault(n.name, n)
        if n.node_id is not None:
            out.setdefault(f"#{n.node_id}", n)
    return out


def joints(root: Node) -> dict[str, Node]:
    """H-Anim joints: Transforms DEF'd with an H-Anim 1.1 joint name (deformation.md §4)."""
    names = set(HANIM_JOINTS)
    out: dict[str, Node] = {}
    for n in walk(root):
        if n.type == "Transform" and n.name in names:
            if n.name in out and out[n.name] is not n:
                raise ModelError(f"two Transforms are DEF'd {n.name!r}", node=node_label(n))
            out[n.name] = n
    return out


def _vec3_array(value, node: Node, field: str) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64).reshape(-1, 3)
    except (TypeError, ValueError):
        raise ModelError("is not a list of 3D vectors", node=node_label(node),
                         field=field) from None
    if not np.isfinite(a).all():
        raise ModelError("holds a non-finite value", node=node_label(node), field=field)
    return a


def _int_array(value, node: Node, field: str) -> np.ndarray:
    try:
        return np.asarray(value, dtype=np.int64).reshape(-1)
    except (TypeError, ValueError, OverflowError):
        raise ModelError("is not a list of integers", node=node_label(node), field=field) from None


def feature_points(fdp: Node) -> dict[str, np.ndarray]:
    """``featurePointsCoord`` of an FDP by feature point name (FDP_ORDER); a list shorter than 84
    leaves the last points out (they are missing, see :func:`fbacodec.models.fapu.fapu`)."""
    coord = fdp.fields.get("featurePointsCoord")
    if coord is None:
        return {}
    pts = _vec3_array(coord.fields.get("point", []), coord, "point")
    if len(pts) > len(FDP_ORDER):
        raise ModelError(f"holds {len(pts)} points, more than the {len(FDP_ORDER)} MPEG-4 "
                         f"feature points", node="FDP.featurePointsCoord " + node_label(coord),
                         field="point")
    return {name: pts[i] for i, name in enumerate(FDP_ORDER[:len(pts)])}


def shape_coordinate(node: Node, owner: str, field: str) -> tuple[Node, Node]:
    """(IndexedFaceSet, its Coordinate) of a Shape (or of the IndexedFaceSet itself)."""
    ifs = node.fields.get("geometry") if node.type == "Shape" else node
    if ifs is None or ifs.type != "IndexedFaceSet":
        what = "a Shape whose geometry is not an IndexedFaceSet" if node.type == "Shape" else \
            f"a {node.type}"
        raise ModelError(f"names {what} ({node_label(node)}); it must name a Shape with an "
                         f"IndexedFaceSet geometry", node=owner, field=field)
    coord = ifs.fields.get("coord")
    if coord is None or coord.type != "Coordinate":
        raise ModelError(f"names {node_label(node)}, whose IndexedFaceSet has no Coordinate",
                         node=owner, field=field)
    return ifs, coord


def polygon_triangles(coord_index, n_points: int, label: str, *, corners: bool = False):
    """Triangles (fan) of an IndexedFaceSet ``coordIndex`` (-1 ends a face).  With ``corners``
    also (positions in ``coordIndex`` of each triangle corner (n, 3), face number (n,))."""
    ci = np.asarray(coord_index, dtype=np.int64).reshape(-1)
    if len(ci) and (ci.max() >= n_points or ci.min() < -1):
        bad = int(ci[(ci >= n_points) | (ci < -1)][0])
        raise ModelError(f"index {bad} out of range for {n_points} points", node=label,
                         field="coordIndex")
    pos, faces = [], []
    ends = np.nonzero(ci == -1)[0].tolist()
    if not ends or ends[-1] != len(ci) - 1:
        ends.append(len(ci))
    start = 0
    for fno, e in enumerate(ends):
        n = e - start
        for k in range(1, n - 1):
            pos.append((start, start + k, start + k + 1))
            faces.append(fno)
        start = e + 1
    pos = np.array(pos, dtype=np.int64).reshape(-1, 3)
    tris = ci[pos] if len(pos) else np.zeros((0, 3), np.int64)
    if corners:
        return tris, pos, np.array(faces, dtype=np.int64)
    return tris


def corner_colours(ifs: Node, corner_pos: np.ndarray, face_of: np.ndarray, label: str):
    """(n, 3, 3) colours of the triangle corners from the IndexedFaceSet's ``color`` (VRML rules:
    colorPerVertex with/without colorIndex, per face with/without colorIndex), or None when it
    has no Color node."""
    color = ifs.fields.get("color")
    if color is None or color.type != "Color":
        return None
    pal = np.asarray(color.fields.get("color", []), dtype=np.float64).reshape(-1, 3)
    per_vertex = field_value(ifs, "colorPerVertex")
    cidx = np.asarray(ifs.fields.get("colorIndex", []), dtype=np.int64).reshape(-1)
    ci = np.asarray(ifs.fields.get("coordIndex", []), dtype=np.int64).reshape(-1)
    if per_vertex:
        src = cidx if len(cidx) else ci
        if len(src) < (corner_pos.max() + 1 if len(corner_pos) else 0):
            raise ModelError("is shorter than coordIndex", node=label, field="colorIndex")
        ix = src[corner_pos]
    else:
        ix = cidx[face_of] if len(cidx) else face_of
        if len(cidx) and len(cidx) <= (face_of.max() if len(face_of) else -1):
            raise ModelError("has fewer entries than faces", node=label, field="colorIndex")
        ix = np.repeat(ix[:, None], 3, axis=1)
    if len(ix) and (ix.min() < 0 or ix.max() >= len(pal)):
        raise ModelError(f"colour index {int(ix.max())} out of range for {len(pal)} colours",
                         node=label, field="colorIndex" if len(cidx) else "color")
    return pal[ix]


@dataclass
class FaceDefMeshTable:
    """One FaceDefMesh of a FaceDefTables (deformation.md §2), validated.

    ``displacements[m, k]`` = D[m][k+1] of the page (vertex-major layout), shape (M, K-1, 3)."""
    fap: int
    high_level_select: int
    shape: Node
    coordinate: Node
    coord_index: np.ndarray           # (M,)
    borders: np.ndarray               # (K,) int, strictly increasing
    displacements: np.ndarray         # (M, K-1, 3)
    label: str


@dataclass
class FaceDefTransformTable:
    """One FaceDefTransform (deformation.md §3): ``field_id`` 1 rotation, 2 scale, 3 translation."""
    fap: int
    high_level_select: int
    transform: Node
    field_id: int
    rotation: np.ndarray              # (4,) axis x y z, angle (rotationDef)
    scale: np.ndarray                 # (3,) scaleDef
    translation: np.ndarray           # (3,) translationDef
    label: str


@dataclass
class BodyDefTableData:
    """One BodyDefTable (deformation.md §4), validated."""
    coordinate: Node
    bap_ids: np.ndarray               # (k,) 1..296
    vertex_ids: np.ndarray            # (N,)
    combinations: np.ndarray          # (R, k)
    displacements: np.ndarray         # (R, N, 3)
    n_keys: int
    label: str


def _mesh_table(tables: Node, fap: int, sel: int, mesh: Node, index: int) -> FaceDefMeshTable:
    label = f"FaceDefTables(fapID {fap}).faceDefMesh[{index}]"
    target = mesh.fields.get("faceSceneGraphNode")
    if target is None:
        raise ModelError("is NULL; it must USE a DEF'd Shape of faceSceneGraph", node=label,
                         field="faceSceneGraphNode")
    if target.type != "Shape":
        raise ModelError(f"is a {target.type} ({node_label(target)}); deformation.md §2 "
                         f"wants a Shape whose geometry is an IndexedFaceSet", node=label,
                         field="faceSceneGraphNode")
    _, coord = shape_coordinate(target, label, "faceSceneGraphNode")
    n_points = len(coord.fields.get("point", []))
    borders = _int_array(mesh.fields.get("intervalBorders", []), mesh, "intervalBorders")
    K = len(borders)
    if K < 2:
        raise ModelError(f"has {K} border(s); at least 2 are needed (one interval)", node=label,
                         field="intervalBorders")
    if np.any(np.diff(borders) <= 0):
        raise ModelError(f"{borders.tolist()} is not strictly increasing", node=label,
                         field="intervalBorders")
    if K > 2 and 0 not in borders:
        raise ModelError(f"{borders.tolist()} has {K - 1} intervals but no border 0 "
                         f"(deformation.md §2)", node=label, field="intervalBorders")
    ci = _int_array(mesh.fields.get("coordIndex", []), mesh, "coordIndex")
    if len(ci) and (ci.min() < 0 or ci.max() >= n_points):
        bad = int(ci[(ci < 0) | (ci >= n_points)][0])
        raise ModelError(f"vertex index {bad} is out of range: {node_label(target)} has "
                         f"{n_points} points", node=label, field="coordIndex")
    disp = _vec3_array(mesh.fields.get("displacements", []), mesh, "displacements")
    if len(disp) != len(ci) * (K - 1):
        raise ModelError(f"holds {len(disp)} vectors; {len(ci)} coordIndex entries x {K - 1} "
                         f"interval(s) = {len(ci) * (K - 1)} are needed (vertex-major, "
                         f"deformation.md §2)", node=label, field="displacements")
    return FaceDefMeshTable(fap, sel, target, coord, ci, borders,
                            disp.reshape(len(ci), K - 1, 3), label)


def _transform_table(fap: int, sel: int, t: Node, index: int) -> FaceDefTransformTable:
    label = f"FaceDefTables(fapID {fap}).faceDefTransform[{index}]"
    target = t.fields.get("faceSceneGraphNode")
    if target is None or target.type != "Transform":
        what = "NULL" if target is None else f"a {target.type} ({node_label(target)})"
        raise ModelError(f"is {what}; it must USE a DEF'd Transform", node=label,
                         field="faceSceneGraphNode")
    fid = field_value(t, "fieldId")
    if fid not in (1, 2, 3):
        raise ModelError(f"{fid} is not a known code (1 rotation, 2 scale, 3 translation; "
                         f"deformation.md §3)", node=label, field="fieldId")
    rot = np.asarray(field_value(t, "rotationDef"), dtype=np.float64).reshape(4)
    if fid == 1 and not np.linalg.norm(rot[:3]) > 0:
        raise ModelError("has a zero axis", node=label, field="rotationDef")
    return FaceDefTransformTable(fap, sel, target, int(fid), rot,
                                 np.asarray(field_value(t, "scaleDef"), dtype=np.float64),
                                 np.asarray(field_value(t, "translationDef"), dtype=np.float64),
                                 label)


def face_def_tables(fdp: Node) -> tuple[list[FaceDefMeshTable], list[FaceDefTransformTable]]:
    """Every FaceDefMesh and FaceDefTransform of an FDP's faceDefTables, validated."""
    meshes, transforms = [], []
    for ti, tables in enumerate(fdp.fields.get("faceDefTables", [])):
        fap = field_value(tables, "fapID")
        sel = field_value(tables, "highLevelSelect")
        if not 1 <= fap <= 68:
            raise ModelError(f"{fap} is not a FAP number 1..68", node=f"faceDefTables[{ti}]",
                             field="fapID")
        for i, m in enumerate(tables.fields.get("faceDefMesh", [])):
            meshes.append(_mesh_table(tables, fap, sel, m, i))
        for i, t in enumerate(tables.fields.get("faceDefTransform", [])):
            transforms.append(_transform_table(fap, sel, t, i))
    return meshes, transforms


def body_def_tables(bdp: Node, names: dict[str, Node]) -> list[BodyDefTableData]:
    """Every BodyDefTable of a BDP, validated; ``names``: the scene's DEF names
    (:func:`nodes_by_name`), which ``bodySceneGraphNodeName`` refers to."""
    out = []
    for ti, t in enumerate(bdp.fields.get("bodyDefTables", [])):
        label = f"BodyDefTable[{ti}]"
        name = t.fields.get("bodySceneGraphNodeName", "")
        target = names.get(name) if name else None
        if target is None:
            raise ModelError(f"{name!r} names no DEF'd node of the scene (a body scene must be "
                             f"coded with DEF names, deformation.md §4)", node=label,
                             field="bodySceneGraphNodeName")
        label = f"BodyDefTable[{ti}] ({name})"
        _, coord = shape_coordinate(target, label, "bodySceneGraphNodeName")
        n_points = len(coord.fields.get("point", []))
        bap_ids = _int_array(t.fields.get("bapIDs", []), t, "bapIDs")
        k = len(bap_ids)
        if k == 0:
            raise ModelError("is empty", node=label, field="bapIDs")
        if bap_ids.min() < 1 or bap_ids.max() > 296:
            raise ModelError(f"{int(bap_ids[(bap_ids < 1) | (bap_ids > 296)][0])} is not a BAP "
                             f"number 1..296", node=label, field="bapIDs")
        vids = _int_array(t.fields.get("vertexIds", []), t, "vertexIds")
        if len(vids) and (vids.min() < 0 or vids.max() >= n_points):
            bad = int(vids[(vids < 0) | (vids >= n_points)][0])
            raise ModelError(f"vertex index {bad} is out of range: {name} has {n_points} points",
                             node=label, field="vertexIds")
        combos = _int_array(t.fields.get("bapCombinations", []), t, "bapCombinations")
        if len(combos) % k:
            raise ModelError(f"holds {len(combos)} values, not a whole number of rows of {k} "
                             f"BAPs", node=label, field="bapCombinations")
        R = len(combos) // k
        disp = _vec3_array(t.fields.get("displacements", []), t, "displacements")
        if len(disp) != R * len(vids):
            raise ModelError(f"holds {len(disp)} vectors; {R} key rows x {len(vids)} vertices "
                             f"= {R * len(vids)} are needed", node=label, field="displacements")
        n = field_value(t, "numInterpolateKeys")
        if not 2 <= n <= R:
            raise ModelError(f"{n} must lie in 2 .. the number of key rows ({R})", node=label,
                             field="numInterpolateKeys")
        out.append(BodyDefTableData(coord, bap_ids, vids, combos.reshape(R, k),
                                    disp.reshape(R, len(vids), 3), int(n), label))
    return out
