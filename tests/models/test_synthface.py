"""The synthetic face/body generators: structure, sizes, determinism, node-table conformance."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from fbacodec.bifs import nodetables as nt
from fbacodec.scene.model import Node, SceneReplace
from fbacodec.models import FEATURE_POINTS, synthetic_body, synthetic_face
from fbacodec.models.synthetic import feature_points, ring_sphere
from fbacodec.tables import fap_by_name, faps


def _root(stream) -> Node:
    (au,) = stream.access_units
    (cmd,) = au.commands
    assert isinstance(cmd, SceneReplace)
    return cmd.root


def _walk(node, seen=None):
    """Every node of the tree once (USE'd nodes are the same object)."""
    seen = set() if seen is None else seen
    if id(node) in seen:
        return
    seen.add(id(node))
    yield node
    for value in node.fields.values():
        for v in (value if isinstance(value, list) else [value]):
            if isinstance(v, Node):
                yield from _walk(v, seen)


def _is_f32(x: float) -> bool:
    return struct.unpack(">f", struct.pack(">f", x))[0] == x


def _check_value(sf: str, v, ndt: str | None, where: str):
    if sf == "SFNode":
        assert v is None or isinstance(v, Node), where
        if isinstance(v, Node):
            # the node must be codable in the field's NDT (v1 or v2 table, via the escape)
            assert any(v.type in nt.ndt_table(ndt, ver)[1] for ver in (1, 2)), \
                f"{where}: {v.type} not in {ndt}"
    elif sf == "SFBool":
        assert isinstance(v, bool), where
    elif sf == "SFInt32":
        assert isinstance(v, int) and not isinstance(v, bool) and -2**31 <= v < 2**31, where
    elif sf in ("SFFloat", "SFTime"):
        assert isinstance(v, float) and _is_f32(v), where
    elif sf in ("SFString", "SFURL"):
        assert isinstance(v, str), where
    else:
        assert isinstance(v, tuple) and len(v) == nt.NCOMP[sf], where
        assert all(isinstance(c, float) and _is_f32(c) for c in v), where


def _check_conformance(stream):
    for node in _walk(_root(stream)):
        assert nt.is_known_node(node.type), node.type
        d = nt.node_def(node.type)
        for name, value in node.fields.items():
            f = d.field(name)                    # KeyError = unknown field
            assert f.def_ is not None, f"{node.type}.{name} is not a DEF field"
            where = f"{node.type}.{name}"
            if f.is_mf:
                assert isinstance(value, list), where
                for v in value:
                    _check_value(f.sftype, v, f.ndt, where)
            else:
                _check_value(f.type, value, f.ndt, where)
            # a field equal to its default would not be transmitted: the scene stays canonical
            assert value != f.default, f"{where} set to its default"


@pytest.fixture(scope="module")
def face():
    return synthetic_face(2000)


def _fdp(stream):
    face = _root(stream).fields["children"][-1]
    assert face.type == "Face"
    return face.fields["fdp"]


def test_ring_sphere_exact_counts_and_closed():
    for n in (8, 9, 50, 123, 1000, 10000):
        d, t = ring_sphere(n)
        assert len(d) == n and len(t) == 2 * n - 4          # Euler: closed genus-0 surface
        assert np.allclose(np.linalg.norm(d, axis=1), 1.0)
        edges = {}
        for tri in t.tolist():
            for a, b in ((tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0])):
                edges[(a, b)] = edges.get((a, b), 0) + 1
        # consistently oriented and closed: every directed edge once, its reverse once
        assert all(c == 1 for c in edges.values())
        assert all((b, a) in edges for a, b in edges)
    with pytest.raises(ValueError):
        ring_sphere(7)


def test_face_structure(face):
    root = _root(face)
    assert root.type == "Group"
    (face_node,) = root.fields["children"]
    assert face_node.fields["fap"].type == "FAP" and face_node.fields["fap"].fields == {}
    fdp = face_node.fields["fdp"]
    fp = fdp.fields["featurePointsCoord"].fields["point"]
    assert len(fp) == len(FEATURE_POINTS) == 84
    assert len(fdp.fields["textureCoord"].fields["point"]) == 84
    (head,) = fdp.fields["faceSceneGraph"]
    assert head.type == "Transform" and head.name == "HEAD"
    assert [c.name for c in head.fields["children"]] == ["FACE", "JAW", "LEYE", "REYE"]
    ifs = head.fields["children"][0].fields["geometry"]
    pts = ifs.fields["coord"].fields["point"]
    assert len(pts) == 2000 and len(ifs.fields["texCoord"].fields["point"]) == 2000
    ci = ifs.fields["coordIndex"]
    assert len(ci) == 4 * (2 * 2000 - 4)
    assert ci[3::4] == [-1] * (len(ci) // 4) and 0 <= min(ci[0::4]) and max(ci) == 1999
    tables = fdp.fields["faceDefTables"]
    assert [t.fields["fapID"] for t in tables] == list(range(3, 69))


def test_face_feature_points_give_positive_fapu():
    fp = feature_points()
    assert list(fp) == list(FEATURE_POINTS)
    es0 = fp["3.5"][0] - fp["3.6"][0]
    irisd0 = fp["3.1"][1] - fp["3.3"][1]
    ens0 = fp["3.5"][1] - fp["9.15"][1]
    mns0 = fp["9.15"][1] - fp["2.2"][1]
    mw0 = fp["8.3"][0] - fp["8.4"][0]
    for v in (es0, irisd0, ens0, mns0, mw0):
        assert 0.002 < v < 0.2
    # the face looks along +Z, its left is +X: left pupil at +x, nose tip in front of the eyes
    assert fp["3.5"][0] > 0 > fp["3.6"][0] and fp["9.3"][2] > fp["3.5"][2]


def test_face_def_tables_follow_deformation_rules(face):
    fdp = _fdp(face)
    head = fdp.fields["faceSceneGraph"][0]
    by_name = {n.name: n for n in _walk(head) if n.name}
    rows = {r.fap: r for r in faps()}
    for table in fdp.fields["faceDefTables"]:
        k = table.fields["fapID"]
        row = rows[k]
        for t in table.fields.get("faceDefTransform", []):
            target = t.fields["faceSceneGraphNode"]
            assert target.type == "Transform" and target is by_name[target.name]
            axis = t.fields["rotationDef"][:3]
            assert math.isclose(sum(a * a for a in axis), 1.0)
        if k in (23, 24, 25, 26, 48, 49, 50):
            assert "faceDefMesh" not in table.fields and len(table.fields["faceDefTransform"]) == 1
            continue
        (mesh,) = table.fields["faceDefMesh"]
        shape = mesh.fields["faceSceneGraphNode"]
        assert shape.type == "Shape" and shape is by_name[shape.name]      # a USE, SF3DNode
        npts = len(shape.fields["geometry"].fields["coord"].fields["point"])
        borders = mesh.fields["intervalBorders"]
        assert borders == sorted(borders) and 0 in borders
        assert len(borders) == (2 if row.direction == "U" else 3)
        idx = mesh.fields["coordIndex"]
        assert idx and len(set(idx)) == len(idx) and all(0 <= i < npts for i in idx)
        disp = mesh.fields["displacements"]
        assert len(disp) == len(idx) * (len(borders) - 1)                 # vertex-major
        assert any(any(c != 0.0 for c in d) for d in disp)
    # open_jaw has both a mesh and a jaw rotation
    t3 = fdp.fields["faceDefTables"][0]
    assert t3.fields["faceDefTransform"][0].fields["faceSceneGraphNode"].name == "JAW"
    # positive open_jaw moves the chin down (deformation.md: + side is the FAP's direction)
    assert fap_by_name()["open_jaw"].direction == "U"
    chin = t3.fields["faceDefMesh"][0].fields["displacements"]
    assert all(d[1] <= 0 for d in chin) and min(d[1] for d in chin) < -0.5
    # a bidirectional FAP (raise_b_midlip, up): + side moves up, - side per unit towards negative
    t5 = fdp.fields["faceDefTables"][2]
    assert t5.fields["fapID"] == 5
    d5 = t5.fields["faceDefMesh"][0].fields["displacements"]
    assert all(n[1] <= 0 <= p[1] for n, p in zip(d5[0::2], d5[1::2]))


def test_face_conformance_and_float32(face):
    _check_conformance(face)
    _check_conformance(synthetic_face(300, quantised=True, with_fit=True))
    _check_conformance(synthetic_body())
    _check_conformance(synthetic_body(quantised=True))


def test_face_node_ids_unique_and_in_text_order(face):
    ids = [n.node_id for n in _walk(_root(face)) if n.node_id is not None]
    assert ids == sorted(ids) == list(range(1, len(ids) + 1))
    assert face.config.node_id_bits == max(ids).bit_length()


def test_face_deterministic():
    a, b = synthetic_face(700), synthetic_face(700)
    c = synthetic_face(700, seed=1)
    pa = _fdp(a).fields["faceSceneGraph"][0].fields["children"][0].fields["geometry"]
    pb = _fdp(b).fields["faceSceneGraph"][0].fields["children"][0].fields["geometry"]
    pc = _fdp(c).fields["faceSceneGraph"][0].fields["children"][0].fields["geometry"]
    assert pa.fields["coord"].fields["point"] == pb.fields["coord"].fields["point"]
    assert pa.fields["coord"].fields["point"] != pc.fields["coord"].fields["point"]
    ta = [t.fields for t in _fdp(a).fields["faceDefTables"]]
    tb = [t.fields for t in _fdp(b).fields["faceDefTables"]]
    assert [t.get("faceDefMesh", [Node("x")])[0].fields.get("displacements") for t in ta] == \
        [t.get("faceDefMesh", [Node("x")])[0].fields.get("displacements") for t in tb]


def test_face_quantised_layout():
    s = synthetic_face(400, quantised=True, position_bits=13)
    fdp = _fdp(s)
    qp, head = fdp.fields["faceSceneGraph"]
    # the QP is scoped to faceSceneGraph: featurePointsCoord (before it) stays unquantised, so the
    # QP14 count of each IndexedFaceSet is its own Coordinate's (bifs.md §4.5)
    assert qp.type == "QuantizationParameter" and head.name == "HEAD"
    assert qp.fields["normalQuant"] is False and qp.fields["position3DNbBits"] == 13
    lo, hi = np.array(qp.fields["position3DMin"]), np.array(qp.fields["position3DMax"])
    cat1 = []
    for n in _walk(head):
        if n.type == "Coordinate":
            cat1.extend(n.fields["point"])
        if n.type == "Transform":
            cat1.extend(n.fields[f] for f in ("center", "translation") if f in n.fields)
        assert n.type != "FaceDefTransform"
    cat1 = np.array(cat1)
    assert (cat1 >= lo).all() and (cat1 <= hi).all()
    assert not any(n.type == "QuantizationParameter" for n in _walk(_root(s)) if n is not qp)


def test_face_without_tables():
    s = synthetic_face(100, with_tables=False)
    assert "faceDefTables" not in _fdp(s).fields


def test_body_structure():
    s = synthetic_body()
    (body,) = _root(s).fields["children"]
    assert body.type == "Body" and body.fields["bap"].type == "BAP"
    bdp = body.fields["bdp"]
    names = {n.name: n for n in _walk(body) if n.name}
    assert {"TORSO_SKIN", "L_ARM_SKIN", "R_ARM_SKIN"} <= set(names)
    tables = bdp.fields["bodyDefTables"]
    assert len(tables) == 2
    for t in tables:
        f = t.fields
        ifs = names[f["bodySceneGraphNodeName"]]
        assert ifs.type == "IndexedFaceSet"
        npts = len(ifs.fields["coord"].fields["point"])
        k, nv = len(f["bapIDs"]), len(f["vertexIds"])
        rows = len(f["bapCombinations"]) // k
        assert len(f["bapCombinations"]) == rows * k and len(f["displacements"]) == rows * nv
        assert all(0 <= v < npts for v in f["vertexIds"])
        assert 2 <= f["numInterpolateKeys"] <= rows
        assert f["bapCombinations"][:k] == [0] * k and all(d == (0.0, 0.0, 0.0)
                                                           for d in f["displacements"][:nv])
    q = synthetic_body(quantised=True)
    assert [c.type for c in _root(q).fields["children"]] == ["QuantizationParameter", "Body"]


def test_bad_arguments():
    with pytest.raises(ValueError):
        synthetic_face(4)
    with pytest.raises(ValueError):
        synthetic_face(100, position_bits=0)
    with pytest.raises(ValueError):
        synthetic_body(1, 3)


def test_face_pmf_layout():
    s = synthetic_face(200, quantised=True, pmf_layout=True)
    _check_conformance(s)
    head = _fdp(s).fields["faceSceneGraph"][1]
    meshes = 0
    for n in _walk(head):
        if n.type in ("Transform",):
            kids = n.fields.get("children", [])
            for i, k in enumerate(kids):
                geo = k.fields.get("geometry") if k.type == "Shape" else None
                if geo is None or "coordIndex" not in geo.fields:
                    continue
                meshes += 1
                c = geo.fields["coord"]
                assert c.name and c.node_id is not None
                # DEF'd in a face-less carrier just before, then USE'd (bifs.md 5.1)
                carrier = kids[i - 1].fields["geometry"]
                assert carrier.fields == {"coord": c}
    assert meshes == 4
    with pytest.raises(ValueError):
        synthetic_face(100, pmf_layout=True)
