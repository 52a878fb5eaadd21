"""The `gearjax` command line: a thin shell over the library."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ._model import DESCRIPTIONS, PARAM_NAMES, REFERENCE


class CLIError(Exception):
    """A user error: printed as one line, exit status 2."""


def parse_assignment(text: str) -> tuple[str, float]:
    """`NAME=VALUE` to `(name, value)`, checking the name."""
    if "=" not in text:
        raise CLIError(f"--set expects NAME=VALUE, got {text!r}")
    name, value = (s.strip() for s in text.split("=", 1))
    if name not in PARAM_NAMES:
        raise CLIError(f"unknown parameter {name!r} in --set {text!r}; see `gearjax params`")
    try:
        v = float(value)
    except ValueError:
        raise CLIError(f"--set {name}: {value!r} is not a number") from None
    return name, v


def _params_from_sets(sets: list[str], base: dict | None = None):
    from ._model import GearParams

    values = dict(base or {})
    for s in sets or []:
        k, v = parse_assignment(s)
        values[k] = v
    try:
        return GearParams(**values)
    except ValueError as e:
        raise CLIError(str(e)) from None


def _settings(args):
    from ._solve import SolverSettings

    kw = {}
    if getattr(args, "method", None):
        kw["method"] = args.method
    if getattr(args, "steps_per_period", None):
        kw["steps_per_period"] = args.steps_per_period
    if getattr(args, "max_step", None):
        kw["max_step"] = args.max_step
    if getattr(args, "float32", False):
        kw["dtype"] = "float32"
    try:
        return SolverSettings(**kw)
    except ValueError as e:
        raise CLIError(str(e)) from None


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


def _nonnegative_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {v}")
    return v


def _add_solver_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("solver")
    g.add_argument("--method", choices=("rk4", "adaptive"), help="integrator (default rk4: fixed steps per period)")
    g.add_argument("--steps-per-period", type=_positive_int, help="least RK4 steps per mesh period (default 256)")
    g.add_argument("--max-step", type=float, help="largest RK4 step in dimensionless time (default 0.05)")
    g.add_argument("--float32", action="store_true", help="integrate in float32 (faster, less accurate)")


def cmd_orbit(args) -> int:
    import numpy as np

    from . import _io, plot
    from ._solve import STATUS_NAMES, simulate

    base = {}
    if args.from_sweep:
        base = _point_from_sweep(args.from_sweep, args.point)
    params = _params_from_sets(args.set, base)
    settings = _settings(args)
    out = Path(args.output)
    png = Path(args.png) if args.png else out.with_suffix(".png")
    t = time.perf_counter()
    if args.transient:
        warm = simulate(params, n_periods=args.transient, samples_per_period=1, settings=settings)
        y0 = np.asarray(warm.ys[-1])
    else:
        y0 = None
    orbit = simulate(
        params, n_periods=args.periods, y0=y0, samples_per_period=args.samples_per_period, settings=settings
    )
    orbit.ys.block_until_ready()
    elapsed = time.perf_counter() - t
    _io.write_orbit(out, orbit, n_transient=args.transient)
    title = f"ω = {float(params.omega):g}, last {args.periods} of {args.transient + args.periods} periods"
    fig = plot.orbit_figure(orbit.ts, orbit.ys, orbit.poincare, omega=float(params.omega), title=title)
    plot.save(fig, png)
    status = int(orbit.status)
    if not args.quiet:
        print(f"orbit: {args.transient + args.periods} periods in {elapsed:.1f} s, status {STATUS_NAMES[status]}")
        print(f"wrote {out} and {png}")
    return 0 if status == 0 else 1


def _point_from_sweep(path, index):
    from . import _io

    try:
        return _io.sweep_point_params(path, index)
    except (FileNotFoundError, _io.NotAGearjaxFile, IndexError, KeyError) as e:
        raise CLIError(str(e)) from None


def cmd_params(args) -> int:
    print(f"{'name':<12} {'reference':>12}  meaning")
    for name in REFERENCE:
        print(f"{name:<12} {REFERENCE[name]:>12g}  {DESCRIPTIONS[name]}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gearjax",
        description=(
            "Nonlinear dynamics of a spur-gear pair: the 18-DOF bending-torsion-swing model "
            "of Jin et al. (2022). Parameters are the dimensionless names of MODEL.md "
            "(`gearjax params` lists them)."
        ),
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser(
        "orbit",
        help="integrate one parameter point; write HDF5 and a PNG of its orbit",
        description=(
            "Integrate one parameter point (the reference point unless --set or --from-sweep "
            "says otherwise), discard a transient, and write the time history to HDF5 and a PNG "
            "with the phase portrait, Poincaré map, time history and spectrum."
        ),
    )
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help="set a parameter (repeatable)")
    p.add_argument("--from-sweep", metavar="FILE", help="take the parameters of a point of a sweep file")
    p.add_argument("--point", type=_nonnegative_int, default=0, help="the point index in --from-sweep (default 0)")
    p.add_argument("--transient", type=_nonnegative_int, default=300, help="mesh periods discarded (default 300)")
    p.add_argument("--periods", type=_positive_int, default=100, help="mesh periods recorded (default 100)")
    p.add_argument("--samples-per-period", type=_positive_int, default=64, help="samples per period (default 64)")
    p.add_argument("-o", "--output", default="orbit.h5", help="HDF5 output (default orbit.h5)")
    p.add_argument("--png", help="PNG output (default: the HDF5 name with .png)")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing")
    _add_solver_args(p)
    p.set_defaults(func=cmd_orbit)

    p = sub.add_parser("params", help="list the model's parameters with reference values")
    p.set_defaults(func=cmd_params)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except CLIError as e:
        print(f"gearjax {args.command}: error: {e}", file=sys.stderr)
        return 2
    except (FileNotFoundError, ValueError) as e:
        print(f"gearjax {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
