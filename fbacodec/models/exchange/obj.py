"""OBJ and PLY meshes, read with trimesh (positions, triangles, texture coordinates).

OBJ/PLY carry no morph targets: the imported model has its mesh and feature points and no
deformation tables (give a glTF with morph targets for those).  Vertices keep the file's order
(``process=False``, ``maintain_order=True``), so feature point vertex indices refer to the
file's vertices; an OBJ whose vertices have several texture coordinates is split by trimesh,
which then renumbers them (give such a model's feature points as coordinates).
"""

from __future__ import annotations

import io

import numpy as np

from ...errors import ParseError
from .mesh import MeshData

__all__ = ["read_obj_ply"]


def read_obj_ply(data: bytes, kind: str, name: str = "<mesh>") -> MeshData:
    import trimesh
    try:
        loaded = trimesh.load(io.BytesIO(data), file_type=kind, process=False, force="mesh",
                              maintain_order=True)
    except Exception as e:                                # trimesh raises many kinds
        raise ParseError(f"not a readable .{kind} mesh ({type(e).__name__}: {e})",
                         source=name) from None
    verts = np.asarray(getattr(loaded, "vertices", np.zeros((0, 3))), dtype=np.float64)
    faces = np.asarray(getattr(loaded, "faces", np.zeros((0, 3))), dtype=np.int64)
    if len(verts) == 0 or len(faces) == 0:
        raise ParseError(f"no triangles in this .{kind} file", source=name)
    if faces.min() < 0 or faces.max() >= len(verts):
        raise ParseError(f"face vertex index {int(faces.max())} is out of range "
                         f"({len(verts)} vertices)", source=name)
    uv = getattr(getattr(loaded, "visual", None), "uv", None)
    uv = None if uv is None or len(uv) != len(verts) else np.asarray(uv, dtype=np.float64)
    return MeshData(verts, faces, uv, None, {}, name, kind)
