"""The BIFS command-stream codec (bifs.md §2-§4), bit-exact with GPAC.

:class:`BifsDecoder` turns access units (one BIFSCommandFrame each) into
:class:`~fbacodec.bifs.scene.AccessUnit` objects; :class:`BifsEncoder` does the reverse, making
MP4Box's encoder decisions (USE vs DEF, mask vs list, MF list vs vector, the FDP field order,
node codes and version escapes, quantisation and QP scoping, the QP14 state), so that the same
scene gives the same bytes as MP4Box.  :func:`encode_stream` / :func:`decode_stream` work on a
whole :class:`~fbacodec.bifs.scene.BifsStream`.

Decoder state kept across access units: DEF'd nodes (by node ID, so that later commands and USEs
resolve; a USE returns the *same* Node object), useNames, the global QP.  Reset per AU: the
active QP (back to the global one) and the QP14 state (§4.5).  Decoded nodes carry in
``Node.fields`` exactly the fields present in the bitstream.

GPAC compatibility (``gpac_compat=True``):

* decoder: the end-of-AU list-flag guard of §3.6 (list end flags and node-list field indices are
  not read once the last byte has been fetched), GPAC's broken decoding of quantised normals and
  rotations (§4.6, unsigned sign), and isLocal QPs not honoured in vector-coded MFNode fields
  (§4.2).  Default: the intended decoding.
* encoder: GPAC's swapped-atan2 coding of quantised normals/rotations (§4.6) and its silent
  truncation of integers that do not fit their bit count (the QP14 quirk, §4.5).  By default the
  encoder refuses (EncodeError) a normal/rotation GPAC's decoder would misread, and any integer
  that does not fit.
* ``gpac_pad=True`` (encoder) appends one zero byte to an AU whose last list-related flag/index
  lies at bit offset 1..7 of its last byte, so that GPAC's decoder reads it right (§3.6).

Limits (robustness against hostile input; every violation raises a positioned
:class:`~fbacodec.errors.BitstreamError`):

* node nesting depth: ``max_depth`` (default 64) nested SFNodes;
* element counts (vector-coded MF fields, routes, MultipleIndexedReplace) are checked against the
  bits remaining before anything is allocated; elements that may take 0 bits are limited to
  ``MAX_ZERO_WIDTH_ELEMENTS`` (65536);
* strings/names are checked against the bits remaining;
* unknown node codes, USE of undefined IDs, nodes outside the expected NDT, non-compliant QP14
  states and PROTO/XReplace/3D-mesh features (:class:`~fbacodec.errors.UnsupportedError`) are
  reported with the bit position.

Statistics (``collect_stats=True``): :class:`BifsStats` attributes every bit of every AU to
command overhead (``commands[name]``), node headers (``nodes[type]``: USE/code/DEF/mask bits),
fields (``fields[(type, field)]``: structure and values, nested nodes excluded) and padding, so
that ``commands + nodes + fields + padding == total_bits``; ``quantised_bits`` / ``raw_bits``
split the SF value bits by coding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field as dc_field
from typing import Any

from ..bits import BitReader, BitWriter, bitsize
from ..errors import BitstreamError, EncodeError, FbaCodecError, UnsupportedError
from . import quant as Q
from .config import config_for_stream, decode_bifs_config, encode_bifs_config
from .nodetables import NodeDef, FieldDef, is_known_node, ndt_table, node_code, node_def, \
    node_from_code
from .scene import (AccessUnit, BifsConfig, BifsStream, FieldReplace, GlobalQuantizer,
                    IndexedValueDelete, IndexedValueInsert, IndexedValueReplace,
                    MultipleIndexedReplace, MultipleReplace, Node, NodeDelete, NodeDeleteEx,
                    NodeInsert, NodeReplace, ODUrl, Route, RouteDelete, RouteInsert,
                    RouteReplace, SceneReplace, SFImage)

__all__ = ["BifsDecoder", "BifsEncoder", "BifsStats", "encode_stream", "decode_stream",
           "DEFAULT_MAX_DEPTH", "MAX_ZERO_WIDTH_ELEMENTS"]

DEFAULT_MAX_DEPTH = 64
MAX_ZERO_WIDTH_ELEMENTS = 65536
MAX_VERSION = 10
_GUARD_ZEROS = 64
QUANT_SF = frozenset(("SFInt32", "SFFloat", "SFRotation", "SFVec2f", "SFVec3f", "SFColor"))
NCOMP = {"SFInt32": 1, "SFFloat": 1, "SFVec2f": 2, "SFVec3f": 3, "SFColor": 3, "SFRotation": 4,
         "SFVec4f": 4}
RAW_FLOAT_COMPS = {"SFFloat": 1, "SFVec2f": 2, "SFVec3f": 3, "SFColor": 3, "SFRotation": 4,
                   "SFVec4f": 4}
COORD_NODES = ("Coordinate", "Coordinate2D")
LINEAR_CATS = frozenset((1, 2, 3, 4, 5, 6, 7, 8, 11, 12))

_QP14_HELP = ("GPAC's QP14 state (bifs.md §4.5): the coordIndex bit count comes from the first "
              "Coordinate stored under the QP (e.g. FDP.featurePointsCoord), not from this "
              "IndexedFaceSet's own Coordinate")
_NORMAL_HELP = ("GPAC's decoder mis-decodes quantised normals/rotations with a negative tangent "
                "(bifs.md §4.6, unsigned sign) and GPAC's encoder is broken too; author the QP "
                "with 'normalQuant FALSE', or encode with gpac_compat (--gpac-compat) to "
                "reproduce GPAC's own (lossy) coding")


# --------------------------------------------------------------------------------------------
# statistics

@dataclass
class BifsStats:
    """Bit accounting of the access units coded so far (see the module docstring)."""
    total_bits: int = 0
    padding_bits: int = 0
    access_units: int = 0
    commands: dict = dc_field(default_factory=dict)      # command name -> overhead bits
    nodes: dict = dc_field(default_factory=dict)         # node type -> header bits
    node_counts: dict = dc_field(default_factory=dict)   # node type -> nodes coded (USE incl.)
    fields: dict = dc_field(default_factory=dict)        # (node type, field) -> bits
    quantised_bits: int = 0
    raw_bits: int = 0

    def parts_sum(self) -> int:
        return (sum(self.commands.values()) + sum(self.nodes.values())
                + sum(self.fields.values()) + self.padding_bits)

    def as_dict(self) -> dict:
        return {"total_bits": self.total_bits, "padding_bits": self.padding_bits,
                "access_units": self.access_units, "commands": dict(self.commands),
                "nodes": dict(self.nodes), "node_counts": dict(self.node_counts),
                "fields": {f"{k[0]}.{k[1]}": v for k, v in self.fields.items()},
                "quantised_bits": self.quantised_bits, "raw_bits": self.raw_bits}


class _Accounting:
    """A stack of open parts; every bit between push and pop not claimed by a nested part is
    charged to the part."""
    __slots__ = ("stats", "stack")

    def __init__(self, stats: BifsStats):
        self.stats = stats
        self.stack: list = []

    def push(self, kind: str, key, pos: int):
        self.stack.append([kind, key, pos, 0])

    def pop(self, pos: int):
        kind, key, start, child = self.stack.pop()
        total = pos - start
        own = total - child
        d = getattr(self.stats, kind)
        d[key] = d.get(key, 0) + own
        if self.stack:
            self.stack[-1][3] += total


# --------------------------------------------------------------------------------------------
# value helpers

def _f32(v) -> float:
    return Q.f32(float(v))


def _norm_value(ftype: str, v):
    """A field value in canonical form for the "equals the default" test."""
    if ftype.startswith("MF"):
        st = "SF" + ftype[2:]
        return [v for v in (_norm_value(st, x) for x in (v or []))] if st != "SFNode" else v
    if ftype in RAW_FLOAT_COMPS and ftype != "SFFloat":
        return tuple(_f32(x) for x in v)
    if ftype == "SFFloat":
        return _f32(v)
    if ftype == "SFTime":
        return float(v)
    if ftype == "SFInt32":
        return int(v)
    if ftype == "SFBool":
        return bool(v)
    return v


def _is_default(f: FieldDef, v) -> bool:
    if f.type == "SFNode":
        return v is None
    if f.type == "MFNode":
        return not v
    try:
        return _norm_value(f.type, v) == _norm_value(f.type, f.default)
    except (TypeError, ValueError):
        return False


def _ndt_versions(ndt: str, node_type: str):
    """(version, code) of the first version table of ``ndt`` that contains ``node_type``."""
    for v in range(1, MAX_VERSION + 1):
        c = node_code(ndt, v, node_type)
        if c:
            return v, c
    return None


def _in_ndt(node_type: str, ndt: str) -> bool:
    return _ndt_versions(ndt, node_type) is not None


def _qp_fields(qp: Node) -> dict:
    return qp.fields


def _is_local(qp: Node) -> bool:
    return bool(qp.fields.get("isLocal", False))


# --------------------------------------------------------------------------------------------
# state shared by encoder and decoder

class _State:
    def __init__(self, config: BifsConfig, gpac_compat: bool, max_depth: int,
                 collect_stats: bool):
        if not config.is_command_stream:
            raise UnsupportedError("BIFS-Anim streams (isCommandStream = 0) are not BIFS command "
                                   "streams; GPAC does not code their access units either")
        if config.use_3d_mesh_coding:
            raise UnsupportedError("use3DMeshCoding = 1 (3D mesh coding) is not supported")
        self.config = config
        self.gpac_compat = gpac_compat
        self.max_depth = max_depth
        self.nodes: dict[int, Node] = {}
        self.use_names = False
        self.global_qp: Node | None = None
        self.active_qp: Node | None = None
        self._qp14_reset()
        self.stats = BifsStats() if collect_stats else None
        self._acc: _Accounting | None = None

    # -- QP14 state machine, §4.5 --------------------------------------------------------------
    def _qp14_reset(self):
        self.coord_stored = False
        self.storing_coord = False
        self.num_coord = 0

    def _qp14_enter(self, flag: bool):
        if self.active_qp is None:
            return
        if flag:
            self.storing_coord = True
        elif self.storing_coord:
            self.coord_stored = True
            self.storing_coord = False

    def _qp14_set_length(self, n: int):
        if self.active_qp is not None and self.storing_coord and not self.coord_stored:
            self.num_coord = n

    def _qp14_use(self, node: Node):
        if node.type in COORD_NODES:
            self._qp14_enter(True)
            self._qp14_set_length(len(node.fields.get("point", []) or []))
            self._qp14_enter(False)

    def _qp14_bits(self) -> int:
        return bitsize(self.num_coord) if self.coord_stored else 0

    # -- quantisation decision, §4.1 -----------------------------------------------------------
    def _quant_info(self, f: FieldDef, sftype: str):
        """None (plain coding) or (category, nbits, bmin, bmax, int offset)."""
        qp = self.active_qp
        if qp is None or sftype not in QUANT_SF:
            return None
        q = f.quant
        if q is None or q.category == 0:
            return None
        cat = q.category
        nb = 0
        if cat == 14:
            nb = self._qp14_bits()
            if nb == 0:
                return (14, 0, None, None, 0)      # caller reports the non-compliance
        elif cat == 13:
            nb = q.qt13_bits
        on, nbits, bmin, bmax = Q.type_on(_qp_fields(qp), cat, nb, q.min, q.max,
                                          NCOMP.get(sftype, 1))
        if not on:
            return None
        return (cat, nbits, bmin, bmax, int(q.min))

    def _efficient(self) -> bool:
        qp = self.active_qp
        return qp is not None and bool(qp.fields.get("useEfficientCoding", False))

    # -- stats ---------------------------------------------------------------------------------
    def _push(self, kind, key, pos):
        if self._acc is not None:
            self._acc.push(kind, key, pos)

    def _pop(self, pos):
        if self._acc is not None:
            self._acc.pop(pos)

    def _begin_au(self):
        self.active_qp = self.global_qp
        self._qp14_reset()
        if self.stats is not None:
            self._acc = _Accounting(self.stats)

    def _end_au(self, total_bits: int, payload_bits: int):
        if self.stats is not None:
            self.stats.total_bits += total_bits
            self.stats.padding_bits += total_bits - payload_bits
            self.stats.access_units += 1
        self._acc = None
        self.active_qp = self.global_qp


def _check_quant_type(cat: int, sftype: str) -> str | None:
    if cat in LINEAR_CATS and sftype in ("SFInt32", "SFRotation"):
        return f"linear quantisation category {cat} cannot apply to {sftype}"
    if cat == 9 and sftype != "SFVec3f":
        return f"normal quantisation (category 9) needs SFVec3f, not {sftype}"
    if cat == 10 and sftype != "SFRotation":
        return f"rotation quantisation (category 10) needs SFRotation, not {sftype}"
    if cat in (13, 14) and sftype != "SFInt32":
        return f"integer quantisation (category {cat}) needs SFInt32, not {sftype}"
    if cat == 15:
        return "quantisation category 15 (reserved) is not codable (GPAC fails on it too)"
    return None


# ============================================================================================
# decoder

class BifsDecoder:
    """Decodes BIFS command frames (access units) of one stream with config ``config``."""

    def __init__(self, config: BifsConfig, *, gpac_compat: bool = False,
                 gpac_list_guard: bool = False, max_depth: int = DEFAULT_MAX_DEPTH,
                 collect_stats: bool = False):
        self.s = _State(config, gpac_compat, max_depth, collect_stats)
        self.config = config
        self.gpac_compat = gpac_compat
        self.gpac_list_guard = gpac_list_guard
        self._r: BitReader | None = None
        self._nbytes = 0

    @property
    def stats(self) -> BifsStats | None:
        return self.s.stats

    @property
    def nodes(self) -> dict[int, Node]:
        """The DEF'd nodes known to the decoder, by node ID."""
        return self.s.nodes

    # -- entry ---------------------------------------------------------------------------------
    def decode_au(self, data: bytes, time: int = 0) -> AccessUnit:
        data = bytes(data)
        self._nbytes = len(data)
        if self.gpac_list_guard:
            # GPAC reads 0-bits past the end of an AU; the guard makes such reads reachable
            r = BitReader(data + bytes(_GUARD_ZEROS), what=f"BIFS AU @{time}")
        else:
            r = BitReader(data, what=f"BIFS AU @{time}")
        self._r = r
        s = self.s
        s._begin_au()
        au = AccessUnit(time=time)
        try:
            while True:
                s._push("commands", "(command frame)", r.pos)
                au.commands.extend(self._command(r))
                more = r.read_bit("moreCommands")
                s._pop(r.pos)
                if not more:
                    break
        except RecursionError:
            raise r.error("nesting too deep for the Python stack") from None
        payload = min(r.pos, 8 * len(data))
        s._end_au(8 * len(data), payload)
        return au

    # GPAC's gf_bs_available() == 0 (§3.6): the last byte has been fetched
    def _gpac_exhausted(self, r: BitReader) -> bool:
        return (r.pos + 7) // 8 >= self._nbytes

    # -- basic items ---------------------------------------------------------------------------
    def _name(self, r: BitReader) -> str:
        out = bytearray()
        while True:
            b = r.read(8, "name byte")
            if b == 0:
                break
            out.append(b)
        return _decode_text(out)

    def _node_ref(self, r: BitReader, what: str = "node") -> Node:
        pos = r.pos
        id1 = r.read(self.config.node_id_bits, f"{what} ID")
        node = self.s.nodes.get(id1 + 1)
        if node is None:
            raise r.error(f"{what}: node ID {id1 + 1} is not defined", pos=pos)
        return node

    def _field_ref(self, r: BitReader, node: Node, mode: str) -> FieldDef:
        nd = node_def(node.type)
        fields = {"IN": nd.in_fields, "OUT": nd.out_fields, "DEF": nd.def_fields}[mode]
        pos = r.pos
        idx = r.read(nd.index_bits(mode), f"{mode} field index")
        if idx >= len(fields):
            raise r.error(f"{node.type} has no {mode} field {idx}", pos=pos,
                          expected=f"< {len(fields)}", found=idx)
        return fields[idx]

    def _pos_type(self, r: BitReader, nbits: int) -> int:
        pos = r.pos
        pt = r.read(2, "position type")
        if pt == 0:
            return r.read(nbits, "position")
        if pt == 2:
            return 0
        if pt == 3:
            return -1
        raise r.error("invalid position type 1", pos=pos, expected="0, 2 or 3", found=1)

    # -- commands ------------------------------------------------------------------------------
    def _command(self, r: BitReader) -> list:
        s = self.s
        pos = r.pos
        ctype = r.read(2, "commandType")
        if ctype == 3:
            return [self._scene_replace(r)]
        sub = r.read(2, "command subtype")
        if ctype == 0:
            if sub == 0:
                target = self._node_ref(r, "NodeInsert target")
                nd = node_def(target.type)
                if not nd.has_field("children"):
                    if self.gpac_list_guard:
                        # what GPAC makes of the bogus command of fba_body AU 2 (§3.6): no
                        # child NDT, the node decodes as NULL
                        position = self._pos_type(r, 8)
                        r.read_bit("isReused")
                        return [NodeInsert(target.node_id, None, position)]
                    raise r.error(f"NodeInsert into {target.type}, which has no children field",
                                  pos=pos)
                position = self._pos_type(r, 8)
                node = self._sfnode(r, nd.field("children").ndt, 0)
                return [NodeInsert(target.node_id, node, position)]
            if sub == 1:
                return self._extended(r, pos)
            if sub == 2:
                target = self._node_ref(r, "IndexedValueInsert target")
                f = self._mf_field_ref(r, target, pos)
                position = self._pos_type(r, 16)
                value = self._element(r, target, f, 0)
                return [IndexedValueInsert(target.node_id, f.name, value, position)]
            route = self._route(r)
            return [RouteInsert(route)]
        if ctype == 1:
            if sub == 0:
                node = self._node_ref(r, "NodeDelete")
                self._forget(node)
                return [NodeDelete(node.node_id)]
            if sub == 1:
                raise r.error("invalid delete type 1", pos=pos)
            if sub == 2:
                target = self._node_ref(r, "IndexedValueDelete target")
                f = self._mf_field_ref(r, target, pos)
                position = self._pos_type(r, 16)
                return [IndexedValueDelete(target.node_id, f.name, position)]
            rid = r.read(self.config.route_id_bits, "routeID")
            return [RouteDelete(rid + 1)]
        # Replace
        if sub == 0:
            old = self._node_ref(r, "NodeReplace")
            new = self._sfnode(r, "SFWorldNode", 0)
            if new is not old and (new is None or new.node_id != old.node_id):
                self.s.nodes.pop(old.node_id, None)
            return [NodeReplace(old.node_id, new)]
        if sub == 1:
            target = self._node_ref(r, "FieldReplace target")
            f = self._field_ref(r, target, "IN")
            value = self._field(r, target, f, 0)
            return [FieldReplace(target.node_id, f.name, value)]
        if sub == 2:
            target = self._node_ref(r, "IndexedValueReplace target")
            f = self._mf_field_ref(r, target, pos)
            position = self._pos_type(r, 16)
            value = self._element(r, target, f, 0)
            return [IndexedValueReplace(target.node_id, f.name, value, position)]
        rid = r.read(self.config.route_id_bits, "routeID")
        out_node = self._node_ref(r, "route source")
        out_f = self._field_ref(r, out_node, "OUT")
        in_node = self._node_ref(r, "route destination")
        in_f = self._field_ref(r, in_node, "IN")
        return [RouteReplace(rid + 1, out_node.node_id, out_f.name, in_node.node_id, in_f.name)]

    def _forget(self, node: Node):
        if node.node_id is not None and self.s.nodes.get(node.node_id) is node:
            del self.s.nodes[node.node_id]

    def _mf_field_ref(self, r, target, pos) -> FieldDef:
        f = self._field_ref(r, target, "IN")
        if not f.is_mf:
            raise r.error(f"indexed command on {target.type}.{f.name}, which is not an MF field",
                          pos=pos)
        return f

    def _extended(self, r: BitReader, pos: int) -> list:
        ext = r.read(8, "extended update type")
        if ext in (0, 1, 2):
            raise UnsupportedError(f"PROTO commands (extended update {ext}) are not supported",
                                   pos, what=r.what)
        if ext == 3:
            target = self._node_ref(r, "MultipleIndexedReplace target")
            f = self._mf_field_ref(r, target, pos)
            pos_bits = r.read(5, "position bits")
            count_bits = r.read(5, "count bits")
            cpos = r.pos
            count = r.read(count_bits, "count")
            self._check_count(r, count, pos_bits + self._min_elem_bits(target, f), cpos)
            values = {}
            for _ in range(count):
                p = r.read(pos_bits, "position")
                values[p] = self._element(r, target, f, 0)
            return [MultipleIndexedReplace(target.node_id, f.name, values)]
        if ext == 4:
            target = self._node_ref(r, "MultipleReplace target")
            values = self._node_fields(r, target, node_def(target.type), 0, store=False)
            return [MultipleReplace(target.node_id, values)]
        if ext == 5:
            node = self._sfnode(r, "SFWorldNode", 0)
            if node is not None and node.type == "QuantizationParameter":
                self.s.global_qp = node
            else:
                self.s.global_qp = None
            self.s.active_qp = self.s.global_qp
            return [GlobalQuantizer(node)]
        if ext == 6:
            node = self._node_ref(r, "NodeDeleteEx")
            self._forget(node)
            return [NodeDeleteEx(node.node_id)]
        if ext == 7:
            raise UnsupportedError("XReplace (extended update 7) is not supported", pos,
                                   what=r.what)
        raise r.error(f"unknown extended update type {ext}", pos=pos, expected="0..7", found=ext)

    def _scene_replace(self, r: BitReader) -> SceneReplace:
        s = self.s
        s.nodes.clear()
        r.read(6, "reserved")
        s.use_names = bool(r.read_bit("useNames"))
        pos = r.pos
        if r.read_bit("moreProtos"):
            raise UnsupportedError("scenes with PROTOs are not supported by fbacodec", pos,
                                   what=r.what)
        root = self._sfnode(r, "SFTopNode", 0)
        routes = []
        if r.read_bit("hasRoutes"):
            if r.read_bit("isList"):
                while True:
                    routes.append(self._route(r))
                    if not r.read_bit("moreRoutes"):
                        break
            else:
                nb = r.read(5, "route count bits")
                cpos = r.pos
                count = r.read(nb, "route count")
                self._check_count(r, count, 1 + 4 * max(1, self.config.node_id_bits), cpos)
                routes = [self._route(r) for _ in range(count)]
        return SceneReplace(root, routes, s.use_names)

    def _route(self, r: BitReader) -> Route:
        rid = None
        name = None
        if r.read_bit("route isDEF"):
            rid = r.read(self.config.route_id_bits, "routeID") + 1
            if self.s.use_names:
                name = self._name(r)
        out_node = self._node_ref(r, "route source")
        out_f = self._field_ref(r, out_node, "OUT")
        in_node = self._node_ref(r, "route destination")
        in_f = self._field_ref(r, in_node, "IN")
        return Route(out_node.node_id, out_f.name, in_node.node_id, in_f.name, rid, name)

    def _check_count(self, r: BitReader, count: int, min_bits: int, pos: int):
        if min_bits <= 0:
            if count > MAX_ZERO_WIDTH_ELEMENTS:
                raise r.error(f"count {count} of zero-width elements exceeds the limit",
                              pos=pos, expected=f"<= {MAX_ZERO_WIDTH_ELEMENTS}", found=count)
        elif count * min_bits > r.remaining():
            raise r.error(f"count {count} needs at least {count * min_bits} bits, "
                          f"{r.remaining()} left", pos=pos)

    # -- nodes ---------------------------------------------------------------------------------
    def _sfnode(self, r: BitReader, ndt: str, depth: int) -> Node | None:
        s = self.s
        if depth > s.max_depth:
            raise r.error(f"nodes nested deeper than {s.max_depth}")
        start = r.pos
        s._push("nodes", "(node)", start)
        try:
            return self._sfnode_body(r, ndt, depth, start)
        finally:
            if s._acc is not None:
                s._pop(r.pos)

    def _set_node_key(self, key):
        if self.s._acc is not None:
            self.s._acc.stack[-1][1] = key
            self.s.stats.node_counts[key] = self.s.stats.node_counts.get(key, 0) + 1

    def _sfnode_body(self, r: BitReader, ndt: str, depth: int, start: int) -> Node | None:
        s = self.s
        cfg = self.config
        if r.read_bit("isReused"):
            id1 = r.read(cfg.node_id_bits, "USE node ID")
            if id1 == (1 << cfg.node_id_bits) - 1:
                self._set_node_key("NULL")
                return None
            node = s.nodes.get(id1 + 1)
            if node is None:
                raise r.error(f"USE of undefined node ID {id1 + 1}", pos=start)
            if not _in_ndt(node.type, ndt):
                raise r.error(f"USE of {node.type} (ID {node.node_id}) where {ndt} is expected",
                              pos=start)
            self._set_node_key(node.type)
            s._qp14_use(node)
            return node
        version = 1
        while True:
            bits, _ = ndt_table(ndt, version)
            code = r.read(bits, f"{ndt} v{version} node type")
            if code != 0:
                break
            version += 1
            if version > MAX_VERSION:
                raise r.error(f"no node type in {ndt} after escaping through version "
                              f"{MAX_VERSION}", pos=start)
        if version == 2 and code == 1:
            raise UnsupportedError("PROTO instances are not supported by fbacodec", start,
                                   what=r.what)
        name = node_from_code(ndt, version, code)
        if name is None:
            raise r.error(f"unknown node code {code} in {ndt} version {version}", pos=start,
                          found=code)
        if not is_known_node(name):
            raise UnsupportedError(f"node {name} ({ndt} v{version} code {code}) has no node "
                                   f"table in fbacodec", start, what=r.what)
        nd = node_def(name)
        node = Node(name)
        self._set_node_key(name)
        if r.read_bit("isDEF"):
            node.node_id = r.read(cfg.node_id_bits, "DEF node ID") + 1
            if s.use_names:
                node.name = self._name(r)
            s.nodes[node.node_id] = node
        reset_on_exit = not s.coord_stored
        is_coord = name in COORD_NODES
        if is_coord:
            s._qp14_enter(True)
        self._node_fields(r, node, nd, depth, store=True)
        if s.coord_stored and reset_on_exit:
            s._qp14_reset()
        if is_coord:
            s._qp14_enter(False)
        return node

    def _node_fields(self, r: BitReader, node: Node, nd: NodeDef, depth: int, *,
                     store: bool) -> dict:
        values = node.fields if store else {}
        def_fields = nd.def_fields
        compat = self.gpac_list_guard
        if r.read_bit("isMask"):
            for f in def_fields:
                if r.read_bit(f"mask bit {f.name}"):
                    values[f.name] = self._field(r, node, f, depth)
            return values
        w = nd.index_bits("DEF")
        while True:
            if compat and self._gpac_exhausted(r):
                break
            if r.read_bit("node list endFlag"):
                break
            if compat and self._gpac_exhausted(r):
                break
            pos = r.pos
            idx = r.read(w, "DEF field index")
            if idx >= len(def_fields):
                raise r.error(f"{node.type} has no DEF field {idx}", pos=pos,
                              expected=f"< {len(def_fields)}", found=idx)
            f = def_fields[idx]
            values[f.name] = self._field(r, node, f, depth)
        return values

    # -- fields --------------------------------------------------------------------------------
    def _field(self, r: BitReader, node: Node, f: FieldDef, depth: int):
        s = self.s
        s._push("fields", (node.type, f.name), r.pos)
        try:
            if not f.is_mf:
                return self._sf(r, node, f, f.type, depth)
            return self._mf(r, node, f, depth)
        finally:
            if s._acc is not None:
                s._pop(r.pos)

    def _mf(self, r: BitReader, node: Node, f: FieldDef, depth: int):
        s = self.s
        cfg = self.config
        if cfg.use_predictive_mf_field:
            ppos = r.pos
            if r.read_bit("isPredictive"):
                return self._pmf(r, node, f, ppos)
        if r.read_bit("MF reserved"):
            return []
        guard = self.gpac_list_guard
        compat = self.gpac_compat
        is_node = f.type == "MFNode"
        saved_qp = s.active_qp
        local = False
        values: list = []
        is_list = r.read_bit("MF isList")
        if is_list:
            count = None
        else:
            nb = r.read(5, "MF count bits")
            cpos = r.pos
            count = r.read(nb, "MF count")
            self._check_count(r, count, self._min_elem_bits(node, f), cpos)
        try:
            i = 0
            while True:
                if count is None:
                    if not (guard and self._gpac_exhausted(r)):
                        end = r.read_bit("MF list endFlag")
                    else:
                        end = 1
                    if end:
                        break
                elif i >= count:
                    break
                i += 1
                if is_node:
                    el = self._sfnode(r, f.ndt, depth + 1)
                    if el is not None and el.type == "QuantizationParameter":
                        s.active_qp = el
                        local = _is_local(el)
                    elif local and not (compat and count is not None):
                        s.active_qp = saved_qp
                        local = False
                else:
                    el = self._sf(r, node, f, f.sftype, depth)
                values.append(el)
        finally:
            if is_node:
                s.active_qp = saved_qp
        s._qp14_set_length(len(values))
        return values

    def _element(self, r, node: Node, f: FieldDef, depth: int):
        """One element of MF field ``f`` of ``node`` (indexed commands)."""
        if f.type == "MFNode":
            return self._sfnode(r, f.ndt, depth + 1)
        return self._sf(r, node, f, f.sftype, depth)

    def _min_elem_bits(self, node: Node, f: FieldDef) -> int:
        st = f.sftype
        if st == "SFNode":
            return 1
        qi = self.s._quant_info(f, st)
        if qi is not None:
            cat, nbits = qi[0], qi[1]
            if cat == 9:
                return 3 + 2 * nbits
            if cat == 10:
                return 2 + 3 * nbits
            return NCOMP.get(st, 1) * nbits
        if st in RAW_FLOAT_COMPS:
            return RAW_FLOAT_COMPS[st] * (4 if self.s._efficient() else 32)
        return {"SFInt32": 32, "SFBool": 1, "SFTime": 64, "SFString": 5, "SFURL": 1,
                "SFImage": 26, "SFCommandBuffer": 5}.get(st, 1)

    def _pmf(self, r: BitReader, node: Node, f: FieldDef, pos: int):
        try:
            from . import predictive
        except ImportError:
            raise UnsupportedError("predictive MF fields need fbacodec.bifs.predictive", pos,
                                   what=r.what) from None
        return predictive.decode_field(self, r, node, f, pos)

    def _sf(self, r: BitReader, node: Node, f: FieldDef, sftype: str, depth: int):
        if sftype == "SFNode":
            return self._sfnode(r, f.ndt, depth + 1)
        s = self.s
        start = r.pos
        qi = s._quant_info(f, sftype)
        if qi is not None:
            v = self._sf_quant(r, f, sftype, qi)
            if s.stats is not None:
                s.stats.quantised_bits += r.pos - start
            return v
        v = self._sf_raw(r, sftype)
        if s.stats is not None:
            s.stats.raw_bits += r.pos - start
        return v

    def _sf_quant(self, r: BitReader, f: FieldDef, sftype: str, qi):
        cat, nbits, bmin, bmax, offset = qi
        bad = _check_quant_type(cat, sftype)
        if bad:
            raise r.error(f"{f.name}: {bad}")
        if cat == 14 and nbits == 0:
            raise r.error(f"{f.name}: quantised index field with no stored coordinate count "
                          f"(non-compliant, {_QP14_HELP})")
        if cat in (13, 14):
            return Q.int_value(r.read(nbits, f.name), offset)
        if cat == 9:
            return Q.read_normal(r, nbits, gpac_compat=self.gpac_compat)
        if cat == 10:
            return Q.read_rotation(r, nbits, gpac_compat=self.gpac_compat)
        n = NCOMP[sftype]
        vals = tuple(Q.dequantize(r.read(nbits, f.name), bmin[c], bmax[c], nbits)
                     for c in range(n))
        return vals[0] if sftype == "SFFloat" else vals

    def _float(self, r: BitReader) -> float:
        if self.s._efficient():
            return Q.decode_efficient_float(r)
        return r.read_float32("SFFloat")

    def _sf_raw(self, r: BitReader, sftype: str):
        if sftype == "SFBool":
            return bool(r.read_bit("SFBool"))
        if sftype == "SFInt32":
            return r.read_signed(32, "SFInt32")
        if sftype == "SFFloat":
            return self._float(r)
        if sftype in RAW_FLOAT_COMPS:
            return tuple(self._float(r) for _ in range(RAW_FLOAT_COMPS[sftype]))
        if sftype == "SFTime":
            return r.read_float64("SFTime")
        if sftype == "SFString":
            return self._string(r)
        if sftype == "SFURL":
            if r.read_bit("SFURL isOD"):
                return ODUrl(r.read(10, "OD_ID"))
            return self._string(r)
        if sftype == "SFImage":
            pos = r.pos
            w = r.read(12, "SFImage width")
            h = r.read(12, "SFImage height")
            nc = r.read(2, "SFImage numComponents") + 1
            n = w * h * nc
            if 8 * n > r.remaining():
                raise r.error(f"SFImage of {n} bytes, {r.remaining()} bits left", pos=pos)
            return SFImage(w, h, nc, r.read_bytes(n, "SFImage pixels"))
        raise UnsupportedError(f"{sftype} values are not supported", r.pos, what=r.what)

    def _string(self, r: BitReader) -> str:
        pos = r.pos
        nb = r.read(5, "SFString length bits")
        n = r.read(nb, "SFString length")
        if 8 * n > r.remaining():
            raise r.error(f"SFString of {n} bytes, {r.remaining()} bits left", pos=pos)
        return _decode_text(r.read_bytes(n, "SFString"))


def _decode_text(b: bytes) -> str:
    try:
        return bytes(b).decode("utf-8")
    except UnicodeDecodeError:
        return bytes(b).decode("latin-1")


# ============================================================================================
# encoder

class BifsEncoder:
    """Encodes :class:`AccessUnit` objects into BIFS command frames with MP4Box's choices.

    ``normal_policy`` (default mode only): ``"refuse"`` raises EncodeError for a quantised
    normal/rotation that GPAC's decoder would misread (§4.6); ``"intended"`` writes the
    spec-consistent bits regardless.

    Predictive MF fields (§5; the config must have ``usePredictiveMFField``):
    ``predictive=True`` codes every eligible MF field predictively when
    :mod:`fbacodec.bifs.predictive` can (``pmf_intra_mode`` forces an intraMode), following
    the QP14 rule of §5.1 and the look-ahead rule of §5.6 (an AU needing it gets 0xFF bytes
    appended); a field it cannot code is coded plainly.  ``pmf_fields`` =
    ``{(node_id, field name): encode_predictive_mf keyword arguments}`` codes exactly those
    fields predictively, with those parameters (to reproduce a given stream).
    """

    def __init__(self, config: BifsConfig, *, gpac_compat: bool = False, gpac_pad: bool = False,
                 predictive: bool = False, pmf_fields: dict | None = None,
                 pmf_intra_mode: int | None = None, normal_policy: str = "refuse",
                 max_depth: int = DEFAULT_MAX_DEPTH, collect_stats: bool = False):
        if normal_policy not in ("refuse", "intended"):
            raise ValueError("normal_policy must be 'refuse' or 'intended'")
        if pmf_fields is not None:
            predictive = True
        if predictive and not config.use_predictive_mf_field:
            raise EncodeError("predictive MF fields need a BIFSv2Config with "
                              "usePredictiveMFField")
        self.s = _State(config, gpac_compat, max_depth, collect_stats)
        self.config = config
        self.gpac_compat = gpac_compat
        self.gpac_pad = gpac_pad
        self.predictive = predictive
        self.normal_policy = normal_policy
        self.written: set[int] = set()
        self._last_list_pos: int | None = None
        self.pmf_options: dict = {"intra_mode": pmf_intra_mode}
        self.pmf_fields = pmf_fields
        self.pmf_segments: list = []
        self._pmf_mode = "auto"          # "auto", "protect" (QP14 rule of §5.1), "off"

    @property
    def stats(self) -> BifsStats | None:
        return self.s.stats

    # -- entry ---------------------------------------------------------------------------------
    def encode_au(self, au: AccessUnit) -> bytes:
        """The bytes of one access unit.  With predictive coding, an AU that fails (a QP14
        index field left without coordinate count by a predictive Coordinate.point, §5.1, or
        a decoder look-ahead that no padding fixes, §5.6) is re-encoded with Coordinate points
        coded plainly, then without predictive fields."""
        if not self.predictive or self.pmf_fields is not None:
            return self._encode_au(au)
        snap = self._snapshot()
        for mode in ("auto", "protect", "off"):
            self._pmf_mode = mode
            try:
                return self._encode_au(au)
            except EncodeError:
                if mode == "off":
                    raise
                self._restore(snap)
            finally:
                self._pmf_mode = "auto"
        raise AssertionError("unreachable")

    def _snapshot(self):
        import copy
        s = self.s
        return (set(self.written), dict(s.nodes), s.global_qp, s.use_names,
                copy.deepcopy(s.stats))

    def _restore(self, snap):
        s = self.s
        self.written, s.nodes, s.global_qp, s.use_names, s.stats = \
            set(snap[0]), dict(snap[1]), snap[2], snap[3], snap[4]

    def _encode_au(self, au: AccessUnit) -> bytes:
        w = BitWriter()
        s = self.s
        s._begin_au()
        self._last_list_pos = None
        self.pmf_segments = []
        cmds = list(au.commands)
        if not cmds:
            raise EncodeError("an access unit needs at least one command")
        i = 0
        try:
            while i < len(cmds):
                cmd = cmds[i]
                i += 1
                if isinstance(cmd, SceneReplace):
                    extra = []
                    while i < len(cmds) and isinstance(cmds[i], RouteInsert):
                        extra.append(cmds[i].route)
                        i += 1
                    if extra:
                        cmd = SceneReplace(cmd.root, list(cmd.routes) + extra, cmd.use_names)
                s._push("commands", type(cmd).__name__, w.pos)
                self._command(w, cmd)
                w.write(int(i < len(cmds)), 1)
                s._pop(w.pos)
        except RecursionError:
            raise EncodeError("scene nested too deeply") from None
        payload = w.pos
        data = w.getvalue()
        if self.pmf_segments:
            from .predictive import padding_fix
            k = padding_fix(w.bits, self.pmf_segments, payload)
            if k is None:
                raise EncodeError("a predictive MF field's decoder look-ahead trips GPAC's "
                                  "stuffing check and no padding fixes it (bifs.md 5.6)")
            data += b"\xff" * k
        if self.gpac_pad and self._last_list_pos is not None:
            last = self._last_list_pos
            if last // 8 == len(data) - 1 and last % 8:
                data += b"\x00"
        s._end_au(8 * len(data), payload)
        return data

    # -- basic items ---------------------------------------------------------------------------
    def _name(self, w: BitWriter, name: str | None):
        b = (name or "").encode("utf-8")
        if b"\x00" in b:
            raise EncodeError(f"name {name!r} contains a NUL byte")
        w.write_bytes(b + b"\x00")

    def _node_ref(self, w: BitWriter, nid: int, what: str) -> Node:
        node = self.s.nodes.get(nid)
        if node is None:
            raise EncodeError(f"{what}: node ID {nid} is not defined in the stream so far")
        self._write_id(w, nid, what)
        return node

    def _write_id(self, w: BitWriter, nid: int, what: str):
        nb = self.config.node_id_bits
        if not 1 <= nid < (1 << nb):
            raise EncodeError(f"{what}: node ID {nid} does not fit nodeIDbits = {nb} "
                              f"(IDs 1..{(1 << nb) - 1})")
        w.write(nid - 1, nb)

    def _field_ref(self, w: BitWriter, node: Node, fname: str, mode: str) -> FieldDef:
        nd = node_def(node.type)
        fields = {"IN": nd.in_fields, "OUT": nd.out_fields, "DEF": nd.def_fields}[mode]
        for i, f in enumerate(fields):
            if f.name == fname:
                w.write(i, nd.index_bits(mode))
                return f
        raise EncodeError(f"{node.type} has no {mode} field {fname!r}")

    def _mf_field_ref(self, w, node, fname) -> FieldDef:
        f = self._field_ref(w, node, fname, "IN")
        if not f.is_mf:
            raise EncodeError(f"indexed command on {node.type}.{fname}, which is not MF")
        return f

    def _pos_type(self, w: BitWriter, position: int, nbits: int):
        if position == 0:
            w.write(2, 2)
        elif position == -1:
            w.write(3, 2)
        else:
            w.write(0, 2)
            w.write_checked(position, nbits, "position")

    # -- commands ------------------------------------------------------------------------------
    def _command(self, w: BitWriter, cmd):
        s = self.s
        if isinstance(cmd, SceneReplace):
            w.write(3, 2)
            self.written.clear()
            s.nodes.clear()
            w.write(0, 6)
            s.use_names = bool(cmd.use_names)
            w.write(int(s.use_names), 1)
            w.write(0, 1)                                   # ProtoList: no PROTO
            self._sfnode(w, cmd.root, "SFTopNode", 0)
            routes = cmd.routes
            w.write(int(bool(routes)), 1)
            if routes:
                n = len(routes)
                if bitsize(n) + 5 > n:
                    w.write(1, 1)
                    for k, rt in enumerate(routes):
                        self._route(w, rt)
                        w.write(int(k + 1 < n), 1)
                else:
                    w.write(0, 1)
                    w.write(bitsize(n), 5)
                    w.write(n, bitsize(n))
                    for rt in routes:
                        self._route(w, rt)
        elif isinstance(cmd, NodeInsert):
            w.write(0, 2)
            w.write(0, 2)
            target = self._node_ref(w, cmd.target, "NodeInsert target")
            nd = node_def(target.type)
            if not nd.has_field("children"):
                raise EncodeError(f"NodeInsert into {target.type}, which has no children field "
                                  f"(use IndexedValueInsert)")
            self._pos_type(w, cmd.position, 8)
            self._sfnode(w, cmd.node, nd.field("children").ndt, 0)
        elif isinstance(cmd, IndexedValueInsert):
            w.write(0, 2)
            w.write(2, 2)
            target = self._node_ref(w, cmd.node, "IndexedValueInsert target")
            f = self._mf_field_ref(w, target, cmd.field)
            self._pos_type(w, cmd.position, 16)
            self._element(w, target, f, cmd.value, 0)
        elif isinstance(cmd, RouteInsert):
            w.write(0, 2)
            w.write(3, 2)
            self._route(w, cmd.route)
        elif isinstance(cmd, NodeDelete):
            w.write(1, 2)
            w.write(0, 2)
            self._node_ref(w, cmd.node, "NodeDelete")
            self.s.nodes.pop(cmd.node, None)
        elif isinstance(cmd, IndexedValueDelete):
            w.write(1, 2)
            w.write(2, 2)
            target = self._node_ref(w, cmd.node, "IndexedValueDelete target")
            self._mf_field_ref(w, target, cmd.field)
            self._pos_type(w, cmd.position, 16)
        elif isinstance(cmd, RouteDelete):
            w.write(1, 2)
            w.write(3, 2)
            self._route_id(w, cmd.route_id)
        elif isinstance(cmd, NodeReplace):
            w.write(2, 2)
            w.write(0, 2)
            old = self._node_ref(w, cmd.node, "NodeReplace")
            if cmd.new is not old:
                self.s.nodes.pop(cmd.node, None)
                self.written.discard(cmd.node)
            self._sfnode(w, cmd.new, "SFWorldNode", 0)
        elif isinstance(cmd, FieldReplace):
            w.write(2, 2)
            w.write(1, 2)
            target = self._node_ref(w, cmd.node, "FieldReplace target")
            f = self._field_ref(w, target, cmd.field, "IN")
            self._field(w, target, f, cmd.value, 0)
        elif isinstance(cmd, IndexedValueReplace):
            w.write(2, 2)
            w.write(2, 2)
            target = self._node_ref(w, cmd.node, "IndexedValueReplace target")
            f = self._mf_field_ref(w, target, cmd.field)
            self._pos_type(w, cmd.position, 16)
            self._element(w, target, f, cmd.value, 0)
        elif isinstance(cmd, RouteReplace):
            w.write(2, 2)
            w.write(3, 2)
            self._route_id(w, cmd.route_id)
            out_node = self._node_ref(w, cmd.out_node, "route source")
            self._field_ref(w, out_node, cmd.out_field, "OUT")
            in_node = self._node_ref(w, cmd.in_node, "route destination")
            self._field_ref(w, in_node, cmd.in_field, "IN")
        elif isinstance(cmd, MultipleIndexedReplace):
            w.write(0, 2)
            w.write(1, 2)
            w.write(3, 8)
            target = self._node_ref(w, cmd.node, "MultipleIndexedReplace target")
            f = self._mf_field_ref(w, target, cmd.field)
            items = sorted(cmd.values.items())
            pos_bits = bitsize(max((p for p, _ in items), default=0))
            count_bits = bitsize(len(items))
            if any(p < 0 for p, _ in items):
                raise EncodeError("MultipleIndexedReplace positions must be >= 0")
            w.write_checked(pos_bits, 5, "position bits")
            w.write_checked(count_bits, 5, "count bits")
            w.write(len(items), count_bits)
            for p, v in items:
                w.write(p, pos_bits)
                self._element(w, target, f, v, 0)
        elif isinstance(cmd, MultipleReplace):
            w.write(0, 2)
            w.write(1, 2)
            w.write(4, 8)
            target = self._node_ref(w, cmd.node, "MultipleReplace target")
            nd = node_def(target.type)
            names = {f.name for f in nd.def_fields}
            for k in cmd.values:
                if k not in names:
                    raise EncodeError(f"MultipleReplace: {target.type} has no DEF field {k!r}")
            w.write(1, 1)                                   # GPAC always uses the mask
            for f in nd.def_fields:
                present = f.name in cmd.values
                w.write(int(present), 1)
                if present:
                    self._field(w, target, f, cmd.values[f.name], 0)
        elif isinstance(cmd, GlobalQuantizer):
            w.write(0, 2)
            w.write(1, 2)
            w.write(5, 8)
            self._sfnode(w, cmd.node, "SFWorldNode", 0)
            node = cmd.node
            s.global_qp = node if (node is not None and node.type == "QuantizationParameter") \
                else None
            s.active_qp = s.global_qp
        elif isinstance(cmd, NodeDeleteEx):
            w.write(0, 2)
            w.write(1, 2)
            w.write(6, 8)
            self._node_ref(w, cmd.node, "NodeDeleteEx")
            self.s.nodes.pop(cmd.node, None)
        else:
            raise EncodeError(f"cannot encode command {cmd!r}")

    def _route_id(self, w: BitWriter, rid: int):
        nb = self.config.route_id_bits
        if not 1 <= rid <= (1 << nb):
            raise EncodeError(f"route ID {rid} does not fit routeIDbits = {nb}")
        w.write(rid - 1, nb)

    def _route(self, w: BitWriter, rt: Route):
        if rt.route_id is not None:
            w.write(1, 1)
            self._route_id(w, rt.route_id)
            if self.s.use_names:
                self._name(w, rt.name)
        else:
            w.write(0, 1)
        out_node = self._node_ref(w, rt.out_node, "route source")
        self._field_ref(w, out_node, rt.out_field, "OUT")
        in_node = self._node_ref(w, rt.in_node, "route destination")
        self._field_ref(w, in_node, rt.in_field, "IN")

    # -- nodes ---------------------------------------------------------------------------------
    def _sfnode(self, w: BitWriter, node: Node | None, ndt: str, depth: int):
        s = self.s
        if depth > s.max_depth:
            raise EncodeError(f"nodes nested deeper than {s.max_depth}")
        s._push("nodes", "(node)", w.pos)
        try:
            self._sfnode_body(w, node, ndt, depth)
        finally:
            if s._acc is not None:
                s._pop(w.pos)

    def _set_node_key(self, key):
        if self.s._acc is not None:
            self.s._acc.stack[-1][1] = key
            self.s.stats.node_counts[key] = self.s.stats.node_counts.get(key, 0) + 1

    def _sfnode_body(self, w: BitWriter, node: Node | None, ndt: str, depth: int):
        s = self.s
        nb = self.config.node_id_bits
        if node is None:
            self._set_node_key("NULL")
            w.write(1, 1)
            w.write((1 << nb) - 1, nb)
            return
        if not isinstance(node, Node):
            raise EncodeError(f"expected a node or None in a {ndt} field, got {node!r}")
        if not is_known_node(node.type):
            raise EncodeError(f"unknown node type {node.type!r}")
        if node.node_id is not None and node.node_id in self.written:
            if s.nodes.get(node.node_id) is not node:
                raise EncodeError(f"node ID {node.node_id} is used by two different nodes "
                                  f"({s.nodes.get(node.node_id)!r} and {node!r})")
            if not _in_ndt(node.type, ndt):
                raise EncodeError(f"USE of {node.type} where {ndt} is expected")
            self._set_node_key(node.type)
            w.write(1, 1)
            self._write_id(w, node.node_id, "USE")
            s._qp14_use(node)
            return
        vc = _ndt_versions(ndt, node.type)
        if vc is None:
            raise EncodeError(f"node {node.type} is not allowed where {ndt} is expected")
        version, code = vc
        self._set_node_key(node.type)
        w.write(0, 1)
        for v in range(1, version):
            w.write(0, ndt_table(ndt, v)[0])
        w.write(code, ndt_table(ndt, version)[0])
        if node.node_id is not None:
            w.write(1, 1)
            self._write_id(w, node.node_id, f"DEF {node.type}")
            if s.use_names:
                self._name(w, node.name if node.name is not None else f"N{node.node_id - 1}")
            self.written.add(node.node_id)
            s.nodes[node.node_id] = node
        else:
            w.write(0, 1)
        nd = node_def(node.type)
        reset_on_exit = not s.coord_stored
        is_coord = node.type in COORD_NODES
        if is_coord:
            s._qp14_enter(True)
        self._node_fields(w, node, nd, depth)
        if s.coord_stored and reset_on_exit:
            s._qp14_reset()
        if is_coord:
            s._qp14_enter(False)

    def _node_fields(self, w: BitWriter, node: Node, nd: NodeDef, depth: int):
        def_fields = nd.def_fields
        names = {f.name for f in nd.fields}
        for k in node.fields:
            if k not in names:
                raise EncodeError(f"{node.type} has no field {k!r}")
        todo = [f for f in def_fields
                if f.name in node.fields and not _is_default(f, node.fields[f.name])]
        for f in nd.fields:
            if f.def_ is None and f.name in node.fields and f.event in ("eventIn", "eventOut"):
                raise EncodeError(f"{node.type}.{f.name} is an {f.event}: it has no value in a "
                                  f"node (set it with a command)")
        count = len(def_fields)
        wbits = nd.index_bits("DEF")
        k = len(todo)
        if node.type == "FDP":
            # GPAC's "patch for FDP node": always a list, faceSceneGraph before faceDefTables
            order = {0: 0, 1: 1, 3: 2, 2: 3, 4: 4}
            todo.sort(key=lambda f: order.get(f.def_, f.def_))
            use_mask = False
        else:
            use_mask = count > 0 and count < 1 + k * (1 + wbits)
        if use_mask:
            w.write(1, 1)
            present = {f.name for f in todo}
            for f in def_fields:
                p = f.name in present
                w.write(int(p), 1)
                if p:
                    self._field(w, node, f, node.fields[f.name], depth)
            return
        w.write(0, 1)
        for f in todo:
            self._last_list_pos = w.pos
            w.write(0, 1)
            self._last_list_pos = w.pos
            w.write(f.def_, wbits)
            self._field(w, node, f, node.fields[f.name], depth)
        self._last_list_pos = w.pos
        w.write(1, 1)

    # -- fields --------------------------------------------------------------------------------
    def _field(self, w: BitWriter, node: Node, f: FieldDef, value, depth: int):
        s = self.s
        s._push("fields", (node.type, f.name), w.pos)
        try:
            if not f.is_mf:
                self._sf(w, node, f, f.type, value, depth)
            else:
                self._mf(w, node, f, value, depth)
        finally:
            if s._acc is not None:
                s._pop(w.pos)

    def _mf(self, w: BitWriter, node: Node, f: FieldDef, values, depth: int):
        s = self.s
        if values is None:
            values = []
        if not isinstance(values, (list, tuple)):
            raise EncodeError(f"{node.type}.{f.name} ({f.type}) needs a list, got {values!r}")
        if self.config.use_predictive_mf_field:
            if self.predictive and self._try_pmf(w, node, f, values):
                return
            w.write(0, 1)                                   # isPredictive
        w.write(0, 1)                                       # reserved
        n = len(values)
        is_node = f.type == "MFNode"
        saved_qp = s.active_qp
        local = False
        if n == 0:
            w.write(1, 1)
            self._last_list_pos = w.pos
            w.write(1, 1)
            s._qp14_set_length(0)
            return
        is_list = bitsize(n) + 5 > n + 1
        if is_list:
            w.write(1, 1)
        else:
            w.write(0, 1)
            w.write(bitsize(n), 5)
            w.write(n, bitsize(n))
        try:
            for el in values:
                if is_list:
                    self._last_list_pos = w.pos
                    w.write(0, 1)
                if is_node:
                    self._sfnode(w, el, f.ndt, depth + 1)
                    if el is not None and el.type == "QuantizationParameter":
                        s.active_qp = el
                        local = _is_local(el)
                    elif local:
                        s.active_qp = saved_qp
                        local = False
                else:
                    self._sf(w, node, f, f.sftype, el, depth)
            if is_list:
                self._last_list_pos = w.pos
                w.write(1, 1)
        finally:
            if is_node:
                s.active_qp = saved_qp
        s._qp14_set_length(n)

    def _try_pmf(self, w: BitWriter, node: Node, f: FieldDef, values) -> bool:
        from . import predictive as P
        s = self.s
        if self.pmf_fields is not None:
            params = self.pmf_fields.get((node.node_id, f.name))
            if params is None:
                return False
            ctx = P._context_for(s, f)
            if ctx.is_int:
                codes = Q.int_code_array([int(v) for v in values], ctx.int_offset, ctx.nbits,
                                         truncate=self.gpac_compat)
            else:
                codes = Q.quantize_array([tuple(v) if ctx.ncomp > 1 else (v,) for v in values],
                                         ctx.bmin, ctx.bmax, ctx.nbits)
                if ctx.ncomp == 1:
                    codes = codes[:, 0]
            tmp = BitWriter()
            res = P.encode_predictive_mf(tmp, codes, ctx, **params)
            w.write(1, 1)
            base = w.pos
            w.write_bits(tmp.bits)
            self.pmf_segments.extend(P.PmfSegment(g.end + base, g.tail_zeros, g.window, g.final)
                                     for g in res.segments)
            return True
        if self._pmf_mode == "off":
            return False
        if self._pmf_mode == "protect" and node.type in COORD_NODES and s.storing_coord \
                and not s.coord_stored:
            return False         # §5.1: a predictive point would store a coordinate count of 0
        return P.encode_field(self, w, node, f, values)

    def _element(self, w: BitWriter, node: Node, f: FieldDef, value, depth: int):
        if f.type == "MFNode":
            self._sfnode(w, value, f.ndt, depth + 1)
        else:
            self._sf(w, node, f, f.sftype, value, depth)

    def _sf(self, w: BitWriter, node: Node, f: FieldDef, sftype: str, value, depth: int):
        if sftype == "SFNode":
            self._sfnode(w, value, f.ndt, depth + 1)
            return
        s = self.s
        start = w.pos
        try:
            qi = s._quant_info(f, sftype)
            if qi is not None:
                self._sf_quant(w, node, f, sftype, value, qi)
                if s.stats is not None:
                    s.stats.quantised_bits += w.pos - start
                return
            self._sf_raw(w, sftype, value, f)
            if s.stats is not None:
                s.stats.raw_bits += w.pos - start
        except (TypeError, ValueError) as e:
            raise EncodeError(f"{node.type}.{f.name}: bad {sftype} value {value!r} ({e})") \
                from None

    def _sf_quant(self, w: BitWriter, node: Node, f: FieldDef, sftype: str, value, qi):
        cat, nbits, bmin, bmax, offset = qi
        where = f"{node.type}.{f.name}"
        bad = _check_quant_type(cat, sftype)
        if bad:
            raise EncodeError(f"{where}: {bad}")
        if cat == 14 and nbits == 0:
            raise EncodeError(f"{where}: quantised index field but no coordinate count is "
                              f"stored ({_QP14_HELP}); put the Coordinate first")
        if cat in (13, 14):
            try:
                code = Q.int_code(int(value), offset, nbits, truncate=self.gpac_compat)
            except EncodeError as e:
                extra = f"; {_QP14_HELP}" if cat == 14 else ""
                raise EncodeError(f"{where}: {e}{extra}; use gpac_compat to truncate like "
                                  f"GPAC") from None
            w.write(code, nbits)
            return
        if cat == 9:
            if not self.gpac_compat and self.normal_policy == "refuse" and \
                    Q.gpac_would_misread_normal(value, nbits):
                raise EncodeError(f"{where}: quantised normal {tuple(value)}: {_NORMAL_HELP}")
            Q.write_normal(w, value, nbits, gpac_compat=self.gpac_compat)
            return
        if cat == 10:
            if not self.gpac_compat and self.normal_policy == "refuse" and \
                    Q.gpac_would_misread_rotation(value, nbits):
                raise EncodeError(f"{where}: quantised rotation {tuple(value)}: {_NORMAL_HELP}")
            Q.write_rotation(w, value, nbits, gpac_compat=self.gpac_compat)
            return
        n = NCOMP[sftype]
        comps = (value,) if sftype == "SFFloat" else tuple(value)
        if len(comps) != n:
            raise EncodeError(f"{where}: {sftype} needs {n} components, got {value!r}")
        if not self.gpac_compat and any(not bmax[c] > bmin[c] for c in range(n)):
            raise EncodeError(
                f"{where}: the quantisation range [{bmin}, {bmax}] is empty, every value would "
                f"decode to a bound (bifs.md §4.7: this node-table entry has unset bounds 0, 0); "
                f"switch the QP's {Q.QP_FLAGS[cat][0]} off for this node, or use gpac_compat "
                f"to reproduce GPAC's collapse")
        for c in range(n):
            w.write(Q.quantize(float(comps[c]), bmin[c], bmax[c], nbits), nbits)

    def _float(self, w: BitWriter, v):
        if self.s._efficient():
            Q.encode_efficient_float(w, float(v))
        else:
            w.write_float32(float(v))

    def _sf_raw(self, w: BitWriter, sftype: str, v, f: FieldDef):
        if sftype == "SFBool":
            w.write(int(bool(v)), 1)
        elif sftype == "SFInt32":
            iv = int(v)
            if not -(1 << 31) <= iv < (1 << 32):
                raise EncodeError(f"{f.name}: SFInt32 {iv} out of range")
            w.write(iv, 32)
        elif sftype == "SFFloat":
            self._float(w, v)
        elif sftype in RAW_FLOAT_COMPS:
            comps = tuple(v)
            if len(comps) != RAW_FLOAT_COMPS[sftype]:
                raise EncodeError(f"{f.name}: {sftype} needs {RAW_FLOAT_COMPS[sftype]} "
                                  f"components, got {v!r}")
            for c in comps:
                self._float(w, c)
        elif sftype == "SFTime":
            w.write_float64(float(v))
        elif sftype == "SFString":
            self._string(w, v)
        elif sftype == "SFURL":
            if isinstance(v, ODUrl):
                w.write(1, 1)
                w.write_checked(v.od_id, 10, "OD_ID")
            else:
                w.write(0, 1)
                self._string(w, v)
        elif sftype == "SFImage":
            if not isinstance(v, SFImage):
                raise EncodeError(f"{f.name}: SFImage value needed")
            w.write_checked(v.width, 12, "SFImage width")
            w.write_checked(v.height, 12, "SFImage height")
            w.write_checked(v.components - 1, 2, "SFImage numComponents - 1")
            if len(v.pixels) != v.width * v.height * v.components:
                raise EncodeError(f"{f.name}: SFImage needs {v.width * v.height * v.components} "
                                  f"pixel bytes, has {len(v.pixels)}")
            w.write_bytes(v.pixels)
        else:
            raise EncodeError(f"{f.name}: {sftype} values are not supported")

    def _string(self, w: BitWriter, v):
        if not isinstance(v, str):
            raise EncodeError(f"string expected, got {v!r}")
        b = v.encode("utf-8")
        nb = bitsize(len(b))
        if nb > 31:
            raise EncodeError("string too long")
        w.write(nb, 5)
        w.write(len(b), nb)
        w.write_bytes(b)


# ============================================================================================
# whole streams

def encode_stream(stream: BifsStream, *, use_names: bool | None = None, predictive: bool = False,
                  node_id_bits: int | None = None, gpac_compat: bool = False,
                  gpac_pad: bool = False, normal_policy: str = "refuse",
                  pmf_fields: dict | None = None, pmf_intra_mode: int | None = None,
                  collect_stats: bool = False, stats_out: list | None = None):
    """Encode ``stream`` with MP4Box's config choices (:func:`config_for_stream`).

    Returns ``(dsi, oti, aus)``: the BIFSConfig bytes, the objectTypeIndication (1 or 2) and
    one byte string per access unit.  ``use_names`` overrides every SceneReplace's useNames
    (MP4Box ``-def``).  With ``collect_stats`` the encoder's :class:`BifsStats` is appended to
    ``stats_out``."""
    predictive = predictive or pmf_fields is not None
    cfg = config_for_stream(stream, use_names=bool(use_names), predictive=predictive,
                            node_id_bits=node_id_bits)
    enc = BifsEncoder(cfg, gpac_compat=gpac_compat, gpac_pad=gpac_pad, predictive=predictive,
                      pmf_fields=pmf_fields, pmf_intra_mode=pmf_intra_mode,
                      normal_policy=normal_policy, collect_stats=collect_stats)
    aus = []
    for au in stream.access_units:
        if use_names is not None:
            cmds = [SceneReplace(c.root, c.routes, use_names) if isinstance(c, SceneReplace)
                    else c for c in au.commands]
            au = AccessUnit(au.time, cmds, au.is_rap)
        aus.append(enc.encode_au(au))
    if collect_stats and stats_out is not None:
        stats_out.append(enc.stats)
    return encode_bifs_config(cfg), cfg.version, aus


def decode_stream(dsi: bytes, oti: int, aus, *, timescale: int = 1000, gpac_compat: bool = False,
                  gpac_list_guard: bool = False,
                  max_depth: int = DEFAULT_MAX_DEPTH) -> BifsStream:
    """Decode a whole stream: ``aus`` is a list of ``(time, bytes)`` (or ``(time, bytes,
    is_rap)``) in decoding order."""
    cfg = decode_bifs_config(dsi, oti)
    dec = BifsDecoder(cfg, gpac_compat=gpac_compat, gpac_list_guard=gpac_list_guard,
                      max_depth=max_depth)
    out = BifsStream(cfg, timescale=timescale)
    for item in aus:
        t, data = item[0], item[1]
        au = dec.decode_au(data, t)
        if len(item) > 2:
            au.is_rap = bool(item[2])
        out.access_units.append(au)
    return out
