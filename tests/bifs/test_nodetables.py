"""The node tables: one source (the spec's JSON), and the table reader on every field."""

import json

import pytest

from fbacodec.bifs import nodetables as T
from fbacodec.scene.model import SFImage
from paths import ROOT, SPEC

SPEC_JSON = SPEC / "bifs-node-tables.json"
PKG_JSON = ROOT / "fbacodec" / "data" / "bifs-node-tables.json"


@pytest.mark.skipif(not SPEC_JSON.is_file(), reason="../shared/spec not present")
def test_package_tables_are_the_spec_tables():
    assert json.loads(PKG_JSON.read_text("utf-8")) == json.loads(SPEC_JSON.read_text("utf-8"))


def test_every_node_and_version():
    nodes = T.known_nodes()
    assert len(nodes) == 195
    versions = {min(m["version"] for m in T.node_def(n).ndt_membership) for n in nodes}
    assert versions == set(range(1, 11))


def test_every_default_parses():
    n_fields = 0
    for name in T.known_nodes():
        for f in T.node_def(name).fields:
            d = f.default                       # raises on a default the reader cannot take
            n_fields += 1
            if f.is_mf:
                assert isinstance(d, list)
    assert n_fields == 1816


@pytest.mark.parametrize("node, field, value", [
    ("NavigationInfo", "type", ["WALK", "ANY"]),
    ("NavigationInfo", "avatarSize", [0.25, 1.6, 0.75]),
    ("Extrusion", "crossSection", [(1, 1), (1, -1), (-1, -1), (-1, 1), (1, 1)]),
    ("Extrusion", "spine", [(0, 0, 0), (0, 1, 0)]),
    ("Extrusion", "orientation", [(0, 0, 1, 0)]),
    ("Background", "skyColor", [(0, 0, 0)]),
    ("AudioBuffer", "phaseGroup", [1]),
    ("XXLFM_FrameList", "index", [-1]),
    ("FontStyle", "family", ["SERIF"]),
    ("FontStyle", "style", "PLAIN"),
    ("Group", "children", []),
    ("ImageTexture", "url", []),
    ("Conditional", "buffer", []),
    ("PixelTexture", "image", SFImage(0, 0, 1, b"")),
    ("MediaControl", "mediaStopTime", T.FLT_MAX),
    ("MediaControl", "mediaStartTime", -1.0),
    ("Script", "url", []),
    ("Storage", "storageList", []),
])
def test_defaults(node, field, value):
    assert T.node_def(node).field(field).default == value


def test_sfvec4f_fields_are_never_quantised():
    """§4.3: the 11 (S|M)FVec4f fields carry category 15 or none; the coder's quantisation
    test excludes the type before the category."""
    from fbacodec.bifs.coding import QUANT_SF
    vec4 = [(n, f) for n in T.known_nodes() for f in T.node_def(n).fields
            if f.sftype == "SFVec4f"]
    assert len(vec4) == 13
    assert "SFVec4f" not in QUANT_SF
    assert T.node_def("Quadric").field("P0").default == (-1.0, 0.0, 0.0, 1.0)


def test_ndt_escape_walk_reaches_every_node():
    """Every node's membership is reachable through the version escapes: its code in that
    version's table of the NDT, with the table's width."""
    for name in T.known_nodes():
        for m in T.node_def(name).ndt_membership:
            bits, table = T.ndt_table(m["ndt"], m["version"])
            assert bits == m["bits"]
            assert T.node_code(m["ndt"], m["version"], name) == m["code"]
            assert T.node_from_code(m["ndt"], m["version"], m["code"]) == name
            assert m["code"] < (1 << bits)
