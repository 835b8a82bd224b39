"""Model import: glTF/GLB morph targets, OBJ/PLY meshes -> FBA face models
(fbacodec.models.exchange).

Every model is generated in the test (pygltflib / trimesh); nothing is read from shared files.
The oracle for a morph target is deformation.md §2 evaluated here by hand on the *decoded*
scene: driving the target's FAP alone at its amplitude reproduces the target within
--max-error.
"""

from __future__ import annotations

import json

import numpy as np
import pygltflib
import pytest

from fbacodec.errors import FbaCodecError, FormatWarning, ParseError
from fbacodec.models import load_mesh_model
from fbacodec.models.defaults import model_bytes
from fbacodec.models.exchange import build_mesh_model
from fbacodec.models.exchange.build import MorphTargetWarning, mirror_fap
from fbacodec.models.synthetic import FEATURE_POINTS
from fbacodec.scene.compare import diff
from fbacodec.scene.files import parse_scene
from fbacodec.tables import faps

# --- a small face-like mesh: a grid on z = f(x, y) closed by a back plate ----------------------

FPS = {"2.2": (0.0, -0.3, 0.5), "3.1": (0.3, 0.35, 0.5), "3.3": (0.3, 0.25, 0.5),
       "3.5": (0.3, 0.3, 0.55), "3.6": (-0.3, 0.3, 0.55), "8.3": (0.25, -0.3, 0.5),
       "8.4": (-0.25, -0.3, 0.5), "9.15": (0.0, -0.1, 0.6)}


def grid_mesh(n: int = 9):
    xs = np.linspace(-0.5, 0.5, n)
    X, Y = np.meshgrid(xs, xs)
    Z = 0.5 + 0.1 * np.cos(X * 3) * np.cos(Y * 3)
    pos = np.stack([X.ravel(), Y.ravel(), Z.ravel()], 1)
    tris = []
    for i in range(n - 1):
        for j in range(n - 1):
            a, b, c, d = i * n + j, i * n + j + 1, (i + 1) * n + j + 1, (i + 1) * n + j
            tris += [(a, b, c), (a, c, d)]
    return pos, np.array(tris, dtype=np.int64)


def write_gltf(path, pos, tris, targets: dict[str, np.ndarray], *, uv=None, glb=True,
               target_counts: dict | None = None, bad_index: int | None = None):
    """A glTF with one mesh, one primitive, morph targets named in mesh.extras.targetNames."""
    pos = np.asarray(pos, dtype=np.float32)
    idx = np.asarray(tris, dtype=np.uint32).ravel().copy()
    if bad_index is not None:
        idx[0] = bad_index
    blobs, views, accs = [], [], []

    def add(arr, target, type_, comp, minmax=False):
        data = np.ascontiguousarray(arr).tobytes()
        off = sum(len(b) for b in blobs)
        blobs.append(data + b"\0" * (-len(data) % 4))
        views.append(pygltflib.BufferView(buffer=0, byteOffset=off, byteLength=len(data),
                                          target=target))
        a = pygltflib.Accessor(bufferView=len(views) - 1, componentType=comp,
                               count=len(arr), type=type_)
        if minmax:
            a.min = np.asarray(arr).min(0).tolist()
            a.max = np.asarray(arr).max(0).tolist()
        accs.append(a)
        return len(accs) - 1

    ip = add(pos, pygltflib.ARRAY_BUFFER, "VEC3", pygltflib.FLOAT, True)
    ii = add(idx, pygltflib.ELEMENT_ARRAY_BUFFER, "SCALAR", pygltflib.UNSIGNED_INT)
    attrs = pygltflib.Attributes(POSITION=ip)
    if uv is not None:
        attrs.TEXCOORD_0 = add(np.asarray(uv, np.float32), pygltflib.ARRAY_BUFFER, "VEC2",
                               pygltflib.FLOAT)
    tgs = []
    for name, d in targets.items():
        d = np.asarray(d, np.float32)
        if target_counts and name in target_counts:
            d = d[:target_counts[name]]
        tgs.append({"POSITION": add(d, pygltflib.ARRAY_BUFFER, "VEC3", pygltflib.FLOAT, True)})
    prim = pygltflib.Primitive(attributes=attrs, indices=ii, targets=tgs or None)
    mesh = pygltflib.Mesh(name="face", primitives=[prim],
                          extras={"targetNames": list(targets)} if targets else {})
    blob = b"".join(blobs)
    g = pygltflib.GLTF2(scene=0, scenes=[pygltflib.Scene(nodes=[0])],
                        nodes=[pygltflib.Node(mesh=0)], meshes=[mesh], accessors=accs,
                        bufferViews=views, buffers=[pygltflib.Buffer(byteLength=len(blob))])
    if glb:
        g.set_binary_blob(blob)
        g.save_binary(str(path))
    else:
        import base64
        g.buffers[0].uri = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
        g.save_json(str(path))
    return path


def write_fps(path, fps=FPS, **extra):
    doc = {"format": "fbacodec-feature-points", "points": {k: list(v) for k, v in fps.items()}}
    doc["points"].update(extra)
    path.write_text(json.dumps(doc))
    return path


def targets_for(pos):
    """open_jaw pulls the lower half down; raise_b_midlip (negative) lowers a few vertices."""
    jaw = np.zeros_like(pos)
    low = pos[:, 1] < -0.2
    jaw[low, 1] = -0.05 * (-0.2 - pos[low, 1])
    lip = np.zeros_like(pos)
    near = np.linalg.norm(pos[:, :2] - (0, -0.3), axis=1) < 0.2
    lip[near] = (0.0, -0.02, 0.01)
    return {"open_jaw": jaw, "raise_b_midlip": lip}


def roundtrip(stream):
    """encode to a .bifs file and decode it back"""
    return parse_scene(model_bytes(stream), "bifs").stream


def face_of(stream):
    root = stream.access_units[0].commands[0].root
    return root.fields["children"][0]


def fapu_of(fdp):
    p = dict(zip(FEATURE_POINTS, fdp.fields["featurePointsCoord"].fields["point"]))
    return {"IRISD": (p["3.1"][1] - p["3.3"][1]) / 1024, "ES": (p["3.5"][0] - p["3.6"][0]) / 1024,
            "ENS": (p["3.5"][1] - p["9.15"][1]) / 1024, "MNS": (p["9.15"][1] - p["2.2"][1]) / 1024,
            "MW": (p["8.3"][0] - p["8.4"][0]) / 1024, "AU": 1e-5}


def deform(fdp, fap: int, F: float) -> np.ndarray:
    """deformation.md §2 by hand: the FACE mesh with FAP ``fap`` = F alone."""
    shape = fdp.fields["faceSceneGraph"][1]
    pts = np.array(shape.fields["geometry"].fields["coord"].fields["point"], dtype=np.float64)
    unit = fapu_of(fdp)[faps()[fap - 1].unit]
    for t in fdp.fields.get("faceDefTables", []):
        if t.fields.get("fapID", 1) != fap:
            continue
        for m in t.fields["faceDefMesh"]:
            assert m.fields["faceSceneGraphNode"] is shape
            borders = m.fields["intervalBorders"]
            K = len(borders)
            idx = np.array(m.fields["coordIndex"])
            D = np.array(m.fields["displacements"]).reshape(len(idx), K - 1, 3)
            if K == 2:
                pts[idx] += unit * F * D[:, 0]
                continue
            z = borders.index(0)
            w = np.zeros(K - 1)
            for k in range(K - 1):
                lo, hi = borders[k], borders[k + 1]
                if F >= 0 and lo >= 0:
                    w[k] = min(max(F - lo, 0), hi - lo) if (k < K - 2 or F <= hi) else F - lo
                elif F < 0 and hi <= 0:
                    w[k] = min(max(hi - F, 0), hi - lo) if (k > 0 or F >= lo) else hi - F
            pts[idx] += unit * np.tensordot(w, D, axes=([0], [1]))
            assert z >= 0
    return pts


# --- tests ------------------------------------------------------------------------------------

def test_morph_targets_reproduced_after_encode_decode(tmp_path):
    pos, tris = grid_mesh()
    tg = targets_for(pos)
    mapping = tmp_path / "map.json"
    mapping.write_text(json.dumps({"format": "fbacodec-morph-mapping", "targets": {
        "open_jaw": {"fap": "open_jaw", "value": 600},
        "raise_b_midlip": {"fap": 5, "value": -400}}}))
    path = write_gltf(tmp_path / "face.glb", pos, tris, tg)
    E = 1e-4
    stream, cfg = load_mesh_model(path, feature_points=write_fps(tmp_path / "fp.json"),
                                  mapping=mapping, max_error=E)
    dec = roundtrip(stream)
    assert diff(stream, dec) is None
    fdp = face_of(dec).fields["fdp"]
    neutral = deform(fdp, 3, 0)
    assert np.abs(neutral - pos).max() <= E                     # positions within --max-error
    for fap, value, name in ((3, 600, "open_jaw"), (5, -400, "raise_b_midlip")):
        got = deform(fdp, fap, value)
        err = np.linalg.norm(got - (pos + tg[name]), axis=1).max()
        assert err <= E, (name, err)
        # FAP = 0 is the neutral mesh exactly
        assert np.array_equal(deform(fdp, fap, 0), neutral)
    # the QP is the first element of faceSceneGraph, its bits the fewest within E
    qp = fdp.fields["faceSceneGraph"][0]
    assert qp.type == "QuantizationParameter" and qp.fields["normalQuant"] is False
    bits = qp.fields.get("position3DNbBits", 16)
    lo, hi = np.array(qp.fields["position3DMin"]), np.array(qp.fields["position3DMax"])
    step = (hi - lo) / (2 ** bits - 1)
    assert np.linalg.norm(step) / 2 <= E * 1.01 or bits == 1
    prev = (hi - lo) / (2 ** (bits - 1) - 1)
    assert np.linalg.norm(prev / 2) > E * 0.5     # one bit less would be too coarse (loosely)


def test_positive_and_negative_targets_share_one_table(tmp_path):
    pos, tris = grid_mesh()
    up = np.zeros_like(pos)
    up[pos[:, 1] > 0.2, 1] = 0.03
    down = np.zeros_like(pos)
    down[pos[:, 1] > 0.2, 1] = -0.01
    m = tmp_path / "m.json"
    m.write_text(json.dumps({"targets": {"up": {"fap": 31, "value": 500},
                                         "down": {"fap": 31, "value": -250}}}))
    s, _ = load_mesh_model(write_gltf(tmp_path / "f.gltf", pos, tris, {"up": up, "down": down},
                                      glb=False),
                           feature_points=write_fps(tmp_path / "fp.json"), mapping=m,
                           max_error=1e-4)
    fdp = face_of(roundtrip(s)).fields["fdp"]
    (t,) = fdp.fields["faceDefTables"]
    mesh = t.fields["faceDefMesh"][0]
    assert t.fields["fapID"] == 31 and mesh.fields["intervalBorders"][1] == 0
    assert len(mesh.fields["intervalBorders"]) == 3
    for F, tgt in ((500, up), (-250, down)):
        assert np.linalg.norm(deform(fdp, 31, F) - (pos + tgt), axis=1).max() <= 1e-4


def test_same_fap_same_sign_keeps_first_and_warns(tmp_path):
    pos, tris = grid_mesh()
    a = np.zeros_like(pos)
    a[:10, 2] = 0.01
    b = np.zeros_like(pos)
    b[10:20, 2] = 0.02
    m = tmp_path / "m.json"
    m.write_text(json.dumps({"targets": {"first": {"fap": 59, "value": 300},
                                         "second": {"fap": 59, "value": 100}}}))
    with pytest.warns(MorphTargetWarning, match="leaving out 'second'"):
        s, _ = load_mesh_model(write_gltf(tmp_path / "f.glb", pos, tris,
                                          {"first": a, "second": b}),
                               feature_points=write_fps(tmp_path / "fp.json"), mapping=m)
    fdp = face_of(s).fields["fdp"]
    (t,) = fdp.fields["faceDefTables"]
    assert sorted(t.fields["faceDefMesh"][0].fields["coordIndex"]) == list(range(10))


def test_targets_named_like_faps_and_amplitude(tmp_path):
    pos, tris = grid_mesh()
    tg = targets_for(pos)
    s, _ = load_mesh_model(write_gltf(tmp_path / "f.glb", pos, tris, tg),
                           feature_points=write_fps(tmp_path / "fp.json"), amplitude=300,
                           max_error=1e-4)
    fdp = face_of(s).fields["fdp"]
    assert [t.fields["fapID"] for t in fdp.fields["faceDefTables"]] == [3, 5]
    for fap, name in ((3, "open_jaw"), (5, "raise_b_midlip")):
        assert np.linalg.norm(deform(fdp, fap, 300) - (pos + tg[name]), axis=1).max() <= 1e-4
        # linear in F (one interval): half the amplitude, half the motion
        half = deform(fdp, fap, 150) - deform(fdp, fap, 0)
        assert np.allclose(half, tg[name] / 2, atol=1e-6)


def test_arkit_mapping_and_mirror(tmp_path):
    pos, tris = grid_mesh()
    blink = np.zeros_like(pos)
    blink[pos[:, 0] > 0.2, 1] = -0.01
    jaw = np.zeros_like(pos)
    jaw[pos[:, 1] < 0, 1] = -0.02
    path = write_gltf(tmp_path / "a.glb", pos, tris, {"eyeBlinkLeft": blink, "jawOpen": jaw})
    fps = write_fps(tmp_path / "fp.json")
    with pytest.warns(FormatWarning, match="ARKit"):
        s, _ = load_mesh_model(path, feature_points=fps)
    ids = [t.fields["fapID"] for t in face_of(s).fields["fdp"].fields["faceDefTables"]]
    assert ids == [3, 19]                    # jawOpen -> open_jaw, eyeBlinkLeft -> close_t_l_eyelid
    fdp = face_of(s).fields["fdp"]
    assert np.linalg.norm(deform(fdp, 19, 940) - (pos + blink), axis=1).max() <= 0.0011 * 1.75
    s2, _ = load_mesh_model(path, feature_points=fps, mapping="arkit-mirror")
    ids2 = [t.fields["fapID"] for t in face_of(s2).fields["fdp"].fields["faceDefTables"]]
    assert ids2 == [3, 20]                   # the image-based reading: the right eyelid
    # the mirror rule: swap _l_/_r_, negate fixed-side FAPs after the swap
    assert mirror_fap(23, -60000) == (24, 60000)
    assert mirror_fap(19, 940) == (20, 940)
    assert mirror_fap(15, -210) == (15, 210)
    assert mirror_fap(6, 80) == (7, 80)


def test_shipped_arkit_mapping_is_complete():
    from importlib import resources
    doc = json.loads(resources.files("fbacodec.models").joinpath("data/arkit52.json").read_text())
    assert len(doc["targets"]) == 52 and doc["mirror_lr"] is False
    for name, e in doc["targets"].items():
        for f in (e["fap"] if isinstance(e["fap"], list) else [e["fap"]]):
            assert 3 <= f <= 68, name
    # Left shapes map to the left FAP of a mirror pair (the face's own left, the lower
    # number), Right shapes to the right one; each Right row is the mirror of its Left row
    from fbacodec.models.exchange.build import _MIRROR_PAIRS
    left = {a for a, _ in _MIRROR_PAIRS}
    right = {b for _, b in _MIRROR_PAIRS}
    for name, e in doc["targets"].items():
        if name.endswith("Left") and not name.startswith("jaw"):
            assert e["fap"] in left, name
            twin = doc["targets"][name[:-4] + "Right"]
            assert twin["fap"] in right
            assert mirror_fap(e["fap"], e["value"])[0] == twin["fap"]


def test_obj_and_ply_import_roundtrip(tmp_path):
    import trimesh
    pos, tris = grid_mesh()
    m = trimesh.Trimesh(pos, tris, process=False)
    for ext in ("obj", "ply"):
        f = tmp_path / f"face.{ext}"
        m.export(f)
        s, cfg = load_mesh_model(f, feature_points=write_fps(tmp_path / "fp.json"),
                                 max_error=1e-3)
        dec = roundtrip(s)
        assert diff(s, dec) is None
        pts = np.array(face_of(dec).fields["fdp"].fields["faceSceneGraph"][1]
                       .fields["geometry"].fields["coord"].fields["point"])
        assert len(pts) == len(pos)
        assert np.linalg.norm(pts - pos, axis=1).max() <= 1e-3


def test_feature_points_by_vertex_index_and_estimated(tmp_path):
    pos, tris = grid_mesh()
    fps = dict(FPS)
    idx = int(np.argmin(np.linalg.norm(pos - (0.0, -0.4, 0.5), axis=1)))
    f = write_fps(tmp_path / "fp.json", fps, **{"2.1": idx})
    stream, cfg, report = build_mesh_model((write_gltf(tmp_path / "f.glb", pos, tris, {})
                                            ).read_bytes(), "gltf", "f.glb",
                                           feature_points=f, max_error=1e-4)
    fdp = face_of(stream).fields["fdp"]
    p = dict(zip(FEATURE_POINTS, fdp.fields["featurePointsCoord"].fields["point"]))
    assert np.linalg.norm(np.array(p["2.1"]) - pos[idx]) <= 1e-4
    assert "2.1" not in report["estimated_feature_points"]
    assert len(report["estimated_feature_points"]) == 84 - 9
    assert len(fdp.fields["featurePointsCoord"].fields["point"]) == 84


def test_default_topology_brings_its_feature_points(tmp_path):
    from fbacodec.models.defaults import _Ids, _face_node, default_face_points
    info: dict = {}
    _face_node(_Ids(), info=info)
    verts, tris = info["face_vertices"], info["face_triangles"]
    path = write_gltf(tmp_path / "d.glb", verts, tris, {})
    s, _ = load_mesh_model(path)                       # no --feature-points needed
    p = dict(zip(FEATURE_POINTS, face_of(s).fields["fdp"].fields["featurePointsCoord"]
                 .fields["point"]))
    ref = default_face_points()["points"]
    E = np.linalg.norm(verts.max(0) - verts.min(0)) / 1000     # the default --max-error
    for name in ("2.2", "3.1", "8.3", "9.15", "3.5", "6.1", "7.1"):
        assert np.linalg.norm(np.subtract(p[name], ref[name]["xyz"])) <= E, name


# --- bad models: one typed error naming the file and key (or mesh and attribute) ---------------

def _bad(tmp_path, **kw):
    pos, tris = grid_mesh()
    path = write_gltf(tmp_path / "f.glb", pos, tris, targets_for(pos),
                      target_counts=kw.pop("target_counts", None),
                      bad_index=kw.pop("bad_index", None))
    kw.setdefault("feature_points", write_fps(tmp_path / "fp.json"))
    with pytest.raises(FbaCodecError) as e:
        load_mesh_model(path, **kw)
    assert isinstance(e.value, ParseError)
    return str(e.value)


def test_bad_models(tmp_path):
    fp_missing = {k: v for k, v in FPS.items() if k != "3.5"}
    msg = _bad(tmp_path, feature_points=write_fps(tmp_path / "fp2.json", fp_missing))
    assert "3.5" in msg and "fp2.json" in msg
    msg = _bad(tmp_path, feature_points=write_fps(tmp_path / "fp3.json", FPS, **{"2.1": 10**6}))
    assert "points.2.1" in msg and "out of range" in msg
    msg = _bad(tmp_path, feature_points=write_fps(tmp_path / "fp4.json", FPS, **{"12.1": 3}))
    assert "points.12.1" in msg
    msg = _bad(tmp_path, target_counts={"open_jaw": 5})
    assert "'open_jaw'" in msg and "5 displacements for 81 vertices" in msg
    msg = _bad(tmp_path, bad_index=500)
    assert "vertex index 500 is out of range" in msg and "mesh 'face'" in msg
    m = tmp_path / "m.json"
    m.write_text(json.dumps({"targets": {"open_jaw": {"fap": "open_mouth"}}}))
    msg = _bad(tmp_path, mapping=m)
    assert "targets.open_jaw.fap" in msg and "open_mouth" in msg and "m.json" in msg
    m.write_text(json.dumps({"targets": {"smile": {"fap": 59}}}))
    msg = _bad(tmp_path, mapping=m)
    assert "targets.smile" in msg and "no morph target 'smile'" in msg
    m.write_text('{"targets": {"open_jaw": {"fap": 3,}}}')
    msg = _bad(tmp_path, mapping=m)
    assert "m.json:1:" in msg
    mirrored = dict(FPS, **{"3.5": FPS["3.6"], "3.6": FPS["3.5"]})
    msg = _bad(tmp_path, feature_points=write_fps(tmp_path / "fp5.json", mirrored))
    assert "ES0" in msg and "3.5" in msg and "3.6" in msg


def test_not_a_gltf(tmp_path):
    p = tmp_path / "x.glb"
    p.write_bytes(b"glTF\x02\x00\x00\x00garbage")
    with pytest.raises(ParseError, match="x.glb"):
        load_mesh_model(p, feature_points=write_fps(tmp_path / "fp.json"))


# --- the CLI: fbacodec encode MODEL -o model.bifs ----------------------------------------------

def _run(args):
    from click.testing import CliRunner
    from fbacodec.cli import cli
    return CliRunner().invoke(cli, [str(a) for a in args])


def test_cli_encode_mesh_model(tmp_path):
    pos, tris = grid_mesh()
    tg = targets_for(pos)
    a = np.zeros_like(pos)
    a[:5, 2] = 0.01
    tg["second_jaw"] = a
    m = tmp_path / "m.json"
    m.write_text(json.dumps({"targets": {"open_jaw": {"fap": 3, "value": 600},
                                         "second_jaw": {"fap": 3, "value": 300},
                                         "raise_b_midlip": {"fap": 5, "value": -400}}}))
    glb = write_gltf(tmp_path / "face.glb", pos, tris, tg)
    out = tmp_path / "face.bifs"
    r = _run(["encode", glb, "-o", out, "--feature-points", write_fps(tmp_path / "fp.json"),
              "--mapping", m, "--max-error", "0.0001", "--json"])
    assert r.exit_code == 0, r.output
    report = json.loads(r.stdout)
    assert report["model"]["position_bits"] >= 10 and report["model"]["left_out"] == ["second_jaw"]
    assert "fbacodec: warning:" in r.stderr and "'second_jaw'" in r.stderr
    dec = parse_scene(out.read_bytes(), "bifs").stream
    fdp = face_of(dec).fields["fdp"]
    assert np.linalg.norm(deform(fdp, 3, 600) - (pos + tg["open_jaw"]), axis=1).max() <= 1e-4
    st = _run(["stats", out])
    assert st.exit_code == 0 and "QuantizationParameter" in st.output


def test_cli_bad_model_is_one_line_and_no_output(tmp_path):
    pos, tris = grid_mesh()
    glb = write_gltf(tmp_path / "face.glb", pos, tris, targets_for(pos))
    m = tmp_path / "m.json"
    m.write_text(json.dumps({"targets": {"open_jaw": {"fap": 99}}}))
    out = tmp_path / "face.bifs"
    r = _run(["encode", glb, "-o", out, "--feature-points", write_fps(tmp_path / "fp.json"),
              "--mapping", m])
    assert r.exit_code == 1
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("fbacodec: error: ")
    assert "targets.open_jaw.fap" in r.stderr and not out.exists()
    # without feature points (not the default topology): a clear error, no output
    r = _run(["encode", glb, "-o", out])
    assert r.exit_code == 1 and "--feature-points" in r.stderr and not out.exists()


def test_cli_model_options_refused_for_other_inputs(tmp_path):
    bt = tmp_path / "s.bt"
    bt.write_text("Group { children [ Shape {} ] }\n")
    r = _run(["encode", bt, "-o", tmp_path / "s.bifs", "--max-error", "0.1"])
    assert r.exit_code == 2 and "--max-error" in r.output
    r = _run(["encode", "default-body", "-o", tmp_path / "b.bifs", "--mapping", "arkit"])
    assert r.exit_code == 2 and "--mapping" in r.output


@pytest.mark.parametrize("name", ["default-face", "default-body"])
def test_cli_encode_default_models(tmp_path, name):
    from fbacodec.models.defaults import _shipped
    out = tmp_path / "m.bifs"
    r = _run(["encode", name, "-o", out])
    assert r.exit_code == 0, r.output
    assert out.read_bytes() == _shipped(name)
    assert "warning" not in r.stderr


def test_morph_targets_through_the_deformation_engine(tmp_path):
    """glTF -> encode -> decode -> the deformation engine, each kept target's FAP alone at its
    amplitude (one frame each) reproduces the target within --max-error; FAP 0 = neutral."""
    engine = pytest.importorskip("fbacodec.models.deform")
    from fbacodec.animation import Animation, FapTrack
    pos, tris = grid_mesh()
    tg = targets_for(pos)
    up = np.zeros_like(pos)
    up[pos[:, 1] > 0.2, 1] = 0.03
    down = np.zeros_like(pos)
    down[pos[:, 1] > 0.2, 1] = -0.01
    tg.update({"up": up, "down": down})
    m = tmp_path / "m.json"
    plan = {"open_jaw": (3, 600), "raise_b_midlip": (5, -400), "up": (31, 500), "down": (31, -250)}
    m.write_text(json.dumps({"targets": {t: {"fap": f, "value": v} for t, (f, v) in plan.items()}}))
    E = 2e-4
    s, _ = load_mesh_model(write_gltf(tmp_path / "f.glb", pos, tris, tg),
                           feature_points=write_fps(tmp_path / "fp.json"), mapping=m, max_error=E)
    dec = roundtrip(s)
    d = engine.Deformer(dec)
    track = FapTrack.empty(len(plan) + 1)
    for row, (f, v) in enumerate(plan.values(), start=1):
        track.values[row, f - 1] = v
        track.mask[row, f - 1] = True
    frames = d.evaluate(Animation(face=track))
    (inst,) = [i for i in d.instances if i.shape.name == "FACE"]
    pts = frames.world_points(inst)
    assert np.linalg.norm(pts[0] - pos, axis=1).max() <= E
    for row, name in enumerate(plan, start=1):
        err = np.linalg.norm(pts[row] - (pos + tg[name]), axis=1).max()
        assert err <= E, (name, err)


# --- the quantiser choice (--max-error) -------------------------------------------------------

from hypothesis import given, settings, strategies as st  # noqa: E402

from fbacodec.models.exchange.qp import choose_bits, snap  # noqa: E402


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), scale=st.floats(1e-3, 10.0),
       rel=st.floats(1e-6, 0.2), n=st.integers(1, 40))
def test_choose_bits_is_the_fewest_within_the_bound(seed, scale, rel, n):
    v = np.random.default_rng(seed).uniform(-scale, scale, (n, 3)).astype(np.float32)
    E = rel * scale
    c = choose_bits(v, E)
    err = np.linalg.norm(snap(v, c.lo, c.hi, c.bits).astype(np.float64) - v, axis=1).max()
    assert err <= E and np.isclose(err, c.error)
    if c.bits > 1:
        worse = np.linalg.norm(snap(v, c.lo, c.hi, c.bits - 1).astype(np.float64) - v,
                               axis=1).max()
        assert worse > E
    # snapped values are fixed points of the quantiser: the decoded model re-encodes to itself
    s1 = snap(v, c.lo, c.hi, c.bits)
    assert np.array_equal(snap(s1, c.lo, c.hi, c.bits), s1)


def test_texture_coordinates_quantised_within_the_bound(tmp_path):
    pos, tris = grid_mesh()
    uv = (pos[:, :2] + 0.5).clip(0, 1)
    E = 1e-3
    s, _ = load_mesh_model(write_gltf(tmp_path / "t.glb", pos, tris, {}, uv=uv),
                           feature_points=write_fps(tmp_path / "fp.json"), max_error=E)
    dec = roundtrip(s)
    fdp = face_of(dec).fields["fdp"]
    qp = fdp.fields["faceSceneGraph"][0]
    assert "textureCoordinateNbBits" in qp.fields and "textureCoordinateQuant" not in qp.fields
    got = np.array(fdp.fields["faceSceneGraph"][1].fields["geometry"].fields["texCoord"]
                   .fields["point"])
    want = np.stack([uv[:, 0], 1.0 - uv[:, 1]], 1)           # glTF v down -> VRML t up
    assert np.linalg.norm(got - want, axis=1).max() <= E


def test_cli_stats_of_a_model_input(tmp_path):
    r = _run(["stats", "default-body", "--json"])
    assert r.exit_code == 0, r.output
    st = json.loads(r.stdout)
    from fbacodec.models.defaults import _shipped
    assert st["bytes"] == len(_shipped("default-body"))        # what 'encode' writes
    assert st["node_counts"]["QuantizationParameter"] == 29    # one per skin segment


def test_animate_takes_a_mesh_model_with_its_options(tmp_path):
    """``fbacodec animate face.glb anim.fap`` imports the mesh as ``encode`` does; the .glb it
    writes carries the morph targets, and a mesh option on a scene file is a usage error."""
    from click.testing import CliRunner
    from fbacodec.cli import cli
    pos, tris = grid_mesh()
    glb = write_gltf(tmp_path / "face.glb", pos, tris, targets_for(pos))
    fps = write_fps(tmp_path / "fp.json")
    mask = ["0"] * 68
    mask[2] = "1"                                               # open_jaw
    fap = tmp_path / "jaw.fap"
    fap.write_text("2.1 jaw 25 3\n" + "".join(f"{' '.join(mask)}\n{k} {v}\n"
                                               for k, v in enumerate((0, 300, 600))))
    out = tmp_path / "jaw.glb"
    r = CliRunner().invoke(cli, ["animate", str(glb), str(fap), "-o", str(out),
                                 "--feature-points", str(fps), "-q"])
    assert r.exit_code == 0, r.output
    import pygltflib
    g = pygltflib.GLTF2().load(str(out))
    assert g.animations and any(p.targets for m in g.meshes for p in m.primitives)
    r = CliRunner().invoke(cli, ["animate", "default-face", str(fap), "-o",
                                 str(tmp_path / "x.glb"), "--max-error", "0.01"])
    assert r.exit_code == 2 and "--max-error applies to a mesh model" in r.output
