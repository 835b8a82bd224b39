"""Scene + animation MP4 files, end to end (issue 8): the file fbacodec writes from a model and
real frames, read back box by box and decoded back to the same scene and frames; the CLI on
MP4 (encode/decode/stats/--plot), stats summing to the file for every shared file, bad input.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from conftest import needs_gpac, needs_realdata
from fba_checks import bap_steps, check_track, fap_steps
from paths import GPAC, GPAC_SUITE, REALDATA

from fbacodec.animation import Animation
from fbacodec.cli import cli
from fbacodec.containers.mp4 import read_mp4
from fbacodec.containers.mp4.boxes import parse_boxes
from fbacodec.containers.mp4.descriptors import parse_od_commands
from fbacodec.containers.mp4.movie import animated_scene_files, load_mp4
from fbacodec.containers.mp4.stats import mp4_stats
from fbacodec.fba import FbaEncoderOptions, decode_fba
from fbacodec.formats import decode_text
from fbacodec.formats.bapfile import parse_bap
from fbacodec.formats.fapfile import parse_fap
from fbacodec.models.synthetic import synthetic_body, synthetic_face
from fbacodec.scene.compare import diff
from fbacodec.scene.files import Scene, save_scene

pytestmark = pytest.mark.filterwarnings("ignore::fbacodec.errors.FormatWarning")
ANGER = REALDATA / "fap" / "xface_anger.fap"
SAD = REALDATA / "bap" / "vreng_epfl_u_sad_v31.bap"


def _scene(stream):
    return Scene(stream, None, {"kind": "scene", "source": "model", "names": {}})


def _tree(data):
    def walk(bs):
        return [(b.type, walk(b.children)) if b.children else b.type for b in bs]
    return walk(parse_boxes(data))


def _payload(b):
    return b.payload


@needs_realdata
@pytest.mark.parametrize("kind", ["face", "body"])
def test_model_and_real_frames_make_an_mp4_that_decodes_back(kind):
    if kind == "face":
        model = synthetic_face(400)
        track = parse_fap(decode_text(ANGER.read_bytes()), "anger")
        anim, opts = Animation(face=track), FbaEncoderOptions(fap_quant=2, intra_period=25,
                                                              ranges="default", skip=False)
    else:
        model = synthetic_body()
        track = parse_bap(decode_text(SAD.read_bytes()), "sad")
        anim, opts = Animation(body=track), FbaEncoderOptions(bap_quant=3, intra_period=30,
                                                              ranges="default", skip=False)
    files, report = animated_scene_files(_scene(model), anim, "x.mp4", fba_options=opts,
                                         creation_time=3879914279)
    (path, data), = files
    # --- the structure, box by box (mp4.md §1-3) ---
    assert _tree(data) == [
        "ftyp",
        ("moov", ["mvhd", "iods",
                  ("trak", ["tkhd", ("mdia", ["mdhd", "hdlr", ("minf", [
                      "nmhd", ("dinf", ["dref"]),
                      ("stbl", ["stsd", "stts", "stsc", "stsz", "stco"])])])]),
                  ("trak", ["tkhd", ("tref", ["mpod"]), ("mdia", ["mdhd", "hdlr", ("minf", [
                      "nmhd", ("dinf", ["dref"]),
                      ("stbl", ["stsd", "stts", "stsc", "stsz", "stco"])])])]),
                  ("trak", ["tkhd", ("mdia", ["mdhd", "hdlr", ("minf", [
                      "nmhd", ("dinf", ["dref"]),
                      ("stbl", ["stsd", "stts", "stss", "stsc", "stsz", "stco"])])])])]),
        "mdat", "free"]
    f = read_mp4(data)
    assert (f.major_brand, f.compatible_brands, f.timescale) == ("mp42", ["isom", "mp42", "mp41"],
                                                                 600)
    assert f.iod.es_id_incs == [1, 2] and f.iod.od_profile == 0x01
    scene_t, od_t, anim_t = f.tracks
    assert [t.track_id for t in f.tracks] == [1, 2, 3] and f.next_track_id == 4
    assert (scene_t.handler, od_t.handler, anim_t.handler) == ("sdsm", "odsm", "sdsm")
    assert (scene_t.stream_type, od_t.stream_type, anim_t.stream_type) == (3, 1, 3)
    assert od_t.tref == {"mpod": [3]} and od_t.dsi is None
    assert od_t.samples[0].data == bytes.fromhex("010811060" "29f0f020001")
    (cmd,) = parse_od_commands(od_t.samples[0].data)
    assert cmd.ods[0].od_id == 10 and cmd.ods[0].es_id_refs == [1]
    fps = track.frame_rate
    assert anim_t.timescale == int(fps)
    assert [s.time for s in anim_t.samples] == list(range(track.nframes))
    # stts (count n-1, delta 1), (1, delta 0); mdhd duration = last DTS; tkhd in movie ticks
    stbl = anim_t.box.find("mdia", "minf", "stbl")
    assert stbl.find("stts").payload[4:] == struct.pack(">IIIII", 2, track.nframes - 1, 1, 1, 0)
    assert anim_t.duration == track.nframes - 1
    dec_cfg = anim_t.dec_config
    assert (dec_cfg.object_type_indication, dec_cfg.buffer_size_db) == (
        1, max(len(s.data) for s in anim_t.samples))
    # --- decoded back: the same scene (with its AnimationStream) and the same frames ---
    movie = load_mp4(data)
    node_id = report["animated_nodes"]
    (nid, k), = node_id.items()
    assert k == kind
    # the written scene is the model + an ID for the animated node + AnimationStream od:10
    from fbacodec.containers.mp4.movie import animated_scene
    expect, _ = animated_scene(model, anim)
    assert diff(expect, movie.scene.stream, config=False, names=False) is None  # names: no -def
    sync = [s.is_rap for s in anim_t.samples]
    assert sync == [f_["is_intra"] for f_ in movie.animations[0][1].frames]
    # every intra frame (periodic, and forced where a BAP wraps) carries all its tables here
    assert sum(sync) >= -(-track.nframes // opts.intra_period)
    got = movie.animation()
    if kind == "face":
        check_track(track, got.face, fap_steps(2), ve_quant=2)
    else:
        check_track(track, got.body, bap_steps(3))
    # the same frames as the FBA stream made with the same options
    from fbacodec.fba import encode_fba
    ref = decode_fba(encode_fba(anim, opts).data).animation
    assert (got.face.equals(ref.face) if kind == "face" else got.body.equals(ref.body))


@needs_gpac
def test_scene_only_mp4_of_a_bt_equals_mp4box_through_the_cli(tmp_path):
    out = tmp_path / "noqp.mp4"
    res = CliRunner().invoke(cli, ["encode", str(GPAC / "fba_face_noqp.bt"), "-o", str(out),
                                   "--gpac-compat"], catch_exceptions=False)
    assert res.exit_code == 0, res.stderr
    ours, theirs = out.read_bytes(), (GPAC / "fba_face_noqp.mp4").read_bytes()
    a, b = struct.pack(">I", read_mp4(ours).creation_time), \
        struct.pack(">I", read_mp4(theirs).creation_time)
    assert ours.replace(a, b) == theirs


def test_gpac_compat_pixel_metric_for_a_scene_without_bifsconfig(tmp_path):
    bt = tmp_path / "f.bt"
    bt.write_text("Group { children [ Face { fap FAP {} } ] }\n")
    for flag, dsi in (([], "0820"), (["--gpac-compat"], "0830")):
        out = tmp_path / f"f{len(flag)}.mp4"
        res = CliRunner().invoke(cli, ["encode", str(bt), "-o", str(out), *flag],
                                 catch_exceptions=False)
        assert res.exit_code == 0, res.stderr
        assert read_mp4(out.read_bytes()).track(1).dsi.hex() == dsi


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def assert_bad(res, *outputs, contains=None):
    assert res.exit_code == 1, (res.exit_code, res.stderr, res.stdout)
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("fbacodec: error: "), res.stderr
    assert "Traceback" not in res.stderr + res.stdout
    if contains:
        assert contains in lines[0], lines[0]
    for o in outputs:
        assert not Path(o).exists()
        assert not list(Path(o).parent.glob(f".{Path(o).name}.*"))
    return lines[0]


@needs_realdata
def test_cli_scene_and_animation_round_trip(tmp_path):
    face_bt = tmp_path / "face.bt"
    save_scene(synthetic_face(300), None, face_bt)
    mp4 = tmp_path / "face.mp4"
    res = run("encode", face_bt, "--animation", ANGER, "--intra-period", "25", "-o", mp4,
              "--json")
    assert res.exit_code == 0, res.stderr
    rep = json.loads(res.stdout)
    assert rep["animation"]["frames"] == 108 and rep["output"] == [str(mp4)]
    for out in ("a.fap", "a.json"):
        args = ["decode", mp4, "-o", tmp_path / out] + (["--frames"] if out == "a.json" else [])
        assert run(*args).exit_code == 0
    from fbacodec.formats import read_fap, read_frames_json
    fap = read_fap(tmp_path / "a.fap")
    assert fap.nframes == 108
    assert read_frames_json(tmp_path / "a.json").face.equals(fap)
    # the scene alone
    assert run("decode", mp4, "-o", tmp_path / "s.bt").exit_code == 0
    assert "AnimationStream" in (tmp_path / "s.bt").read_text()
    # NHNT and .bifs pairs
    assert run("encode", face_bt, "--animation", ANGER, "-o", tmp_path / "p.nhnt").exit_code == 0
    assert sorted(p.name for p in tmp_path.glob("p*")) == [
        "p-anim.info", "p-anim.media", "p-anim.nhnt", "p.info", "p.media", "p.nhnt"]
    assert (tmp_path / "p-anim.info").read_bytes() == bytes.fromhex("201a00")
    # stats: every grouping sums to the file; the plot is a real picture
    res = run("stats", mp4, "--json", "--plot", tmp_path / "s.png")
    assert res.exit_code == 0, res.stderr
    st = json.loads(res.stdout)
    assert st["total_bits"] == 8 * mp4.stat().st_size
    for g in ("by_kind", "by_track", "by_box"):
        assert sum(st[g].values()) == st["total_bits"], g
    anim = next(t for t in st["tracks"] if t["role"] == "animation")["stats"]
    for g in ("by_part", "by_node"):
        assert sum(anim[g].values()) == anim["total_bits"] == sum(
            f["bits"] for f in anim["per_frame"])
    _check_png(tmp_path / "s.png")


def _check_png(path, min_w=800, min_h=500):
    import matplotlib.image as mpimg
    img = mpimg.imread(path)
    h, w = img.shape[:2]
    assert w >= min_w and h >= min_h, (w, h)
    rgb = img[..., :3]
    non_white = (rgb < 0.95).any(axis=2).mean()
    assert 0.02 < non_white < 0.9, non_white           # drawn on, not blank, not a black box
    assert len(np.unique(rgb.reshape(-1, 3), axis=0)) > 8  # several colours: bars, text, marks


@needs_realdata
def test_plots_of_every_kind(tmp_path):
    fba = tmp_path / "a.fba"
    assert run("encode", ANGER, "-o", fba).exit_code == 0
    for src, png in ((fba, "fba.png"), (GPAC / "fba_face_noqp.nhnt", "nhnt.png"),
                     (GPAC / "fba_body.bt", "bt.png"), (GPAC / "qp_normals.mp4", "mp4.png")):
        if not Path(src).exists():
            continue
        res = run("stats", src, "--plot", tmp_path / png)
        assert res.exit_code == 0, (src, res.stderr)
        _check_png(tmp_path / png)


def _shared_mp4s():
    out = sorted(GPAC.glob("*.mp4")) if GPAC.is_dir() else []
    return out + (sorted(GPAC_SUITE.glob("*.mp4")) if GPAC_SUITE.is_dir() else [])


@pytest.mark.skipif(not _shared_mp4s(), reason="no shared MP4 files")
def test_stats_of_every_shared_mp4_sum_to_the_file():
    from fbacodec.errors import FbaCodecError
    done = refused = 0
    for p in _shared_mp4s():
        data = p.read_bytes()
        try:
            st = mp4_stats(data, p.name)
        except FbaCodecError:           # the scene codec refuses the scene track's nodes
            refused += 1
            continue
        assert st["total_bits"] == 8 * len(data)
        for g in ("by_kind", "by_track", "by_box"):
            assert sum(st[g].values()) == st["total_bits"], (p.name, g)
        assert all(v >= 0 for g in ("by_kind", "by_track", "by_box") for v in st[g].values())
        done += 1
    print(f"\nMP4 stats: {done} files sum exactly, {refused} refused by the scene codec")
    assert done >= 5


@needs_realdata
def test_stats_of_every_shared_real_file(tmp_path):
    from fbacodec.fba.stats import fba_stats
    files = sorted((REALDATA / "fap").glob("*.fap")) + sorted((REALDATA / "bap").glob("*.bap"))
    for src in files:
        out = tmp_path / (src.stem + ".fba")
        assert run("encode", src, "-o", out).exit_code == 0, src
        st = fba_stats(out.read_bytes())
        for g in ("by_kind", "by_plane_type", "by_stream", "by_group"):
            assert sum(st[g].values()) == st["total_bits"] == 8 * out.stat().st_size, (src, g)


@needs_realdata
def test_bad_inputs(tmp_path):
    face_bt = tmp_path / "face.bt"
    save_scene(synthetic_face(100), None, face_bt)
    good = tmp_path / "good.mp4"
    assert run("encode", face_bt, "--animation", ANGER, "-o", good).exit_code == 0
    data = good.read_bytes()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(data[:len(data) // 2])
    out = tmp_path / "o.json"
    assert_bad(run("decode", cut, "-o", out), out, contains="MP4 file")
    past = tmp_path / "past.mp4"
    past.write_bytes(data[:-10] + bytes(10))
    big = bytearray(data)
    big[data.index(b"free") - 4:data.index(b"free")] = struct.pack(">I", 5000)
    past.write_bytes(bytes(big))
    assert_bad(run("decode", past, "-o", out), out, contains="runs past the end of the file")
    # esds without BIFSConfig: drop the DSI of the scene track (05 02 xx xx) and fix sizes
    from fbacodec.containers.mp4 import TrackSpec, write_mp4
    from fbacodec.containers.mp4.descriptors import InitialObjectDescriptor
    f = read_mp4(data)
    nodsi = tmp_path / "nodsi.mp4"
    nodsi.write_bytes(write_mp4([TrackSpec(1, f.track(1).stream, write_dsi=False)],
                                InitialObjectDescriptor(es_id_incs=[1]), creation_time=0))
    assert_bad(run("decode", nodsi, "-o", out), out, contains="no DecoderSpecificInfo")
    # no BIFS track at all
    nobifs = tmp_path / "nobifs.mp4"
    nobifs.write_bytes(write_mp4([TrackSpec(2, f.track(2).stream, "odsm", stream_type=1)],
                                 None, creation_time=0))
    assert_bad(run("decode", nobifs, "-o", out), out, contains="no BIFS scene track")
    # a BIFS-Anim frame for a node the scene lacks: the anim config names node 7
    from fbacodec.containers.mp4.scene import scene_mp4
    from fbacodec.containers.stream import EncodedStream
    a = f.track(3).stream
    from fbacodec.bifsanim import AnimConfig, anim_config_bytes
    bad_anim = EncodedStream(a.oti, anim_config_bytes(AnimConfig([7], 4)), a.timescale,
                             a.samples)
    lack = tmp_path / "lack.mp4"
    lack.write_bytes(scene_mp4(f.track(1).stream, animation=bad_anim, creation_time=0))
    fap = tmp_path / "o.fap"
    assert_bad(run("decode", lack, "-o", fap), fap, contains="which the scene does not define")
    # a model without a Face node cannot take FAPs
    body_bt = tmp_path / "body.bt"
    save_scene(synthetic_body(), None, body_bt)
    o = tmp_path / "b.mp4"
    assert_bad(run("encode", body_bt, "--animation", ANGER, "-o", o), o,
               contains="no Face node")
    # --animation with frames as INPUT, --carriage without a scene
    res = run("encode", ANGER, "--carriage", "bifs-anim", "-o", tmp_path / "z.fba")
    assert res.exit_code == 2 and "--carriage does not apply" in res.stderr


@needs_realdata
def test_stats_compare_fba_and_mp4_side_by_side(tmp_path):
    bt = tmp_path / "face.bt"
    save_scene(synthetic_face(100), None, bt)
    fba, mp4, mp4q = tmp_path / "a.fba", tmp_path / "a.mp4", tmp_path / "q.mp4"
    assert run("encode", ANGER, "-o", fba, "--fap-quant", "2").exit_code == 0
    assert run("encode", bt, "--animation", ANGER, "-o", mp4, "--fap-quant", "2").exit_code == 0
    assert run("encode", bt, "--animation", ANGER, "-o", mp4q, "--fap-quant", "9").exit_code == 0
    res = run("stats", "--compare", fba, mp4, "--source", ANGER, "--json")
    assert res.exit_code == 0, res.stderr
    a, b = json.loads(res.stdout)["compare"]
    assert (a["kind"], b["kind"], a["frames"], b["frames"]) == ("fba", "mp4", 108, 108)
    # the same frames, so the same reconstruction error; BIFS-Anim adds its framing
    assert a["error"] == b["error"] and a["error"]["face"]["max_abs"] > 0
    assert b["animation_bytes"] > a["bytes"] - 8
    res = run("stats", "--compare", mp4, mp4q, "--source", ANGER, "--json")
    lo, hi = json.loads(res.stdout)["compare"]
    assert hi["kbit_per_s"] < lo["kbit_per_s"]
    assert hi["error"]["face"]["rms"] > lo["error"]["face"]["rms"]
    text = run("stats", "--compare", fba, mp4)
    assert text.exit_code == 0 and "kbit_per_s" in text.stdout
    assert run("stats", fba, "--source", ANGER).exit_code == 2


@needs_realdata
def test_cli_body_model_with_bap_frames(tmp_path):
    body_bt = tmp_path / "body.bt"
    save_scene(synthetic_body(), None, body_bt)
    mp4 = tmp_path / "body.mp4"
    res = run("encode", body_bt, "--animation", SAD, "--bap-quant", "2", "-o", mp4)
    assert res.exit_code == 0, res.stderr
    assert run("decode", mp4, "-o", tmp_path / "b.bap").exit_code == 0
    from fbacodec.formats import read_bap
    src = parse_bap(decode_text(SAD.read_bytes()), "sad")
    check_track(src, read_bap(tmp_path / "b.bap"), bap_steps(2))
    # a face file asked of a body-only stream: one clear error, no output
    assert_bad(run("decode", mp4, "-o", tmp_path / "b.fap"), tmp_path / "b.fap",
               contains="no face")


@needs_realdata
def test_cli_default_model_with_frames(tmp_path):
    mp4 = tmp_path / "d.mp4"
    res = run("encode", "default", "--animation", ANGER, "-o", mp4)
    assert res.exit_code == 0, res.stderr
    movie = load_mp4(mp4.read_bytes())
    (t, dec), = movie.animations
    assert list(dec.kinds.values()) == ["face"]
    check_track(parse_fap(decode_text(ANGER.read_bytes()), "a"), movie.animation().face,
                fap_steps(1), ve_quant=1)
