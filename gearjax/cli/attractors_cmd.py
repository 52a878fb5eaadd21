"""`gearjax attractors` and `gearjax basins`: coexisting attractors of one parameter point.

`attractors`: integrate many initial conditions of one point (Sobol samples in --bounds
intervals of state entries), group the trajectories by their Poincare sets into distinct
attractors, analyse one of each (class, period, contact regime) and give the fraction of
initial conditions on each. With --vary NAME=RANGE, the same at each value of a parameter,
seeded by the value before's attractors and matched to them, so that each attractor keeps
its id along the parameter (births, deaths and mergers named). `basins`: the same on a
grid of a 2-D slice of the state space, drawn as the basin image. Each writes HDF5 and a PNG.
"""

from __future__ import annotations

from . import _args
from ._args import settings as solver_settings
from ._errors import CLIError


def _common(p) -> None:
    p.add_argument("--preset", help="start from a preset's operating point")
    _args.add_physics_args(p)
    p.add_argument("--transient", type=_args.nonnegative_int, default=300, help="mesh periods discarded (default 300)")
    _args.add_renamed(p, "--record", "--periods", type=_args.positive_int, default=64, dest="periods", metavar="N",
                      help="mesh periods recorded (default 64)")
    p.add_argument("--tol", type=_args.positive_float, default=1e-3,
                   help="periodic orbits match within this fraction of each entry's range (default 1e-3)")
    _args.add_solver_args(p)


def configure_parser(sub) -> None:
    p = _args.add_command(sub, "attractors", doc=__doc__,
                          help="the coexisting attractors of one point and the fraction of initial conditions on each")
    _common(p)
    _args.add_renamed(p, "--starts", "--ics", type=_args.positive_int, default=1000, dest="ics", metavar="N",
                      help="initial conditions (default 1000)")
    _args.add_renamed(p, "--bounds", "--bound", action="append", metavar="NAME=LOW:HIGH", dest="bound",
                   help="a state entry's sampling interval (repeatable; default X within 2 of its default, dX in "
                        "-2:2); the other entries at the default state")  # fmt: skip
    p.add_argument("--seed", type=_args.nonnegative_int, default=0, help="Sobol scrambling seed (default 0)")
    p.add_argument("--vary", metavar="NAME=RANGE",
                   help="follow the attractors across a parameter's values (LOW:HIGH:COUNT or V1,V2,...)")
    p.add_argument("--match-tol", type=_args.positive_float, default=None, metavar="D",
                   help="with --vary: the largest Poincare-set distance at which attractors at consecutive values "
                        "are the same (default no limit)")  # fmt: skip
    _args.add_result_outputs(p, "HDF5 output (default attractors.h5)")
    p.set_defaults(output="attractors.h5", func=execute_attractors)

    q = _args.add_command(sub, "basins", doc=__doc__, help="basins of attraction on a 2-D slice of the state space")
    _common(q)
    q.add_argument("--axis", action="append", metavar="NAME=LOW:HIGH",
                   help="a state entry of the slice and its range (give it twice; default X=-1:3, dX=-2:2)")
    q.add_argument("--resolution", default="200,200", metavar="NX,NY", help="grid of initial conditions (200,200)")
    _args.add_result_outputs(q, "HDF5 output (default basins.h5)")
    q.set_defaults(output="basins.h5", func=execute_basins)


def _interval(text: str, flag: str) -> tuple[str, float, float]:
    from .._model import STATE_LABELS
    from .boundary import named_interval

    name, lo, hi = named_interval(text, flag)
    if name not in STATE_LABELS:
        raise CLIError(f"{flag} {text}: unknown state entry {name!r} (X, X1, ..., dX, ...)")
    return name, lo, hi


def _point(args):
    pr = _args.cli_preset_any(args.preset) if args.preset else None
    params, design, _ = _args.base_params(args, {}, pr)
    return params



def _continued(args, params, bounds, settings, out, png) -> int:
    import math

    from .. import plot
    from .._analysis import attractor_continuation
    from ._request import parse_values
    from .stable_range import check_continuous

    name, sep, text = args.vary.partition("=")
    name = name.strip()
    if not sep or not name:
        raise CLIError(f"--vary expects NAME=RANGE, got {args.vary!r}")
    check_continuous(name, "--vary")
    values = parse_values(name, text, "grid")
    try:
        ac = attractor_continuation(params, name, values, n_starts=args.ics, bounds=bounds, n_transient=args.transient,
                                    n_record=args.periods, settings=settings, seed=args.seed, tol=args.tol,
                                    match_tol=math.inf if args.match_tol is None else args.match_tol)  # fmt: skip
    except ValueError as e:
        raise CLIError(str(e)) from None
    _args.save_result(ac, out, overwrite=args.overwrite, command_line=args.command_line)
    print(ac.describe())
    if png is not None:
        plot.save(plot.attractor_continuation_figure(ac), png)
    print(f"wrote {out}" + (f" and {png}" if png is not None else ""))
    return 0


def execute_attractors(args) -> int:
    from .. import plot
    from .._analysis import attractors

    out, png = _args.result_paths(args, args.output, args.png)
    bounds = None
    if args.bound:
        bounds = {n: (lo, hi) for n, lo, hi in (_interval(t, "--bounds") for t in args.bound)}
    params = _point(args)
    settings = solver_settings(args)
    if args.vary:
        return _continued(args, params, bounds, settings, out, png)
    if args.match_tol is not None:
        raise CLIError("--match-tol belongs to --vary (attractors followed across a parameter)")
    try:
        a = attractors(params, n_starts=args.ics, bounds=bounds, n_transient=args.transient, n_record=args.periods,
                       settings=settings, seed=args.seed, tol=args.tol)  # fmt: skip
    except ValueError as e:
        raise CLIError(str(e)) from None
    _args.save_result(a, out, overwrite=args.overwrite, command_line=args.command_line, settings=settings)
    print(a.describe())
    if png is not None:
        plot.save(plot.attractors_figure(a), png)
    print(f"wrote {out}" + (f" and {png}" if png is not None else ""))
    return 0


def execute_basins(args) -> int:
    from .. import plot
    from .._analysis import basins

    out, png = _args.result_paths(args, args.output, args.png)
    axes = [_interval(t, "--axis") for t in args.axis or []] or [("X", -1.0, 3.0), ("dX", -2.0, 2.0)]
    if len(axes) != 2 or axes[0][0] == axes[1][0]:
        raise CLIError("give --axis twice, for two different state entries (e.g. --axis X=-1:3 --axis dX=-2:2)")
    try:
        nx, ny = (int(v) for v in args.resolution.split(","))
    except ValueError:
        raise CLIError(f"--resolution expects NX,NY, got {args.resolution!r}") from None
    params = _point(args)
    settings = solver_settings(args)
    try:
        b = basins(params, axes=(axes[0][0], axes[1][0]), bounds=((axes[0][1], axes[0][2]), (axes[1][1], axes[1][2])),
                   resolution=(nx, ny), n_transient=args.transient, n_record=args.periods, settings=settings,
                   tol=args.tol)  # fmt: skip
    except ValueError as e:
        raise CLIError(str(e)) from None
    _args.save_result(b, out, overwrite=args.overwrite, command_line=args.command_line, settings=settings)
    print(b.attractors.describe())
    if png is not None:
        plot.save(plot.basin_figure(b), png)
    print(f"wrote {out}" + (f" and {png}" if png is not None else ""))
    return 0
