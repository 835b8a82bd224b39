"""``fbacodec encode``, ``decode`` and ``stats``: one command each for every kind of input.

Each command reads its inputs through the format registry (:mod:`fbacodec.io`), refuses the
options that belong to another kind of input (by name), and hands the work to the module of the
input's domain: :mod:`.animation` (frames <-> .fba) or :mod:`.scene` (scenes <-> BIFS).
"""

from __future__ import annotations

from pathlib import Path

import click

from ..io import SCENE
from . import animation, mp4, scene
from .common import (CONTEXT, GroupedCommand, check_output, echo_json, input_format_option,
                     read_input, refuse_options, reporting)

ANIMATION_IN = "Animation input options (.fap / .bap / frames JSON -> .fba)"
SCENE_IN = "Scene input options (.bt / .wrl / scene JSON / .bifs / .nhnt / .mp4)"
MODEL_IN = "Model input options (.glb / .gltf / .obj / .ply)"
MP4_OUT = "Scene + animation options (MODEL --animation FRAMES -o .mp4 / .nhnt / .bifs)"
FBA_IN = "FBA stream options (.fba -> .fap / .bap / .json)"


@click.command(context_settings=CONTEXT, cls=GroupedCommand, groups={
    ANIMATION_IN: animation.ENCODE_OPTIONS, SCENE_IN: scene.ENCODE_OPTIONS,
    MODEL_IN: scene.MODEL_OPTIONS, MP4_OUT: mp4.ANIMATION_OPTIONS})
@click.argument("inputs", nargs=-1, required=True, metavar="INPUT...")
@click.option("--animation", "animation_paths", multiple=True, metavar="FRAMES",
              help="Frames (.fap, .bap, frames JSON or .fba; twice for face and body) to "
                   "animate the scene INPUT's Face/Body nodes with, in the same file (the "
                   "animation options above apply to them).")
@click.option("--carriage", type=click.Choice(mp4.CARRIAGES), default=None,
              help="How the frames travel beside the scene: bifs-anim (the default, the only "
                   "one written): a BIFS-Anim stream.")
@click.option("-o", "--output", metavar="FILE",
              help="Output ('-' = stdout): .fba for animation; .bifs, .nhnt, .json or .bt for a "
                   "scene. Default: the first INPUT with extension .fba (animation) or .bifs "
                   "(scene).")
@click.option("--bap", "bap_path", metavar="FILE.bap",
              help="Body animation to put in the same stream as a face INPUT.")
@click.option("--fap-quant", type=click.IntRange(0, 31), default=1, show_default=True,
              help="FAP quantiser scale (0 = lossless, larger = coarser and smaller).")
@click.option("--bap-quant", type=click.IntRange(0, 31), default=1, show_default=True,
              help="BAP quantiser index into bap_pred_scale (0 = lossless).")
@click.option("--intra-period", type=click.IntRange(1, None), metavar="N",
              help="Force an intra plane at least every N frames (random access). "
                   "Default: only at the start and when the mask must change.")
@click.option("--kbps", type=click.FloatRange(min=0, min_open=True), metavar="TARGET",
              help="Choose the quantiser per intra period to meet TARGET kbit/s; "
                   "reports what it got on stderr (or in --json).")
@click.option("--ranges", type=click.Choice(["tight", "default"]), default="tight",
              show_default=True,
              help="'tight': the smallest min/max ranges that fit the data; 'default': the "
                   "standard's default ranges, all tables in every intra plane (the naive "
                   "encoding, for comparison).")
@click.option("--no-skip", is_flag=True,
              help="Code every frame, even one identical to the last reconstruction.")
@click.option("--bap-steps", type=click.Choice(["active", "standard"]), default="active",
              show_default=True, help="BAP step table (BQP): 'active' carries +-pi at any "
                                      "quantiser; 'standard' is the table so labelled.")
@click.option("--plane-start-codes", is_flag=True,
              help="Write a plane start code before every intra plane.")
@click.option("--use-names", is_flag=True,
              help="Transmit DEF names (MP4Box -def). Without it a scene's DEF names are "
                   "dropped (USE by name becomes USE by node ID), with a warning.")
@click.option("--predictive", is_flag=True,
              help="Code eligible MF fields predictively (usePredictiveMFField).")
@click.option("--gpac-compat", is_flag=True,
              help="Reproduce GPAC's encoder quirks, for bit-exact comparison with MP4Box.")
@click.option("--gpac-pad", is_flag=True,
              help="Pad access units where GPAC's decoder would misread their end.")
@scene.model_input_options
@click.option("--json", "as_json", is_flag=True,
              help="Print the encoder's report as JSON on stdout.")
@click.option("-v", "--verbose", is_flag=True, help="Print a one-line summary on stderr.")
@input_format_option()
@click.pass_context
def encode(ctx, inputs, output, animation_paths, carriage, bap_path, fap_quant, bap_quant,
           intra_period, kbps, ranges,
           no_skip, bap_steps, plane_start_codes, use_names, predictive, gpac_compat, gpac_pad,
           feature_points, mapping, max_error, amplitude, as_json, verbose, input_format):
    """Encode animation frames into an FBA stream, or a scene into a BIFS stream.

    INPUT is a .fap (face), a .bap (body) or a frames JSON file (face and/or body); give a face
    and a body (as two INPUTs or with --bap) to code both in one stream.  Tracks with different
    frame numbers are coded on the union of their frames.  A scene (.bt, .wrl, scene JSON, or
    a .bifs/.nhnt to re-encode) encodes to .bifs or .nhnt (default .bifs), or converts to
    scene JSON or BT.  A mesh model (.glb/.gltf with morph targets, .obj, .ply) becomes an
    MPEG-4 face model; 'default', 'default-face' and 'default-body' name the built-in models.

    \b
    Examples:
      fbacodec encode anger.fap -o anger.fba
      fbacodec encode wave.bap -o wave.fba --bap-quant 4
      fbacodec encode face.fap --bap body.bap -o both.fba
      fbacodec encode anim.json -o anim.fba --intra-period 50 --kbps 4
      cat anger.fap | fbacodec encode - -o - > anger.fba
      fbacodec encode face.bt -o face.bifs --use-names
      fbacodec encode face.bt -o face.nhnt --gpac-compat     # MP4Box's bytes
      fbacodec encode default -o default.bifs
      fbacodec encode face.glb -o face.bifs --feature-points face-fp.json --mapping arkit
    """
    with reporting():
        paths = list(inputs) + ([bap_path] if bap_path else [])
        if paths.count("-") > 1:
            raise click.UsageError("stdin ('-') can be given only once")
        if output == "-" and as_json:
            raise click.UsageError("--json prints on stdout: give -o FILE, not -o -")
        if output is not None:
            check_output(output, paths)
        ins = [read_input(p, input_format) for p in paths]
        if bap_path and ins[-1].kind != "bap" and not input_format:
            raise click.UsageError(f"--bap expects a .bap file, not "
                                   f"{ins[-1].format.description}")
        is_scene = any(i.format.domain == SCENE for i in ins)
        if output is None:
            if paths[0] == "-":
                raise click.UsageError("give -o/--output when the input is stdin")
            output = str(Path(paths[0]).with_suffix(".bifs" if is_scene else ".fba"))
            check_output(output, paths)
        if not is_scene:
            refuse_options(ctx, mp4.ANIMATION_OPTIONS, "animation frames (they are the "
                                                       "--animation of a scene INPUT)")
        if is_scene and mp4.wants_mp4_encode(output, animation_paths):
            if len(ins) > 1:
                raise click.UsageError("a scene is encoded on its own (one INPUT); its frames "
                                       "go in --animation")
            if not animation_paths:
                refuse_options(ctx, animation.ENCODE_OPTIONS, "a scene without --animation")
            refuse_options(ctx, ("bap_path",), "a scene (give the body as a second "
                                               "--animation)")
            report = mp4.encode(ins[0], output, animation_paths, carriage=carriage,
                                fba_options=dict(fap_quant=fap_quant, bap_quant=bap_quant,
                                                 intra_period=intra_period, kbps=kbps,
                                                 ranges=ranges, skip=not no_skip,
                                                 bap_step_table=bap_steps),
                                use_names=use_names, predictive=predictive,
                                gpac_compat=gpac_compat, gpac_pad=gpac_pad)
            if as_json:
                echo_json(report)
            elif verbose:
                click.echo(f"fbacodec: wrote {', '.join(report['output'])}", err=True)
            return
        if is_scene:
            refuse_options(ctx, animation.ENCODE_OPTIONS + ("carriage",), "a scene")
            if len(ins) > 1:
                raise click.UsageError("a scene is encoded on its own (one INPUT)")
            if ins[0].kind not in scene.MESH_KINDS:
                refuse_options(ctx, scene.MODEL_OPTIONS, ins[0].format.description)
            model = {"feature_points": feature_points, "mapping": mapping,
                     "max_error": max_error, "amplitude": amplitude}
            report = scene.encode(ins[0], output, use_names=use_names, predictive=predictive,
                                  gpac_compat=gpac_compat, gpac_pad=gpac_pad,
                                  load_options={k: v for k, v in model.items() if v is not None})
            if as_json:
                echo_json(report)
            elif verbose:
                click.echo(f"fbacodec: wrote {output}", err=True)
            return
        refuse_options(ctx, scene.ENCODE_OPTIONS + scene.MODEL_OPTIONS, "animation frames")
        animation.encode(ins, output, as_json=as_json, verbose=verbose, fap_quant=fap_quant,
                         bap_quant=bap_quant, intra_period=intra_period, kbps=kbps,
                         ranges=ranges, skip=not no_skip, bap_step_table=bap_steps,
                         plane_start_codes=plane_start_codes)


@click.command(context_settings=CONTEXT, cls=GroupedCommand, groups={
    FBA_IN: animation.DECODE_OPTIONS, "Scene options (.bifs / .nhnt / .mp4 -> .json / .bt)":
    ("gpac_compat",), "MP4 options (.mp4 -> frames)": ("frames",)})
@click.argument("input", metavar="INPUT")
@click.option("-o", "--output", required=True, metavar="FILE",
              help="Output file: .fap, .bap or .json for an FBA stream, .json or .bt for a scene "
                   "(format from the extension), '-' = stdout (JSON unless --format says "
                   "otherwise).")
@click.option("--format", "fmt", type=click.Choice(["fap", "bap", "json", "bt"]),
              help="Output format, overriding the extension (bt: scenes only).")
@click.option("--dialect", metavar="NAME",
              help="Writer dialect of the output: .fap 2.1 (default), 2.0, xface, greta, strict; "
                   ".bap 3.2 (default), 3.1, greta.")
@click.option("--bap-out", metavar="FILE.bap",
              help="Where the body goes when the stream has face and body and the output is "
                   ".fap (default: beside it, same name with .bap).")
@click.option("--fap-out", metavar="FILE.fap",
              help="Where the face goes when the stream has face and body and the output is "
                   ".bap (default: beside it, same name with .fap).")
@click.option("--bap-dialect", type=click.Choice(["3.2", "3.1", "greta"]), default="3.2",
              show_default=True, help="Dialect of the .bap written beside a .fap output.")
@click.option("--strict", is_flag=True,
              help="Treat recoverable stream oddities (wrong marker bits...) as errors.")
@click.option("--bap-steps", type=click.Choice(["active", "standard"]), default="active",
              show_default=True, help="BAP step table the stream was encoded with (it is not "
                                      "signalled in the stream).")
@click.option("--gpac-compat", is_flag=True,
              help="Decode as GPAC does where it deviates (bifs.md).")
@click.option("--frames", is_flag=True,
              help="MP4: decode the animation track to frames (.json = frames JSON); without "
                   "it .json/.bt get the scene (.fap/.bap always get the frames).")
@input_format_option()
@click.pass_context
def decode(ctx, input, output, fmt, dialect, bap_out, fap_out, bap_dialect, strict, bap_steps,
           gpac_compat, frames, input_format):
    """Decode an FBA stream into animation frames, or a BIFS stream into a scene.

    The output format comes from the extension of -o (.fap, .bap, .json; .json or .bt for a
    scene) or --format.  A stream with face and body written as .fap puts the body beside it as
    a .bap (or in --bap-out), and as .bap the face beside it as a .fap (or in --fap-out); .json
    holds both in one file.  On stdout ('-') a two-track stream needs .json or
    --bap-out/--fap-out.  Both files of a pair are written together or not at all.

    \b
    Examples:
      fbacodec decode anger.fba -o anger.fap
      fbacodec decode anger.fba -o anger.fap --dialect xface
      fbacodec decode both.fba -o both.json
      fbacodec decode both.fba -o face.fap --bap-out body.bap
      fbacodec decode anger.fba -o - | less
      fbacodec decode face.bifs -o face.bt
    """
    with reporting():
        check_output(output, [input])
        for extra in (bap_out, fap_out):
            if extra is not None:
                check_output(extra, [input])
        inp = read_input(input, input_format, default="fba")
        if inp.kind == "mp4":
            refuse_options(ctx, ("strict",), "an MP4 file")
            mp4.decode(inp, output, fmt, frames=frames, gpac_compat=gpac_compat,
                       dialect=dialect, bap_out=bap_out, fap_out=fap_out,
                       bap_dialect=bap_dialect, bap_steps=bap_steps)
            return
        refuse_options(ctx, ("frames",), f"{inp.format.description} (MP4 files only)")
        if inp.format.domain == SCENE:
            refuse_options(ctx, ("bap_out", "fap_out", "bap_dialect", "strict", "bap_steps"),
                           "a scene")
            if dialect is not None:
                raise click.UsageError("--dialect does not apply to a scene")
            scene.decode(inp, output, fmt, gpac_compat=gpac_compat)
            return
        refuse_options(ctx, ("gpac_compat",), "an FBA stream")
        animation.decode(inp, output, fmt, dialect=dialect, bap_out=bap_out, fap_out=fap_out,
                         bap_dialect=bap_dialect, strict=strict, bap_steps=bap_steps)


@click.command(context_settings=CONTEXT)
@click.argument("input", metavar="INPUT", required=False)
@click.option("--json", "as_json", is_flag=True,
              help="Machine-readable statistics on stdout: total_bits (= 8 x file size) and "
                   "groupings that each sum to it (FBA: by_kind, by_plane_type, by_stream, "
                   "by_group; scenes: by_part, by_node_type, by_field, ...).")
@click.option("--plot", "plot_path", metavar="FILE.png",
              help="Also draw a PNG: FBA: bits per frame over time (intra planes marked) and "
                   "per FAP/BAP group; scene: bits per node type and field; MP4: per track, "
                   "and the animation's bits per frame and group.")
@click.option("--strict", is_flag=True, help="Decode strictly (see 'decode --help').")
@click.option("--compare", "compare_paths", nargs=2, metavar="A B",
              help="Set two encodings side by side (size, frames, kbit/s) instead of INPUT; "
                   "with --source also their reconstruction error.")
@click.option("--source", "source_path", metavar="FRAMES",
              help="With --compare: the original frames (.fap, .bap, frames JSON).")
@input_format_option()
@click.pass_context
def stats(ctx, input, as_json, plot_path, strict, compare_paths, source_path, input_format):
    """Show where the bits of an FBA stream or a BIFS scene go.

    FBA: frames, duration, bit-rate, bits per frame (min / median / max over coded planes),
    intra vs inter planes, header vs data, and the bits of every FAP group and BAP group.
    Scenes: bits per part, node type and field, quantised / raw / predictive, per access unit
    (a .bt or scene JSON is encoded first, with the default options).

    \b
    Examples:
      fbacodec stats anger.fba
      fbacodec stats anger.fba --json | python3 -m json.tool
      fbacodec stats anger.fba --plot anger-bits.png
      fbacodec stats face.bifs --plot face-bits.png
      fbacodec stats scene.mp4 --json
      fbacodec stats --compare q1.fba q8.mp4 --source anger.fap
    """
    with reporting():
        if compare_paths:
            if input is not None:
                raise click.UsageError("give either INPUT or --compare A B")
            refuse_options(ctx, ("plot_path", "strict", "input_format"), "--compare")
            from .compare import compare
            compare(compare_paths, source_path, as_json)
            return
        if input is None:
            raise click.UsageError("missing INPUT (or --compare A B)")
        refuse_options(ctx, ("source_path",), "stats without --compare")
        if plot_path is not None:
            check_output(plot_path, [input], "plot")
            if plot_path == "-" and as_json:
                raise click.UsageError("--json and --plot - both want stdout")
        inp = read_input(input, input_format, default="fba")
        if inp.kind == "mp4":
            refuse_options(ctx, ("strict",), "an MP4 file")
            mp4.stats(inp, as_json=as_json, plot_path=plot_path)
            return
        if inp.format.domain == SCENE:
            refuse_options(ctx, ("strict",), "a scene")
            scene.stats(inp, as_json=as_json, plot_path=plot_path)
            return
        animation.stats(inp, as_json=as_json, plot_path=plot_path, strict=strict)
