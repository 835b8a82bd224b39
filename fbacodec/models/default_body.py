"""The default body (``default-body``) and the default model (``default``: the body with the
default face on its skullbase joint): an H-Anim joint hierarchy of DEF'd Transforms, skin
segments, and BodyDefTables that smooth the seams (models.md §3, deformation.md §4).  The face
and the shared helpers are in :mod:`fbacodec.models.defaults`, which loads and ships all three.
"""

from __future__ import annotations

import math

import numpy as np

from ..scene.model import BifsStream, Node
from ..tables import bap_by_name
from .exchange.qp import choose_bits, qp_node, snap
from .synthetic import FEATURE_POINTS


from .defaults import (_SKIN, _colour, _face_index, _face_node, _Ids, _raised_cosine, _stream, _t3,
                       _vec_list)

# ============================================================================================
# the body

# (joint, parent, centre): H-Anim 1.1 joint centres of models.md §3.1, made left/right symmetric
DEFAULT_JOINTS: tuple = (
    ("HumanoidRoot", None, (0.0, 0.824, 0.0277)),
    ("sacroiliac", "HumanoidRoot", (0.0, 0.9149, 0.0016)),
    ("l_hip", "sacroiliac", (0.0955, 0.9147, 0.0014)),
    ("l_knee", "l_hip", (0.0953, 0.4890, 0.0313)),
    ("l_ankle", "l_knee", (0.0951, 0.0684, -0.0751)),
    ("r_hip", "sacroiliac", (-0.0955, 0.9147, 0.0014)),
    ("r_knee", "r_hip", (-0.0953, 0.4890, 0.0313)),
    ("r_ankle", "r_knee", (-0.0951, 0.0684, -0.0751)),
    ("vl5", "HumanoidRoot", (0.0, 1.0568, -0.0776)),
    ("vl1", "vl5", (0.0, 1.1600, -0.0700)),
    ("vt6", "vl1", (0.0, 1.2900, -0.0600)),
    ("vt1", "vt6", (0.0, 1.3900, -0.0500)),
    ("vc4", "vt1", (0.0, 1.4300, -0.0458)),
    ("skullbase", "vc4", (0.0, 1.6209, 0.0236)),
    ("l_sternoclavicular", "vt1", (0.082, 1.4488, -0.0353)),
    ("l_acromioclavicular", "l_sternoclavicular", (0.0962, 1.4269, -0.0424)),
    ("l_shoulder", "l_acromioclavicular", (0.1968, 1.4392, -0.0356)),
    ("l_elbow", "l_shoulder", (0.1982, 1.1373, -0.0651)),
    ("l_wrist", "l_elbow", (0.1972, 0.8679, -0.0552)),
    ("l_thumb1", "l_wrist", (0.2000, 0.8450, -0.0300)),
    ("l_index1", "l_wrist", (0.1990, 0.8000, -0.0380)),
    ("l_middle1", "l_wrist", (0.1990, 0.7980, -0.0530)),
    ("l_ring1", "l_wrist", (0.1990, 0.8000, -0.0680)),
    ("l_pinky1", "l_wrist", (0.1985, 0.8050, -0.0810)),
    ("r_sternoclavicular", "vt1", (-0.082, 1.4488, -0.0353)),
    ("r_acromioclavicular", "r_sternoclavicular", (-0.0962, 1.4269, -0.0424)),
    ("r_shoulder", "r_acromioclavicular", (-0.1968, 1.4392, -0.0356)),
    ("r_elbow", "r_shoulder", (-0.1982, 1.1373, -0.0651)),
    ("r_wrist", "r_elbow", (-0.1972, 0.8679, -0.0552)),
    ("r_thumb1", "r_wrist", (-0.2000, 0.8450, -0.0300)),
    ("r_index1", "r_wrist", (-0.1990, 0.8000, -0.0380)),
    ("r_middle1", "r_wrist", (-0.1990, 0.7980, -0.0530)),
    ("r_ring1", "r_wrist", (-0.1990, 0.8000, -0.0680)),
    ("r_pinky1", "r_wrist", (-0.1985, 0.8050, -0.0810)),
)

_SHIRT = (0.263, 0.435, 0.608)
_TROUSERS = (0.216, 0.235, 0.294)
_SHOES = (0.149, 0.110, 0.086)

# (joint, segment name, a, b, radius at a, at b, cross-section scale (x, z), colour)
_SEGMENTS: tuple = (
    ("sacroiliac", "pelvis", (0, 0.85, 0.0), (0, 1.03, -0.01), 0.150, 0.140, (1.0, 0.72),
     _TROUSERS),
    ("vl5", "l5", (0, 1.00, -0.005), (0, 1.17, -0.010), 0.138, 0.140, (1.0, 0.70), _SHIRT),
    ("vl1", "l1", (0, 1.12, -0.010), (0, 1.28, -0.005), 0.140, 0.150, (1.0, 0.72), _SHIRT),
    ("vt6", "t6", (0, 1.24, -0.005), (0, 1.38, -0.010), 0.152, 0.165, (1.0, 0.72), _SHIRT),
    ("vt1", "t1", (0, 1.33, -0.010), (0, 1.47, -0.025), 0.168, 0.150, (1.15, 0.62), _SHIRT),
    ("vc4", "c4", (0, 1.42, -0.030), (0, 1.64, -0.005), 0.056, 0.052, (1.0, 1.0), _SKIN),
    ("skullbase", "skull", (0, 1.62, 0.0), (0, 1.82, 0.0), 0.085, 0.080, (0.95, 1.1), _SKIN),
)
_LIMBS: tuple = (
    ("shoulder", "upperarm", "elbow", 0.050, 0.040, (1.0, 1.0), _SHIRT),
    ("elbow", "forearm", "wrist", 0.038, 0.028, (1.0, 1.0), _SKIN),
    ("hip", "thigh", "knee", 0.078, 0.056, (1.0, 1.0), _TROUSERS),
    ("knee", "calf", "ankle", 0.052, 0.036, (1.0, 1.0), _TROUSERS),
)


def _capsule(a, b, ra, rb, scale=(1.0, 1.0), n_around=16, n_rings=12, rounding=0.35):
    """A closed capsule-like mesh from ``a`` to ``b`` (radius ra -> rb, rounded ends); the
    cross-section is scaled by ``scale`` along the world x / z directions (projected)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    axis = b - a
    length = float(np.linalg.norm(axis))
    w = axis / length
    ref = np.array([1.0, 0.0, 0.0]) if abs(w[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    u = ref - w * (ref @ w)
    u /= np.linalg.norm(u)
    v = np.cross(w, u)
    su, sv = (scale[0], scale[1]) if abs(w[0]) < 0.9 else (scale[1], scale[0])
    t = (1.0 - np.cos(np.linspace(0.0, math.pi, n_rings + 2)[1:-1])) / 2.0   # denser at the ends
    cap = np.sin(math.pi * t) ** rounding                                     # rounded ends
    phi = 2 * math.pi * np.arange(n_around) / n_around
    pts = [a - w * 0.25 * ra]
    for ti, ci in zip(t, cap):
        r = (ra + (rb - ra) * ti) * ci
        centre = a + axis * ti + w * (0.25 * (ti * rb - (1 - ti) * ra)) * (1 - ci)
        for p in phi:
            pts.append(centre + r * (su * math.cos(p) * u + sv * math.sin(p) * v))
    pts.append(b + w * 0.25 * rb)
    pts = np.array(pts)
    tris = []
    last = 1 + (n_rings - 1) * n_around
    for j in range(n_around):
        j1 = (j + 1) % n_around
        tris.append((0, 1 + j1, 1 + j))
        tris.append((len(pts) - 1, last + j, last + j1))
    for i in range(n_rings - 1):
        for j in range(n_around):
            j1 = (j + 1) % n_around
            p0, p1 = 1 + i * n_around, 1 + (i + 1) * n_around
            tris += [(p0 + j, p0 + j1, p1 + j1), (p0 + j, p1 + j1, p1 + j)]
    tris = np.array(tris, dtype=np.int64)
    mid = (a + b) / 2
    nrm = np.cross(pts[tris[:, 1]] - pts[tris[:, 0]], pts[tris[:, 2]] - pts[tris[:, 0]])
    off = pts[tris].mean(axis=1) - mid
    off -= np.outer(off @ w, w) * 0.999          # radial direction (the ends: along the axis)
    flip = (nrm * (off + (pts[tris].mean(axis=1) - mid) * 1e-3)).sum(axis=1) < 0
    tris[flip] = tris[flip][:, [0, 2, 1]]
    return pts, tris


def _rot(axis, angle) -> np.ndarray:
    x, y, z = axis
    c, s, t = math.cos(angle), math.sin(angle), 1 - math.cos(angle)
    return np.array([[t * x * x + c, t * x * y - s * z, t * x * z + s * y],
                     [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
                     [t * x * z - s * y, t * y * z + s * x, t * z * z + c]])


def _segments() -> list:
    """(joint, segment name, points, triangles, colour) of every skin segment."""
    centres = {j: np.array(c) for j, _, c in DEFAULT_JOINTS}
    out = []
    for joint, name, a, b, ra, rb, sc, col in _SEGMENTS:
        p, t = _capsule(a, b, ra, rb, sc, rounding=0.35 if name in ("skull", "pelvis") else 0.12)
        out.append((joint, name, p, t, col))
    for side in ("l", "r"):
        for j0, seg, j1, ra, rb, sc, col in _LIMBS:
            a, b = centres[f"{side}_{j0}"], centres[f"{side}_{j1}"]
            p, t = _capsule(a, b, ra, rb, sc)
            out.append((f"{side}_{j0}", f"{side}_{seg}", p, t, col))
        sx = 1.0 if side == "l" else -1.0
        w = centres[f"{side}_wrist"]
        p, t = _capsule(w + (0, -0.005, 0), (w[0], 0.80, w[2] - 0.005), 0.030, 0.034, (0.42, 1.35))
        out.append((f"{side}_wrist", f"{side}_hand", p, t, _SKIN))
        for finger in ("index", "middle", "ring", "pinky"):
            c = centres[f"{side}_{finger}1"]
            length = {"index": 0.075, "middle": 0.082, "ring": 0.076, "pinky": 0.062}[finger]
            p, t = _capsule(c, c + (0.0, -length, 0.004), 0.0085, 0.0075, n_around=8, n_rings=6)
            out.append((f"{side}_{finger}1", f"{side}_{finger}_proximal", p, t, _SKIN))
        c = centres[f"{side}_thumb1"]
        p, t = _capsule(c, c + (sx * 0.012, -0.050, 0.028), 0.010, 0.008, n_around=8, n_rings=6)
        out.append((f"{side}_thumb1", f"{side}_thumb_metacarpal", p, t, _SKIN))
        an = centres[f"{side}_ankle"]
        p, t = _capsule((an[0], 0.045, -0.10), (an[0] + sx * 0.01, 0.035, 0.135), 0.045, 0.040,
                        (0.85, 1.0))
        out.append((f"{side}_ankle", f"{side}_hindfoot", p, t, _SHOES))
    return out


# seams smoothed by BodyDefTables: (segment, joint, BAP names in increasing number, key values)
def _seams():
    out = []
    for side in ("l", "r"):
        s = 1 if side == "l" else -1
        out.append((f"{side}_upperarm", f"{side}_elbow", [f"{side}_elbow_flexion"],
                    [(0,), (-40000,), (-80000,), (-120000,), (-160000,), (30000,)]))
        out.append((f"{side}_thigh", f"{side}_knee", [f"{side}_knee_flexion"],
                    [(0,), (40000,), (80000,), (120000,), (160000,), (-20000,)]))
        out.append(("t1", f"{side}_shoulder",
                    [f"{side}_shoulder_flexion", f"{side}_shoulder_abduct"],
                    [(f, s * a) for f in (0, -80000, -160000) for a in (0, 80000, 160000)]))
    return out


_BAP_AXIS = {"flexion": (1.0, 0.0, 0.0), "abduct": (0.0, 0.0, 1.0), "twisting": (0.0, 1.0, 0.0)}


def _seam_table(seg_name, pts, joint_centre, bap_names, keys, reach) -> Node:
    """A BodyDefTable: vertices of ``seg_name`` within ``reach`` of the joint follow the child's
    rotation partly (weight 0.5 at the joint centre, 0 at ``reach``)."""
    d = np.linalg.norm(pts - joint_centre, axis=1)
    idx = np.nonzero(d < reach)[0]
    w = 0.5 * _raised_cosine(d[idx], reach)
    rel = pts[idx] - joint_centre
    disp = []
    for key in keys:
        moved = rel.copy()
        # the joint's BAP rotations, lowest BAP number first acting last (R = R_a R_b ...)
        for name, value in reversed(list(zip(bap_names, key))):
            axis = _BAP_AXIS[name.rsplit("_", 1)[1]]
            moved = np.stack([_rot(axis, wi * value * 1e-5) @ r for wi, r in zip(w, moved)])
        disp.append(moved - rel)
    bap = bap_by_name()
    return Node("BodyDefTable", {
        "bodySceneGraphNodeName": seg_name, "bapIDs": [bap[n].bap for n in bap_names],
        "vertexIds": idx.tolist(), "bapCombinations": [int(v) for k in keys for v in k],
        "displacements": _vec_list(np.concatenate(disp)),
        **({} if len(bap_names) == 1 else {"numInterpolateKeys": 3})})   # 2 is the default


def _body_node(ids: _Ids, face: Node | None, *, max_error: float | None = None) -> Node:
    segs = _segments()
    if face is not None:
        segs = [s for s in segs if s[1] != "skull"]
    allp = np.concatenate([s[2] for s in segs])
    if max_error is None:
        max_error = float(np.linalg.norm(allp.max(0) - allp.min(0))) / 5000.0
    body = ids.node("Body", "BODY")
    joints: dict[str, Node] = {}
    children: dict[str, list] = {}
    for name, parent, centre in DEFAULT_JOINTS:
        joints[name] = ids.node("Transform", name, center=_t3(centre))
        children[name] = []
        if parent is not None:
            children[parent].append(joints[name])
    if face is not None:
        # the face's top of the spine (7.1) sits on the skullbase joint centre
        fp71 = np.array(face.fields["fdp"].fields["featurePointsCoord"].fields["point"][
            FEATURE_POINTS.index("7.1")])
        offset = np.array(dict((j, c) for j, _, c in DEFAULT_JOINTS)["skullbase"]) - fp71
        children["skullbase"].append(Node("Transform", {"translation": _t3(offset),
                                                        "children": [face]}))
    skin: dict[str, np.ndarray] = {}
    for joint, name, pts, tris, col in segs:
        choice = choose_bits(pts, max_error, what=name)
        pts = snap(pts, choice.lo, choice.hi, choice.bits).astype(np.float64)
        skin[name] = pts
        shape = ids.node("Shape", name)
        shape.fields["appearance"] = Node("Appearance", {"material": Node("Material", {
            "diffuseColor": _colour(col)})})
        shape.fields["geometry"] = Node("IndexedFaceSet", {
            "coord": Node("Coordinate", {"point": _vec_list(pts)}),
            "coordIndex": _face_index(tris), "creaseAngle": 1.0})
        # the QP just before the skin, last in the joint's children: it covers only this Shape
        children[joint] += [qp_node(choice, colour=True), shape]
    for name, node in joints.items():
        if children[name]:
            node.fields["children"] = children[name]
    centres = {j: np.array(c) for j, _, c in DEFAULT_JOINTS}
    tables = [_seam_table(seg, skin[seg], centres[joint], baps, keys,
                          0.11 if "shoulder" in joint else 0.07)
              for seg, joint, baps, keys in _seams()]
    bap = ids.node("BAP", "BAP")
    body.fields["bdp"] = Node("BDP", {"bodySceneGraph": [joints["HumanoidRoot"]],
                                      "bodyDefTables": tables})
    body.fields["bap"] = bap
    return body


def build_default_body(*, max_error: float | None = None) -> BifsStream:
    """The default body (H-Anim joints, skin segments, seam BodyDefTables), no face."""
    ids = _Ids()
    body = _body_node(ids, None, max_error=max_error)
    return _stream(Node("Group", {"children": [body]}), ids)


def build_default(*, max_error: float | None = None) -> BifsStream:
    """The default body with the default face on its skullbase joint."""
    ids = _Ids()
    face = _face_node(ids)
    body = _body_node(ids, face, max_error=max_error)
    return _stream(Node("Group", {"children": [body]}), ids)


