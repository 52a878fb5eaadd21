"""`gearjax plot`: a figure of a gearjax file (sweep, orbit, boundary or optimisation)."""

from __future__ import annotations

from pathlib import Path

from .. import _registry
from .._model import STATE_LABELS
from ._args import png_path, positive_int, read_file
from ._errors import CLIError
from .boundary import boundary_figure, read_analysed_map


def configure_parser(sub) -> None:
    p = sub.add_parser("plot", help="plot a sweep or orbit file",
                       description="Plot a gearjax file: a 1-D sweep as a bifurcation diagram, a 2-D sweep as a "
                                   "map of the number of distinct Poincaré points, an orbit as phase portrait, "
                                   "Poincaré map, time history and spectrum.")
    p.add_argument("file", help="a gearjax HDF5 file")
    p.add_argument("-o", "--output", help="PNG output (default: the file name with .png)")
    p.add_argument("--component", help="state component to plot (default X; same as --quantity)")
    p.add_argument("--quantity", metavar="Q[,Q...]",
                   help="vertical quantities of a bifurcation diagram, one panel each: state names (X, Xb1, Yb1, "
                        "...) or lam, the mesh deflection along the line of action (default X)")
    p.add_argument("--overlay", action="append", metavar="FILE",
                   help="another sweep over the same parameter, drawn in the same axes (repeatable)")
    p.add_argument("--label", help="legend label of FILE when overlaying (default its name)")
    p.add_argument("--mm", action="store_true", help="displacements in mm (when the file knows its length scale)")
    p.add_argument("--shown-periods", type=positive_int, help="orbit: periods drawn in the time history")
    p.add_argument("--over", metavar="SWEEP",
                   help="boundary or bifurcation curve: draw it over the class map of this analysed 2-D sweep "
                        "file; branch: over this "
                        "1-D sweep's brute-force diagram (up and down, with sweep --continuation)")
    p.add_argument("--rpm", action="store_true",
                   help="mesh measures against input speed in rpm (a sweep over omega of a run with a design, or "
                        "over speed_rpm)")
    p.add_argument("--regimes", action="store_true",
                   help="the contact regimes: a 2-D sweep's regime map, or a 1-D sweep's dynamic factor and DTE "
                        "RMS with the regimes shaded")
    p.add_argument("--iso", action="store_true",
                   help="with the dynamic factor of a 1-D sweep: ISO 6336-1 Method B's K_v of the sweep's design "
                        "beside it (a sweep made with a preset or --design)")
    p.add_argument("--orders", action="store_true",
                   help="the order map (waterfall) of a 1-D sweep: the mesh deflection's amplitude at the mesh "
                        "orders k/m against speed")
    p.add_argument("--attractors", action="store_true",
                   help="an analysed sweep with several initial conditions (sweep --starts N): the attractor fractions "
                        "along a 1-D sweep, the map of the fraction in impacting motion over a 2-D grid")
    p.set_defaults(func=execute)


def _read_sweep(path, label):
    """`(label, SweepResult)` of a sweep file, as the sweep figure takes it."""
    from .._sweep import load_sweep as load

    return label, read_file(load, path, states=False)


#: Quantities of a branch besides the state labels (`gearjax.Branch.quantity`).
BRANCH_QUANTITIES = ("x_range", "x_min", "x_max", "lam_rms", "dte_rms", "dynamic_factor")

#: Quantities of a sweep's mesh measures, drawn against speed with the regimes shaded.
MESH_QUANTITIES = ("dynamic_factor", "dte_rms", "dte_pp", "mesh_force_max", "mesh_force_rms", "separated_fraction",
                   "back_contact_fraction")  # fmt: skip


def _mesh(args, quantities, data):
    from .. import plot

    result = data[1]
    try:
        if args.orders:
            return plot.order_map_figure(result, rpm=args.rpm)
        if args.regimes and len(result.values) == 2 and result.spec.mode == "grid":
            return plot.regime_map_figure(result)
        iso = None
        if args.iso:
            fields = result.spec.label("design")
            if not fields:
                raise CLIError(f"{args.file} records no gear design: sweep with a preset or --design to draw "
                               "ISO 6336-1's dynamic factor beside the simulated one")  # fmt: skip
            from .._design import GearDesign

            iso = GearDesign.from_dict(fields)
        return plot.dynamic_factor_figure(result, quantities=quantities or ("dynamic_factor", "dte_rms"),
                                          rpm=args.rpm, iso=iso, design=iso)  # fmt: skip
    except ValueError as e:
        raise CLIError(str(e)) from None


def _sweep(args, quantities):
    from .. import plot
    from .._sweep import read_analysis_or_none

    data = _read_sweep(args.file, args.label or Path(args.file).stem)
    if args.attractors:
        from .._sweep import attractor_fractions
        from ..errors import NotAnalysed

        try:
            fr = read_file(attractor_fractions, args.file)
        except NotAnalysed:
            raise CLIError(f"{args.file} has no attractors: sweep with --starts N (N > 1), "
                           "then gearjax analyse it") from None
        try:
            return plot.sweep_attractors_figure(data, fr)
        except ValueError as e:
            raise CLIError(str(e)) from None
    mesh_q = [q for q in quantities or () if q in MESH_QUANTITIES]
    if mesh_q and len(mesh_q) != len(quantities):
        raise CLIError("--quantity mixes mesh measures and state quantities: draw them in separate figures")
    if mesh_q or args.regimes or args.orders or args.rpm or args.iso:
        return _mesh(args, mesh_q or None, data)
    overlay = [_read_sweep(other, Path(other).stem) for other in args.overlay or []]
    analysis = read_analysis_or_none(args.file)
    if analysis is not None and not analysis.done.all():
        analysis = None  # a partial analysis: plot the samples alone
    try:
        return plot.sweep_figure(data, quantities=quantities, overlay=overlay, mm=args.mm, analysis=analysis)
    except ValueError as e:
        raise CLIError(str(e)) from None


def _boundary(args, quantities):
    from .._sweep import load

    over = read_analysed_map(args.over) if args.over else None
    return boundary_figure(read_file(load, args.file), over)


def _branch(args, quantities):
    from .. import _io
    from .._sweep import load
    from .continue_cmd import branch_figure

    args.quantity = quantities[0] if quantities else "X"
    return branch_figure(read_file(load, args.file), args, read_file(_io.read_branch_design, args.file))


def _curve(args, quantities):
    from .. import plot
    from .._sweep import load

    over = read_analysed_map(args.over) if args.over else None
    try:
        return plot.curve_figure(read_file(load, args.file), over=over)
    except ValueError as e:
        raise CLIError(str(e)) from None


def _continued(args, quantities):
    from .. import plot
    from .._sweep import load

    return plot.attractor_continuation_figure(read_file(load, args.file))


def _attractors(args, quantities):
    from .. import plot
    from .._sweep import load

    return plot.attractors_figure(read_file(load, args.file))


def _basins(args, quantities):
    from .. import plot
    from .._sweep import load

    return plot.basin_figure(read_file(load, args.file))


def _optimize(args, quantities):
    from .. import plot
    from .._sweep import load

    return plot.optimize_figure(read_file(load, args.file))


def _orbit(args, quantities):
    from .. import _io, plot

    data = _io.read_orbit(args.file)
    comp = STATE_LABELS.index(quantities[0]) if quantities else 0
    if comp >= 17 or (quantities and quantities[0] == "lam"):
        raise CLIError("orbit plots take a displacement component (the velocity is drawn against it)")
    return plot.orbit_figure(data["ts"], data["ys"], data["poincare"], omega=float(data["params"].omega),
                             component=comp, shown_periods=args.shown_periods)


def _run_up(args, quantities):
    from .. import plot
    from .._sweep import load

    return plot.waterfall_figure(read_file(load, args.file))


# `gearjax plot` dispatches on the registry of file kinds: each kind's figure is its "plot" hook.
for _kind, _figure in {"sweep": _sweep, "boundary": _boundary, "optimize": _optimize, "orbit": _orbit,
                       "branch": _branch, "attractors": _attractors, "basins": _basins, "run_up": _run_up,
                       "bifurcation_curve": _curve, "attractor_continuation": _continued}.items():
    _registry.add_hook(_kind, "plot", _figure)


def execute(args) -> int:
    from .. import _io, plot

    kind = read_file(_io.file_kind, args.file)
    out = png_path(args.output) if args.output else Path(args.file).with_suffix(".png")
    quantities = [q.strip() for q in (args.quantity or args.component or "").split(",") if q.strip()] or None
    for q in quantities or ():
        if q != "lam" and q not in STATE_LABELS and q not in MESH_QUANTITIES and not (kind == "branch" and q in
                                                                                     BRANCH_QUANTITIES):
            raise CLIError(f"unknown quantity {q!r}; known: lam, {', '.join(STATE_LABELS)}, and the mesh measures "
                           f"{', '.join(MESH_QUANTITIES)}")  # fmt: skip
    if (args.rpm and kind not in ("sweep", "branch")) or ((args.regimes or args.orders or args.attractors
                                                           or args.iso) and kind != "sweep"):
        raise CLIError("--rpm, --regimes, --orders and --iso draw a sweep's mesh measures; this is a " + kind
                       + " file")  # fmt: skip
    fig = (_registry.hook(kind, "plot") or _orbit)(args, quantities)
    plot.save(fig, out)
    print(f"wrote {out}")
    return 0
