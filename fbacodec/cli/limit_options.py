"""The CLI's resource-limit options (``fbacodec --max-frames N ...``, ``--limit NAME=N``).

They are options of the ``fbacodec`` group, so they apply to every command, and they set the
limits of :mod:`fbacodec.limits` for the one command that follows (reset when it ends): a reader
called by a command body without ``limits=`` uses them.  Put them before the command name::

    fbacodec --max-frames 5000000 encode capture.json -o capture.fba
    fbacodec --limit max_mf_values=5000000 --limit max_nodes=2000000 encode big.bt -o big.bifs
"""

from __future__ import annotations

import click

from ..limits import DEFAULT_LIMITS, Limits, set_limits

_META = "fbacodec_limits"


def _install(ctx: click.Context, changes: dict) -> None:
    meta = ctx.meta.setdefault(_META, {})
    if not meta:
        ctx.call_on_close(lambda: set_limits(None))     # the next command starts from defaults
    meta.update(changes)
    set_limits(DEFAULT_LIMITS.replace(**meta))


def _max_frames(ctx: click.Context, param, value):
    _install(ctx, {} if value is None else {"max_frames": value})


def _limit(ctx: click.Context, param, values):
    changes = {}
    for item in values:
        name, eq, num = item.partition("=")
        name = name.strip().replace("-", "_")
        if not name.startswith("max_"):
            name = "max_" + name
        if not eq or name not in Limits.names():
            raise click.BadParameter(f"{item!r}: expected NAME=N with NAME one of "
                                     f"{', '.join(Limits.names())}", param=param)
        try:
            n = int(num)
        except ValueError:
            raise click.BadParameter(f"{item!r}: {num!r} is not an integer", param=param) from None
        if n < 1:
            raise click.BadParameter(f"{item!r}: a limit is a positive integer", param=param)
        changes[name] = n
    _install(ctx, changes)


def limit_options(f):
    """Decorator of the ``fbacodec`` group: adds ``--max-frames`` and ``--limit``."""
    f = click.option(
        "--limit", "limits", multiple=True, metavar="NAME=N", expose_value=False,
        callback=_limit,
        help="Raise (or lower) a reader limit for this command: " + ", ".join(
            f"{n}={getattr(DEFAULT_LIMITS, n)}" for n in Limits.names())
        + " (the defaults). Repeatable. See README 'Resource limits'.")(f)
    return click.option(
        "--max-frames", type=click.IntRange(1, None), metavar="N", expose_value=False,
        callback=_max_frames,
        help=f"Frames one animation track may have (default {DEFAULT_LIMITS.max_frames:,}); "
             f"same as --limit max_frames=N.")(f)
