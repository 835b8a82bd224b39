"""BT reader/writer (fbacodec.scene.bt) on GPAC's vectors, round trips, and malformed input."""

from __future__ import annotations

from paths import SHARED
import struct
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings

from fbacodec.scene import bt, btdump
from fbacodec.limits import LimitError
from fbacodec.scene.bt import format_float32, read_bt
from fbacodec.scene.btdump import write_bt
from fbacodec.scene.compare import diff
from fbacodec.scene.model import (AccessUnit, BifsConfig, BifsStream, FieldReplace,
                                 IndexedValueDelete, IndexedValueInsert, IndexedValueReplace,
                                 MultipleIndexedReplace, MultipleReplace, Node, NodeDelete,
                                 NodeDeleteEx, NodeInsert, NodeReplace, ODUrl, Route, RouteDelete,
                                 RouteInsert, RouteReplace, SceneReplace, SFImage, GlobalQuantizer)
from fbacodec.errors import ParseError

from bifs_scene_strategies import streams

GPAC = SHARED / "vectors" / "gpac"
PMF = SHARED / "vectors" / "gpac-pmf"


def all_bt() -> list[Path]:
    return sorted(GPAC.glob("*.bt")) + sorted(PMF.glob("*.bt"))


def need(p: Path) -> Path:
    if not p.exists():
        pytest.skip(f"reference vector {p} not available")
    return p


def load(p: Path) -> bt.BtDocument:
    return read_bt(need(p).read_text(), str(p))


def f32(x: float) -> float:
    return struct.unpack(">f", struct.pack(">f", x))[0]


def walk(node, seen=None):
    """Every distinct node object of a tree, depth first."""
    seen = set() if seen is None else seen
    if node is None or id(node) in seen:
        return []
    seen.add(id(node))
    out = [node]
    for v in node.fields.values():
        if isinstance(v, Node):
            out += walk(v, seen)
        elif isinstance(v, list):
            for x in v:
                if isinstance(x, Node):
                    out += walk(x, seen)
    return out


# --- the vectors ---------------------------------------------------------------------------

def test_vector_list_complete():
    names = {p.name for p in all_bt()}
    if not names:
        pytest.skip("vectors not available")
    assert len(names) == 22
    for p in all_bt():
        doc = load(p)
        assert doc.stream.config is not None


def test_fba_face_noqp_source():
    doc = load(GPAC / "fba_face_noqp.bt")
    assert doc.names == {"FAPN": 1, "HEAD": 2, "FACESHAPE": 3, "MESH": 4, "MESHCOORD": 5}
    aus = doc.stream.access_units
    assert [(a.time, a.is_rap, len(a.commands)) for a in aus] == [(0, True, 1), (1000, False, 2)]
    sr = aus[0].commands[0]
    assert isinstance(sr, SceneReplace) and sr.routes == []
    root = sr.root
    assert root.type == "Group" and [c.type for c in root.fields["children"]] == ["WorldInfo",
                                                                                   "Face"]
    wi, face = root.fields["children"]
    assert wi.fields == {"title": "FBA test face", "info": ["generated for BIFS interop tests"]}
    fap = face.fields["fap"]
    assert (fap.type, fap.node_id, fap.name) == ("FAP", 1, "FAPN")
    assert fap.fields["open_jaw"] == 100 and fap.fields["head_yaw"] == -20
    assert fap.fields["viseme"].fields == {"viseme_select1": 3, "viseme_select2": 7,
                                           "viseme_blend": 20, "viseme_def": True}
    fdp = face.fields["fdp"]
    assert list(fdp.fields) == ["featurePointsCoord", "textureCoord", "useOrthoTexture",
                                "faceSceneGraph", "faceDefTables"]
    assert fdp.fields["featurePointsCoord"].fields["point"] == [(0.0, 0.0, 0.0), (0.5, 0.5, 0.0),
                                                                (-0.5, 0.5, 0.0)]
    assert fdp.fields["textureCoord"].fields["point"] == [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)]
    head = fdp.fields["faceSceneGraph"][0]
    assert (head.type, head.node_id, head.fields["translation"]) == ("Transform", 2,
                                                                     (0.0, 0.25, 0.0))
    shape = head.fields["children"][0]
    assert (shape.type, shape.node_id) == ("Shape", 3)
    assert shape.fields["appearance"].fields["material"].fields["diffuseColor"] == (
        1.0, f32(0.8), f32(0.6))
    mesh = shape.fields["geometry"]
    assert (mesh.type, mesh.node_id) == ("IndexedFaceSet", 4)
    assert mesh.fields["coord"].node_id == 5 and len(mesh.fields["coord"].fields["point"]) == 5
    assert mesh.fields["coordIndex"] == [0, 1, 4, -1, 1, 2, 4, -1, 2, 3, 4, -1, 3, 0, 4, -1]
    tables = fdp.fields["faceDefTables"][0]
    fdm = tables.fields["faceDefMesh"][0]
    assert fdm.fields["faceSceneGraphNode"] is shape            # USE = the same object
    assert fdm.fields["displacements"] == [(0.0, f32(-0.001), 0.0), (0.0, f32(-0.002), 0.0)]
    assert tables.fields["faceDefTransform"][0].fields["faceSceneGraphNode"] is head
    assert tables.fields["faceDefTransform"][0].fields["rotationDef"] == (0.0, 1.0, 0.0, 0.5)
    fit = face.fields["fit"]
    assert fit.fields["FAPs"] == [3, -1, 4] and fit.fields["numeratorCoefs"] == [0.5]
    c1, c2 = aus[1].commands
    assert isinstance(c1, FieldReplace) and (c1.node, c1.field, c1.value) == (1, "open_jaw", 300)
    assert isinstance(c2, FieldReplace) and (c2.node, c2.field) == (1, "viseme")
    assert c2.value.type == "Viseme" and c2.value.fields == {"viseme_select1": 5,
                                                             "viseme_blend": 63}
    cfg = doc.config
    assert cfg == BifsConfig(version=1, node_id_bits=3, route_id_bits=0, is_command_stream=True,
                             pixel_metric=False)
    assert doc.iod["objectDescriptorID"] == 1 and doc.iod["esDescr"][0]["ES_ID"] == 1


def test_dec_bt_reads_to_bitstream_ids():
    """GPAC's dump DEFs N2 before N1; N<k> names keep ID k+1 (FAPN=N0 ... MESHCOORD=N4)."""
    src, dec = load(GPAC / "fba_face_noqp.bt"), load(GPAC / "fba_face_noqp_dec.bt")
    assert dec.names == {"N0": 1, "N1": 2, "N2": 3, "N3": 4, "N4": 5}
    by_id = {n.node_id: n for n in walk(dec.stream.access_units[0].commands[0].root)
             if n.node_id}
    assert {i: n.type for i, n in by_id.items()} == {1: "FAP", 2: "Transform", 3: "Shape",
                                                      4: "IndexedFaceSet", 5: "Coordinate"}
    assert all(n.name is None for n in by_id.values())
    # the same scene as the source: exact where GPAC's 6-digit dump is exact, GPAC order and
    # default-valued fields (highLevelSelect 1) differ
    assert diff(src.stream, dec.stream, names=False, defaults=True, config=False) is None
    # without filling defaults the omitted field is found
    d = diff(src.stream, dec.stream, names=False, config=False)
    assert d is not None and "highLevelSelect" in d
    # absent -> false, as MP4Box: the dump omits pixelMetric because the DSI (18 20) has it 0
    assert dec.config.node_id_bits == 3 and dec.config.pixel_metric is False


def test_fba_face_def_dec_names_and_text_order_ids():
    dec = load(GPAC / "fba_face_def_dec.bt")
    # text order, as MP4Box's BT loader numbers them (the bitstream had HEAD=2)
    assert dec.names == {"FAPN": 1, "FACESHAPE": 2, "MESH": 3, "MESHCOORD": 4, "HEAD": 5}
    src = load(GPAC / "fba_face_noqp.bt")
    d = diff(src.stream, dec.stream, names=False, defaults=True, config=False)
    assert d is not None and "node ID" in d
    noqp_dec = load(GPAC / "fba_face_noqp_dec.bt")
    # same as the N<k> dump up to names and IDs: compare after renumbering to the dump's IDs
    renum = {1: 1, 2: 3, 3: 4, 4: 5, 5: 2}
    for au in dec.stream.access_units:
        for c in au.commands:
            for n in walk(getattr(c, "root", None)) + walk(getattr(c, "value", None)
                                                           if isinstance(c, FieldReplace)
                                                           and isinstance(c.value, Node)
                                                           else None):
                if n.node_id:
                    n.node_id = renum[n.node_id]
            if isinstance(c, FieldReplace):
                c.node = renum[c.node]
    assert diff(noqp_dec.stream, dec.stream, names=False, config=False) is None


def test_fba_body_vectors():
    src, dec = load(GPAC / "fba_body.bt"), load(GPAC / "fba_body_dec.bt")
    assert src.names == {"BODY": 1, "LARM": 2, "BAPN": 3, "WI": 4}
    aus = src.stream.access_units
    assert [a.time for a in aus] == [0, 1000, 2000]
    qp = aus[0].commands[0].root.fields["children"][0]
    assert qp.type == "QuantizationParameter"
    assert qp.fields == {"position3DQuant": True, "position3DMin": (-1.0, -1.0, -1.0),
                         "position3DMax": (1.0, 1.0, 1.0), "position3DNbBits": 12,
                         "normalQuant": False}
    c = aus[1].commands[0]
    assert isinstance(c, FieldReplace) and (c.node, c.field, c.value) == (3, "sacroiliac_tilt",
                                                                          200)
    r = aus[2].commands[0]
    assert isinstance(r, NodeReplace) and r.node == 4 and r.new.type == "BodySegmentConnectionHint"
    assert r.new.fields["secondVertexIdList"] == [2, 3]
    # GPAC's mis-decode of AU 2 (bifs.md 3.6): a NodeInsert of NULL into N0 (a Body)
    daus = dec.stream.access_units
    assert len(daus[2].commands) == 2
    ins = daus[2].commands[1]
    assert isinstance(ins, NodeInsert) and (ins.target, ins.node, ins.position) == (1, None, 0)
    # quantised values: within one 12-bit step of [-1, 1]
    d = diff(src.stream, dec.stream, abs_tol=2 / 4095, names=False, defaults=True, config=False)
    assert d == "access_units[2].commands: 1 != 2"


def test_pmf_sources_and_dec9_exact():
    for name in ("pmf_fdp_small", "pmf_face_mesh", "pmf_body_2000"):
        src = load(PMF / f"{name}.src.bt")
        assert src.config is None                       # no IOD: stream gets MP4Box defaults
        d9, d6 = load(PMF / f"{name}_dec9.bt"), load(PMF / f"{name}_dec.bt")
        assert d9.config.version == 2 and d9.config.use_predictive_mf_field
        assert d9.config.node_id_bits == (2 if name == "pmf_fdp_small" else 3)
        assert diff(d6.stream, d9.stream, rel_tol=5e-6, abs_tol=1e-6) is None
        assert diff(d6.stream, d9.stream) is not None   # 6 digits are not float32-exact
        assert src.names == d9.names
    d9 = load(PMF / "pmf_fdp_small_dec9.bt")
    fp = d9.stream.access_units[0].commands[0].root.fields["children"][1].fields["fdp"] \
        .fields["featurePointsCoord"]
    assert fp.node_id == 1
    assert fp.fields["point"][2] == (f32(0.498533726), f32(-0.248289347), 2.0)
    body = load(PMF / "pmf_body_2000.src.bt")
    pts = [n for n in walk(body.stream.access_units[0].commands[0].root)
           if n.type == "Coordinate"][0].fields["point"]
    assert len(pts) == 2000


def test_wrappers_have_iod_without_config():
    for p in [GPAC / "reimport_wrapper.bt", *PMF.glob("*_wrap.bt")]:
        doc = load(p)
        assert doc.config is None and doc.stream.access_units == []
        es = doc.iod["esDescr"][0]
        assert es["muxInfo"]["fileName"].endswith(".nhnt")
        assert es["decConfigDescr"]["objectTypeIndication"] in (1, 2)


@pytest.mark.parametrize("path", all_bt(), ids=lambda p: p.name)
def test_vector_write_read_identity(path):
    doc = load(path)
    text = write_bt(doc)
    again = read_bt(text, "written")
    assert diff(doc.stream, again.stream) is None
    assert again.names == doc.names
    assert write_bt(again) == text
    if doc.config is not None:
        assert again.config == doc.config


def test_written_style_matches_gpac_dump():
    text = write_bt(load(GPAC / "fba_face_noqp_dec.bt"))
    assert " fap DEF N0 FAP {\n" in text.replace("   fap", " fap")
    assert "\n        faceSceneGraphNode DEF N2 Shape {\n" in text
    assert "\n     USE N1\n" in text
    assert "\nAT 1000 {\n REPLACE N0.open_jaw BY 300\n REPLACE N0.viseme BY Viseme {\n" in text
    assert "fbacodec:ids" not in text       # N<k> names need no ID pragma


# --- floats ---------------------------------------------------------------------------------

def test_format_float32_shortest_round_trip():
    assert format_float32(0.5) == "0.5"
    assert format_float32(f32(0.1)) == "0.1"
    assert format_float32(f32(0.498533726)) == "0.49853373"   # shorter than the 9-digit dump
    assert format_float32(-0.0) == "-0"
    assert format_float32(3.4028234663852886e38) == "3.4028235e+38"
    for v in (f32(1 / 3), f32(1e-30), f32(123456.789), 1.401298464324817e-45):
        s = format_float32(v)
        assert f32(float(s)) == v
        assert len(s.replace("-", "").replace(".", "").split("e")[0]) <= 9


# --- hypothesis round trips -----------------------------------------------------------------

@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(streams())
def test_random_scene_write_read_identity(stream):
    text = write_bt(stream, config=stream.config)
    doc = read_bt(text, "generated")
    assert diff(stream, doc.stream, config=False) is None, text
    assert doc.config.node_id_bits == stream.config.node_id_bits
    assert doc.config.pixel_metric == stream.config.pixel_metric
    assert write_bt(doc.stream, config=doc.config) == text


def test_all_commands_round_trip():
    a = Node("Group", {}, 1, "G")
    b = Node("Transform", {"translation": (1.0, 2.0, 3.0)}, 2)
    a.fields["children"] = [b]
    fit = Node("FIT", {"FAPs": [1, 2]}, 3, "F")
    b.fields["children"] = [Node("Face", {"fit": fit})]
    tex = Node("ImageTexture", {"url": [ODUrl(5), "x.png", "od:no"]}, 4)
    b.fields["children"].append(Node("Shape", {"appearance": Node("Appearance",
                                                                  {"texture": tex})}))
    cmds = [
        NodeInsert(1, Node("WorldInfo", {"title": 'a "q" \\ b'}), 0),
        NodeInsert(1, Node("Group"), -1),
        NodeInsert(2, Node("Face", {"fit": fit}), 3),
        IndexedValueInsert(3, "FAPs", 7, 1), IndexedValueInsert(3, "FAPs", 8, -1),
        IndexedValueInsert(1, "children", Node("Group"), 0),
        IndexedValueReplace(3, "FAPs", -5, 0), IndexedValueDelete(3, "FAPs", -1),
        IndexedValueDelete(1, "children", 2),
        FieldReplace(2, "rotation", (0.0, 1.0, 0.0, f32(0.7))),
        FieldReplace(4, "url", [ODUrl(1023)]),
        MultipleReplace(2, {"scale": (2.0, 2.0, 2.0), "children": []}),
        MultipleIndexedReplace(3, "FAPs", {0: 1, 4: 2}),
        RouteInsert(Route(2, "translation", 2, "center", 1, "MOVE")),
        RouteInsert(Route(2, "scale", 2, "scale")),
        RouteReplace(1, 2, "scale", 2, "translation"), RouteDelete(1),
        GlobalQuantizer(Node("QuantizationParameter", {"position3DQuant": True})),
        GlobalQuantizer(None),
        NodeReplace(3, Node("FIT", {}, 3, "F2")), NodeReplace(2, None),
        NodeDelete(4), NodeDeleteEx(1),
        SceneReplace(Node("OrderedGroup", {"order": [1.0, 2.5]}, 9, "OG"),
                     [Route(9, "order", 9, "order")]),
        FieldReplace(9, "order", [3.0]),
    ]
    s = BifsStream(BifsConfig(node_id_bits=4, route_id_bits=1),
                   [AccessUnit(0, [SceneReplace(a)]), AccessUnit(500, cmds[:12], False),
                    AccessUnit(600, cmds[12:], True)])
    text = write_bt(s, config=s.config)
    doc = read_bt(text)
    assert diff(s, doc.stream, config=False) is None, diff(s, doc.stream, config=False)
    assert "INSERT AT G.children[0] WorldInfo" in text and "APPEND TO G.children Group" in text
    assert "INSERT F.FAPs[1] 7" in text and "APPEND F.FAPs 8" in text
    assert "DELETE F.FAPs[-1]" in text and "XDELETE G" in text and "GLOBALQP NULL" in text
    assert "RAP AT 600 {" in text and "\nAT 500 {" in text
    assert 'url [od:5 "x.png" "od:no"]' in text
    url = [n for n in walk(doc.stream.access_units[0].commands[0].root)
           if n.type == "ImageTexture"][0].fields["url"]
    assert url == [ODUrl(5), "x.png", "od:no"]


def test_od_urls_and_strings():
    doc = read_bt('Group { children [ Shape { appearance Appearance { texture ImageTexture {\n'
                  ' url [5 "od:7" "a\\"b\\\\c.png"] } } } ] }')
    tex = walk(doc.stream.access_units[0].commands[0].root)[-1]
    assert tex.fields["url"] == [ODUrl(5), ODUrl(7), 'a"b\\c.png']
    doc = read_bt('Group { children [ Shape { appearance Appearance { texture ImageTexture {\n'
                  ' url "x" } } } ] }')
    assert walk(doc.stream.access_units[0].commands[0].root)[-1].fields["url"] == ["x"]


def test_gpac_strings_only_escape_a_quote():
    """GPAC's dumps escape only a quote: a coded  & ' \\" > <  is dumped as "& ' \\\\" > <"
    (bifs-text-unicode_dec.bt); read with VRML escapes it is unterminated."""
    text = 'Group { children [ Shape { geometry Text { string ["a \\\\" b" "c\\\\d"] } } ] }'
    # read with VRML escapes, `\\"` ends the string and ` b"` is left over
    with pytest.raises(ParseError, match=r"1:59: expected a string \(Text.string\[1\]\), found 'b'"):
        read_bt(text)
    for kw in ({"gpac_strings": True}, {"mp4box": True}):
        doc = read_bt(text, **kw)
        assert walk(doc.stream.access_units[0].commands[0].root)[-1].fields["string"] == \
            ['a \\" b', "c\\\\d"]
    # the default still reads VRML escapes
    doc = read_bt('Group { children [ Shape { geometry Text { string "c\\\\d" } } ] }')
    assert walk(doc.stream.access_units[0].commands[0].root)[-1].fields["string"] == ["c\\d"]


@pytest.mark.skipif(not (SHARED / "vectors" / "gpac-suite").is_dir(), reason="no gpac-suite")
def test_gpac_dump_strings_read_back_to_the_coded_text():
    suite = SHARED / "vectors" / "gpac-suite"
    src = read_bt((suite / "bifs-text-unicode.bt").read_bytes().decode("latin-1"), mp4box=True)
    dec = read_bt((suite / "bifs-text-unicode_dec.bt").read_text("utf-8"), gpac_strings=True)

    def strings(doc):
        return [n.fields["string"] for n in walk(doc.stream.access_units[0].commands[0].root)
                if n.type == "Text"]
    assert ["& ' \\\" > <" in s for s in strings(dec)] == [True]
    assert strings(src) == strings(dec)


def test_route_names_in_dumps_and_for_mp4box():
    """GPAC's dumps call the route of ID k R<k-1> (bifs-command-animated-osmo4logo_dec.bt: its
    first route is R1, ID 2); MP4Box's loader numbers DEF'd routes in text order."""
    text = ("DEF T TimeSensor {} DEF P PositionInterpolator2D {}\n"
            "DEF R1 ROUTE T.fraction_changed TO P.set_fraction\n"
            "DEF X ROUTE T.fraction_changed TO P.set_fraction\n")
    text = "Group { children [ " + text.replace("\nDEF R1", " ] }\nDEF R1", 1)

    def ids(doc):
        return [r.route_id for r in doc.stream.access_units[0].commands[0].routes]
    assert ids(read_bt(text)) == [2, 1]
    assert ids(read_bt(text, mp4box=True)) == [1, 2]


def test_gpac_dump_forms():
    """Forms GPAC's dumps write (bifs-all_dec.bt, bifs-misc-hc-proto-depthgroup_dec.bt)."""
    text = """EXTERNPROTO Proto0 [ exposedField MFNode _field0 [] exposedField SFFloat _field1 1 ]
    ""lib.bt#GEOMETRY_PROTO""
EXTERNPROTO Proto0 [ exposedField SFBool _field0 TRUE ] ""urn:inet:gpac:builtin:X""
OrderedGroup { children [
  Proto0 { _field0 [ Shape {} ] }
  Proto0 { _field0 FALSE }
  BitWrapper { buffer "data:application/octet-string;base64,AaK4" }
  BitWrapper { buffer "data:application/octet-string;base64,dGVzdA==" }
  Shape { geometry IndexedFaceSet2D { coord DEF C Coordinate2D { point [0 0 1 1 2 2] } } }
] }
AT 10 { MULTIPLEINDREPLACE C.point [ 0 BY -20 0 2 BY 50 50 ] }
"""
    doc = read_bt(text)
    sr = doc.stream.access_units[0].commands[0]
    assert [p.extern_urls for p in sr.protos] == [["lib.bt#GEOMETRY_PROTO"],
                                                  ["urn:inet:gpac:builtin:X"]]
    kids = sr.root.fields["children"]
    # two PROTOs called Proto0: each instance takes the one whose interface fits its values
    assert kids[0].proto is sr.protos[0] and kids[1].proto is sr.protos[1]
    assert [k.fields["buffer"] for k in kids[2:4]] == ["\x01\xa2\xb8", "test"]
    mir = doc.stream.access_units[1].commands[0]
    assert mir.values == {0: (-20.0, 0.0), 2: (50.0, 50.0)}
    # MP4Box's loader reads an even run of hex digits in a byte field as bytes (bifs-all.bt)
    hexed = 'OrderedGroup { children [ BitWrapper { buffer "01A2B8" } ] }'
    assert read_bt(hexed, mp4box=True).stream.access_units[0].commands[0].root \
        .fields["children"][0].fields["buffer"] == "\x01\xa2\xb8"
    assert read_bt(hexed).stream.access_units[0].commands[0].root \
        .fields["children"][0].fields["buffer"] == "01A2B8"


def test_replace_scene_with_protos_and_proto_commands():
    text = """AT 0 { REPLACE SCENE BY PROTO A [ exposedField SFFloat w 1 ] { Shape {} }
  OrderedGroup { children [ A {} ] } }
AT 10 { INSERTPROTO [ PROTO B [] { Shape {} } ] DELETEPROTO [A 7] }
AT 20 { DELETEPROTO ALL }
"""
    st = read_bt(text).stream
    sr = st.access_units[0].commands[0]
    assert [p.name for p in sr.protos] == ["A"] and sr.root.fields["children"][0].proto is \
        sr.protos[0]
    ins, dele = st.access_units[1].commands
    assert [(p.name, p.proto_id) for p in ins.protos] == [("B", 2)] and dele.proto_ids == [1, 7]
    assert type(st.access_units[2].commands[0]).__name__ == "ProtoDeleteAll"
    with pytest.raises(ParseError, match="unknown node type 'A'"):
        read_bt(text.replace("AT 20 { DELETEPROTO ALL }", "AT 20 { DELETEPROTO ALL "
                                                            "INSERT AT N0.children[0] A {} }"))


def test_numbers_booleans_and_mf_forms():
    doc = read_bt("# comment\nGroup { children [ # c\n"
                  " QuantizationParameter { isLocal true position3DQuant FALSE "
                  "position3DNbBits 0x0C position3DMin -1e0, +.5 1.E1 }\n"
                  " Shape { geometry IndexedFaceSet { coordIndex 3 coord Coordinate "
                  "{ point 1 2 3 } } }\n"
                  " WorldInfo { info \"one\" }\n"
                  " Shape { geometry IndexedFaceSet { coord Coordinate { point [1 2 3 4 5 6] }"
                  " } }\n"
                  "] }", "n.bt")
    qp, s1, wi, s2 = doc.stream.access_units[0].commands[0].root.fields["children"]
    assert qp.fields == {"isLocal": True, "position3DQuant": False, "position3DNbBits": 12,
                         "position3DMin": (-1.0, 0.5, 10.0)}
    ifs = s1.fields["geometry"]
    assert ifs.fields["coordIndex"] == [3] and ifs.fields["coord"].fields["point"] == [(1.0, 2.0,
                                                                                        3.0)]
    assert wi.fields["info"] == ["one"]
    assert s2.fields["geometry"].fields["coord"].fields["point"] == [(1.0, 2.0, 3.0),
                                                                     (4.0, 5.0, 6.0)]
    # SFInt32 hex beyond INT32_MAX wraps (two's complement, as GPAC's %x)
    doc = read_bt("Group { children [ Face { fit FIT { FAPs [0xFFFFFFFF -2147483648] } } ] }")
    fit = walk(doc.stream.access_units[0].commands[0].root)[-1]
    assert fit.fields["FAPs"] == [-1, -(1 << 31)]


def test_vrml_file():
    doc = read_bt("#VRML V2.0 utf8\nTransform { translation 1 2 3 }\nDEF W WorldInfo {}\n",
                  "x.wrl")
    assert doc.vrml and doc.config is None
    root = doc.stream.access_units[0].commands[0].root
    assert root.type == "Group" and [c.type for c in root.fields["children"]] == ["Transform",
                                                                                   "WorldInfo"]
    assert doc.names == {"W": 1}
    doc = read_bt("#VRML V2.0 utf8\nGroup { }\n")
    assert doc.stream.access_units[0].commands[0].root.type == "Group"


def test_sfimage_text():
    from fbacodec.scene.bt import _Parser
    p = _Parser("2 1 3 0xFF0000 0x00FF00", "img")
    img = p.sf_value("SFImage", "test")
    assert img == SFImage(2, 1, 3, bytes.fromhex("FF000000FF00"))
    assert btdump.sf_text("SFImage", img) == "2 1 3 0xFF0000 0x00FF00"
    with pytest.raises(ParseError, match="pixel value 0x100 does not fit 1 components"):
        _Parser("1 1 1 0x100", "img").sf_value("SFImage", "t")
    with pytest.raises(ParseError, match="needs 1000000 pixels"):
        _Parser("1000 1000 1 1", "img").sf_value("SFImage", "t")


def test_routes_in_scene():
    text = ("Group { children [ DEF T Transform { } DEF U Transform { } ] }\n"
            "DEF R0 ROUTE T.translation_changed TO U.set_translation\n"
            "ROUTE T.scale TO U.scale\n")
    doc = read_bt(text)
    sr = doc.stream.access_units[0].commands[0]
    assert [(r.out_node, r.out_field, r.in_node, r.in_field, r.route_id) for r in sr.routes] == [
        (1, "translation", 2, "translation", 1), (1, "scale", 2, "scale", None)]
    assert doc.config is None and doc.stream.config.route_id_bits == 1
    assert doc.stream.config.node_id_bits == 2
    again = read_bt(write_bt(doc))
    assert diff(doc.stream, again.stream) is None


def test_id_pragma_when_text_order_differs():
    inner = Node("Transform", {}, 1, "HEAD")
    root = Node("Group", {"children": [Node("Shape", {}, 2, "SH"), inner]})
    s = BifsStream(BifsConfig(node_id_bits=2), [AccessUnit(0, [SceneReplace(root)])])
    text = write_bt(s)
    assert "# fbacodec:ids SH=2 HEAD=1" in text
    doc = read_bt(text)
    assert doc.names == {"SH": 2, "HEAD": 1}
    assert diff(s, doc.stream, config=False) is None
    assert read_bt(text.split("\n", 1)[1]).names == {"SH": 1, "HEAD": 2}   # MP4Box's numbering


def test_mixed_names_take_free_ids():
    doc = read_bt("Group { children [ DEF A WorldInfo {} DEF N0 WorldInfo {} DEF B WorldInfo {} "
                  "] }")
    assert doc.names == {"A": 2, "N0": 1, "B": 3}


# --- malformed input ------------------------------------------------------------------------

BAD = [
    # (text, line, column, message fragment)
    ("Group {\n children [\n  Shape {\n ]\n}\n", 4, 2, "expected a field name of Shape or '}'"),
    ("Group {\n children [\n  Shape {\n", 4, 1, "found end of file"),
    ("Group {\n foo 1\n}\n", 2, 2, "unknown field 'foo' of node Group"),
    ("Group { children [\n Transform {\n  translation 0 1.2.3 0 } ] }", 3, 17,
     "bad number '1.2.3'"),
    ("Group { children [\n Transform {\n  translation 0 0.25\n  children [] } ] }", 4, 3,
     "expected a number (Transform.translation, SFVec3f component 3 of 3), found 'children'"),
    ("Group { children [\n  USE NOPE\n] }", 2, 7, "USE of undefined name 'NOPE'"),
    ("Group { children [ Blob { } ] }", 1, 20, "unknown node type 'Blob'"),
    ("PROTO X [ field SFFoo a 0 ] { }\nGroup { }", 1, 17, "unknown field type"),
    ("Group { }\n}", 2, 1, "expected a node, ROUTE or AT block, found '}'"),
    ('Group { children [ WorldInfo { title "abc } ] }', 1, 38, "unterminated string"),
    ("Group { children [ Face { fap Viseme { } } ] }", 1, 31,
     "node Viseme is not valid in Face.fap (expects SFFAPNode)"),
    ("Group { children [ Face { fit FIT { FAPs [1 2.5] } } ] }", 1, 45,
     "expected an integer (FIT.FAPs[1]), found number 2.5"),
    ("Group { children [ Shape { geometry IndexedFaceSet { coord Coordinate {\n"
     " point [1 2 3, 4 5] } } } ] }", 2, 19,
     "expected a number (Coordinate.point[1], SFVec3f component 3 of 3), found ']'"),
    ("Group { children [ QuantizationParameter { isLocal yes } ] }", 1, 52,
     "expected TRUE or FALSE (QuantizationParameter.isLocal)"),
    ("Group { }\nAT 10 {\n REPLACE X.f BY 1\n}", 3, 10, "undefined node name 'X'"),
    ("Group { children [ DEF A Group {} ] }\nAT 10 {\n REPLACE A.color BY 1\n}", 3, 12,
     "unknown field 'color' of node Group"),
    ("Group { children [ DEF A Group {} ] }\nAT 10 {\n FROB A\n}", 3, 2, "unknown command 'FROB'"),
    ("Transform { }", 1, 1, "node Transform cannot be the scene root"),
    ("Group { children [ Face { fit FIT { FAPs [99999999999] } } ] }", 1, 43,
     "integer 99999999999 out of SFInt32 range"),
    ("Group { children [ Shape { geometry IndexedFaceSet { coord Coordinate {\n"
     " point [1e39 0 0] } } } ] }", 2, 9,
     "1e39 is out of float32 range"),
    ("Group { children [ DEF A Group {} DEF A Group {} ] }", 1, 39, "name 'A' is DEF'd twice"),
]


@pytest.mark.parametrize("text,line,col,msg", BAD)
def test_malformed(text, line, col, msg):
    with pytest.raises(ParseError) as ei:
        read_bt(text, "bad.bt")
    e = ei.value
    assert msg in e.message, e.message
    assert (e.source, e.line, e.column) == ("bad.bt", line, col), str(e)
    assert str(e).startswith(f"bad.bt:{line}:{col}: ")


def test_deep_nesting_is_a_limit_error():
    text = "Group { children [ " * 400 + "] }" * 400
    with pytest.raises(LimitError, match="nested deeper than max_depth: 201 exceeds the limit "
                                         "max_depth = 200") as e:
        read_bt(text)
    assert (e.value.line, e.value.column) == (1, 1 + 19 * 200)


def test_truncations_never_crash():
    text = need(GPAC / "fba_body.bt").read_text()
    for cut in range(0, len(text), 7):
        try:
            read_bt(text[:cut], "cut")
        except ParseError as e:
            assert e.line is not None


from hypothesis import strategies as st  # noqa: E402

_PIECES = ["Group", "{", "}", "[", "]", "children", "DEF", "USE", "A", "B", "NULL", "Face",
           "fap", "FAP", "open_jaw", "1", "-2.5e3", "0x1F", '"s"', '"', "AT", "100", "REPLACE",
           "A.open_jaw", "BY", "ROUTE", "TO", "Coordinate", "point", ",", "#c\n", "\n", "TRUE",
           "INSERT", "APPEND", "DELETE", "Transform", "translation", ".", "PROTO", "1.2.3"]


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from(_PIECES), max_size=40))
def test_random_token_soup_gives_parse_error_or_scene(pieces):
    try:
        doc = read_bt(" ".join(pieces), "soup")
    except ParseError as e:
        assert e.line is not None and e.column is not None
    else:
        assert write_bt(doc) is not None


def test_write_names_and_iod_arguments():
    t = Node("Transform", {"translation": (0.0, f32(0.1), 0.0)}, 1)
    s = BifsStream(BifsConfig(), [AccessUnit(0, [SceneReplace(Node("Group", {"children": [t]}))]),
                                  AccessUnit(40, [NodeDelete(1)], False)])
    text = write_bt(s, names={"HEAD": 1})
    assert "DEF HEAD Transform {" in text and "DELETE HEAD" in text
    assert "translation 0 0.1 0" in text and not text.startswith("InitialObjectDescriptor")
    cfg = BifsConfig(version=2, node_id_bits=5, pixel_metric=True, pixel_width=176,
                     pixel_height=144)
    text = write_bt(s, config=cfg)
    assert text.startswith("InitialObjectDescriptor {\n objectDescriptorID 1\n")
    assert " decSpecificInfo BIFSv2Config {\n" in text and "pixelWidth 176" in text
    doc = read_bt(text)
    assert doc.config == cfg and doc.names == {"N0": 1}
    # the IOD of a document is kept; its BIFSConfig is replaced by the config written
    wrap = load(GPAC / "reimport_wrapper.bt")
    text = write_bt(s, config=BifsConfig(node_id_bits=1), iod=wrap.iod)
    again = read_bt(text)
    assert again.iod["esDescr"][0]["muxInfo"] == {"_type": "MuxInfo",
                                                  "fileName": "fba_face_qp.nhnt"}
    assert again.config == BifsConfig(node_id_bits=1)


def test_names_bt_cannot_carry_fall_back_to_auto_names():
    from fbacodec.errors import FormatWarning
    kids = [Node("WorldInfo", {}, 1, "two words"), Node("WorldInfo", {}, 2, "TO"),
            Node("WorldInfo", {}, 3, "N7"), Node("WorldInfo", {}, 4, "ok"),
            Node("WorldInfo", {}, 5, "ok"), Node("WorldInfo", {}, 6, "a=b")]
    s = BifsStream(BifsConfig(node_id_bits=3), [AccessUnit(0, [SceneReplace(
        Node("Group", {"children": kids}))])])
    with pytest.warns(FormatWarning) as rec:
        text = write_bt(s)
    msgs = [str(r.message) for r in rec]
    assert len(msgs) == 4
    assert "'two words' of node ID 1 is not a BT name; written as N0" in msgs[0]
    assert "'N7' of node ID 3 would mean ID 8" in msgs[2]
    assert "'ok' of node ID 5 already names ID 4" in msgs[3]
    doc = read_bt(text)
    assert doc.names == {"N0": 1, "N1": 2, "N2": 3, "ok": 4, "N4": 5, "a=b": 6}
    assert diff(s, doc.stream, names=False, config=False) is None
