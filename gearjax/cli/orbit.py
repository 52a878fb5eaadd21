"""`gearjax orbit`: integrate one parameter point; write its time history and a figure.

Integrate one parameter point (the reference point unless --set or --from-sweep says
otherwise), discard a transient, and write the time history to HDF5 and a PNG with the
phase portrait, Poincaré map, time history and spectrum.
"""

from __future__ import annotations

import time

from . import _args
from ._errors import CLIError


def configure_parser(sub) -> None:
    p = _args.add_command(sub, "orbit", doc=__doc__,
                          help="integrate one parameter point; write HDF5 and a PNG of its orbit")
    p.add_argument("--preset", help="an orbit figure of the paper: fig10 ... fig13, fig16 ... fig20, fig22 ... "
                   "fig25, fig28 ... fig30, fig32 ... fig34, fig36 ... fig39")
    _args.add_physics_args(p)
    p.add_argument("--from-sweep", metavar="FILE",
                   help="the parameters of a point of a sweep file, continued from its final state")
    p.add_argument("--point", type=_args.nonnegative_int, default=0, help="the point index in --from-sweep (default 0)")
    p.add_argument("--transient", type=_args.nonnegative_int,
                   help="mesh periods discarded (default 300; 0 with --from-sweep, which continues from the "
                   "point's final state)")
    _args.add_renamed(p, "--record", "--periods", type=_args.positive_int, dest="periods", metavar="N",
                      help="mesh periods recorded (default 100)")
    p.add_argument("--shown-periods", type=_args.positive_int,
                   help="mesh periods drawn in the time history (default 6, as the paper's figures)")
    p.add_argument("--floquet", action="store_true",
                   help="for a periodic orbit, find it by Newton shooting and put its largest Floquet multiplier "
                        "in the title (a minute on a CPU)")
    p.add_argument("--samples-per-period", type=_args.positive_int, default=64, help="samples per period (default 64)")
    p.add_argument("-o", "--output", default="orbit.h5", help="HDF5 output (default orbit.h5)")
    p.add_argument("--png", help="PNG output (default: the HDF5 name with .png)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing")
    _args.add_solver_args(p, method=True)
    p.set_defaults(func=execute)


def motion_text(ys, poincare) -> str:
    """A one-line description of an orbit's motion from its Poincare samples of (X, X'):
    its period at the resolution of the figure (samples repeat within 1e-3 of the
    orbit's range), or the number of distinct points when it has none within 32 mesh
    periods. (The analysis' stricter rule, `gearjax.sample_period` at 1e-6, calls a
    slowly converging orbit "not settled", or sees a spurious long period in it.)"""
    import numpy as np

    from .._analysis import distinct_points, period

    pts = np.asarray(poincare)[:, [0, 17]]
    if not np.all(np.isfinite(pts)):
        return "failed (non-finite state)"
    scale = np.maximum(np.ptp(np.asarray(ys)[:, [0, 17]], axis=0), 1e-12)
    k = int(period(pts[None], scale=scale)[0])
    if k:
        return f"period-{k}"
    n = int(distinct_points(pts[None], scale=scale)[0])
    return f"not periodic within 32 periods: {n} distinct Poincaré points of {len(pts)} (quasi-periodic or chaotic)"


def floquet_text(params, y_end, period: int, settings) -> str:
    """The largest Floquet multiplier of the period-`period` orbit near `y_end`."""
    from .._orbits import periodic_orbit

    # The map is integrated with fixed steps (the sweeps' rule) whatever integrated the
    # orbit: an adaptive run's end state is only Newton's start.
    orbit = periodic_orbit(params, period=period, y0=y_end, settings=settings.replace(method="rk4"))
    if not bool(orbit.converged):
        return "Floquet: orbit not found by Newton"
    mu = abs(complex(orbit.critical_multiplier))
    return f"largest Floquet multiplier |mu| = {mu:.4f} ({'stable' if mu < 1 else 'unstable'})"


def _title(pr, params, motion: str, transient: int, periods: int) -> str:
    if pr is not None:
        what = f"{pr.figure} (preset {pr.name}): {pr.varied} = {pr.value:g}"
        if pr.axis is not None:
            what += f" ({pr.axis[0]} = {pr.axis[2] * pr.value:g} {pr.axis[1]})"
    else:
        what = f"ω = {float(params.omega):g}"
    return f"{what}; {motion}\nlast {periods} of {transient + periods} mesh periods"


def execute(args) -> int:
    import numpy as np

    from .. import _io, plot
    from .._integrate import STATUS_NAMES, simulate

    pr = _args.cli_preset(args.preset, "orbit") if args.preset else None
    design = None
    start, sweep_model = None, None
    if args.from_sweep:
        if pr is not None:
            raise CLIError("give one of --preset and --from-sweep")
        params = _args.params_from_sets(args.set, _args.point_from_sweep(args.from_sweep, args.point))
        # Continued from the point's final state, so that the orbit is the attractor the
        # sweep recorded (where motions coexist, the default start may reach another).
        start, sweep_model = _io.sweep_point_state(args.from_sweep, args.point)
    else:
        params, design, _ = _args.base_params(args, {}, pr)
    default_transient = (pr.n_transient if pr else 300) if start is None else 0
    transient = args.transient if args.transient is not None else default_transient
    periods = args.periods if args.periods is not None else (pr.n_record if pr else 100)
    shown = args.shown_periods if args.shown_periods is not None else (pr.shown_periods if pr else 6)
    solver = _args.settings(args, pr.model if pr else sweep_model)
    out, png = _args.result_paths(args, args.output, args.png)
    t = time.perf_counter()
    y0 = start
    if transient:
        y0 = np.asarray(simulate(params, n_periods=transient, y0=y0, samples_per_period=1, settings=solver).ys[-1])
    orbit = simulate(params, n_periods=periods, y0=y0, samples_per_period=args.samples_per_period, settings=solver)
    orbit.ys.block_until_ready()
    elapsed = time.perf_counter() - t
    _io.write_orbit(out, orbit, n_transient=transient, command_line=args.command_line, overwrite=True)  # checked above
    motion = motion_text(orbit.ys, orbit.poincare)
    if args.floquet and motion.startswith("period-"):
        motion += "; " + floquet_text(params, np.asarray(orbit.ys[-1]), int(motion.split("-")[1]), solver)
    scale, unit = 1.0, ""
    if args.mm:
        from .._design import GearDesign

        scale, unit = (design or GearDesign()).length_scale * 1e3, "mm"
    mesh = orbit.mesh_measures()
    fig = plot.orbit_figure(orbit.ts, orbit.ys, orbit.poincare, omega=float(params.omega),
                            title=_title(pr, params, motion, transient, periods), shown_periods=shown, scale=scale,
                            unit=unit, params=params, mesh=mesh, model=orbit.model)  # fmt: skip
    plot.save(fig, png)
    status = int(orbit.status)
    if not args.quiet:
        print(f"orbit: {transient + periods} periods in {elapsed:.1f} s, status {STATUS_NAMES[status]}; {motion}")
        print(f"mesh: {mesh.describe()}")
        print(f"wrote {out} and {png}")
    return 0 if status == 0 else 1
