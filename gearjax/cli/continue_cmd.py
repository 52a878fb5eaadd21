"""`gearjax continue`: follow a branch of periodic orbits in one parameter.

Pseudo-arclength continuation of the periodic orbit through the starting point, in the
parameter --vary from --from over --bounds: through folds, along its stable and unstable
parts alike, with its folds, period doublings and Neimark-Sacker points located and
named, and (unless --no-switch) the branches of doubled period followed from each period
doubling, up to --max-period. Writes the branch tree to HDF5 and a PNG (over a
brute-force diagram with --over).
"""

from __future__ import annotations

from . import _args
from ._args import settings as solver_settings
from ._errors import CLIError
from .stable_range import check_continuous


def configure_parser(sub) -> None:
    p = _args.add_command(sub, "continue", doc=__doc__,
                          help="continue a periodic orbit in one parameter: folds, unstable parts, branch switching")
    p.add_argument("--preset", help="start from a preset's operating point (its design and parameters); a "
                                    "bifurcation preset also gives --vary and --bounds")  # fmt: skip
    _args.add_physics_args(p)
    p.add_argument("--vary", metavar="NAME", help="the parameter continued in, e.g. omega")
    p.add_argument("--from", dest="start", type=float, metavar="VALUE",
                   help="its value at the start (default the operating point's)")
    p.add_argument("--bounds", metavar="LOW:HIGH", help="the interval the branch is followed in")
    p.add_argument("--period", type=_args.positive_int, default=1,
                   help="the orbit's period in mesh periods (default 1)")
    p.add_argument("--direction", choices=("both", "down", "up"), default="both",
                   help="which way from the start (default both)")
    p.add_argument("--no-switch", action="store_true", help="do not follow the branches born at period doublings")
    p.add_argument("--max-period", type=_args.positive_int, default=8,
                   help="the longest period switched to (default 8)")
    p.add_argument("--max-points", type=_args.positive_int, default=500, help="most points per branch (default 500)")
    p.add_argument("--step", type=_args.positive_float, help="first arclength step (default 1/100 of the bounds)")
    p.add_argument("--over", metavar="SWEEP", help="a sweep file over the same parameter: the figure draws the "
                                                   "branch over its brute-force diagram")  # fmt: skip
    p.add_argument("--quantity", default="X", metavar="Q",
                   help="what the figure draws: a state label at the Poincare section (X, dX, ...), x_range, "
                        "lam_rms, dte_rms or dynamic_factor (default X)")  # fmt: skip
    p.add_argument("--rpm", action="store_true", help="draw against input speed in rpm (a branch in omega of a run "
                                                      "with a design)")  # fmt: skip
    _args.add_result_outputs(p, "HDF5 output (default branch.h5)")
    p.set_defaults(output="branch.h5")
    _args.add_solver_args(p)
    p.set_defaults(func=execute)


def bounds_arg(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.split(":"))
    except ValueError:
        raise CLIError(f"--bounds expects LOW:HIGH, got {text!r}") from None
    if not lo < hi:
        raise CLIError(f"--bounds {text}: LOW must be below HIGH")
    return lo, hi


def branch_figure(branch, args, design=None):
    """The figure of `branch`, over the sweep file `args.over` if given."""
    from .. import plot

    over = None
    if getattr(args, "over", None):
        from .._sweep import load_sweep as load

        over = _args.read_file(load, args.over, states=True)
    try:
        return plot.branch_figure(branch, over=over, quantity=args.quantity or "X", rpm=args.rpm, design=design)
    except ValueError as e:
        raise CLIError(str(e)) from None



def execute(args) -> int:
    from .. import plot
    from .._search import continuation

    pr = _args.cli_preset_any(args.preset) if args.preset else None
    name = args.vary or (next(iter(pr.vary)) if pr is not None and pr.vary else None)
    if name is None:
        raise CLIError("give the parameter to continue in with --vary NAME (e.g. --vary omega)")
    check_continuous(name, "--vary")
    if args.bounds:
        lo, hi = bounds_arg(args.bounds)
    elif pr is not None and name in pr.vary:
        lo, hi = float(min(pr.vary[name])), float(max(pr.vary[name]))
    else:
        raise CLIError("give the interval with --bounds LOW:HIGH")
    out, png = _args.result_paths(args, args.output, args.png)
    params, design, _ = _args.base_params(args, {}, pr)
    if args.start is not None:
        try:
            params = params.replace(**{name: args.start})
        except ValueError as e:
            raise CLIError(str(e)) from None
    v = float(getattr(params, name))
    if not lo <= v <= hi:
        raise CLIError(f"the start {name} = {v:g} is outside --bounds {lo:g}:{hi:g} (set it with --from)")
    if args.rpm and (design is None or name != "omega"):
        raise CLIError("--rpm needs a branch in omega of a run with a design (--design or --preset)")
    try:
        b = continuation(params, name, bounds=(lo, hi), period=args.period, step=args.step,
                         max_points=args.max_points, switch=not args.no_switch, max_period=args.max_period,
                         direction=args.direction, settings=solver_settings(args))  # fmt: skip
    except ValueError as e:
        raise CLIError(str(e)) from None
    _args.save_result(b, out, overwrite=args.overwrite, command_line=args.command_line, design=design)
    print(b.describe())
    if png is not None:
        plot.save(branch_figure(b, args, design), png)
    print(f"wrote {out}" + (f" and {png}" if png is not None else ""))
    return 0
