"""``fbacodec animate``: the .glb reproduces the deformation engine frame by frame (read back
with an independent glTF evaluator over pygltflib, and with trimesh), PNG outputs, errors."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pygltflib
import pytest
import trimesh
from click.testing import CliRunner

from conftest import needs_realdata
from paths import REALDATA

from fbacodec.cli import cli
from fbacodec.formats import read_animation
from fbacodec.models import synthetic_face
from fbacodec.models.deform import Deformer
from fbacodec.models.exchange.gltf_export import export_glb
from fbacodec.scene.scenejson import scene_to_json

ANGER = REALDATA / "fap" / "xface_anger.fap"
SAD = REALDATA / "bap" / "vreng_epfl_u_sad_v31.bap"


# --- an independent glTF evaluator (the glTF 2.0 rules, not the exporter's code) ---------------

_DT = {5126: np.float32, 5125: np.uint32, 5123: np.uint16, 5121: np.uint8}
_NC = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def _accessor(gl, blob, i):
    a = gl.accessors[i]
    n = _NC[a.type]
    if a.bufferView is not None:
        bv = gl.bufferViews[a.bufferView]
        out = np.frombuffer(blob, _DT[a.componentType], a.count * n,
                            bv.byteOffset + (a.byteOffset or 0)).reshape(a.count, n).astype(float)
    else:
        out = np.zeros((a.count, n))
    if a.sparse is not None:
        s = a.sparse
        bi, bv = gl.bufferViews[s.indices.bufferView], gl.bufferViews[s.values.bufferView]
        idx = np.frombuffer(blob, _DT[s.indices.componentType], s.count, bi.byteOffset)
        assert np.all(np.diff(idx.astype(np.int64)) > 0)            # strictly increasing
        out[idx] = np.frombuffer(blob, np.float32, s.count * n, bv.byteOffset).reshape(-1, n)
    return out


def _quat_matrix(q):
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def evaluate_glb(data: bytes):
    """Per frame: the world positions of every mesh node's triangle corners, {mesh name: (T,
    n*3, 3)}, plus the key times."""
    gl = pygltflib.GLTF2.load_from_bytes(data)
    blob = gl.binary_blob()
    anim = gl.animations[0]
    times = _accessor(gl, blob, anim.samplers[0].input)[:, 0]
    T = len(times)
    trs = {}
    weights = {}
    for ch in anim.channels:
        out = _accessor(gl, blob, anim.samplers[ch.sampler].output)
        if ch.target.path == "weights":
            weights[ch.target.node] = out.reshape(T, -1)
        else:
            trs[(ch.target.node, ch.target.path)] = out
    parent = {c: p for p, n in enumerate(gl.nodes) for c in n.children}

    def local(k, t):
        n = gl.nodes[k]
        tr = trs.get((k, "translation"), [n.translation or [0, 0, 0]] * T)[t]
        q = trs.get((k, "rotation"), [n.rotation or [0, 0, 0, 1]] * T)[t]
        s = trs.get((k, "scale"), [n.scale or [1, 1, 1]] * T)[t]
        m = np.eye(4)
        m[:3, :3] = _quat_matrix(np.asarray(q) / np.linalg.norm(q)) * np.asarray(s)
        m[:3, 3] = tr
        return m

    def world(k, t):
        m = local(k, t)
        while k in parent:
            k = parent[k]
            m = local(k, t) @ m
        return m

    out = {}
    for k, n in enumerate(gl.nodes):
        if n.mesh is None:
            continue
        prim = gl.meshes[n.mesh].primitives[0]
        base = _accessor(gl, blob, prim.attributes.POSITION)
        targets = [_accessor(gl, blob, t["POSITION"] if isinstance(t, dict) else t.POSITION)
                   for t in prim.targets]
        idx = _accessor(gl, blob, prim.indices)[:, 0].astype(np.int64)
        w = weights.get(k, np.zeros((T, len(targets))))
        frames = []
        for t in range(T):
            p = base + sum(w[t, j] * targets[j] for j in range(len(targets)))
            m = world(k, t)
            frames.append((p @ m[:3, :3].T + m[:3, 3])[idx])
        out[gl.nodes[k].name] = np.array(frames)
    return out, times, gl


def _check_glb_against_engine(frames, data, tol):
    got, times, gl = evaluate_glb(data)
    d = frames.deformer
    np.testing.assert_allclose(times, frames.times, rtol=1e-6)
    for i, inst in enumerate(d.instances):
        want = frames.world_points(i)[:, inst.triangles.ravel()]
        np.testing.assert_allclose(got[inst.name], want, atol=tol, rtol=0)
    return gl


def test_glb_reproduces_the_engine_with_morph_targets_and_transforms():
    # synthetic face: FaceDefMesh on 4 meshes, FaceDefTransforms on the head, jaw and eyes
    from fbacodec.animation import Animation, FapTrack
    tr = FapTrack.empty(6)
    tr.mask[:, 2:] = True
    rng = np.random.default_rng(1)
    tr.values[:, 2:] = rng.integers(-400, 400, (6, 66))
    tr.values[:, [22, 23, 24, 25, 47, 48, 49]] = rng.integers(-20000, 20000, (6, 7))
    frames = Deformer(synthetic_face(400)).evaluate(Animation(face=tr))
    gl = _check_glb_against_engine(frames, export_glb(frames), 2e-6)
    assert len(gl.meshes) == 4 and sum(len(m.primitives[0].targets) for m in gl.meshes) > 60


@needs_realdata
def test_anger_on_the_default_face_glb_frame_by_frame(tmp_path):
    out = tmp_path / "anger.glb"
    r = CliRunner().invoke(cli, ["animate", "default-face", str(ANGER), "-o", str(out), "--json"])
    assert r.exit_code == 0, r.output
    report = json.loads(r.stdout)
    assert report["frames"] == 108 and report["duration_s"] == pytest.approx(107 / 25)
    data = out.read_bytes()
    from fbacodec import models
    model = models.default_model("default-face")[0] if hasattr(models, "default_model") \
        else synthetic_face(3000)
    frames = Deformer(model).evaluate(read_animation(ANGER))
    gl = _check_glb_against_engine(frames, data, 2e-6)
    inp = gl.accessors[gl.animations[0].samplers[0].input]
    assert inp.count == 108 and inp.max[0] == pytest.approx(107 / 25)
    scene = trimesh.load(out)
    assert len(scene.geometry) == len(frames.deformer.instances)


@needs_realdata
def test_sad_on_the_default_body_glb(tmp_path):
    out = tmp_path / "sad.glb"
    r = CliRunner().invoke(cli, ["animate", "default-body", str(SAD), "-o", str(out)])
    assert r.exit_code == 0, r.output
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        anim = read_animation(SAD)
    from fbacodec import models
    if not hasattr(models, "default_model"):
        pytest.skip("no default body in this build")
    frames = Deformer(models.default_model("default-body")[0]).evaluate(anim)
    gl = _check_glb_against_engine(frames, out.read_bytes(), 1e-5)
    inp = gl.accessors[gl.animations[0].samplers[0].input]
    assert inp.count == 194 and inp.max[0] == pytest.approx(193 / 30)
    rot = [c for c in gl.animations[0].channels if c.target.path == "rotation"]
    assert len(rot) >= 10                       # the joints are node animations
    assert len(trimesh.load(out).geometry) == len(frames.deformer.instances)


def _fap_file(tmp_path, values: dict[int, list[int]]):
    from fbacodec.animation import FapTrack
    from fbacodec.formats import write_fap
    n = len(next(iter(values.values())))
    tr = FapTrack.empty(n)
    for k, v in values.items():
        tr.mask[:, k - 1] = True
        tr.values[:, k - 1] = v
    p = tmp_path / "t.fap"
    p.write_text(write_fap(tr, "2.1"))
    return p


def test_png_contact_sheet_and_frame_folder(tmp_path):
    fap = _fap_file(tmp_path, {3: [0, 300, 600], 48: [0, 5000, 10000]})
    sheet = tmp_path / "sheet.png"
    r = CliRunner().invoke(cli, ["animate", "synthetic-face", str(fap), "-o", str(sheet),
                                 "--size", "64x80", "-q"])
    assert r.exit_code == 0, r.output
    from PIL import Image
    img = Image.open(sheet)
    assert img.size[0] > 3 * 64 and img.size[1] > 80
    folder = tmp_path / "frames"
    r = CliRunner().invoke(cli, ["animate", "synthetic-face", str(fap), "-o", str(folder),
                                 "--size", "64x80", "-q"])
    assert r.exit_code == 0, r.output
    names = sorted(p.name for p in folder.iterdir())
    assert names == ["frame_00000.png", "frame_00001.png", "frame_00002.png"]
    a, b = (np.asarray(Image.open(folder / n)) for n in names[:2])
    assert a.shape == (80, 64, 3) and not np.array_equal(a, b)    # the jaw moved


def test_render_is_deterministic_and_draws_the_model():
    from fbacodec.models.render import render_frames
    d = Deformer(synthetic_face(400))
    frames = d.neutral()
    a = render_frames(frames, width=60, height=70)[0]
    b = render_frames(frames, width=60, height=70)[0]
    assert np.array_equal(a, b)
    skin = np.abs(a.astype(int) - np.array([224, 184, 160])).sum(axis=2) < 120
    assert 0.2 < skin.mean() < 0.9                   # a head fills a good part of the frame


def test_bad_model_one_error_line_no_output(tmp_path):
    stream = synthetic_face(200)
    from fbacodec.models.fdp import scene_root, walk
    fdm = next(n for n in walk(scene_root(stream)) if n.type == "FaceDefMesh")
    fdm.fields["intervalBorders"] = [-5, 3, 10]                  # no 0 with 2 intervals
    model = tmp_path / "bad.json"
    model.write_text(json.dumps(scene_to_json(stream)))
    fap = _fap_file(tmp_path, {3: [0, 100]})
    out = tmp_path / "x.glb"
    r = CliRunner().invoke(cli, ["animate", str(model), str(fap), "-o", str(out)])
    assert r.exit_code == 1
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fbacodec: error: FaceDefTables(fapID")
    assert "intervalBorders" in lines[0] and "no border 0" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.json", "t.fap"]   # no output


def test_wrong_inputs_and_outputs(tmp_path):
    fap = _fap_file(tmp_path, {3: [0, 100]})
    r = CliRunner().invoke(cli, ["animate", str(fap), str(fap), "-o", str(tmp_path / "x.glb")])
    assert r.exit_code == 1 and "not a model" in r.stderr
    model = tmp_path / "m.json"
    model.write_text(json.dumps(scene_to_json(synthetic_face(100))))
    r = CliRunner().invoke(cli, ["animate", str(model), str(model), "-o", str(tmp_path / "x.glb")])
    assert r.exit_code == 1 and "not an animation" in r.stderr
    r = CliRunner().invoke(cli, ["animate", str(model), str(fap), "-o", str(tmp_path / "x.obj")])
    assert r.exit_code == 2
    r = CliRunner().invoke(cli, ["animate", str(model), str(fap), "-o", str(fap), "--format",
                                 "glb"])
    assert r.exit_code == 1 and fap.read_text().startswith("2.1")   # never onto an input
