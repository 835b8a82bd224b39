"""PROTOs in the BT writer and in scene JSON: declarations (interface, body, nested PROTOs, ROUTEs,
command buffers), EXTERNPROTOs, instances, IS bindings; round trips through both text forms to
the same scene and the same BIFS bytes; the JSON reader's errors."""

from __future__ import annotations

import copy
import json
import re
import warnings

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bifs_scene_strategies import floats32, names, sf_value
from fbacodec.bifs.codec import decode_stream
from fbacodec.errors import EncodeError, ParseError
from fbacodec.scene.bt import read_bt
from fbacodec.scene.btdump import write_bt
from fbacodec.scene.compare import diff
from fbacodec.scene.files import encode_scene
from fbacodec.scene.model import (AccessUnit, BifsConfig, BifsStream, IS, Node,
                                  Proto, ProtoField, Route, SceneReplace)
from fbacodec.scene.scenejson import scene_from_json, scene_to_json

pytestmark = pytest.mark.filterwarnings("ignore::fbacodec.errors.FormatWarning")

SCENE = """\
InitialObjectDescriptor {
 objectDescriptorID 1
 esDescr [
  ES_Descriptor {
   ES_ID 1
   decConfigDescr DecoderConfigDescriptor {
    objectTypeIndication 2
    streamType 3
    decSpecificInfo BIFSv2Config {
     nodeIDbits 4
     protoIDbits 2
     isCommandStream true
     pixelMetric true
    }
   }
  }
 ]
}

EXTERNPROTO Lib [
 exposedField SFColor color 1 0 0
 eventIn SFBool set_on
] "urn:inet:gpac:builtin:Thing"

PROTO Button [
 exposedField SFVec2f pos 0 0
 exposedField SFColor color 0 0 1
 field MFNode extra []
 field SFNode geom NULL
 eventOut SFBool over
 exposedField SFImage img 1 1 3 0xFF00FF
 exposedField MFURL urls ["a.png" od:3]
 exposedField SFTime t 1.5
 exposedField SFInt32 n 3
] {
 PROTO Inner [
  exposedField SFColor c 0 1 0
 ] {
  Material2D { emissiveColor IS c filled true }
 }
 DEF T Transform2D {
  translation IS pos
  children [
   DEF TS TouchSensor { isOver IS over }
   Shape {
    geometry IS geom
    appearance Appearance { material DEF M Material2D { emissiveColor IS color } }
   }
   DEF C Conditional { buffer { REPLACE M.transparency BY 0.5 } }
   Transform2D { children IS extra }
  ]
 }
 DEF R ROUTE TS.isOver TO C.activate
}
DEF G OrderedGroup {
 children [
  DEF B1 Button { pos 10 20 geom Rectangle { size 5 5 } extra [ Shape { geometry Circle { radius 2 } } ] }
  DEF B2 Button { color 1 1 0 }
  USE B1
  Lib { color 0 1 1 }
 ]
}
ROUTE B1.over TO B2.set_color

AT 500 {
 REPLACE B2.pos BY 3 4
 APPEND TO G.children Button { n 7 }
}
"""


def aus(stream, config=None, **kw):
    enc = encode_scene(stream, config, **kw)
    return enc.dsi, [(s.time, s.data) for s in enc.samples]


def json_round_trip(stream, config=None):
    obj = json.loads(json.dumps(scene_to_json(stream, config)))
    back, cfg = scene_from_json(obj)
    assert scene_to_json(back, cfg) == obj
    return back, cfg


@pytest.fixture(scope="module")
def doc():
    return read_bt(SCENE, source="protos.bt")


def test_bt_writes_protos_as_mp4box_does(doc):
    text = write_bt(doc)
    # interface lines, MP4Box's EXTERNPROTO URL form and empty MFNode default, IS bindings
    assert ('EXTERNPROTO Lib [\n exposedField SFColor color 1 0 0\n eventIn SFBool set_on\n'
            '] ""urn:inet:gpac:builtin:Thing""\n\nPROTO Button [\n') in text
    assert " field MFNode extra [\n ]\n field SFNode geom NULL\n eventOut SFBool over\n" in text
    assert ' exposedField MFURL urls ["a.png" od:3]\n exposedField SFTime t 1.5\n' in text
    assert "] {\n PROTO Inner [\n  exposedField SFColor c 0 1 0\n ] {\n  Material2D {\n" \
           "   emissiveColor IS c\n   filled true\n" in text
    # IS bindings among the plain fields, before the node fields (MP4Box's dump order)
    assert "  Shape {\n    geometry IS geom\n    appearance Appearance {" in text
    assert " DEF R ROUTE TS.isOver TO C.activate\n}\nDEF G OrderedGroup {" in text
    # an instance: plain values, then node fields (the number spelling is float32.py's)
    assert re.search(r"  DEF B1 Button \{\n   pos (10|1e\+01) (20|2e\+01)\n   extra \[\n", text)


def test_bt_round_trip_same_scene_same_bytes(doc):
    back = read_bt(write_bt(doc), source="written")
    assert diff(doc.stream, back.stream) is None
    assert aus(back.stream, back.config, use_names=True) == aus(doc.stream, doc.config,
                                                                use_names=True)


def test_json_round_trip_same_scene_same_bytes(doc):
    back, cfg = json_round_trip(doc.stream, doc.config)
    assert diff(doc.stream, back) is None
    assert aus(back, cfg, use_names=True) == aus(doc.stream, doc.config, use_names=True)


@pytest.mark.parametrize("use_names", [False, True])
def test_decoded_protos_round_trip(doc, use_names):
    """The decoder's PROTOs (named Proto<k>, fields _field<k> without useNames) go through BT and
    JSON to the same bytes."""
    ref = aus(doc.stream, doc.config, use_names=use_names)
    enc = encode_scene(doc.stream, doc.config, use_names=use_names)
    dec = decode_stream(enc)
    bt = read_bt(write_bt(dec, config=dec.config), source="written")
    bt.stream.access_units[0].commands[0].use_names = use_names   # MP4Box's -def, not in BT
    assert diff(dec, bt.stream, config=False) is None
    assert aus(bt.stream, bt.config, use_names=use_names) == ref
    js, cfg = json_round_trip(dec)
    assert diff(dec, js) is None
    assert aus(js, cfg, use_names=use_names) == ref


def test_later_scene_replace_carries_its_protos(doc):
    """A SceneReplace in a later AU with its own PROTO list: written between ``REPLACE SCENE BY``
    and the root, as MP4Box dumps it, and read back there."""
    s = copy.deepcopy(doc.stream)
    first = s.access_units[0].commands[0]
    root, protos = copy.deepcopy((first.root, first.protos))      # a new scene: new nodes
    s.access_units.append(AccessUnit(900, [SceneReplace(root, [], False, protos)]))
    text = write_bt(s, config=doc.config)
    assert "AT 900 {\n REPLACE SCENE BY\n  EXTERNPROTO Lib [" in text
    back = read_bt(text, source="written")
    assert diff(s, back.stream, config=False) is None
    assert aus(back.stream, back.config, use_names=True) == aus(s, doc.config, use_names=True)


def _two_protos_of_one_name():
    """Two PROTOs both called P; an instance of the first after the second is declared (in the
    root): read back by name, it would be the second."""
    p1 = Proto(1, "P", [ProtoField("a", "SFInt32", "exposedField", 1)])
    p1.body = [Node("WorldInfo")]
    p2 = Proto(2, "P", [ProtoField("b", "SFFloat", "exposedField", 0.5)])
    p2.body = [Node("WorldInfo")]
    root = Node("Group", {"children": [Node("P", {"a": 7}, proto=p1),
                                       Node("P", {"b": 2.5}, proto=p2)]})
    cfg = BifsConfig(version=2, node_id_bits=1, proto_id_bits=2)
    return BifsStream(cfg, [AccessUnit(0, [SceneReplace(root, [], False, [p1, p2])])])


def test_shadowed_proto_name_is_renamed():
    s = _two_protos_of_one_name()
    text = write_bt(s, config=s.config)
    assert "PROTO P_1 [" in text and "PROTO P [" in text and "P_1 {\n   a 7" in text
    back = read_bt(text, source="written")
    kids = back.stream.access_units[0].commands[0].root.fields["children"]
    assert [k.proto.proto_id for k in kids] == [1, 2]
    assert aus(back.stream, back.config) == aus(s, s.config)
    js, cfg = json_round_trip(s)
    assert aus(js, cfg) == aus(s, s.config)


def test_proto_body_ids_out_of_text_order_are_refused():
    p = Proto(1, "P", [])
    p.body = [Node("WorldInfo", node_id=2), Node("WorldInfo", node_id=1)]
    s = BifsStream(BifsConfig(version=2, proto_id_bits=1),
                   [AccessUnit(0, [SceneReplace(Node("Group"), [], False, [p])])])
    with pytest.raises(EncodeError, match="PROTO P: its body's node IDs are not in text order"):
        write_bt(s)


def test_cycles_round_trip():
    """A node that USEs an ancestor (BIFS allows it; suite: bifs-misc-cyclic-graph): known from
    its DEF on, in BT and in JSON."""
    g = Node("Transform", node_id=1)
    inner = Node("Transform", {"children": [g]}, node_id=2)
    g.fields["children"] = [inner]
    s = BifsStream(BifsConfig(node_id_bits=2),
                   [AccessUnit(0, [SceneReplace(Node("Group", {"children": [g]}), [])])])
    assert diff(s, read_bt(write_bt(s)).stream) is None
    back, _ = json_round_trip(s)
    assert diff(s, back) is None


# --- scene JSON reader errors -------------------------------------------------------------------

@pytest.fixture(scope="module")
def obj(doc):
    return json.loads(json.dumps(scene_to_json(doc.stream, doc.config)))


def _sr(o):
    return o["access_units"][0]["commands"][0]


def _bad(o, mutate, match):
    o = copy.deepcopy(o)
    mutate(o)
    with pytest.raises(ParseError, match=match):
        scene_from_json(o)


def test_json_layout_of_protos(obj):
    lib, button = _sr(obj)["protos"]
    assert lib == {"proto": "Lib", "id": 1, "fields": [
        {"event": "exposedField", "type": "SFColor", "name": "color", "default": [1.0, 0.0, 0.0]},
        {"event": "eventIn", "type": "SFBool", "name": "set_on"}],
        "extern": ["urn:inet:gpac:builtin:Thing"]}
    assert button["fields"][6] == {"event": "exposedField", "type": "MFURL", "name": "urls",
                                   "default": ["a.png", {"od": 3}]}
    assert button["protos"][0]["body"] == [
        {"node": "Material2D", "fields": {"emissiveColor": {"IS": "c"}, "filled": True}}]
    cond = button["body"][0]["fields"]["children"][2]
    assert cond["fields"]["buffer"] == [{"command": "FieldReplace", "node": 3,
                                         "field": "transparency", "value": 0.5}]
    assert button["routes"] == [{"id": 1, "DEF": "R", "out_node": 2, "out_field": "isOver",
                                 "in_node": 4, "in_field": "activate"}]
    b1 = _sr(obj)["root"]["fields"]["children"][0]
    assert (b1["node"], b1["proto"], b1["id"], b1["DEF"]) == ("Button", 2, 2, "B1")


def test_json_errors(obj):
    kids = lambda o: _sr(o)["root"]["fields"]["children"]          # noqa: E731
    body = lambda o: _sr(o)["protos"][1]["body"][0]["fields"]      # noqa: E731
    _bad(obj, lambda o: kids(o)[0].update(proto=9),
         r"children\[0\]\.proto: instance of undeclared PROTO ID 9")
    _bad(obj, lambda o: kids(o)[0].update(node="Knob"),
         r"children\[0\]\.node: PROTO ID 2 is 'Button', not 'Knob'")
    _bad(obj, lambda o: kids(o)[1]["fields"].update(pos={"IS": "pos"}),
         r"children\[1\]\.fields\.pos: IS outside a PROTO body")
    _bad(obj, lambda o: body(o).update(translation={"IS": "color"}),
         r"translation\.IS: a SFVec2f field bound to color \(SFColor\): the types differ")
    _bad(obj, lambda o: body(o).update(translation={"IS": "nope"}),
         r"translation\.IS: PROTO Button has no interface field 'nope'")
    _bad(obj, lambda o: _sr(o)["protos"][1]["fields"][4].update(default=True),
         r"fields\[4\]: unknown key\(s\) \['default'\] in an interface field")
    _bad(obj, lambda o: _sr(o)["protos"][1]["fields"][1].update(name="pos"),
         r"fields\[1\]\.name: bad or repeated interface field name 'pos'")
    _bad(obj, lambda o: _sr(o)["protos"][0].update(body=[]),
         r"protos\[0\]: unknown key\(s\) \['body'\] in an EXTERNPROTO")
    _bad(obj, lambda o: _sr(o)["protos"][1].update(proto="Group"),
         r"protos\[1\]\.proto: PROTO name 'Group' is empty or a node type")
    # a PROTO body's DEF IDs are its own: a USE of a scene node inside it is undefined
    _bad(obj, lambda o: body(o)["children"].append({"USE": 5}),
         r"USE: USE of undefined node 5")


def test_json_instance_before_declaration_is_refused(obj):
    o = copy.deepcopy(obj)
    sr = _sr(o)
    sr["protos"] = sr["protos"][1:]            # Lib (ID 1) no longer declared
    with pytest.raises(ParseError, match="instance of undeclared PROTO ID 1"):
        scene_from_json(o)


# --- property: random PROTOs ----------------------------------------------------------------------

IFACE_TYPES = ("SFBool", "SFInt32", "SFFloat", "SFTime", "SFVec2f", "SFVec3f", "SFColor",
               "SFRotation", "SFString", "SFImage", "MFFloat", "MFInt32", "MFVec3f", "MFString",
               "MFURL", "SFNode", "MFNode")
# body fields (of Transform / WorldInfo) an interface field of the same type may be bound to
BINDABLE = {"SFVec3f": ("Transform", "translation"), "SFRotation": ("Transform", "rotation"),
            "MFNode": ("Transform", "children"), "SFString": ("WorldInfo", "title"),
            "MFString": ("WorldInfo", "info")}


def _url(draw):
    # (BT cannot carry an all-digit URL string: MP4Box reads it as an OD ID, bt.py's rule)
    u = sf_value(draw, "SFURL")
    return u if not (isinstance(u, str) and u.isdigit()) else u + "x"


def _value(draw, ftype):
    if ftype == "SFNode":
        return draw(st.sampled_from([None, "node"])) and Node("WorldInfo", {"title": "x"})
    if ftype == "MFNode":
        return [Node("WorldInfo") for _ in range(draw(st.integers(0, 2)))]
    if ftype == "MFURL":
        return [_url(draw) for _ in range(draw(st.integers(0, 3)))]
    if ftype.startswith("MF"):
        return [sf_value(draw, "SF" + ftype[2:]) for _ in range(draw(st.integers(0, 3)))]
    return sf_value(draw, ftype)


@st.composite
def proto_scenes(draw):
    protos = []
    for pid in range(1, draw(st.integers(1, 3)) + 1):
        fields = []
        for k in range(draw(st.integers(0, 5))):
            ftype = draw(st.sampled_from(IFACE_TYPES))
            event = draw(st.sampled_from(("field", "exposedField", "eventIn", "eventOut")))
            name = draw(st.one_of(st.just(f"_field{k}"), names))
            if any(f.name == name for f in fields):
                continue
            fields.append(ProtoField(name, ftype, event,
                                     _value(draw, ftype) if event in ("field", "exposedField")
                                     else None))
        p = Proto(pid, draw(st.sampled_from(["P", f"Proto{pid - 1}", "Thing"])), fields)
        if draw(st.integers(0, 3)) == 0:
            p.extern_urls = [_url(draw) for _ in range(draw(st.integers(1, 2)))]
        else:
            t, w = Node("Transform", node_id=1), Node("WorldInfo", node_id=2)
            for f in fields:
                if f.type in BINDABLE and f.event in ("field", "exposedField") \
                        and draw(st.booleans()):
                    node, fname = BINDABLE[f.type]
                    (t if node == "Transform" else w).fields.setdefault(fname, IS(f.name))
            if "scale" not in t.fields and draw(st.booleans()):
                t.fields["scale"] = tuple(draw(floats32) for _ in range(3))
            p.body = [t, w]
            if draw(st.booleans()):
                p.routes = [Route(1, "translation", 1, "translation")]
        protos.append(p)
    children = []
    for _ in range(draw(st.integers(0, 4))):
        p = draw(st.sampled_from(protos))
        inst = Node(p.name, proto=p)
        for f in p.fields:
            if f.event in ("field", "exposedField") and draw(st.booleans()):
                inst.fields[f.name] = _value(draw, f.type)
        children.append(inst)
    root = Node("Group", {"children": children})
    cfg = BifsConfig(version=2, node_id_bits=2, proto_id_bits=2)
    return BifsStream(cfg, [AccessUnit(0, [SceneReplace(root, [], False, protos)])])


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(proto_scenes())
def test_random_protos_round_trip(s):
    js, cfg = json_round_trip(s)
    assert diff(s, js) is None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        bt = read_bt(write_bt(s, config=s.config), source="written")
    protos = s.access_units[0].commands[0].protos
    if len({p.name for p in protos}) == len(protos):
        assert diff(s, bt.stream, config=False, names=False) is None
    # else a shadowed PROTO may come back renamed (test_shadowed_proto_name_is_renamed): the
    # bytes below are the check
    try:
        ref = aus(s, s.config)
    except EncodeError:
        return                       # e.g. an SFTime default the encoder refuses: text only
    assert aus(js, cfg) == ref
    assert aus(bt.stream, bt.config) == ref
