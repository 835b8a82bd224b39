"""The one way fbacodec writes files: :func:`write_outputs`.

Every command of the CLI, and every library function that writes, computes all of its output
first and hands the whole set here.  The promise:

* **all or nothing**: each output is written to a temporary file beside its target; only when
  every one is complete are they renamed into place.  A failure while renaming puts back every
  target already replaced (from a hard link, or a copy, of the previous file) and removes the
  ones that did not exist: a failing command leaves every existing file as it was;
* **permissions of a plain** ``open()``: a new file gets ``0o666 & ~umask``, an existing one
  keeps its mode (``mkstemp`` alone would give 0600);
* **never onto an input**: an output that is the same file as one of ``inputs`` is refused, as
  is one path given twice;
* **regular files only**: a target that exists and is not a regular file (a directory, a
  device, a FIFO) is refused; a symbolic link is followed, as ``open()`` follows it;
* **errors name the output**, never a temporary file: :class:`~fbacodec.errors.OutputError`.

``-`` is stdout: written last, after the files, and not atomically (what a pipe user expects).
Binary data is not written to a terminal.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
import sys
import tempfile
from pathlib import Path
from typing import IO, Iterable, Iterator, Sequence, Union

from .errors import OutputError

__all__ = ["write_outputs", "write_output", "check_output_path", "read_input_bytes",
           "atomic_output"]

Content = Union[bytes, str]
PathLike = Union[str, "os.PathLike[str]"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _stdout_is_terminal() -> bool:
    try:
        return sys.stdout.isatty()
    except (AttributeError, ValueError):
        return False


def _same_file(a: str, b: str) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


def check_output_path(path: PathLike, inputs: Iterable[PathLike] = (), what: str = "output"
                      ) -> str:
    """The real path an output will be written to, after every check that can be made before
    any work: an existing target must be a regular file (links followed), its directory must
    exist, and it must not be one of ``inputs``.  ``-`` (stdout) passes as it is."""
    p = os.fspath(path)
    if p == "-":
        return p
    if p == "":
        raise OutputError(f"the {what} file name is empty")
    real = os.path.realpath(p)
    if os.path.lexists(p):
        try:
            mode = os.stat(p).st_mode
        except OSError as e:                  # a dangling link: open() would create its target
            if not os.path.islink(p):
                raise OutputError(f"{p}: cannot write the {what} ({e.strerror or e})") from None
            mode = None
        if mode is not None and not stat.S_ISREG(mode):
            kind = "a directory" if stat.S_ISDIR(mode) else "not a regular file"
            raise OutputError(f"{p}: is {kind}; the {what} must be a file name")
    parent = os.path.dirname(real) or "."
    if not os.path.isdir(parent):
        raise OutputError(f"{p}: directory {os.path.dirname(p) or '.'} does not exist")
    for inp in inputs:
        i = os.fspath(inp)
        if i != "-" and os.path.exists(i) and _same_file(i, p):
            raise OutputError(f"{p}: is also an input of this command; write the {what} to "
                              f"another file")
    return real


def _temp_beside(real: str, shown: str) -> tuple[int, str]:
    try:
        return tempfile.mkstemp(prefix=f".{os.path.basename(real)}.", suffix=".tmp",
                                dir=os.path.dirname(real) or ".")
    except OSError as e:
        raise OutputError(f"{shown}: cannot write ({e.strerror or e})") from None


def _backup(real: str) -> str | None:
    """A second name for the current content of ``real`` (a hard link, else a copy)."""
    if not os.path.exists(real):
        return None
    fd, name = tempfile.mkstemp(prefix=f".{os.path.basename(real)}.", suffix=".old",
                                dir=os.path.dirname(real) or ".")
    os.close(fd)
    os.unlink(name)
    try:
        os.link(real, name)
    except OSError:
        shutil.copy2(real, name)
    return name


def write_outputs(outputs: Sequence[tuple[PathLike, Content]], *,
                  inputs: Iterable[PathLike] = ()) -> list[str]:
    """Write every ``(path, content)`` (bytes, or str written as UTF-8) all together or not at
    all, with the guarantees of this module.  Returns the paths written (as given)."""
    inputs = [os.fspath(i) for i in inputs]
    planned: list[tuple[str, str, Content]] = []       # (as given, real path, content)
    stdout: list[Content] = []
    seen: dict[str, str] = {}
    for path, content in outputs:
        shown = os.fspath(path)
        if shown == "-":
            if stdout:
                raise OutputError("two outputs want stdout ('-')")
            if isinstance(content, bytes) and _stdout_is_terminal():
                raise OutputError("refusing to write binary data to a terminal; redirect "
                                  "stdout or give -o FILE")
            stdout.append(content)
            continue
        real = check_output_path(shown, inputs)
        if real in seen:
            raise OutputError(f"{shown}: given twice as an output (also as {seen[real]})")
        seen[real] = shown
        planned.append((shown, real, content))

    new_mode = 0o666 & ~_umask()
    temps: list[tuple[str, str, str]] = []              # (temporary, real, as given)
    try:
        for shown, real, content in planned:
            fd, tmp = _temp_beside(real, shown)
            temps.append((tmp, real, shown))
            try:
                mode = stat.S_IMODE(os.stat(real).st_mode) if os.path.exists(real) else new_mode
                os.fchmod(fd, mode)
                with os.fdopen(fd, "wb") as f:
                    f.write(content.encode("utf-8") if isinstance(content, str) else content)
            except OSError as e:
                raise OutputError(f"{shown}: cannot write ({e.strerror or e})") from None
        _commit(temps)
    except BaseException:
        for tmp, _, _ in temps:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        raise
    for content in stdout:
        stream = sys.stdout.buffer if isinstance(content, bytes) else sys.stdout
        stream.write(content)
        stream.flush()
    return [os.fspath(p) for p, _ in outputs]


def _commit(temps: list[tuple[str, str, str]]) -> None:
    """Rename every temporary file onto its target; on a failure put every target back."""
    if len(temps) == 1:                     # one rename is atomic by itself
        tmp, real, shown = temps[0]
        try:
            os.replace(tmp, real)
        except OSError as e:
            raise OutputError(f"{shown}: cannot write ({e.strerror or e})") from None
        return
    backups: list[tuple[str, str | None]] = []
    try:
        for _, real, _ in temps:
            backups.append((real, _backup(real)))
    except OSError as e:
        for _, b in backups:
            if b:
                with contextlib.suppress(OSError):
                    os.unlink(b)
        raise OutputError(f"cannot write the outputs ({e.strerror or e})") from None
    done: list[int] = []
    try:
        for k, (tmp, real, shown) in enumerate(temps):
            try:
                os.replace(tmp, real)
            except OSError as e:
                raise OutputError(f"{shown}: cannot write ({e.strerror or e})") from None
            done.append(k)
    except BaseException:
        for k in done:                      # put back what was there before
            real, backup = backups[k]
            with contextlib.suppress(OSError):
                if backup is None:
                    os.unlink(real)
                else:
                    os.replace(backup, real)
        raise
    finally:
        for _, backup in backups:
            if backup:
                with contextlib.suppress(OSError):
                    os.unlink(backup)


def write_output(path: PathLike, content: Content, *, inputs: Iterable[PathLike] = ()) -> None:
    """:func:`write_outputs` of one output."""
    write_outputs([(path, content)], inputs=inputs)


@contextlib.contextmanager
def atomic_output(path: PathLike, mode: str = "wb") -> Iterator[IO]:
    """A file object whose content becomes ``path`` (through :func:`write_output`) when the
    block succeeds; nothing is written when it fails."""
    import io
    buf: IO = io.BytesIO() if "b" in mode else io.StringIO(newline="")
    yield buf
    write_output(path, buf.getvalue())


def read_input_bytes(path: PathLike) -> bytes:
    """Read a whole input file; ``-`` reads stdin."""
    if os.fspath(path) == "-":
        return sys.stdin.buffer.read()
    return Path(path).read_bytes()
