"""fbacodec.scene.files / bifs_stats: scene files, conversions, stats, bad input."""

from __future__ import annotations

from paths import SHARED
import json
import os
from pathlib import Path
from types import SimpleNamespace

import pytest

from fbacodec.containers.stream import EncodedStream
from fbacodec.scene.btdump import write_bt
from fbacodec.bifs.codec import encode_stream
from fbacodec.scene.compare import diff
from fbacodec.containers.bifsfile import read_bifs_file, write_bifs_file
from fbacodec.bits import BitWriter
from fbacodec.errors import (BitstreamError, EncodeError, EndOfStreamError, FbaCodecError,
                             OutputError, ParseError)
from fbacodec.models import synthetic_body, synthetic_face
from fbacodec.scene import files as bt_tool
from fbacodec.scene.stats import (DEFORMATION_NODES, check_groups, format_bifs_stats,
                                       stats_from_collector)
from fbacodec.scene.files import SceneFileError, load_scene, save_scene, scene_stats, stats_of_bytes
from fbacodec.io import FORMATS, Input
from fbacodec.cli import scene as cli_scene

GPAC = SHARED / "vectors" / "gpac"
needs_gpac = pytest.mark.skipif(not GPAC.is_dir(), reason="../shared/vectors/gpac not present")

DSI_V1 = bytes.fromhex("1820")           # nodeIDbits 3, command stream (fba_face_noqp's DSI)


def _inp(path: Path, kind: str):
    """What the CLI hands to its scene functions: an input read whole, of a known format."""
    return Input(str(path), str(path), path.read_bytes(), FORMATS[kind])


def cli_encode(inputs, output, options):
    (inp,) = inputs
    return cli_scene.encode(inp, output, **options)


def cli_decode(inp, output, fmt=None):
    return cli_scene.decode(inp, output, fmt, gpac_compat=False)


def cli_stats(inp, as_json):
    st = stats_of_bytes(inp.data, inp.kind, inp.name, inp.path)
    return st if as_json else format_bifs_stats(st, inp.name)


def _files(d: Path) -> set[str]:
    return {p.name for p in d.iterdir()}


# --- round trips --------------------------------------------------------------------------------

@needs_gpac
@pytest.mark.parametrize("vector", ["fba_face_noqp", "fba_face_def", "fba_body"])
def test_bt_bifs_json_bifs_identical(tmp_path, vector):
    src = GPAC / ("fba_face_noqp.bt" if vector == "fba_face_def" else vector + ".bt")
    stream, cfg, meta = load_scene(src)
    assert meta["kind"] == "bt" and meta["names"]
    use_names = vector == "fba_face_def"
    a = tmp_path / "a.bifs"
    save_scene(stream, cfg, a, use_names=use_names)
    # the AUs are GPAC's own bytes (MP4Box -def for fba_face_def)
    _, dsi, _, aus = read_bifs_file(a.read_bytes())
    assert dsi == (GPAC / (vector + ".info")).read_bytes()
    assert b"".join(au for _, au, _ in aus) == (GPAC / (vector + ".media")).read_bytes()
    s2, c2, m2 = load_scene(a)
    assert m2["kind"] == "bifs" and m2["au_sizes"] == [len(x[1]) for x in aus]
    j = tmp_path / "a.json"
    save_scene(s2, c2, j)
    assert json.loads(j.read_text())["format"] == "fbacodec-scene"
    s3, c3, _ = load_scene(j)
    assert diff(s2, s3) is None
    b = tmp_path / "b.bifs"
    save_scene(s3, c3, b)
    assert b.read_bytes() == a.read_bytes()


def test_synthetic_face_through_bt_json_bifs(tmp_path):
    face = synthetic_face(300, quantised=True, with_fit=True)
    bt = tmp_path / "face.bt"
    bt.write_text(write_bt(face, config=face.config))
    s1, c1, _ = load_scene(bt)
    a = tmp_path / "a.bifs"
    save_scene(s1, c1, a)
    _es = encode_stream(face)
    aus = _es.payloads
    assert read_bifs_file(a.read_bytes())[3][0][1] == aus[0]     # BT text lost nothing
    s2, c2, _ = load_scene(a)
    save_scene(s2, c2, tmp_path / "a.json")
    s3, c3, _ = load_scene(tmp_path / "a.json")
    save_scene(s3, c3, tmp_path / "b.bifs")
    assert (tmp_path / "b.bifs").read_bytes() == a.read_bytes()
    # BT written from the decoded scene re-encodes to the same bytes too (float32 printing)
    save_scene(s2, c2, tmp_path / "c.bt")
    s4, c4, _ = load_scene(tmp_path / "c.bt")
    save_scene(s4, c4, tmp_path / "c.bifs")
    assert (tmp_path / "c.bifs").read_bytes() == a.read_bytes()


def test_wrl_extension_reads_as_bt(tmp_path):
    wrl = tmp_path / "s.wrl"
    wrl.write_text("#VRML V2.0 utf8\nGroup { children [ WorldInfo { title \"x\" } ] }\n")
    stream, cfg, meta = load_scene(wrl)
    assert meta["vrml"] is True
    assert stream.access_units[0].commands[0].root.fields["children"][0].fields["title"] == "x"


# --- NHNT ---------------------------------------------------------------------------------------

@needs_gpac
def test_nhnt_triple_is_gpacs_and_reads_back(tmp_path):
    stream, cfg, _ = load_scene(GPAC / "fba_face_noqp.bt")
    written = save_scene(stream, cfg, tmp_path / "x.nhnt")
    assert sorted(Path(p).name for p in written) == ["x.info", "x.media", "x.nhnt"]
    for ext in (".nhnt", ".media", ".info"):            # what MP4Box -nhnt writes
        assert (tmp_path / ("x" + ext)).read_bytes() == (GPAC / ("fba_face_noqp" + ext)).read_bytes()
    back, c2, meta = load_scene(tmp_path / "x.nhnt")
    assert meta["kind"] == "nhnt" and len(back.access_units) == 2
    assert back.access_units[1].time == 1000
    # (the BT source spells out highLevelSelect 1, a default that is not transmitted)
    assert diff(stream, back, names=False, config=False, defaults=True) is None
    # the base name works too, and so does GPAC's own export
    assert load_scene(tmp_path / "x")[2]["kind"] == "nhnt"
    assert load_scene(tmp_path / "x.media")[2]["source"] == str(tmp_path / "x.nhnt")
    gp, _, _ = load_scene(GPAC / "fba_face_noqp.nhnt")
    assert diff(gp, back) is None


def test_nhnt_missing_media(tmp_path):
    stream = synthetic_body()
    save_scene(stream, None, tmp_path / "b.nhnt")
    os.unlink(tmp_path / "b.media")
    with pytest.raises(FbaCodecError, match=r"b\.media: missing"):
        load_scene(tmp_path / "b.nhnt")
    with pytest.raises(FbaCodecError, match="media"):
        cli_stats(_inp(tmp_path / "b.nhnt", "nhnt"), True)


def test_nhnt_all_or_nothing(tmp_path, monkeypatch):
    stream = synthetic_body()
    calls = []
    real = os.replace

    def failing_replace(src, dst):
        calls.append(dst)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(bt_tool.os, "replace", failing_replace)
    with pytest.raises(OutputError, match="No space left"):
        save_scene(stream, None, tmp_path / "b.nhnt")
    assert _files(tmp_path) == set()                 # first rename rolled back, temps removed


def test_encode_failure_leaves_no_nhnt(tmp_path):
    # a quantised normal with a negative tangent: refused unless --gpac-compat (bifs.md §4.6)
    text = ("Group { children [ QuantizationParameter { normalQuant TRUE }\n"
            " Shape { geometry IndexedFaceSet { coord Coordinate { point [0 0 0, 1 0 0, 0 1 0] }\n"
            " normal Normal { vector [0.6 -0.8 0] } coordIndex [0 1 2 -1] } } ] }\n")
    src = tmp_path / "n.bt"
    src.write_text(text)
    stream, cfg, _ = load_scene(src)
    with pytest.raises(EncodeError, match="normal"):
        save_scene(stream, cfg, tmp_path / "out.nhnt")
    assert _files(tmp_path) == {"n.bt"}
    save_scene(stream, cfg, tmp_path / "out.nhnt", gpac_compat=True)
    assert {"out.nhnt", "out.media", "out.info"} <= _files(tmp_path)


# --- stats --------------------------------------------------------------------------------------

def test_stats_face_groups_sum_to_file_bits(tmp_path):
    face = synthetic_face(600, quantised=True)
    path = tmp_path / "f.bifs"
    save_scene(face, None, path)
    st = scene_stats(path)
    assert st["total_bits"] == 8 * path.stat().st_size
    check_groups(st)
    for g in ("by_part", "by_node_type", "by_field", "by_coding", "by_table", "by_au"):
        assert sum(st[g].values()) == st["total_bits"]
    assert st["by_part"]["container"] == 8 * (path.stat().st_size
                                              - sum(len(a[1]) for a in read_bifs_file(
                                                  path.read_bytes())[3]))
    # the face is dominated by its deformation tables and mesh; both are visible
    assert 0.2 < st["deformation_table_share"] < 0.9
    assert st["by_table"]["deformation_tables"] >= sum(
        v for k, v in st["by_node_type"].items() if k in DEFORMATION_NODES)
    assert st["by_coding"]["quantised"] > 0 and st["by_coding"]["raw"] > 0
    assert st["node_counts"]["FaceDefTables"] == 66
    coord = st["fields"]["IndexedFaceSet.coordIndex"]
    # under the QP every coordIndex value is quantised (QP14), none raw
    assert coord["quantised_bits"] > 0 and coord["raw_bits"] == 0
    assert st["fields"]["FaceDefMesh.displacements"]["quantised_bits"] == 0
    text = format_bifs_stats(st, "f.bifs")
    assert "FaceDefMesh" in text and "deformation tables" in text and f"{st['total_bits']:,}" in text
    json.dumps(st)                                   # plain JSON types


def test_stats_per_au_and_commands(tmp_path):
    text = ("Group { children [ Face { fap DEF F FAP { open_jaw 10 } } ] }\n"
            "AT 40 { REPLACE F.open_jaw BY 20 }\nAT 80 { REPLACE F.open_jaw BY 30 "
            "REPLACE F.head_yaw BY -5 }\n")
    (tmp_path / "a.bt").write_text(text)
    stream, cfg, _ = load_scene(tmp_path / "a.bt")
    save_scene(stream, cfg, tmp_path / "a.bifs")
    st = scene_stats(tmp_path / "a.bifs")
    aus = st["access_units"]
    assert [a["time"] for a in aus] == [0, 40, 80]
    assert aus[2]["commands"] == ["FieldReplace", "FieldReplace"]
    sizes = [len(x[1]) for x in read_bifs_file((tmp_path / "a.bifs").read_bytes())[3]]
    assert [a["bits"] for a in aus] == [8 * s for s in sizes]
    for a in aus:
        assert a["command_bits"] + a["node_header_bits"] + a["field_bits"] + a["padding_bits"] \
            == a["bits"]
    assert list(st["by_au"]) == ["AU 0 @0", "AU 1 @40", "AU 2 @80", "(container)"]
    assert st["fields"]["FAP.open_jaw"]["bits"] == 3 * 32 and "predictive" not in st


def test_stats_from_synthetic_collector():
    col = SimpleNamespace(total_bits=200, padding_bits=4, access_units=1,
                          commands={"(command frame)": 16}, nodes={"Group": 10, "FaceDefMesh": 20},
                          node_counts={"Group": 1, "FaceDefMesh": 2},
                          fields={("Group", "children"): 30, ("FaceDefMesh", "displacements"): 120},
                          quantised_bits=50, raw_bits=60)
    st = stats_from_collector(col, file_bits=264, deformation_bits=140, predictive_bits=40,
                              au_records=[{"index": 0, "time": 0, "bits": 200}])
    assert st["by_part"] == {"container": 64, "commands": 16, "node_headers": 30, "fields": 150,
                             "padding": 4}
    assert st["by_node_type"] == {"FaceDefMesh": 140, "Group": 40, "(commands)": 16,
                                  "(padding)": 4, "(container)": 64}
    assert st["by_coding"] == {"quantised": 50, "raw": 60, "predictive": 40, "structure": 46,
                               "padding": 4, "container": 64}
    assert st["by_table"] == {"deformation_tables": 140, "other": 60, "container": 64}
    assert st["deformation_table_share"] == round(140 / 264, 4)
    assert "FaceDefMesh.displacements" in format_bifs_stats(st)
    col.padding_bits = 5                         # parts no longer add up: refused
    with pytest.raises(ValueError):
        stats_from_collector(col, file_bits=264)
    bad = dict(st, by_au={"AU 0 @0": 1})
    with pytest.raises(ValueError, match="by_au"):
        check_groups(bad)


def test_stats_of_text_scene_encodes_first(tmp_path):
    face = synthetic_face(100)
    (tmp_path / "f.json").write_text(json.dumps(__import__(
        "fbacodec.scene.scenejson", fromlist=["x"]).scene_to_json(face)))
    st = cli_stats(_inp(tmp_path / "f.json", "scene"), True)
    _es = encode_stream(face)
    dsi, oti, aus = _es.dsi, _es.oti, _es.payloads
    assert st["total_bits"] == 8 * len(write_bifs_file(EncodedStream.of(oti, dsi, [(0, aus[0], True)], 1000)))
    assert isinstance(cli_stats(_inp(tmp_path / "f.json", "scene"), False), str)


# --- CLI handlers -------------------------------------------------------------------------------

def test_cli_handlers(tmp_path):
    src = tmp_path / "b.bt"
    src.write_text(write_bt(synthetic_body()))
    rep = cli_encode([_inp(src, "bt")], str(tmp_path / "b.bifs"), {"use_names": True})
    assert rep["output"] == [str(tmp_path / "b.bifs")] and rep["use_names"] is True
    assert rep["oti"] == 1 and rep["bytes"] == (tmp_path / "b.bifs").stat().st_size
    s, _, _ = load_scene(tmp_path / "b.bifs")
    assert s.access_units[0].commands[0].root.fields["children"][0].name == "BODY"
    cli_decode(_inp(tmp_path / "b.bifs", "bifs"), str(tmp_path / "b.json"))
    cli_decode(_inp(tmp_path / "b.bifs", "bifs"), str(tmp_path / "b2.txt"), "bt")
    assert "BodyDefTable" in (tmp_path / "b2.txt").read_text()
    rep = cli_encode([_inp(tmp_path / "b.json", "scene")], str(tmp_path / "p.nhnt"),
                     {"predictive": False})
    assert len(rep["output"]) == 3
    with pytest.raises(SceneFileError, match=r"\.fba"):
        cli_encode([_inp(src, "bt")], str(tmp_path / "b.fba"), {})
    with pytest.raises(SceneFileError, match="cannot write a scene"):
        cli_encode([_inp(src, "bt")], str(tmp_path / "b.xyz"), {})
    with pytest.raises(SceneFileError, match="not .fap"):
        cli_decode(_inp(tmp_path / "b.bifs", "bifs"), str(tmp_path / "x.fap"), "fap")
    assert not (tmp_path / "b.xyz").exists() and not (tmp_path / "x.fap").exists()


# --- bad input ----------------------------------------------------------------------------------

def _scene_replace_prefix(w: BitWriter) -> None:
    w.write(3, 2)           # SceneReplace
    w.write(0, 6)           # reserved
    w.write(0, 1)           # useNames
    w.write(0, 1)           # no PROTO


def _bifs_file(au: bytes, dsi: bytes = DSI_V1) -> bytes:
    return write_bifs_file(EncodedStream.of(1, dsi, [(0, au, True)], 1000))


def _unknown_node_au() -> bytes:
    w = BitWriter()
    _scene_replace_prefix(w)
    w.write(0, 1)           # not USE
    w.write(6, 3)           # SFTopNode v1 code 6: no such node (codes 1..4)
    w.align()
    return w.getvalue()


def _huge_count_au() -> bytes:
    w = BitWriter()
    _scene_replace_prefix(w)
    w.write(0, 1)
    w.write(1, 3)           # Group
    w.write(0, 1)           # no DEF
    w.write(1, 1)           # mask
    w.write(1, 1)           # children present
    w.write(0, 1)           # reserved
    w.write(0, 1)           # vector
    w.write(31, 5)          # nbBits
    w.write(2**31 - 1, 31)  # count: far more elements than bits left
    w.write(0, 8)
    return w.getvalue()


def _good_bifs() -> bytes:
    _es = encode_stream(synthetic_body())
    dsi, oti, aus = _es.dsi, _es.oti, _es.payloads
    return write_bifs_file(EncodedStream.of(oti, dsi, [(0, aus[0], True)], 1000))


def _deep_au() -> bytes:
    from fbacodec.bifs.codec import BifsEncoder
    from fbacodec.scene.model import AccessUnit, BifsConfig, Node, SceneReplace
    node = Node("WorldInfo", {"title": "deep"})
    for _ in range(80):                      # deeper than the decoder's limit (64)
        node = Node("Group", {"children": [node]})
    enc = BifsEncoder(BifsConfig(node_id_bits=3), max_depth=500)
    return enc.encode_au(AccessUnit(0, [SceneReplace(node)]))


BAD_STREAMS = {
    "nesting too deep": (lambda: _bifs_file(_deep_au()), BitstreamError, "nested deeper than 64"),
    "truncated file": (lambda: _good_bifs()[:-100], BitstreamError, "truncated"),
    "truncated AU": (lambda: _bifs_file(encode_stream(synthetic_body()).payloads[0][:300],
                                        encode_stream(synthetic_body()).dsi),
                     BitstreamError, r"bit \d+"),   # end of data or a count check
    "AU cut in a value": (lambda: _bifs_file(encode_stream(synthetic_body()).payloads[0][:20],
                                             encode_stream(synthetic_body()).dsi),
                          EndOfStreamError, "bit"),
    "wrong magic": (lambda: b"NOTBIFS\n" + _good_bifs()[8:], BitstreamError, "magic"),
    "unknown node code": (lambda: _bifs_file(_unknown_node_au()), BitstreamError,
                          "unknown node code 6"),
    "count beyond bits left": (lambda: _bifs_file(_huge_count_au()), BitstreamError,
                               r"count 2147483647 needs"),
    "wrong config": (lambda: write_bifs_file(EncodedStream.of(1, b"\x18", [(0, b"\xc0", True)], 1000)),
                     BitstreamError, "BIFSConfig"),
}


@pytest.mark.parametrize("case", sorted(BAD_STREAMS))
def test_bad_streams(tmp_path, case):
    make, exc, pattern = BAD_STREAMS[case]
    src = tmp_path / "bad.bifs"
    src.write_bytes(make())
    with pytest.raises(exc, match=pattern) as ei:
        load_scene(src)
    assert isinstance(ei.value, FbaCodecError)
    if isinstance(ei.value, BitstreamError) and case != "wrong magic":
        assert ei.value.pos is not None
    with pytest.raises(exc):
        cli_decode(_inp(src, "bifs"), str(tmp_path / "out.json"))
    with pytest.raises(exc):
        cli_encode([_inp(src, "bifs")], str(tmp_path / "out.nhnt"), {})
    with pytest.raises(exc):
        cli_stats(_inp(src, "bifs"), True)
    assert _files(tmp_path) == {"bad.bifs"}             # no output, no temporary file left


BAD_TEXT = {
    "bt unknown node": ("s.bt", "Group { children [\n  Bogus { } ] }\n", 2, 3),
    "bt unknown field": ("s.bt", "Group {\n children [ Face { fap FAP {\n   open_jaww 3 } } ] }\n",
                         3, 4),
    "bt unterminated": ("s.bt", "Group { children [ FAP { open_jaw 3 }\n", None, None),
    "json syntax": ("s.json", '{"format": "fbacodec-scene",\n "version": 1,,}\n', 2, 15),
}


@pytest.mark.parametrize("case", sorted(BAD_TEXT))
def test_bad_text_line_column(tmp_path, case):
    name, text, line, col = BAD_TEXT[case]
    src = tmp_path / name
    src.write_text(text)
    with pytest.raises(ParseError) as ei:
        load_scene(src)
    e = ei.value
    assert e.source == str(src) and e.line is not None
    if line is not None:
        assert (e.line, e.column) == (line, col)
        assert f"{src}:{line}:{col}:" in str(e)
    with pytest.raises(ParseError):
        cli_encode([_inp(src, "bt" if name.endswith(".bt") else "scene")],
                   str(tmp_path / "out.bifs"), {})
    assert _files(tmp_path) == {name}


def test_bad_json_structure_and_encoding(tmp_path):
    src = tmp_path / "s.json"
    src.write_text(json.dumps({"format": "fbacodec-scene", "version": 1, "config": None,
                               "access_units": [{"time": 0, "commands": [{"bogus": 1}]}]}))
    with pytest.raises(ParseError, match=r"access_units\[0\]\.commands\[0\]"):
        load_scene(src)
    src.write_bytes(b"Group { children [ WorldInfo { title \"\xff\" } ] }")
    src.rename(tmp_path / "s.bt")
    with pytest.raises(ParseError, match="UTF-8") as ei:
        load_scene(tmp_path / "s.bt")
    assert (ei.value.line, ei.value.column) == (1, 39)


def test_unknown_scene_kind(tmp_path):
    with pytest.raises(SceneFileError, match="unknown scene file kind"):
        load_scene(tmp_path / "x.obj")
    with pytest.raises(SceneFileError, match="cannot read"):
        load_scene(tmp_path / "absent.bifs")


# --- through the command line ---------------------------------------------------------------

def test_cli_end_to_end(tmp_path, monkeypatch):
    from click.testing import CliRunner
    from fbacodec.cli import cli
    monkeypatch.chdir(tmp_path)
    (tmp_path / "f.bt").write_text(write_bt(synthetic_face(80, quantised=True)))
    run = CliRunner().invoke
    r = run(cli, ["encode", "f.bt", "-o", "f.nhnt", "--predictive", "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["oti"] == 2 and (tmp_path / "f.media").is_file()
    assert "DEF names are not transmitted" in r.stderr          # one warning line
    assert len(r.stderr.splitlines()) == 1
    r = run(cli, ["decode", "f.nhnt", "-o", "f.json"])
    assert r.exit_code == 0, r.output
    r = run(cli, ["encode", "f.json", "-o", "f.bifs", "--use-names"])
    assert r.exit_code == 0, r.output
    r = run(cli, ["stats", "f.bifs", "--json"])
    assert r.exit_code == 0, r.output
    st = json.loads(r.stdout)
    assert st["total_bits"] == 8 * (tmp_path / "f.bifs").stat().st_size
    r = run(cli, ["stats", "f.bifs"])
    assert r.exit_code == 0 and "deformation tables" in r.output
    # bad input: one error line, exit 1, no output file
    (tmp_path / "t.bifs").write_bytes((tmp_path / "f.bifs").read_bytes()[:60])
    before = _files(tmp_path)
    r = run(cli, ["decode", "t.bifs", "-o", "t.json"])
    assert r.exit_code == 1 and "Traceback" not in r.output
    assert _files(tmp_path) == before


# --- property: generated models survive every file form ---------------------------------------

from hypothesis import given, settings, strategies as hs  # noqa: E402


@settings(max_examples=12, deadline=None)
@given(n=hs.integers(8, 160), quantised=hs.booleans(), seed=hs.integers(0, 2**16),
       tables=hs.booleans(), body=hs.booleans())
def test_generated_models_round_trip_all_forms(tmp_path_factory, n, quantised, seed, tables,
                                               body):
    d = tmp_path_factory.mktemp("rt")
    scene = (synthetic_body(3 + n % 5, 3 + n % 4, quantised=quantised, seed=seed) if body else
             synthetic_face(n, quantised=quantised, seed=seed, with_tables=tables))
    save_scene(scene, None, d / "a.bifs")
    decoded, cfg, _ = load_scene(d / "a.bifs")
    if not quantised:
        assert diff(scene, decoded, names=False) is None          # lossless without a QP
    for form in ("b.json", "b.bt", "b.nhnt"):
        save_scene(decoded, cfg, d / form)
        again, c2, _ = load_scene(d / form)
        assert diff(decoded, again, config=form != "b.json") is None, form
        save_scene(again, c2, d / "c.bifs")
        assert (d / "c.bifs").read_bytes() == (d / "a.bifs").read_bytes(), form


GPAC_PMF = SHARED / "vectors" / "gpac-pmf"


@pytest.mark.skipif(not GPAC_PMF.is_dir(), reason="../shared/vectors/gpac-pmf not present")
def test_stats_find_the_predictive_fields_of_gpac_pmf_vectors():
    manifest = json.loads((GPAC_PMF / "manifest.json").read_text())
    for name, m in manifest.items():
        st = scene_stats(GPAC_PMF / (name + ".nhnt"))
        files = sum((GPAC_PMF / (name + ext)).stat().st_size for ext in (".nhnt", ".media",
                                                                         ".info"))
        assert st["total_bits"] == 8 * files
        check_groups(st)
        got = {k: (v["fields"], v["values"], v["intra_modes"])
               for k, v in st["predictive"]["fields"].items()}
        want = {f"{f['node']}.{f['field']}": (1, f["numFields"], {str(f["intraMode"]): 1})
                for f in m["pmf_fields"]}
        assert got == want, name
        assert st["by_coding"]["predictive"] == st["predictive"]["bits"] > 0
        assert "plain_error" not in st["predictive"] and "saved_bits" in st["predictive"]
    # the 2000-point body gains most from predictive coding (bifs.md 5.5's parameters)
    st = scene_stats(GPAC_PMF / "pmf_body_2000.nhnt")
    assert st["predictive"]["saved_bits"] > 0.4 * st["predictive"]["plain_stream_bits"]
