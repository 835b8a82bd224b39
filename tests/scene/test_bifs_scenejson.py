"""Scene JSON (fbacodec.scene.scenejson): lossless round trips, the documented layout, errors."""

from __future__ import annotations

from paths import ROOT, SHARED
import copy
import json
import math
import struct

import pytest
from hypothesis import HealthCheck, given, settings

from fbacodec.scene.bt import read_bt
from fbacodec.scene.compare import diff
from fbacodec.scene.model import (AccessUnit, BifsConfig, BifsStream, FieldReplace,
                                 GlobalQuantizer, IndexedValueDelete, IndexedValueInsert,
                                 IndexedValueReplace, MultipleIndexedReplace, MultipleReplace,
                                 Node, NodeDelete, NodeDeleteEx, NodeInsert, NodeReplace, ODUrl,
                                 Route, RouteDelete, RouteInsert, RouteReplace, SceneReplace,
                                 SFImage)
from fbacodec.scene.scenejson import FORMAT, scene_from_json, scene_to_json
from fbacodec.errors import ParseError
from fbacodec.limits import LimitError

from bifs_scene_strategies import streams

GPAC = SHARED / "vectors" / "gpac"
PMF = SHARED / "vectors" / "gpac-pmf"
ALL_BT = sorted(GPAC.glob("*.bt")) + sorted(PMF.glob("*.bt"))


def f32(x: float) -> float:
    return struct.unpack(">f", struct.pack(">f", x))[0]


def through_text(obj: dict) -> dict:
    return json.loads(json.dumps(obj))


def round_trip(stream: BifsStream, config=None):
    obj = through_text(scene_to_json(stream, config))
    back, cfg = scene_from_json(obj)
    return obj, back, cfg


@pytest.mark.parametrize("path", ALL_BT, ids=lambda p: p.name)
def test_vectors_round_trip(path):
    doc = read_bt(path.read_text(), str(path))
    obj, back, cfg = round_trip(doc.stream, doc.config)
    assert diff(doc.stream, back) is None
    assert cfg == (doc.config or doc.stream.config)   # None: the stream's own config
    assert scene_to_json(back, cfg) == obj                 # JSON -> scene -> JSON identity


def test_layout_of_fba_face_noqp():
    p = GPAC / "fba_face_noqp.bt"
    if not p.exists():
        pytest.skip("vectors not available")
    doc = read_bt(p.read_text())
    obj = scene_to_json(doc.stream, doc.config)
    assert (obj["format"], obj["version"], obj["timescale"]) == (FORMAT, 1, 1000)
    assert obj["config"] == {"version": 1, "nodeIDbits": 3, "routeIDbits": 0, "protoIDbits": 0,
                             "use3DMeshCoding": False, "usePredictiveMFField": False,
                             "isCommandStream": True, "pixelMetric": False, "pixelWidth": 0,
                             "pixelHeight": 0, "randomAccess": False, "animNodeIDs": []}
    au0, au1 = obj["access_units"]
    assert (au0["time"], au0["is_rap"], au1["time"], au1["is_rap"]) == (0, True, 1000, False)
    sr = au0["commands"][0]
    assert sr["command"] == "SceneReplace" and sr["routes"] == [] and sr["use_names"] is False
    face = sr["root"]["fields"]["children"][1]
    fap = face["fields"]["fap"]
    assert (fap["node"], fap["id"], fap["DEF"]) == ("FAP", 1, "FAPN")
    assert fap["fields"]["viseme"]["fields"]["viseme_def"] is True
    fdp = face["fields"]["fdp"]["fields"]
    assert fdp["featurePointsCoord"]["fields"]["point"][1] == [0.5, 0.5, 0.0]
    mesh = fdp["faceSceneGraph"][0]["fields"]["children"][0]["fields"]
    assert mesh["appearance"]["fields"]["material"]["fields"]["diffuseColor"] == [1.0, 0.8, 0.6]
    tables = fdp["faceDefTables"][0]["fields"]
    assert tables["faceDefMesh"][0]["fields"]["faceSceneGraphNode"] == {"USE": "FACESHAPE"}
    assert tables["faceDefTransform"][0]["fields"]["faceSceneGraphNode"] == {"USE": "HEAD"}
    assert au1["commands"][0] == {"command": "FieldReplace", "node": 1, "field": "open_jaw",
                                  "value": 300}
    assert au1["commands"][1]["value"] == {"node": "Viseme", "fields": {"viseme_select1": 5,
                                                                         "viseme_blend": 63}}
    # floats are written short (the float32 value 0.8 is 0.800000011920929 in float64)
    assert '"diffuseColor": [1.0, 0.8, 0.6]' in json.dumps(obj)


def test_use_by_id_for_unnamed_nodes():
    c = Node("Coordinate", {"point": [(1.0, 2.0, 3.0)]}, 7)
    ifs = Node("IndexedFaceSet", {"coord": c})
    ifs2 = Node("IndexedFaceSet", {"coord": c})
    root = Node("Group", {"children": [Node("Shape", {"geometry": ifs}),
                                       Node("Shape", {"geometry": ifs2})]})
    s = BifsStream(BifsConfig(node_id_bits=3), [AccessUnit(0, [SceneReplace(root)])])
    obj, back, _ = round_trip(s)
    shapes = obj["access_units"][0]["commands"][0]["root"]["fields"]["children"]
    assert shapes[0]["fields"]["geometry"]["fields"]["coord"]["id"] == 7
    assert "DEF" not in shapes[0]["fields"]["geometry"]["fields"]["coord"]
    assert shapes[1]["fields"]["geometry"]["fields"]["coord"] == {"USE": 7}
    b = back.access_units[0].commands[0].root.fields["children"]
    assert b[0].fields["geometry"].fields["coord"] is b[1].fields["geometry"].fields["coord"]


def test_exact_values_and_types():
    img = SFImage(2, 1, 3, bytes.fromhex("ff0000 00ff00".replace(" ", "")))
    wi = Node("WorldInfo", {"title": "é \"x\"", "info": ["a", ""]})
    qp = Node("QuantizationParameter", {"position3DMin": (-0.0, f32(0.1), -3.4028234663852886e38),
                                        "position3DNbBits": -(1 << 31), "isLocal": True})
    tex = Node("ImageTexture", {"url": [ODUrl(12), "od:x", ""]}, 2, "T")
    root = Node("Group", {"children": [wi, qp, Node("Shape", {"appearance": Node(
        "Appearance", {"texture": tex})})]}, 1)
    cmds = [NodeInsert(1, Node("Group"), 0), NodeDelete(2), NodeDeleteEx(1),
            NodeReplace(2, None), FieldReplace(2, "repeatS", False),
            IndexedValueInsert(2, "url", ODUrl(3), -1), IndexedValueReplace(2, "url", "u", 4),
            IndexedValueDelete(2, "url", 0), RouteInsert(Route(2, "url", 2, "url", 3, "R")),
            RouteReplace(3, 2, "url", 2, "url"), RouteDelete(3),
            MultipleReplace(2, {"url": [], "repeatT": True}),
            MultipleIndexedReplace(2, "url", {0: "a", 9: ODUrl(1)}),
            GlobalQuantizer(Node("QuantizationParameter")), GlobalQuantizer(None),
            SceneReplace(None, [], True)]
    s = BifsStream(BifsConfig(version=2, node_id_bits=2, route_id_bits=2, pixel_metric=True,
                              pixel_width=640, pixel_height=480),
                   [AccessUnit(0, [SceneReplace(root, [Route(1, "children", 1, "addChildren")])]),
                    AccessUnit(40, cmds, False)], timescale=25)
    obj, back, cfg = round_trip(s)
    assert diff(s, back) is None
    qpj = obj["access_units"][0]["commands"][0]["root"]["fields"]["children"][1]["fields"]
    assert qpj["position3DMin"] == [-0.0, 0.1, -3.4028235e38]
    assert math.copysign(1, back.access_units[0].commands[0].root.fields["children"][1]
                         .fields["position3DMin"][0]) == -1
    assert qpj["position3DNbBits"] == -(1 << 31)
    cm = obj["access_units"][1]["commands"]
    assert cm[5] == {"command": "IndexedValueInsert", "node": 2, "field": "url", "position": -1,
                     "value": {"od": 3}}
    assert cm[8]["route"] == {"id": 3, "DEF": "R", "out_node": 2, "out_field": "url",
                              "in_node": 2, "in_field": "url"}
    assert cm[12]["values"] == [[0, "a"], [9, {"od": 1}]]
    assert cm[-1] == {"command": "SceneReplace", "root": None, "routes": [], "use_names": True}
    assert obj["timescale"] == 25 and cfg.pixel_width == 640
    from fbacodec.scene.scenejson import _In
    assert _In().value("SFImage", {"width": 2, "height": 1, "components": 3,
                                   "pixels": "ff000000ff00"}, "$") == img
    assert _In().value("SFTime", 0.1, "$") == 0.1                # SFTime: float64, exact
    assert _In().value("SFFloat", 0.1, "$") == f32(0.1)         # SFFloat: float32


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(streams())
def test_random_scenes_round_trip(stream):
    obj, back, cfg = round_trip(stream, stream.config)
    assert diff(stream, back) is None
    assert scene_to_json(back, cfg) == obj


def test_config_null():
    s = BifsStream(BifsConfig(), [AccessUnit(0, [SceneReplace(Node("Group"))])])
    obj = scene_to_json(s)
    obj["config"] = None
    back, cfg = scene_from_json(obj)
    assert cfg is None and back.config == BifsConfig()


# --- malformed JSON -------------------------------------------------------------------------

def base() -> dict:
    s = BifsStream(BifsConfig(node_id_bits=2), [
        AccessUnit(0, [SceneReplace(Node("Group", {"children": [
            Node("Shape", {"geometry": Node("IndexedFaceSet", {"coord": Node(
                "Coordinate", {"point": [(0.0, 0.0, 0.0)] * 4}, 1, "C")})})]}))]),
        AccessUnit(10, [FieldReplace(1, "point", []), NodeDelete(1)], False)])
    return through_text(scene_to_json(s))


def mutate(path_fn):
    obj = base()
    path_fn(obj)
    return obj


COORD = lambda o: (o["access_units"][0]["commands"][0]["root"]["fields"]["children"][0]
                   ["fields"]["geometry"]["fields"]["coord"])

BAD_JSON = [
    (lambda o: o.update(format="fbacodec-frames"), "$.format", "expected 'fbacodec-scene'"),
    (lambda o: o.update(version=2), "$.version", "unsupported scene JSON version 2"),
    (lambda o: o.pop("access_units"), "$", "missing key 'access_units'"),
    (lambda o: o.update(extra=1), "$", "unknown key(s) ['extra']"),
    (lambda o: o["config"].update(nodeIDbits="3"), "$.config.nodeIDbits", "expected an integer"),
    (lambda o: o["config"].update(bogus=1), "$.config.bogus", "unknown config key"),
    (lambda o: COORD(o)["fields"]["point"].__setitem__(3, [1, 2]),
     "$.access_units[0].commands[0].root.fields.children[0].fields.geometry.fields.coord."
     "fields.point[3]", "expected an array of 3 numbers (SFVec3f), found an array of 2"),
    (lambda o: COORD(o)["fields"]["point"][2].__setitem__(1, "x"),
     "$.access_units[0].commands[0].root.fields.children[0].fields.geometry.fields.coord."
     "fields.point[2][1]", "expected a number (SFVec3f), found string 'x'"),
    (lambda o: COORD(o)["fields"]["point"][0].__setitem__(0, 1e39),
     "$.access_units[0].commands[0].root.fields.children[0].fields.geometry.fields.coord."
     "fields.point[0][0]", "out of float32 range"),
    (lambda o: COORD(o).update(node="Blob"),
     "$.access_units[0].commands[0].root.fields.children[0].fields.geometry.fields.coord.node",
     "unknown node type 'Blob'"),
    (lambda o: COORD(o).update(node="Normal"),
     "$.access_units[0].commands[0].root.fields.children[0].fields.geometry.fields.coord.node",
     "node Normal is not valid here (expects SFCoordinateNode)"),
    (lambda o: COORD(o)["fields"].update(colour=[]),
     "$.access_units[0].commands[0].root.fields.children[0].fields.geometry.fields.coord."
     "fields.colour", "unknown field 'colour' of node Coordinate"),
    (lambda o: o["access_units"][0]["commands"][0]["root"]["fields"]["children"].append(
        {"USE": "NOPE"}),
     "$.access_units[0].commands[0].root.fields.children[1].USE", "USE of undefined node 'NOPE'"),
    (lambda o: o["access_units"][1]["commands"][0].update(field="vector"),
     "$.access_units[1].commands[0].field", "unknown field 'vector' of node Coordinate"),
    (lambda o: o["access_units"][1]["commands"][0].update(node=3),
     "$.access_units[1].commands[0]", "node ID 3 is not defined before this command"),
    (lambda o: o["access_units"][1]["commands"][1].update(command="Frob"),
     "$.access_units[1].commands[1].command", "unknown command 'Frob'"),
    (lambda o: o["access_units"][1].update(time=-5), "$.access_units[1].time", "out of range"),
    (lambda o: o["access_units"][1].update(is_rap=1), "$.access_units[1].is_rap",
     "expected true/false"),
    (lambda o: o["access_units"][1]["commands"].__setitem__(1, [1]),
     "$.access_units[1].commands[1]", "expected an object (a command), found an array"),
]


@pytest.mark.parametrize("fn,path,msg", BAD_JSON)
def test_malformed_json(fn, path, msg):
    with pytest.raises(ParseError) as ei:
        scene_from_json(mutate(fn))
    assert ei.value.message.startswith(path + ": "), ei.value.message
    assert msg in ei.value.message, ei.value.message


def test_not_an_object():
    with pytest.raises(ParseError, match=r"^scene JSON: \$: expected an object"):
        scene_from_json([1, 2])


def test_deep_json_is_a_limit_error():
    node = {"node": "Group", "fields": {}}
    root = node
    for _ in range(300):
        child = {"node": "Group", "fields": {}}
        node["fields"]["children"] = [child]
        node = child
    obj = base()
    obj["access_units"][0]["commands"][0]["root"] = root
    with pytest.raises(LimitError, match="nested deeper than max_depth: 201 exceeds the limit "
                                         "max_depth = 200") as e:
        scene_from_json(obj)
    assert e.value.path.endswith(".fields.children[0]") and e.value.path.startswith("$.access")


def test_random_mutations_give_parse_errors_only():
    import random
    rng = random.Random(5)
    good = base()
    leaves = []

    def collect(o, path):
        if isinstance(o, dict):
            for k, v in o.items():
                leaves.append((path, k))
                collect(v, path + [k])
        elif isinstance(o, list):
            for i, v in enumerate(o):
                leaves.append((path, i))
                collect(v, path + [i])
    collect(good, [])
    for _ in range(300):
        obj = copy.deepcopy(good)
        path, key = rng.choice(leaves)
        tgt = obj
        for p in path:
            tgt = tgt[p]
        tgt[key] = rng.choice([None, 0, -1, 1.5, "x", [], {}, True, [1, 2, 3], {"USE": 1}])
        try:
            scene_from_json(obj)
        except ParseError:
            pass


def test_documented_example_is_what_the_code_does():
    doc_md = (ROOT / "docs" / "scene-json.md").read_text()
    example = doc_md.split("## Example", 1)[1]
    bt_text = example.split("```\n", 2)[1]
    json_text = example.split("```json\n", 1)[1].split("```", 1)[0]
    doc = read_bt(bt_text, "example.bt")
    assert scene_to_json(doc.stream) == json.loads(json_text)
    back, _ = scene_from_json(json.loads(json_text))
    assert diff(back, doc.stream) is None
    err = doc_md.split("## Errors", 1)[1].split("```\n", 2)[1].strip()
    obj = scene_to_json(BifsStream(BifsConfig(), [AccessUnit(0, [
        SceneReplace(Node("Group")),
        NodeInsert(1, Node("Coordinate", {"point": [(0.0, 0.0, 0.0)] * 4}), -1)])]))
    obj["access_units"][0]["commands"][1]["node"]["fields"]["point"][3] = [1, 2]
    obj["access_units"][0]["commands"][1]["target"] = 1
    with pytest.raises(ParseError) as ei:
        scene_from_json(obj)
    assert str(ei.value) == err
