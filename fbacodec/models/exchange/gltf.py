"""glTF 2.0 (``.gltf`` JSON or ``.glb`` binary) meshes and their morph targets, with pygltflib.

:func:`read_gltf` returns a :class:`~fbacodec.models.exchange.mesh.MeshData`: the first mesh
that has morph targets (or the first mesh), all of its triangle primitives merged, in the
mesh's own coordinates (node transforms are not applied: a face model is authored in its own
frame, ``models.md`` §0, which is glTF's: +y up, +z front, +x the model's left).  Morph target
names come from ``mesh.extras.targetNames`` (the usual exporter convention), else
``target0``, ``target1``...  Texture coordinates are flipped to VRML's convention (t = 1 - v).

Accessors are read with numpy from the GLB chunk, a ``data:`` URI or a ``.bin`` file beside a
``.gltf``; a bad accessor, an index out of range or a morph target whose POSITION does not have
one displacement per vertex is a :class:`~fbacodec.errors.ParseError` naming the mesh, the
primitive and the attribute.
"""

from __future__ import annotations

import base64
import json
from pathlib import Path

import numpy as np

from ...errors import ParseError
from .mesh import MeshData

__all__ = ["read_gltf"]

_DTYPE = {5120: "i1", 5121: "u1", 5122: "i2", 5123: "u2", 5125: "u4", 5126: "f4"}
_NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


def _load(data: bytes, name: str):
    import pygltflib
    try:
        if data[:4] == b"glTF":
            return pygltflib.GLTF2.load_from_bytes(data)
        return pygltflib.GLTF2.from_json(data.decode("utf-8-sig"))
    except UnicodeDecodeError:
        raise ParseError("not a glTF file (neither GLB nor UTF-8 JSON)", source=name) from None
    except json.JSONDecodeError as e:
        raise ParseError(f"not valid glTF JSON ({e.msg})", source=name, line=e.lineno,
                         column=e.colno) from None
    except Exception as e:                                # pygltflib raises many kinds
        raise ParseError(f"not a readable glTF file ({type(e).__name__}: {e})",
                         source=name) from None


class _Reader:
    def __init__(self, gltf, name: str, path: str | None):
        self.gltf, self.name, self.path = gltf, name, path
        self.buffers: dict[int, bytes] = {}

    def buffer(self, i: int) -> bytes:
        if i in self.buffers:
            return self.buffers[i]
        if not 0 <= i < len(self.gltf.buffers):
            raise ParseError(f"buffers[{i}]: no such buffer", source=self.name)
        uri = self.gltf.buffers[i].uri
        if uri is None:
            data = self.gltf.binary_blob() or b""
        elif uri.startswith("data:"):
            try:
                data = base64.b64decode(uri.split(",", 1)[1])
            except (ValueError, IndexError):
                raise ParseError(f"buffers[{i}].uri: bad data URI", source=self.name) from None
        else:
            if not self.path or self.path == "-":
                raise ParseError(f"buffers[{i}].uri: {uri!r} is a file beside the .gltf; "
                                 f"read the .gltf from a file, not stdin", source=self.name)
            f = Path(self.path).parent / uri
            try:
                data = f.read_bytes()
            except OSError as e:
                raise ParseError(f"buffers[{i}].uri: cannot read {f} ({e.strerror or e})",
                                 source=self.name) from None
        self.buffers[i] = data
        return data

    def accessor(self, i, what: str) -> np.ndarray:
        g = self.gltf
        if i is None or not 0 <= i < len(g.accessors):
            raise ParseError(f"{what}: accessor {i} does not exist", source=self.name)
        acc = g.accessors[i]
        if acc.sparse is not None:
            raise ParseError(f"{what}: sparse accessors are not supported", source=self.name)
        if acc.componentType not in _DTYPE or acc.type not in _NCOMP:
            raise ParseError(f"{what}: accessor {i} has an unknown componentType/type "
                             f"({acc.componentType}, {acc.type})", source=self.name)
        dt = np.dtype("<" + _DTYPE[acc.componentType])
        k = _NCOMP[acc.type]
        count = int(acc.count or 0)
        if acc.bufferView is None:
            return np.zeros((count, k), dtype=np.float64)
        if not 0 <= acc.bufferView < len(g.bufferViews):
            raise ParseError(f"{what}: bufferView {acc.bufferView} does not exist",
                             source=self.name)
        bv = g.bufferViews[acc.bufferView]
        buf = self.buffer(bv.buffer)
        start = (bv.byteOffset or 0) + (acc.byteOffset or 0)
        elem = dt.itemsize * k
        stride = bv.byteStride or elem
        end = start + stride * (count - 1) + elem if count else start
        view_end = (bv.byteOffset or 0) + (bv.byteLength or 0)
        if count and (end > view_end or end > len(buf) or start < 0):
            raise ParseError(f"{what}: accessor {i} reads past the end of its buffer",
                             source=self.name)
        arr = np.ndarray((count, k), dtype=dt, buffer=buf, offset=start,
                         strides=(stride, dt.itemsize)).astype(np.float64)
        if acc.normalized and dt.kind in "iu":
            arr = arr / float(np.iinfo(dt).max)
        return arr


def read_gltf(data: bytes, name: str = "<gltf>", path: str | None = None) -> MeshData:
    g = _load(data, name)
    r = _Reader(g, name, path)
    meshes = g.meshes or []
    if not meshes:
        raise ParseError("the file has no mesh", source=name)
    chosen = next((k for k, m in enumerate(meshes) if any(p.targets for p in m.primitives)), 0)
    mesh = meshes[chosen]
    mname = mesh.name or f"meshes[{chosen}]"
    extras = mesh.extras if isinstance(mesh.extras, dict) else {}
    names = list(extras.get("targetNames") or [])
    positions, tris, uvs, normals = [], [], [], []
    targets: list[list[np.ndarray]] = []
    offset = 0
    prims = [p for p in mesh.primitives if (p.mode is None or p.mode == 4)]
    if not prims:
        raise ParseError(f"mesh {mname!r} has no triangle primitive", source=name)
    n_targets = len(prims[0].targets or [])
    for pi, p in enumerate(prims):
        where = f"mesh {mname!r} primitive {pi}"
        attrs = p.attributes
        if attrs.POSITION is None:
            raise ParseError(f"{where}: no POSITION attribute", source=name)
        pos = r.accessor(attrs.POSITION, f"{where} POSITION")[:, :3]
        n = len(pos)
        if p.indices is not None:
            idx = r.accessor(p.indices, f"{where} indices").ravel()
        else:
            idx = np.arange(n, dtype=np.float64)
        if len(idx) % 3:
            raise ParseError(f"{where} indices: {len(idx)} indices is not a whole number of "
                             f"triangles", source=name)
        idx = idx.astype(np.int64)
        if len(idx) and (idx.min() < 0 or idx.max() >= n):
            bad = int(idx[(idx < 0) | (idx >= n)][0])
            raise ParseError(f"{where} indices: vertex index {bad} is out of range ({n} "
                             f"vertices)", source=name)
        positions.append(pos)
        tris.append(idx.reshape(-1, 3) + offset)
        uvs.append(r.accessor(attrs.TEXCOORD_0, f"{where} TEXCOORD_0")[:, :2]
                   if attrs.TEXCOORD_0 is not None else None)
        normals.append(r.accessor(attrs.NORMAL, f"{where} NORMAL")[:, :3]
                       if attrs.NORMAL is not None else None)
        ptargets = p.targets or []
        if len(ptargets) != n_targets:
            raise ParseError(f"{where}: {len(ptargets)} morph targets, primitive 0 has "
                             f"{n_targets}", source=name)
        for ti, t in enumerate(ptargets):
            tname = names[ti] if ti < len(names) else f"target{ti}"
            acc = t.get("POSITION") if isinstance(t, dict) else getattr(t, "POSITION", None)
            if acc is None:
                d = np.zeros((n, 3))
            else:
                d = r.accessor(acc, f"{where} morph target {tname!r} POSITION")[:, :3]
            if len(d) != n:
                raise ParseError(f"{where} morph target {tname!r} POSITION: {len(d)} "
                                 f"displacements for {n} vertices", source=name)
            if len(targets) <= ti:
                targets.append([])
            targets[ti].append(d)
        offset += n
    uv = None if any(u is None for u in uvs) else np.concatenate(uvs)
    if uv is not None:
        uv = np.stack([uv[:, 0], 1.0 - uv[:, 1]], axis=1)
    nrm = None if any(v is None for v in normals) else np.concatenate(normals)
    tnames = [names[i] if i < len(names) else f"target{i}" for i in range(n_targets)]
    if len(set(tnames)) != len(tnames):
        dup = next(t for t in tnames if tnames.count(t) > 1)
        raise ParseError(f"mesh {mname!r}: morph target name {dup!r} appears twice",
                         source=name)
    return MeshData(np.concatenate(positions), np.concatenate(tris), uv, nrm,
                    {t: np.concatenate(d) for t, d in zip(tnames, targets)}, name, mname)
