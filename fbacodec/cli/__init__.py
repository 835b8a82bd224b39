"""The ``fbacodec`` command line.

A module per domain, each command a thin wrapper over library calls:

* :mod:`.common`: error reporting, inputs (through the format registry :mod:`fbacodec.io`),
  outputs (through :func:`fbacodec.fileio.write_outputs`), option groups, JSON;
* :mod:`.commands`: ``encode``, ``decode``, ``stats`` for every kind of input, dispatching to
  :mod:`.animation` (frames <-> .fba) and :mod:`.scene` (scenes <-> BIFS);
* :mod:`.demo`: ``demo``; :mod:`.plot`: the PNG plots.

The codecs do no I/O and print nothing; everything user-facing is here.
"""

from __future__ import annotations

import click

from .. import __version__, native
from .commands import decode, encode, stats
from .common import CONTEXT, CliError
from .demo import demo
from .info import info
from .limit_options import limit_options

__all__ = ["cli", "main", "CliError"]


def _print_version(ctx: click.Context, param, value) -> None:
    """``--version``: which core is active is asked only here (it loads the compiled core, and
    with it the FBA codec: no other command should pay that at start-up)."""
    if not value or ctx.resilient_parsing:
        return
    click.echo(f"fbacodec, version {__version__} ({native.implementation()})")
    ctx.exit()


@click.group(context_settings=CONTEXT)
@click.option("-V", "--version", is_flag=True, expose_value=False, is_eager=True,
              callback=_print_version, help="Show the version and which core (compiled or pure "
                                            "Python) is active, and exit.")
@limit_options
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
      fbacodec encode face.bt -o face.bifs && fbacodec decode face.bifs -o face.json

    '-' is stdin/stdout.  Exit status: 0 ok, 1 bad input (one 'fbacodec: error:' line),
    2 usage error.  Run 'fbacodec COMMAND --help' for each command.
    """


def main(argv=None) -> None:
    """Console-script entry point (``fbacodec``)."""
    cli.main(args=argv, prog_name="fbacodec")


cli.add_command(encode)
cli.add_command(decode)
cli.add_command(stats)
cli.add_command(demo)
# commands of other domains register here, one line each
cli.add_command(info)
from .animate import animate  # noqa: E402
cli.add_command(animate)
