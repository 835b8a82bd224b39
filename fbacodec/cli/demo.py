"""``fbacodec demo``: the main job end to end on the built-in animation."""

from __future__ import annotations

from pathlib import Path

import click

from .common import CONTEXT, CliError, reporting, write


@click.command(context_settings=CONTEXT)
@click.option("-o", "--output-dir", default="fbacodec-demo", show_default=True, metavar="DIR",
              help="Directory for the demo's files (created if missing).")
@click.option("--seconds", type=click.FloatRange(0.2, 60.0), default=4.0, show_default=True,
              help="Length of the generated animation.")
@click.option("--fps", type=click.IntRange(1, 100), default=25, show_default=True,
              help="Frames per second of the generated animation.")
@click.option("--plot", is_flag=True, help="Also draw demo-bits.png.")
def demo(output_dir, seconds, fps, plot):
    """Encode, decode and measure the built-in animation (the main job, end to end).

    Generates a face (blinks, a smile, jaw motion, a head turn) and a body (an arm wave),
    writes its frames (demo-source.json), encodes them (demo.fba), decodes the stream back
    (demo-decoded.json, demo-decoded.fap, demo-decoded.bap), checks that every decoded value
    equals the quantiser reconstruction of its source value (so lies within half a step of
    it), and prints the stream statistics.

    \b
    Example:
      fbacodec demo -o /tmp/demo && fbacodec stats /tmp/demo/demo.fba --json
    """
    with reporting():
        out = Path(output_dir)
        if out.exists() and not out.is_dir():
            raise CliError(f"{output_dir}: exists and is not a directory")
        from ..demo import demo_animation
        from ..fba import FbaEncoderOptions, decode_fba, encode_fba
        from ..fba.check import check_reconstruction
        from ..fba.stats import format_stats, stats_from_decoded
        from ..formats import write_animation
        anim = demo_animation(seconds=seconds, fps=fps)
        opts = FbaEncoderOptions()
        enc = encode_fba(anim, opts)
        dec = decode_fba(enc.data)
        check = check_reconstruction(anim, dec.animation, fap_quant=opts.fap_quant,
                                     bap_quant=opts.bap_quant, bap_step_table=opts.bap_step_table)
        if not check.ok:
            raise CliError(f"demo round trip failed: {check.problem}")
        st = stats_from_decoded(dec, len(enc.data))
        files = [("demo-source.json", write_animation(anim, "frames")), ("demo.fba", enc.data),
                 ("demo-decoded.json", write_animation(dec.animation, "frames"))]
        if dec.animation.face is not None:
            files.append(("demo-decoded.fap", write_animation(dec.animation, "fap")))
        if dec.animation.body is not None:
            files.append(("demo-decoded.bap", write_animation(dec.animation, "bap")))
        if plot:
            from .plot import plot_bits_per_frame
            files.append(("demo-bits.png", plot_bits_per_frame(st, "fbacodec demo")))
        from .animate import demo_model_files
        pictures = demo_model_files(anim)                # the default model moved by it
        files += pictures
        out.mkdir(parents=True, exist_ok=True)
        write([(str(out / n), c) for n, c in files])
        click.echo(format_stats(st, str(out / "demo.fba")), nl=False)
        click.echo("")
        click.echo(f"round trip: {st['frames']} frames decoded; all {check.values_checked} "
                   f"values equal the quantiser reconstruction of the source (fap_quant "
                   f"{opts.fap_quant}, bap_quant {opts.bap_quant}; largest error "
                   f"{check.max_error['face']} FAPU / {check.max_error['body']} x 1e-5 rad, "
                   f"within half a step)")
        click.echo(f"files in {out}/: " + ", ".join(n for n, _ in files))
        click.echo("the default model moved by it: " + ", ".join(str(out / n) for n, _ in pictures))
