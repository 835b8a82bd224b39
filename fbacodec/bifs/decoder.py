"""The BIFS command-frame decoder (bifs.md §2-§4); overview and limits in
:mod:`fbacodec.bifs.codec`."""

from __future__ import annotations

import numpy as np

from ..bits import BitReader
import warnings

from ..errors import BitstreamError, FormatWarning, UnsupportedError
from . import quant as Q
from .coding import (COORD_NODES, DEFAULT_MAX_DEPTH, MAX_VERSION, MAX_ZERO_WIDTH_ELEMENTS, NCOMP,
                     RAW_FLOAT_COMPS, _GUARD_ZEROS, _QP14_HELP, BifsStats, _check_quant_type,
                     _in_ndt, _is_local, CodingState, EVENT_TYPES, field_type_name,
                     node_def_of, proto_node_def, proto_index_bits, script_node_def)
from .script import SCRIPT_EVENTS, ScriptTextReader, empty_default_text
from .nodetables import parse_default as nt_parse_default
from .nodetables import FieldDef, NodeDef, is_known_node, ndt_table, node_def, node_from_code
from ..scene.model import (AccessUnit, BifsConfig, FieldReplace, GlobalQuantizer, IndexedValueDelete,
                    IndexedValueInsert, IndexedValueReplace, MultipleIndexedReplace,
                    MultipleReplace, Node, NodeDelete, NodeDeleteEx, NodeInsert, NodeReplace,
                    ODUrl, Route, RouteDelete, RouteInsert, RouteReplace, SceneReplace, SFImage,
                    IS, Proto, ProtoDelete, ProtoDeleteAll, ProtoField, ProtoInsert, XReplace)

__all__ = ["BifsDecoder"]

# ============================================================================================
# decoder

class BifsDecoder:
    """Decodes BIFS command frames (access units) of one stream with config ``config``."""

    def __init__(self, config: BifsConfig, *, gpac_compat: bool = False,
                 gpac_list_guard: bool | None = None, max_depth: int = DEFAULT_MAX_DEPTH,
                 collect_stats: bool = False):
        self.s = CodingState(config, gpac_compat, max_depth, collect_stats)
        self.config = config
        self.gpac_compat = gpac_compat
        self.gpac_list_guard = gpac_compat if gpac_list_guard is None else gpac_list_guard
        self._r: BitReader | None = None
        self._nbytes = 0
        self.protos: dict[int, Proto] = {}      # PROTOs declared so far, by proto ID
        self._proto_stack: list[Proto] = []     # the PROTO whose body is being decoded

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
        s._begin_au(8 * len(data))
        au = AccessUnit(time=time)
        self._pending_buffers = []
        try:
            while True:
                s._push("commands", "(command frame)", r.pos)
                au.commands.extend(self._command(r))
                more = r.read_bit("moreCommands")
                s._pop(r.pos)
                if not more:
                    break
            self._flush_command_buffers(time)
        except RecursionError:
            raise r.error("nesting too deep for the Python stack") from None
        payload = min(r.pos, 8 * len(data))
        s._end_au(8 * len(data), payload)
        return au

    # -- SFCommandBuffer (Conditional.buffer, InputSensor.buffer), docs/bifs-nodes.md ------------
    def _command_buffer(self, r: BitReader, node: Node, f: FieldDef) -> list:
        """nbBits u(5), length u(nbBits), length bytes holding a command frame.  The bytes are
        decoded when the access unit is complete (GPAC's memory decoder does the same), so a
        buffer may name nodes and routes DEF'd after it in the AU ("non-linear parsing")."""
        data = _counted_bytes(r, "SFCommandBuffer")
        n = len(data)
        commands: list = []
        if n:
            # decoded later with the DEF names in scope here (a PROTO body has its own)
            self._pending_buffers.append((commands, data, f"{node.type}.{f.name}",
                                          self.s.nodes))
        return commands

    def _flush_command_buffers(self, time: int):
        s = self.s
        while self._pending_buffers:
            commands, data, where, scope = self._pending_buffers.pop(0)
            r = BitReader(data, what=f"{where} (command buffer in AU @{time})")
            saved = s.active_qp, s._acc, s.nodes
            s.active_qp, s._acc, s.nodes = s.global_qp, None, scope
            nbytes, self._nbytes = self._nbytes, len(data)
            try:
                while True:
                    commands.extend(self._command(r))
                    if not r.read_bit("moreCommands"):
                        break
            except BitstreamError as e:
                if not self.gpac_list_guard:
                    raise
                # GPAC's end-of-AU list guard (§3.6) acts inside buffers too and then fails
                # on buffers whose last list ends in their last byte; its dump shows them
                # empty (suite: bifs-media-imagetexture-url-change): so does gpac_compat
                commands.clear()
                warnings.warn(f"{where}: GPAC's decoder cannot read this command buffer "
                              f"({e}); left empty as GPAC does (decode without gpac_compat "
                              f"to read it)", FormatWarning, stacklevel=3)
            finally:
                s.active_qp, s._acc, s.nodes = saved
                self._nbytes = nbytes

    # GPAC's gf_bs_available() == 0 (§3.6): the last byte has been fetched
    def _gpac_exhausted(self, r: BitReader) -> bool:
        # GPAC's gf_bs_available() == 0 (the last byte has been fetched) while no QP is active:
        # the QP condition is empirical (module docstring of fbacodec.bifs.codec)
        return (r.pos + 7) // 8 >= self._nbytes and self.s.active_qp is None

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
        nd = node_def_of(node)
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
        pos = r.pos
        ctype = r.read(2, "commandType")
        if ctype == 3:
            return [self._scene_replace(r)]
        sub = r.read(2, "command subtype")
        if ctype == 0:
            if sub == 0:
                target = self._node_ref(r, "NodeInsert target")
                nd = node_def_of(target)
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
                return [self._indexed_value(r, pos, IndexedValueInsert)]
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
            return [self._indexed_value(r, pos, IndexedValueReplace)]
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
        if ext == 0:
            # ProtoListInsert: the scene's PROTO list syntax (bifs.md §2.3); the PROTOs join
            # those already declared (their IDs resolve instances in later commands)
            return [ProtoInsert(self._proto_list(r, 0))]
        if ext == 1:
            ids = []
            if r.read_bit("ProtoDelete isList"):
                while r.read_bit("ProtoDelete more"):
                    ids.append(r.read(self.config.proto_id_bits, "protoID"))
            else:
                nb = r.read(5, "ProtoDelete count bits")
                cpos = r.pos
                count = r.read(nb, "ProtoDelete count")
                self._check_count(r, count, self.config.proto_id_bits, cpos)
                ids = [r.read(self.config.proto_id_bits, "protoID") for _ in range(count)]
            for pid in ids:
                self.protos.pop(pid, None)
            return [ProtoDelete(ids)]
        if ext == 2:
            self.protos = {}
            return [ProtoDeleteAll()]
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
            values = self._node_fields(r, target, node_def_of(target), 0, store=False)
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
            return [self._xreplace(r, pos)]
        raise r.error(f"unknown extended update type {ext}", pos=pos, expected="0..7", found=ext)

    def _xreplace(self, r: BitReader, pos: int) -> XReplace:
        """XReplace (extended update 7; docs/bifs-nodes.md): target node and IN field; for an
        MF field a hasIndex bit, then a dynamic-index bit with either a node and DEF field
        (the index is that field's value) or a position type; for an MFNode field a
        hasChildField bit and an IN field of the child; then hasFromField, and either a node
        and DEF field whose value is copied, or the value itself."""
        target = self._node_ref(r, "XReplace target")
        f = self._field_ref(r, target, "IN")
        cmd = XReplace(target.node_id, f.name)
        indexed = False
        value_node, value_f = target, f
        if f.is_mf:
            if r.read_bit("XReplace hasIndex"):
                indexed = True
                if r.read_bit("XReplace isDynamicIndex"):
                    n = self._node_ref(r, "XReplace index node")
                    cmd.index_node = n.node_id
                    cmd.index_field = self._field_ref(r, n, "DEF").name
                else:
                    cmd.index = self._pos_type(r, 16)
            if f.type == "MFNode" and r.read_bit("XReplace hasChildField"):
                # the child's field table is needed (XReplace.child: GPAC's rule)
                child = cmd.child(target)
                if child is None:
                    k = cmd.index if cmd.index is not None and cmd.index >= 0 else -1
                    raise r.error(f"XReplace: {target.type}.{f.name} has no child "
                                  f"{'at ' + str(k) if k >= 0 else '(it is empty)'}, its field "
                                  f"cannot be resolved", pos=pos)
                value_node, value_f = child, self._field_ref(r, child, "IN")
                cmd.child_field = value_f.name
                indexed = False
        if r.read_bit("XReplace hasFromField"):
            n = self._node_ref(r, "XReplace source node")
            cmd.from_node = n.node_id
            cmd.from_field = self._field_ref(r, n, "DEF").name
        elif indexed:
            cmd.value = self._element(r, value_node, value_f, 0)
        else:
            cmd.value = self._field(r, value_node, value_f, 0)
        return cmd

    def _scene_replace(self, r: BitReader) -> SceneReplace:
        s = self.s
        s.nodes.clear()
        r.read(6, "reserved")
        s.use_names = bool(r.read_bit("useNames"))
        self.protos = {}
        protos = self._proto_list(r, 0)
        root = self._sfnode(r, "SFTopNode", 0)
        routes = self._routes(r)
        return SceneReplace(root, routes, s.use_names, protos)

    # -- PROTOs (bifs.md §2.6; docs/bifs-nodes.md) ---------------------------------------------
    def _proto_list(self, r: BitReader, depth: int) -> list:
        protos = []
        while r.read_bit("moreProtos"):
            protos.append(self._proto(r, depth))
        return protos

    def _proto(self, r: BitReader, depth: int) -> Proto:
        s = self.s
        pos = r.pos
        if self.config.proto_id_bits == 0:
            raise r.error("a PROTO in a stream whose BIFSConfig has protoIDbits = 0", pos=pos)
        pid = r.read(self.config.proto_id_bits, "protoID")
        # GPAC's dumps call the PROTO of (coded) ID k "Proto<k-1>"
        name = self._name(r) if s.use_names else f"Proto{pid - 1}"
        proto = Proto(pid, name)
        while r.read_bit("moreFields"):
            ev = EVENT_TYPES[r.read(2, "eventType")]
            tpos = r.pos
            code = r.read(6, "fieldType")
            ftype = field_type_name(code)
            if ftype is None:
                raise r.error(f"PROTO {name}: unknown field type code {code}", pos=tpos,
                              found=code)
            fname = self._name(r) if s.use_names else f"_field{len(proto.fields)}"
            pf = ProtoField(fname, ftype, ev)
            if ev in ("field", "exposedField"):
                pf.default = self._proto_value(r, proto, pf, depth)
            proto.fields.append(pf)
        self.protos[pid] = proto
        if r.read_bit("isExternProto"):
            proto.extern_urls = self._proto_value(r, proto, ProtoField("url", "MFURL", "field"),
                                                  depth)
        else:
            saved = s.nodes, self.protos
            # a PROTO body has its own DEF names and PROTO IDs
            s.nodes, self.protos = {}, dict(self.protos)
            self._proto_stack.append(proto)
            try:
                proto.protos = self._proto_list(r, depth)
                while True:
                    n = self._sfnode(r, "SFWorldNode", depth + 1)
                    if n is not None:
                        proto.body.append(n)
                    if not r.read_bit("moreNodes"):
                        break
                proto.routes = self._routes(r)
            finally:
                self._proto_stack.pop()
                s.nodes, self.protos = saved
        qpos = r.pos
        use_quant = r.read_bit("useQuant")
        use_anim = r.read_bit("useAnim")
        if use_quant or use_anim:
            raise UnsupportedError(f"PROTO {name}: interface quantisation/animation info is not "
                                   f"supported", qpos, what=r.what)
        return proto

    def _proto_value(self, r: BitReader, proto: Proto, pf: ProtoField, depth: int):
        """A PROTO interface default (never quantised)."""
        fd = proto_node_def(Proto(proto.proto_id, proto.name, [pf])).fields[0]
        saved = self.s.active_qp
        self.s.active_qp = None
        try:
            return self._field(r, Node(proto.name), fd, depth)
        finally:
            self.s.active_qp = saved

    def _routes(self, r: BitReader) -> list:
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
                self._check_count(r, count, 1 + 2 * max(1, self.config.node_id_bits), cpos)
                routes = [self._route(r) for _ in range(count)]
        if self.gpac_compat and len(routes) > 1:
            # GPAC's scene graph keeps one route per (source, destination) pair: a repeated
            # unnamed ROUTE is the same route (suite: bifs-timeline-mediacontrol-video codes
            # FASTF.isActive TO SC.set_ff twice, MP4Box's decode lists it once)
            seen, kept = set(), []
            for rt in routes:
                key = (rt.out_node, rt.out_field, rt.in_node, rt.in_field)
                if key in seen and rt.route_id is None:
                    continue
                seen.add(key)
                kept.append(rt)
            routes = kept
        return routes

    def _indexed_value(self, r: BitReader, pos: int, cls):
        """IndexedValueInsert / IndexedValueReplace (same syntax): node, MF field, position,
        one element."""
        target = self._node_ref(r, f"{cls.__name__} target")
        f = self._mf_field_ref(r, target, pos)
        position = self._pos_type(r, 16)
        value = self._element(r, target, f, 0)
        return cls(target.node_id, f.name, value, position)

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
                          f"{r.remaining()} left", pos=pos,
                          expected=f"count <= {r.remaining() // min_bits}", found=count)

    # -- nodes ---------------------------------------------------------------------------------
    def _sfnode(self, r: BitReader, ndt: str, depth: int) -> Node | None:
        s = self.s
        if depth > s.max_depth:
            raise r.error(f"nodes nested deeper than {s.max_depth}")
        start = r.pos
        s._push("nodes", "(node)", start)
        try:
            node = self._sfnode_body(r, ndt, depth, start)
        finally:
            if s._acc is not None:
                s._pop(r.pos)
        if s.stats is not None and node is not None:
            s.stats.node_spans.append((s.stats.access_units, node.type, start, r.pos))
        return node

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
            if node.proto is None and not _in_ndt(node.type, ndt):
                raise r.error(f"USE of {node.type} (ID {node.node_id}) where {ndt} is expected",
                              pos=start)
            self._set_node_key(node.type)
            s._qp14_use(node)
            return node
        version = 1
        if self.gpac_list_guard:
            # GPAC's node decoder returns NULL, reading nothing more, when the v1 node type
            # has more bits than the bytes it has not fetched yet (field_decode.c; it is meant
            # for a scene of PROTOs only): inside the AU's last byte every new node is NULL
            # (suite: bifs-all AU 1800, "REPLACE N6.lineProps BY NULL"; fba_body AU 2)
            bits, _ = ndt_table(ndt, 1)
            if bits > 8 * (self._nbytes - (r.pos + 7) // 8):
                self._set_node_key("NULL")
                return None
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
            return self._proto_instance(r, depth, start)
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

    def _proto_instance(self, r: BitReader, depth: int, start: int) -> Node:
        s = self.s
        pid = r.read(self.config.proto_id_bits, "protoID")
        proto = self.protos.get(pid)
        if proto is None:
            raise r.error(f"instance of undeclared PROTO ID {pid}", pos=start)
        node = Node(proto.name, proto=proto)
        self._set_node_key(proto.name)
        if r.read_bit("isDEF"):
            node.node_id = r.read(self.config.node_id_bits, "DEF node ID") + 1
            if s.use_names:
                node.name = self._name(r)
            s.nodes[node.node_id] = node
        self._node_fields(r, node, proto_node_def(proto), depth, store=True)
        return node

    def _node_fields_in_proto(self, r: BitReader, node: Node, nd: NodeDef, depth: int,
                              values: dict) -> dict:
        """§3.4 proto mode: fields by ALL index, each possibly IS-bound to an interface field."""
        proto = self._proto_stack[-1]
        pbits = proto_index_bits(proto)

        def interface(pos):
            k = r.read(pbits, "IS interface field")
            if k >= len(proto.fields):
                raise r.error(f"IS of interface field {k}; PROTO {proto.name} has "
                              f"{len(proto.fields)}", pos=pos)
            return IS(proto.fields[k].name)

        if r.read_bit("isMask"):
            for f in nd.fields:
                if r.read_bit(f"mask bit {f.name}"):
                    if r.read_bit("isIS"):
                        values[f.name] = interface(r.pos)
                    else:
                        values[f.name] = self._field(r, node, f, depth)
            return values
        def_fields = nd.def_fields
        while True:
            if r.read_bit("node list endFlag"):
                break
            pos = r.pos
            if r.read_bit("isIS"):
                idx = r.read(nd.index_bits("ALL"), "ALL field index")
                if idx >= len(nd.fields):
                    raise r.error(f"{node.type} has no field {idx}", pos=pos)
                values[nd.fields[idx].name] = interface(r.pos)
            else:
                idx = r.read(nd.index_bits("DEF"), "DEF field index")
                if idx >= len(def_fields):
                    raise r.error(f"{node.type} has no DEF field {idx}", pos=pos)
                f = def_fields[idx]
                values[f.name] = self._field(r, node, f, depth)
        return values

    def _node_fields(self, r: BitReader, node: Node, nd: NodeDef, depth: int, *,
                     store: bool) -> dict:
        values = node.fields if store else {}
        if self._proto_stack and store:
            return self._node_fields_in_proto(r, node, nd, depth, values)
        def_fields = nd.def_fields
        if r.read_bit("isMask"):
            for f in def_fields:
                if r.read_bit(f"mask bit {f.name}"):
                    values[f.name] = self._field(r, node, f, depth)
            return values
        # GPAC reads a node's field list to its end flag even inside the AU's last byte (suite:
        # bifs-media-imagetexture-no-od, -sound-spatialize; docs/bifs-nodes.md): no guard here
        w = nd.index_bits("DEF")
        while True:
            if r.read_bit("node list endFlag"):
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
        st = s.stats
        if st is not None and f.sftype != "SFNode":
            q0, r0 = st.quantised_bits, st.raw_bits
        s._push("fields", (node.type, f.name), r.pos)
        try:
            if not f.is_mf:
                value = self._sf(r, node, f, f.type, depth)
            else:
                value = self._mf(r, node, f, depth)
        finally:
            if s._acc is not None:
                s._pop(r.pos)
        if st is not None and f.sftype != "SFNode":
            acc = st.field_coding.setdefault((node.type, f.name), [0, 0])
            acc[0] += st.quantised_bits - q0
            acc[1] += st.raw_bits - r0
        return value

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
        if count and not is_node:
            block = self._mf_block(r, f, count)
            if block is not None:
                s._qp14_set_length(len(block))
                return block
        try:
            i = 0
            while True:
                if count is None:
                    # the end-of-AU guard (§3.6) acts on lists of values only: an MFNode
                    # list's end flag is read as any other bit (docs/bifs-nodes.md)
                    if not (guard and not is_node and self._gpac_exhausted(r)):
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

    def _mf_block(self, r: BitReader, f: FieldDef, count: int):
        """The ``count`` values of a non-node MF field whose elements have one fixed width (raw
        int32 / float32 components without efficient floats, or linearly quantised components)
        read as one block: numpy unpacks every code at once and the quantiser runs on whole
        arrays (``dequantize_array``, float32-exact like the per-value path).  None for anything
        else (normals, rotations, efficient floats, strings, a field that runs past the data, an
        invalid QP): the per-value path reads it and reports any error."""
        s = self.s
        sftype = f.sftype
        layout = s._block_layout(f)
        if layout is None:
            return None
        ncomp, qi = layout
        if qi is None:
            nbits = 32
        else:
            cat, nbits, bmin, bmax, offset = qi
        total = count * ncomp * nbits
        if total > r.end - r.pos:
            return None
        bits = r.bits[r.pos:r.pos + total]
        r.pos += total
        if s.stats is not None:
            if qi is None:
                s.stats.raw_bits += total
            else:
                s.stats.quantised_bits += total
        if qi is None:
            raw = bits.tobytes()
            if sftype == "SFInt32":
                return np.frombuffer(raw, dtype=">i4").tolist()
            vals = np.frombuffer(raw, dtype=">f4").astype(np.float64).tolist()
            if ncomp == 1:
                return vals
            return list(zip(*[iter(vals)] * ncomp))
        unpacked = np.frombuffer(bits.unpack(), dtype=np.uint8).reshape(-1, nbits)
        weights = np.left_shift(np.int64(1), np.arange(nbits - 1, -1, -1, dtype=np.int64))
        codes = (unpacked.astype(np.int64) @ weights).reshape(count, ncomp)
        if cat in (13, 14):
            return (codes[:, 0] + offset).tolist()
        cols = [Q.dequantize_array(codes[:, c], bmin[c], bmax[c], nbits).astype(np.float64)
                for c in range(ncomp)]
        if sftype == "SFFloat":
            return cols[0].tolist()
        return list(zip(*(c.tolist() for c in cols)))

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
            cat, nbits = qi[0], max(0, qi[1])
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
        st = self.s.stats
        if st is None:
            return predictive.decode_field(self, r, node, f, pos)
        q0 = st.quantised_bits
        info: dict = {}
        values = predictive.decode_field(self, r, node, f, pos, info=info)
        st.predictive_quantised_bits += st.quantised_bits - q0
        d = st.predictive_fields.setdefault((node.type, f.name), {
            "fields": 0, "values": 0, "bits": 0, "intra_modes": {}})
        d["fields"] += 1
        d["values"] += len(values)
        d["bits"] += r.pos - pos
        mode = str(info["intra_mode"])
        d["intra_modes"][mode] = d["intra_modes"].get(mode, 0) + 1
        return values

    def _sf(self, r: BitReader, node: Node, f: FieldDef, sftype: str, depth: int):
        if sftype == "SFNode":
            return self._sfnode(r, f.ndt, depth + 1)
        if sftype == "SFCommandBuffer":
            return self._command_buffer(r, node, f)
        if sftype == "SFScript":
            return self._sfscript(r, node, depth)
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
        if not 0 <= nbits <= 32:
            raise r.error(f"{f.name}: quantisation with {nbits} bits (the active QP's nbBits "
                          f"field is out of range)", expected="0..32", found=nbits)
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
                raise r.error(f"SFImage {w} x {h} x {nc} of {n} bytes, {r.remaining()} bits "
                              f"left", pos=pos, expected=f"<= {r.remaining() // 8} bytes",
                              found=n)
            return SFImage(w, h, nc, r.read_bytes(n, "SFImage pixels"))
        raise UnsupportedError(f"{sftype} values are not supported", r.pos, what=r.what)

    def _sfscript(self, r: BitReader, node: Node, depth: int) -> str:
        """One SFScript (fbacodec.bifs.script): the Script's field declarations, added to
        ``node.script_fields`` (their values to ``node.fields``), then its JavaScript text."""
        start = r.pos
        if node.type != "Script" or node.proto is not None:
            raise r.error(f"SFScript value in a {node.type} node", pos=start)
        if node.script_fields is None:
            node.script_fields = []
        # the identifiers start with this SFScript's own declarations only (none in a field
        # replacement: GPAC's encoder and decoder both start from an empty list)
        names: list[str] = []

        def declaration():
            pos = r.pos
            ev = r.read(2, "script field eventType")
            if ev >= len(SCRIPT_EVENTS):
                raise r.error(f"script field event type {ev}", pos=pos, expected="0..2", found=ev)
            code = r.read(6, "script field type")
            ftype = field_type_name(code)
            if ftype is None:
                raise r.error(f"script field type code {code} is not a field type", pos=pos + 2,
                              found=code)
            name = self._name(r)
            if any(pf.name == name for pf in node.script_fields) or \
                    node_def("Script").has_field(name):
                raise r.error(f"Script field {name!r} declared twice", pos=pos)
            pf = ProtoField(name, ftype, SCRIPT_EVENTS[ev],
                            nt_parse_default(ftype, empty_default_text(ftype)))
            node.script_fields.append(pf)
            names.append(name)
            if self._proto_stack and r.read_bit("isIS"):
                proto = self._proto_stack[-1]
                k = r.read(proto_index_bits(proto), "IS interface field")
                if k >= len(proto.fields):
                    raise r.error(f"IS of interface field {k}; PROTO {proto.name} has "
                                  f"{len(proto.fields)}", pos=pos)
                node.fields[name] = IS(proto.fields[k].name)
                return
            if pf.event == "field" and r.read_bit("script field hasValue"):
                node.fields[name] = self._field(r, node, script_node_def(node).field(name),
                                                depth)

        if r.read_bit("script fields isList"):
            while not r.read_bit("script fields endFlag"):
                declaration()
        else:
            nb = r.read(4, "script field count bits")
            cpos = r.pos
            count = r.read(nb, "script field count")
            self._check_count(r, count, 9, cpos)
            for _ in range(count):
                declaration()
        r.read_bit("SFScript reserved")
        return ScriptTextReader(r, self._name, names).functions()

    def _string(self, r: BitReader) -> str:
        return _decode_text(_counted_bytes(r, "SFString"))


def _decode_text(b: bytes) -> str:
    try:
        return bytes(b).decode("utf-8")
    except UnicodeDecodeError:
        return bytes(b).decode("latin-1")


def _counted_bytes(r: BitReader, what: str) -> bytes:
    """SFString and SFCommandBuffer bytes: nbBits u(5), length u(nbBits), the bytes; a length
    beyond what is left of the AU is refused before anything is read (the encoder's
    ``_counted_bytes`` is the other side)."""
    pos = r.pos
    nb = r.read(5, f"{what} length bits")
    n = r.read(nb, f"{what} length")
    if 8 * n > r.remaining():
        raise r.error(f"{what} of {n} bytes, {r.remaining()} bits left", pos=pos,
                      expected=f"<= {r.remaining() // 8} bytes", found=n)
    return r.read_bytes(n, what)
