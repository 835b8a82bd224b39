"""The MP4 side of ``encode`` / ``decode`` / ``stats``: a scene and its animation in one file.

* ``fbacodec encode MODEL [--animation anim.fap|.bap|.json|.fba ...] [--carriage bifs-anim]
  -o scene.mp4|scene.nhnt|scene.bifs`` (:func:`encode`);
* ``fbacodec decode scene.mp4 -o scene.json|scene.bt`` (the scene) or ``-o frames.fap|.bap`` /
  ``--frames -o frames.json`` (the animation track) (:func:`decode`);
* ``fbacodec stats scene.mp4`` (:func:`stats`, :mod:`fbacodec.containers.mp4.stats`).
"""

from __future__ import annotations

from pathlib import Path

import click

from ..io import Input
from .common import CliError, echo_json, read_input, write

#: the options of ``encode`` that only a scene with an animation takes
ANIMATION_OPTIONS = ("animation_paths", "carriage")
CARRIAGES = ("bifs-anim",)


def wants_mp4_encode(output: str | None, animation_paths) -> bool:
    return bool(animation_paths) or (output is not None and output != "-"
                                     and Path(output).suffix.lower() == ".mp4")


def _animation(paths: list[str], bap_steps: str):
    """One Animation from the --animation inputs (frames files or .fba streams)."""
    from ..animation import merge_animations
    from ..errors import EncodeError
    loaded = []
    for p in paths:
        inp = read_input(p)
        if inp.format.domain != "animation":
            raise CliError(f"{inp.name}: --animation takes .fap, .bap, frames JSON or .fba, not "
                           f"{inp.format.description}")
        if inp.kind == "fba":
            loaded.append((inp.name, inp.format.load(inp, bap_step_table=bap_steps)))
        else:
            loaded.append((inp.name, inp.format.load(inp)))
    try:
        return merge_animations(loaded), [i for i in paths]
    except EncodeError as e:
        raise click.UsageError(str(e)) from None


def encode(inp: Input, output: str, animation_paths, *, carriage: str | None, fba_options: dict,
           use_names: bool, predictive: bool, gpac_compat: bool, gpac_pad: bool) -> dict:
    from ..containers.mp4.movie import animated_scene_files
    from ..fba import FbaEncoderOptions
    if carriage not in (None, *CARRIAGES):
        raise click.UsageError(f"--carriage {carriage}: only bifs-anim is written")
    anim, sources = (_animation(list(animation_paths), fba_options.get("bap_step_table",
                                                                        "active"))
                     if animation_paths else (None, []))
    scene = inp.format.load(inp, gpac_compat=gpac_compat)
    movie = scene.meta.get("movie")
    if movie is not None and movie.animations and not animation_paths:
        import warnings
        from ..errors import FormatWarning
        warnings.warn(f"{inp.name}: its animation track is not carried over (only the scene is "
                      f"re-encoded; give --animation to add frames)", FormatWarning)
    files, report = animated_scene_files(
        scene, anim, output, fba_options=FbaEncoderOptions(**fba_options), use_names=use_names,
        predictive=predictive, gpac_compat=gpac_compat, gpac_pad=gpac_pad)
    write(files, inputs=[inp.path, *sources])
    report.update(input=inp.name, animation_inputs=sources, carriage="bifs-anim" if anim else None)
    return report


def decode(inp: Input, output: str, fmt: str | None, *, frames: bool, gpac_compat: bool,
           dialect, bap_out, fap_out, bap_dialect, bap_steps) -> None:
    """An MP4 to its scene (.json/.bt) or, with .fap/.bap/--frames, its animation frames."""
    from .animation import check_dialect, output_kind
    ext = Path(output).suffix.lower() if output != "-" else ""
    if frames or fmt in ("fap", "bap") or ext in (".fap", ".bap"):
        from ..containers.mp4.movie import load_mp4
        from ..formats import animation_output_files
        kind = output_kind(output, fmt)
        check_dialect(kind, dialect)
        movie = load_mp4(inp.data, inp.name, gpac_compat=gpac_compat, bap_step_table=bap_steps)
        anim = movie.animation()
        outputs = animation_output_files(anim, kind, output, dialect=dialect, bap_path=bap_out,
                                         fap_path=fap_out, bap_dialect=bap_dialect)
        write(outputs, inputs=[inp.path])
        return
    for name, value in (("--bap-out", bap_out), ("--fap-out", fap_out), ("--dialect", dialect)):
        if value is not None:
            raise click.UsageError(f"{name} applies to animation outputs (.fap/.bap/--frames)")
    from . import scene
    scene.decode(inp, output, fmt, gpac_compat=gpac_compat)


def stats(inp: Input, *, as_json: bool, plot_path: str | None) -> None:
    from ..containers.mp4.stats import format_mp4_stats, mp4_stats
    st = mp4_stats(inp.data, inp.name)
    if plot_path is not None:
        from .plot import plot_mp4
        write([(plot_path, plot_mp4(st))], inputs=[inp.path])
    if as_json:
        echo_json(st, indent=1)
    elif plot_path != "-":
        click.echo(format_mp4_stats(st).rstrip("\n"))
