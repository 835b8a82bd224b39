"""Hypothesis strategies: random BIFS scenes (FBA node set) with DEF/USE and commands.

Shared by tests/test_bifs_bt.py and tests/test_bifs_scenejson.py (importable by other BIFS tests).
"""

from __future__ import annotations

import string

from hypothesis import strategies as st

from fbacodec.bifs import nodetables as nt
from fbacodec.scene.model import (AccessUnit, BifsConfig, BifsStream, FieldReplace,
                                 IndexedValueDelete, IndexedValueInsert, IndexedValueReplace,
                                 Node, NodeDelete, NodeInsert, NodeReplace, ODUrl, Route,
                                 RouteDelete, RouteInsert, SceneReplace, SFImage)

FBA_NODES = ("Face", "FAP", "FDP", "FIT", "FaceDefMesh", "FaceDefTables", "FaceDefTransform",
             "Viseme", "Expression", "Body", "BDP", "BAP", "BodyDefTable",
             "BodySegmentConnectionHint", "Group", "Transform", "Shape", "Appearance", "Material",
             "IndexedFaceSet", "Coordinate", "Normal", "TextureCoordinate", "Color",
             "QuantizationParameter", "WorldInfo", "ImageTexture", "OrderedGroup")

floats32 = st.floats(width=32, allow_nan=False, allow_infinity=False)
KEYWORDS = {"DEF", "USE", "NULL", "TRUE", "FALSE", "ROUTE", "TO", "AT", "RAP", "BY", "IN",
            "REPLACE", "INSERT", "APPEND", "DELETE", "XDELETE", "GLOBALQP", "SCENE", "LAST",
            "END", "PROTO", "EXTERNPROTO", "MULTIPLEREPLACE", "MULTIPLEINDREPLACE", "true",
            "false"}
names = st.text(string.ascii_letters + "_", min_size=1, max_size=1).flatmap(
    lambda c: st.text(string.ascii_letters + string.digits + "_", max_size=6).map(lambda s: c + s)
).filter(lambda s: s not in KEYWORDS and not (s[0] in "NR" and s[1:].isdigit()))


def nodes_for(ndt: str | None) -> list[str]:
    out = []
    for n in FBA_NODES:
        d = nt.node_def(n)
        if ndt is None or ndt == "SFWorldNode" or any(m["ndt"] == ndt for m in d.ndt_membership):
            out.append(n)
    return out


def sf_value(draw, ftype: str):
    if ftype == "SFBool":
        return draw(st.booleans())
    if ftype == "SFInt32":
        return draw(st.integers(-(1 << 31), (1 << 31) - 1))
    if ftype == "SFFloat":
        return draw(floats32)
    if ftype == "SFTime":
        return draw(st.floats(allow_nan=False, allow_infinity=False))
    if ftype in nt.NCOMP:
        return tuple(draw(floats32) for _ in range(nt.NCOMP[ftype]))
    if ftype == "SFString":
        return draw(st.text(max_size=8))
    if ftype == "SFURL":
        return draw(st.one_of(st.text(max_size=8).filter(lambda s: s[:3].lower() != "od:"),
                              st.integers(0, 1023).map(ODUrl)))
    if ftype == "SFImage":
        w, h, c = draw(st.integers(0, 3)), draw(st.integers(0, 3)), draw(st.integers(1, 4))
        return SFImage(w, h, c, draw(st.binary(min_size=w * h * c, max_size=w * h * c)))
    raise AssertionError(ftype)


class SceneBuilder:
    """Draws nodes depth-first; finished DEF'd nodes may be USE'd later (never an ancestor)."""

    def __init__(self, draw, max_depth: int = 3):
        self.draw = draw
        self.max_depth = max_depth
        self.defd: list[Node] = []
        self.used_ids: set[int] = set()
        self.used_names: set[str] = set()

    def node(self, ndt: str | None, depth: int = 0, top: bool = False) -> Node:
        draw = self.draw
        if not top and self.defd and draw(st.integers(0, 5)) == 0:
            cands = [n for n in self.defd if n.type in nodes_for(ndt)]
            if cands:
                return draw(st.sampled_from(cands))
        ntype = draw(st.sampled_from(["Group"] if top else nodes_for(ndt)))
        nd = nt.node_def(ntype)
        n = Node(ntype)
        fields = [f for f in nd.fields if f.event in ("field", "exposedField")]
        chosen = draw(st.lists(st.sampled_from(fields), unique_by=lambda f: f.name,
                               max_size=4 if depth < self.max_depth else 2))
        for f in chosen:
            n.fields[f.name] = self.value(f, depth)
        if draw(st.integers(0, 2)) == 0:
            nid = draw(st.integers(1, 60).filter(lambda i: i not in self.used_ids))
            self.used_ids.add(nid)
            n.node_id = nid
            if draw(st.booleans()):
                nm = draw(names.filter(lambda s: s not in self.used_names))
                self.used_names.add(nm)
                n.name = nm
            self.defd.append(n)
        return n

    def value(self, f: nt.FieldDef, depth: int):
        draw = self.draw
        if f.type in ("SFNode", "MFNode") and not nodes_for(f.ndt):
            return None if f.type == "SFNode" else []      # e.g. SFAudioNode: none in the set
        if f.type == "SFNode":
            if depth >= self.max_depth or draw(st.integers(0, 3)) == 0:
                return None
            return self.node(f.ndt, depth + 1)
        if f.type == "MFNode":
            if depth >= self.max_depth:
                return []
            return [self.node(f.ndt, depth + 1) for _ in range(draw(st.integers(0, 2)))]
        if f.is_mf:
            return [sf_value(draw, f.sftype) for _ in range(draw(st.integers(0, 4)))]
        return sf_value(draw, f.type)


@st.composite
def streams(draw, with_commands: bool = True) -> BifsStream:
    b = SceneBuilder(draw)
    root = b.node("SFTopNode", top=True)
    aus = [AccessUnit(0, [SceneReplace(root, [])], True)]
    if with_commands:
        t = 0
        for _ in range(draw(st.integers(0, 3))):
            t += draw(st.integers(1, 5000))
            cmds = []
            for _ in range(draw(st.integers(1, 3))):
                c = command(draw, b)
                if c is not None:
                    cmds.append(c)
            if cmds:
                aus.append(AccessUnit(t, cmds, draw(st.booleans())))
    max_id = max(b.used_ids, default=0)
    max_rid = max([c.route.route_id or 0 for au in aus for c in au.commands
                   if isinstance(c, RouteInsert)], default=0)
    cfg = BifsConfig(node_id_bits=max(1, max_id.bit_length()), route_id_bits=max_rid.bit_length(),
                     pixel_metric=draw(st.booleans()))
    return BifsStream(cfg, aus, 1000)


def command(draw, b: SceneBuilder):
    if not b.defd:
        return None
    tgt = draw(st.sampled_from(b.defd))
    nd = nt.node_def(tgt.type)
    fields = [f for f in nd.fields if f.in_ is not None and f.event != "eventIn"]
    kind = draw(st.sampled_from(["field", "node_replace", "delete", "indexed", "insert",
                                 "route"]))
    if kind == "field" and fields:
        f = draw(st.sampled_from(fields))
        return FieldReplace(tgt.node_id, f.name, b.value(f, 2))
    if kind == "node_replace":
        return NodeReplace(tgt.node_id, b.node("SFWorldNode", 2))
    if kind == "delete":
        return NodeDelete(tgt.node_id)
    mf = [f for f in fields if f.is_mf]
    if kind == "indexed" and mf:
        f = draw(st.sampled_from(mf))
        pos = draw(st.integers(-1, 20))
        sub = draw(st.integers(0, 2))
        if sub == 2:
            return IndexedValueDelete(tgt.node_id, f.name, pos)
        if f.type == "MFNode":
            if not nodes_for(f.ndt):
                return None
            val = b.node(f.ndt, 2)
        else:
            val = sf_value(draw, f.sftype)
        if sub == 0:
            return IndexedValueReplace(tgt.node_id, f.name, val, pos)
        return IndexedValueInsert(tgt.node_id, f.name, val, pos)
    if kind == "insert" and nd.has_field("children"):
        return NodeInsert(tgt.node_id, b.node(nd.field("children").ndt, 2),
                          draw(st.integers(-1, 10)))
    if kind == "route":
        outs = [f for f in nd.fields if f.out is not None]
        other = draw(st.sampled_from(b.defd))
        ins = [f for f in nt.node_def(other.type).fields if f.in_ is not None]
        if outs and ins:
            rid = draw(st.one_of(st.none(), st.integers(1, 9)))
            if draw(st.booleans()) and rid is not None:
                return RouteDelete(rid)
            return RouteInsert(Route(tgt.node_id, draw(st.sampled_from(outs)).name,
                                     other.node_id, draw(st.sampled_from(ins)).name, rid))
    return None
