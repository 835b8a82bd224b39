"""Compare two BIFS scenes (streams, nodes, commands): the first difference as a readable path.

Used by tests to compare a decoded scene with its BT source.  Node identity is part of the
comparison: a node that is the same object in two places (DEF/USE) in one scene must be the same
object in the same places of the other.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from ..bifs import nodetables as nt
from .model import BifsStream, Node, ODUrl, Proto, Route, SFImage

__all__ = ["diff", "scenes_equal", "diff_nodes", "gpac_dump_view"]


def gpac_dump_view(stream: BifsStream) -> BifsStream:
    """The part of ``stream`` that GPAC's BT dumper prints (``MP4Box -bt``), to compare a
    decode with a ``_dec.bt``.  GPAC's dumper cannot print an XReplace of an SF field (its
    command field keeps position 0 and the dumper refuses an indexed replace of an SF field),
    and an error ends the dump of that access unit: the XReplace and the commands after it in
    its AU are not in the dump (suite: bifs-all AU 1400, ``XREPLACE MYMAT2.emissiveColor BY
    MYMAT.emissiveColor`` and the INSERT after it).  Everything else is returned as is."""
    from .model import AccessUnit, XReplace

    types: dict[int, str] = {}

    def collect(v, seen):
        if isinstance(v, Node) and id(v) not in seen:
            seen.add(id(v))
            if v.node_id is not None and nt.is_known_node(v.type):
                types[v.node_id] = v.type
            for x in v.fields.values():
                collect(x, seen)
        elif isinstance(v, list):
            for x in v:
                collect(x, seen)

    out = BifsStream(stream.config, timescale=stream.timescale)
    for au in stream.access_units:
        kept = []
        for c in au.commands:
            collect([getattr(c, k) for k in ("root", "node", "new", "value") if hasattr(c, k)],
                    set())
            nd = nt.node_def(types[c.node]) if isinstance(c, XReplace) and c.node in types \
                else None
            if nd is not None and nd.has_field(c.field) and not nd.field(c.field).is_mf:
                break
            kept.append(c)
        out.access_units.append(AccessUnit(au.time, kept, au.is_rap))
    return out


class _Differ:
    def __init__(self, rel_tol: float | None, abs_tol: float, names: bool, defaults: bool,
                 config: bool):
        self.rel_tol = rel_tol
        self.abs_tol = abs_tol
        self.names = names
        self.defaults = defaults
        self.config = config
        self.pairs: dict[int, Node] = {}     # id(a node) -> its counterpart in b
        self.rpairs: dict[int, Node] = {}

    def floats(self, a: float, b: float) -> bool:
        if math.isnan(a) and math.isnan(b):
            return True
        if self.rel_tol is None and not self.abs_tol:
            # exact: -0.0 and 0.0 differ (their float32 bits do)
            return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)
        if a == b:
            return True
        return math.isclose(a, b, rel_tol=self.rel_tol or 0.0, abs_tol=self.abs_tol)

    def value(self, a: Any, b: Any, path: str) -> str | None:
        if isinstance(a, Node) or isinstance(b, Node) or a is None or b is None:
            if isinstance(a, Node) and isinstance(b, Node):
                return self.node(a, b, path)
            if a is None and b is None:
                return None
            return f"{path}: {_short(a)} != {_short(b)}"
        if isinstance(a, bool) or isinstance(b, bool):
            return None if (type(a) is type(b) and a == b) else f"{path}: {a!r} != {b!r}"
        if isinstance(a, (int, float)) and isinstance(b, (int, float)):
            if isinstance(a, int) and isinstance(b, int):
                return None if a == b else f"{path}: {a} != {b}"
            return None if self.floats(float(a), float(b)) else f"{path}: {a!r} != {b!r}"
        if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
            if len(a) != len(b):
                return f"{path}: {len(a)} values != {len(b)} values"
            for i, (x, y) in enumerate(zip(a, b)):
                d = self.value(x, y, f"{path}[{i}]")
                if d:
                    return d
            return None
        if isinstance(a, str) and isinstance(b, str):     # a SourceText is a str
            return None if str(a) == str(b) else f"{path}: {a!r} != {b!r}"
        if isinstance(a, (SFImage, ODUrl, str)) or isinstance(b, (SFImage, ODUrl, str)):
            return None if (type(a) is type(b) and a == b) else f"{path}: {a!r} != {b!r}"
        if type(a) is not type(b):
            return f"{path}: {type(a).__name__} != {type(b).__name__}"
        if isinstance(a, dict):
            if set(a) != set(b):
                return f"{path}: keys {sorted(map(str, a))} != {sorted(map(str, b))}"
            for k in a:
                d = self.value(a[k], b[k], f"{path}[{k!r}]")
                if d:
                    return d
            return None
        if dataclasses.is_dataclass(a):
            return self.record(a, b, path)
        return None if a == b else f"{path}: {a!r} != {b!r}"

    def record(self, a: Any, b: Any, path: str) -> str | None:
        if type(a) is not type(b):
            return f"{path}: {type(a).__name__} != {type(b).__name__}"
        for f in dataclasses.fields(a):
            # names=False: what the bitstream carries without useNames; a route's or a PROTO's
            # name is not in it (GPAC's dumps call every unnamed PROTO of a list Proto0)
            if not self.names and f.name == "name" and isinstance(a, (Route, Proto)):
                continue
            d = self.value(getattr(a, f.name), getattr(b, f.name), f"{path}.{f.name}")
            if d:
                return d
        return None

    def node(self, a: Node, b: Node, path: str) -> str | None:
        pa, pb = self.pairs.get(id(a)), self.rpairs.get(id(b))
        if pa is not None or pb is not None:
            if pa is b and pb is a:
                return None
            return f"{path}: node sharing differs (a USE in one scene is not in the other)"
        self.pairs[id(a)] = b
        self.rpairs[id(b)] = a
        if a.proto is not None and b.proto is not None and not self.names:
            # PROTO instances: the PROTO's ID is what the bitstream codes, not its name
            if a.proto.proto_id != b.proto.proto_id:
                return (f"{path}: instance of PROTO {a.type} (ID {a.proto.proto_id}) != "
                        f"{b.type} (ID {b.proto.proto_id})")
        elif a.type != b.type:
            return f"{path}: node {a.type} != {b.type}"
        if a.node_id != b.node_id:
            return f"{path}: {a.type} node ID {a.node_id} != {b.node_id}"
        if self.names and a.name != b.name:
            return f"{path}: {a.type} DEF name {a.name!r} != {b.name!r}"
        da = [(f.name, f.type, f.event) for f in a.script_fields or ()]
        db = [(f.name, f.type, f.event) for f in b.script_fields or ()]
        if da != db:
            return f"{path}: {a.type} field declarations {da} != {db}"
        keys = list(a.fields) + [k for k in b.fields if k not in a.fields]
        if a.proto is not None or a.script_fields:
            from ..bifs.coding import node_def_of
            nd = node_def_of(a)
        else:
            nd = nt.node_def(a.type) if nt.is_known_node(a.type) else None
        for k in keys:
            if k in a.fields and k in b.fields:
                va, vb = a.fields[k], b.fields[k]
            elif self.defaults and nd is not None and nd.has_field(k):
                dflt = nd.field(k).default
                va, vb = a.fields.get(k, dflt), b.fields.get(k, dflt)
            else:
                which = "second" if k in a.fields else "first"
                return f"{path}.{k}: field missing in the {which} scene"
            d = self.value(va, vb, f"{path}.{k}")
            if d:
                return d
        return None

    def stream(self, a: BifsStream, b: BifsStream) -> str | None:
        if self.config:
            d = self.record(a.config, b.config, "config")
            if d:
                return d
            if a.timescale != b.timescale:
                return f"timescale: {a.timescale} != {b.timescale}"
        if len(a.access_units) != len(b.access_units):
            return f"access_units: {len(a.access_units)} != {len(b.access_units)}"
        for i, (x, y) in enumerate(zip(a.access_units, b.access_units)):
            p = f"access_units[{i}]"
            if x.time != y.time:
                return f"{p}.time: {x.time} != {y.time}"
            if x.is_rap != y.is_rap:
                return f"{p}.is_rap: {x.is_rap} != {y.is_rap}"
            if len(x.commands) != len(y.commands):
                return f"{p}.commands: {len(x.commands)} != {len(y.commands)}"
            for j, (c, e) in enumerate(zip(x.commands, y.commands)):
                d = self.record(c, e, f"{p}.commands[{j}]")
                if d:
                    return d
        return None


def _short(v: Any) -> str:
    if isinstance(v, Node):
        return f"node {v.type}"
    return "NULL" if v is None else repr(v)


def diff(a: BifsStream, b: BifsStream, *, rel_tol: float | None = None, abs_tol: float = 0.0,
         names: bool = True, defaults: bool = False, config: bool = True) -> str | None:
    """The first difference between two streams as ``"path: a != b"``, or None if equal.

    ``rel_tol``/``abs_tol``: tolerance for floats (default exact).  ``names=False`` ignores DEF
    names (IDs still count); ``defaults=True`` treats a missing field as its default value (GPAC's
    dump omits defaults); ``config=False`` ignores the BIFSConfig and timescale."""
    return _Differ(rel_tol, abs_tol, names, defaults, config).stream(a, b)


def diff_nodes(a: Node | None, b: Node | None, *, rel_tol: float | None = None,
               abs_tol: float = 0.0, names: bool = True, defaults: bool = False) -> str | None:
    """:func:`diff` for two node trees."""
    return _Differ(rel_tol, abs_tol, names, defaults, True).value(a, b, "node")


def scenes_equal(a: BifsStream, b: BifsStream, *, rel_tol: float | None = None,
                 abs_tol: float = 0.0, names: bool = True, defaults: bool = False,
                 config: bool = True) -> bool:
    """True iff :func:`diff` finds no difference."""
    return diff(a, b, rel_tol=rel_tol, abs_tol=abs_tol, names=names, defaults=defaults,
                config=config) is None
