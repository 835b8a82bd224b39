"""BIFS node and NDT tables (bifs.md §6), loaded from ``data/bifs-node-tables.json``.

One source of truth: every node definition, field numbering (ALL/DEF/IN/OUT/DYN modes),
default value, quantisation category and NDT code used anywhere in fbacodec comes from here.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cached_property, lru_cache
from importlib import resources
from typing import Any

from ..bits import bitsize

FLT_MAX = 3.4028234663852886e38

SF_TYPES = ("SFBool", "SFFloat", "SFTime", "SFInt32", "SFString", "SFVec3f", "SFVec2f", "SFColor",
            "SFRotation", "SFImage", "SFNode", "SFVec4f", "SFURL")
# bifs.md §0: 6-bit field type codes (proto interfaces); MF = 32 + SF
FIELD_TYPE_CODES = {name: i for i, name in enumerate(SF_TYPES[:12])}
FIELD_TYPE_CODES.update({"M" + name[1:]: 32 + i for i, name in enumerate(SF_TYPES[:12])})
FIELD_TYPE_CODES["SFURL"] = 12
FIELD_TYPE_CODES["MFURL"] = 47

# number of float components of each vector type
NCOMP = {"SFFloat": 1, "SFVec2f": 2, "SFVec3f": 3, "SFColor": 3, "SFRotation": 4, "SFVec4f": 4,
         "SFTime": 1}


def sf_type(t: str) -> str:
    """``MFVec3f`` -> ``SFVec3f``; SF types unchanged."""
    return "SF" + t[2:] if t.startswith("MF") else t


def is_mf(t: str) -> bool:
    return t.startswith("MF")


@dataclass(frozen=True)
class Quant:
    """Quantisation entry of a field (bifs.md §4.1): category Q, table bounds, QT13 bit count."""
    category: int
    min: float          # nodeMin (0.0 where the table leaves it unset, §4.7)
    max: float
    qt13_bits: int      # 0 unless category 13
    anim_category: int


@dataclass(frozen=True)
class FieldDef:
    name: str
    type: str                   # "SFVec3f", "MFNode", ...
    event: str                  # "field", "exposedField", "eventIn", "eventOut"
    all: int                    # index in ALL mode
    def_: int | None            # index in DEF mode (None if not a DEF field)
    in_: int | None
    out: int | None
    dyn: int | None
    ndt: str | None             # node data type of SFNode/MFNode fields
    default_text: str
    quant: Quant | None

    # (cached: the codecs ask for these once per field of every node; a frozen dataclass keeps
    # them in its __dict__, outside its fields, so equality and hashing are unchanged)
    @cached_property
    def sftype(self) -> str:
        return sf_type(self.type)

    @cached_property
    def is_mf(self) -> bool:
        return is_mf(self.type)

    @property
    def default(self) -> Any:
        v = _cached_default(self.type, self.default_text)
        return list(v) if isinstance(v, list) else v       # a fresh list: callers may mutate


@dataclass(frozen=True)
class NodeDef:
    name: str
    fields: tuple[FieldDef, ...]             # ALL order
    counts: dict                             # {"IN", "DEF", "OUT", "DYN", "ALL"}
    ndt_membership: tuple[dict, ...]         # ({"version", "ndt", "code", "bits"}, ...)

    @cached_property
    def def_fields(self) -> tuple[FieldDef, ...]:
        return tuple(sorted((f for f in self.fields if f.def_ is not None), key=lambda f: f.def_))

    @cached_property
    def in_fields(self) -> tuple[FieldDef, ...]:
        return tuple(sorted((f for f in self.fields if f.in_ is not None), key=lambda f: f.in_))

    @cached_property
    def out_fields(self) -> tuple[FieldDef, ...]:
        return tuple(sorted((f for f in self.fields if f.out is not None), key=lambda f: f.out))

    @cached_property
    def dyn_fields(self) -> tuple[FieldDef, ...]:
        return tuple(sorted((f for f in self.fields if f.dyn is not None), key=lambda f: f.dyn))

    @cached_property
    def field_names(self) -> frozenset:
        return frozenset(f.name for f in self.fields)

    def field(self, name: str) -> FieldDef:
        for f in self.fields:
            if f.name == name:
                return f
        raise KeyError(name)

    def has_field(self, name: str) -> bool:
        return any(f.name == name for f in self.fields)

    def index_bits(self, mode: str) -> int:
        """Width of a field index in mode "DEF"/"IN"/"OUT"/"DYN"/"ALL": bitsize(count - 1)."""
        n = self.counts[mode]
        return bitsize(n - 1) if n > 0 else 0


def _num(text: str) -> float:
    t = text.strip()
    if t in ("FIX_MAX", "+FLT_MAX", "FLT_MAX"):
        return FLT_MAX
    if t in ("FIX_MIN", "-FLT_MAX"):
        return -FLT_MAX
    if t.startswith("0 (") or t.startswith("(unset"):     # "0 (unset)", "(unset=0)": §4.7
        return 0.0
    return float(t)


def _split_elements(body: str) -> list[str]:
    """The elements of a BT list body: ``1 1, 1 -1`` -> ["1 1", "1 -1"]; strings keep quotes."""
    out, cur, in_str, esc = [], [], False, False
    for ch in body:
        if in_str:
            cur.append(ch)
            if esc:
                esc = False
            elif ch == "\\":
                esc = True
            elif ch == '"':
                in_str = False
        elif ch == '"':
            in_str = True
            cur.append(ch)
        elif ch == ",":
            out.append("".join(cur).strip())
            cur = []
        else:
            cur.append(ch)
    tail = "".join(cur).strip()
    if tail:
        out.append(tail)
    return [e for e in out if e]


def _unquote(t: str) -> str:
    t = t.strip()
    if t.endswith("(null)"):                     # GPAC's unset string: '"" (null)'
        t = t[:-len("(null)")].strip()
    if len(t) >= 2 and t[0] == '"' and t[-1] == '"':
        return t[1:-1].replace('\\"', '"').replace("\\\\", "\\")
    return t


def parse_default(ftype: str, text: str) -> Any:
    """The default value of a field from the table's ``default_text``, as a scene value.

    MF defaults are BT lists (``[1 1, 1 -1]``, ``["WALK", "ANY"]``, ``[] (empty)``); GPAC's
    unset values are ``"" (null)`` (strings, SFURL), ``0 0 0`` (SFImage: 0 x 0, 1 component)
    and ``[] (empty)`` (SFCommandBuffer: no commands, MFScript/MFAttrRef/MFURL: no element).
    """
    t = text.strip()
    if ftype.startswith("MF"):
        if ftype == "MFNode":
            return []
        body = t.split("]")[0].lstrip("[") if t.startswith("[") else t
        st = "SF" + ftype[2:]
        return [parse_default(st, e) for e in _split_elements(body)]
    if ftype == "SFNode":
        return None
    if ftype == "SFBool":
        return t == "TRUE"
    if ftype in ("SFString", "SFURL", "SFScript"):
        return _unquote(t)
    if ftype == "SFCommandBuffer":
        return []                               # "[] (empty)": an empty command list
    if ftype == "SFImage":
        w, h, nc = (int(x) for x in t.split()[:3])
        # GPAC's unset image is "0 0 0"; the scene model stores numComponents >= 1
        from ..scene.model import SFImage
        return SFImage(w, h, max(1, nc), b"")
    if ftype == "SFInt32":
        return int(t)
    if ftype == "SFAttrRef":
        return None
    parts = [_num(p) for p in t.replace(",", " ").split()]
    n = NCOMP.get(ftype, 1)
    if ftype in ("SFFloat", "SFTime"):
        return parts[0]
    if len(parts) != n:
        raise ValueError(f"bad default {text!r} for {ftype}")
    return tuple(parts)


@lru_cache(maxsize=None)
def _cached_default(ftype: str, text: str) -> Any:
    return parse_default(ftype, text)


def _quant(q: dict | None) -> Quant | None:
    if not q:
        return None
    return Quant(int(q["category"]), _num(str(q["min"])), _num(str(q["max"])),
                 int(q["qt13_bits"] or 0), int(q.get("anim_category") or 0))


@lru_cache(maxsize=1)
def _raw() -> dict:
    with resources.files("fbacodec").joinpath("data/bifs-node-tables.json").open("rb") as f:
        return json.load(f)


@lru_cache(maxsize=None)
def node_def(name: str) -> NodeDef:
    """The definition of node type ``name``; KeyError if fbacodec does not know it."""
    d = _raw()["nodes"][name]
    fields = tuple(FieldDef(f["name"], f["type"], f["event"], f["all"], f["def"], f["in"], f["out"],
                            f["dyn"], f["ndt"], f["default_text"], _quant(f.get("quant")))
                   for f in sorted(d["fields"], key=lambda f: f["all"]))
    return NodeDef(name, fields, dict(d["counts"]), tuple(d["ndt_membership"]))


def known_nodes() -> tuple[str, ...]:
    return tuple(_raw()["nodes"])


def is_known_node(name: str) -> bool:
    return name in _raw()["nodes"]


@lru_cache(maxsize=None)
def ndt_table(ndt: str, version: int) -> tuple[int, tuple[str, ...]]:
    """(code width in bits, node names in code order) of NDT ``ndt`` in BIFS version 1..10.

    An NDT absent from a version's table has the default width (1 bit in v2, else 0) and no
    entries (bifs.md §3.1)."""
    raw = _raw()
    entry = raw["ndt"].get(ndt, {}).get(str(version))
    if entry is None:
        return raw["ndt_default_bits"][str(version)], ()
    return entry["bits"], tuple(entry["nodes"])


def ndt_code_offset(version: int) -> int:
    """Code of the first entry of a version table: 2 in v2 (1 = PROTO), else 1."""
    return _raw()["ndt_code_offset"][str(version)]


def node_code(ndt: str, version: int, node: str) -> int:
    """The code of ``node`` in NDT ``ndt`` of ``version`` (0 = absent: the escape)."""
    _, nodes = ndt_table(ndt, version)
    try:
        return nodes.index(node) + ndt_code_offset(version)
    except ValueError:
        return 0


def node_from_code(ndt: str, version: int, code: int) -> str | None:
    _, nodes = ndt_table(ndt, version)
    i = code - ndt_code_offset(version)
    return nodes[i] if 0 <= i < len(nodes) else None


def ndt_names() -> tuple[str, ...]:
    return tuple(_raw()["ndt"])


def node_in_ndt(node_type: str, ndt: str | None) -> bool:
    """May a node of ``node_type`` stand where the node data type ``ndt`` is expected?
    ``None`` (no constraint) and ``SFWorldNode`` (every node) accept any node; otherwise the
    node must be a member of the NDT in some BIFS version (its ``ndt_membership``, the same
    fact as having a code in that NDT's table of a version)."""
    if ndt is None or ndt == "SFWorldNode":
        return True
    return any(m["ndt"] == ndt for m in node_def(node_type).ndt_membership)
