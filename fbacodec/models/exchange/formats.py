"""Model inputs in the format registry (:mod:`fbacodec.io`): glTF/GLB, OBJ, PLY meshes and the
named default models (``default``, ``default-face``, ``default-body``).

Each loads to a :class:`~fbacodec.scene.files.Scene` like the other scene formats, so that
``fbacodec encode face.glb -o face.bifs`` and ``fbacodec encode default -o face.bifs`` go the
scene way.  Mesh loaders take the model options ``feature_points``, ``mapping``, ``max_error``
and ``amplitude`` (the CLI's ``--feature-points``, ``--mapping``, ``--max-error``,
``--amplitude``); ``meta["model"]`` carries the importer's report (QP bits chosen, targets kept).
Models are coded with DEF names (``meta["use_names"]``): a body's BodyDefTables name their
nodes (``deformation.md`` §4).
"""

from __future__ import annotations

from ...io import SCENE, Format, Input, magic_score, register, register_name

__all__ = ["MODEL_OPTIONS", "MESH_KINDS"]

#: the load options of mesh inputs (keyword names)
MODEL_OPTIONS = ("feature_points", "mapping", "max_error", "amplitude")
MESH_KINDS = ("gltf", "obj", "ply")


def _scene(stream, cfg, kind: str, name: str, report: dict | None = None):
    from ...scene.files import Scene
    meta = {"kind": kind, "source": name, "names": {}, "use_names": True}
    if report is not None:
        meta["model"] = report
    return Scene(stream, cfg, meta)


def _load_mesh(inp: Input, gpac_compat: bool = False, feature_points=None, mapping=None,
               max_error=None, amplitude=None):
    from . import build_mesh_model
    stream, cfg, report = build_mesh_model(inp.data, inp.kind, inp.name, inp.path,
                                           feature_points=feature_points, mapping=mapping,
                                           max_error=max_error, amplitude=amplitude)
    return _scene(stream, cfg, inp.kind, inp.name, report)


def _load_default(inp: Input, gpac_compat: bool = False):
    from ..defaults import default_model
    stream, cfg = default_model(inp.path)
    return _scene(stream, cfg, "default", inp.name)


def _gltf_score(data: bytes, name: str | None) -> int:
    if data.startswith(b"glTF"):
        return 100
    head = data[:4096].lstrip(b"\xef\xbb\xbf \t\r\n")
    return 70 if head.startswith(b"{") and b'"asset"' in head and b'"version"' in head else 0


def _obj_score(data: bytes, name: str | None) -> int:
    head = data[:4096]
    if b"\x00" in head:
        return 0
    lines = [ln.split(None, 1)[0] for ln in head.splitlines() if ln.strip()
             and not ln.lstrip().startswith(b"#")]
    return 40 if lines and all(t in (b"v", b"vt", b"vn", b"f", b"o", b"g", b"s", b"usemtl",
                                     b"mtllib", b"l") for t in lines[:20]) and b"v" in lines else 0


for _f in (
    Format("gltf", "a glTF/GLB mesh model", SCENE, (".gltf", ".glb"), _gltf_score, _load_mesh),
    Format("obj", "an OBJ mesh model", SCENE, (".obj",), _obj_score, _load_mesh),
    Format("ply", "a PLY mesh model", SCENE, (".ply",), magic_score(b"ply\n", b"ply\r\n"),
           _load_mesh),
    Format("default", "a default model (default, default-face, default-body)", SCENE, (),
           lambda data, name: 0, _load_default),
):
    register(_f)
for _name in ("default", "default-face", "default-body"):
    register_name(_name, "default")
