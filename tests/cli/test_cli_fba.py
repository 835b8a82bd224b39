"""The fbacodec command line on FBA animation: encode / decode / stats / demo.

Runs the CLI in-process with click's CliRunner (stderr kept apart from stdout) and once as a real
process (``python -m fbacodec``).  Real files come from ../shared/realdata (skipped if absent).
Reconstruction is checked with the FBA stream tests' own checker (tests/fba_checks.py).
"""

from __future__ import annotations

from paths import TESTVECTORS
from vectors import load_manifest
import json
import random
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import pytest
from click.testing import CliRunner

from fba_checks import REALDATA, bap_steps, check_track, fap_steps
from fbacodec.cli import cli
from fbacodec.fba import decode_fba
from fbacodec.formats import read_bap, read_fap, read_frames_json

FAP_FILES = sorted((REALDATA / "fap").glob("*.fap")) if (REALDATA / "fap").is_dir() else []
BAP_FILES = sorted((REALDATA / "bap").glob("*.bap")) if (REALDATA / "bap").is_dir() else []
needs_realdata = pytest.mark.skipif(not FAP_FILES or not BAP_FILES,
                                    reason=f"shared real data not found at {REALDATA}")
ANGER = REALDATA / "fap" / "xface_anger.fap"
# the readers' warnings when the tests read sources directly (the CLI's are tested on their own)
pytestmark = pytest.mark.filterwarnings("ignore::fbacodec.errors.FormatWarning")


def run(*args, input=None):
    return CliRunner().invoke(cli, [str(a) for a in args], input=input, catch_exceptions=False)


def assert_ok(res):
    assert res.exit_code == 0, (res.exit_code, res.stderr, res.stdout)
    return res


def assert_bad_input(res, *outputs, contains=None):
    """Exit 1, exactly one line on stderr, ``fbacodec: error: ...``, no traceback, no output."""
    assert res.exit_code == 1, (res.exit_code, res.stderr, res.stdout)
    lines = res.stderr.splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("fbacodec: error: "), lines[0]
    assert "Traceback" not in res.stderr + res.stdout
    if contains:
        assert contains in lines[0], lines[0]
    for out in outputs:
        assert not Path(out).exists(), out
        # nor a leftover temporary file beside it
        assert not list(Path(out).parent.glob(f".{Path(out).name}.*")), out
    return lines[0]


@pytest.fixture(scope="module")
def anger_fba(tmp_path_factory):
    if not ANGER.exists():
        pytest.skip(f"{ANGER} not found")
    out = tmp_path_factory.mktemp("anger") / "anger.fba"
    assert_ok(run("encode", ANGER, "-o", out))
    return out


# --- real files: encode and decode from the CLI --------------------------------------------------

@needs_realdata
@pytest.mark.parametrize("path", FAP_FILES + BAP_FILES, ids=lambda p: p.name)
def test_real_file_round_trip(path, tmp_path):
    fba = tmp_path / "x.fba"
    res = assert_ok(run("encode", path, "-o", fba))
    assert fba.stat().st_size > 0
    assert "Traceback" not in res.stderr
    is_face = path.suffix == ".fap"
    out = tmp_path / ("out.fap" if is_face else "out.bap")
    assert_ok(run("decode", fba, "-o", out))
    src = read_fap(path) if is_face else read_bap(path)
    dec = read_fap(out) if is_face else read_bap(out)
    if is_face:
        check_track(src, dec, fap_steps(1), ve_quant=1)
    else:
        check_track(src, dec, bap_steps(1))
    # the JSON output decodes to the same frames
    js = tmp_path / "out.json"
    assert_ok(run("decode", fba, "-o", js))
    anim = read_frames_json(js)
    assert (anim.face if is_face else anim.body).equals(dec)


@needs_realdata
@pytest.mark.parametrize("q", [2, 8])
def test_quantiser_options_reach_the_stream(q, tmp_path):
    fba = tmp_path / "q.fba"
    assert_ok(run("encode", ANGER, "-o", fba, "--fap-quant", q))
    dec = decode_fba(fba.read_bytes())
    assert {p.fap_quant for p in dec.planes if p.is_intra} == {q}
    check_track(read_fap(ANGER), dec.animation.face, fap_steps(q), ve_quant=q)
    bap = REALDATA / "bap" / "vreng_epfl_u_sad_v31.bap"
    assert_ok(run("encode", bap, "-o", fba, "--bap-quant", q, "--bap-steps", "standard"))
    out = tmp_path / "q.bap"
    assert_ok(run("decode", fba, "-o", out, "--bap-steps", "standard"))
    check_track(read_bap(bap), read_bap(out), bap_steps(q, "standard"))


@needs_realdata
def test_encoder_choices_from_the_cli(tmp_path, anger_fba):
    def stats_of(*opts):
        out = tmp_path / "o.fba"
        assert_ok(run("encode", ANGER, "-o", out, *opts))
        return json.loads(assert_ok(run("stats", out, "--json")).stdout)

    base = json.loads(assert_ok(run("stats", anger_fba, "--json")).stdout)
    assert base["intra_planes"] == 1
    periodic = stats_of("--intra-period", "10")
    assert periodic["intra_planes"] >= 11
    assert periodic["total_bits"] > base["total_bits"]
    naive = stats_of("--ranges", "default", "--no-skip")
    assert naive["total_bits"] > base["total_bits"] and naive["skipped_frames"] == 0
    # at fap_quant 4 some frames of anger quantise to the previous reconstruction: skipped
    coarse = stats_of("--fap-quant", "4")
    assert coarse["skipped_frames"] > 0
    assert coarse["coded_planes"] + coarse["skipped_frames"] == 108
    assert stats_of("--fap-quant", "4", "--no-skip")["skipped_frames"] == 0
    sc = stats_of("--intra-period", "50", "--plane-start-codes")
    assert sc["container"]["plane_start_codes"] >= 32 * (sc["intra_planes"] - 1) > 0


@needs_realdata
def test_kbps_target_reports_what_it_got(tmp_path):
    out = tmp_path / "k.fba"
    res = assert_ok(run("encode", ANGER, "-o", out, "--kbps", "3"))
    line = res.stderr.strip()
    assert line.startswith("fbacodec: target 3 kbit/s, got ") and "fap_quant" in line
    res = assert_ok(run("encode", ANGER, "-o", out, "--kbps", "3", "--json"))
    rep = json.loads(res.stdout)
    assert rep["kbps_target"] == 3 and rep["kbps"] <= 3 and rep["kbps_met"] is True
    assert rep["bytes"] == out.stat().st_size
    st = json.loads(assert_ok(run("stats", out, "--json")).stdout)
    assert st["kbit_per_s"] == pytest.approx(rep["kbps"])
    # the quantisers the stream carries are those the encoder reports having chosen
    assert [q["fap_quant"] for q in st["quantisers"]] == [q[1] for q in rep["quantisers"]][:1]
    res = assert_ok(run("encode", ANGER, "-o", out, "--kbps", "3", "--intra-period", "30",
                        "--json"))
    chosen = [(f, fq) for f, fq, _ in json.loads(res.stdout)["quantisers"]]
    st = json.loads(assert_ok(run("stats", out, "--json")).stdout)
    collapsed = [c for i, c in enumerate(chosen) if i == 0 or c[1] != chosen[i - 1][1]]
    assert [(q["frame"], q["fap_quant"]) for q in st["quantisers"]] == collapsed
    assert len(st["quantisers"]) >= 2       # different periods, different quantisers


# --- stats ----------------------------------------------------------------------------------------

@needs_realdata
def test_stats_json_groups_sum_to_the_file_size(anger_fba):
    st = json.loads(assert_ok(run("stats", anger_fba, "--json")).stdout)
    size_bits = 8 * anger_fba.stat().st_size
    assert st["total_bits"] == size_bits
    for g in ("by_kind", "by_plane_type", "by_stream", "by_group"):
        assert sum(st[g].values()) == size_bits, g
        assert "unaccounted" not in st[g], g
    assert set(st["by_kind"]) == {"container", "header", "data", "stuffing"}
    assert st["frames"] == 108 and st["frame_rate"] == 25
    assert st["duration_s"] == pytest.approx(108 / 25)
    assert st["kbit_per_s"] == pytest.approx(size_bits / (108 / 25) / 1000)
    assert st["face"]["count"] == 48 and st["body"] is None
    assert st["coded_planes"] + st["skipped_frames"] == 108
    b = st["bits_per_plane"]
    assert b["min"] <= b["median"] <= b["max"] == max(p["bits"] for p in st["planes"])
    assert sum(p["bits"] for p in st["planes"]) + sum(st["container"].values()) == size_bits


@needs_realdata
def test_stats_text_table(anger_fba):
    text = assert_ok(run("stats", anger_fba)).stdout
    assert "108 (" in text and "25 fps" in text and "kbit/s" in text
    assert "FAP group 2 (jaw, chin, inner lip, lip corners)" in text
    assert "intra planes" in text and "inter planes" in text
    total = [ln for ln in text.splitlines() if ln.startswith("total")][0].split()
    assert int(total[1]) == 8 * anger_fba.stat().st_size


def _png_size(data: bytes):
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    length, kind = struct.unpack(">I4s", data[8:16])
    assert kind == b"IHDR" and length == 13
    crc = struct.unpack(">I", data[16 + length:20 + length])[0]
    assert crc == zlib.crc32(data[12:16 + length])
    assert data.endswith(b"IEND\xaeB`\x82")
    return struct.unpack(">II", data[16:24])


@needs_realdata
def test_stats_plot_writes_a_png(anger_fba, tmp_path):
    png = tmp_path / "bits.png"
    res = assert_ok(run("stats", anger_fba, "--plot", png))
    assert "kbit/s" in res.stdout
    w, h = _png_size(png.read_bytes())
    assert (w, h) == (900, 640)      # two panels: bits per frame, bits per FAP/BAP group


# --- demo -----------------------------------------------------------------------------------------

def test_demo(tmp_path):
    d = tmp_path / "demo"
    res = assert_ok(run("demo", "-o", d))
    assert "round trip: 100 frames decoded" in res.stdout
    assert "equal the quantiser reconstruction" in res.stdout
    for name in ("demo-source.json", "demo.fba", "demo-decoded.json", "demo-decoded.fap",
                 "demo-decoded.bap"):
        assert (d / name).stat().st_size > 0, name
    src = read_frames_json(d / "demo-source.json")
    dec = decode_fba((d / "demo.fba").read_bytes()).animation
    check_track(src.face, dec.face, fap_steps(1), ve_quant=1)
    check_track(src.body, dec.body, bap_steps(1))
    assert read_fap(d / "demo-decoded.fap").equals(dec.face)
    assert read_bap(d / "demo-decoded.bap").equals(dec.body)


# --- face and body, stdin/stdout --------------------------------------------------------------------

@pytest.fixture(scope="module")
def face_body(tmp_path_factory):
    d = tmp_path_factory.mktemp("fb")
    assert_ok(run("demo", "-o", d, "--seconds", "1"))
    assert_ok(run("decode", d / "demo.fba", "-o", d / "face.fap"))   # body beside: face.bap
    return d


def test_face_and_body_in_one_stream(face_body, tmp_path):
    d = face_body
    assert (d / "face.bap").exists()
    out = tmp_path / "both.fba"
    assert_ok(run("encode", d / "face.fap", "--bap", d / "face.bap", "-o", out))
    st = json.loads(assert_ok(run("stats", out, "--json")).stdout)
    assert st["face"]["count"] == 19 and st["body"]["count"] == 9
    assert st["by_stream"]["face"] > 0 and st["by_stream"]["body"] > 0
    # two positional inputs work the same way
    out2 = tmp_path / "both2.fba"
    assert_ok(run("encode", d / "face.fap", d / "face.bap", "-o", out2))
    assert out2.read_bytes() == out.read_bytes()
    # decode with --bap-out, and to .bap with the face beside
    res = assert_ok(run("decode", out, "-o", tmp_path / "f.fap", "--bap-out", tmp_path / "b.bap"))
    assert "body track to" in res.stderr
    assert read_bap(tmp_path / "b.bap").equals(read_bap(d / "face.bap"))
    assert_ok(run("decode", out, "-o", tmp_path / "g.bap", "--dialect", "3.2"))
    assert read_fap(tmp_path / "g.fap").equals(read_fap(d / "face.fap"))


def test_two_tracks_on_stdout_need_json(face_body, tmp_path):
    res = run("decode", face_body / "demo.fba", "-o", "-", "--format", "fap")
    assert_bad_input(res, contains="face and body")
    res = assert_ok(run("decode", face_body / "demo.fba", "-o", "-"))
    doc = json.loads(res.stdout)
    assert doc["format"] == "fbacodec-frames" and "face" in doc and "body" in doc


@needs_realdata
def test_stdin_and_stdout(tmp_path):
    res = assert_ok(run("encode", "-", "-o", "-", input=ANGER.read_bytes()))
    fba = res.stdout_bytes
    assert fba[:4] == b"\x00\x00\x01\xba"
    res = assert_ok(run("decode", "-", "-o", "-", "--format", "fap", input=fba))
    check_track(read_fap(ANGER), read_fap_text(res.stdout), fap_steps(1), ve_quant=1)
    res = assert_ok(run("stats", "-", "--json", input=fba))
    assert json.loads(res.stdout)["total_bits"] == 8 * len(fba)
    # a .bap on stdin is told from a .fap by its mask lines
    bap = REALDATA / "bap" / "vreng_epfl_u_sad_v31.bap"
    res = assert_ok(run("encode", "-", "-o", "-", input=bap.read_bytes()))
    assert decode_fba(res.stdout_bytes).animation.body is not None


def read_fap_text(text):
    from fbacodec.formats import parse_fap
    return parse_fap(text, "<stdout>")


def test_as_a_process(tmp_path, face_body):
    """``python -m fbacodec``: pipes, exit statuses and stderr of a real process."""
    cmd = [sys.executable, "-m", "fbacodec"]
    src = face_body / "face.fap"
    enc = subprocess.run(cmd + ["encode", "-", "-o", "-"], input=src.read_bytes(),
                         capture_output=True, timeout=60)
    assert enc.returncode == 0, enc.stderr
    dec = subprocess.run(cmd + ["decode", "-", "-o", str(tmp_path / "a.fap")], input=enc.stdout,
                         capture_output=True, timeout=60)
    assert dec.returncode == 0, dec.stderr
    check_track(read_fap(src), read_fap(tmp_path / "a.fap"), fap_steps(1), ve_quant=1)
    bad = subprocess.run(cmd + ["decode", "-", "-o", str(tmp_path / "b.fap")],
                         input=enc.stdout[:len(enc.stdout) // 2], capture_output=True, timeout=60)
    assert bad.returncode == 1
    assert bad.stderr.decode().count("\n") == 1 and b"Traceback" not in bad.stderr
    assert not (tmp_path / "b.fap").exists()
    usage = subprocess.run(cmd + ["encode", "--no-such-option"], capture_output=True, timeout=60)
    assert usage.returncode == 2
    ver = subprocess.run(cmd + ["--version"], capture_output=True, timeout=60)
    assert ver.returncode == 0 and b"fbacodec" in ver.stdout


# --- bad input: one clear line, exit 1, no traceback, no output ------------------------------------

@needs_realdata
def test_truncated_stream(anger_fba, tmp_path):
    data = anger_fba.read_bytes()
    for cut in (3, 10, len(data) // 3):
        src = tmp_path / f"cut{cut}.fba"
        src.write_bytes(data[:cut])
        out = tmp_path / f"cut{cut}.fap"
        assert_bad_input(run("decode", src, "-o", out), out)
        assert_bad_input(run("stats", src, "--plot", tmp_path / "p.png"), tmp_path / "p.png")


@needs_realdata
def test_stream_cut_in_the_middle_of_a_plane(anger_fba, tmp_path):
    data = anger_fba.read_bytes()
    planes = decode_fba(data).planes
    p = max(planes[1:-1], key=lambda p: p.end_bit - p.start_bit)
    cut = (p.start_bit + (p.end_bit - p.start_bit) // 2) // 8
    assert p.start_bit < 8 * cut < p.end_bit
    src = tmp_path / "mid.fba"
    src.write_bytes(data[:cut])
    out = tmp_path / "mid.json"
    line = assert_bad_input(run("decode", src, "-o", out), out)
    assert "bit" in line            # positioned


def test_random_bytes(tmp_path):
    rng = random.Random(7)
    for i in range(6):
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 400)))
        if i % 2:                   # behind a valid start code: the plane parser sees garbage
            data = b"\x00\x00\x01\xba" + data
        src = tmp_path / f"r{i}.fba"
        src.write_bytes(data)
        out = tmp_path / f"r{i}.json"
        res = run("decode", src, "-o", out)
        if res.exit_code == 0:      # garbage may happen to parse; then it must be a real result
            assert json.loads(out.read_text())["format"] == "fbacodec-frames"
        else:
            assert_bad_input(res, out)


def test_fap_whose_mask_and_values_disagree(tmp_path):
    mask = ["0"] * 68
    mask[2] = mask[3] = "1"       # open_jaw and lower_t_midlip masked ...
    src = tmp_path / "bad.fap"
    src.write_text("2.1 bad 25 2\n" + " ".join(mask) + "\n0 10 20\n" + " ".join(mask)
                   + "\n1 10\n")  # ... but the second frame has one value
    out = tmp_path / "bad.fba"
    line = assert_bad_input(run("encode", src, "-o", out), out)
    assert "bad.fap:5" in line    # file and line of the value line


def test_nonexistent_input(tmp_path):
    out = tmp_path / "x.fba"
    line = assert_bad_input(run("encode", tmp_path / "missing.fap", "-o", out), out)
    assert "missing.fap" in line and "No such file" in line
    assert_bad_input(run("decode", tmp_path / "missing.fba", "-o", tmp_path / "x.fap"))
    assert_bad_input(run("stats", tmp_path / "missing.fba"))


def test_directory_as_output_or_input(tmp_path, face_body):
    d = tmp_path / "adir"
    d.mkdir()
    line = assert_bad_input(run("encode", face_body / "face.fap", "-o", d))
    assert "is a directory" in line
    assert list(d.iterdir()) == []
    assert_bad_input(run("decode", face_body / "demo.fba", "-o", d), contains="is a directory")
    assert_bad_input(run("decode", d, "-o", tmp_path / "x.fap"), tmp_path / "x.fap")


def test_failed_command_keeps_an_existing_output(tmp_path):
    out = tmp_path / "keep.fba"
    out.write_bytes(b"old")
    src = tmp_path / "junk.fba"
    src.write_bytes(b"\x00\x00\x01\xba\xff")
    assert_bad_input(run("decode", src, "-o", tmp_path / "keep.fap"), tmp_path / "keep.fap")
    bad = tmp_path / "bad.fap"
    bad.write_text("2.1 bad 25 1\n" + "1 " * 68 + "\n0 1 2\n")
    assert_bad_input(run("encode", bad, "-o", out))
    assert out.read_bytes() == b"old"


def test_wrong_kind_of_input(tmp_path, face_body):
    assert_bad_input(run("stats", face_body / "face.fap"), contains="not an FBA stream")
    assert_bad_input(run("decode", face_body / "face.fap", "-o", tmp_path / "x.json"),
                     tmp_path / "x.json", contains="not a stream to decode")
    assert_bad_input(run("encode", face_body / "demo.fba", "-o", tmp_path / "y.fba"),
                     tmp_path / "y.fba", contains="already an FBA stream")
    j = tmp_path / "other.json"
    j.write_text('{"format": "something-else"}')
    assert_bad_input(run("encode", j, "-o", tmp_path / "z.fba"), contains="format")


def test_face_only_stream_has_no_body(face_body, tmp_path):
    fba = tmp_path / "f.fba"
    assert_ok(run("encode", face_body / "face.fap", "-o", fba))
    out = tmp_path / "x.bap"
    assert_bad_input(run("decode", fba, "-o", out), out, contains="no body")


def test_warnings_are_one_line_each(tmp_path):
    src = tmp_path / "w.fap"
    mask = ["0"] * 69                       # Greta's 69 mask entries
    mask[2] = "1"
    src.write_text("2.1 w 25 9\n" + " ".join(mask) + "\n0 100\n")   # header count 9, 1 frame
    res = assert_ok(run("encode", src, "-o", tmp_path / "w.fba"))
    lines = res.stderr.splitlines()
    assert len(lines) == 2, lines
    assert all(ln.startswith("fbacodec: warning: ") for ln in lines)
    assert any("69" in ln for ln in lines) and any("header" in ln for ln in lines)


def test_usage_errors_exit_2(tmp_path, face_body):
    for args in (["encode"], ["encode", face_body / "face.fap", "--fap-quant", "40"],
                 ["decode", face_body / "demo.fba"], ["frobnicate"],
                 ["decode", face_body / "demo.fba", "-o", tmp_path / "x.txt"],
                 ["decode", face_body / "demo.fba", "-o", tmp_path / "x.fap", "--dialect", "3.1"],
                 ["encode", face_body / "face.fap", face_body / "face.fap", "-o", tmp_path / "two.fba"]):
        res = run(*args)
        assert res.exit_code == 2, (args, res.exit_code, res.stderr)
        assert "Traceback" not in res.stderr


def test_help_teaches_with_examples():
    for args in ([], ["encode"], ["decode"], ["stats"], ["demo"]):
        res = assert_ok(run(*args, "--help"))
        assert "Example" in res.stdout, args
    assert "fbacodec encode anger.fap -o anger.fba" in run("encode", "--help").stdout


# --- BIFS dispatch ------------------------------------------------------------------------------

def test_clamped_values_are_reported(tmp_path):
    mask = ["0"] * 68
    mask[18] = "1"                          # close_t_l_eyelid: QP 1, largest level 1860
    src = tmp_path / "big.fap"
    src.write_text("2.1 big 25 2\n" + (" ".join(mask) + "\n{n} 5000\n") .format(n=0)
                   + " ".join(mask) + "\n1 5000\n")
    res = assert_ok(run("encode", src, "-o", tmp_path / "big.fba"))
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("fbacodec: warning: 2 value(s)")
    assert "clamped" in lines[0]
    dec = decode_fba((tmp_path / "big.fba").read_bytes()).animation.face
    assert dec.values[:, 18].tolist() == [1860, 1860]
    src.write_text(src.read_text().replace("5000", "1860"))
    assert not assert_ok(run("encode", src, "-o", tmp_path / "ok.fba")).stderr


def test_scene_round_trip_through_the_real_bifs_tool(tmp_path):
    """The dispatch reaches fbacodec.scene.files (its own tests cover the scenes)."""
    pytest.importorskip("fbacodec.scene.files")
    bt = REALDATA.parent / "vectors" / "gpac" / "fba_body.bt"
    if not bt.exists():
        pytest.skip(f"{bt} not found")
    out = tmp_path / "s.bifs"
    rep = json.loads(assert_ok(run("encode", bt, "-o", out, "--json")).stdout)
    assert rep["bytes"] == out.stat().st_size > 0
    assert_ok(run("decode", out, "-o", tmp_path / "s.json"))
    doc = json.loads((tmp_path / "s.json").read_text())
    assert doc["format"] == "fbacodec-scene"
    st = json.loads(assert_ok(run("stats", out, "--json")).stdout)
    assert st["total_bits"] == 8 * out.stat().st_size
    # options of the other kind are usage errors
    assert run("encode", bt, "-o", tmp_path / "t.bifs", "--fap-quant", "3").exit_code == 2
    assert run("encode", tmp_path / "s.json", "-o", tmp_path / "t.bifs",
               "--intra-period", "5").exit_code == 2
    assert not (tmp_path / "t.bifs").exists()


def test_json_inputs_are_told_apart_by_their_format_key(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "fbacodec-frames", "version": 1,\n "face": {"frames": [}\n')
    line = assert_bad_input(run("encode", bad, "-o", tmp_path / "x.fba"), tmp_path / "x.fba")
    assert "bad.json:2" in line             # the frames reader's positioned error
    junk = tmp_path / "junk.json"
    junk.write_text("{nope")
    assert_bad_input(run("encode", junk, "-o", tmp_path / "x.fba"), contains="not valid JSON")
    nested = tmp_path / "nested.json"      # a "format" key that is not the top-level one
    nested.write_text('{"info": {"format": "fbacodec-frames"}, "format": "other"}')
    assert_bad_input(run("encode", nested, "-o", tmp_path / "x.fba"), contains='"other"')
    arr = tmp_path / "arr.json"
    arr.write_text("[1, 2]")
    assert_bad_input(run("encode", arr, "-o", tmp_path / "x.fba"), contains="format")


def test_no_binary_on_a_terminal(face_body, monkeypatch):
    import fbacodec.fileio
    monkeypatch.setattr(fbacodec.fileio, "_stdout_is_terminal", lambda: True)
    res = run("encode", face_body / "face.fap", "-o", "-")
    assert_bad_input(res, contains="terminal")
    assert res.stdout_bytes == b""


# --- the project's FBA test vectors through the CLI ---------------------------------------------

VECTORS = TESTVECTORS / "fba"


def _vectors():
    return load_manifest("fba")


def _cli_options(opt: dict) -> list[str]:
    args = ["--fap-quant", str(opt["fap_quant"]), "--bap-quant", str(opt["bap_quant"]),
            "--ranges", opt["ranges"], "--bap-steps", opt["bap_step_table"]]
    if opt.get("intra_period"):
        args += ["--intra-period", str(opt["intra_period"])]
    if opt.get("kbps"):
        args += ["--kbps", str(opt["kbps"])]
    if not opt.get("skip", True):
        args.append("--no-skip")
    if opt.get("plane_start_codes"):
        args.append("--plane-start-codes")
    return args


@pytest.mark.parametrize("vec", _vectors(), ids=lambda v: v["name"])
def test_vectors_through_the_cli(vec, tmp_path):
    name = vec["name"]
    fba = VECTORS / f"{name}.fba"
    out = tmp_path / f"{name}.fba"
    assert_ok(run("encode", VECTORS / f"{name}.source.json", "-o", out,
                  *_cli_options(vec["options"])))
    assert out.read_bytes() == fba.read_bytes(), "the CLI writes the vector's exact bytes"
    dec = tmp_path / f"{name}.json"
    assert_ok(run("decode", fba, "-o", dec, "--bap-steps", vec["options"]["bap_step_table"]))
    got, want = read_frames_json(dec), read_frames_json(VECTORS / f"{name}.decoded.json")
    for attr in ("face", "body"):
        a, b = getattr(got, attr), getattr(want, attr)
        assert (a is None) == (b is None) and (a is None or a.equals(b)), attr
    st = json.loads(assert_ok(run("stats", fba, "--json")).stdout)
    assert st["total_bits"] == 8 * fba.stat().st_size
    for g in ("by_kind", "by_plane_type", "by_stream", "by_group"):
        assert sum(st[g].values()) == st["total_bits"]
