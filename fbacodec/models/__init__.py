"""Models: the default face and body, model import, and synthetic models.

* :func:`default_model` ``(name) -> (BifsStream, BifsConfig)``: the decoder's own models
  (``default`` = body with face, ``default-face``, ``default-body``), shipped as ``.bifs``
  package data made by ``scripts/make_default_models.py`` (builders in :mod:`.defaults`).
* :func:`load_mesh_model` ``(path, ...) -> (BifsStream, BifsConfig)``: a face model from a
  glTF/GLB (with morph targets), OBJ or PLY mesh (:mod:`.exchange`).
* ``synthetic_face`` / ``synthetic_body``: deterministic synthetic models for benchmarks and
  test vectors (:mod:`.synthetic`).
"""

from .defaults import MODEL_NAMES, default_model
from .synthetic import FEATURE_POINTS, synthetic_body, synthetic_face

__all__ = ["FEATURE_POINTS", "MODEL_NAMES", "default_model", "load_mesh_model",
           "synthetic_face", "synthetic_body"]


def load_mesh_model(path, *, feature_points=None, mapping=None, max_error=None, amplitude=None):
    """See :func:`fbacodec.models.exchange.load_mesh_model`."""
    from .exchange import load_mesh_model as _load
    return _load(path, feature_points=feature_points, mapping=mapping, max_error=max_error,
                 amplitude=amplitude)
