"""The plain mesh an importer reads: positions, triangles, optional texture coordinates,
normals and morph targets (name -> per-vertex displacement), in file order."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["MeshData"]


@dataclass
class MeshData:
    positions: np.ndarray                  # (n, 3) float64
    triangles: np.ndarray                  # (m, 3) int64
    texcoords: np.ndarray | None = None    # (n, 2), VRML convention (t up)
    normals: np.ndarray | None = None      # (n, 3)
    targets: dict[str, np.ndarray] = field(default_factory=dict)   # name -> (n, 3), in order
    source: str = "<mesh>"
    mesh_name: str = "mesh"
