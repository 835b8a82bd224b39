"""Focused tests for the constructs behind the GPAC-suite encode fixes of issue 9 (not Script):
each one on a small scene of our own, and, where the suite is present, byte for byte against
MP4Box's encoding of the suite scene that showed it."""

from __future__ import annotations

import warnings

import pytest

from paths import GPAC_SUITE

from fbacodec.containers.nhnt import read_nhnt
from fbacodec.scene.bt import read_bt
from fbacodec.scene.files import encode_scene, mp4box_config, scene_output_files
from fbacodec.scene.model import SceneReplace


def suite_scene(name: str):
    """(BT document read as MP4Box reads it, MP4Box's EncodedStream) of a suite scene."""
    if not (GPAC_SUITE / f"{name}.nhnt").is_file():
        pytest.skip(f"GPAC suite scene {name} not available")
    raw = (GPAC_SUITE / f"{name}.bt").read_bytes()
    text = raw.decode("utf-16") if raw.startswith(b"\xff\xfe") else raw.decode("latin-1")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        doc = read_bt(text, f"{name}.bt", mp4box=True)
    return doc, read_nhnt(GPAC_SUITE / name)


def encode_like_mp4box(doc):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return encode_scene(doc.stream, mp4box_config(doc.stream, doc.config), gpac_compat=True)


def assert_same_bytes(enc, ref):
    assert enc.dsi == ref.dsi
    assert [(s.time, s.data) for s in enc.samples] == [(s.time, s.data) for s in ref.samples]


# --- a BT file without a scene node still has a SceneReplace in AU 0 -------------------------

IOD_ONLY = """InitialObjectDescriptor {
 objectDescriptorID 1
 URLString "elsewhere"
}
"""


def test_iod_only_file_has_an_empty_scene_replace():
    doc = read_bt(IOD_ONLY)
    [au] = doc.stream.access_units
    assert au.time == 0 and au.is_rap
    [cmd] = au.commands
    assert isinstance(cmd, SceneReplace) and cmd.root is None and cmd.routes == []


def test_empty_text_and_wrappers_stay_empty():
    assert read_bt("").stream.access_units == []
    wrapper = """InitialObjectDescriptor { esDescr [ ES_Descriptor { ES_ID 1
      decConfigDescr DecoderConfigDescriptor { streamType 3 objectTypeIndication 1 }
      muxInfo MuxInfo { fileName "scene.nhnt" } } ] }"""
    assert read_bt(wrapper).stream.access_units == []


def test_at_blocks_without_scene_get_the_scene_replace_first():
    doc = read_bt("AT 500 { REPLACE SCENE BY OrderedGroup {} }")
    assert [(au.time, type(au.commands[0]).__name__, au.commands[0].root is None)
            for au in doc.stream.access_units] == [(0, "SceneReplace", True),
                                                  (500, "SceneReplace", False)]
    only_at = read_bt("AT 0 { REPLACE SCENE BY OrderedGroup {} }")
    assert len(only_at.stream.access_units) == 1      # no second, empty SceneReplace
    assert only_at.stream.access_units[0].commands[0].root.type == "OrderedGroup"


def test_suite_remoteiod_bytes():
    doc, ref = suite_scene("bifs-remoteiod")
    assert_same_bytes(encode_like_mp4box(doc), ref)


# --- no BIFSConfig in the source: MP4Box's scene context is pixel-metric ----------------------

NO_CONFIG = "OrderedGroup { children [ Transform2D { translation 10 20 } ] }"


def test_mp4box_config_pixel_metric_only_without_source_config():
    doc = read_bt(NO_CONFIG)
    assert doc.config is None and not doc.stream.config.pixel_metric
    assert mp4box_config(doc.stream, None).pixel_metric
    given = read_bt("InitialObjectDescriptor { esDescr [ ES_Descriptor { ES_ID 1 decConfigDescr "
                    "DecoderConfigDescriptor { streamType 3 decSpecificInfo BIFSConfig { "
                    "isCommandStream true } } } ] }\n" + NO_CONFIG)
    assert given.config is not None and not mp4box_config(given.stream, given.config).pixel_metric


def test_gpac_compat_output_sets_pixel_metric():
    doc = read_bt(NO_CONFIG)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plain = scene_output_files(doc.stream, doc.config, "x.nhnt")
        compat = scene_output_files(doc.stream, doc.config, "x.nhnt", gpac_compat=True)
    info = ({p.rsplit(".", 1)[1]: d for p, d in plain},
            {p.rsplit(".", 1)[1]: d for p, d in compat})
    # 5 bits nodeIDbits 1, 5 bits routeIDbits 0, isCommandStream, pixelMetric, hasSize 0
    assert info[0]["info"] == bytes.fromhex("0820")
    assert info[1]["info"] == bytes.fromhex("0830")
    assert info[0]["media"] == info[1]["media"]


@pytest.mark.parametrize("name", ["bifs-externproto-mfurl-lib", "bifs-remoteiod"])
def test_suite_scenes_without_bifsconfig(name):
    doc, ref = suite_scene(name)
    assert doc.config is None
    assert_same_bytes(encode_like_mp4box(doc), ref)


# --- MP4Box's node numbering: the scene graph's next available ID ----------------------------

def test_next_available_id_is_the_first_gap_above_the_smallest():
    from fbacodec.scene.bt import _next_available_id
    assert _next_available_id(set()) == 1
    assert _next_available_id({1, 2, 3}) == 4
    assert _next_available_id({3, 4, 6}) == 5          # 1 and 2 stay free
    assert _next_available_id({2, 3, 4, 5, 6, 7, 8, 10, 11}) == 9


def ids_of(text: str) -> dict[str, int]:
    return read_bt(text, mp4box=True).names


def test_mp4box_numbering_of_n0_and_other_names():
    # N1..N7 and N9 take k+1; N0 (and any other name) the first gap above the smallest ID
    names = " ".join(f"DEF N{k} Transform2D {{}}" for k in (1, 2, 3, 4, 5, 6, 7, 9))
    ids = ids_of(f"OrderedGroup {{ children [ {names} DEF N0 Transform2D {{}} "
                 f"DEF Other Transform2D {{}} ] }}")
    assert ids["N0"] == 9 and ids["Other"] == 11 and ids["N9"] == 10
    # a name before any N<k>: ID 1; then N0 gets 2 and N1 finds 2 taken
    ids = ids_of("OrderedGroup { children [ DEF A Transform2D {} DEF N0 Transform2D {} "
                 "DEF N1 Transform2D {} ] }")
    assert ids == {"A": 1, "N0": 2, "N1": 3}
    # IDs below the smallest one in use are not handed out
    ids = ids_of("OrderedGroup { children [ DEF N4 Transform2D {} DEF B Transform2D {} ] }")
    assert ids == {"N4": 5, "B": 6}


@pytest.mark.parametrize("name", ["bifs-2D-interactivity-keysensor",
                                  "bifs-2D-positioning-transformmatrix2D",
                                  "bifs-interpolation-timesensor-enabled"])
def test_suite_scenes_with_mp4box_numbering(name):
    doc, ref = suite_scene(name)
    assert_same_bytes(encode_like_mp4box(doc), ref)


# --- MP4Box's route numbering: INSERT ROUTE DEF R<k> takes k+1 -------------------------------

ROUTE_SCENE = """OrderedGroup { children [ DEF TS TimeSensor {} DEF SI ScalarInterpolator {}
  Shape { appearance Appearance { material DEF M Material2D {} } } ] }
DEF First ROUTE TS.fraction_changed TO SI.set_fraction
AT 1000 {
 INSERT ROUTE DEF R3 SI.value_changed TO M.transparency
 INSERT ROUTE DEF Other TS.fraction_changed TO SI.set_fraction
 INSERT ROUTE DEF R4 TS.fraction_changed TO SI.set_fraction
}
AT 2000 {
 DELETE ROUTE R3
 INSERT ROUTE DEF R3 SI.value_changed TO M.transparency
}
"""


def test_mp4box_route_numbering():
    doc = read_bt(ROUTE_SCENE, mp4box=True)
    # First: a scene route, max route ID + 1 = 1; R3 -> 4; Other: the "max defined" ID (4)
    # + 1 = 5; R4 -> 5 is taken: 6; R3 again keeps 4
    assert doc.route_names == {"First": 1, "R3": 4, "Other": 5, "R4": 6}
    ids = [getattr(c, "route", None) and c.route.route_id
           for au in doc.stream.access_units[1:] for c in au.commands]
    assert ids == [4, 5, 6, None, 4]
    # the default reading (GPAC's dumps): R<k> is ID k+1, other names the free IDs in order
    assert read_bt(ROUTE_SCENE).route_names == {"First": 1, "R3": 4, "Other": 2, "R4": 5}


@pytest.mark.parametrize("name", ["bifs-command-animated-osmo4logo", "bifs-command-delete-route",
                                  "bifs-command-insert-route"])
def test_suite_scenes_with_mp4box_route_numbering(name):
    doc, ref = suite_scene(name)
    assert_same_bytes(encode_like_mp4box(doc), ref)


# --- GPAC's loader: forward USE, a USE inside its own DEF, a node type without braces --------

def test_forward_use_is_the_node_defined_later():
    doc = read_bt("OrderedGroup { children [ DEF A Switch { choice [ USE B ] } "
                  "DEF B Transform2D { translation 1 2 } ] }")
    a, b = doc.stream.access_units[0].commands[0].root.fields["children"]
    assert a.fields["choice"][0] is b and b.fields["translation"] == (1.0, 2.0)
    assert b.node_id == doc.names["B"]


def test_forward_use_takes_its_mp4box_id_at_the_use():
    text = ("OrderedGroup { children [ DEF N1 Switch { choice [ USE Late ] } "
            "DEF Early Transform2D {} DEF Late Transform2D {} ] }")
    # MP4Box: N1 -> 2, Late (at the USE) -> 3, Early -> 4; the default reading numbers DEFs
    assert read_bt(text, mp4box=True).names == {"N1": 2, "Late": 3, "Early": 4}
    assert read_bt(text).names == {"N1": 2, "Early": 1, "Late": 3}


def test_forward_use_errors():
    import re as _re
    from fbacodec.errors import ParseError
    for bad, why in [("OrderedGroup { children [ USE X ] }", "USE of undefined name 'X'"),
                     ("OrderedGroup { children [ Switch { choice [ USE X ] } "
                      "DEF X Material2D {} ] }", "not valid"),
                     ("DEF X OrderedGroup { children [ ] }\nAT 10 { REPLACE X.children BY "
                      "[ USE Y ] }", "USE of undefined name 'Y'")]:
        with pytest.raises(ParseError, match=_re.escape(why)):
            read_bt(bad)


CYCLE = """OrderedGroup { children [ DEF TR Transform2D { children [
  Shape { geometry Circle { radius 60 } }
  Transform2D { scale 0.9 0.9 children [ USE TR ] } ] } ] }"""


def test_use_inside_its_own_def_is_a_cycle_that_round_trips():
    from fbacodec.bifs.codec import decode_stream
    from fbacodec.scene.scenejson import scene_from_json, scene_to_json
    doc = read_bt(CYCLE)
    tr = doc.stream.access_units[0].commands[0].root.fields["children"][0]
    assert tr.fields["children"][1].fields["children"][0] is tr
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")         # TR's name is not transmitted
        enc = encode_scene(doc.stream, doc.config)
    back = decode_stream(enc)
    tr2 = back.access_units[0].commands[0].root.fields["children"][0]
    assert tr2.fields["children"][1].fields["children"][0] is tr2
    assert encode_scene(back, back.config).samples[0].data == enc.samples[0].data
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        js, _ = scene_from_json(scene_to_json(back))
        assert encode_scene(js, js.config).samples[0].data == enc.samples[0].data


def test_node_type_without_braces_is_an_empty_node():
    doc = read_bt("OrderedGroup { children [ DEF B Shape { geometry Box {} } "
                  "Transform { children [ USE B Shape ] } ] }")
    t = doc.stream.access_units[0].commands[0].root.fields["children"][1]
    use, empty = t.fields["children"]
    assert use.fields and empty.type == "Shape" and empty.fields == {}


@pytest.mark.parametrize("name", ["bifs-keynavigator", "bifs-misc-cyclic-graph",
                                  "bifs-3D-positioning-gravity"])
def test_suite_scenes_gpac_loader_constructs(name):
    doc, ref = suite_scene(name)
    assert_same_bytes(encode_like_mp4box(doc), ref)


# --- GPAC words: quotes glued to text only toggle quoting, to the end of the line -------------

def test_glued_quotes_in_descriptors_and_od_commands():
    with pytest.warns(Warning, match="OD stream"):
        doc = _glued()
    assert doc.iod["URLString"] == "http://host/a.mp4"
    [au] = doc.stream.access_units               # the OD command is skipped, AU 0 stays one
    assert len(au.commands) == 1


def _glued():
    return read_bt('InitialObjectDescriptor {\n objectDescriptorID 1\n'
                   ' URLString ""http://host/a.mp4"\n}\n'
                   'OrderedGroup { children [] }\n'
                   'AT 0 { UPDATE OD [ ObjectDescriptor { objectDescriptorID 8\n'
                   '  URLstring ""http://host/b.mp4"\n } ] }\n')


def test_externproto_url_as_one_gpac_word():
    doc = read_bt('EXTERNPROTO Geo [ exposedField SFFloat w 1 ] ""lib.bt#GEOMETRY_PROTO""\n'
                  'EXTERNPROTO Od [ ] ""od:20""\n'
                  'OrderedGroup { children [ Shape { geometry Geo { w 2 } } ] }')
    geo, od = doc.stream.access_units[0].commands[0].protos
    assert geo.extern_urls == ["lib.bt#GEOMETRY_PROTO"]
    assert od.extern_urls[0].od_id == 20


def test_suite_mediacontrol_http_bytes():
    doc, ref = suite_scene("bifs-timeline-mediacontrol-http")
    assert_same_bytes(encode_like_mp4box(doc), ref)


# --- REPLACE SCENE BY may declare PROTOs before the new root ---------------------------------

def test_replace_scene_with_protos_round_trips():
    from fbacodec.bifs.codec import decode_stream
    doc = read_bt("OrderedGroup { children [] }\nAT 500 { REPLACE SCENE BY "
                  "PROTO Box2 [ exposedField SFVec2f size 10 10 ] { Rectangle { size IS size } }"
                  "\n OrderedGroup { children [ Shape { geometry Box2 { size 3 4 } } ] } }")
    cmd = doc.stream.access_units[1].commands[0]
    assert [p.name for p in cmd.protos] == ["Box2"]
    shape = cmd.root.fields["children"][0]
    assert shape.fields["geometry"].proto is cmd.protos[0]
    enc = encode_scene(doc.stream, doc.config)
    assert enc.oti == 2                         # a PROTO: BIFSv2Config
    back = decode_stream(enc)
    cmd2 = back.access_units[1].commands[0]
    [proto] = cmd2.protos                       # names are not transmitted: _field0
    assert [(f.type, f.event, f.default) for f in proto.fields] == [
        ("SFVec2f", "exposedField", (10.0, 10.0))]
    geo = cmd2.root.fields["children"][0].fields["geometry"]
    assert geo.proto is proto and list(geo.fields.values()) == [(3.0, 4.0)]
    assert [s.data for s in encode_scene(back, back.config).samples] == \
        [s.data for s in enc.samples]


def test_a_string_across_lines_in_a_descriptor_is_not_a_gpac_word():
    # the pre-pass reads '"55 ... "' as one string (so the DEF inside it is no DEF): the
    # descriptor must read it the same way, not as the one-line word '55'
    from fbacodec.errors import ParseError
    text = ('InitialObjectDescriptor {\n audioProfileLevelIndication "55\n visual 1\n}\n'
            'Group { children [ DEF BODY Transform {} ] }\n"x"y\n')
    with pytest.raises(ParseError):
        read_bt(text)
