"""`gearjax stable-range`: the stable interval of one parameter around a point."""

from __future__ import annotations

import time

from ._args import add_model_arg, add_solver_args, params_from_sets, positive_int, settings
from ._errors import CLIError


def configure_parser(sub) -> None:
    p = sub.add_parser("stable-range", help="the stable interval of one parameter around a point, by gradient",
                       description="The largest interval of one parameter around the given point on which its "
                                   "periodic orbit stays stable: the orbit is continued from the point and each end "
                                   "located by Newton iteration on the stability margin (1 - max |Floquet "
                                   "multiplier|), with the bifurcation type at each end.")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help="a fixed parameter (repeatable)")
    p.add_argument("--vary", required=True, metavar="NAME", help="the parameter varied, e.g. omega")
    p.add_argument("--around", required=True, type=float, help="its value at the starting point")
    p.add_argument("--bounds", required=True, metavar="LOW:HIGH", help="the interval searched")
    p.add_argument("--period", type=positive_int, default=1, help="the orbit's period in mesh periods (default 1)")
    p.add_argument("--tol", type=float, default=1e-6, help="resolution of each end (default 1e-6)")
    add_solver_args(p, kernel=False)
    add_model_arg(p)
    p.set_defaults(func=execute)


def check_continuous(name: str, flag: str) -> None:
    """Refuse a parameter that is not a continuous scalar (a gradient needs one)."""
    from .._model import is_continuous

    if not is_continuous(name):
        raise CLIError(f"{flag} {name}: not a continuous scalar parameter; see `gearjax params`")


def execute(args) -> int:
    from .._search import stable_range

    try:
        lo, hi = (float(v) for v in args.bounds.split(":"))
    except ValueError:
        raise CLIError(f"--bounds expects LOW:HIGH, got {args.bounds!r}") from None
    check_continuous(args.vary, "--vary")
    params = params_from_sets((args.set or []) + [f"{args.vary}={args.around}"])
    t0 = time.perf_counter()
    r = stable_range(params, args.vary, bounds=(lo, hi), period=args.period, settings=settings(args), tol=args.tol)
    print(r.describe())
    print(f"  {args.vary}: low end {r.lo:.7f} ({r.lo_kind}), high end {r.hi:.7f} ({r.hi_kind}); "
          f"{r.evaluations} orbit solves, {r.integrations} period integrations, {time.perf_counter() - t0:.1f} s")
    return 0
