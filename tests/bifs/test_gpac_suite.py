"""GPAC's own BIFS test suite (../shared/vectors/gpac-suite, issue 9): every scene decoded from
its NHNT triple and compared with MP4Box's decode, every .bt encoded and compared byte for byte
with MP4Box's AUs (scripts/gpac_suite_report.py does the work and prints the table)."""

from __future__ import annotations

import importlib.util

import pytest

from paths import ROOT, SHARED

SUITE = SHARED / "vectors" / "gpac-suite"
pytestmark = pytest.mark.skipif(not (SUITE / "manifest.json").is_file(),
                                reason=f"GPAC suite not found in {SUITE}")

# what fbacodec reaches today (a ratchet: raise it when more scenes pass, never lower it)
MIN_DECODED = 189
MIN_ENCODED = 189


def _report():
    spec = importlib.util.spec_from_file_location("gpac_suite_report",
                                                  ROOT / "scripts" / "gpac_suite_report.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def results():
    rep = _report()
    res = rep.run_suite(SUITE)
    print("\n" + rep.table(res))
    return rep, res


def test_every_scene_is_checked(results):
    rep, res = results
    names = {e["name"] for e in rep.manifest(SUITE)}
    assert {r["name"] for r in res} == names and len(names) == 192
    unchecked_dec = {r["name"] for r in res if r["decode"] == "unchecked"}
    assert unchecked_dec == {"bifs-3D-positioning-lod", "bifs-keynavigator",
                             "bifs-misc-cyclic-graph"}
    assert {r["name"] for r in res if r["encode"] == "unchecked"} == {"bifs-all", "bifs_subs"}


def test_no_scene_crashes(results):
    """Every failure is a typed refusal (FbaCodecError naming what is not supported) or a
    reported difference, never a traceback."""
    _, res = results
    crashes = [(r["name"], side, r[f"{side}_detail"]) for r in res
               for side in ("decode", "encode") if r[side] == "crash"]
    assert crashes == []


def test_refusals_say_why(results):
    _, res = results
    for r in res:
        for side in ("decode", "encode"):
            if r[side] == "refused":
                assert r[f"{side}_detail"].split(":")[0].endswith("Error"), r
                assert len(r[f"{side}_detail"]) > 20, r


def test_decoded_and_encoded_counts(results):
    rep, res = results
    s = rep.summary(res)
    assert s["decode"]["checkable"] == 189 and s["encode"]["checkable"] == 190
    assert s["decode"]["ok"] >= MIN_DECODED, rep.table(res, verbose=True)
    assert s["encode"]["ok"] >= MIN_ENCODED, rep.table(res, verbose=True)


@pytest.mark.parametrize("name", ["bifs-2D-background-background2D-bind",
                                  "bifs-misc-non-linear-parsing-conditional"])
def test_command_buffers_exact_both_ways(results, name):
    """Conditional buffers: decoded after the AU (the non-linear scene names nodes and routes
    DEF'd after the Conditional) and encoded to MP4Box's bytes."""
    _, res = results
    r = next(r for r in res if r["name"] == name)
    assert (r["decode"], r["encode"]) == ("ok", "ok"), r


def test_command_buffer_contents():
    from fbacodec.bifs.codec import decode_stream
    from fbacodec.bifs.config import iter_scene_nodes
    from fbacodec.containers.nhnt import read_nhnt
    from fbacodec.scene.model import FieldReplace, RouteDelete
    st = decode_stream(read_nhnt(SUITE / "bifs-misc-non-linear-parsing-conditional"))
    conds = [n for n in iter_scene_nodes(st.access_units[0].commands[0].root)
             if n.type == "Conditional"]
    second = conds[1].fields["buffer"]
    assert [type(c) for c in second] == [FieldReplace, RouteDelete, RouteDelete]
    assert second[0].field == "point" and second[0].value[1] == (-50.0, 100.0)
    assert [c.route_id for c in second[1:]] == [1, 2]


def test_buffer_gpac_cannot_read():
    """GPAC's end-of-AU list guard makes its decoder fail on this buffer (its dump shows it
    empty): gpac_compat reproduces that with a warning; the default decoding reads it."""
    from fbacodec.bifs.codec import decode_stream
    from fbacodec.bifs.config import iter_scene_nodes
    from fbacodec.containers.nhnt import read_nhnt
    from fbacodec.errors import FormatWarning
    from fbacodec.scene.model import ODUrl

    def buffers(**kw):
        st = decode_stream(read_nhnt(SUITE / "bifs-media-imagetexture-url-change"), **kw)
        return [n.fields["buffer"] for n in iter_scene_nodes(st.access_units[0].commands[0].root)
                if n.type == "Conditional"]

    plain = buffers()
    assert [[(c.field, c.value) for c in b] for b in plain] == [[("url", [ODUrl(20)])],
                                                                [("url", [ODUrl(10)])]]
    with pytest.warns(FormatWarning, match="cannot read this command buffer"):
        assert buffers(gpac_compat=True) == [[], []]


@pytest.mark.parametrize("name", ["bifs-proto-simple", "bifs-proto-nested",
                                  "bifs-externproto-simple-lib"])
def test_protos_exact_both_ways(results, name):
    _, res = results
    r = next(r for r in res if r["name"] == name)
    assert (r["decode"], r["encode"]) == ("ok", "ok"), r


def test_proto_structure():
    from fbacodec.bifs.codec import decode_stream
    from fbacodec.containers.nhnt import read_nhnt
    from fbacodec.scene.model import IS
    st = decode_stream(read_nhnt(SUITE / "bifs-proto-simple"))
    sr = st.access_units[0].commands[0]
    (p,) = sr.protos
    assert p.proto_id == 1 and p.name == "Proto0" and len(p.fields) == 9
    assert [f.event for f in p.fields] == ["exposedField"] * 9
    assert p.fields[8].type == "SFNode" and p.fields[1].default == (1.0, 1.0)
    (body,) = p.body
    assert body.type == "Transform2D" and body.fields["rotationAngle"] == IS("_field2")
    inst = sr.root.fields["children"][2]
    assert inst.proto is p and inst.fields["_field0"] == (-100.0, 0.0)
    assert inst.fields["_field8"].type == "Rectangle"


def test_mp4box_node_numbering():
    """MP4Box's BT loader: N<k> (k >= 1) takes ID k+1 if free, N0 and other names the first
    free ID from (IDs given so far) + 1 (suite: bifs-interpolation-timesensor-enabled names
    N3, N2, N0, N4 and its dump shows them as IDs 4, 3, 5, 6); the default reading keeps
    N<k> = ID k+1 for GPAC's dumps."""
    from fbacodec.scene.bt import read_bt
    text = (SUITE / "bifs-interpolation-timesensor-enabled.bt").read_text("utf-8")
    gp = read_bt(text, mp4box=True).names
    assert {k: gp[k] for k in ("N3", "N2", "N0", "N4")} == {"N3": 4, "N2": 3, "N0": 5, "N4": 6}
    plain = read_bt(text).names
    assert {k: plain[k] for k in ("N3", "N2", "N0", "N4")} == {"N3": 4, "N2": 3, "N0": 1,
                                                              "N4": 5}
    # and the numbering is what makes the bytes MP4Box's
    _, res = results_for("bifs-interpolation-timesensor-enabled")
    assert res == ("ok", "gpac_compat")


def results_for(name):
    rep = _report()
    r = rep.check_scene({"name": name}, SUITE)
    return r["decode"], (r["encode"], r["encode_detail"])


def test_mp4box_string_escapes():
    """MP4Box's loader ends a string at the first quote not right after a backslash and drops
    only a backslash before the quote (suite: bifs-text-unicode writes "& ' \\\\" > <", MP4Box
    codes & ' \\" > <); the default reading keeps VRML's escapes (\\\\ is one backslash)."""
    from fbacodec.scene.bt import read_bt
    src = r'''Group { children [ Shape { geometry Text { string ["& ' \\" > <" "a\\b" "c\"d"] } } ] }'''
    doc = read_bt(src, mp4box=True)
    text = doc.stream.access_units[0].commands[0].root.fields["children"][0].fields["geometry"]
    assert text.fields["string"] == ["& ' \\\" > <", "a\\\\b", 'c"d']
    plain = read_bt(r'''Group { children [ Shape { geometry Text { string ["a\\b" "c\"d"] } } ] }''')
    text = plain.stream.access_units[0].commands[0].root.fields["children"][0].fields["geometry"]
    assert text.fields["string"] == ["a\\b", 'c"d']


@pytest.mark.parametrize("name", ["bifs-misc-UTF16-input", "bifs-text-unicode"])
def test_latin1_scenes_encode_with_mp4box_strings(name):
    """The two Latin-1 scenes (non-ASCII text, a backslash before a quote): read as MP4Box
    reads them, they encode to MP4Box's bytes (BIFSConfig and every AU)."""
    from fbacodec.containers.nhnt import read_nhnt
    from fbacodec.scene.bt import read_bt
    from fbacodec.scene.files import encode_scene
    ref = read_nhnt(SUITE / name)
    doc = read_bt((SUITE / f"{name}.bt").read_bytes().decode("latin-1"), mp4box=True)
    enc = encode_scene(doc.stream, doc.config)
    assert enc.dsi == ref.dsi and len(enc.samples) == len(ref.samples)
    assert all(a.data == b.data for a, b in zip(enc.samples, ref.samples))


def test_indexed_replace_by_null():
    """REPLACE N.children[i] BY NULL: the element is coded as an SFNode, NULL included (suite:
    bifs-command-route-add-children, now exact both ways)."""
    from fbacodec.bifs.codec import decode_stream, encode_stream
    from fbacodec.scene.bt import read_bt
    from fbacodec.scene.model import IndexedValueReplace
    doc = read_bt("Group { children [ DEF T Transform2D { children [ Group {} ] } ] }\n"
                  "AT 100 { REPLACE T.children[0] BY NULL }")
    (cmd,) = doc.stream.access_units[1].commands
    assert isinstance(cmd, IndexedValueReplace) and cmd.value is None and cmd.position == 0
    back = decode_stream(encode_stream(doc.stream))
    (cmd2,) = back.access_units[1].commands
    assert isinstance(cmd2, IndexedValueReplace) and cmd2.value is None
    assert results_for("bifs-command-route-add-children") == ("ok", ("ok", "plain"))


def test_od_command_with_open_braces_is_skipped():
    """GPAC's dump of an ociDescr DefaultDescriptor leaves braces open; the OD command is
    skipped by its square brackets, so the scene stream after it is read (suite:
    bifs-timeline-mediasensor-segment, now decoded exactly)."""
    from fbacodec.scene.bt import read_bt
    doc = read_bt("Group {}\nAT 10 {\n UPDATE OD [\n  ObjectDescriptor {\n   ociDescr [\n"
                  "    DefaultDescriptor {\n     data \n   ]\n  }\n ]\n"
                  " REPLACE SCENE BY OrderedGroup {}\n}\n")
    assert [type(c).__name__ for c in doc.stream.access_units[1].commands] == ["SceneReplace"]
    assert results_for("bifs-timeline-mediasensor-segment")[0] == "ok"


def test_at_blocks_of_other_streams_are_skipped():
    """AT t IN <ES_ID>: the main scene stream's blocks (the IOD's first scene ES_Descriptor)
    are read, another stream's skipped with one warning; bifs-linking-animationstream (a
    second BIFS stream, ES 5) and bifs-misc-sub-import are then exact both ways."""
    from fbacodec.errors import FormatWarning, ParseError
    from fbacodec.scene.bt import read_bt
    iod = ("InitialObjectDescriptor { objectDescriptorID 1 esDescr [ ES_Descriptor { ES_ID 7 "
           "decConfigDescr DecoderConfigDescriptor { streamType 3 } } ] }\n")
    src = iod + ("AT 0 IN 7 { REPLACE SCENE BY Group {} }\n"
                 "AT 40 IN 9 { REPLACE SCENE BY OrderedGroup {} }\n"
                 "AT 80 IN 7 { REPLACE SCENE BY OrderedGroup {} }\n")
    with pytest.warns(FormatWarning, match="ES_ID 9"):
        doc = read_bt(src)
    assert [au.time for au in doc.stream.access_units] == [0, 80]
    with pytest.raises(ParseError, match="an ES_ID after AT"):
        read_bt(iod + "AT 0 IN x { }")
    for name in ("bifs-linking-animationstream", "bifs-misc-sub-import"):
        dec, (enc, _) = results_for(name)
        assert (dec, enc) == ("ok", "ok"), name


def test_gpac_dump_of_default_descriptors():
    """GPAC dumps a DefaultDescriptor unclosed ("DefaultDescriptor {", at most "data" without a
    value); the IOD around it is still read (suite: bifs-od-language-code and
    bifs-timeline-mediacontrol-inline-segments-inline now decode exactly)."""
    from fbacodec.scene.bt import read_bt
    iod = ("InitialObjectDescriptor {\n objectDescriptorID 1\n esDescr [\n  ES_Descriptor {\n"
           "   ES_ID 3\n   decConfigDescr DecoderConfigDescriptor { streamType 3 }\n"
           "   langDescr DefaultDescriptor {\n  }\n ]\n ociDescr [\n  DefaultDescriptor {\n"
           "  DefaultDescriptor {\n   data \n ]\n}\nGroup {}\n")
    doc = read_bt(iod)
    es = doc.iod["esDescr"][0]
    assert es["ES_ID"] == 3 and es["langDescr"] == {"_type": "DefaultDescriptor"}
    assert len(doc.iod["ociDescr"]) == 2
    closed = read_bt('InitialObjectDescriptor { ociDescr [ DefaultDescriptor { data "x" } ] }\n'
                     "Group {}")
    assert closed.iod["ociDescr"][0]["data"] == "x"
    for name in ("bifs-od-language-code", "bifs-timeline-mediacontrol-inline-segments-inline"):
        assert results_for(name)[0] == "ok", name
