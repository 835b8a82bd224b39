"""Typed errors and warnings shared by every layer.

Every error a user can provoke with bad input is a subclass of :class:`FbaCodecError`; the CLI
prints ``str(error)`` as one line and exits 1.  Errors about bitstreams carry the position in
bits; errors about text carry the source name, line and column.
"""

from __future__ import annotations


class FbaCodecError(Exception):
    """Base class of every error caused by bad input (never by a bug)."""


class BitstreamError(FbaCodecError):
    """A bitstream does not follow its syntax.

    ``pos`` is the bit position where the problem was found, ``expected``/``found`` say what the
    syntax wanted and what the stream holds (either may be None).
    """

    def __init__(self, message: str, pos: int | None = None, *, expected=None, found=None,
                 what: str | None = None):
        self.message = message
        self.pos = pos
        self.expected = expected
        self.found = found
        self.what = what
        super().__init__(self._format())

    def _format(self) -> str:
        parts = []
        if self.what:
            parts.append(self.what)
        if self.pos is not None:
            parts.append(f"bit {self.pos} (byte {self.pos // 8})")
        head = ", ".join(parts)
        msg = f"{head}: {self.message}" if head else self.message
        if self.expected is not None:
            msg += f"; expected {self.expected}"
        if self.found is not None:
            msg += f", found {self.found}"
        return msg


class EndOfStreamError(BitstreamError):
    """A read went past the end of the data (truncated stream)."""


class UnsupportedError(BitstreamError):
    """The stream uses a legal feature this codec does not implement (e.g. FBA DCT coding)."""


class EncodeError(FbaCodecError):
    """The encoder was asked for something the syntax cannot carry."""


class ParseError(FbaCodecError):
    """A text input (.fap, .bap, JSON, BT) is malformed.  ``line``/``column`` are 1-based."""

    def __init__(self, message: str, *, source: str | None = None, line: int | None = None,
                 column: int | None = None):
        self.message = message
        self.source = source
        self.line = line
        self.column = column
        where = source or "<input>"
        if line is not None:
            where += f":{line}"
            if column is not None:
                where += f":{column}"
        super().__init__(f"{where}: {message}")


class FormatWarning(UserWarning):
    """A repaired oddity of an input file (the reader went on).  Issued with ``warnings.warn``;
    the CLI prints each as one ``warning:`` line on stderr."""


class OutputError(FbaCodecError):
    """An output cannot be written where it was asked for (a directory or device, one of the
    command's inputs, a missing or unwritable directory).  Nothing was written."""


class LimitError(FbaCodecError):
    """An input exceeds one of the :class:`Limits`.

    ``limit`` is the name of the limit (``"max_frames"``), ``value`` the number the input reached
    (or would need), ``bound`` the limit in force.  Where in the input: ``source`` / ``line`` /
    ``column`` for text (as :class:`~fbacodec.errors.ParseError`), ``pos`` (bits) for a stream,
    ``path`` for JSON (``$.face.frames[1000000]``).
    """

    def __init__(self, limit: str, value: int, bound: int, what: str = "", *,
                 source: str | None = None, line: int | None = None, column: int | None = None,
                 pos: int | None = None, path: str | None = None):
        self.limit = limit
        self.value = value
        self.bound = bound
        self.what = what
        self.source = source
        self.line = line
        self.column = column
        self.pos = pos
        self.path = path
        where = source or ""
        if line is not None:
            where += f":{line}" + (f":{column}" if column is not None else "")
        if pos is not None:
            where += (", " if where else "") + f"bit {pos}"
        if path:                    # a JSON path 200 levels deep: its ends say enough
            shown = path if len(path) <= 160 else path[:70] + " ... " + path[-70:]
            where += (": " if where else "") + shown
        what = what or limit.replace("max_", "").replace("_", " ")
        text = (f"{what}: {value:,} exceeds the limit {limit} = {bound:,} (raise it with "
                f"Limits({limit}=...) or the CLI's --limit {limit}=N)")
        super().__init__(f"{where}: {text}" if where else text)


class ModelError(FbaCodecError):
    """A face/body model (FDP, BDP, their tables, the scene graph they name) is unusable.

    ``node`` names the node (type and DEF name, or its place), ``field`` the field at fault; the
    message says what is wrong.  Raised before anything is deformed or written."""

    def __init__(self, message: str, *, node: str | None = None, field: str | None = None):
        self.message = message
        self.node = node
        self.field = field
        where = node or ""
        if field:
            where = f"{where}.{field}" if where else field
        super().__init__(f"{where}: {message}" if where else message)
