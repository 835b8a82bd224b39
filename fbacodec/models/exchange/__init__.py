"""Model exchange: meshes (glTF/GLB with morph targets, OBJ, PLY) in, FBA face models out.

* :func:`load_mesh_model` ``(path, *, feature_points=None, mapping=None, max_error=None,
  amplitude=None) -> (BifsStream, BifsConfig)``: read a mesh file and build its face model
  (:mod:`.build`: morph targets -> FaceDefMesh tables, the QP chosen by ``max_error``).
* :func:`mesh_from_bytes`: the plain :class:`~.mesh.MeshData` of a file's bytes
  (:mod:`.gltf` with pygltflib, :mod:`.obj` with trimesh).
* :mod:`.qp`: choosing quantiser bits from an error bound (also used by the default models).
"""

from __future__ import annotations

import os
from pathlib import Path

from ...errors import ParseError
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .mesh import MeshData

__all__ = ["MESH_EXTENSIONS", "load_mesh_model", "mesh_from_bytes", "build_mesh_model",
           "MeshData"]


def __getattr__(name: str):
    if name == "MeshData":                  # numpy-backed: imported on first use
        from .mesh import MeshData
        return MeshData
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

#: extension -> mesh kind
MESH_EXTENSIONS = {".glb": "gltf", ".gltf": "gltf", ".obj": "obj", ".ply": "ply"}


def mesh_from_bytes(data: bytes, kind: str, name: str = "<mesh>",
                    path: str | None = None) -> MeshData:
    """``kind``: ``gltf`` (``.gltf`` or ``.glb``), ``obj`` or ``ply``."""
    if kind == "gltf":
        from .gltf import read_gltf
        return read_gltf(data, name, path)
    if kind in ("obj", "ply"):
        from .obj import read_obj_ply
        return read_obj_ply(data, kind, name)
    raise ParseError(f"not a mesh kind: {kind!r} (gltf, obj, ply)", source=name)


def build_mesh_model(data: bytes, kind: str, name: str = "<mesh>", path: str | None = None, *,
                     feature_points=None, mapping=None, max_error=None, amplitude=None):
    """``(stream, config, report)`` of a mesh file's bytes."""
    from .build import build_face_model
    mesh = mesh_from_bytes(data, kind, name, path)
    return build_face_model(mesh, feature_points=feature_points, mapping=mapping,
                            max_error=max_error, amplitude=amplitude)


def load_mesh_model(path, *, feature_points=None, mapping=None, max_error=None, amplitude=None):
    """``(BifsStream, BifsConfig)``: the face model of a ``.glb``/``.gltf``/``.obj``/``.ply``
    file.  ``feature_points``: a JSON file (or dict) name -> vertex index or [x, y, z] (None:
    only for the default face's topology); ``mapping``: ``"arkit"``, ``"arkit-mirror"``, a JSON
    mapping file or dict (None: targets named like FAPs, or ARKit names); ``max_error``: model
    units (default: bounding-box diagonal / 1000); ``amplitude``: FAP value at which a target
    without a mapping value is reached (default 1024)."""
    path = os.fspath(path)
    kind = MESH_EXTENSIONS.get(Path(path).suffix.lower())
    if kind is None:
        raise ParseError(f"not a mesh file (use {', '.join(MESH_EXTENSIONS)})", source=path)
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        raise ParseError(f"cannot read ({e.strerror or e})", source=path) from None
    stream, cfg, _ = build_mesh_model(data, kind, path, path, feature_points=feature_points,
                                      mapping=mapping, max_error=max_error, amplitude=amplitude)
    return stream, cfg
