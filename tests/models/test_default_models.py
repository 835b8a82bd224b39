"""The default face and body (fbacodec.models.defaults): shipped data, round trips, structure,
feature points and the deformation tables they carry (deformation.md, models.md)."""

from __future__ import annotations


import numpy as np
import pytest

from fbacodec.models import MODEL_NAMES, default_model
from fbacodec.models.defaults import (DEFAULT_JOINTS, EXPRESSIONS, FAP_DIRECTION,
                                      FAP_FEATURE_POINT, VISEMES, UnknownModelError,
                                      _shipped, build_model, model_bytes)
from fbacodec.models.synthetic import FEATURE_POINTS
from fbacodec.scene.compare import diff
from fbacodec.scene.model import Node
from fbacodec.tables import bap_by_name, faps


@pytest.fixture(scope="module")
def built():
    return {n: build_model(n) for n in MODEL_NAMES}


def _root(stream) -> Node:
    return stream.access_units[0].commands[0].root


def _walk(node, seen=None):
    seen = set() if seen is None else seen
    if not isinstance(node, Node) or id(node) in seen:
        return
    seen.add(id(node))
    yield node
    for v in node.fields.values():
        for x in (v if isinstance(v, list) else [v]):
            yield from _walk(x, seen)


def _face(stream) -> Node:
    return next(n for n in _walk(_root(stream)) if n.type == "Face")


def _points(node: Node) -> np.ndarray:
    return np.array(node.fields["geometry"].fields["coord"].fields["point"], dtype=np.float64)


def _fapu(fp):
    return {"IRISD": (fp["3.1"][1] - fp["3.3"][1]) / 1024,
            "ES": (fp["3.5"][0] - fp["3.6"][0]) / 1024,
            "ENS": (fp["3.5"][1] - fp["9.15"][1]) / 1024,
            "MNS": (fp["9.15"][1] - fp["2.2"][1]) / 1024,
            "MW": (fp["8.3"][0] - fp["8.4"][0]) / 1024, "AU": 1e-5}


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_shipped_file_is_what_the_script_builds_and_decodes_back(built, name):
    data = model_bytes(built[name])
    assert data == _shipped(name), "run scripts/make_default_models.py"
    stream, cfg = default_model(name)
    assert diff(built[name], stream) is None          # encode -> decode: the same scene, exactly
    assert stream.access_units[0].commands[0].use_names is True


def test_unknown_model_name():
    with pytest.raises(UnknownModelError, match="default-face"):
        default_model("default-head")


def test_face_mesh_is_closed_and_a_few_thousand_vertices(built):
    import trimesh
    face = _face(built["default-face"])
    shapes = {n.name: n for n in _walk(face) if n.type == "Shape" and n.name}
    assert {"FACE", "UPPER_TEETH", "LOWER_TEETH", "TONGUE", "LEYEBALL", "REYEBALL"} <= set(shapes)
    pts = _points(shapes["FACE"])
    tris = np.array(shapes["FACE"].fields["geometry"].fields["coordIndex"]).reshape(-1, 4)
    assert (tris[:, 3] == -1).all()
    assert 3000 <= len(pts) <= 8000
    m = trimesh.Trimesh(pts, tris[:, :3], process=False)
    assert not m.is_watertight                       # the mouth slit: lips are separate
    m.merge_vertices()                               # ... but they touch: geometrically closed
    assert m.is_watertight and m.volume > 0          # and outward-facing
    transforms = {n.name for n in _walk(face) if n.type == "Transform"}
    assert {"HEAD", "JAW", "LEYE", "REYE"} <= transforms


def test_feature_points_on_their_meshes_and_fapu(built):
    face = _face(built["default-face"])
    fdp = face.fields["fdp"]
    fp = dict(zip(FEATURE_POINTS, map(np.array, fdp.fields["featurePointsCoord"].fields["point"])))
    assert len(fp) == 84
    shapes = {n.name: n for n in _walk(face) if n.type == "Shape" and n.name}
    face_pts = _points(shapes["FACE"])
    on_face = [n for n in FEATURE_POINTS if np.min(np.linalg.norm(face_pts - fp[n], axis=1)) == 0]
    assert len(on_face) >= 64                        # most points are FACE vertices, exactly
    u = _fapu(fp)
    assert all(v > 0 for v in u.values())
    # plausible human proportions (metres)
    assert 0.009 < u["IRISD"] * 1024 < 0.013 and 0.055 < u["ES"] * 1024 < 0.07
    assert 0.012 < u["MNS"] * 1024 < 0.025 and 0.04 < u["MW"] * 1024 < 0.06
    # sides: the face's own left is +x (models.md §0)
    for left, right in (("3.5", "3.6"), ("8.3", "8.4"), ("4.1", "4.2"), ("10.1", "10.2"),
                        ("9.1", "9.2"), ("9.5", "9.4"), ("8.10", "8.9"), ("11.3", "11.2")):
        assert fp[left][0] > 0 > fp[right][0], (left, right)
    # the neutral state: lips in contact, eyelids tangent to the iris, gaze along +z
    assert np.array_equal(fp["2.2"], fp["2.3"])
    assert fp["3.1"][1] > fp["3.5"][1] > fp["3.3"][1]
    assert fp["3.5"][2] > 0 and fp["9.3"][2] == max(p[2] for p in fp.values() if p[1] > -0.05)


def _tables(stream):
    return _face(stream).fields["fdp"].fields["faceDefTables"]


def test_every_low_level_fap_has_a_table_moving_its_point_by_f_fapu(built):
    stream = built["default-face"]
    face = _face(stream)
    fdp = face.fields["fdp"]
    fp = dict(zip(FEATURE_POINTS, map(np.array, fdp.fields["featurePointsCoord"].fields["point"])))
    low = {t.fields.get("fapID", 1): t for t in _tables(stream)
           if t.fields.get("fapID", 1) >= 3}
    assert sorted(low) == list(range(3, 69))
    rows = {r.fap: r for r in faps()}
    for k, t in low.items():
        meshes = t.fields.get("faceDefMesh", [])
        trs = t.fields.get("faceDefTransform", [])
        assert meshes or trs, k
        for m in meshes:
            borders = m.fields["intervalBorders"]
            idx = m.fields["coordIndex"]
            D = np.array(m.fields["displacements"])
            assert len(D) == len(idx) * (len(borders) - 1)
            assert len(borders) == 2 or 0 in borders
            shape = m.fields["faceSceneGraphNode"]
            assert shape.type == "Shape" and shape.node_id is not None
            if shape.name != "FACE" or k in (47,):
                continue
            # the FAP's feature point is a vertex of the region whose positive-side
            # displacement per FAPU is exactly the FAP's direction: F x FAPU x dir
            pts = _points(shape)
            same = np.nonzero((pts == fp[FAP_FEATURE_POINT[k]]).all(axis=1))[0]
            inside = [int(c) for c in same if int(c) in idx]
            assert len(inside) == 1, k               # the point's vertex (one lip's copy)
            v = inside[0]
            pos_interval = len(borders) - 2
            d = D.reshape(len(idx), len(borders) - 1, 3)[idx.index(v), pos_interval]
            assert np.array_equal(d, FAP_DIRECTION[k]), (k, d)
            if len(borders) == 3:                          # negative side: per unit towards -F
                assert np.array_equal(D.reshape(len(idx), 2, 3)[idx.index(v), 0],
                                      -np.array(FAP_DIRECTION[k]))
        for tr in trs:
            target = tr.fields["faceSceneGraphNode"]
            assert target.type == "Transform"
            fid = tr.fields.get("fieldId", 1)
            if fid == 1:
                assert tuple(tr.fields["rotationDef"][:3]) == FAP_DIRECTION[k]
            else:
                assert fid == 3 and tuple(tr.fields["translationDef"]) == FAP_DIRECTION[k]
    # rigid parts: eyeballs and head rotate (FaceDefTransform), about the right centres
    assert low[48].fields["faceDefTransform"][0].fields["faceSceneGraphNode"].name == "HEAD"
    head = low[48].fields["faceDefTransform"][0].fields["faceSceneGraphNode"]
    assert np.allclose(head.fields["center"], fp["7.1"])
    eye = low[23].fields["faceDefTransform"][0].fields["faceSceneGraphNode"]
    assert eye.name == "LEYE" and eye.fields["translation"][0] > 0
    assert rows[3].direction == "U" and low[3].fields["faceDefMesh"][0].fields[
        "intervalBorders"][0] == 0


def test_lip_faps_move_one_lip_only(built):
    """The slit: an upper-lip FAP moves the upper copy of the lip line, not the lower one."""
    stream = built["default-face"]
    fdp = _face(stream).fields["fdp"]
    fp = dict(zip(FEATURE_POINTS, map(np.array, fdp.fields["featurePointsCoord"].fields["point"])))
    low = {t.fields.get("fapID", 1): t for t in _tables(stream)}
    pts = _points(low[4].fields["faceDefMesh"][0].fields["faceSceneGraphNode"])
    same = np.nonzero((pts == fp["2.2"]).all(axis=1))[0]
    assert len(same) == 2                           # 2.2 and 2.3: two vertices, one place
    up = set(low[4].fields["faceDefMesh"][0].fields["coordIndex"])
    down = set(low[5].fields["faceDefMesh"][0].fields["coordIndex"])
    assert len(up & set(same)) == 1 and len(down & set(same)) == 1 and not (up & down)


def test_visemes_and_expressions_are_sums_of_low_level_tables(built):
    stream = built["default-face"]
    fdp = _face(stream).fields["fdp"]
    fp = dict(zip(FEATURE_POINTS, map(np.array, fdp.fields["featurePointsCoord"].fields["point"])))
    u = _fapu(fp)
    tables = _tables(stream)
    high = {(t.fields.get("fapID", 1), t.fields.get("highLevelSelect", 1)): t for t in tables
            if t.fields.get("fapID", 1) <= 2}
    assert sorted(high) == [(1, v) for v in range(1, 15)] + [(2, e) for e in range(1, 7)]
    low = {t.fields.get("fapID", 1): t for t in tables if t.fields.get("fapID", 1) >= 3}
    # joy (expression 1) at the FACE vertex of 8.3: the sum of the low-level tables there,
    # each at pattern value / 63 (per unit of intensity, FAPU = 1: deformation.md §2)
    joy = high[(2, 1)].fields["faceDefMesh"][0]
    assert joy.fields["intervalBorders"] == [0, 63]
    face_pts = _points(joy.fields["faceSceneGraphNode"])
    v = int(np.argmin(np.linalg.norm(face_pts - fp["8.3"], axis=1)))
    expected = np.zeros(3)
    for k, value in EXPRESSIONS[1].items():
        for m in low[k].fields.get("faceDefMesh", []):
            if m.fields["faceSceneGraphNode"] is not joy.fields["faceSceneGraphNode"]:
                continue
            idx = m.fields["coordIndex"]
            if v in idx:
                borders = m.fields["intervalBorders"]
                D = np.array(m.fields["displacements"]).reshape(len(idx), len(borders) - 1, 3)
                side = len(borders) - 2 if value > 0 else 0
                expected += u[faps()[k - 1].unit] * abs(value) / 63 * D[idx.index(v), side] * (
                    1 if value > 0 or len(borders) == 3 else -1)
    got = np.array(joy.fields["displacements"])[joy.fields["coordIndex"].index(v)]
    assert np.allclose(got, expected, rtol=1e-6, atol=1e-12) and got[1] > 0   # corner up
    # aa (viseme 10) opens the jaw: the JAW Transform translates down
    aa = high[(1, 10)].fields["faceDefTransform"][0]
    assert aa.fields["faceSceneGraphNode"].name == "JAW" and aa.fields["translationDef"][1] < 0
    assert len(VISEMES) == 14 and len(EXPRESSIONS) == 6


def test_quantisation_parameter_placement(built):
    """Face: the QP is the first element of faceSceneGraph (not over featurePointsCoord);
    body: each QP is the last-but-one child of its joint, followed only by the skin Shape."""
    fdp = _face(built["default"]).fields["fdp"]
    sg = fdp.fields["faceSceneGraph"]
    assert sg[0].type == "QuantizationParameter" and sg[0].fields["normalQuant"] is False
    assert all(n.type != "QuantizationParameter" for n in sg[1:])
    body = next(n for n in _walk(_root(built["default"])) if n.type == "Body")
    n_qp = 0
    for n in _walk(body):
        kids = n.fields.get("children", [])
        for i, k in enumerate(kids):
            if k.type == "QuantizationParameter":
                n_qp += 1
                assert i == len(kids) - 2 and kids[-1].type == "Shape"
    assert n_qp >= 20


def test_body_hierarchy_and_seam_tables(built):
    stream = built["default"]
    body = next(n for n in _walk(_root(stream)) if n.type == "Body")
    bdp = body.fields["bdp"]
    joints = {n.name: n for n in _walk(body) if n.type == "Transform" and n.name}
    for name, parent, centre in DEFAULT_JOINTS:
        j = joints[name]
        assert tuple(j.fields["center"]) == tuple(float(np.float32(c)) for c in centre)
        if parent is not None:
            assert j in joints[parent].fields["children"], name
    for need in ("HumanoidRoot", "sacroiliac", "vl5", "skullbase", "l_shoulder", "r_elbow",
                 "l_wrist", "r_hip", "l_knee", "r_ankle", "l_index1", "r_thumb1"):
        assert need in joints
    # the face sits on the skullbase joint, its 7.1 at the joint centre
    face = _face(stream)
    holder = next(k for k in joints["skullbase"].fields["children"] if face in
                  k.fields.get("children", []))
    fp71 = np.array(face.fields["fdp"].fields["featurePointsCoord"].fields["point"][
        FEATURE_POINTS.index("7.1")])
    assert np.allclose(fp71 + holder.fields["translation"], joints["skullbase"].fields["center"],
                       atol=1e-6)
    shapes = {n.name: n for n in _walk(body) if n.type == "Shape" and n.name}
    seams = {}
    bap = bap_by_name()
    for t in bdp.fields["bodyDefTables"]:
        target = shapes[t.fields["bodySceneGraphNodeName"]]
        ids, verts = t.fields["bapIDs"], t.fields["vertexIds"]
        combos = np.array(t.fields["bapCombinations"]).reshape(-1, len(ids))
        disp = np.array(t.fields["displacements"]).reshape(len(combos), len(verts), 3)
        assert max(verts) < len(_points(target))
        assert (combos[0] == 0).all() and (disp[0] == 0).all()        # row 0: the neutral key
        assert 2 <= t.fields.get("numInterpolateKeys", 2) <= len(combos)
        for i in ids:
            seams[[n for n, b in bap.items() if b.bap == i][0]] = t
    for need in ("l_shoulder_flexion", "r_shoulder_abduct", "l_elbow_flexion",
                 "r_elbow_flexion", "l_knee_flexion", "r_knee_flexion"):
        assert need in seams
    # the elbow seam follows the forearm part way: at -1.6 rad (a normal bend is negative,
    # models.md §3.3) the upper-arm skin at the elbow turns right-handedly about +x by a
    # fraction of the angle: below the joint centre it moves forward (+z), above it backward
    t = seams["l_elbow_flexion"]
    combos = np.array(t.fields["bapCombinations"])
    k = int(np.argmin(np.abs(combos + 160000)))
    disp = np.array(t.fields["displacements"]).reshape(len(combos), -1, 3)[k]
    pts = _points(shapes["l_upperarm"])[t.fields["vertexIds"]]
    rel = pts - np.array(joints["l_elbow"].fields["center"])
    assert np.allclose(disp[:, 0], 0.0, atol=1e-7)                  # a rotation about x
    below, above = rel[:, 1] < -0.005, rel[:, 1] > 0.005
    assert below.any() and (disp[below][:, 2] > 0).all()
    assert above.any() and (disp[above][:, 2] < 0).all()
    # never more than the full rotation of the forearm would move them
    assert (np.linalg.norm(disp, axis=1) <= np.linalg.norm(rel, axis=1) * 1.6 + 1e-9).all()


def test_default_body_alone_has_a_skull_and_no_face(built):
    root = _root(built["default-body"])
    assert not any(n.type == "Face" for n in _walk(root))
    assert any(n.type == "Shape" and n.name == "skull" for n in _walk(root))
    assert not any(n.type == "Body" for n in _walk(_root(built["default-face"])))
