"""The `gearjax` command line: the parser of all commands, and `main`."""

from __future__ import annotations

import argparse
import sys

from . import (
    analyse,
    attractors_cmd,
    boundary,
    continue_cmd,
    info,
    merge,
    optimize,
    orbit,
    params,
    plot_cmd,
    presets,
    ranges,
    run_up_cmd,
    stable_range,
    sweep,
)
from ._errors import report

# In the order `gearjax --help` lists them.
COMMANDS = (orbit, run_up_cmd, sweep, merge, plot_cmd, info, presets, analyse, ranges, stable_range, boundary,
            continue_cmd, attractors_cmd, optimize, params)


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (the usage is one `--help` away)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="gearjax",
        description=(
            "Nonlinear dynamics of a spur-gear pair: the 18-DOF bending-torsion-swing model "
            "of Jin et al. (2022). Parameters are the dimensionless names of docs/model.md "
            "(`gearjax params` lists them)."
        ),
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for command in COMMANDS:
        command.configure_parser(sub)
    return parser


def _join_negative_values(argv: list[str]) -> list[str]:
    """`--shard -1/4` as `--shard=-1/4`, so that the value is checked (argparse would
    take `-1/4` for an option and say only "expected one argument")."""
    out, i = [], 0
    while i < len(argv):
        if argv[i] == "--shard" and i + 1 < len(argv) and argv[i + 1].startswith("-") and argv[i + 1][1:2].isdigit():
            out.append(f"--shard={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def main(argv: list[str] | None = None) -> int:
    """Run one `gearjax` command; **returns** its exit status (2 for bad input, 1 for a
    failed point with --strict or a failed write, 130 when interrupted). `--help` and
    argparse's usage errors exit through `SystemExit`, as argparse does."""
    import shlex

    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(_join_negative_values(argv))
    args.command_line = "gearjax " + shlex.join(argv)
    try:
        return args.func(args)
    except BrokenPipeError:
        # The reader went away (`gearjax presets | head`): stop writing, quietly.
        _silence_stdout()
        return 0
    except (Exception, KeyboardInterrupt) as e:
        return report(args.command, e, getattr(args, "output", None))


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's last flush at exit does not
    fail on the closed pipe again."""
    import os

    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        return  # not a real file (captured in tests)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, fd)
    os.close(devnull)
