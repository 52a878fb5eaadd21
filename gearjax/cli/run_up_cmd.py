"""`gearjax run-up`: drive the gear pair through a range of speeds, as a test rig does.

The speed goes linearly in time from the first to the second value of --omega (or
--speed-rpm, through the design) over --record mesh periods, the forcing phase the integral
of the speed. With --both, the run-down from the second value back to the first
follows from where the run-up ended, so that the two show the hysteresis of the jumps.
Writes the run (each direction to its own HDF5 file, the run-down's name with
`_down`) and a PNG of the waterfall: the DTE's mesh-order amplitudes against speed.
"""

from __future__ import annotations

import time

from . import _args
from ._errors import CLIError


def configure_parser(sub) -> None:
    p = _args.add_command(sub, "run-up", doc=__doc__,
                          help="a run-up (or run-down) through a range of speeds; HDF5 and a waterfall PNG")
    p.add_argument("--preset", help="start from a preset's operating point (its design and parameters), e.g. rated")
    _args.add_physics_args(p)
    speed = p.add_mutually_exclusive_group()
    speed.add_argument("--omega", nargs=2, type=_args.positive_float, metavar=("START", "STOP"),
                       help="the speeds at the two ends, in units of omega_n (default 0.5 1.5)")
    speed.add_argument("--speed-rpm", nargs=2, type=_args.positive_float, metavar=("START", "STOP"),
                       help="the input speeds at the two ends, in rpm (through the design: --preset or --design)")
    p.add_argument("--record", type=_args.positive_int, default=3000,
                   help="mesh periods of the run, each one recorded (default 3000; the slower the run, the closer "
                        "its jumps to the folds)")
    p.add_argument("--transient", type=_args.nonnegative_int, default=300,
                   help="mesh periods at the start speed before the run (default 300)")
    p.add_argument("--both", action="store_true", help="the run-up, then the run-down back (hysteresis)")
    _args.add_result_outputs(p, "HDF5 output (default run_up.h5)")
    p.set_defaults(output="run_up.h5")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing")
    _args.add_solver_args(p, kernel=False)
    p.set_defaults(func=execute)


def execute(args) -> int:
    import numpy as np

    from .. import plot
    from .._design import GearDesign
    from .._orbits import run_up

    pr = _args.cli_preset_any(args.preset) if args.preset else None
    params, design, _ = _args.base_params(args, {}, pr)
    if args.speed_rpm is not None:
        design = design or GearDesign()
        omega = tuple(float(design.rpm_to_omega(v)) for v in args.speed_rpm)
    else:
        omega = tuple(args.omega) if args.omega is not None else (0.5, 1.5)
    if omega[0] == omega[1]:
        raise CLIError(f"the run's two speeds must differ, got {omega[0]:g} twice")
    solver = _args.settings(args, pr.model if pr else None)
    out, png = _args.result_paths(args, args.output, args.png)
    down_out = out.with_name(out.stem + "_down" + out.suffix) if args.both else None
    if down_out is not None:
        _args.result_paths(args, str(down_out), None)
    t = time.perf_counter()
    try:
        from .._orbits import settle

        y0 = np.asarray(settle(params.replace(omega=omega[0]), n_periods=args.transient, settings=solver)) \
            if args.transient else None  # fmt: skip
        if y0 is None:
            from .._model import default_state

            y0 = np.asarray(default_state(params))
        runs = [run_up(params, omega=omega, n_periods=args.record, settings=solver, y0=y0)]
        if args.both:
            runs.append(run_up(params, omega=omega[::-1], n_periods=args.record, settings=solver,
                               y0=np.asarray(runs[0].states[-1])))  # fmt: skip
    except ValueError as e:
        raise CLIError(str(e)) from None
    elapsed = time.perf_counter() - t
    for run, path in zip(runs, (out, down_out)):
        _args.save_result(run, path, overwrite=True, command_line=args.command_line)  # checked above
    if png is not None:
        plot.save(plot.waterfall_figure(*runs, design=design), png)
    if not args.quiet:
        print(f"run-up: {len(runs)} run{'s' if len(runs) > 1 else ''} of {args.record} mesh periods in "
              f"{elapsed:.1f} s")  # fmt: skip
        for run in runs:
            print(run.describe())
            if design is not None and len(run.jumps()):
                rpm = ", ".join(f"{v:.0f}" for v in np.asarray(design.omega_to_rpm(run.jumps())))
                print(f"  jumps at {rpm} rpm")
        print("wrote " + " and ".join(str(p) for p in (out, down_out, png) if p is not None))
    return 0
