"""Writing BT, the MPEG-4 scene text MP4Box dumps (bifs.md §8): :func:`write_bt` prints a
scene in MP4Box's dump style, floats float32-exact; :func:`sf_text` / :func:`mf_text` a field
value; :func:`config_iod` the InitialObjectDescriptor of a BIFSConfig.

The reader is :mod:`fbacodec.scene.bt` (as GPAC keeps its BT loader and its scene dumper apart);
the conventions both follow (node IDs and the ``# fbacodec:ids`` pragma, the command spellings)
are described there.
"""

from __future__ import annotations

import base64
import re
import warnings
from typing import Any, Iterable

import numpy as np

from ..errors import EncodeError, FormatWarning
from ..float32 import format_float32, format_float32_array
from ..bifs import nodetables as nt
from ..bifs.coding import node_def_of, proto_node_def
from .model import (IS, BifsConfig, BifsStream, FieldReplace, GlobalQuantizer, Proto,
                    IndexedValueDelete, IndexedValueInsert, IndexedValueReplace,
                    MultipleIndexedReplace, MultipleReplace, Node, NodeDelete, NodeDeleteEx,
                    NodeInsert, NodeReplace, ODUrl, ProtoDelete, ProtoDeleteAll, ProtoInsert, Route,
                    RouteDelete, RouteInsert, RouteReplace, SceneReplace, XReplace)

from .bt import (_AUTO_NODE, _AUTO_ROUTE, _BYTE_FIELDS, _FAST_MF, _NAME, _RESERVED,
                 _TOKEN_BOUNDARY, BtDocument, _node_def, _scene_es, auto_name)

__all__ = ["write_bt", "sf_text", "mf_text", "config_iod"]


# --- writer ----------------------------------------------------------------------------------

class _RenameProto(Exception):
    """An instance whose PROTO name would resolve, on reading, to another PROTO (a later
    declaration of the same name): write_bt starts again with that PROTO renamed."""
    def __init__(self, proto: Proto):
        self.proto = proto


class _Writer:
    def __init__(self, id_names: dict[int, str], renames: dict[int, str] | None = None):
        self.lines: list[str] = []
        self.id_names = dict(id_names)      # node ID -> name to print (current)
        self.written: set[int] = set()      # id() of nodes already written since SceneReplace
        self.def_order: list[tuple[str, int]] = []
        self.route_names: dict[int, str] = {}
        self.name_ids: dict[str, int] = {}        # node names written -> their ID
        self.route_name_ids: dict[str, int] = {}
        self.types: dict[int, Node] = {}          # node ID -> node (commands in buffers)
        self.route_def_order: list[tuple[str, int]] = []
        # PROTO names as the BT reader binds them: an EXTERNPROTO's name at its declaration, a
        # PROTO's after its body (so a body still sees an earlier PROTO of the same name: GPAC's
        # dumps call several PROTOs "Proto0"); the PROTOs a body declares are its own
        self.visible: dict[str, Proto] = {}
        self.renames = renames if renames is not None else {}   # id(proto) -> name written

    def collect(self, node: Node | None, seen: set) -> None:
        """Record the types of the DEF'd nodes under ``node`` (typed command values)."""
        if node is None or id(node) in seen:
            return
        seen.add(id(node))
        if node.node_id is not None:
            self.types[node.node_id] = node
        for v in node.fields.values():
            if isinstance(v, Node):
                self.collect(v, seen)
            elif isinstance(v, list) and any(issubclass(t, Node) for t in set(map(type, v))):
                for x in v:         # (a list of values, ~all of a face, is skipped at C speed)
                    if isinstance(x, Node):
                        self.collect(x, seen)

    def def_of(self, node_id: int) -> nt.NodeDef:
        node = self.types.get(node_id)
        if node is None:
            raise EncodeError(f"command on node ID {node_id}, which the scene never defines")
        return node_def_of(node)

    # -- PROTOs (bifs.md §2.6) ----------------------------------------------------------------
    def proto_name(self, p: Proto) -> str:
        name = self.renames.get(id(p), p.name)
        if not _NAME.match(name) or name in _RESERVED or nt.is_known_node(name):
            # not a name BT can declare (the reader refuses a node type's name)
            base = name if _NAME.match(name) and name not in _RESERVED else "Proto"
            k = 1
            while f"{base}_{k}" in self.visible or nt.is_known_node(f"{base}_{k}"):
                k += 1
            name = self.renames[id(p)] = f"{base}_{k}"
        return name

    def proto_text(self, p: Proto, indent: int) -> None:
        """``PROTO name [ interface ] { PROTOs, nodes, ROUTEs }`` or ``EXTERNPROTO name
        [ interface ] urls``, laid out as MP4Box dumps them.  The body has its own DEF names and
        IDs (the reader numbers them from 1 in text order)."""
        pad = " " * indent
        name = self.proto_name(p)
        extern = p.extern_urls is not None
        self.lines.append(f"{pad}{'EXTERNPROTO' if extern else 'PROTO'} {name} [")
        nd = proto_node_def(p)
        for pf in p.fields:
            head = f"{pf.event} {pf.type} {pf.name}"
            if pf.event in ("eventIn", "eventOut"):
                self.lines.append(f"{pad} {head}")
            elif pf.type == "MFNode" and not pf.default:
                self.lines.extend((f"{pad} {head} [", f"{pad} ]"))     # as MP4Box writes it
            else:
                self.field_text(nd.field(pf.name), pf.default, indent + 1, f"{head} ")
        if extern:
            self.visible[name] = p
            self.lines.extend((f"{pad}] {_extern_urls_text(p.extern_urls)}", ""))
            return
        self.lines.append(f"{pad}] {{")
        saved = (self.id_names, self.written, self.def_order, self.route_names, self.name_ids,
                 self.route_name_ids, self.types, self.route_def_order, self.visible)
        self.id_names, self.written, self.def_order, self.route_names = {}, set(), [], {}
        self.name_ids, self.route_name_ids, self.types, self.route_def_order = {}, {}, {}, []
        self.visible = dict(self.visible)
        try:
            for q in p.protos:
                self.proto_text(q, indent + 1)
            seen: set = set()
            for n in p.body:
                self.collect(n, seen)
            for n in p.body:
                self.node_text(n, indent + 1, "")
            for r in p.routes:
                self.lines.append(self.route_text(r, indent + 1))
            _check_text_order(name, "node", self.def_order)
            _check_text_order(name, "route", self.route_def_order)
        finally:
            (self.id_names, self.written, self.def_order, self.route_names, self.name_ids,
             self.route_name_ids, self.types, self.route_def_order, self.visible) = saved
        self.lines.append(f"{pad}}}")
        self.visible[name] = p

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
        if node.proto is not None:
            head = self.proto_name(node.proto)
            if self.visible.get(head) is not node.proto:
                raise _RenameProto(node.proto)
        if node.node_id is not None:
            own = self.usable(node.name, node.node_id)
            name = own or self.id_names.get(node.node_id) or auto_name(node.node_id)
            if own:
                self.id_names[node.node_id] = own
            self.written.add(id(node))
            self.def_order.append((name, node.node_id))
            head = f"DEF {name} {head}"
        if node.proto is None and not nt.is_known_node(node.type):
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
            value = node.fields.get(pf.name, fd.default)
            if isinstance(value, IS):
                self.lines.append(f"{pad} {pf.event} {pf.type} {pf.name} IS {value.field}")
            elif pf.event != "field":
                self.lines.append(f"{pad} {pf.event} {pf.type} {pf.name}")
            else:
                self.field_text(fd, value, indent + 1, f"field {pf.type} {pf.name} ")
        items = node.fields.items() if node.script_fields else _dump_order(nd, node.fields)
        for fname, value in items:
            if fname in declared:
                continue
            if not nd.has_field(fname):
                raise EncodeError(f"node {node.type} has no field {fname!r}")
            if (node.type, fname) in _BYTE_FIELDS and isinstance(value, str) and value:
                # bytes, written as GPAC dumps them (a data: URL; the reader decodes it)
                value = "data:application/octet-string;base64," + \
                    base64.b64encode(value.encode("utf-8")).decode("ascii")
            self.field_text(nd.field(fname), value, indent + 1, f"{fname} ")
        self.lines.append(f"{pad}}}")

    def field_text(self, fd: nt.FieldDef, value: Any, indent: int, prefix: str) -> None:
        pad = " " * indent
        if isinstance(value, IS):
            self.lines.append(f"{pad}{prefix}IS {value.field}")
        elif fd.type == "SFNode":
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
                _command_text(self, c, self.lines)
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
        # "DEF R0 ROUTE ..." in a scene, "INSERT ROUTE DEF R0 ..." as a command (MP4Box's dumps)
        head = f"{d}ROUTE" if keyword == "ROUTE" else f"{keyword} {d}".rstrip()
        return (f"{pad}{head} {self.name_of(r.out_node)}."
                f"{r.out_field} TO {self.name_of(r.in_node)}.{r.in_field}")

    def value_for(self, node_id: int, fname: str, value: Any, indent: int, prefix: str,
                  indexed: bool = False) -> None:
        nd = self.def_of(node_id)
        if not nd.has_field(fname):
            raise EncodeError(f"node {self.types[node_id].type} has no field {fname!r}")
        fd = nd.field(fname)
        if indexed:
            fd = nt.FieldDef(fd.name, fd.sftype, fd.event, fd.all, fd.def_, fd.in_, fd.out,
                             fd.dyn, fd.ndt, fd.default_text, fd.quant)
        self.field_text(fd, value, indent, prefix)


def sf_text(ftype: str, v: Any) -> str:
    """One SF value as BT text."""
    if ftype == "SFBool":
        return "true" if v else "false"              # MP4Box's spelling (it reads both)
    if ftype == "SFInt32":
        return str(int(v))
    if ftype == "SFFloat":
        return format_float32(v)
    if ftype == "SFTime":
        # exact; an integral time without ".0", as MP4Box prints it
        v = float(v)
        return str(int(v)) if v.is_integer() and 0 < abs(v) < 1e15 or v == 0 and \
            str(v) == "0.0" else repr(v)                # (-0.0 keeps its sign)
    if ftype in nt.NCOMP:
        return " ".join(format_float32(x) for x in v)
    if ftype in ("SFString", "SFScript"):
        return _quote(v)
    if ftype == "SFURL":
        if isinstance(v, ODUrl):
            return f"od:{v.od_id}"                       # as MP4Box dumps an OD URL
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
            if not set(map(type, values)) <= {int}:            # bools, floats: per value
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
    if config.version == 2:
        dsi["protoIDbits"] = config.proto_id_bits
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


_NODE_VALUED = frozenset(("SFNode", "MFNode", "SFCommandBuffer", "MFAttrRef"))


def _dump_order(nd: nt.NodeDef, fields: dict) -> list:
    """A node's fields in MP4Box's dump order (docs/bifs-nodes.md, "BT dump order"): in field
    table order, first the plain values and the IS bindings (whatever their type), then the
    fields holding nodes or commands."""
    order = {f.name: k for k, f in enumerate(nd.fields)}

    def key(kv):
        name, v = kv
        late = (not isinstance(v, IS) and nd.has_field(name)
                and nd.field(name).type in _NODE_VALUED)
        return late, order.get(name, len(order))
    return sorted(fields.items(), key=key)


def _extern_urls_text(urls: list) -> str:
    """An EXTERNPROTO's URLs as MP4Box writes one: ``"od:20"`` for an object descriptor,
    ``""urn:...""`` (the URL between two empty strings) for a URL without blanks or quotes; a
    list otherwise."""
    if len(urls) == 1:
        u = urls[0]
        if isinstance(u, ODUrl):
            return f'"od:{u.od_id}"'
        # (the reader takes that form as one GPAC word: it must not start at a token boundary,
        # and a blank, quote, bracket, brace or comma would end or change it)
        if u and u[0] not in _TOKEN_BOUNDARY and u[:3].lower() != "od:" \
                and not any(ch in u for ch in ' \t\r\n\f\v"{}[],'):
            return f'""{u}""'
    return mf_text("SFURL", urls)


def _check_text_order(proto: str, what: str, order: list[tuple[str, int]]) -> None:
    """A PROTO body's DEF'd nodes (routes) take IDs 1, 2, ... in text order when read back:
    IDs that are not in that order cannot be written."""
    seen: dict[str, int] = {}
    for n, i in order:
        if n not in seen:
            seen[n] = len(seen) + 1
            if seen[n] != i:
                raise EncodeError(f"PROTO {proto}: its body's {what} IDs are not in text order "
                                  f"({n} has ID {i}, BT would read {seen[n]})")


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
    renames: dict[int, str] = {}
    while True:
        try:
            return _write_bt(stream, config, names, iod, renames)
        except _RenameProto as e:
            # the instance's PROTO is shadowed by a later one of the same name: give it its own
            k = 1
            while f"{e.proto.name}_{k}" in renames.values():
                k += 1
            if id(e.proto) in renames:
                raise EncodeError(f"PROTO {e.proto.name}: an instance that BT cannot name "
                                  f"(used before its declaration?)") from None
            renames[id(e.proto)] = f"{e.proto.name}_{k}"


def _write_bt(stream: BifsStream, config: BifsConfig | None, names: dict[str, int] | None,
              iod: dict | None, renames: dict[int, str]) -> str:
    id_names: dict[int, str] = {}
    for n, i in (names or {}).items():
        m = _AUTO_NODE.match(n)
        if not (m and int(m.group(1)) + 1 == i):
            id_names.setdefault(i, n)
    w = _Writer({}, renames)
    for i, n in id_names.items():
        if w.usable(n, i):
            w.id_names[i] = n
    body: list[str] = []
    aus = stream.access_units
    start = 0
    if (aus and aus[0].time == 0 and aus[0].is_rap and len(aus[0].commands) == 1
            and isinstance(aus[0].commands[0], SceneReplace)
            and aus[0].commands[0].root is not None):
        sr = aus[0].commands[0]
        w.collect(sr.root, set())
        w.lines = body
        for p in sr.protos:
            w.proto_text(p, 0)
        w.node_text(sr.root, 0, "")
        for r in sr.routes:
            body.append(w.route_text(r, 0))
        start = 1
    for au in aus[start:]:
        if body:
            body.append("")
        body.append(f"{'RAP ' if au.is_rap else ''}AT {au.time} {{")
        for c in au.commands:
            _command_text(w, c, body)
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


def _command_text(w: _Writer, c, body: list[str]) -> None:
    lines_before = w.lines
    w.lines = body
    collect = w.collect
    try:
        if isinstance(c, SceneReplace):
            w.written = set()
            collect(c.root, set())
            if c.protos:
                # the new scene's PROTO list, between BY and its root (as MP4Box dumps it)
                body.append(" REPLACE SCENE BY")
                for p in c.protos:
                    w.proto_text(p, 2)
                w.node_text(c.root, 1, "")
            else:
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
            w.value_for(c.node, c.field, c.value, 1, f"REPLACE {w.name_of(c.node)}.{c.field} BY ")
        elif isinstance(c, IndexedValueInsert):
            _collect_value(c.value, collect)
            tgt = f"{w.name_of(c.node)}.{c.field}"
            # "APPEND TO X.children" is a NodeInsert: an indexed insert appends without TO
            pre = f"APPEND {tgt} " if c.position == -1 else f"INSERT {tgt}[{c.position}] "
            w.value_for(c.node, c.field, c.value, 1, pre, indexed=True)
        elif isinstance(c, IndexedValueReplace):
            _collect_value(c.value, collect)
            w.value_for(c.node, c.field, c.value, 1,
                        f"REPLACE {w.name_of(c.node)}.{c.field}[{c.position}] BY ", indexed=True)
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
            nd = w.def_of(c.node)
            body.append(f" MULTIPLEREPLACE {w.name_of(c.node)} {{")
            for f, v in c.values.items():
                _collect_value(v, collect)
                if not nd.has_field(f):
                    raise EncodeError(f"node {w.types[c.node].type} has no field {f!r}")
                w.field_text(nd.field(f), v, 2, f"{f} ")
            body.append(" }")
        elif isinstance(c, MultipleIndexedReplace):
            body.append(f" MULTIPLEINDREPLACE {w.name_of(c.node)}.{c.field} [")
            for pos, v in c.values.items():
                _collect_value(v, collect)
                w.value_for(c.node, c.field, v, 2, f"[{pos}] ", indexed=True)
            body.append(" ]")
        elif isinstance(c, GlobalQuantizer):
            collect(c.node, set())
            w.node_text(c.node, 1, "GLOBALQP ")
        elif isinstance(c, XReplace):
            _xreplace_text(w, c, collect)
        elif isinstance(c, ProtoInsert):
            body.append(" INSERTPROTO [")
            for p in c.protos:
                w.proto_text(p, 2)
            body.append(" ]")
        elif isinstance(c, ProtoDelete):
            body.append(f" DELETEPROTO [{' '.join(str(i) for i in c.proto_ids)}]")
        elif isinstance(c, ProtoDeleteAll):
            body.append(" DELETEPROTO ALL")
        else:
            raise EncodeError(f"unknown command {type(c).__name__}")
    finally:
        w.lines = lines_before


def _xreplace_text(w: "_Writer", c: XReplace, collect) -> None:
    """``XREPLACE [LAST] N.f[index | M.g][.childField] BY value | O.h`` (GPAC's form)."""
    nd = w.def_of(c.node)
    if not nd.has_field(c.field):
        raise EncodeError(f"node {w.types[c.node].type} has no field {c.field!r}")
    fd = nd.field(c.field)
    head = "XREPLACE LAST " if c.index == -1 else "XREPLACE "
    head += f"{w.name_of(c.node)}.{c.field}"
    indexed = c.index is not None or c.index_node is not None
    if c.index_node is not None:
        head += f"[{w.name_of(c.index_node)}.{c.index_field}]"
    elif c.index is not None and c.index != -1:
        head += f"[{c.index}]"
    if c.child_field is not None:
        # the child whose field table the index resolves to: as the decoder and the reader
        children = w.types[c.node].fields.get(c.field)
        children = children if isinstance(children, list) else []
        k = c.index if c.index is not None and c.index >= 0 else -1
        child = children[k] if -len(children) <= k < len(children) else None
        if not isinstance(child, Node) or not node_def_of(child).has_field(c.child_field):
            raise EncodeError(f"XReplace {w.types[c.node].type}.{c.field}: no child node with a "
                              f"field {c.child_field!r} there")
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
