"""The BIFS command-frame encoder with MP4Box's choices (bifs.md §2-§5); overview in
:mod:`fbacodec.bifs.codec`."""

from __future__ import annotations

import numpy as np

from ..bits import BitWriter, bitsize
from ..errors import EncodeError
from . import quant as Q
from .coding import (COORD_NODES, DEFAULT_MAX_DEPTH, NCOMP, RAW_FLOAT_COMPS, _NORMAL_HELP,
                     _QP14_HELP, BifsStats, _check_quant_type, _in_ndt, _is_default, _is_local,
                     _ndt_versions, CodingState, EVENT_TYPES, node_def_of, proto_node_def,
                     script_node_def, proto_index_bits)
from .config import _command_nodes
from .script import SCRIPT_EVENTS
from .script_enc import ScriptTextWriter, script_body
from ..scene.model import IS, Proto, ProtoDelete, ProtoDeleteAll, ProtoField, ProtoInsert, XReplace
from .nodetables import FIELD_TYPE_CODES
from .nodetables import FieldDef, NodeDef, is_known_node, ndt_table, node_def
from ..scene.model import (AccessUnit, BifsConfig, FieldReplace, GlobalQuantizer, IndexedValueDelete,
                    IndexedValueInsert, IndexedValueReplace, MultipleIndexedReplace,
                    MultipleReplace, Node, NodeDelete, NodeDeleteEx, NodeInsert, NodeReplace,
                    ODUrl, Route, RouteDelete, RouteInsert, RouteReplace, SceneReplace, SFImage)

_FLT_MAX = 3.4028234663852886e38      # the float32 quantiser's largest range

__all__ = ["BifsEncoder"]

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
        self.s = CodingState(config, gpac_compat, max_depth, collect_stats)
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
        self.protos: dict[int, Proto] = {}      # PROTOs declared so far, by proto ID
        self._proto_stack: list[Proto] = []
        self._in_field_replace = False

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
        self._ahead = None               # the AU's nodes by ID, built when a buffer needs it
        self._au_cmds = cmds
        self._buffer_depth = 0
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
                        cmd = SceneReplace(cmd.root, list(cmd.routes) + extra, cmd.use_names,
                                           cmd.protos)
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
            # a command buffer may name a node DEF'd later in the AU (docs/bifs-nodes.md)
            node = self._ahead_nodes().get(nid) if self._buffer_depth else None
        if node is None:
            raise EncodeError(f"{what}: node ID {nid} is not defined in the stream so far")
        self._write_id(w, nid, what)
        return node

    def _ahead_nodes(self) -> dict:
        if self._ahead is None:
            self._ahead = {}
            for c in self._au_cmds:
                for n in _command_nodes(c):
                    if n.node_id is not None:
                        self._ahead.setdefault(n.node_id, n)
        return self._ahead

    def _write_id(self, w: BitWriter, nid: int, what: str):
        nb = self.config.node_id_bits
        if not 1 <= nid < (1 << nb):
            raise EncodeError(f"{what}: node ID {nid} does not fit nodeIDbits = {nb} "
                              f"(IDs 1..{(1 << nb) - 1})")
        w.write(nid - 1, nb)

    def _field_ref(self, w: BitWriter, node: Node, fname: str, mode: str) -> FieldDef:
        nd = node_def_of(node)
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

    def _list_read(self, w: BitWriter):
        # a list end flag / field index GPAC's end-of-AU guard may skip (§3.6): only outside
        # a QP scope (see fbacodec.bifs.codec)
        if self.s.active_qp is None:
            self._last_list_pos = w.pos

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
            self.protos = {}
            w.write(0, 6)
            s.use_names = bool(cmd.use_names)
            w.write(int(s.use_names), 1)
            self._proto_list(w, getattr(cmd, "protos", None) or [], 0)
            self._sfnode(w, cmd.root, "SFTopNode", 0)
            self._routes(w, cmd.routes)
        elif isinstance(cmd, NodeInsert):
            w.write(0, 2)
            w.write(0, 2)
            target = self._node_ref(w, cmd.target, "NodeInsert target")
            nd = node_def_of(target)
            if not nd.has_field("children"):
                raise EncodeError(f"NodeInsert into {target.type}, which has no children field "
                                  f"(use IndexedValueInsert)")
            self._pos_type(w, cmd.position, 8)
            self._sfnode(w, cmd.node, nd.field("children").ndt, 0)
        elif isinstance(cmd, (IndexedValueInsert, IndexedValueReplace)):
            # Insert (code 0) and Replace (code 2) of an indexed value share their syntax
            w.write(0 if isinstance(cmd, IndexedValueInsert) else 2, 2)
            w.write(2, 2)
            target = self._node_ref(w, cmd.node, f"{type(cmd).__name__} target")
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
            self.written.discard(cmd.node)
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
            # a Script's url replaced: MP4Box sends no declarations (docs/bifs-nodes.md)
            self._in_field_replace = f.type == "MFScript"
            try:
                self._field(w, target, f, cmd.value, 0)
            finally:
                self._in_field_replace = False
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
            nd = node_def_of(target)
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
            self.written.discard(cmd.node)
        elif isinstance(cmd, XReplace):
            w.write(0, 2)
            w.write(1, 2)
            w.write(7, 8)
            self._xreplace(w, cmd)
        elif isinstance(cmd, ProtoInsert):
            w.write(0, 2)
            w.write(1, 2)
            w.write(0, 8)
            self._proto_list(w, cmd.protos, 0)
        elif isinstance(cmd, ProtoDelete):
            w.write(0, 2)
            w.write(1, 2)
            w.write(1, 8)
            nb = self.config.proto_id_bits
            for pid in cmd.proto_ids:
                if nb == 0 or not 0 <= pid < (1 << nb):
                    raise EncodeError(f"ProtoDelete: PROTO ID {pid} does not fit protoIDbits = "
                                      f"{nb}")
            n = len(cmd.proto_ids)
            is_list = bitsize(n) + 5 > n            # bifs.md §2.3, GPAC's choice
            w.write(int(is_list), 1)
            if is_list:
                for pid in cmd.proto_ids:
                    w.write(1, 1)
                    w.write(pid, nb)
                w.write(0, 1)
            else:
                w.write(bitsize(n), 5)
                w.write(n, bitsize(n))
                for pid in cmd.proto_ids:
                    w.write(pid, nb)
        elif isinstance(cmd, ProtoDeleteAll):
            w.write(0, 2)
            w.write(1, 2)
            w.write(2, 8)
        else:
            raise EncodeError(f"cannot encode command {cmd!r}")

    def _xreplace(self, w: BitWriter, cmd: XReplace):
        """XReplace (extended update 7), the decoder's syntax (docs/bifs-nodes.md)."""
        target = self._node_ref(w, cmd.node, "XReplace target")
        f = self._field_ref(w, target, cmd.field, "IN")
        dynamic = cmd.index_node is not None
        indexed = dynamic or cmd.index is not None
        if not f.is_mf and (indexed or cmd.child_field is not None):
            raise EncodeError(f"XReplace: {target.type}.{f.name} is {f.type}, an index or child "
                              f"field needs an MF field")
        vnode, vf = target, f
        if f.is_mf:
            w.write(int(indexed), 1)
            if indexed:
                w.write(int(dynamic), 1)
                if dynamic:
                    n = self._node_ref(w, cmd.index_node, "XReplace index node")
                    self._field_ref(w, n, cmd.index_field, "DEF")
                else:
                    self._pos_type(w, cmd.index, 16)
            if f.type == "MFNode":
                w.write(int(cmd.child_field is not None), 1)
                if cmd.child_field is not None:
                    # the child that gives the field table: as the decoder resolves it
                    children = target.fields.get(f.name)
                    children = children if isinstance(children, list) else []
                    k = cmd.index if cmd.index is not None and cmd.index >= 0 else -1
                    child = children[k] if -len(children) <= k < len(children) else None
                    if not isinstance(child, Node):
                        raise EncodeError(f"XReplace: {target.type}.{f.name} has no child node "
                                          f"there, its field {cmd.child_field!r} cannot be coded")
                    vnode, vf = child, self._field_ref(w, child, cmd.child_field, "IN")
                    indexed = False
        w.write(int(cmd.from_node is not None), 1)
        if cmd.from_node is not None:
            n = self._node_ref(w, cmd.from_node, "XReplace source node")
            self._field_ref(w, n, cmd.from_field, "DEF")
        elif indexed:
            self._element(w, vnode, vf, cmd.value, 0)
        else:
            self._field(w, vnode, vf, cmd.value, 0)

    def _routes(self, w: BitWriter, routes):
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

    # -- PROTOs (bifs.md §2.6; docs/bifs-nodes.md) ---------------------------------------------
    def _proto_list(self, w: BitWriter, protos, depth: int):
        for p in protos:
            w.write(1, 1)
            self._proto(w, p, depth)
        w.write(0, 1)

    def _proto(self, w: BitWriter, p: Proto, depth: int):
        s = self.s
        nb = self.config.proto_id_bits
        if nb == 0 or not 0 <= p.proto_id < (1 << nb):
            raise EncodeError(f"PROTO {p.name}: ID {p.proto_id} does not fit protoIDbits = {nb}")
        w.write(p.proto_id, nb)
        if s.use_names:
            self._name(w, p.name)
        for pf in p.fields:
            w.write(1, 1)
            if pf.event not in EVENT_TYPES or pf.type not in FIELD_TYPE_CODES:
                raise EncodeError(f"PROTO {p.name}.{pf.name}: bad event/field type "
                                  f"{pf.event} {pf.type}")
            w.write(EVENT_TYPES.index(pf.event), 2)
            w.write(FIELD_TYPE_CODES[pf.type], 6)
            if s.use_names:
                self._name(w, pf.name)
            if pf.event in ("field", "exposedField"):
                self._proto_value(w, p, pf, pf.default, depth)
        w.write(0, 1)
        self.protos[p.proto_id] = p
        if p.extern_urls is not None:
            w.write(1, 1)
            self._proto_value(w, p, ProtoField("url", "MFURL", "field"), p.extern_urls, depth)
        else:
            w.write(0, 1)
            saved = s.nodes, self.written, self.protos
            # a PROTO body has its own DEF names and PROTO IDs
            s.nodes, self.written, self.protos = {}, set(), dict(self.protos)
            self._proto_stack.append(p)
            try:
                self._proto_list(w, p.protos, depth)
                body = list(p.body) or [None]        # an empty body is one NULL node
                for k, n in enumerate(body):
                    self._sfnode(w, n, "SFWorldNode", depth + 1)
                    w.write(int(k + 1 < len(body)), 1)
                self._routes(w, p.routes)
            finally:
                self._proto_stack.pop()
                s.nodes, self.written, self.protos = saved
        w.write(0, 1)                                # useQuant
        w.write(0, 1)                                # useAnim

    def _proto_value(self, w: BitWriter, p: Proto, pf: ProtoField, value, depth: int):
        fd = proto_node_def(Proto(p.proto_id, p.name, [pf])).fields[0]
        saved = self.s.active_qp
        self.s.active_qp = None                      # interface defaults are never quantised
        try:
            if value is None and fd.is_mf:
                value = []
            self._field(w, Node(p.name), fd, value, depth)
        finally:
            self.s.active_qp = saved

    def _node_fields_in_proto(self, w: BitWriter, node: Node, nd: NodeDef, depth: int):
        """§3.4 proto mode: ALL-indexed fields, IS bindings as interface field indices."""
        proto = self._proto_stack[-1]
        pbits = proto_index_bits(proto)
        names = [pf.name for pf in proto.fields]
        todo = []
        for f in nd.fields:
            if f.name not in node.fields:
                continue
            v = node.fields[f.name]
            if isinstance(v, IS):
                if v.field not in names:
                    raise EncodeError(f"{node.type}.{f.name} IS {v.field}: PROTO {proto.name} "
                                      f"has no such field")
                todo.append(f)
            elif f.def_ is not None and not _is_default(f, v,
                                                         signed_zero=not self.gpac_compat):
                todo.append(f)
        count = len(nd.fields)
        wbits = nd.index_bits("DEF")
        k = len(todo)
        if count > 0 and count < 1 + k * (1 + wbits):
            w.write(1, 1)
            present = {f.name for f in todo}
            for f in nd.fields:
                p = f.name in present
                w.write(int(p), 1)
                if p:
                    v = node.fields[f.name]
                    w.write(int(isinstance(v, IS)), 1)
                    if isinstance(v, IS):
                        w.write(names.index(v.field), pbits)
                    else:
                        self._field(w, node, f, v, depth)
            return
        w.write(0, 1)
        for f in todo:
            w.write(0, 1)
            v = node.fields[f.name]
            w.write(int(isinstance(v, IS)), 1)
            if isinstance(v, IS):
                w.write(f.all, nd.index_bits("ALL"))
                w.write(names.index(v.field), pbits)
            else:
                w.write(f.def_, wbits)
                self._field(w, node, f, v, depth)
        w.write(1, 1)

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
        if node.proto is None and not is_known_node(node.type):
            raise EncodeError(f"unknown node type {node.type!r}")
        if node.node_id is not None and node.node_id in self.written:
            if s.nodes.get(node.node_id) is not node:
                raise EncodeError(f"node ID {node.node_id} is used by two different nodes "
                                  f"({s.nodes.get(node.node_id)!r} and {node!r})")
            if node.proto is None and not _in_ndt(node.type, ndt):
                raise EncodeError(f"USE of {node.type} where {ndt} is expected")
            self._set_node_key(node.type)
            w.write(1, 1)
            self._write_id(w, node.node_id, "USE")
            s._qp14_use(node)
            return
        if node.proto is not None:
            self._proto_instance(w, node, ndt, depth)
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
        self._def(w, node)
        if node.type == "Script":
            self._script_node_fields(w, node, depth)
            return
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

    def _def(self, w: BitWriter, node: Node) -> None:
        """isReused = 0 was written: the DEF flag, and for a DEF'd node its ID (and name under
        useNames, GPAC's ``N<id-1>`` when it has none); the node is then known by its ID."""
        s = self.s
        if node.node_id is None:
            w.write(0, 1)
            return
        w.write(1, 1)
        self._write_id(w, node.node_id, f"DEF {node.type}")
        if s.use_names:
            self._name(w, node.name if node.name is not None else f"N{node.node_id - 1}")
        self.written.add(node.node_id)
        s.nodes[node.node_id] = node

    def _proto_instance(self, w: BitWriter, node: Node, ndt: str, depth: int):
        """A PROTO instance: the v1 escape, v2 code 1 (PROTO), the protoID, then its DEF and
        interface fields like a node's."""
        proto = node.proto
        if self.protos.get(proto.proto_id) is not proto:
            raise EncodeError(f"instance of PROTO {proto.name}, which is not declared before")
        self._set_node_key(proto.name)
        w.write(0, 1)
        w.write(0, ndt_table(ndt, 1)[0])
        w.write(1, ndt_table(ndt, 2)[0])
        w.write(proto.proto_id, self.config.proto_id_bits)
        self._def(w, node)
        self._node_fields(w, node, proto_node_def(proto), depth)

    # -- Script (docs/bifs-nodes.md, "Script"; fbacodec.bifs.script_enc) ------------------------
    def _script_node_fields(self, w: BitWriter, node: Node, depth: int):
        """A Script's fields: MP4Box codes a mask over the three static fields (url,
        directOutput, mustEvaluate; its list form is never shorter) and always codes url, an
        empty one as one empty SFScript.  The declared fields travel inside the SFScript."""
        base = node_def("Script")
        declared = {pf.name for pf in node.script_fields or ()}
        for k in node.fields:
            if not base.has_field(k) and k not in declared:
                raise EncodeError(f"{_script_name(node)} has no field {k!r}")
        proto = self._proto_stack[-1] if self._proto_stack else None
        w.write(1, 1)                                       # isMask
        for f in base.def_fields:
            v = node.fields.get(f.name)
            present = f.name == "url" or (f.name in node.fields and (
                isinstance(v, IS) or not _is_default(f, v, signed_zero=not self.gpac_compat)))
            w.write(int(present), 1)
            if not present:
                continue
            if proto is not None:
                w.write(int(isinstance(v, IS)), 1)
                if isinstance(v, IS):
                    w.write(self._is_index(proto, node, f.name, v), proto_index_bits(proto))
                    continue
            elif isinstance(v, IS):
                raise EncodeError(f"{_script_name(node)}.{f.name} IS {v.field} outside a PROTO")
            if f.name == "url":
                v = list(v) if isinstance(v, (list, tuple)) else ([] if v is None else [v])
                self._field(w, node, f, v or [""], depth)
            else:
                self._field(w, node, f, v, depth)

    def _is_index(self, proto: Proto, node: Node, fname: str, v: IS) -> int:
        names = [pf.name for pf in proto.fields]
        if v.field not in names:
            raise EncodeError(f"{_script_name(node)}.{fname} IS {v.field}: PROTO {proto.name} "
                              f"has no such field")
        return names.index(v.field)

    def _sfscript(self, w: BitWriter, node: Node, text, depth: int):
        """One SFScript: the Script's field declarations (list form unless the count form is
        shorter, as MP4Box chooses; none in a field replacement), a reserved 1 bit, then the
        functions of its JavaScript (:class:`~fbacodec.bifs.script_enc.ScriptTextWriter`)."""
        where = _script_name(node)
        if node.type != "Script" or node.proto is not None:
            raise EncodeError(f"an SFScript value in a {node.type} node")
        if not isinstance(text, str):
            raise EncodeError(f"{where}.url: a script text is needed, not {text!r}")
        decls = [] if self._in_field_replace else list(node.script_fields or ())
        names: list[str] = []
        n = len(decls)
        use_list = not n + 1 > 4 + bitsize(n)
        w.write(int(use_list), 1)
        if not use_list:
            w.write(bitsize(n), 4)
            w.write(n, bitsize(n))
        proto = self._proto_stack[-1] if self._proto_stack else None
        nd = script_node_def(node) if decls else None
        for pf in decls:
            if use_list:
                w.write(0, 1)
            if pf.event not in SCRIPT_EVENTS or pf.type not in FIELD_TYPE_CODES or \
                    pf.type in ("SFScript", "MFScript"):
                raise EncodeError(f"{where}: declaration {pf.event} {pf.type} {pf.name} "
                                  f"cannot be coded")
            w.write(SCRIPT_EVENTS.index(pf.event), 2)
            w.write(FIELD_TYPE_CODES[pf.type], 6)
            self._name(w, pf.name)
            names.append(pf.name)
            v = node.fields.get(pf.name)
            if proto is not None:
                w.write(int(isinstance(v, IS)), 1)
                if isinstance(v, IS):
                    w.write(self._is_index(proto, node, pf.name, v), proto_index_bits(proto))
                    continue
            elif isinstance(v, IS):
                raise EncodeError(f"{where}.{pf.name} IS {v.field} outside a PROTO")
            if pf.event == "field":
                w.write(1, 1)                    # hasInitialValue: MP4Box always sends one
                value = v if pf.name in node.fields else pf.default
                self._field(w, node, nd.field(pf.name), value, depth)
            elif pf.name in node.fields:
                raise EncodeError(f"{where}.{pf.name} is an {pf.event}: it has no value")
        if use_list:
            w.write(1, 1)
        w.write(1, 1)                            # reserved
        ScriptTextWriter(w, self._name, names, where=where, line=getattr(text, "line", None),
                         leak_emulated_bits=self.gpac_compat).functions(script_body(text))

    def _node_fields(self, w: BitWriter, node: Node, nd: NodeDef, depth: int):
        if self._proto_stack:
            self._node_fields_in_proto(w, node, nd, depth)
            return
        def_fields = nd.def_fields
        names = nd.field_names
        for k in node.fields:
            if k not in names:
                raise EncodeError(f"{node.type} has no field {k!r}")
        todo = [f for f in def_fields
                if f.name in node.fields
                and not _is_default(f, node.fields[f.name], signed_zero=not self.gpac_compat)]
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
            self._list_read(w)
            w.write(0, 1)
            self._list_read(w)
            w.write(f.def_, wbits)
            self._field(w, node, f, node.fields[f.name], depth)
        self._list_read(w)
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
            self._list_read(w)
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
            block = not is_node and not is_list and self._mf_block(w, f, values)
            for el in (() if block else values):
                if is_list:
                    self._list_read(w)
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
                self._list_read(w)
                w.write(1, 1)
        finally:
            if is_node:
                s.active_qp = saved_qp
        s._qp14_set_length(n)

    def _mf_block(self, w: BitWriter, f: FieldDef, values) -> bool:
        """Write the values of a non-node MF field as one block, when every element has one
        fixed width (raw int32 / float32 components without efficient floats, or linearly
        quantised components): one numpy conversion and quantisation over the whole field
        (``quantize_array``, float32-exact like :func:`~fbacodec.bifs.quant.quantize`) and
        one bit-packing pass.  The decoder's ``_mf_block`` is the other side.  Returns False,
        having written nothing, for anything else (normals, rotations, efficient floats,
        strings, values that are not plain numbers of the right shape, NaN, a value out of
        range, an invalid QP): the per-value path codes it and reports any error."""
        s = self.s
        sftype = f.sftype
        layout = s._block_layout(f)
        if layout is None:
            return False
        ncomp, qi = layout
        if qi is not None:
            cat, nbits, bmin, bmax, offset = qi
        is_int = sftype == "SFInt32"
        try:
            a = np.asarray(values) if is_int else np.asarray(values, dtype=np.float64)
        except (TypeError, ValueError, OverflowError):
            return False
        if a.shape != ((len(values),) if ncomp == 1 else (len(values), ncomp)):
            return False
        if is_int:
            if a.dtype.kind not in "iu":           # floats, strings, objects: per value
                return False
            if qi is None:
                if a.min() < -(1 << 31) or a.max() >= (1 << 32):
                    return False
                w.write_bytes((a.astype(np.int64) & 0xFFFFFFFF).astype(">u4").tobytes())
            else:
                codes = a.astype(np.int64) - int(offset)
                if not self.gpac_compat and (codes.min() < 0 or codes.max() >> nbits):
                    return False                  # the per-value path names the value
                w.write_codes(codes, nbits)
        else:
            with np.errstate(over="ignore", invalid="ignore"):
                v32 = a.astype(np.float32)
            if qi is None:
                if not np.isfinite(v32).all():    # NaN, infinities, beyond FLT_MAX
                    return False
                w.write_bytes(v32.astype(">f4").tobytes())
            else:
                lo = np.asarray(bmin, dtype=np.float32)
                hi = np.asarray(bmax, dtype=np.float32)
                with np.errstate(over="ignore", invalid="ignore"):
                    span = hi - lo
                if np.isnan(a).any() or not (np.isfinite(span).all() and (span > 0).all()):
                    return False
                w.write_codes(Q.quantize_array(v32, lo, hi, nbits), nbits)
        if s.stats is not None:
            total = len(values) * ncomp * (32 if qi is None else nbits)
            if qi is None:
                s.stats.raw_bits += total
            else:
                s.stats.quantised_bits += total
        return True

    def _try_pmf(self, w: BitWriter, node: Node, f: FieldDef, values) -> bool:
        from . import predictive as P
        s = self.s
        if self.pmf_fields is not None:
            params = self.pmf_fields.get((node.node_id, f.name))
            if params is None:
                return False
            ctx = P.context_for(s, f)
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

    def _command_buffer(self, w: BitWriter, node: Node, f: FieldDef, commands, depth: int):
        """SFCommandBuffer: the commands as a command frame of their own (moreCommands bits,
        zero-padded to a byte), then nbBits u(5) = bitsize(length), length u(nbBits), the
        bytes.  Coded with the stream's state (node IDs, USE), under the global QP only."""
        if not isinstance(commands, (list, tuple)):
            raise EncodeError(f"{node.type}.{f.name}: a command buffer is a list of commands, "
                              f"not {commands!r}")
        s = self.s
        sub = BitWriter()
        saved = s.active_qp, s._acc, self._last_list_pos
        s.active_qp, s._acc = s.global_qp, None
        self._buffer_depth += 1
        try:
            for k, cmd in enumerate(commands):
                self._command(sub, cmd)
                sub.write(int(k + 1 < len(commands)), 1)
        finally:
            self._buffer_depth -= 1
            s.active_qp, s._acc, self._last_list_pos = saved
        _counted_bytes(w, sub.getvalue())

    def _sf(self, w: BitWriter, node: Node, f: FieldDef, sftype: str, value, depth: int):
        if sftype == "SFNode":
            self._sfnode(w, value, f.ndt, depth + 1)
            return
        if sftype == "SFCommandBuffer":
            self._command_buffer(w, node, f, value, depth)
            return
        if sftype == "SFScript":
            self._sfscript(w, node, value, depth)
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
        if not 0 <= nbits <= 32:
            raise EncodeError(f"{where}: the active QP asks for {nbits}-bit quantisation "
                              f"(0..32 allowed)")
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
        if any(not float(bmax[c]) - float(bmin[c]) <= _FLT_MAX for c in range(n)):
            # the QP's default bounds (+-FLT_MAX) span more than a float32: no step exists
            raise EncodeError(
                f"{where}: the quantisation range [{bmin}, {bmax}] is too wide to quantise "
                f"with {nbits} bits (give the QP finite {Q.QP_FLAGS[cat][0]} bounds)")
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
        _counted_bytes(w, v.encode("utf-8"), "string")


def _script_name(node: Node) -> str:
    if node.node_id is None:
        return "Script"
    return f"Script {node.name}" if node.name else f"Script (node ID {node.node_id})"


def _proto_bits(proto: Proto) -> int:
    return bitsize(len(proto.fields) - 1) if proto.fields else 0


def _counted_bytes(w: BitWriter, data: bytes, what: str = "SFCommandBuffer") -> None:
    """SFString and SFCommandBuffer bytes: nbBits u(5), length u(nbBits), the bytes (the
    decoder's ``_counted_bytes`` is the other side)."""
    nb = bitsize(len(data))
    if nb > 31:
        raise EncodeError(f"{what} too long ({len(data)} bytes)")
    w.write(nb, 5)
    w.write(len(data), nb)
    w.write_bytes(data)
