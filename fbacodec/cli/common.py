"""What every command shares: error reporting, inputs through the format registry, outputs
through the one writer, option groups in ``--help``, JSON output.

Conventions (click's own):

* ``-`` is stdin for an input and stdout for an output;
* exit status 0 = success, 1 = bad input (any :class:`~fbacodec.errors.FbaCodecError`, an
  unreadable input or unwritable output: exactly one ``fbacodec: error: ...`` line on stderr, no
  traceback), 2 = usage error (click's own message);
* every repaired oddity of an input (a :class:`~fbacodec.errors.FormatWarning`) prints one
  ``fbacodec: warning: ...`` line on stderr once the command has succeeded;
* outputs go through :func:`fbacodec.fileio.write_outputs`: all of a command's outputs appear
  together or none does, never onto one of its inputs.
"""

from __future__ import annotations

import contextlib
import json
import warnings
from typing import Any, Iterable

import click

from ..errors import FbaCodecError, FormatWarning
from ..fileio import check_output_path, write_outputs
from ..api import to_json
from ..io import FORMATS, Input, read_input as _read_input

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}


class CliError(click.ClickException):
    """Bad input: one line on stderr, exit status 1."""

    exit_code = 1

    def show(self, file=None) -> None:
        click.echo(f"fbacodec: error: {self.message}", err=True)


def one_line(text: str) -> str:
    return " ".join(str(text).split()) or "unknown error"


def _os_error_message(e: OSError) -> str:
    what = e.strerror or str(e)
    if e.filename is not None:
        return f"{e.filename}: {what}"
    return what


@contextlib.contextmanager
def reporting():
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
            raise CliError(one_line(str(e))) from None
        except OSError as e:
            raise CliError(one_line(_os_error_message(e))) from None
    for message in held:
        click.echo(f"fbacodec: warning: {one_line(message)}", err=True)


def read_input(path: str, forced: str | None = None, default: str | None = None) -> Input:
    return _read_input(path, forced, default)


def check_output(path: str, inputs: Iterable[str] = (), what: str = "output") -> None:
    """Refuse an output that cannot be written before doing any work."""
    check_output_path(path, inputs, what)


def write(outputs: list, inputs: Iterable[str] = ()) -> None:
    write_outputs(outputs, inputs=[i for i in inputs if i and i != "-"])


def echo_json(v: Any, indent: int = 2) -> None:
    click.echo(json.dumps(to_json(v), indent=indent))


def given(ctx: click.Context, name: str) -> bool:
    """Was option ``name`` given on the command line?"""
    return ctx.get_parameter_source(name) == click.core.ParameterSource.COMMANDLINE


def option_flag(ctx: click.Context, name: str) -> str:
    """The spelling of parameter ``name`` on the command line (its longest flag)."""
    for p in ctx.command.params:
        if p.name == name:
            return max(p.opts, key=len)
    return "--" + name.replace("_", "-")


def refuse_options(ctx: click.Context, names: Iterable[str], what: str) -> None:
    """A usage error naming the first option of ``names`` given on the command line: it does not
    apply to ``what`` (an option of one kind of input is never silently ignored for another)."""
    for name in names:
        if given(ctx, name):
            raise click.UsageError(f"{option_flag(ctx, name)} does not apply to {what}")


INPUT_FORMAT_HELP = "Type of the input(s) when the extension or content does not tell (e.g. stdin)."


def input_format_option():
    return click.option("--input-format", "input_format", type=click.Choice(list(FORMATS)),
                        help=INPUT_FORMAT_HELP)


class GroupedCommand(click.Command):
    """A command whose ``--help`` lists its options in titled groups: ``groups`` maps a title
    to the parameter names it holds; the options in no group come first."""

    def __init__(self, *args, groups: dict[str, tuple[str, ...]] | None = None, **kw):
        super().__init__(*args, **kw)
        self.groups = groups or {}

    def format_options(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        grouped = {n for names in self.groups.values() for n in names}
        records = {p.name: p.get_help_record(ctx) for p in self.get_params(ctx)
                   if isinstance(p, click.Option)}
        common = [r for n, r in records.items() if r and n not in grouped]
        with formatter.section("Options"):
            formatter.write_dl(common)
        for title, names in self.groups.items():
            rows = [records[n] for n in names if records.get(n)]
            if rows:
                with formatter.section(title):
                    formatter.write_dl(rows)
