"""BIFSConfig / BIFSv2Config, the decoder specific information of a BIFS stream (bifs.md §1).

* :func:`decode_bifs_config` parses the DSI bytes for an objectTypeIndication (1 = BIFSConfig,
  2 = BIFSv2Config).  Like GPAC it tolerates a DSI written in the other version: a command-stream
  config that does not end exactly at the end of the DSI (after byte padding) is re-parsed with the
  other version, and that version's semantics are used.
* :func:`encode_bifs_config` writes a :class:`~fbacodec.scene.model.BifsConfig` (the version decides
  the syntax; the OTI to signal is ``cfg.version``).
* :func:`config_for_stream` makes MP4Box's choices for a scene: nodeIDbits = max(user value,
  bitsize(max node ID)) forced to at least 1; routeIDbits and protoIDbits recomputed from the scene;
  version 2 only if the scene declares PROTOs or predictive MF fields are requested.
"""

from __future__ import annotations

from dataclasses import replace

from ..bits import BitReader, BitWriter, bitsize
from ..errors import BitstreamError, EncodeError
from ..scene.model import (BifsConfig, BifsStream, MultipleIndexedReplace, MultipleReplace, Node,
                    RouteInsert, RouteReplace, SceneReplace)

__all__ = ["decode_bifs_config", "encode_bifs_config", "config_for_stream", "iter_scene_nodes"]


def _parse(dsi: bytes, version: int) -> BifsConfig:
    r = BitReader(dsi, what=f"BIFSConfig (v{version})")
    cfg = BifsConfig(version=version)
    if version == 2:
        cfg.use_3d_mesh_coding = bool(r.read_bit("use3DMeshCoding"))
        cfg.use_predictive_mf_field = bool(r.read_bit("usePredictiveMFField"))
    cfg.node_id_bits = r.read(5, "nodeIDbits")
    cfg.route_id_bits = r.read(5, "routeIDbits")
    if version == 2:
        cfg.proto_id_bits = r.read(5, "protoIDbits")
    cfg.is_command_stream = bool(r.read_bit("isCommandStream"))
    if cfg.is_command_stream:
        cfg.pixel_metric = bool(r.read_bit("pixelMetric"))
        if r.read_bit("hasSize"):
            cfg.pixel_width = r.read(16, "pixelWidth")
            cfg.pixel_height = r.read(16, "pixelHeight")
        r.align()
        if r.pos != r.end:
            raise r.error("BIFSConfig does not end at the end of the DSI",
                          expected=f"{r.pos // 8} bytes", found=f"{len(dsi)} bytes")
    else:
        cfg.random_access = bool(r.read_bit("randomAccess"))
        while True:
            cfg.anim_node_ids.append(r.read(cfg.node_id_bits, "nodeID"))
            if not r.read_bit("moreMasks"):
                break
            if len(cfg.anim_node_ids) > 8 * len(dsi):
                raise r.error("too many BIFS-Anim node masks")
    return cfg


def decode_bifs_config(dsi: bytes, oti: int) -> BifsConfig:
    """Parse a BIFSConfig DSI for objectTypeIndication ``oti`` (1 or 2; anything else is tried as 1)."""
    version = 2 if oti == 2 else 1
    try:
        return _parse(bytes(dsi), version)
    except BitstreamError as first:
        try:
            return _parse(bytes(dsi), 3 - version)
        except BitstreamError:
            raise first from None


def encode_bifs_config(cfg: BifsConfig) -> bytes:
    """The DSI bytes of ``cfg`` (syntax chosen by ``cfg.version``), zero-padded to a byte."""
    w = BitWriter()
    v2 = cfg.version == 2
    if cfg.version not in (1, 2):
        raise EncodeError(f"BIFSConfig version must be 1 or 2, not {cfg.version}")
    if v2:
        w.write(int(cfg.use_3d_mesh_coding), 1)
        w.write(int(cfg.use_predictive_mf_field), 1)
    elif cfg.use_predictive_mf_field or cfg.use_3d_mesh_coding or cfg.proto_id_bits:
        raise EncodeError("predictive MF fields, 3D mesh coding and PROTOs need a BIFSv2Config "
                          "(version 2)")
    w.write_checked(cfg.node_id_bits, 5, "nodeIDbits")
    w.write_checked(cfg.route_id_bits, 5, "routeIDbits")
    if v2:
        w.write_checked(cfg.proto_id_bits, 5, "protoIDbits")
    w.write(int(cfg.is_command_stream), 1)
    if cfg.is_command_stream:
        w.write(int(cfg.pixel_metric), 1)
        has_size = bool(cfg.pixel_width or cfg.pixel_height)
        w.write(int(has_size), 1)
        if has_size:
            w.write_checked(cfg.pixel_width, 16, "pixelWidth")
            w.write_checked(cfg.pixel_height, 16, "pixelHeight")
    else:
        w.write(int(cfg.random_access), 1)
        ids = cfg.anim_node_ids or [0]
        for i, nid in enumerate(ids):
            w.write_checked(nid, cfg.node_id_bits, "BIFS-Anim nodeID")
            w.write(int(i + 1 < len(ids)), 1)
    w.align()
    return w.getvalue()


def _walk_value(v, out: list, seen: set):
    if isinstance(v, Node):
        iter_scene_nodes(v, out, seen)
    elif isinstance(v, (list, tuple)):
        for x in v:
            if isinstance(x, Node):
                iter_scene_nodes(x, out, seen)


def iter_scene_nodes(node: Node | None, out: list | None = None, seen: set | None = None) -> list:
    """Every distinct node reachable from ``node`` (depth first, each object once)."""
    out = [] if out is None else out
    seen = set() if seen is None else seen
    stack = [node]
    while stack:
        n = stack.pop()
        if n is None or id(n) in seen:
            continue
        seen.add(id(n))
        out.append(n)
        for v in reversed(list(n.fields.values())):
            if isinstance(v, Node):
                stack.append(v)
            elif isinstance(v, (list, tuple)):
                if not v:
                    continue
                first = v[0]
                if isinstance(first, Node) or first is None:
                    stack.extend(x for x in reversed(v) if isinstance(x, Node))
                elif hasattr(first, "__dataclass_fields__"):
                    # a command buffer (a list of commands): the nodes of its commands
                    for x in v:
                        stack.extend(_command_nodes(x))
    return out


def iter_protos(protos) -> list:
    """Every PROTO of a PROTO list, nested ones included."""
    out, stack = [], list(protos or [])[::-1]
    while stack:
        p = stack.pop()
        out.append(p)
        stack.extend(reversed(p.protos))
    return out


def _command_nodes(cmd) -> list:
    nodes: list = []
    seen: set = set()
    for attr in ("root", "node", "new"):
        v = getattr(cmd, attr, None)
        if isinstance(v, Node):
            iter_scene_nodes(v, nodes, seen)
    for attr in ("value",):
        _walk_value(getattr(cmd, attr, None), nodes, seen)
    if isinstance(cmd, MultipleReplace):
        for v in cmd.values.values():
            _walk_value(v, nodes, seen)
    if isinstance(cmd, MultipleIndexedReplace):
        for v in cmd.values.values():
            _walk_value(v, nodes, seen)
    return nodes


def config_for_stream(stream: BifsStream, *, use_names: bool = False, predictive: bool = False,
                      node_id_bits: int | None = None) -> BifsConfig:
    """The BIFSConfig MP4Box would write for ``stream`` (bifs.md §1).

    ``node_id_bits`` is the user's value (MP4Box's BIFSConfig nodeIDbits; default: the stream's
    config value); the result is max(user, bitsize(max node ID)), at least 1.  routeIDbits and
    protoIDbits are always recomputed.  Pixel metrics and size are kept from ``stream.config``.
    ``use_names`` is accepted for symmetry (it lives in the SceneReplace, not in the config).
    """
    base = stream.config
    max_node = 0
    max_route = 0
    max_proto = 0
    for au in stream.access_units:
        for cmd in au.commands:
            for p in iter_protos(getattr(cmd, "protos", None)):
                max_proto = max(max_proto, p.proto_id)
                # a body's own node IDs (numbered from 1) share the stream's nodeIDbits
                for b in p.body:
                    for n in iter_scene_nodes(b):
                        if n.node_id is not None:
                            max_node = max(max_node, n.node_id)
                for r in p.routes:
                    if r.route_id is not None:
                        max_route = max(max_route, r.route_id)
            for n in _command_nodes(cmd):
                if n.node_id is not None:
                    max_node = max(max_node, n.node_id)
            if isinstance(cmd, SceneReplace):
                for r in cmd.routes:
                    if r.route_id is not None:
                        max_route = max(max_route, r.route_id)
            if isinstance(cmd, RouteInsert) and cmd.route.route_id is not None:
                max_route = max(max_route, cmd.route.route_id)
            if isinstance(cmd, RouteReplace):
                max_route = max(max_route, cmd.route_id)
    user = base.node_id_bits if node_id_bits is None else node_id_bits
    nbits = max(user, bitsize(max_node))
    if nbits == 0:
        nbits = 1
    proto_bits = bitsize(max_proto)     # bifs.md §1: recomputed from the scene
    version = 2 if (proto_bits or predictive) else 1
    return replace(base, version=version, node_id_bits=nbits, route_id_bits=bitsize(max_route),
                   proto_id_bits=proto_bits, use_predictive_mf_field=bool(predictive),
                   use_3d_mesh_coding=False, is_command_stream=True,
                   anim_node_ids=list(base.anim_node_ids))
