"""Scene JSON: a documented, lossless JSON form of a BIFS stream (``docs/scene-json.md``).

``scene_to_json(stream)`` gives a plain dict (``json.dumps``-ready) with ``"format":
"fbacodec-scene"``, ``"version": 1``; ``scene_from_json(obj)`` reads it back.  Field values keep
their BIFS types: float fields (SFFloat and vector components) are written as the shortest
decimal that reads back to the same float32 and are rounded to float32 when read (BIFS stores
floats as float32); SFTime is float64, written exactly.  Malformed input -> ParseError naming the
JSON path of the problem (``$.access_units[0].commands[1].node.fields.point[3]``).
"""

from __future__ import annotations

import json
import math
from itertools import chain
from typing import Any

import numpy as np

from ..errors import EncodeError, ParseError
from ..bifs import nodetables as nt
from ..limits import LimitError, Limits, resolve
from ..float32 import format_float32, format_float32_array, to_float32
from .bt import _vectors
from .compare import diff, scenes_equal          # re-exported for convenience
from .model import (AccessUnit, BifsConfig, BifsStream, FieldReplace, GlobalQuantizer,
                    IndexedValueDelete, IndexedValueInsert, IndexedValueReplace,
                    MultipleIndexedReplace, MultipleReplace, Node, NodeDelete, NodeDeleteEx,
                    NodeInsert, NodeReplace, ODUrl, Route, RouteDelete, RouteInsert, RouteReplace,
                    SceneReplace, SFImage, ProtoField, IS, Proto, ProtoDelete, ProtoDeleteAll,
                    ProtoInsert, XReplace)
from ..bifs.coding import node_def_of, proto_node_def
from ..bifs.script import SCRIPT_EVENTS, empty_default_text

__all__ = ["FORMAT", "VERSION", "scene_to_json", "scene_from_json", "load_scene_json", "diff",
           "scenes_equal"]

FORMAT = "fbacodec-scene"
VERSION = 1
MAX_DEPTH = Limits.max_depth        # the default; ``limits.max_depth`` applies
_NUMERIC_MF = {"SFInt32", "SFFloat", "SFTime", *nt.NCOMP}

_CONFIG_KEYS = {        # JSON key -> (BifsConfig attribute, type)
    "version": ("version", int), "nodeIDbits": ("node_id_bits", int),
    "routeIDbits": ("route_id_bits", int), "protoIDbits": ("proto_id_bits", int),
    "use3DMeshCoding": ("use_3d_mesh_coding", bool),
    "usePredictiveMFField": ("use_predictive_mf_field", bool),
    "isCommandStream": ("is_command_stream", bool), "pixelMetric": ("pixel_metric", bool),
    "pixelWidth": ("pixel_width", int), "pixelHeight": ("pixel_height", int),
    "randomAccess": ("random_access", bool), "animNodeIDs": ("anim_node_ids", list),
}


# --- to JSON -----------------------------------------------------------------------------------

def _f32(v: float) -> float:
    f = to_float32(float(v))
    if math.isnan(f) or math.isinf(f):
        raise EncodeError(f"cannot write {v!r} as a BIFS float")
    return float(format_float32(f))


class _Out:
    def __init__(self):
        self.written: set[int] = set()     # id() of DEF'd nodes already written (-> USE)
        self.types: dict[int, Node] = {}   # node ID -> node, for typed command values
        # SFCommandBuffer values are written after the rest of their AU (PROTO body), as the
        # decoder decodes them and the reader reads them: (JSON list to fill, commands)
        self.buffers: list[tuple[list, list]] = []

    def flush_buffers(self) -> None:
        while self.buffers:
            out, cmds = self.buffers.pop(0)
            out.extend(self.command(c) for c in cmds or [])

    def node(self, n: Node | None) -> Any:
        if n is None:
            return None
        if n.node_id is not None and id(n) in self.written:
            return {"USE": n.name if n.name else n.node_id}
        if n.proto is None and not nt.is_known_node(n.type):
            raise EncodeError(f"unknown node type {n.type!r}")
        out: dict[str, Any] = {"node": n.type}
        if n.proto is not None:
            # an instance names its PROTO by ID, as the bitstream does (docs/scene-json.md)
            out["proto"] = n.proto.proto_id
        if n.node_id is not None:
            out["id"] = n.node_id
            if n.name:
                out["DEF"] = n.name
            self.written.add(id(n))
            self.types[n.node_id] = n
        nd = node_def_of(n)
        if n.script_fields:
            # a Script's own field declarations, in order (their values are in "fields")
            out["script_fields"] = [{"event": f.event, "type": f.type, "name": f.name}
                                    for f in n.script_fields]
        fields = {}
        for k, v in n.fields.items():
            if not nd.has_field(k):
                raise EncodeError(f"node {n.type} has no field {k!r}")
            fields[k] = self.value(nd.field(k).type, v)
        out["fields"] = fields
        return out

    def value(self, ftype: str, v: Any) -> Any:
        if isinstance(v, IS):
            return {"IS": v.field}
        if ftype.startswith("MF"):
            sft = nt.sf_type(ftype)
            if sft == "SFInt32" and set(map(type, v)) <= {int}:
                return list(v)                     # (what int() of each would give)
            if sft in nt.NCOMP and sft != "SFTime" and len(v):
                fast = _mf_floats_json(sft, v)
                if fast is not None:
                    return fast
            return [self.value(sft, x) for x in v]
        if ftype == "SFNode":
            return self.node(v)
        if ftype == "SFBool":
            return bool(v)
        if ftype == "SFInt32":
            return int(v)
        if ftype == "SFFloat":
            return _f32(v)
        if ftype == "SFTime":
            return float(v)
        if ftype in nt.NCOMP:
            return [_f32(x) for x in v]
        if ftype in ("SFString", "SFScript"):
            return str(v)
        if ftype == "SFURL":
            return {"od": v.od_id} if isinstance(v, ODUrl) else str(v)
        if ftype == "SFImage":
            return {"width": v.width, "height": v.height, "components": v.components,
                    "pixels": v.pixels.hex()}
        if ftype == "SFCommandBuffer":
            out: list = []
            self.buffers.append((out, v))
            return out
        raise EncodeError(f"cannot write a {ftype} value")

    def field_value(self, node_id: int, fname: str, v: Any, indexed: bool = False) -> Any:
        t = self.types.get(node_id)
        if t is None:
            raise EncodeError(f"command on node ID {node_id}, which the stream never defines")
        nd = node_def_of(t)
        if not nd.has_field(fname):
            raise EncodeError(f"node {t.type} has no field {fname!r}")
        ftype = nd.field(fname).type
        return self.value(nt.sf_type(ftype) if indexed else ftype, v)

    def proto(self, p: Proto) -> dict:
        """A PROTO / EXTERNPROTO declaration; its body has its own DEF IDs (and USEs)."""
        out: dict[str, Any] = {"proto": p.name, "id": p.proto_id}
        nd = proto_node_def(p)
        fields = []
        for pf in p.fields:
            f: dict[str, Any] = {"event": pf.event, "type": pf.type, "name": pf.name}
            if pf.event in ("field", "exposedField"):
                f["default"] = self.value(nd.field(pf.name).type, pf.default)
            fields.append(f)
        out["fields"] = fields
        if p.extern_urls is not None:
            out["extern"] = self.value("MFURL", p.extern_urls)
            return out
        saved = self.written, self.types, self.buffers
        self.written, self.types, self.buffers = set(), {}, []
        try:
            out["protos"] = [self.proto(q) for q in p.protos]
            out["body"] = [self.node(n) for n in p.body]
            out["routes"] = [self.route(r) for r in p.routes]
            self.flush_buffers()
        finally:
            self.written, self.types, self.buffers = saved
        return out

    def route(self, r: Route) -> dict:
        out: dict[str, Any] = {}
        if r.route_id is not None:
            out["id"] = r.route_id
        if r.name:
            out["DEF"] = r.name
        out.update(out_node=r.out_node, out_field=r.out_field, in_node=r.in_node,
                   in_field=r.in_field)
        return out

    def command(self, c: Any) -> dict:
        name = type(c).__name__
        o: dict[str, Any] = {"command": name}
        if isinstance(c, SceneReplace):
            self.written = set()
            if c.protos:
                o["protos"] = [self.proto(p) for p in c.protos]
            o["root"] = self.node(c.root)
            o["routes"] = [self.route(r) for r in c.routes]
            o["use_names"] = bool(c.use_names)
        elif isinstance(c, NodeInsert):
            o.update(target=c.target, position=c.position, node=self.node(c.node))
        elif isinstance(c, (NodeDelete, NodeDeleteEx)):
            o["node"] = c.node
        elif isinstance(c, NodeReplace):
            o.update(node=c.node, new=self.node(c.new))
        elif isinstance(c, FieldReplace):
            o.update(node=c.node, field=c.field, value=self.field_value(c.node, c.field, c.value))
        elif isinstance(c, (IndexedValueInsert, IndexedValueReplace)):
            o.update(node=c.node, field=c.field, position=c.position,
                     value=self.field_value(c.node, c.field, c.value, indexed=True))
        elif isinstance(c, IndexedValueDelete):
            o.update(node=c.node, field=c.field, position=c.position)
        elif isinstance(c, RouteInsert):
            o["route"] = self.route(c.route)
        elif isinstance(c, RouteDelete):
            o["route_id"] = c.route_id
        elif isinstance(c, RouteReplace):
            o.update(route_id=c.route_id, out_node=c.out_node, out_field=c.out_field,
                     in_node=c.in_node, in_field=c.in_field)
        elif isinstance(c, MultipleReplace):
            o.update(node=c.node, values={k: self.field_value(c.node, k, v)
                                          for k, v in c.values.items()})
        elif isinstance(c, MultipleIndexedReplace):
            o.update(node=c.node, field=c.field,
                     values=[[int(p), self.field_value(c.node, c.field, v, indexed=True)]
                             for p, v in c.values.items()])
        elif isinstance(c, GlobalQuantizer):
            o["node"] = self.node(c.node)
        elif isinstance(c, XReplace):
            o.update(node=c.node, field=c.field)
            if c.index is not None:
                o["index"] = c.index
            if c.index_node is not None:
                o.update(index_node=c.index_node, index_field=c.index_field)
            indexed = c.index is not None or c.index_node is not None
            if c.child_field is not None:
                o["child_field"] = c.child_field
            if c.from_node is not None:
                o.update(from_node=c.from_node, from_field=c.from_field)
            elif c.child_field is not None:
                child = _xreplace_child(self.types.get(c.node), c.field, c.index)
                if child is None or not node_def_of(child).has_field(c.child_field):
                    raise EncodeError(f"XReplace on node {c.node}.{c.field}: no child node with "
                                      f"a field {c.child_field!r} there")
                o["value"] = self.value(node_def_of(child).field(c.child_field).type, c.value)
            else:
                o["value"] = self.field_value(c.node, c.field, c.value, indexed=indexed)
        elif isinstance(c, ProtoInsert):
            o["protos"] = [self.proto(p) for p in c.protos]
        elif isinstance(c, ProtoDelete):
            o["proto_ids"] = list(c.proto_ids)
        elif isinstance(c, ProtoDeleteAll):
            pass
        else:
            raise EncodeError(f"unknown command {name}")
        return o


def _xreplace_child(node: Node | None, fname: str, index: int | None) -> Node | None:
    """The child of ``node.fname`` an XReplace's child field belongs to: at a static index, else
    the last one (as the BIFS decoder resolves it, docs/bifs-nodes.md)."""
    kids = node.fields.get(fname) if node is not None else None
    kids = kids if isinstance(kids, list) else []
    k = index if index is not None and index >= 0 else -1
    child = kids[k] if -len(kids) <= k < len(kids) else None
    return child if isinstance(child, Node) else None


def _mf_floats_json(sft: str, v) -> list | None:
    """An MF field of float32 numbers as JSON values in one vectorised pass: the shortest decimal
    of each (format_float32), as float; None when the values are not a plain rectangle."""
    n = nt.NCOMP[sft]
    try:
        arr = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        return None
    if arr.shape != ((len(arr),) if n == 1 else (len(arr), n)):
        return None
    flat = np.fromstring(format_float32_array(arr), dtype=np.float64, sep=" ")
    return flat.tolist() if n == 1 else flat.reshape(-1, n).tolist()


def dumps(obj: Any) -> str:
    """``json.dumps(obj, indent=1, ensure_ascii=False)``, the text of a scene JSON file, written
    faster: with an indent, :mod:`json` runs its pure-Python encoder, one generator step per
    value, while a 10k-vertex face has ~100,000 numbers.  Here a list of plain numbers (or of
    rows of plain numbers: an MF field) is one ``join`` of their ``repr`` (what :mod:`json`
    writes for a finite float or an int); anything else is written as :mod:`json` does.  An
    object :mod:`json` cannot write (or would write differently: a non-string key, NaN) goes to
    :func:`json.dumps` itself, so the text and the errors are always json's."""
    try:
        out: list[str] = []
        _dump(obj, 0, out)
    except _NotPlain:
        return json.dumps(obj, indent=1, ensure_ascii=False)
    return "".join(out)


class _NotPlain(Exception):
    pass


_NUMBER_TYPES = frozenset((int, float))
_encode_str = json.encoder.encode_basestring


def _numbers_text(values, sep: str) -> str | None:
    """``sep``.join of the reprs of a list of ints/floats, None if not all plain and finite."""
    if not set(map(type, values)) <= _NUMBER_TYPES:
        return None
    text = sep.join(map(repr, values))
    return None if "n" in text else text      # nan / inf (json writes NaN / Infinity)


def _rows_text(rows: list, ind: str) -> str | None:
    """The text of a list of equally long rows of plain finite numbers (an MF field of
    vectors) between its brackets: one %-format over all the reprs; None otherwise."""
    widths = set(map(len, rows))
    if len(widths) != 1:
        return None
    k = widths.pop()
    flat = list(chain.from_iterable(rows))
    if not k or not set(map(type, flat)) <= _NUMBER_TYPES:
        return None
    ind2 = ind + " "
    row = "[" + ind2 + ("%s," + ind2) * (k - 1) + "%s" + ind + "]"
    text = ("," + ind).join([row] * len(rows)) % tuple(map(repr, flat))
    return None if "n" in text else text      # nan / inf (json writes NaN / Infinity)


def _dump(o: Any, level: int, out: list) -> None:
    t = type(o)
    if t is str:
        out.append(_encode_str(o))
    elif o is None:
        out.append("null")
    elif o is True:
        out.append("true")
    elif o is False:
        out.append("false")
    elif t is int:
        out.append(repr(o))
    elif t is float:
        if o != o or o in (math.inf, -math.inf):
            raise _NotPlain
        out.append(repr(o))
    elif t is list or t is tuple:
        if not o:
            out.append("[]")
            return
        ind = "\n" + " " * (level + 1)
        text = _numbers_text(o, "," + ind)
        if text is None and set(map(type, o)) == {list}:
            text = _rows_text(o, ind)
        if text is not None:
            out.append("[" + ind + text + ind[:-1] + "]")
            return
        out.append("[")
        for i, v in enumerate(o):
            out.append("," + ind if i else ind)
            _dump(v, level + 1, out)
        out.append(ind[:-1] + "]")
    elif t is dict:
        if not o:
            out.append("{}")
            return
        ind = "\n" + " " * (level + 1)
        out.append("{")
        first = True
        for k, v in o.items():
            if type(k) is not str:
                raise _NotPlain
            out.append(ind if first else "," + ind)
            first = False
            out.append(_encode_str(k) + ": ")
            _dump(v, level + 1, out)
        out.append(ind[:-1] + "}")
    else:
        raise _NotPlain


def config_to_json(cfg: BifsConfig) -> dict:
    return {k: (list(getattr(cfg, a)) if t is list else getattr(cfg, a))
            for k, (a, t) in _CONFIG_KEYS.items()}


def scene_to_json(stream: BifsStream, config: BifsConfig | None = None) -> dict:
    """The stream as a scene-JSON dict.  ``config`` overrides ``stream.config``."""
    out = _Out()
    cfg = config if config is not None else stream.config

    def au_json(au: AccessUnit) -> dict:
        cmds = [out.command(c) for c in au.commands]
        out.flush_buffers()
        return {"time": au.time, "is_rap": bool(au.is_rap), "commands": cmds}
    return {
        "format": FORMAT,
        "version": VERSION,
        "config": config_to_json(cfg) if cfg is not None else None,
        "timescale": stream.timescale,
        "access_units": [au_json(au) for au in stream.access_units],
    }


# --- from JSON ---------------------------------------------------------------------------------

class _In:
    def __init__(self, limits: Limits | None = None):
        self.by_name: dict[str, Node] = {}
        self.by_id: dict[int, Node] = {}
        self.types: dict[int, Node] = {}
        # PROTOs in scope by ID, as the decoder resolves an instance's protoID: a PROTO is known
        # from its declaration on (in its own body too); a body sees the outer PROTOs and its own
        self.protos: dict[int, Proto] = {}
        self.proto_stack: list[Proto] = []
        # SFCommandBuffer values, read after their AU (PROTO body) so that their commands can
        # name nodes DEF'd further on: (model list to fill, JSON commands, path)
        self.buffers: list[tuple[list, list, str]] = []
        self.depth = 0
        self.limits = resolve(limits)
        self.nodes = 0
        self.decoded = 0
        self.def_names: set[str] = set()

    def limit(self, path: str, name: str, value: int, what: str) -> LimitError:
        return LimitError(name, value, getattr(self.limits, name), what, source="scene JSON",
                          path=path)

    def count_decoded(self, path: str, nbytes: int) -> None:
        self.decoded += nbytes
        if self.decoded > self.limits.max_decoded_bytes:
            raise self.limit(path, "max_decoded_bytes", self.decoded, "bytes of field values")

    def string(self, v: str, path: str) -> str:
        if len(v) > self.limits.max_string_length:
            raise self.limit(path, "max_string_length", len(v), "string length")
        return v

    @staticmethod
    def err(path: str, msg: str) -> ParseError:
        return ParseError(f"{path}: {msg}", source="scene JSON")

    def obj(self, v: Any, path: str, what: str) -> dict:
        if not isinstance(v, dict):
            raise self.err(path, f"expected an object ({what}), found {_jtype(v)}")
        return v

    def get(self, d: dict, key: str, path: str, kind: Any, what: str, default: Any = ...) -> Any:
        if key not in d:
            if default is not ...:
                return default
            raise self.err(path, f"missing key {key!r} ({what})")
        v = d[key]
        ok = _is(v, kind)
        if not ok:
            raise self.err(f"{path}.{key}", f"expected {_kname(kind)} ({what}), found {_jtype(v)}")
        return v

    def int_(self, v: Any, path: str, what: str, lo: int | None = None,
             hi: int | None = None) -> int:
        if not _is(v, int):
            raise self.err(path, f"expected an integer ({what}), found {_jtype(v)}")
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise self.err(path, f"{v} out of range {lo}..{hi} ({what})")
        return v

    def num(self, v: Any, path: str, what: str) -> float:
        if not _is(v, float):
            raise self.err(path, f"expected a number ({what}), found {_jtype(v)}")
        try:
            return float(v)
        except OverflowError:       # an integer literal of more than 308 digits
            raise self.err(path, f"{str(v)[:20]}... is out of range ({what})") from None

    def f32(self, v: Any, path: str, what: str) -> float:
        x = self.num(v, path, what)
        try:
            return to_float32(x)
        except OverflowError:
            raise self.err(path, f"{x!r} is out of float32 range ({what})") from None

    def node(self, v: Any, path: str, ndt: str | None) -> Node | None:
        if v is None:
            return None
        d = self.obj(v, path, "a node, a USE or null")
        if "USE" in d:
            ref = d["USE"]
            if len(d) != 1:
                raise self.err(path, "a USE object has no other keys")
            if _is(ref, str):
                n = self.by_name.get(ref)
            elif _is(ref, int):
                n = self.by_id.get(ref)
            else:
                raise self.err(f"{path}.USE", f"expected a DEF name or node ID, found "
                                              f"{_jtype(ref)}")
            if n is None:
                raise self.err(f"{path}.USE", f"USE of undefined node {ref!r}")
            if n.proto is None and not _in_ndt(n.type, ndt):
                raise self.err(f"{path}.USE", f"node {n.type} is not valid here (expects {ndt})")
            return n
        self.nodes += 1
        if self.nodes > self.limits.max_nodes:
            raise self.limit(path, "max_nodes", self.nodes, "nodes")
        self.depth += 1
        if self.depth > self.limits.max_depth:
            raise self.limit(path, "max_depth", self.depth, "nodes nested deeper than max_depth")
        unknown = set(d) - {"node", "id", "DEF", "fields", "script_fields", "proto"}
        if unknown:
            raise self.err(path, f"unknown key(s) {sorted(unknown)} in a node")
        t = self.get(d, "node", path, str, "the node type")
        if "proto" in d:
            pid = self.int_(d["proto"], f"{path}.proto", "PROTO ID", 1, (1 << 31) - 1)
            proto = self.protos.get(pid)
            if proto is None:
                raise self.err(f"{path}.proto", f"instance of undeclared PROTO ID {pid}")
            if proto.name != t:
                raise self.err(f"{path}.node", f"PROTO ID {pid} is {proto.name!r}, not {t!r}")
            n = Node(t, proto=proto)
        elif not nt.is_known_node(t):
            raise self.err(f"{path}.node", f"unknown node type {t!r}")
        elif not _in_ndt(t, ndt):
            raise self.err(f"{path}.node", f"node {t} is not valid here (expects {ndt})")
        else:
            n = Node(t)
        if "id" in d:
            n.node_id = self.int_(d["id"], f"{path}.id", "node ID", 1, (1 << 31) - 1)
        if "DEF" in d:
            n.name = self.string(self.get(d, "DEF", path, str, "DEF name"), f"{path}.DEF")
            if n.node_id is None:
                raise self.err(path, "a DEF name needs an \"id\"")
            self.def_name(n.name, f"{path}.DEF")
        if n.node_id is not None:
            # known from its DEF on: a USE inside its own fields is a cycle, which BIFS allows
            # (the decoder knows the ID once it has read it; suite: bifs-misc-cyclic-graph)
            self.by_id[n.node_id] = n
            self.types[n.node_id] = n
            if n.name:
                self.by_name[n.name] = n
        nd = node_def_of(n)
        if "script_fields" in d:
            nd = self.script_fields(n, d["script_fields"], f"{path}.script_fields")
        fields = self.get(d, "fields", path, dict, "the node's fields", {})
        for k, fv in fields.items():
            fp = f"{path}.fields.{k}"
            if not nd.has_field(k):
                raise self.err(fp, f"unknown field {k!r} of node {t}")
            fd = nd.field(k)
            n.fields[k] = self.value(fd.type, fv, fp, fd.ndt)
        self.depth -= 1
        return n

    def script_fields(self, n: Node, decls: Any, path: str):
        """``"script_fields": [{"event": "eventIn", "type": "SFTime", "name": "act"}, ...]``:
        a Script's own field declarations; returns the Script's field table with them."""
        if n.type != "Script":
            raise self.err(path, f"field declarations in a {n.type} node (only Script has them)")
        if not isinstance(decls, list):
            raise self.err(path, f"expected an array, found {_jtype(decls)}")
        n.script_fields = []
        for i, e in enumerate(decls):
            ep = f"{path}[{i}]"
            if not isinstance(e, dict) or set(e) != {"event", "type", "name"}:
                raise self.err(ep, 'expected {"event", "type", "name"}')
            ev, ft, name = e["event"], e["type"], e["name"]
            if ev not in SCRIPT_EVENTS:
                raise self.err(f"{ep}.event", f"expected one of {', '.join(SCRIPT_EVENTS)}")
            if ft not in nt.FIELD_TYPE_CODES or ft in ("SFScript", "MFScript"):
                raise self.err(f"{ep}.type", f"unknown field type {ft!r}")
            if not isinstance(name, str) or not name or node_def_of(n).has_field(name):
                raise self.err(f"{ep}.name", f"bad or repeated field name {name!r}")
            n.script_fields.append(ProtoField(name, ft, ev, nt.parse_default(
                ft, empty_default_text(ft))))
        return node_def_of(n)

    def is_binding(self, ftype: str, v: dict, path: str) -> IS:
        """``{"IS": name}``: a PROTO body's field bound to the PROTO's interface field."""
        if set(v) != {"IS"} or not isinstance(v["IS"], str):
            raise self.err(path, 'an IS binding is {"IS": <interface field name>}')
        if not self.proto_stack:
            raise self.err(path, "IS outside a PROTO body")
        proto = self.proto_stack[-1]
        try:
            pf = proto.field(v["IS"])
        except KeyError:
            raise self.err(f"{path}.IS", f"PROTO {proto.name} has no interface field "
                                         f"{v['IS']!r}") from None
        if pf.type != ftype and not {pf.type, ftype} <= {"MFString", "MFURL"}:
            raise self.err(f"{path}.IS", f"a {ftype} field bound to {pf.name} ({pf.type}): "
                                         f"the types differ")
        return IS(pf.name)

    def proto(self, v: Any, path: str) -> Proto:
        """A PROTO / EXTERNPROTO declaration (docs/scene-json.md, "PROTOs")."""
        d = self.obj(v, path, "a PROTO declaration")
        extern = "extern" in d
        allowed = {"proto", "id", "fields"} | ({"extern"} if extern else
                                               {"protos", "body", "routes"})
        unknown = set(d) - allowed
        if unknown:
            raise self.err(path, f"unknown key(s) {sorted(unknown)} in a"
                                 f"{'n EXTERNPROTO' if extern else ' PROTO'}")
        name = self.get(d, "proto", path, str, "the PROTO name")
        if not name or nt.is_known_node(name):
            raise self.err(f"{path}.proto", f"PROTO name {name!r} is empty or a node type")
        pid = self.int_(self.get(d, "id", path, int, "the PROTO ID"), f"{path}.id", "PROTO ID",
                        1, (1 << 31) - 1)
        p = Proto(pid, self.string(name, f"{path}.proto"))
        for i, f in enumerate(self.get(d, "fields", path, list, "the interface fields", [])):
            fp = f"{path}.fields[{i}]"
            fo = self.obj(f, fp, "an interface field")
            ev = self.get(fo, "event", fp, str, "event type")
            if ev not in ("field", "exposedField", "eventIn", "eventOut"):
                raise self.err(f"{fp}.event", f"expected field, exposedField, eventIn or "
                                              f"eventOut, found {ev!r}")
            valued = ev in ("field", "exposedField")
            unknown = set(fo) - {"event", "type", "name"} - ({"default"} if valued else set())
            if unknown:
                raise self.err(fp, f"unknown key(s) {sorted(unknown)} in an interface field")
            ft = self.get(fo, "type", fp, str, "field type")
            if ft not in nt.FIELD_TYPE_CODES or ft in ("SFScript", "MFScript"):
                raise self.err(f"{fp}.type", f"unknown field type {ft!r}")
            fn = self.get(fo, "name", fp, str, "field name")
            if not fn or any(x.name == fn for x in p.fields):
                raise self.err(f"{fp}.name", f"bad or repeated interface field name {fn!r}")
            pf = ProtoField(self.string(fn, f"{fp}.name"), ft, ev)
            p.fields.append(pf)
            if valued:
                # (not proto_node_def(p) here: it caches the field table of the PROTO so far,
                # without this default; an interface node field takes any node)
                pf.default = (self.value(ft, fo["default"], f"{fp}.default", None)
                              if "default" in fo else
                              nt.parse_default(ft, empty_default_text(ft)))
        # known from here on, in its own body too (the decoder's rule)
        self.protos[pid] = p
        if extern:
            p.extern_urls = self.value("MFURL", d["extern"], f"{path}.extern")
            return p
        saved = self.by_name, self.by_id, self.types, self.protos, self.buffers
        self.by_name, self.by_id, self.types, self.protos = {}, {}, {}, dict(self.protos)
        self.buffers = []
        self.proto_stack.append(p)
        try:
            for i, q in enumerate(self.get(d, "protos", path, list, "nested PROTOs", [])):
                p.protos.append(self.proto(q, f"{path}.protos[{i}]"))
            for i, n in enumerate(self.get(d, "body", path, list, "the body's nodes", [])):
                if n is None:
                    raise self.err(f"{path}.body[{i}]", "null is not a PROTO body node")
                p.body.append(self.node(n, f"{path}.body[{i}]", "SFWorldNode"))
            p.routes = [self.route(r, f"{path}.routes[{i}]")
                        for i, r in enumerate(self.get(d, "routes", path, list, "routes", []))]
            self.read_buffers()
        finally:
            self.proto_stack.pop()
            self.by_name, self.by_id, self.types, self.protos, self.buffers = saved
        return p

    def value(self, ftype: str, v: Any, path: str, ndt: str | None = None) -> Any:
        if isinstance(v, dict) and "IS" in v:
            return self.is_binding(ftype, v, path)
        if ftype.startswith("MF"):
            if not isinstance(v, list):
                raise self.err(path, f"expected an array ({ftype}), found {_jtype(v)}")
            sft = nt.sf_type(ftype)
            count = len(v) if sft != "SFImage" else 0
            if count > self.limits.max_mf_values:
                raise self.limit(path, "max_mf_values", count, f"values of {ftype}")
            if sft in _NUMERIC_MF:
                self.count_decoded(path, 8 * nt.NCOMP.get(sft, 1) * count)
                fast = _mf_numbers(sft, v)
                if fast is not None:
                    return fast
            out = []
            for i, x in enumerate(v):
                if ftype == "MFNode" and x is None:
                    raise self.err(f"{path}[{i}]", "null is not allowed in an MFNode array")
                out.append(self.value(sft, x, f"{path}[{i}]", ndt))
            return out
        if ftype == "SFNode":
            return self.node(v, path, ndt)
        if ftype == "SFBool":
            if not isinstance(v, bool):
                raise self.err(path, f"expected true or false, found {_jtype(v)}")
            return v
        if ftype == "SFInt32":
            return self.int_(v, path, "SFInt32", -(1 << 31), (1 << 31) - 1)
        if ftype == "SFFloat":
            return self.f32(v, path, "SFFloat")
        if ftype == "SFTime":
            return self.num(v, path, "SFTime")
        if ftype in nt.NCOMP:
            n = nt.NCOMP[ftype]
            if not isinstance(v, list) or len(v) != n:
                raise self.err(path, f"expected an array of {n} numbers ({ftype}), found "
                                     f"{_jtype(v)}" + (f" of {len(v)}" if isinstance(v, list)
                                                       else ""))
            return tuple(self.f32(x, f"{path}[{i}]", ftype) for i, x in enumerate(v))
        if ftype in ("SFString", "SFScript"):
            if not isinstance(v, str):
                raise self.err(path, f"expected a string, found {_jtype(v)}")
            return self.string(v, path)
        if ftype == "SFURL":
            if isinstance(v, str):
                return self.string(v, path)
            d = self.obj(v, path, "a URL string or {\"od\": id}")
            if set(d) != {"od"}:
                raise self.err(path, "an OD URL is {\"od\": <id>}")
            return ODUrl(self.int_(d["od"], f"{path}.od", "OD ID", 0, 1023))
        if ftype == "SFImage":
            d = self.obj(v, path, "an SFImage")
            w = self.int_(self.get(d, "width", path, int, "SFImage width"), f"{path}.width",
                          "width", 0, 4095)
            h = self.int_(self.get(d, "height", path, int, "SFImage height"), f"{path}.height",
                          "height", 0, 4095)
            c = self.int_(self.get(d, "components", path, int, "SFImage components"),
                          f"{path}.components", "components", 1, 4)
            px = self.get(d, "pixels", path, str, "SFImage pixels as hex")
            try:
                data = bytes.fromhex(px)
            except ValueError:
                raise self.err(f"{path}.pixels", "bad hex string") from None
            if len(data) != w * h * c:
                raise self.err(f"{path}.pixels", f"{len(data)} bytes, expected {w}*{h}*{c} = "
                                                 f"{w * h * c}")
            self.count_decoded(path, len(data))
            return SFImage(w, h, c, data)
        if ftype == "SFCommandBuffer":
            if not isinstance(v, list):
                raise self.err(path, f"expected an array of commands, found {_jtype(v)}")
            out: list = []
            self.buffers.append((out, v, path))
            return out
        raise self.err(path, f"field type {ftype} is not supported")

    def read_buffers(self) -> None:
        while self.buffers:
            out, cmds, path = self.buffers.pop(0)
            out.extend(self.command(c, f"{path}[{j}]") for j, c in enumerate(cmds))

    def ref(self, d: dict, key: str, path: str) -> int:
        v = self.get(d, key, path, (int, str), "a node ID or DEF name")
        if isinstance(v, str):
            n = self.by_name.get(v)
            if n is None:
                raise self.err(f"{path}.{key}", f"undefined node name {v!r}")
            return n.node_id
        return self.int_(v, f"{path}.{key}", "node ID", 1, (1 << 31) - 1)

    def fdef(self, node_id: int, fname: Any, path: str) -> nt.FieldDef:
        t = self.types.get(node_id)
        if t is None:
            raise self.err(path, f"node ID {node_id} is not defined before this command, its type "
                                 f"is unknown")
        nd = node_def_of(t)
        if not isinstance(fname, str) or not nd.has_field(fname):
            raise self.err(f"{path}.field", f"unknown field {fname!r} of node {t.type}")
        return nd.field(fname)

    def route(self, v: Any, path: str) -> Route:
        d = self.obj(v, path, "a route")
        r = Route(self.ref(d, "out_node", path), self.get(d, "out_field", path, str, "field name"),
                  self.ref(d, "in_node", path), self.get(d, "in_field", path, str, "field name"))
        if "id" in d:
            r.route_id = self.int_(d["id"], f"{path}.id", "route ID", 1, (1 << 31) - 1)
        if "DEF" in d:
            r.name = self.string(self.get(d, "DEF", path, str, "route name"), f"{path}.DEF")
            self.def_name(r.name, f"{path}.DEF")
        return r

    def def_name(self, name: str, path: str) -> None:
        if name not in self.def_names:
            self.def_names.add(name)
            if len(self.def_names) > self.limits.max_def_names:
                raise self.limit(path, "max_def_names", len(self.def_names), "DEF names")

    def position(self, d: dict, path: str) -> int:
        return self.int_(self.get(d, "position", path, int, "position", -1), f"{path}.position",
                         "position (-1 = last)", -1, 65535)

    def command(self, v: Any, path: str) -> Any:
        d = self.obj(v, path, "a command")
        name = self.get(d, "command", path, str, "the command name")
        if name == "SceneReplace":
            # a new scene: its own PROTO list (IDs from the bitstream, known from here on)
            self.protos = {}
            protos = [self.proto(p, f"{path}.protos[{i}]")
                      for i, p in enumerate(self.get(d, "protos", path, list, "PROTOs", []))]
            c = SceneReplace(self.node(d.get("root"), f"{path}.root", "SFTopNode"))
            c.protos = protos
            routes = self.get(d, "routes", path, list, "routes", [])
            c.routes = [self.route(r, f"{path}.routes[{i}]") for i, r in enumerate(routes)]
            c.use_names = self.get(d, "use_names", path, bool, "use_names", False)
            return c
        if name == "NodeInsert":
            tgt = self.ref(d, "target", path)
            return NodeInsert(tgt, self.node(d.get("node"), f"{path}.node", None),
                              self.position(d, path))
        if name in ("NodeDelete", "NodeDeleteEx"):
            return (NodeDelete if name == "NodeDelete" else NodeDeleteEx)(self.ref(d, "node", path))
        if name == "NodeReplace":
            return NodeReplace(self.ref(d, "node", path),
                               self.node(d.get("new"), f"{path}.new", "SFWorldNode"))
        if name in ("FieldReplace", "IndexedValueInsert", "IndexedValueReplace",
                    "IndexedValueDelete", "MultipleIndexedReplace"):
            nid = self.ref(d, "node", path)
            fd = self.fdef(nid, d.get("field"), path)
            if name == "FieldReplace":
                if "value" not in d:
                    raise self.err(path, "missing key 'value'")
                return FieldReplace(nid, fd.name, self.value(fd.type, d["value"], f"{path}.value",
                                                             fd.ndt))
            if not fd.is_mf:
                raise self.err(f"{path}.field", f"{fd.name} is {fd.type}; {name} needs an MF field")
            if name == "IndexedValueDelete":
                return IndexedValueDelete(nid, fd.name, self.position(d, path))
            if name == "MultipleIndexedReplace":
                vals = {}
                items = self.get(d, "values", path, list, "[position, value] pairs")
                for i, it in enumerate(items):
                    ip = f"{path}.values[{i}]"
                    if not isinstance(it, list) or len(it) != 2:
                        raise self.err(ip, "expected a [position, value] pair")
                    pos = self.int_(it[0], f"{ip}[0]", "position", 0, 65535)
                    vals[pos] = self.value(fd.sftype, it[1], f"{ip}[1]", fd.ndt)
                return MultipleIndexedReplace(nid, fd.name, vals)
            if "value" not in d:
                raise self.err(path, "missing key 'value'")
            val = self.value(fd.sftype, d["value"], f"{path}.value", fd.ndt)
            cls = IndexedValueInsert if name == "IndexedValueInsert" else IndexedValueReplace
            return cls(nid, fd.name, val, self.position(d, path))
        if name == "RouteInsert":
            return RouteInsert(self.route(d.get("route"), f"{path}.route"))
        if name == "RouteDelete":
            return RouteDelete(self.int_(self.get(d, "route_id", path, int, "route ID"),
                                         f"{path}.route_id", "route ID", 1))
        if name == "RouteReplace":
            return RouteReplace(self.int_(self.get(d, "route_id", path, int, "route ID"),
                                          f"{path}.route_id", "route ID", 1),
                                self.ref(d, "out_node", path),
                                self.get(d, "out_field", path, str, "field name"),
                                self.ref(d, "in_node", path),
                                self.get(d, "in_field", path, str, "field name"))
        if name == "MultipleReplace":
            nid = self.ref(d, "node", path)
            vals = self.get(d, "values", path, dict, "field values")
            out = {}
            for k, fv in vals.items():
                fd = self.fdef(nid, k, f"{path}.values")
                out[k] = self.value(fd.type, fv, f"{path}.values.{k}", fd.ndt)
            return MultipleReplace(nid, out)
        if name == "GlobalQuantizer":
            return GlobalQuantizer(self.node(d.get("node"), f"{path}.node", "SFWorldNode"))
        if name == "XReplace":
            nid = self.ref(d, "node", path)
            fd = self.fdef(nid, d.get("field"), path)
            c = XReplace(nid, fd.name)
            if "index" in d:
                c.index = self.int_(d["index"], f"{path}.index", "index (-1 = last)", -1, 65535)
            if "index_node" in d:
                c.index_node = self.ref(d, "index_node", path)
                c.index_field = self.fdef(c.index_node, d.get("index_field"),
                                          f"{path}.index_field").name
            indexed = c.index is not None or c.index_node is not None
            if (indexed or "child_field" in d) and not fd.is_mf:
                raise self.err(f"{path}.field", f"{fd.name} is {fd.type}; an index or child "
                                                f"field needs an MF field")
            vfd = nt.FieldDef(fd.name, fd.sftype, fd.event, fd.all, fd.def_, fd.in_, fd.out,
                              fd.dyn, fd.ndt, fd.default_text, fd.quant) if indexed else fd
            if "child_field" in d:
                child = _xreplace_child(self.types.get(nid), fd.name, c.index)
                cf = d["child_field"]
                if child is None or not isinstance(cf, str) or \
                        not node_def_of(child).has_field(cf):
                    raise self.err(f"{path}.child_field", f"no child node with a field {cf!r} "
                                                          f"in {fd.name}")
                vfd, c.child_field = node_def_of(child).field(cf), cf
            if "from_node" in d:
                c.from_node = self.ref(d, "from_node", path)
                c.from_field = self.fdef(c.from_node, d.get("from_field"),
                                         f"{path}.from_field").name
            else:
                if "value" not in d:
                    raise self.err(path, "missing key 'value' (or 'from_node')")
                c.value = self.value(vfd.type, d["value"], f"{path}.value", vfd.ndt)
            return c
        if name == "ProtoInsert":
            return ProtoInsert([self.proto(p, f"{path}.protos[{i}]")
                                for i, p in enumerate(self.get(d, "protos", path, list,
                                                                "PROTOs"))])
        if name == "ProtoDelete":
            ids = self.get(d, "proto_ids", path, list, "PROTO IDs")
            out = [self.int_(x, f"{path}.proto_ids[{i}]", "PROTO ID", 0, (1 << 31) - 1)
                   for i, x in enumerate(ids)]
            for pid in out:
                self.protos.pop(pid, None)
            return ProtoDelete(out)
        if name == "ProtoDeleteAll":
            self.protos = {}
            return ProtoDeleteAll()
        raise self.err(f"{path}.command", f"unknown command {name!r}")


def _mf_numbers(sft: str, v: list) -> list | None:
    """A JSON array of numbers (or of number arrays, for vectors) as the model's MF values in one
    numpy pass, rounded to float32 where the type is float32; None when anything is not plain
    (a bool, a wrong length, an overflow...): the per-value path then says where."""
    n = nt.NCOMP.get(sft, 1)
    if n > 1:
        if not all(type(x) is list and len(x) == n for x in v):
            return None
        types = set(map(type, chain.from_iterable(v)))
    else:
        types = set(map(type, v))
    is_int = sft == "SFInt32"
    if not types <= ({int} if is_int else {int, float}):
        return None
    try:
        arr = np.array(v, dtype=np.int64 if is_int else np.float64)
    except (OverflowError, ValueError):
        return None
    if is_int:
        if arr.size and (arr.min() < -(1 << 31) or arr.max() > (1 << 31) - 1):
            return None
        return arr.tolist()
    if sft == "SFTime":
        return arr.tolist()
    with np.errstate(over="ignore", invalid="ignore"):
        f = arr.astype(np.float32)
    if not np.isfinite(f).all():
        return None
    return f.tolist() if n == 1 else _vectors(f)


def _in_ndt(node_type: str, ndt: str | None) -> bool:
    if ndt is None or ndt == "SFWorldNode":
        return True
    return any(m["ndt"] == ndt for m in nt.node_def(node_type).ndt_membership)


def _is(v: Any, kind: Any) -> bool:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    for k in kinds:
        if k is int and isinstance(v, int) and not isinstance(v, bool):
            return True
        if k is float and isinstance(v, (int, float)) and not isinstance(v, bool):
            return True
        if k is bool and isinstance(v, bool):
            return True
        if k not in (int, float, bool) and isinstance(v, k):
            return True
    return False


def _kname(kind: Any) -> str:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    names = {int: "an integer", float: "a number", bool: "true/false", str: "a string",
             list: "an array", dict: "an object"}
    return " or ".join(names.get(k, k.__name__) for k in kinds)


def _jtype(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return f"number {v!r}"
    if isinstance(v, str):
        return f"string {v[:40]!r}"
    if isinstance(v, list):
        return "an array"
    if isinstance(v, dict):
        return "an object"
    return type(v).__name__


def config_from_json(v: Any, path: str = "$.config") -> BifsConfig:
    p = _In()
    d = p.obj(v, path, "a BIFS config")
    cfg = BifsConfig()
    for k, x in d.items():
        if k not in _CONFIG_KEYS:
            raise p.err(f"{path}.{k}", f"unknown config key {k!r}")
        attr, kind = _CONFIG_KEYS[k]
        if kind is list:
            if not isinstance(x, list):
                raise p.err(f"{path}.{k}", f"expected an array, found {_jtype(x)}")
            x = [p.int_(e, f"{path}.{k}[{i}]", "node ID", 0) for i, e in enumerate(x)]
        elif kind is int:
            x = p.int_(x, f"{path}.{k}", k, 0, 65535)
        elif not _is(x, bool):
            raise p.err(f"{path}.{k}", f"expected true/false, found {_jtype(x)}")
        setattr(cfg, attr, x)
    if cfg.version not in (1, 2):
        raise p.err(f"{path}.version", f"BIFS config version {cfg.version}, expected 1 or 2")
    return cfg


def load_scene_json(text: str | bytes, source: str = "scene JSON", *,
                    limits: Limits | None = None) -> tuple[BifsStream, BifsConfig | None]:
    """Parse scene-JSON text: ``(stream, config)`` as :func:`scene_from_json`.  Text that is not
    JSON (including what ``json.loads`` refuses beyond its syntax: an integer of more than 4,300
    digits, nesting deeper than the interpreter's stack) is a ParseError naming ``source``."""
    limits = resolve(limits)
    if isinstance(text, (bytes, bytearray)):
        try:
            text = bytes(text).decode("utf-8-sig")
        except UnicodeDecodeError:
            raise ParseError("not UTF-8 text", source=source) from None
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as e:
        raise ParseError(f"not valid JSON: {e.msg}", source=source, line=e.lineno,
                         column=e.colno) from None
    except ValueError as e:        # e.g. an integer literal beyond Python's 4,300 digits
        msg = "an integer of more than 4,300 digits" if "integer string conversion" in str(e) \
            else str(e)
        raise ParseError(f"not valid JSON: {msg}", source=source) from None
    except RecursionError:
        raise ParseError("JSON nested too deep", source=source) from None
    try:
        return scene_from_json(obj, limits=limits)
    except LimitError as e:
        raise LimitError(e.limit, e.value, e.bound, e.what, source=source, path=e.path) from None
    except ParseError as e:
        raise ParseError(e.message, source=source, line=e.line, column=e.column) from None


def scene_from_json(obj: Any, *, limits: Limits | None = None
                    ) -> tuple[BifsStream, BifsConfig | None]:
    """Read a scene-JSON dict: ``(stream, config)``, config None when the JSON has ``null``
    (the stream then has the default :class:`BifsConfig`).  Beyond ``limits`` (default:
    :func:`fbacodec.limits.current_limits`): LimitError."""
    p = _In(limits)
    d = p.obj(obj, "$", "a scene JSON document")
    fmt = d.get("format")
    if fmt != FORMAT:
        raise p.err("$.format", f"expected {FORMAT!r}, found {fmt!r}")
    ver = d.get("version")
    if ver != VERSION:
        raise p.err("$.version", f"unsupported scene JSON version {ver!r} (this reader: "
                                 f"{VERSION})")
    unknown = set(d) - {"format", "version", "config", "timescale", "access_units"}
    if unknown:
        raise p.err("$", f"unknown key(s) {sorted(unknown)}")
    cfg = None if d.get("config") is None else config_from_json(d["config"])
    ts = p.int_(d.get("timescale", 1000), "$.timescale", "timescale", 1)
    stream = BifsStream(cfg if cfg is not None else BifsConfig(), [], ts)
    aus = p.get(d, "access_units", "$", list, "the access units")
    for i, a in enumerate(aus):
        ap = f"$.access_units[{i}]"
        ad = p.obj(a, ap, "an access unit")
        au = AccessUnit(p.int_(p.get(ad, "time", ap, int, "composition time"), f"{ap}.time",
                               "time", 0),
                        [], p.get(ad, "is_rap", ap, bool, "random access point", True))
        cmds = p.get(ad, "commands", ap, list, "commands")
        for j, c in enumerate(cmds):
            au.commands.append(p.command(c, f"{ap}.commands[{j}]"))
        p.read_buffers()
        stream.access_units.append(au)
    return stream, cfg
