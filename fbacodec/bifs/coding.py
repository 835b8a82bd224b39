"""State and decisions shared by the BIFS encoder and decoder (bifs.md §4): the active and
global QuantizationParameter, the QP14 state machine (§4.5), when a value is quantised (§4.1,
``Q_IsTypeOn`` via :func:`fbacodec.bifs.quant.type_on`), and the bit accounting of
:class:`BifsStats`.  See :mod:`fbacodec.bifs.codec` for the overview and the limits.
"""

from __future__ import annotations

from dataclasses import dataclass, field as dc_field
from functools import lru_cache

from ..bits import bitsize
from ..errors import UnsupportedError
from . import quant as Q
from .nodetables import FIELD_TYPE_CODES, FieldDef, NodeDef, node_code, node_def, node_in_ndt
from ..scene.model import BifsConfig, Node

__all__ = ["BifsStats", "DEFAULT_MAX_DEPTH", "MAX_ZERO_WIDTH_ELEMENTS"]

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
    # filled by the decoder only (finer measurements for fbacodec.scene.stats):
    # (AU index, node type, start bit, end bit) of every non-NULL SFNode (USE included), with
    # AU-relative bit offsets; AU index = ``access_units`` while that AU was decoded
    node_spans: list = dc_field(default_factory=list)
    # (node type, field) -> [quantised bits, raw bits] of the field's own SF values
    field_coding: dict = dc_field(default_factory=dict)
    # (node type, field) -> {"fields", "values", "bits", "intra_modes": {mode: count}} of the
    # predictively coded instances (bits from the isPredictive bit on)
    predictive_fields: dict = dc_field(default_factory=dict)
    predictive_quantised_bits: int = 0   # quantised_bits counted inside predictive fields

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
    __slots__ = ("stats", "stack", "end")

    def __init__(self, stats: BifsStats, end: int | None = None):
        self.stats = stats
        self.stack: list = []
        # the AU's length in bits: GPAC's end-of-AU reading (gpac_list_guard) may read zeros
        # past it, bits the AU does not have, so no part is charged for them
        self.end = end

    def push(self, kind: str, key, pos: int):
        if self.end is not None and pos > self.end:
            pos = self.end
        self.stack.append([kind, key, pos, 0])

    def pop(self, pos: int):
        if self.end is not None and pos > self.end:
            pos = self.end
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


def _is_default(f: FieldDef, v, signed_zero: bool = True) -> bool:
    """Whether ``v`` is field ``f``'s default (and need not be sent).  With ``signed_zero`` a
    -0.0 is not the default 0.0 (so that it round-trips); without it, as C's ``==`` (GPAC's
    comparison, assumed for ``gpac_compat``)."""
    if f.type == "SFNode":
        return v is None
    if f.type == "MFNode":
        return not v
    d = f.default
    if f.is_mf and isinstance(v, (list, tuple)) and isinstance(d, (list, tuple)) \
            and len(v) != len(d):
        return False        # (what the element-wise test below gives, without its cost)
    try:
        a, b = _norm_value(f.type, v), _norm_value(f.type, f.default)
        # repr tells -0.0 from 0.0
        return a == b and (not signed_zero or repr(a) == repr(b))
    except (TypeError, ValueError):
        return False


@lru_cache(maxsize=4096)       # (a pure function of the fixed node tables, asked per node)
def _ndt_versions(ndt: str, node_type: str):
    """(version, code) of the first version table of ``ndt`` that contains ``node_type``."""
    for v in range(1, MAX_VERSION + 1):
        c = node_code(ndt, v, node_type)
        if c:
            return v, c
    return None


_in_ndt = node_in_ndt       # the one rule (nodetables); kept as the name the coders use


def _qp_fields(qp: Node) -> dict:
    return qp.fields


def _is_local(qp: Node) -> bool:
    return bool(qp.fields.get("isLocal", False))


# --------------------------------------------------------------------------------------------
# state shared by encoder and decoder

def proto_index_bits(proto) -> int:
    """Width of an interface field index inside a PROTO body (IS bindings, §3.4 proto mode)."""
    return bitsize(len(proto.fields) - 1) if proto.fields else 0


class CodingState:
    """What a BIFS decoder and encoder keep while coding a stream (bifs.md §3-4): the config,
    the DEF'd nodes by node ID, useNames, the global and the active QuantizationParameter, the
    QP14 coordinate-count state, and the bit accounting.  Public because every coder of BIFS
    access units shares it: the command-stream codec here and BIFS-Anim."""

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

    def _block_layout(self, f: FieldDef):
        """Whether the values of MF field ``f`` have one fixed width, so that the encoder and
        the decoder code the whole field as one block (their ``_mf_block``): ``(ncomp, quant
        info or None)``, or None for the per-value path (normals and rotations, efficient
        floats, strings and the rest, a quantiser that does not fit the field's type)."""
        sftype = f.sftype
        qi = self._quant_info(f, sftype)
        if qi is None:
            if sftype == "SFInt32":
                return 1, None
            if sftype in RAW_FLOAT_COMPS and not self._efficient():
                return RAW_FLOAT_COMPS[sftype], None
            return None
        cat, nbits = qi[0], qi[1]
        if cat in (9, 10) or _check_quant_type(cat, sftype) or not 1 <= nbits <= 32:
            return None
        return NCOMP[sftype], qi

    # -- stats ---------------------------------------------------------------------------------
    def _push(self, kind, key, pos):
        if self._acc is not None:
            self._acc.push(kind, key, pos)

    def _pop(self, pos):
        if self._acc is not None:
            self._acc.pop(pos)

    def _begin_au(self, end_bits: int | None = None):
        self.active_qp = self.global_qp
        self._qp14_reset()
        if self.stats is not None:
            self._acc = _Accounting(self.stats, end_bits)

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




# --------------------------------------------------------------------------------------------
# PROTOs (bifs.md §2.6, §3.4 proto mode; docs/bifs-nodes.md)

EVENT_TYPES = ("field", "exposedField", "eventIn", "eventOut")       # 2-bit codes, bifs.md §0
_FIELD_TYPE_NAMES = {code: name for name, code in FIELD_TYPE_CODES.items()}


def field_type_name(code: int) -> str | None:
    """The field type of a 6-bit proto interface code (bifs.md §0), None if unknown."""
    return _FIELD_TYPE_NAMES.get(code)


@dataclass(frozen=True)
class ProtoFieldDef(FieldDef):
    """An interface field of a PROTO as a node field: its default is the declared one."""
    proto_default: object = None

    @property
    def default(self):
        v = self.proto_default
        if v is None and self.is_mf:
            return []
        return list(v) if isinstance(v, list) else v


_proto_defs: dict = {}


def proto_node_def(proto) -> NodeDef:
    """A :class:`NodeDef` for instances of ``proto``: its interface fields in declaration (ALL)
    order; DEF = fields and exposedFields, IN = eventIns and exposedFields, OUT = eventOuts and
    exposedFields, each numbered in declaration order; node fields take any node
    (SFWorldNode); no quantisation."""
    key = id(proto)
    hit = _proto_defs.get(key)
    if hit is not None and hit[0] is proto and hit[2] == len(proto.fields):
        return hit[1]
    cnt = {"DEF": 0, "IN": 0, "OUT": 0}
    fields = []
    for k, pf in enumerate(proto.fields):
        ev = pf.event
        d = i = o = None
        if ev in ("field", "exposedField"):
            d = cnt["DEF"]
            cnt["DEF"] += 1
        if ev in ("eventIn", "exposedField"):
            i = cnt["IN"]
            cnt["IN"] += 1
        if ev in ("eventOut", "exposedField"):
            o = cnt["OUT"]
            cnt["OUT"] += 1
        ndt = "SFWorldNode" if pf.type in ("SFNode", "MFNode") else None
        fields.append(ProtoFieldDef(pf.name, pf.type, ev, k, d, i, o, None, ndt, "", None,
                                    pf.default))
    nd = NodeDef(proto.name, tuple(fields), {**cnt, "DYN": 0, "ALL": len(fields)}, ())
    _proto_defs[key] = (proto, nd, len(proto.fields))
    return nd


def script_node_def(node: Node) -> NodeDef:
    """The field table of a Script with its own field declarations (docs/bifs-nodes.md,
    "Script"): the three static fields keep their indices (url is DEF 0, IN 0, OUT 0;
    directOutput, mustEvaluate DEF 1, 2); each declaration k gets ALL index 3+k and the next
    index of its one mode (field: DEF, eventIn: IN, eventOut: OUT); no quantisation."""
    decl = node.script_fields or []
    sig = tuple((f.name, f.type, f.event) for f in decl)
    hit = getattr(node, "_script_def", None)       # cached on the node, checked against decl
    if hit is not None and hit[0] == sig:
        return hit[1]
    base = node_def("Script")
    cnt = {"DEF": base.counts["DEF"], "IN": base.counts["IN"], "OUT": base.counts["OUT"]}
    fields = list(base.fields)
    for k, pf in enumerate(decl):
        d = i = o = None
        mode = {"field": "DEF", "eventIn": "IN", "eventOut": "OUT"}[pf.event]
        idx = cnt[mode]
        cnt[mode] += 1
        if mode == "DEF":
            d = idx
        elif mode == "IN":
            i = idx
        else:
            o = idx
        ndt = "SFWorldNode" if pf.type in ("SFNode", "MFNode") else None
        fields.append(ProtoFieldDef(pf.name, pf.type, pf.event, len(base.fields) + k, d, i, o,
                                    None, ndt, "", None, pf.default))
    nd = NodeDef("Script", tuple(fields), {**cnt, "DYN": 0, "ALL": len(fields)},
                 base.ndt_membership)
    node._script_def = (sig, nd)
    return nd


def node_def_of(node: Node) -> NodeDef:
    """The field table of ``node``: its proto's interface for an instance, a Script's static
    and declared fields, else the node tables' entry."""
    if node.proto is not None:
        return proto_node_def(node.proto)
    if node.script_fields:
        return script_node_def(node)
    return node_def(node.type)
