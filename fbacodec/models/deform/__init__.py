"""The deformation engine of deformation.md §2-4 (FaceDefMesh, FaceDefTransform, BodyDefTable,
BAP joint rotations), vectorised with numpy over vertices and frames.

* :mod:`.face`: FaceDefMesh interval weights, FAP 1/2 amplitudes;
* :mod:`.body`: BodyDefTable key weights, BAP -> joint/axis/sign;
* :mod:`.rotation`: rotations and the Transform matrix;
* :mod:`.engine`: :class:`Deformer` (a model) -> :class:`Frames` (every frame).

    >>> d = Deformer(stream)                   # a decoded scene with Face and/or Body
    >>> frames = d.evaluate(animation)         # all frames at once
    >>> frames.world_points(0)                 # (T, N, 3) vertices of the first mesh
"""

from .body import BAP_SIGNS, INTERPOLATIONS, bap_joint_axes, key_weights
from .engine import CoordTargets, Deformer, Frames, GraphNode, MeshInstance
from .face import high_level_amplitudes, interval_weights

__all__ = ["Deformer", "Frames", "GraphNode", "MeshInstance", "CoordTargets", "interval_weights",
           "high_level_amplitudes", "key_weights", "bap_joint_axes", "BAP_SIGNS",
           "INTERPOLATIONS"]
