"""Models: the default face and body, model import, and synthetic models.

* :func:`default_model` ``(name) -> (BifsStream, BifsConfig)``: the decoder's own models
  (``default`` = body with face, ``default-face``, ``default-body``), shipped as ``.bifs``
  package data made by ``scripts/make_default_models.py`` (builders in :mod:`.defaults`).
* :func:`load_mesh_model` ``(path, ...) -> (BifsStream, BifsConfig)``: a face model from a
  glTF/GLB (with morph targets), OBJ or PLY mesh (:mod:`.exchange`).
* ``synthetic_face`` / ``synthetic_body``: deterministic synthetic models for benchmarks and
  test vectors (:mod:`.synthetic`).
"""

import importlib

#: public name -> submodule (imported on first use, PEP 562: the format registry imports
#: :mod:`.exchange.formats` at start-up and must not pay for the model builders)
_EXPORTS = {"MODEL_NAMES": ".defaults", "default_model": ".defaults",
            "FEATURE_POINTS": ".synthetic", "synthetic_body": ".synthetic",
            "synthetic_face": ".synthetic"}


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'fbacodec.models' has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


__all__ = ["FEATURE_POINTS", "MODEL_NAMES", "default_model", "load_mesh_model",
           "synthetic_face", "synthetic_body"]


def load_mesh_model(path, *, feature_points=None, mapping=None, max_error=None, amplitude=None):
    """See :func:`fbacodec.models.exchange.load_mesh_model`."""
    from .exchange import load_mesh_model as _load
    return _load(path, feature_points=feature_points, mapping=mapping, max_error=max_error,
                 amplitude=amplitude)
