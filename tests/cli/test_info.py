"""``fbacodec info``: the kind is told from the content (files are renamed to defeat the
extension), and the numbers are the file's own."""

from __future__ import annotations

import json
import shutil

import pytest
from click.testing import CliRunner

from conftest import needs_gpac, needs_realdata
from paths import GPAC, REALDATA

from fbacodec.cli import cli
from fbacodec.models.synthetic import synthetic_face
from fbacodec.scene.files import save_scene

pytestmark = pytest.mark.filterwarnings("ignore::fbacodec.errors.FormatWarning")
ANGER = REALDATA / "fap" / "xface_anger.fap"
SAD = REALDATA / "bap" / "vreng_epfl_u_sad_v31.bap"


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def info(path):
    res = run("info", path, "--json")
    assert res.exit_code == 0, res.stderr
    return json.loads(res.stdout)


@needs_realdata
def test_animation_kinds_from_content(tmp_path):
    fap = tmp_path / "anger.txt"
    shutil.copy(ANGER, fap)
    d = info(fap)
    assert (d["kind"], d["tracks"]["face"]["frames"], d["tracks"]["face"]["frame_rate"]) == (
        "fap", 108, 25.0)
    bap = tmp_path / "sad.dat"
    shutil.copy(SAD, bap)
    d = info(bap)
    assert d["kind"] == "bap" and d["tracks"]["body"]["frames"] == 194
    assert d["tracks"]["body"]["duration_s"] == pytest.approx(194 / 30)
    fba = tmp_path / "anger.bin"
    assert run("encode", ANGER, "-o", tmp_path / "a.fba", "--fap-quant", "3",
               "--intra-period", "50").exit_code == 0
    shutil.copy(tmp_path / "a.fba", fba)
    d = info(fba)
    assert d["kind"] == "fba" and d["frames"] == 108 and d["frame_rate"] == 25.0
    assert d["quantisers"]["fap_quant"] == [3] and d["intra_planes"] >= 3
    assert d["bytes"] == fba.stat().st_size and d["parts"] == ["face"]
    js = tmp_path / "a.data"
    assert run("decode", tmp_path / "a.fba", "-o", tmp_path / "a.json").exit_code == 0
    shutil.copy(tmp_path / "a.json", js)
    assert info(js)["kind"] == "frames"


@needs_gpac
def test_scene_kinds(tmp_path):
    d = info(GPAC / "fba_body.nhnt")
    assert (d["kind"], d["access_units"], d["au_bytes"], d["dsi_hex"]) == (
        "nhnt", 3, [166, 7, 32], "1820")
    assert d["config"]["nodeIDbits"] == 3 and d["duration_s"] == 2.0
    assert {"Body", "BDP", "BAP", "BodyDefTable"} <= set(d["nodes"])
    bt = tmp_path / "scene.txt"
    bt.write_text("Group { children [ Face { fap FAP {} } ] }\n")
    d = info(bt)
    assert d["kind"] == "bt" and d["config"] is None and d["nodes"] == {"FAP": 1, "Face": 1,
                                                                          "Group": 1}
    bifs = tmp_path / "s.bifs"
    assert run("encode", GPAC / "fba_body.bt", "-o", bifs).exit_code == 0
    shutil.copy(bifs, tmp_path / "s.x")
    d = info(tmp_path / "s.x")
    assert d["kind"] == "bifs" and d["oti"] == 1 and d["access_units"] == 3
    d = info(GPAC / "qp_normals.mp4")
    assert d["kind"] == "mp4" and [t["role"] for t in d["tracks"]] == ["scene"]
    assert d["tracks"][0]["dsi_hex"] == "0820" and d["iod"]["es_id_incs"] == [1]


@needs_realdata
def test_mp4_with_animation(tmp_path):
    bt = tmp_path / "face.bt"
    save_scene(synthetic_face(100), None, bt)
    mp4 = tmp_path / "f.mp4"
    assert run("encode", bt, "--animation", ANGER, "-o", mp4).exit_code == 0
    shutil.copy(mp4, tmp_path / "f.bin")
    d = info(tmp_path / "f.bin")
    assert d["kind"] == "mp4"
    assert [(t["track_id"], t["role"]) for t in d["tracks"]] == [
        (1, "scene"), (2, "object descriptors"), (3, "animation")]
    (a,) = d["animations"]
    assert (a["frames"], a["frame_rate"], a["duration_s"]) == (108, 25.0, 4.32)
    assert list(a["animated_nodes"].values()) == ["face"]
    assert "AnimationStream" in d["scene"]["nodes"]
    text = run("info", mp4)
    assert text.exit_code == 0 and "role: animation" in text.stdout


def test_unknown_content_is_one_error_line(tmp_path):
    p = tmp_path / "x.fba"
    p.write_bytes(bytes(range(256)) * 3)
    res = run("info", p)
    assert res.exit_code == 1
    (line,) = res.stderr.splitlines()
    assert line.startswith("fbacodec: error: ") and "no format recognises" in line
