"""Hand-built tiny models for the deformation tests (imported by the test_deform* files).

The face's feature points are chosen so that every FAPU is a round number:
MNS = 1, ES = 1, ENS = 1, IRISD = 1, MW = 2 (model units per FAPU).
"""

from __future__ import annotations

import numpy as np

from fbacodec.models.fdp import FDP_ORDER, HANIM_JOINTS
from fbacodec.scene.model import AccessUnit, BifsConfig, BifsStream, Node, SceneReplace

FAPU = {"MNS": 1.0, "ES": 1.0, "ENS": 1.0, "IRISD": 1.0, "MW": 2.0}


def feature_point_list(drop: tuple[str, ...] = ()) -> list[tuple[float, float, float]]:
    pts = {name: (0.0, 0.0, 0.0) for name in FDP_ORDER}
    pts.update({"2.2": (0.0, 0.0, 0.0), "9.15": (0.0, 1024.0, 0.0),
                "3.5": (512.0, 2048.0, 0.0), "3.6": (-512.0, 2048.0, 0.0),
                "3.1": (512.0, 2560.0, 0.0), "3.3": (512.0, 1536.0, 0.0),
                "8.3": (1024.0, 0.0, 0.0), "8.4": (-1024.0, 0.0, 0.0)})
    out = [pts[n] for n in FDP_ORDER]
    if drop:
        # a short list: everything from the first dropped point on is missing
        cut = min(FDP_ORDER.index(d) for d in drop)
        out = out[:cut]
    return out


def stream(root: Node) -> BifsStream:
    return BifsStream(BifsConfig(node_id_bits=10), [AccessUnit(0, [SceneReplace(root)])])


class Ids:
    def __init__(self):
        self.n = 0

    def __call__(self, node: Node, name: str) -> Node:
        self.n += 1
        node.node_id, node.name = self.n, name
        return node


def face_scene(points, tables_spec, *, transform_fields=None, fp=None):
    """Face with one Transform ``T`` holding one Shape ``S`` (points ``points``, one triangle
    per 3 points) and FaceDefTables built by ``tables_spec(shape, transform) -> [FaceDefTables]``.
    """
    ids = Ids()
    pts = [tuple(map(float, p)) for p in points]
    ci = []
    for i in range(0, len(pts) - 2, 3):
        ci += [i, i + 1, i + 2, -1]
    shape = ids(Node("Shape", {"geometry": Node("IndexedFaceSet", {
        "coord": Node("Coordinate", {"point": pts}), "coordIndex": ci})}), "S")
    t = ids(Node("Transform", dict(transform_fields or {}, children=[shape])), "T")
    fdp = Node("FDP", {"featurePointsCoord": Node("Coordinate", {
        "point": fp if fp is not None else feature_point_list()}),
        "faceSceneGraph": [t], "faceDefTables": tables_spec(shape, t)})
    return stream(Node("Group", {"children": [Node("Face", {"fdp": fdp})]})), shape, t


def fdm(shape, borders, coord_index, displacements):
    return Node("FaceDefMesh", {"faceSceneGraphNode": shape, "intervalBorders": list(borders),
                                "coordIndex": list(coord_index),
                                "displacements": [tuple(map(float, d)) for d in displacements]})


def fdt(transform, field_id=1, rotation=None, scale=None, translation=None):
    f = {"faceSceneGraphNode": transform, "fieldId": field_id}
    if rotation is not None:
        f["rotationDef"] = tuple(map(float, rotation))
    if scale is not None:
        f["scaleDef"] = tuple(map(float, scale))
    if translation is not None:
        f["translationDef"] = tuple(map(float, translation))
    return Node("FaceDefTransform", f)


def tables(fap, meshes=(), transforms=(), select=None):
    f = {"fapID": fap, "faceDefMesh": list(meshes), "faceDefTransform": list(transforms)}
    if select is not None:
        f["highLevelSelect"] = select
    return Node("FaceDefTables", f)


# --- body ------------------------------------------------------------------------------------

# nominal joint centres for the probe skeleton (models.md §3.1, metres; the rest are invented
# but lie on the right side and below their parents)
CENTRES = {"HumanoidRoot": (0, 0.824, 0.0277), "sacroiliac": (0, 0.9149, 0.0016),
           "l_hip": (0.0961, 0.9124, 0), "r_hip": (-0.095, 0.9171, 0.0029),
           "l_knee": (0.104, 0.4867, 0.0308), "r_knee": (-0.0867, 0.4913, 0.0318),
           "l_ankle": (0.1101, 0.0656, -0.0736), "r_ankle": (-0.0801, 0.0712, -0.0766),
           "vl5": (0.0028, 1.0568, -0.0776), "skullbase": (0.0044, 1.6209, 0.0236),
           "l_shoulder": (0.2029, 1.4376, -0.0387), "r_shoulder": (-0.1907, 1.4407, -0.0325),
           "l_elbow": (0.2014, 1.1357, -0.0682), "r_elbow": (-0.1949, 1.1388, -0.062),
           "l_wrist": (0.1984, 0.8663, -0.0583), "r_wrist": (-0.1959, 0.8694, -0.0521)}

_CHAIN = {"HumanoidRoot": None, "sacroiliac": "HumanoidRoot", "vl5": "HumanoidRoot",
          "skullbase": "vl5", "l_hip": "sacroiliac", "r_hip": "sacroiliac",
          "l_knee": "l_hip", "r_knee": "r_hip", "l_ankle": "l_knee", "r_ankle": "r_knee",
          "l_shoulder": "vl5", "r_shoulder": "vl5", "l_elbow": "l_shoulder",
          "r_elbow": "r_shoulder", "l_wrist": "l_elbow", "r_wrist": "r_elbow"}


def probe_body(joint_names=None, *, probe=(0.0, -0.1, 0.0), tables_spec=None):
    """A body whose joints are Transforms DEF'd with H-Anim names, each holding a one-triangle
    probe Shape ``P_<joint>`` whose first point is at ``centre + probe`` (below the joint: a
    hanging segment).  The main chain nests as H-Anim; other joints hang flat under the root."""
    ids = Ids()
    names = list(joint_names or HANIM_JOINTS)
    nodes = {}
    for j in names:
        c = np.array(CENTRES.get(j, (0.0, 1.0, 0.0)), dtype=np.float64)
        p0 = c + np.array(probe)
        tri = [tuple(p0), tuple(p0 + (0.01, 0, 0)), tuple(p0 + (0, 0, 0.01))]
        shape = ids(Node("Shape", {"geometry": ids(Node("IndexedFaceSet", {
            "coord": Node("Coordinate", {"point": [tuple(map(float, p)) for p in tri]}),
            "coordIndex": [0, 1, 2, -1]}), f"P_{j}_SKIN")}), f"P_{j}")
        nodes[j] = ids(Node("Transform", {"center": tuple(map(float, c)), "children": [shape]}), j)
    roots = []
    for j in names:
        parent = _CHAIN.get(j, "HumanoidRoot" if j != "HumanoidRoot" else None)
        if parent is None or parent not in nodes:
            roots.append(nodes[j])
        else:
            nodes[parent].fields["children"].append(nodes[j])
    bdp = Node("BDP", {"bodySceneGraph": roots})
    if tables_spec is not None:
        bdp.fields["bodyDefTables"] = tables_spec(nodes)
    root = Node("Group", {"children": [Node("Body", {"bdp": bdp})]})
    return stream(root), nodes
