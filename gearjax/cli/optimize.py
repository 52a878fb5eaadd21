"""`gearjax optimize`: search for a stable, quiet design by gradient (config in TOML).

Minimise a vibration measure of the settled periodic orbit (mesh-force RMS,
transmission-error RMS or the separated fraction) over chosen parameters within bounds,
subject to a stability margin, by projected Adam from many starts at once; the best
designs are verified with the exact backlash. The parameters may be dimensionless (xi,
Kbxy, K1, ...) or GearDesign fields in SI units (bearing_stiffness in N/m, torque in N
m, ...). Writes HDF5 and a PNG (objective history, before/after orbits).
docs/optimization.md has an example config.
"""

from __future__ import annotations

import sys

from ._args import (
    add_command,
    add_model_arg,
    add_renamed,
    add_result_outputs,
    add_solver_args,
    base_params,
    nonnegative_int,
    positive_int,
    result_paths,
    save_result,
    settings,
)
from ._config import optimize_config
from ._errors import CLIError, one_line
from .boundary import wrote


def configure_parser(sub) -> None:
    p = add_command(sub, "optimize", help="search for a stable, quiet design by gradient (config in TOML)", doc=__doc__)
    p.add_argument("--config", required=True, metavar="FILE.toml",
                   help="the search: preset, design, set, vary (name = [low, high]), objective, min_margin, starts, "
                        "steps, learning_rate, penalty, period, seed, verify, output, png, steps_per_period, "
                        "max_step")
    p.add_argument("--design", action="append", metavar="FIELD=VALUE", help="an SI design input (repeatable)")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help="a dimensionless parameter (repeatable)")
    p.add_argument("--starts", type=positive_int, help="starting points (overrides the config)")
    add_renamed(p, "--iterations", "--steps", type=nonnegative_int, dest="iterations", metavar="N",
                help="Adam's iterations (overrides the config's n_iterations)")
    add_result_outputs(p, "HDF5 output (default the config's output, else optimize.h5)")
    add_solver_args(p, kernel=False)
    add_model_arg(p)
    p.set_defaults(func=execute)


def _report(r, objective: str, names) -> None:
    ok = int(r.feasible.sum())
    print(f"optimize {objective} over {', '.join(names)}: {ok} of {len(r.x)} starts feasible (margin >= "
          f"{r.min_margin:g}); {r.evaluations} orbit solves, {r.seconds:.1f} s")
    print(f"best design: {objective} {r.objective[0]:.6g}, margin {r.margin[0]:.4f}, at eps = 0: "
          f"{r.verified[0] if r.verified else 'not verified'}")
    print(r.describe(0))
    if r.before is not None and r.after is not None:
        b, a = r.before, r.after
        print(f"before: {b['motion']} (lambda_1 {b['lyapunov']:.3g}), mesh-force RMS {b['mesh_force_rms']:.5g}; "
              f"after: {a['motion']} (lambda_1 {a['lyapunov']:.3g}), mesh-force RMS {a['mesh_force_rms']:.5g}")



def execute(args) -> int:
    from .. import plot
    from .._design import DESIGN_UNITS, GearDesign
    from .._model import SCALAR_NAMES
    from .._search import OBJECTIVES, OptimizeOptions, optimize
    from .._search._measures import RENAMED_OBJECTIVES

    cfg = optimize_config(args.config)
    pr = None
    if "preset" in cfg:
        from .._presets import preset

        try:
            pr = preset(cfg["preset"])
        except ValueError as e:
            raise CLIError(str(e)) from None
    out, png = result_paths(args, args.output or cfg.get("output", "optimize.h5"), args.png or cfg.get("png"))
    params, design, _ = base_params(args, cfg, pr)
    names = tuple(cfg["vary"])
    for k in names:
        if k not in SCALAR_NAMES and k not in DESIGN_UNITS:
            raise CLIError(f"vary.{k}: not a model parameter (`gearjax params`) nor a design field "
                           f"({', '.join(DESIGN_UNITS)})")  # fmt: skip
        if k not in SCALAR_NAMES and design is None:
            design = GearDesign()
    objective = cfg.get("objective", "mesh_force_rms")
    if objective in RENAMED_OBJECTIVES:
        print(f"gearjax optimize: note: objective {objective!r} is now {RENAMED_OBJECTIVES[objective]!r}",
              file=sys.stderr)
        objective = RENAMED_OBJECTIVES[objective]
    if objective not in OBJECTIVES:
        raise CLIError(f"objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
    if args.steps_per_period is None and "steps_per_period" in cfg:
        args.steps_per_period = cfg["steps_per_period"]
    if args.max_step is None and "max_step" in cfg:
        args.max_step = float(cfg["max_step"])
    kw = {k: cfg[k] for k in ("starts", "period") if k in cfg}
    opts = {k: cfg[k] for k in ("min_margin", "n_iterations", "learning_rate", "penalty", "seed", "verify") if k in cfg}
    if "steps" in cfg:  # the config's old name of n_iterations
        print("gearjax optimize: the config key 'steps' is now 'n_iterations'; the old name will be removed in the "
              "next release", file=sys.stderr)  # fmt: skip
        opts.setdefault("n_iterations", cfg["steps"])
    if args.starts is not None:
        kw["starts"] = args.starts
    if args.iterations is not None:
        opts["n_iterations"] = args.iterations
    try:
        r = optimize(params, names, bounds=tuple(tuple(cfg["vary"][k]) for k in names), design=design,
                     objective=objective, options=OptimizeOptions(**opts),
                     settings=settings(args, cfg.get("model") or (pr.model if pr else None)), **kw)  # fmt: skip
    except (TypeError, ValueError) as e:
        raise CLIError(one_line(e)) from None
    save_result(r, out, overwrite=args.overwrite, command_line=args.command_line)
    _report(r, objective, names)
    if png is not None:
        plot.save(plot.optimize_figure(r), png)
    print(wrote(out, png))
    return 0
