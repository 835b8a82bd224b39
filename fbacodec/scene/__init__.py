"""The scene layer above the BIFS codec: the scene model, its text forms, comparison, stats.

* :mod:`.model`: the scene model (``Node``, the BIFS commands, ``AccessUnit``, ``BifsStream``,
  ``BifsConfig``) that the codec in :mod:`fbacodec.bifs` decodes into and encodes from;
* :mod:`.bt`: reading BT text (MP4Box's scene text) and VRML97; :mod:`.btdump`: writing it;
* :mod:`.scenejson`: scene JSON (``"format": "fbacodec-scene"``, docs/scene-json.md);
* :mod:`.compare`: semantic comparison of two scenes;
* :mod:`.stats`: where the bits of a BIFS stream go;
* :mod:`.files`: load / save / convert scene files of every kind.

Only the model is imported here: the model is what the codec below needs, the rest sits above
the codec and is imported on use.
"""

from .model import (AccessUnit, BifsConfig, BifsStream, Node, SceneReplace)

__all__ = ["AccessUnit", "BifsConfig", "BifsStream", "Node", "SceneReplace"]
