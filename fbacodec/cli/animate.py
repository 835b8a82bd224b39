"""``fbacodec animate MODEL STREAM -o OUT``: a face/body model moved by an FBA stream, as glTF or
pictures; and the pictures ``fbacodec demo`` adds (:func:`demo_model_files`)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import click

from .common import CONTEXT, CliError, echo_json, read_input, reporting, write
from .scene import model_input_options

__all__ = ["animate", "demo_model_files", "load_model", "BUILTIN_MODELS"]

#: model names that need no file: the project's default models (fbacodec.models.default_model,
#: when present) and the synthetic ones
BUILTIN_MODELS = ("default", "default-face", "default-body", "synthetic-face", "synthetic-body")
OUTPUT_KINDS = ("glb", "png", "frames")


def load_model(model: str, load_options: dict | None = None):
    """(BifsStream, description) of MODEL: a built-in name, a scene file or a mesh model
    (``load_options``: the mesh import's options, :data:`.scene.MODEL_OPTIONS`)."""
    from .. import models
    from .scene import MESH_KINDS
    options = {k: v for k, v in (load_options or {}).items() if v is not None}

    def no_mesh_options(what: str) -> None:
        if options:
            raise click.UsageError(f"--{next(iter(options)).replace('_', '-')} applies to a "
                                   f"mesh model (.glb, .gltf, .obj, .ply), not {what}")

    if model in BUILTIN_MODELS:
        no_mesh_options(f"the {model} model")
    if model in ("synthetic-face", "synthetic-body"):
        fn = models.synthetic_face if model == "synthetic-face" else models.synthetic_body
        return (fn(3000) if model == "synthetic-face" else fn()), f"the {model} model"
    if model in ("default", "default-face", "default-body"):
        return models.default_model(model)[0], f"the {model} model"
    inp = read_input(model)
    if inp.format.domain != "scene":
        raise CliError(f"{inp.name}: not a model (it is {inp.format.description}); MODEL is a "
                       f".bifs, .bt, .nhnt, scene JSON, .mp4 or mesh (.glb, .gltf, .obj, "
                       f".ply) file, or one of {', '.join(BUILTIN_MODELS)}")
    if inp.kind not in MESH_KINDS:
        no_mesh_options(inp.format.description)
    return inp.format.load(inp, **options).stream, inp.name


def load_stream(path: str, input_format: str | None):
    inp = read_input(path, input_format)
    if inp.format.domain != "animation":
        raise CliError(f"{inp.name}: not an animation (it is {inp.format.description}); STREAM "
                       f"is a .fba, .fap, .bap or frames JSON file")
    return inp.format.load(inp), inp.name


def _output_kind(output: str, fmt: str | None) -> str:
    if fmt:
        return fmt
    if output == "-":
        raise click.UsageError("writing to stdout needs --format glb or --format png")
    ext = Path(output).suffix.lower()
    if ext in (".glb", ".png"):
        return ext[1:]
    if ext == "" or output.endswith(("/", "\\")) or Path(output).is_dir():
        return "frames"
    raise click.UsageError(f"cannot tell the output from {output!r}: use .glb (glTF), .png "
                           f"(contact sheet) or a folder (one PNG per frame), or --format")


def _progress(total: int, label: str, quiet: bool):
    """A click progress bar on stderr for long work (a no-op context when quiet or short)."""
    if quiet or total < 8:
        class _Null:
            def __enter__(self):
                return self

            def __exit__(self, *a):
                return False

            def update(self, n):
                pass
        return _Null()
    return click.progressbar(length=total, label=label, file=sys.stderr, show_eta=True)


def render_outputs(frames, kind: str, output: str, *, title: str, width: int, height: int,
                   yaw: float, pitch: float, count: int, columns: int, quiet: bool) -> list:
    """[(path, bytes), ...] for a Frames: one .glb, one contact sheet, or a PNG per frame."""
    from ..models import render
    if kind == "glb":
        from ..models.exchange.gltf_export import export_glb
        return [(output, export_glb(frames, name=title))]
    idx = (render.pick_frames(frames.nframes, count) if kind == "png"
           else list(range(frames.nframes)))
    with _progress(len(idx), "rendering", quiet) as bar:
        images = render.render_frames(frames, idx, width=width, height=height, yaw=yaw,
                                      pitch=pitch, progress=bar.update)
    if kind == "png":
        labels = [f"frame {i}  t={frames.times[i]:.2f}s" for i in idx]
        sheet = render.contact_sheet(images, labels, columns=columns, title=title)
        return [(output, render.png_bytes(sheet))]
    digits = max(5, len(str(frames.nframes - 1)))
    return [(str(Path(output) / f"frame_{i:0{digits}d}.png"), render.png_bytes(img))
            for i, img in zip(idx, images)]


def _animatable(deformer, anim) -> list[str]:
    """Warnings when the stream drives nothing of the model."""
    notes = []
    has_face = bool(deformer.face_transforms) or any(
        src[0] == "fdm" for ct in deformer.coords.values() for src in ct._sources)
    has_body = bool(deformer.joints) or any(
        src[0] == "bdt" for ct in deformer.coords.values() for src in ct._sources)
    if anim.face is not None and anim.body is None and not has_face:
        notes.append("the stream has only FAPs but the model has no FaceDefTables: nothing moves")
    if anim.body is not None and anim.face is None and not has_body:
        notes.append("the stream has only BAPs but the model has no H-Anim joints or "
                     "BodyDefTables: nothing moves")
    return notes


@click.command(context_settings=CONTEXT)
@click.argument("model", metavar="MODEL")
@click.argument("stream", metavar="STREAM")
@click.option("-o", "--output", required=True, metavar="OUT",
              help="OUT.glb: glTF 2.0 animation; OUT.png: contact sheet of rendered frames; a "
                   "folder (existing, or a name without extension): one PNG per frame; '-' = "
                   "stdout (with --format).")
@click.option("--format", "fmt", type=click.Choice(OUTPUT_KINDS),
              help="Output kind, overriding the name of OUT (frames = a folder of PNGs).")
@click.option("--bap-signs", type=click.Choice(["greta", "visage"]), default="greta",
              show_default=True,
              help="Sign convention of BAP rotations: greta (models.md §3.3, right-handed about "
                   "the joint's +axis) or visage (flexion/tilt/pivot about -X, twisting -Y, "
                   "wrist flexion -Z).")
@click.option("--body-interpolation", type=click.Choice(["paper", "inverse-distance"]),
              default="paper", show_default=True,
              help="BodyDefTable interpolation: paper (the standard's rule) or "
                   "inverse-distance (exact at the keys).")
@click.option("--translation-unit", type=float, default=1e-3, show_default=True,
              help="Model units per unit of BAP 181-183 (HumanoidRoot translation); 1e-3 = "
                   "millimetres in a model in metres.")
@click.option("--frames", "count", type=click.IntRange(1, 64), default=12, show_default=True,
              help="Frames on a contact sheet (spread evenly, first and last included).")
@click.option("--columns", type=click.IntRange(1, 16), default=4, show_default=True,
              help="Columns of a contact sheet.")
@click.option("--size", default="320x400", show_default=True, metavar="WxH",
              help="Size of each rendered frame in pixels.")
@click.option("--yaw", type=float, default=None,
              help="Camera turn about the vertical axis in degrees (default 18 for a face, 0 "
                   "for a body).")
@click.option("--pitch", type=float, default=0.0, show_default=True,
              help="Camera tilt in degrees (positive looks from above).")
@click.option("--input-format", "input_format",
              type=click.Choice(["fba", "fap", "bap", "frames"]),
              help="Type of STREAM when its name or content does not tell (e.g. stdin).")
@click.option("--json", "as_json", is_flag=True,
              help="Print a machine-readable report (frames, duration, meshes, targets, outputs).")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar.")
@model_input_options
def animate(model, stream, output, fmt, bap_signs, body_interpolation, translation_unit, count,
            columns, size, yaw, pitch, input_format, as_json, quiet, feature_points, mapping,
            max_error, amplitude):
    """Move a face/body model by an FBA stream and write it as glTF or pictures.

    MODEL is a scene with a Face (FDP with featurePointsCoord and FaceDefTables) and/or a Body
    (BDP: H-Anim joints as DEF'd Transforms, BodyDefTables): a .bifs, .bt, .nhnt or scene JSON
    file, a mesh model (.glb/.gltf with morph targets, .obj, .ply: imported as 'fbacodec
    encode' does, with the mesh options below), or 'default' (the default body with its face),
    'default-face', 'default-body', 'synthetic-face', 'synthetic-body'.  STREAM is a .fba,
    .fap, .bap or frames JSON file ('-' = stdin).  The deformation follows deformation.md:
    FaceDefMesh trajectories,
    FaceDefTransforms, BodyDefTables and BAP joint rotations.

    The .glb plays at the stream's frame rate in any glTF viewer: FaceDefMesh intervals and
    BodyDefTable keys are morph targets with per-frame weights, Transforms and joints are node
    animations (exact: no per-frame vertex data).  Pictures are rendered headless by a numpy
    z-buffer rasterizer.

    \b
    Examples:
      fbacodec animate default anger.fap -o anger.glb
      fbacodec animate default anger.fap -o anger.png --frames 16
      fbacodec animate face.bifs anger.fba -o frames/          # one PNG per frame
      fbacodec animate body.bt walk.bap -o walk.glb --bap-signs visage
      fbacodec decode anger.fba -o - | fbacodec animate face.bt - -o anger.glb
    """
    with reporting():
        kind = _output_kind(output, fmt)
        try:
            w, h = (int(v) for v in size.lower().split("x"))
            if not (16 <= w <= 4096 and 16 <= h <= 4096):
                raise ValueError
        except ValueError:
            raise click.BadParameter(f"{size!r} is not WxH with 16..4096 pixels each",
                                     param_hint="'--size'") from None
        if not translation_unit > 0:
            raise click.BadParameter("must be positive", param_hint="'--translation-unit'")
        t0 = time.perf_counter()
        from ..models.deform import Deformer
        scene, model_name = load_model(model, {"feature_points": feature_points,
                                                "mapping": mapping, "max_error": max_error,
                                                "amplitude": amplitude})
        anim, stream_name = load_stream(stream, input_format)
        deformer = Deformer(scene, bap_signs=bap_signs, body_interpolation=body_interpolation,
                            translation_unit=translation_unit)
        for note in _animatable(deformer, anim):
            click.echo(f"fbacodec: warning: {note}", err=True)
        frames = deformer.evaluate(anim)
        if frames.nframes == 0:
            raise CliError(f"{stream_name}: the stream has no frames")
        if yaw is None:
            yaw = 18.0 if deformer.faces and not deformer.joints else 0.0
        title = f"{Path(model_name).name} / {Path(stream_name).name}"
        outputs = render_outputs(frames, kind, output, title=title, width=w, height=h, yaw=yaw,
                                 pitch=pitch, count=count, columns=columns,
                                 quiet=quiet or as_json)
        if kind == "frames":
            Path(output).mkdir(parents=True, exist_ok=True)
        inputs = [p for p in (model, stream) if p not in BUILTIN_MODELS]
        write(outputs, inputs=inputs)
        duration = float(frames.times[-1]) if frames.nframes else 0.0
        report = {"model": model_name, "stream": stream_name, "frames": frames.nframes,
                  "frame_rate": frames.frame_rate, "duration_s": duration,
                  "meshes": len(deformer.instances),
                  "vertices": int(sum(len(deformer.coords[id(i.coordinate)].neutral)
                                      for i in deformer.instances)),
                  "morph_targets": int(sum(len(c.indices) for c in deformer.coords.values())),
                  "animated_transforms": len(frames.rotations), "output_kind": kind,
                  "outputs": [p for p, _ in outputs],
                  "seconds": round(time.perf_counter() - t0, 3)}
        if as_json:
            echo_json(report)
        elif output != "-":
            what = {"glb": "glTF", "png": "contact sheet", "frames": f"{len(outputs)} PNGs"}[kind]
            click.echo(f"fbacodec: wrote {output} ({what}): {frames.nframes} frames at "
                       f"{frames.frame_rate:g} fps, {duration:.2f} s", err=True)


def demo_model_files(animation, *, quiet: bool = True) -> list[tuple[str, bytes]]:
    """The files ``fbacodec demo`` adds: the default face and body (the synthetic ones until
    the default models are in the build) moved by the demo animation, as a contact sheet and a
    .glb each: ``demo-face.png``, ``demo-face.glb``, ``demo-body.png``, ``demo-body.glb`` (or
    ``demo-model.*`` for a default model holding both)."""
    from ..models.deform import Deformer
    jobs = [("demo-model", "default", 0.0)]
    files = []
    for base, name, yaw in jobs:
        scene, label = load_model(name)
        frames = Deformer(scene).evaluate(animation)
        title = f"{label} / fbacodec demo animation"
        files += render_outputs(frames, "png", base + ".png", title=title, width=240,
                                height=300, yaw=yaw, pitch=0.0, count=12, columns=6, quiet=quiet)
        files += render_outputs(frames, "glb", base + ".glb", title=title, width=0, height=0,
                                yaw=0, pitch=0, count=0, columns=0, quiet=True)
    return files
