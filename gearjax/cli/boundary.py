"""`gearjax boundary`: trace the edge of a stable region in a plane of two parameters.

Follow the curve where the periodic orbit's stability margin (1 - max |Floquet
multiplier|) is zero through a plane of two parameters, by pseudo-arclength continuation
with autodiff derivatives, starting from the nearer end of the first parameter's stable
range around the --set point. Writes the polyline to HDF5 and a PNG, over the class map
of an analysed 2-D sweep with --over.
"""

from __future__ import annotations

from . import _args
from ._args import settings as solver_settings
from ._errors import CLIError
from .stable_range import check_continuous


def configure_parser(sub) -> None:
    p = _args.add_command(sub, "boundary", doc=__doc__,
                          help="trace the edge of a stable region in a plane of two parameters")
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="a parameter of the starting point, a stable orbit (repeatable)")
    p.add_argument("--bounds", action="append", metavar="NAME=LOW:HIGH",
                   help="one of the two parameters and its range (give it twice)")
    p.add_argument("--period", type=_args.positive_int, default=1,
                   help="the orbit's period in mesh periods (default 1)")
    p.add_argument("--max-points", type=_args.positive_int, default=200, help="most points traced (default 200)")
    p.add_argument("--step", type=_args.positive_float,
                   help="first arclength step, in units of the box's sides (default 1/40 of its diagonal)")
    p.add_argument("--over", metavar="SWEEP", help="an analysed 2-D grid sweep of the same two parameters: the "
                                                   "figure draws the boundary over its class map")
    _args.add_result_outputs(p, "HDF5 output (default boundary.h5)")
    p.set_defaults(output="boundary.h5")
    _args.add_solver_args(p, kernel=False)
    _args.add_model_arg(p)
    p.set_defaults(func=execute)


def named_interval(text: str, flag: str = "--bounds") -> tuple[str, float, float]:
    """`NAME=LOW:HIGH` of the option `flag` as `(name, low, high)`, or a one-line error."""
    name, sep, rng = text.partition("=")
    try:
        if not sep:
            raise ValueError
        lo, hi = (float(v) for v in rng.split(":"))
    except ValueError:
        raise CLIError(f"{flag} expects NAME=LOW:HIGH, got {text!r}") from None
    if not (lo < hi):
        raise CLIError(f"{flag} {text}: LOW must be below HIGH")
    return name.strip(), lo, hi


def read_analysed_map(path):
    """A sweep file's samples and analysis, to draw a boundary over."""
    from .._sweep import load_sweep as load
    from .._sweep import read_analysis_or_none

    return _args.read_file(load, path, states=False), _args.read_file(read_analysis_or_none, path)


def boundary_figure(b, over):
    """The figure of boundary `b`, over the class map `over` of [`read_analysed_map`][] (or None)."""
    from .. import plot

    try:
        return plot.boundary_figure(b, over=over)
    except ValueError as e:
        raise CLIError(str(e)) from None


def wrote(out, png) -> str:
    return f"wrote {out} and {png}" if png is not None else f"wrote {out}"



def execute(args) -> int:
    from .. import plot
    from .._search import boundary

    box = [named_interval(t) for t in args.bounds or []]
    if len(box) != 2 or box[0][0] == box[1][0]:
        raise CLIError("give --bounds twice, for two different parameters (e.g. --bounds omega=1.5:1.7 "
                       "--bounds F_e=0.5:0.7)")  # fmt: skip
    for name, _, _ in box:
        check_continuous(name, "--bounds")
    out, png = _args.result_paths(args, args.output, args.png)
    over = read_analysed_map(args.over) if args.over else None
    params = _args.params_from_sets(args.set or [])
    names = (box[0][0], box[1][0])
    for name, lo, hi in box:
        v = float(getattr(params, name))
        if not lo <= v <= hi:
            raise CLIError(f"the start {name} = {v:g} is outside --bounds {name}={lo:g}:{hi:g} (set it with --set)")
    b = boundary(params, names, bounds=((box[0][1], box[0][2]), (box[1][1], box[1][2])), period=args.period,
                 max_points=args.max_points, step=args.step, settings=solver_settings(args))  # fmt: skip
    _args.save_result(b, out, overwrite=args.overwrite, command_line=args.command_line)
    kinds = ", ".join(f"{k} ({b.kinds.count(k)})" for k in dict.fromkeys(b.kinds))
    print(f"traced {len(b.points)} points of margin = 0 in ({names[0]}, {names[1]}): {kinds}; stopped: {b.stop}")
    print(f"  {b.evaluations} orbit solves, {b.integrations} period integrations, {b.seconds:.1f} s")
    if png is not None:
        plot.save(boundary_figure(b, over), png)
    print(wrote(out, png))
    return 0
