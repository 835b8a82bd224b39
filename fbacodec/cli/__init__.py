"""The ``fbacodec`` command line: ``encode``, ``decode``, ``stats`` and ``demo``.

Conventions (click):

* ``-`` is stdin for an input and stdout for an output;
* exit status 0 = success, 1 = bad input (any :class:`~fbacodec.errors.FbaCodecError`, an
  unreadable input or unwritable output: exactly one ``fbacodec: error: ...`` line on stderr, no
  traceback), 2 = usage error (click's own message);
* every repaired oddity of an input (a :class:`~fbacodec.errors.FormatWarning`) prints one
  ``fbacodec: warning: ...`` line on stderr and the command goes on;
* outputs are written atomically (:func:`fbacodec.fileio.atomic_output`): a failing command leaves
  no output file behind, and every output of a command is computed before the first is written.

What an input is, is decided in one place, :func:`detect_kind`: by extension (``.fap``,
``.bap``, ``.fba``; ``.bt``, ``.bifs``, ``.nhnt`` for scenes), for ``.json`` by the top-level
``"format"`` key (``"fbacodec-frames"`` = animation frames, ``"fbacodec-scene"`` = a BIFS scene),
and for stdin or an unknown extension by looking at the content.  FBA kinds go to the handlers
below; scene kinds go to :mod:`fbacodec.scene.files` (see :func:`_bifs_tool` for the
functions it must provide).

The codecs do no I/O and print nothing; everything user-facing is here.
"""

from __future__ import annotations

import contextlib
import json
import re
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import click

from .. import __version__, native
from ..errors import FbaCodecError, FormatWarning
from ..fileio import atomic_output, read_input_bytes

# --------------------------------------------------------------------------------------------
# errors and warnings
# --------------------------------------------------------------------------------------------


class CliError(click.ClickException):
    """Bad input: one line on stderr, exit status 1."""

    exit_code = 1

    def show(self, file=None) -> None:
        click.echo(f"fbacodec: error: {self.message}", err=True)


def _one_line(text: str) -> str:
    return " ".join(str(text).split()) or "unknown error"


def _os_error_message(e: OSError) -> str:
    what = e.strerror or str(e)
    if e.filename is not None:
        return f"{e.filename}: {what}"
    return what


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    click.echo(f"fbacodec: warning: {_one_line(message)}", err=True)


@contextlib.contextmanager
def _reporting():
    """Run a command body: bad input becomes one error line and exit 1, warnings one line each.

    Warnings are held until the command succeeds: when it fails, the error line is the only
    output (a damaged stream typically trips several "marker bit is 0" repairs before the
    error that stops it, and those would only bury the error)."""
    held: list = []
    with warnings.catch_warnings():
        warnings.simplefilter("always", FormatWarning)
        warnings.showwarning = lambda message, *a, **k: held.append(message)
        try:
            yield
        except FbaCodecError as e:
            raise CliError(_one_line(str(e))) from None
        except OSError as e:
            raise CliError(_one_line(_os_error_message(e))) from None
    for message in held:
        _show_warning(message, None, None, None)


def _check_output_path(path: str, option: str = "output") -> None:
    """Refuse an output that cannot be a file before doing any work."""
    if path == "-":
        return
    p = Path(path)
    if p.is_dir():
        raise CliError(f"{path}: is a directory (the {option} must be a file name)")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise CliError(f"{path}: directory {parent} does not exist")


def _write_outputs(outputs: list[tuple[str, bytes | str]]) -> None:
    """Write every (path, content) pair atomically; all content is already computed."""
    for path, content in outputs:
        if path == "-" and isinstance(content, bytes) and _stdout_is_terminal():
            raise CliError("refusing to write binary data to a terminal; redirect stdout or "
                           "give -o FILE")
        mode = "wb" if isinstance(content, bytes) else "w"
        with atomic_output(path, mode) as f:
            f.write(content)


def _stdout_is_terminal() -> bool:
    try:
        return sys.stdout.isatty()
    except (AttributeError, ValueError):
        return False


# --------------------------------------------------------------------------------------------
# inputs: what kind of file is it (the one place that decides)
# --------------------------------------------------------------------------------------------

#: animation kinds handled by the FBA code, scene kinds by fbacodec.scene.files
FBA_KINDS = ("fap", "bap", "frames", "fba")
SCENE_KINDS = ("bt", "scene", "bifs", "nhnt")
KIND_NAMES = {
    "fap": "an ASCII FAP file", "bap": "an ASCII BAP file",
    "frames": "an animation frames JSON file", "fba": "an FBA stream",
    "bt": "a BIFS text scene", "scene": "a scene JSON file", "bifs": "a BIFS stream",
    "nhnt": "an NHNT BIFS stream",
}
EXTENSION_KINDS = {".fap": "fap", ".bap": "bap", ".fba": "fba", ".bt": "bt", ".wrl": "bt",
                   ".bifs": "bifs", ".nhnt": "nhnt"}
JSON_FORMATS = {"fbacodec-frames": "frames", "fbacodec-scene": "scene"}
FBA_START_CODES = (b"\x00\x00\x01\xba", b"\x00\x00\x01\x01")

_FORMAT_KEY = re.compile(rb'"format"\s*:\s*"([^"\\]{0,64})"')


@dataclass
class Input:
    path: str          # as given; "-" = stdin
    name: str          # for messages
    data: bytes
    kind: str


def _json_kind(data: bytes, name: str) -> str:
    """``frames`` or ``scene`` from the top-level ``"format"`` key of a JSON input.  Invalid JSON
    whose text still names a known format goes to that format's reader, which reports the error
    with its line and column."""
    try:
        doc = json.loads(data.decode("utf-8-sig"))
        fmt = doc.get("format") if isinstance(doc, dict) else None
    except UnicodeDecodeError:
        raise CliError(f"{name}: not valid JSON (not UTF-8 text)") from None
    except (ValueError, RecursionError) as e:
        m = _FORMAT_KEY.search(data[:4096])
        fmt = m.group(1).decode("utf-8", "replace") if m else None
        if fmt not in JSON_FORMATS:
            where = f" at line {e.lineno} column {e.colno}" if hasattr(e, "lineno") else ""
            raise CliError(f"{name}: not valid JSON{where}") from None
    if fmt in JSON_FORMATS:
        return JSON_FORMATS[fmt]
    known = ", ".join(f'"{k}"' for k in JSON_FORMATS)
    raise CliError(f"{name}: JSON without a known \"format\" key (expected one of {known}, "
                   f"found {json.dumps(fmt)[:60]})")


def _sniff_ascii(data: bytes) -> str | None:
    """.fap or .bap from the text: the length of the first mask line (68/69 = FAP)."""
    try:
        text = data[:65536].decode("latin-1")
    except Exception:       # pragma: no cover - latin-1 decodes everything
        return None
    lines = [ln.split() for ln in re.split(r"\r\n|\n|\r", text)
             if ln.strip() and not ln.lstrip().startswith("#")]
    if len(lines) < 2:
        return None
    mask = lines[1]
    if not all(t in ("0", "1") for t in mask):
        return None
    if len(mask) in (68, 69):
        return "fap"
    if len(mask) >= 150:
        return "bap"
    return None


def detect_kind(path: str, data: bytes, forced: str | None = None,
                default: str | None = None) -> str:
    """The kind of an input (one of FBA_KINDS + SCENE_KINDS): forced, by extension, by the JSON
    ``"format"`` key, or by content (stdin, unknown extensions); ``default`` when the content
    does not tell (the command's natural input, e.g. ``fba`` for decode: its decoder then says
    precisely what is wrong)."""
    name = "<stdin>" if path == "-" else path
    if forced:
        return forced
    ext = Path(path).suffix.lower() if path != "-" else ""
    if ext in EXTENSION_KINDS:
        return EXTENSION_KINDS[ext]
    if ext == ".json" or data.lstrip()[:1] == b"{":
        return _json_kind(data, name)
    if data[:4] in FBA_START_CODES:
        return "fba"
    kind = _sniff_ascii(data)
    if kind:
        return kind
    if default:
        return default
    raise CliError(f"{name}: cannot tell what kind of file this is; name it .fap, .bap, .json, "
                   f".fba, .bt, .bifs or .nhnt, or use --input-format")


def read_input(path: str, forced: str | None = None, default: str | None = None) -> Input:
    name = "<stdin>" if path == "-" else path
    if path != "-" and Path(path).is_dir():
        raise CliError(f"{path}: is a directory, not an input file")
    data = read_input_bytes(path)
    return Input(path, name, data, detect_kind(path, data, forced, default))


# --------------------------------------------------------------------------------------------
# BIFS scenes: delegated to fbacodec.scene.files
# --------------------------------------------------------------------------------------------

def _bifs_tool(function: str):
    """The scene handler ``function`` of :mod:`fbacodec.scene.files`.

    Contract (the CLI does the argument parsing, the tool does the work; outputs must be
    written with :func:`fbacodec.fileio.atomic_output`):

    * ``cli_encode(inputs: list[Input], output: str | None, options: dict) -> dict | None``
      (a report, printed with ``--json``);
    * ``cli_decode(inp: Input, output: str, fmt: str | None, options: dict) -> None``;
    * ``cli_stats(inp: Input, as_json: bool) -> dict | str`` (a dict is printed as JSON).
    """
    try:
        from ..scene import files as bifs_tool
    except ModuleNotFoundError as e:
        if e.name and e.name.endswith("bifs_tool"):
            raise CliError("BIFS scenes are not yet available in this version of fbacodec "
                           "(fbacodec.scene.files is missing)") from None
        raise
    fn = getattr(bifs_tool, function, None)
    if fn is None:
        raise CliError(f"BIFS scenes: fbacodec.scene.files has no {function}() yet")
    return fn


# --------------------------------------------------------------------------------------------
# FBA helpers
# --------------------------------------------------------------------------------------------

def _parse_animation(inp: Input):
    """An Animation from a .fap / .bap / frames JSON input."""
    from ..animation import Animation
    from ..formats import decode_text
    text = decode_text(inp.data)
    if inp.kind == "fap":
        from ..formats.fapfile import parse_fap
        return Animation(face=parse_fap(text, inp.name), info={"source": inp.name})
    if inp.kind == "bap":
        from ..formats.bapfile import parse_bap
        return Animation(body=parse_bap(text, inp.name), info={"source": inp.name})
    if inp.kind == "frames":
        from ..formats.framesjson import parse_frames_json
        return parse_frames_json(text, inp.name)
    raise CliError(f"{inp.name}: not an animation to encode (it is {KIND_NAMES[inp.kind]})")


def _merge_animations(parts: list[tuple[Input, object]]):
    """One Animation from several inputs: at most one face and one body."""
    from ..animation import Animation
    face = body = None
    face_src = body_src = None
    info: dict = {}
    for inp, anim in parts:
        for attr in ("face", "body"):
            track = getattr(anim, attr)
            if track is None:
                continue
            if (face if attr == "face" else body) is not None:
                other = face_src if attr == "face" else body_src
                raise click.UsageError(f"two {attr} tracks given ({other} and {inp.name}); "
                                       f"a stream carries one face and one body")
            if attr == "face":
                face, face_src = track, inp.name
            else:
                body, body_src = track, inp.name
        info.update(getattr(anim, "info", {}) or {})
    info["sources"] = [inp.name for inp, _ in parts]
    return Animation(face=face, body=body, info=info)


def _encoder_options(**kw):
    from ..fba import FbaEncoderOptions
    return FbaEncoderOptions(**kw)


def _summary_line(report: dict) -> str:
    return (f"{report.get('bytes')} bytes, {report.get('frames')} frames "
            f"({report.get('intra_planes')} intra planes, {report.get('skipped_frames')} "
            f"skipped), {report.get('bits_per_frame', 0):.1f} bits/frame, "
            f"{report.get('kbps', 0):.3f} kbit/s")


def _jsonable(v):
    """Encoder reports may hold numpy scalars / tuples: make them JSON."""
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if hasattr(v, "item") and callable(v.item):
        try:
            return v.item()
        except (TypeError, ValueError):
            pass
    if hasattr(v, "tolist"):
        return v.tolist()
    if isinstance(v, (str, int, float, bool)) or v is None:
        return v
    return str(v)


# --------------------------------------------------------------------------------------------
# the commands
# --------------------------------------------------------------------------------------------

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}


@click.group(context_settings=CONTEXT)
@click.version_option(__version__, "-V", "--version", prog_name="fbacodec",
                      message=f"%(prog)s, version %(version)s ({native.implementation()})")
def cli():
    """fbacodec: MPEG-4 Face and Body Animation codec.

    Turns face and body animation (.fap / .bap files, or frames JSON) into the MPEG-4 FBA
    elementary stream (.fba) and back, and shows where the bits go.  The same commands take
    BIFS scenes (.bt / .wrl / scene JSON <-> .bifs / .nhnt).

    \b
    Examples:
      fbacodec demo                                  # encode, decode and measure a built-in animation
      fbacodec encode anger.fap -o anger.fba
      fbacodec encode face.fap --bap body.bap -o both.fba --intra-period 25
      fbacodec decode anger.fba -o anger-decoded.fap
      fbacodec stats anger.fba --plot anger-bits.png

    '-' is stdin/stdout.  Exit status: 0 ok, 1 bad input (one 'fbacodec: error:' line),
    2 usage error.  Run 'fbacodec COMMAND --help' for each command.
    """


INPUT_FORMAT = click.option(
    "--input-format", "input_format", type=click.Choice(FBA_KINDS + SCENE_KINDS),
    help="Type of the input(s) when the extension or content does not tell (e.g. stdin).")


@cli.command(context_settings=CONTEXT)
@click.argument("inputs", nargs=-1, required=True, metavar="INPUT...")
@click.option("--bap", "bap_path", metavar="FILE.bap",
              help="Body animation to put in the same stream as a face INPUT.")
@click.option("-o", "--output", metavar="FILE.fba",
              help="Output stream ('-' = stdout). Default: the first INPUT with extension .fba.")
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
@click.option("--json", "as_json", is_flag=True,
              help="Print the encoder's report as JSON on stdout.")
@click.option("-v", "--verbose", is_flag=True, help="Print a one-line summary on stderr.")
@click.option("--use-names", is_flag=True, help="Scenes: transmit DEF names (MP4Box -def).")
@click.option("--predictive", is_flag=True,
              help="Scenes: code eligible MF fields predictively (usePredictiveMFField).")
@click.option("--gpac-compat", is_flag=True,
              help="Scenes: reproduce GPAC's encoder quirks, for bit-exact comparison.")
@click.option("--gpac-pad", is_flag=True,
              help="Scenes: pad access units where GPAC's decoder would misread their end.")
@INPUT_FORMAT
@click.pass_context
def encode(ctx, inputs, bap_path, output, fap_quant, bap_quant, intra_period, kbps, ranges,
           no_skip, bap_steps, plane_start_codes, as_json, verbose, use_names, predictive,
           gpac_compat, gpac_pad, input_format):
    """Encode animation frames into an FBA stream (or a scene into a BIFS stream).

    INPUT is a .fap (face), a .bap (body) or a frames JSON file (face and/or body); give a face
    and a body (as two INPUTs or with --bap) to code both in one stream.  Tracks with different
    frame numbers are coded on the union of their frames.  A scene (.bt, .wrl, scene JSON)
    encodes to .bifs or .nhnt (default .bifs).

    \b
    Examples:
      fbacodec encode anger.fap -o anger.fba
      fbacodec encode wave.bap -o wave.fba --bap-quant 4
      fbacodec encode face.fap --bap body.bap -o both.fba
      fbacodec encode anim.json -o anim.fba --intra-period 50 --kbps 4
      cat anger.fap | fbacodec encode - -o - > anger.fba
    """
    with _reporting():
        paths = list(inputs) + ([bap_path] if bap_path else [])
        if paths.count("-") > 1:
            raise click.UsageError("stdin ('-') can be given only once")
        if output == "-" and as_json:
            raise click.UsageError("--json prints on stdout: give -o FILE, not -o -")
        if output is not None:
            _check_output_path(output)
        ins = [read_input(p, input_format) for p in paths]
        if bap_path and ins[-1].kind != "bap" and not input_format:
            raise click.UsageError(f"--bap expects a .bap file, not {KIND_NAMES[ins[-1].kind]}")
        is_scene = any(i.kind in SCENE_KINDS for i in ins)
        if output is None:
            if paths[0] == "-":
                raise click.UsageError("give -o/--output when the input is stdin")
            output = str(Path(paths[0]).with_suffix(".bifs" if is_scene else ".fba"))
            _check_output_path(output)
        scene_opts = {"use_names": use_names, "predictive": predictive,
                      "gpac_compat": gpac_compat, "gpac_pad": gpac_pad}
        wrong = _options_for_other_kind(ctx, is_scene, scene_opts)
        if wrong:
            raise click.UsageError(f"{wrong} does not apply to "
                                   f"{'a scene' if is_scene else 'animation frames'}")
        if is_scene:
            if len(ins) > 1:
                raise click.UsageError("a scene is encoded on its own (one INPUT)")
            report = _bifs_tool("cli_encode")(ins, output, {**scene_opts, "verbose": verbose})
            if as_json:
                click.echo(json.dumps(_jsonable(report or {}), indent=2))
            elif verbose:
                click.echo(f"fbacodec: wrote {output}", err=True)
            return
        if any(i.kind == "fba" for i in ins):
            raise CliError(f"{[i.name for i in ins if i.kind == 'fba'][0]}: already an FBA "
                           f"stream; 'fbacodec decode' turns it back into frames")
        anim = _merge_animations([(i, _parse_animation(i)) for i in ins])
        from ..fba import encode_fba
        opts = _encoder_options(fap_quant=fap_quant, bap_quant=bap_quant,
                                intra_period=intra_period, kbps=kbps, ranges=ranges,
                                skip=not no_skip, bap_step_table=bap_steps,
                                plane_start_codes=plane_start_codes)
        enc = encode_fba(anim, opts)
        _write_outputs([(output, enc.data)])
        report = dict(_jsonable(enc.report or {}))
        report.setdefault("bytes", len(enc.data))
        summary = _summary_line(report)
        if as_json:
            report["output"] = output
            click.echo(json.dumps(report, indent=2))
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
            click.echo(f"fbacodec: wrote {output}: {summary}", err=True)


@cli.command(context_settings=CONTEXT)
@click.argument("input", metavar="INPUT")
@click.option("-o", "--output", required=True, metavar="FILE",
              help="Output file: .fap, .bap or .json (format from the extension), '-' = stdout "
                   "(frames JSON unless --format says otherwise).")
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
              help="Scenes: decode as GPAC does where it deviates (bifs.md).")
@INPUT_FORMAT
def decode(input, output, fmt, dialect, bap_out, fap_out, bap_dialect, strict, bap_steps,
           gpac_compat, input_format):
    """Decode an FBA stream into animation frames.

    The output format comes from the extension of -o (.fap, .bap, .json) or --format.  A stream
    with face and body written as .fap puts the body beside it as a .bap (or in --bap-out), and
    as .bap the face beside it as a .fap (or in --fap-out); .json holds both in one file.
    On stdout ('-') a two-track stream needs .json or --bap-out/--fap-out.

    \b
    Examples:
      fbacodec decode anger.fba -o anger.fap
      fbacodec decode anger.fba -o anger.fap --dialect xface
      fbacodec decode both.fba -o both.json
      fbacodec decode both.fba -o face.fap --bap-out body.bap
      fbacodec decode anger.fba -o - | less
    """
    with _reporting():
        _check_output_path(output)
        for extra in (bap_out, fap_out):
            if extra is not None:
                _check_output_path(extra)
        inp = read_input(input, input_format, default="fba")
        if inp.kind in SCENE_KINDS:
            _bifs_tool("cli_decode")(inp, output, fmt, {"dialect": dialect, "strict": strict,
                                                        "gpac_compat": gpac_compat})
            return
        if inp.kind != "fba":
            raise CliError(f"{inp.name}: not a stream to decode (it is {KIND_NAMES[inp.kind]}); "
                           f"'fbacodec encode' makes an .fba from it")
        if fmt is None:
            ext = Path(output).suffix.lower() if output != "-" else ".json"
            fmt = {".fap": "fap", ".bap": "bap", ".json": "json"}.get(ext)
            if fmt is None:
                raise click.UsageError(f"cannot tell the output format from {output!r}; "
                                       f"use .fap, .bap or .json, or --format")
        if fmt == "bt":
            raise click.UsageError("--format bt is for scenes; an FBA stream decodes to "
                                   "fap, bap or json")
        _check_dialect(fmt, dialect)
        from ..fba import decode_fba
        anim = decode_fba(inp.data, strict=strict, bap_step_table=bap_steps).animation
        outputs = _decoded_outputs(anim, fmt, output, dialect, bap_out, fap_out, bap_dialect)
        _write_outputs(outputs)
        for path, _ in outputs[1:]:
            click.echo(f"fbacodec: wrote the {'body' if path.lower().endswith('.bap') else 'face'}"
                       f" track to {path}", err=True)


FBA_ONLY_OPTIONS = ("bap_path", "fap_quant", "bap_quant", "intra_period", "kbps", "ranges",
                    "no_skip", "bap_steps", "plane_start_codes")


def _options_for_other_kind(ctx: click.Context, is_scene: bool, scene_opts: dict) -> str | None:
    """The first option given on the command line that does not apply to this kind of input."""
    if is_scene:
        for name in FBA_ONLY_OPTIONS:
            if ctx.get_parameter_source(name) == click.core.ParameterSource.COMMANDLINE:
                return "--" + name.replace("_", "-").replace("bap-path", "bap")
        return None
    for name, value in scene_opts.items():
        if value:
            return "--" + name.replace("_", "-")
    return None


def _check_dialect(fmt: str, dialect: str | None) -> None:
    if dialect is None:
        return
    if fmt == "json":
        raise click.UsageError("--dialect applies to .fap and .bap outputs, not JSON")
    from ..formats.bapfile import BAP_DIALECTS
    from ..formats.fapfile import FAP_DIALECTS
    known = FAP_DIALECTS if fmt == "fap" else BAP_DIALECTS
    if dialect not in known:
        raise click.BadParameter(f"{dialect!r} is not a .{fmt} dialect; choose one of "
                                 f"{', '.join(known)}", param_hint="'--dialect'")


def _decoded_outputs(anim, fmt, output, dialect, bap_out, fap_out, bap_dialect):
    """[(path, text), ...]: the main output first, then the other track if it goes beside."""
    if fmt == "json":
        from ..formats.framesjson import write_frames_json
        return [(output, write_frames_json(anim))]
    from ..formats.bapfile import write_bap
    from ..formats.fapfile import write_fap
    main_track, other_track = (anim.face, anim.body) if fmt == "fap" else (anim.body, anim.face)
    if main_track is None:
        has = "body (BAPs)" if fmt == "fap" else "face (FAPs)"
        raise CliError(f"the stream has no {'face (FAPs)' if fmt == 'fap' else 'body (BAPs)'} "
                       f"track, only a {has} one: write .{'bap' if fmt == 'fap' else 'fap'} "
                       f"or .json")
    if fmt == "fap":
        outputs = [(output, write_fap(main_track, dialect or "2.1"))]
    else:
        outputs = [(output, write_bap(main_track, dialect or "3.2"))]
    if other_track is not None:
        other_ext = ".bap" if fmt == "fap" else ".fap"
        other = bap_out if fmt == "fap" else fap_out
        if other is None:
            if output == "-":
                raise CliError(f"the stream has face and body: on stdout write JSON "
                               f"(--format json) or give --{other_ext[1:]}-out FILE{other_ext}")
            other = str(Path(output).with_suffix(other_ext))
        if other == output:
            raise CliError(f"{other}: the face and the body cannot go to the same file")
        text = (write_bap(other_track, bap_dialect) if fmt == "fap"
                else write_fap(other_track, "2.1"))
        outputs.append((other, text))
    return outputs


@cli.command(context_settings=CONTEXT)
@click.argument("input", metavar="INPUT")
@click.option("--json", "as_json", is_flag=True,
              help="Machine-readable statistics on stdout: total_bits (= 8 x file size) and "
                   "groupings (by_kind, by_plane_type, by_stream, by_group) that each sum to it.")
@click.option("--plot", "plot_path", metavar="FILE.png",
              help="Also draw bits per frame over time (intra planes marked) as PNG.")
@click.option("--strict", is_flag=True, help="Decode strictly (see 'decode --help').")
@INPUT_FORMAT
def stats(input, as_json, plot_path, strict, input_format):
    """Show where the bits of an FBA stream go.

    Frames, duration, bit-rate, bits per frame (min / median / max over coded planes), intra
    vs inter planes, header vs data, and the bits of every FAP group and BAP group.

    \b
    Examples:
      fbacodec stats anger.fba
      fbacodec stats anger.fba --json | python3 -m json.tool
      fbacodec stats anger.fba --plot anger-bits.png
    """
    with _reporting():
        if plot_path is not None:
            _check_output_path(plot_path, "plot")
            if plot_path == "-" and as_json:
                raise click.UsageError("--json and --plot - both want stdout")
        inp = read_input(input, input_format, default="fba")
        if inp.kind in SCENE_KINDS:
            res = _bifs_tool("cli_stats")(inp, as_json)
            click.echo(json.dumps(_jsonable(res), indent=2) if isinstance(res, dict)
                       else str(res).rstrip("\n"))
            return
        if inp.kind != "fba":
            raise CliError(f"{inp.name}: not an FBA stream (it is {KIND_NAMES[inp.kind]}); "
                           f"encode it first ('fbacodec encode')")
        from ..fba.stats import fba_stats, format_stats
        st = fba_stats(inp.data, strict=strict)
        png = None
        if plot_path is not None:
            from .plot import plot_bits_per_frame
            png = plot_bits_per_frame(st, title=f"{Path(inp.name).name}: {st['kbit_per_s']:.2f} "
                                                f"kbit/s, {st['frames']} frames")
            _write_outputs([(plot_path, png)])
        if as_json:
            click.echo(json.dumps(st, indent=1))
        elif plot_path != "-":
            click.echo(format_stats(st, inp.name), nl=False)


@cli.command(context_settings=CONTEXT)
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
    with _reporting():
        out = Path(output_dir)
        if out.exists() and not out.is_dir():
            raise CliError(f"{output_dir}: exists and is not a directory")
        from ..demo import demo_animation
        from ..fba import decode_fba, encode_fba
        from ..formats.bapfile import write_bap
        from ..formats.fapfile import write_fap
        from ..formats.framesjson import write_frames_json
        from ..fba.check import check_reconstruction
        from ..fba.stats import format_stats, stats_from_decoded
        anim = demo_animation(seconds=seconds, fps=fps)
        opts = _encoder_options()
        enc = encode_fba(anim, opts)
        dec = decode_fba(enc.data)
        check = check_reconstruction(anim, dec.animation, fap_quant=opts.fap_quant,
                                     bap_quant=opts.bap_quant, bap_step_table=opts.bap_step_table)
        if not check.ok:
            raise CliError(f"demo round trip failed: {check.problem}")
        st = stats_from_decoded(dec, len(enc.data))
        files = [("demo-source.json", write_frames_json(anim)), ("demo.fba", enc.data),
                 ("demo-decoded.json", write_frames_json(dec.animation))]
        if dec.animation.face is not None:
            files.append(("demo-decoded.fap", write_fap(dec.animation.face, "2.1")))
        if dec.animation.body is not None:
            files.append(("demo-decoded.bap", write_bap(dec.animation.body, "3.2")))
        if plot:
            from .plot import plot_bits_per_frame
            files.append(("demo-bits.png", plot_bits_per_frame(st, "fbacodec demo")))
        out.mkdir(parents=True, exist_ok=True)
        _write_outputs([(str(out / n), c) for n, c in files])
        click.echo(format_stats(st, str(out / "demo.fba")), nl=False)
        click.echo("")
        click.echo(f"round trip: {st['frames']} frames decoded; all {check.values_checked} "
                   f"values equal the quantiser reconstruction of the source (fap_quant "
                   f"{opts.fap_quant}, bap_quant {opts.bap_quant}; largest error "
                   f"{check.max_error['face']} FAPU / {check.max_error['body']} x 1e-5 rad, "
                   f"within half a step)")
        click.echo(f"files in {out}/: " + ", ".join(n for n, _ in files))


def main(argv=None) -> None:
    """Console-script entry point (``fbacodec``)."""
    cli.main(args=argv, prog_name="fbacodec")


if __name__ == "__main__":      # pragma: no cover
    main()
