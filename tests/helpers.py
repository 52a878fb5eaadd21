"""Shared by the tests: one runner of the `gearjax` command line, and small settings."""

from __future__ import annotations

import contextlib
import io
import os
import subprocess as _subprocess
import sys
from pathlib import Path

ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}
"""The environment of a CLI run in a separate process."""

SMALL_SWEEP = ("--transient", "2", "--record", "2", "--chunk-size", "1", "--devices", "1", "-q")
"""Flags of a sweep that checks logic, not accuracy: a few periods, one point per chunk."""


def run_cli(*args, cwd=None, env=None, subprocess: bool = False, timeout: float = 900):
    """Run `gearjax ARGS...` and return a `subprocess.CompletedProcess` (`returncode`,
    `stdout`, `stderr`).

    In this process by default (`gearjax.cli.main`, its output captured), so that the
    programs it compiles are shared with the other tests. `subprocess=True` (or `env`,
    which a separate process needs) runs `python -m gearjax.cli` instead, for what needs
    its own process: a kill and a resume, a signal, environment variables.
    """
    args = [str(a) for a in args]
    if subprocess or env is not None:
        return _subprocess.run([sys.executable, "-m", "gearjax.cli", *args], capture_output=True, text=True,
                               cwd=cwd, env=ENV if env is None else env, timeout=timeout)
    import matplotlib.pyplot as plt

    from gearjax.cli import main

    out, err = io.StringIO(), io.StringIO()
    here = Path.cwd()
    try:
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(args)
            except SystemExit as e:  # --help and argparse's usage errors
                code = e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
    finally:
        os.chdir(here)
        plt.close("all")
    return _subprocess.CompletedProcess(["gearjax", *args], code, out.getvalue(), err.getvalue())
