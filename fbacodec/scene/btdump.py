"""Writing BT, the MPEG-4 scene text MP4Box dumps (bifs.md §8): :func:`write_bt` prints a
scene in MP4Box's dump style, floats float32-exact; :func:`sf_text` / :func:`mf_text` a field
value; :func:`config_iod` the InitialObjectDescriptor of a BIFSConfig.

The reader is :mod:`fbacodec.scene.bt` (as GPAC keeps its BT loader and its scene dumper apart);
the conventions both follow (node IDs and the ``# fbacodec:ids`` pragma, the command spellings)
are described there.
"""

from __future__ import annotations

import re
import warnings
from typing import Any, Iterable

import numpy as np

from ..errors import EncodeError, FormatWarning
from ..float32 import format_float32, format_float32_array
from ..bifs import nodetables as nt
from .model import (BifsConfig, BifsStream, FieldReplace, GlobalQuantizer,
                    IndexedValueDelete, IndexedValueInsert, IndexedValueReplace,
                    MultipleIndexedReplace, MultipleReplace, Node, NodeDelete, NodeDeleteEx,
                    NodeInsert, NodeReplace, ODUrl, Route, RouteDelete, RouteInsert, RouteReplace,
                    ProtoDelete, ProtoDeleteAll, SceneReplace, XReplace)
from ..bifs.coding import node_def_of

from .bt import (_AUTO_NODE, _AUTO_ROUTE, _FAST_MF, _NAME, _RESERVED, BtDocument, _node_def,
                 _scene_es, auto_name)

__all__ = ["write_bt", "sf_text", "mf_text", "config_iod"]


# --- writer ----------------------------------------------------------------------------------

class _Writer:
    def __init__(self, id_names: dict[int, str]):
        self.lines: list[str] = []
        self.id_names = dict(id_names)      # node ID -> name to print (current)
        self.written: set[int] = set()      # id() of nodes already written since SceneReplace
        self.def_order: list[tuple[str, int]] = []
        self.route_names: dict[int, str] = {}
        self.name_ids: dict[str, int] = {}        # node names written -> their ID
        self.route_name_ids: dict[str, int] = {}
        self.types: dict[int, str] = {}           # node ID -> type (commands in buffers)
        self.route_def_order: list[tuple[str, int]] = []
        self.nodes_by_id: dict[int, Node] = {}    # node ID -> node (XReplace child fields)
        self.collect = lambda node, seen: None

    def route_name(self, route_id: int) -> str:
        return self.route_names.get(route_id) or f"R{route_id - 1}"

    def name_of(self, node_id: int) -> str:
        return self.id_names.get(node_id) or auto_name(node_id)

    def usable(self, name: str | None, num: int, auto: re.Pattern = _AUTO_NODE,
               what: str = "node") -> str | None:
        """``name`` if BT can carry it for ID ``num``, else None (with a FormatWarning)."""
        if not name:
            return None
        m = auto.match(name)
        names = self.name_ids if auto is _AUTO_NODE else self.route_name_ids
        bad = None
        if not _NAME.match(name) or name in _RESERVED:
            bad = "is not a BT name"
        elif m and int(m.group(1)) + 1 != num:
            bad = f"would mean ID {int(m.group(1)) + 1}"
        elif names.get(name, num) != num:
            bad = f"already names ID {names[name]}"
        if bad:
            warnings.warn(f"DEF name {name!r} of {what} ID {num} {bad}; written as "
                          f"{auto_name(num) if auto is _AUTO_NODE else f'R{num - 1}'}",
                          FormatWarning, stacklevel=4)
            return None
        names[name] = num
        return name

    def node_text(self, node: Node | None, indent: int, prefix: str) -> None:
        pad = " " * indent
        if node is None:
            self.lines.append(f"{pad}{prefix}NULL")
            return
        if node.node_id is not None and id(node) in self.written:
            self.lines.append(f"{pad}{prefix}USE {self.name_of(node.node_id)}")
            return
        head = node.type
        if node.node_id is not None:
            own = self.usable(node.name, node.node_id)
            name = own or self.id_names.get(node.node_id) or auto_name(node.node_id)
            if own:
                self.id_names[node.node_id] = own
            self.written.add(id(node))
            self.def_order.append((name, node.node_id))
            head = f"DEF {name} {node.type}"
        if not nt.is_known_node(node.type):
            raise EncodeError(f"unknown node type {node.type!r}")
        nd = _node_def(node)
        if not node.fields and not node.script_fields:
            self.lines.append(f"{pad}{prefix}{head} {{}}")
            return
        self.lines.append(f"{pad}{prefix}{head} {{")
        declared = set()
        for pf in node.script_fields or ():
            # a Script's own fields first, as GPAC writes them; a field carries its value
            fd = nd.field(pf.name)
            declared.add(pf.name)
            if pf.event != "field":
                self.lines.append(f"{pad} {pf.event} {pf.type} {pf.name}")
            else:
                value = node.fields.get(pf.name, fd.default)
                self.field_text(fd, value, indent + 1, f"field {pf.type} {pf.name} ")
        for fname, value in node.fields.items():
            if fname in declared:
                continue
            if not nd.has_field(fname):
                raise EncodeError(f"node {node.type} has no field {fname!r}")
            self.field_text(nd.field(fname), value, indent + 1, f"{fname} ")
        self.lines.append(f"{pad}}}")

    def field_text(self, fd: nt.FieldDef, value: Any, indent: int, prefix: str) -> None:
        pad = " " * indent
        if fd.type == "SFNode":
            self.node_text(value, indent, prefix)
        elif fd.type == "MFNode":
            if not value:
                self.lines.append(f"{pad}{prefix}[]")
                return
            self.lines.append(f"{pad}{prefix}[")
            for n in value:
                self.node_text(n, indent + 1, "")
            self.lines.append(f"{pad}]")
        elif fd.type == "SFCommandBuffer":
            self.lines.append(f"{pad}{prefix}{{")
            for c in value or []:
                _command_text(self, c, self.types, self.collect, self.lines)
            self.lines.append(f"{pad}}}")
        elif fd.is_mf:
            self.lines.append(f"{pad}{prefix}{mf_text(fd.sftype, value)}")
        else:
            self.lines.append(f"{pad}{prefix}{sf_text(fd.type, value)}")

    def route_text(self, r: Route, indent: int, keyword: str = "ROUTE") -> str:
        pad = " " * indent
        d = ""
        if r.route_id is not None:
            own = self.usable(r.name, r.route_id, _AUTO_ROUTE, "route")
            if own:
                self.route_names[r.route_id] = own
            d = f"DEF {self.route_name(r.route_id)} "
            self.route_def_order.append((self.route_name(r.route_id), r.route_id))
        return (f"{pad}{keyword.replace('ROUTE', d + 'ROUTE')} {self.name_of(r.out_node)}."
                f"{r.out_field} TO {self.name_of(r.in_node)}.{r.in_field}")

    def value_for(self, node_id: int, fname: str, value: Any, indent: int, prefix: str,
                  types: dict[int, str], indexed: bool = False) -> None:
        ntype = types.get(node_id)
        if ntype is None:
            raise EncodeError(f"command on node ID {node_id}, which the scene never defines")
        nd = nt.node_def(ntype)
        if not nd.has_field(fname):
            raise EncodeError(f"node {ntype} has no field {fname!r}")
        fd = nd.field(fname)
        if indexed:
            fd = nt.FieldDef(fd.name, fd.sftype, fd.event, fd.all, fd.def_, fd.in_, fd.out,
                             fd.dyn, fd.ndt, fd.default_text, fd.quant)
        self.field_text(fd, value, indent, prefix)


def sf_text(ftype: str, v: Any) -> str:
    """One SF value as BT text."""
    if ftype == "SFBool":
        return "TRUE" if v else "FALSE"
    if ftype == "SFInt32":
        return str(int(v))
    if ftype == "SFFloat":
        return format_float32(v)
    if ftype == "SFTime":
        return repr(float(v))
    if ftype in nt.NCOMP:
        return " ".join(format_float32(x) for x in v)
    if ftype in ("SFString", "SFScript"):
        return _quote(v)
    if ftype == "SFURL":
        if isinstance(v, ODUrl):
            return str(v.od_id)
        return _quote(v)
    if ftype == "SFImage":
        parts = [str(v.width), str(v.height), str(v.components)]
        c = v.components
        for i in range(v.width * v.height):
            parts.append("0x" + v.pixels[i * c:(i + 1) * c].hex().upper())
        return " ".join(parts)
    raise EncodeError(f"cannot write a {ftype} value")


def mf_text(sftype: str, values: Iterable) -> str:
    sep = ", " if sftype in nt.NCOMP and nt.NCOMP[sftype] > 1 or sftype == "SFImage" else " "
    if sftype in _FAST_MF and sftype != "SFTime" and values is not None:
        text = _mf_numbers_text(sftype, values, sep)
        if text is not None:
            return "[" + text + "]"
    return "[" + sep.join(sf_text(sftype, v) for v in values) + "]"


def _mf_numbers_text(sftype: str, values, sep: str) -> str | None:
    """The text of an MFInt32 / MFFloat / MFVec field in one vectorised pass, or None when the
    values are not a plain rectangle of numbers (the per-value path then reports the problem)."""
    ncomp = nt.NCOMP.get(sftype, 1)
    try:
        if sftype == "SFInt32":
            if not all(type(v) is int for v in values):        # bools, floats: per value
                return None
            return " ".join(map(str, values))
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        return None
    if arr.shape != ((len(arr),) if ncomp == 1 else (len(arr), ncomp)):
        return None
    return format_float32_array(arr, " ", ncomp, sep)


def _quote(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _iod_text(obj: Any, indent: int, lines: list[str], prefix: str) -> None:
    pad = " " * indent
    if isinstance(obj, dict):
        lines.append(f"{pad}{prefix}{obj.get('_type', 'Descriptor')} {{")
        for k, v in obj.items():
            if k != "_type":
                _iod_text(v, indent + 1, lines, f"{k} ")
        lines.append(f"{pad}}}")
    elif isinstance(obj, list):
        lines.append(f"{pad}{prefix}[")
        for v in obj:
            _iod_text(v, indent + 1, lines, "")
        lines.append(f"{pad}]")
    elif isinstance(obj, bool):
        lines.append(f"{pad}{prefix}{'true' if obj else 'false'}")
    elif isinstance(obj, str):
        lines.append(f"{pad}{prefix}{_quote(obj)}")
    else:
        lines.append(f"{pad}{prefix}{obj}")


def config_iod(config: BifsConfig, iod: dict | None = None) -> dict:
    """An InitialObjectDescriptor block (as :attr:`BtDocument.iod` holds it) carrying ``config``;
    other entries of ``iod`` are kept, the BIFSConfig is replaced."""
    dsi: dict[str, Any] = {"_type": "BIFSv2Config" if config.version == 2 else "BIFSConfig"}
    if config.version == 2:
        dsi["use3DMeshCoding"] = config.use_3d_mesh_coding
        dsi["usePredictiveMFField"] = config.use_predictive_mf_field
    dsi["nodeIDbits"] = config.node_id_bits
    if config.route_id_bits:
        dsi["routeIDbits"] = config.route_id_bits
    dsi["isCommandStream"] = config.is_command_stream
    dsi["pixelMetric"] = config.pixel_metric
    if config.pixel_width or config.pixel_height:
        dsi["pixelWidth"] = config.pixel_width
        dsi["pixelHeight"] = config.pixel_height
    if iod is None:
        iod = {"_type": "InitialObjectDescriptor", "objectDescriptorID": 1,
               "audioProfileLevelIndication": 255, "visualProfileLevelIndication": 254,
               "sceneProfileLevelIndication": 254, "graphicsProfileLevelIndication": 254,
               "ODProfileLevelIndication": 255,
               "esDescr": [{"_type": "ES_Descriptor", "ES_ID": 1,
                            "decConfigDescr": {"_type": "DecoderConfigDescriptor",
                                               "streamType": 3}}]}
    import copy
    iod = copy.deepcopy(iod)
    es = _scene_es(iod)
    if es is None:
        es = {"_type": "ES_Descriptor", "ES_ID": 1,
              "decConfigDescr": {"_type": "DecoderConfigDescriptor", "streamType": 3}}
        iod.setdefault("esDescr", []).append(es)
    dc = {"_type": "DecoderConfigDescriptor", "objectTypeIndication": config.version}
    dc.update((k, v) for k, v in es["decConfigDescr"].items()
              if k not in ("_type", "objectTypeIndication", "decSpecificInfo"))
    dc["decSpecificInfo"] = dsi
    es["decConfigDescr"] = dc
    return iod


def _refuse_protos(stream: BifsStream, what: str) -> None:
    """Writing PROTO declarations and instances is not done yet: say so rather than drop
    them."""
    for au in stream.access_units:
        for c in au.commands:
            if getattr(c, "protos", None):
                raise EncodeError(f"writing PROTOs ({c.protos[0].name}, ...) as {what} is not "
                                  f"supported yet")


def write_bt(doc_or_stream: BtDocument | BifsStream, *, config: BifsConfig | None = None,
             names: dict[str, int] | None = None, iod: dict | None = None) -> str:
    """The stream as BT text in MP4Box's dump style (see the module docstring).

    ``config`` (default: the document's config, none for a bare stream) adds an
    InitialObjectDescriptor/BIFSConfig header; ``names`` (DEF name -> ID) names DEF'd nodes that
    have no ``name`` of their own (default: the document's names, else ``N<id-1>``); ``iod``
    (default: the document's) is the InitialObjectDescriptor to write around ``config``.
    A name BT cannot carry is replaced by ``N<id-1>`` with a FormatWarning."""
    if isinstance(doc_or_stream, BtDocument):
        stream = doc_or_stream.stream
        config = config if config is not None else doc_or_stream.config
        names = names if names is not None else doc_or_stream.names
        iod = iod if iod is not None else doc_or_stream.iod
    else:
        stream = doc_or_stream
    _refuse_protos(stream, "BT")
    id_names: dict[int, str] = {}
    for n, i in (names or {}).items():
        m = _AUTO_NODE.match(n)
        if not (m and int(m.group(1)) + 1 == i):
            id_names.setdefault(i, n)
    w = _Writer({})
    for i, n in id_names.items():
        if w.usable(n, i):
            w.id_names[i] = n
    body: list[str] = []
    types: dict[int, str] = {}

    def collect(node: Node | None, seen: set) -> None:
        if node is None or id(node) in seen:
            return
        seen.add(id(node))
        if node.node_id is not None:
            types[node.node_id] = node.type
            w.nodes_by_id[node.node_id] = node
        for v in node.fields.values():
            if isinstance(v, Node):
                collect(v, seen)
            elif isinstance(v, list):
                for x in v:
                    if isinstance(x, Node):
                        collect(x, seen)

    w.types, w.collect = types, collect          # for command buffers inside nodes
    aus = stream.access_units
    start = 0
    if (aus and aus[0].time == 0 and aus[0].is_rap and len(aus[0].commands) == 1
            and isinstance(aus[0].commands[0], SceneReplace)
            and aus[0].commands[0].root is not None):
        sr = aus[0].commands[0]
        collect(sr.root, set())
        w.lines = body
        w.node_text(sr.root, 0, "")
        for r in sr.routes:
            body.append(w.route_text(r, 0))
        start = 1
    for au in aus[start:]:
        if body:
            body.append("")
        body.append(f"{'RAP ' if au.is_rap else ''}AT {au.time} {{")
        for c in au.commands:
            _command_text(w, c, types, collect, body)
        body.append("}")
    out: list[str] = []
    if config is not None:
        _iod_text(config_iod(config, iod), 0, out, "")
        out.append("")
    # IDs text order would not reproduce: fix them with the pragma comment
    expect: dict[str, int] = {}
    nxt = 1
    taken = {int(n[1:]) + 1 for n, _ in w.def_order if _AUTO_NODE.match(n)}
    mismatch = []
    for n, i in w.def_order:
        if n in expect:
            continue
        m = _AUTO_NODE.match(n)
        if m:
            expect[n] = int(m.group(1)) + 1
        else:
            while nxt in taken:
                nxt += 1
            expect[n] = nxt
            taken.add(nxt)
        if expect[n] != i:
            mismatch.append((n, i))
    # routes are numbered in text order whatever their names (see _assign_ids)
    route_expect: dict[str, int] = {}
    for n, _ in w.route_def_order:
        route_expect.setdefault(n, len(route_expect) + 1)
    route_mismatch = [n for n, i in w.route_def_order if route_expect[n] != i]
    if mismatch or route_mismatch:
        fixed = {}
        for n, i in w.def_order if mismatch else ():
            fixed.setdefault(n, i)
        for n, i in w.route_def_order if route_mismatch else ():
            fixed.setdefault(n, i)
        out.append("# fbacodec:ids " + " ".join(f"{n}={i}" for n, i in fixed.items()))
    out.extend(body)
    return "\n".join(out) + "\n"


def _command_text(w: _Writer, c, types: dict[int, str], collect, body: list[str]) -> None:
    lines_before = w.lines
    w.lines = body
    try:
        if isinstance(c, SceneReplace):
            w.written = set()
            collect(c.root, set())
            w.node_text(c.root, 1, "REPLACE SCENE BY ")
            for r in c.routes:
                body.append(w.route_text(r, 1))
        elif isinstance(c, NodeInsert):
            collect(c.node, set())
            tgt = w.name_of(c.target)
            if c.position == -1:
                w.node_text(c.node, 1, f"APPEND TO {tgt}.children ")
            else:
                w.node_text(c.node, 1, f"INSERT AT {tgt}.children[{c.position}] ")
        elif isinstance(c, NodeDelete):
            body.append(f" DELETE {w.name_of(c.node)}")
        elif isinstance(c, NodeDeleteEx):
            body.append(f" XDELETE {w.name_of(c.node)}")
        elif isinstance(c, NodeReplace):
            collect(c.new, set())
            w.node_text(c.new, 1, f"REPLACE {w.name_of(c.node)} BY ")
        elif isinstance(c, FieldReplace):
            _collect_value(c.value, collect)
            w.value_for(c.node, c.field, c.value, 1, f"REPLACE {w.name_of(c.node)}.{c.field} BY ",
                        types)
        elif isinstance(c, IndexedValueInsert):
            _collect_value(c.value, collect)
            tgt = f"{w.name_of(c.node)}.{c.field}"
            # "APPEND TO X.children" is a NodeInsert: an indexed insert appends without TO
            pre = f"APPEND {tgt} " if c.position == -1 else f"INSERT {tgt}[{c.position}] "
            w.value_for(c.node, c.field, c.value, 1, pre, types, indexed=True)
        elif isinstance(c, IndexedValueReplace):
            _collect_value(c.value, collect)
            w.value_for(c.node, c.field, c.value, 1,
                        f"REPLACE {w.name_of(c.node)}.{c.field}[{c.position}] BY ", types,
                        indexed=True)
        elif isinstance(c, IndexedValueDelete):
            body.append(f" DELETE {w.name_of(c.node)}.{c.field}[{c.position}]")
        elif isinstance(c, RouteInsert):
            body.append(w.route_text(c.route, 1, "INSERT ROUTE"))
        elif isinstance(c, RouteDelete):
            body.append(f" DELETE ROUTE {w.route_name(c.route_id)}")
        elif isinstance(c, RouteReplace):
            body.append(f" REPLACE ROUTE {w.route_name(c.route_id)} BY {w.name_of(c.out_node)}."
                        f"{c.out_field} TO {w.name_of(c.in_node)}.{c.in_field}")
        elif isinstance(c, MultipleReplace):
            ntype = types.get(c.node)
            if ntype is None:
                raise EncodeError(f"command on node ID {c.node}, which the scene never defines")
            body.append(f" MULTIPLEREPLACE {w.name_of(c.node)} {{")
            nd = nt.node_def(ntype)
            for f, v in c.values.items():
                _collect_value(v, collect)
                if not nd.has_field(f):
                    raise EncodeError(f"node {ntype} has no field {f!r}")
                w.field_text(nd.field(f), v, 2, f"{f} ")
            body.append(" }")
        elif isinstance(c, MultipleIndexedReplace):
            body.append(f" MULTIPLEINDREPLACE {w.name_of(c.node)}.{c.field} [")
            for pos, v in c.values.items():
                _collect_value(v, collect)
                w.value_for(c.node, c.field, v, 2, f"[{pos}] ", types, indexed=True)
            body.append(" ]")
        elif isinstance(c, GlobalQuantizer):
            collect(c.node, set())
            w.node_text(c.node, 1, "GLOBALQP ")
        elif isinstance(c, XReplace):
            _xreplace_text(w, c, types, collect)
        elif isinstance(c, ProtoDelete):
            body.append(f" DELETEPROTO [{' '.join(str(i) for i in c.proto_ids)}]")
        elif isinstance(c, ProtoDeleteAll):
            body.append(" DELETEPROTO ALL")
        else:
            raise EncodeError(f"unknown command {type(c).__name__}")
    finally:
        w.lines = lines_before


def _xreplace_text(w: "_Writer", c: XReplace, types: dict[int, str], collect) -> None:
    """``XREPLACE [LAST] N.f[index | M.g][.childField] BY value | O.h`` (GPAC's form)."""
    ntype = types.get(c.node)
    if ntype is None:
        raise EncodeError(f"XReplace on node ID {c.node}, which the scene never defines")
    nd = nt.node_def(ntype)
    if not nd.has_field(c.field):
        raise EncodeError(f"node {ntype} has no field {c.field!r}")
    fd = nd.field(c.field)
    head = "XREPLACE LAST " if c.index == -1 else "XREPLACE "
    head += f"{w.name_of(c.node)}.{c.field}"
    indexed = c.index is not None or c.index_node is not None
    if c.index_node is not None:
        head += f"[{w.name_of(c.index_node)}.{c.index_field}]"
    elif c.index is not None and c.index != -1:
        head += f"[{c.index}]"
    if c.child_field is not None:
        children = w.nodes_by_id.get(c.node, Node(ntype)).fields.get(c.field)
        children = children if isinstance(children, list) else []
        k = c.index if c.index is not None and c.index >= 0 else -1
        child = children[k] if -len(children) <= k < len(children) else None
        if not isinstance(child, Node) or not node_def_of(child).has_field(c.child_field):
            raise EncodeError(f"XReplace {ntype}.{c.field}: no child node with a field "
                              f"{c.child_field!r} there")
        fd = node_def_of(child).field(c.child_field)
        head += f".{c.child_field}"
        indexed = False
    if c.from_node is not None:
        w.lines.append(f" {head} BY {w.name_of(c.from_node)}.{c.from_field}")
        return
    _collect_value(c.value, collect)
    if indexed:
        fd = nt.FieldDef(fd.name, fd.sftype, fd.event, fd.all, fd.def_, fd.in_, fd.out,
                         fd.dyn, fd.ndt, fd.default_text, fd.quant)
    w.field_text(fd, c.value, 1, f"{head} BY ")


def _collect_value(v: Any, collect) -> None:
    if isinstance(v, Node):
        collect(v, set())
    elif isinstance(v, list):
        for x in v:
            if isinstance(x, Node):
                collect(x, set())
