"""The command line's errors and their exit codes, in one place."""

from __future__ import annotations

import sys


class CLIError(Exception):
    """A user error: printed as one line, exit status 2."""


def one_line(e: BaseException) -> str:
    """An error as one line, without Python's `[Errno N]` prefix."""
    if isinstance(e, OSError) and e.strerror:
        return e.strerror + (f": {e.filename}" if e.filename else "")
    return str(e).splitlines()[0] if str(e) else type(e).__name__


def exit_code(e: BaseException) -> int | None:
    """The exit status of a command that raised `e`: 2 for bad input (a `CLIError`, a
    bad value, a missing or existing file, another writer), 1 when a result could not be
    written, 130 when interrupted; `None` for an error that is a bug (re-raised)."""
    from .. import _io

    if isinstance(e, KeyboardInterrupt):
        return 130
    if isinstance(e, _io.WriteFailed):
        return 1
    if isinstance(e, CLIError | OSError | ValueError | _io.WriterRunning):
        return 2
    return None


def report(command: str, e: BaseException, output: str | None = None) -> int:
    """Print `e` as one line on standard error and return its exit status (re-raise a bug)."""
    code = exit_code(e)
    if code is None:
        raise e
    if code == 130:
        tail = ""
        if command == "sweep":
            out = output or "bifurcation.h5"
            tail = f": the chunks committed to {out} are safe; `gearjax sweep --resume -o {out}` finishes the run"
        print(f"gearjax {command}: interrupted{tail}", file=sys.stderr)
    else:
        text = str(e) if isinstance(e, CLIError) or code == 1 else one_line(e)
        print(f"gearjax {command}: error: {text}", file=sys.stderr)
    return code
