"""The scene side of ``encode`` / ``decode`` / ``stats``: BIFS scenes (.bt / .wrl / scene
JSON) <-> BIFS streams (.bifs / NHNT).  Thin wrappers over :mod:`fbacodec.scene.files`."""

from __future__ import annotations

from pathlib import Path

import click

from ..io import Input
from .common import echo_json, write


class _Lazy:
    """fbacodec.scene.files, imported on first use (the CLI starts without the scene layer)."""

    def __getattr__(self, name):
        from ..scene import files
        return getattr(files, name)


scene_files = _Lazy()

#: the options of ``encode`` that only scene inputs take (refused, by name, for animation)
ENCODE_OPTIONS = ("use_names", "predictive", "gpac_compat", "gpac_pad")
#: the options of ``encode`` that only mesh model inputs take (fbacodec.models.exchange)
MODEL_OPTIONS = ("feature_points", "mapping", "max_error", "amplitude")


def model_input_options(f):
    """The options of a mesh model input (glTF/GLB, OBJ, PLY), for every command that takes a
    MODEL (``encode``, ``animate``): parameters named as :data:`MODEL_OPTIONS`."""
    f = click.option("--amplitude", type=float, metavar="A",
                     help="FAP value at which a morph target without a mapping value is "
                          "reached (default 1024).")(f)
    f = click.option("--max-error", type=click.FloatRange(min=0, min_open=True), metavar="E",
                     help="Largest position/texture-coordinate error of the chosen quantiser, "
                          "in model units (default: bounding-box diagonal / 1000).")(f)
    f = click.option("--mapping", metavar="FILE.json|arkit|arkit-mirror",
                     help="Morph target -> FAP mapping (default: targets named like FAPs; "
                          "ARKit names use the shipped ARKit mapping).")(f)
    return click.option("--feature-points", metavar="FILE.json",
                        help="Feature points of a mesh model: {\"points\": {\"2.1\": VERTEX "
                             "or [x, y, z], ...}} (not needed for the default face's "
                             "topology).")(f)
MESH_KINDS = ("gltf", "obj", "ply")


def _inputs_of(inp: Input) -> list[str]:
    """Every file the input was read from (an NHNT index has two more beside it)."""
    if inp.kind == "nhnt" and inp.path != "-":
        from ..containers.nhnt import NHNT_PARTS, nhnt_base
        return [nhnt_base(inp.path) + ext for ext in NHNT_PARTS]
    return [inp.path]


def encode(inp: Input, output: str, *, use_names: bool = False, predictive: bool = False,
           gpac_compat: bool = False, gpac_pad: bool = False,
           load_options: dict | None = None) -> dict:
    """``fbacodec encode scene.bt -o scene.bifs|scene.nhnt|scene.json|scene.bt``: writes the
    output(s) and returns the report that ``--json`` prints."""
    if Path(output).suffix.lower() == ".fba":
        raise scene_files.SceneFileError(f"{output}: a scene encodes to .bifs or .nhnt (or "
                                         f".json/.bt), not .fba")
    scene = inp.format.load(inp, gpac_compat=gpac_compat, **(load_options or {}))
    # models (mesh imports, default models) keep their DEF names: BodyDefTables name nodes
    use_names = use_names or bool(scene.meta.get("use_names"))
    kind = scene_files._output_kind(output)
    flags = {"use_names": use_names, "predictive": predictive, "gpac_compat": gpac_compat,
             "gpac_pad": gpac_pad}
    files = scene_files.scene_output_files(scene.stream, scene.config, output, kind=kind,
                                           names=scene.meta.get("names"), **flags)
    write(files, inputs=_inputs_of(inp))
    report = {"input": inp.name, "output": [p for p, _ in files],
                  "bytes": sum(len(d) for _, d in files),
              "access_units": len(scene.stream.access_units), **flags}
    if "model" in scene.meta:
        report["model"] = scene.meta["model"]
    if kind in ("bifs", "nhnt"):
        from ..containers.bifsfile import read_bifs_file
        from ..containers.nhnt import parse_nhnt
        encoded = (read_bifs_file(files[0][1]) if kind == "bifs"
                   else parse_nhnt(files[0][1], files[1][1], files[2][1]))
        report.update({"oti": encoded.oti, "config_hex": encoded.dsi.hex(),
                       "au_bytes": [len(d) for d in encoded.payloads]})
    return report


def decode(inp: Input, output: str, fmt: str | None, *, gpac_compat: bool) -> None:
    """``fbacodec decode scene.bifs|scene.nhnt -o scene.json|scene.bt`` (``-`` = scene JSON)."""
    if fmt in ("fap", "bap"):
        raise scene_files.SceneFileError(f"{inp.name}: a scene decodes to .json or .bt, not "
                                         f".{fmt}")
    if output == "-" and fmt is None:
        fmt = "json"
    kind = scene_files._output_kind(output, fmt)
    scene = inp.format.load(inp, gpac_compat=gpac_compat)
    files = scene_files.scene_output_files(scene.stream, scene.config, output, kind=kind,
                                           names=scene.meta.get("names"),
                                           gpac_compat=gpac_compat)
    write(files, inputs=_inputs_of(inp))


def stats(inp: Input, *, as_json: bool, plot_path: str | None) -> None:
    """``fbacodec stats scene.bifs [--json]``."""
    if inp.kind in MESH_KINDS + ("default",):
        # a model input: the stats of the .bifs that 'encode' would write (default options)
        scene = inp.format.load(inp)
        (_, data), = scene_files.scene_output_files(scene.stream, scene.config, "model.bifs",
                                                    kind="bifs", use_names=True)
        st = scene_files.stats_of_bytes(data, "bifs", inp.name)
    else:
        st = scene_files.stats_of_bytes(inp.data, inp.kind, inp.name, inp.path)
    if plot_path is not None:
        from .plot import plot_scene
        write([(plot_path, plot_scene(st, f"{Path(inp.name).name}: {st['total_bits']} bits, "
                                          f"bits per node type"))], inputs=_inputs_of(inp))
    if as_json:
        echo_json(st)
    elif plot_path != "-":
        from ..scene.stats import format_bifs_stats
        click.echo(format_bifs_stats(st, inp.name).rstrip("\n"))
