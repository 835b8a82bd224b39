"""The animation side of ``encode`` / ``decode`` / ``stats``: frames (.fap / .bap / frames
JSON) <-> the FBA elementary stream (.fba).  Each function is a thin wrapper over the library;
the click commands in :mod:`.commands` call them after deciding the kind of the input."""

from __future__ import annotations

from pathlib import Path

import click

from ..errors import EncodeError
from ..io import Input
from .common import CliError, echo_json, to_json, write

#: the options of ``encode`` that only animation inputs take (refused, by name, for scenes)
ENCODE_OPTIONS = ("bap_path", "fap_quant", "bap_quant", "intra_period", "kbps", "ranges",
                  "no_skip", "bap_steps", "plane_start_codes")
#: the options of ``decode`` that only an FBA stream takes
DECODE_OPTIONS = ("dialect", "bap_out", "fap_out", "bap_dialect", "strict", "bap_steps")


def summary_line(report: dict) -> str:
    return (f"{report.get('bytes')} bytes, {report.get('frames')} frames "
            f"({report.get('intra_planes')} intra planes, {report.get('skipped_frames')} "
            f"skipped), {report.get('bits_per_frame', 0):.1f} bits/frame, "
            f"{report.get('kbps', 0):.3f} kbit/s")


def encode(ins: list[Input], output: str, *, as_json: bool, verbose: bool, **options) -> None:
    """``fbacodec encode anim.fap [--bap body.bap] -o anim.fba``."""
    from ..fba import FbaEncoderOptions, encode_fba
    fba = [i for i in ins if i.kind == "fba"]
    if fba:
        raise CliError(f"{fba[0].name}: already an FBA stream; 'fbacodec decode' turns it back "
                       f"into frames")
    from ..animation import merge_animations
    loaded = [(i.name, i.format.load(i)) for i in ins]
    try:
        anim = merge_animations(loaded)
    except EncodeError as e:            # two faces or two bodies: a usage error
        raise click.UsageError(str(e)) from None
    kbps = options["kbps"]
    enc = encode_fba(anim, FbaEncoderOptions(**options))
    write([(output, enc.data)], inputs=[i.path for i in ins])
    report = dict(to_json(enc.report or {}))
    report.setdefault("bytes", len(enc.data))
    if as_json:
        report["output"] = output
        echo_json(report)
    elif kbps is not None:
        quants = report.get("quantisers") or []
        qtext = ", ".join(f"frame {f}: " + "/".join(
            f"{n} {q}" for n, q in (("fap_quant", fq), ("bap_quant", bq)) if q is not None)
            for f, fq, bq in quants[:8]) + (", ..." if len(quants) > 8 else "")
        click.echo(f"fbacodec: target {kbps:g} kbit/s, got {report.get('kbps', 0):.3f} "
                   f"kbit/s ({'met' if report.get('kbps_met') else 'NOT met'}; {qtext})",
                   err=True)
    if report.get("clamps"):
        click.echo(f"fbacodec: warning: {report['clamps']} value(s) lie beyond the largest "
                   f"magnitude the FBA syntax can carry (1860 x the parameter's step size "
                   f"at fap_quant/bap_quant 1) and were clamped to it", err=True)
    if verbose:
        click.echo(f"fbacodec: wrote {output}: {summary_line(report)}", err=True)


OUTPUT_KINDS = {".fap": "fap", ".bap": "bap", ".json": "frames"}


def output_kind(output: str, fmt: str | None) -> str:
    """The animation kind of a decode output, from ``--format`` or the extension."""
    if fmt is not None:
        if fmt == "bt":
            raise click.UsageError("--format bt is for scenes; an FBA stream decodes to "
                                   "fap, bap or json")
        return {"json": "frames"}.get(fmt, fmt)
    ext = Path(output).suffix.lower() if output != "-" else ".json"
    if ext not in OUTPUT_KINDS:
        raise click.UsageError(f"cannot tell the output format from {output!r}; use .fap, "
                               f".bap or .json, or --format")
    return OUTPUT_KINDS[ext]


def check_dialect(kind: str, dialect: str | None) -> None:
    if dialect is None:
        return
    if kind == "frames":
        raise click.UsageError("--dialect applies to .fap and .bap outputs, not JSON")
    from ..formats import BAP_DIALECTS, FAP_DIALECTS
    known = FAP_DIALECTS if kind == "fap" else BAP_DIALECTS
    if dialect not in known:
        raise click.BadParameter(f"{dialect!r} is not a .{kind} dialect; choose one of "
                                 f"{', '.join(known)}", param_hint="'--dialect'")


def decode(inp: Input, output: str, fmt: str | None, *, dialect, bap_out, fap_out,
           bap_dialect, strict, bap_steps) -> None:
    """``fbacodec decode anim.fba -o anim.fap|anim.bap|anim.json``."""
    from ..formats import animation_output_files
    if inp.kind != "fba":
        raise CliError(f"{inp.name}: not a stream to decode (it is {inp.format.description}); "
                       f"'fbacodec encode' makes an .fba from it")
    kind = output_kind(output, fmt)
    check_dialect(kind, dialect)
    anim = inp.format.load(inp, strict=strict, bap_step_table=bap_steps)
    outputs = animation_output_files(anim, kind, output, dialect=dialect, bap_path=bap_out,
                                     fap_path=fap_out, bap_dialect=bap_dialect)
    write(outputs, inputs=[inp.path])
    for path, _ in outputs[1:]:
        click.echo(f"fbacodec: wrote the {'body' if path.lower().endswith('.bap') else 'face'}"
                   f" track to {path}", err=True)


def stats(inp: Input, *, as_json: bool, plot_path: str | None, strict: bool) -> None:
    """``fbacodec stats anim.fba [--json] [--plot bits.png]``."""
    from ..fba.stats import fba_stats, format_stats
    if inp.kind != "fba":
        raise CliError(f"{inp.name}: not an FBA stream (it is {inp.format.description}); "
                       f"encode it first ('fbacodec encode')")
    st = fba_stats(inp.data, strict=strict)
    if plot_path is not None:
        from .plot import plot_bits_per_frame
        png = plot_bits_per_frame(st, title=f"{Path(inp.name).name}: {st['kbit_per_s']:.2f} "
                                            f"kbit/s, {st['frames']} frames")
        write([(plot_path, png)], inputs=[inp.path])
    if as_json:
        echo_json(st, indent=1)
    elif plot_path != "-":
        click.echo(format_stats(st, inp.name), nl=False)
