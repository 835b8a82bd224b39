"""The scene model: plain objects for BIFS nodes, routes, commands and streams.

This is the contract between the BIFS codec (``bifs.codec``), the text forms (scene JSON, BT) and
the tools.  It knows nothing about bits.

Field values keep their BIFS types, as plain Python values:

=============  =====================================================================
SFBool         bool
SFInt32        int
SFFloat        float (the codec rounds to float32)
SFTime         float (float64)
SFString       str
SFVec2f        tuple of 2 floats;  SFVec3f / SFColor: 3 floats;  SFRotation: 4 (axis x y z, angle)
SFImage        :class:`SFImage`
SFURL          str, or :class:`ODUrl` for an object-descriptor reference
SFNode         :class:`Node`, or None (NULL)
MFxxx          list of the SF values above (MFNode: list of :class:`Node`)
=============  =====================================================================

A node that is DEF'd carries ``node_id`` (1-based, as in BT/GPAC) and optionally ``name``.  A USE
is the *same* :class:`Node` object appearing again: the encoder writes USE for a node with an ID
that it has already written since the last SceneReplace, and the decoder returns the DEF'd object.
Only fields that are set explicitly are stored in ``Node.fields`` (by field name); a field not in
the dict has its default value from the node tables.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Union


@dataclass(eq=False)
class Node:
    type: str                                     # node type name, e.g. "IndexedFaceSet"
    fields: dict[str, Any] = field(default_factory=dict)
    node_id: int | None = None                    # DEF ID, 1-based
    name: str | None = None                       # DEF name (BT DEF name; in the bitstream iff useNames)
    proto: "Proto | None" = None                  # a PROTO instance: its Proto (type = proto name)
    # a Script's own field declarations (eventIn/eventOut/field), in declaration order; their
    # values (fields only) are in ``fields`` under their names
    script_fields: "list[ProtoField] | None" = None

    def __repr__(self) -> str:
        d = f" DEF {self.name or self.node_id}" if self.node_id is not None else ""
        return f"<Node {self.type}{d} {sorted(self.fields)}>"


class SourceText(str):
    """A text value that remembers where it was read (``source`` name, 1-based ``line`` of its
    first character), so that a coder refusing part of it can say where: the BT reader gives
    a Script's url its BT line.  It is a plain ``str`` for everything else."""

    source: str | None
    line: int | None

    def __new__(cls, text: str, source: str | None = None, line: int | None = None):
        obj = super().__new__(cls, text)
        obj.source, obj.line = source, line
        return obj


@dataclass(frozen=True)
class SFImage:
    width: int
    height: int
    components: int          # 1..4
    pixels: bytes            # width*height*components bytes


@dataclass(frozen=True)
class ODUrl:
    od_id: int               # SFURL coded as an object-descriptor ID (isOD = 1)


@dataclass(eq=False)
class Route:
    out_node: int            # node IDs (1-based)
    out_field: str
    in_node: int
    in_field: str
    route_id: int | None = None
    name: str | None = None


# --- PROTOs (bifs.md §2.6, docs/bifs-nodes.md) ------------------------------------------------

@dataclass(eq=False)
class ProtoField:
    """One interface field of a PROTO: its event type ("field", "exposedField", "eventIn",
    "eventOut"), its field type ("SFVec3f", "MFNode", ...) and, for fields and exposedFields,
    its default value."""
    name: str
    type: str
    event: str
    default: Any = None


@dataclass(eq=False)
class Proto:
    """A PROTO (``extern_urls is None``) or an EXTERNPROTO (then ``body`` is empty).  ``body``:
    the nodes of its definition, whose fields may be :class:`IS` bindings; ``routes``: its
    internal ROUTEs; ``protos``: PROTOs declared inside it."""
    proto_id: int
    name: str
    fields: list[ProtoField] = field(default_factory=list)
    body: list = field(default_factory=list)
    routes: list = field(default_factory=list)
    protos: list = field(default_factory=list)
    extern_urls: list | None = None

    def field(self, name: str) -> ProtoField:
        for f in self.fields:
            if f.name == name:
                return f
        raise KeyError(name)


@dataclass(frozen=True)
class IS:
    """A field of a node in a PROTO body bound to the PROTO's interface field ``field``."""
    field: str


# --- commands (bifs.md §2) -------------------------------------------------------------------

@dataclass(eq=False)
class SceneReplace:
    root: Node | None
    routes: list[Route] = field(default_factory=list)
    use_names: bool = False
    protos: list[Proto] = field(default_factory=list)     # the scene's PROTO list


@dataclass(eq=False)
class NodeInsert:
    target: int              # node ID of a grouping node
    node: Node
    position: int = -1       # 0 = beginning (posType 2), -1 = end (posType 3), else explicit


@dataclass(eq=False)
class NodeDelete:
    node: int


@dataclass(eq=False)
class NodeReplace:
    node: int
    new: Node | None


@dataclass(eq=False)
class FieldReplace:
    node: int
    field: str
    value: Any


@dataclass(eq=False)
class IndexedValueInsert:
    node: int
    field: str
    value: Any
    position: int = -1


@dataclass(eq=False)
class IndexedValueDelete:
    node: int
    field: str
    position: int = -1


@dataclass(eq=False)
class IndexedValueReplace:
    node: int
    field: str
    value: Any
    position: int = -1


@dataclass(eq=False)
class RouteInsert:
    route: Route


@dataclass(eq=False)
class RouteDelete:
    route_id: int


@dataclass(eq=False)
class RouteReplace:
    route_id: int
    out_node: int
    out_field: str
    in_node: int
    in_field: str


@dataclass(eq=False)
class MultipleReplace:
    node: int
    values: dict[str, Any]


@dataclass(eq=False)
class MultipleIndexedReplace:
    node: int
    field: str
    values: dict[int, Any]   # position -> value


@dataclass(eq=False)
class GlobalQuantizer:
    node: Node | None        # a QuantizationParameter, or None/other to clear


@dataclass(eq=False)
class NodeDeleteEx:
    node: int


@dataclass(eq=False)
class XReplace:
    """Extended replace (extended update 7, docs/bifs-nodes.md): ``node.field`` (IN field),
    for an MF field optionally one element of it, at ``index`` (0.., -1 = the last) or at the
    index held by ``index_node.index_field`` (dynamic); for an MFNode field optionally
    ``child_field``, a field of the child node at that index.  The new value is ``value``, or
    is copied from ``from_node.from_field`` when ``from_node`` is set."""
    node: int
    field: str
    value: Any = None
    index: int | None = None
    index_node: int | None = None
    index_field: str | None = None
    child_field: str | None = None
    from_node: int | None = None
    from_field: str | None = None

    def child(self, target: "Node") -> "Node | None":
        """The child of ``target``'s MFNode field whose field ``child_field`` names: the child
        at a static index, else the last child (a dynamic index or none), as GPAC's decoder
        resolves its field table; None when there is no node there."""
        children = target.fields.get(self.field)
        children = children if isinstance(children, list) else []
        k = self.index if self.index is not None and self.index >= 0 else -1
        child = children[k] if -len(children) <= k < len(children) else None
        return child if isinstance(child, Node) else None


@dataclass(eq=False)
class ProtoInsert:
    """ProtoListInsert (extended update 0): PROTOs added to the scene's PROTO list."""
    protos: list[Proto] = field(default_factory=list)


@dataclass(eq=False)
class ProtoDelete:
    """ProtoDelete (extended update 1): the PROTOs of these IDs are removed."""
    proto_ids: list[int] = field(default_factory=list)


@dataclass(eq=False)
class ProtoDeleteAll:
    """DeleteAllProtos (extended update 2)."""


Command = Union[SceneReplace, NodeInsert, NodeDelete, NodeReplace, FieldReplace, IndexedValueInsert,
                IndexedValueDelete, IndexedValueReplace, RouteInsert, RouteDelete, RouteReplace,
                MultipleReplace, MultipleIndexedReplace, GlobalQuantizer, NodeDeleteEx, XReplace,
                ProtoInsert, ProtoDelete, ProtoDeleteAll]


# --- stream ----------------------------------------------------------------------------------

@dataclass
class BifsConfig:
    """BIFSConfig / BIFSv2Config (bifs.md §1), command-stream form."""
    version: int = 1                 # 1 (OTI 1, BIFSConfig) or 2 (OTI 2, BIFSv2Config)
    node_id_bits: int = 1
    route_id_bits: int = 0
    proto_id_bits: int = 0           # v2 only
    use_3d_mesh_coding: bool = False  # v2 only
    use_predictive_mf_field: bool = False  # v2 only
    is_command_stream: bool = True
    pixel_metric: bool = False
    pixel_width: int = 0             # hasSize iff width or height != 0
    pixel_height: int = 0
    # BIFS-Anim form (is_command_stream False): the animated node IDs (raw coded values)
    random_access: bool = False
    anim_node_ids: list[int] = field(default_factory=list)


@dataclass(eq=False)
class AccessUnit:
    time: int                        # composition time in ticks of ``BifsStream.timescale``
    commands: list[Command] = field(default_factory=list)
    is_rap: bool = True              # random access point (NHNT flag)


@dataclass(eq=False)
class BifsStream:
    """A BIFS elementary stream: its config and access units (one command frame each)."""
    config: BifsConfig
    access_units: list[AccessUnit] = field(default_factory=list)
    timescale: int = 1000
