"""Every figure the getting-started page and the tutorials show, from real runs at a
reduced size, and the executed copies of the notebooks the site shows.

    python docs/figures.py                      # docs/img/*.png and docs/notebooks/*.ipynb
    python docs/figures.py --only tutorial_map  # one figure (repeatable; a notebook by its name)
    python docs/figures.py --quick --out DIR    # every figure of the site, smaller still, into DIR (a test)
    python docs/figures.py --list               # the figures and what each shows

Each figure is one function of `FIGURES`; the runs several figures share are made once
(`Runs`). Every run is the code of its page, at the size given in `SIZES` (the page
says it). The notebooks are executed with nbclient, as `tests/test_notebooks.py`
executes them (each in a temporary directory, at the sizes written in them); with
`--quick` their sizes are cut further (`QUICK_NOTEBOOK_SIZES`) and the executed copies go
to `DIR/notebooks`.
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
IMG = ROOT / "docs" / "img"
NOTEBOOK_SOURCES = ROOT / "notebooks"
NOTEBOOK_OUT = ROOT / "docs" / "notebooks"
NOTEBOOKS = ("explore", "paper_figures", "optimization")

# Figures the hand-written pages show that other scripts make (at full size).
MADE_ELSEWHERE = {
    "chart.png": "python -m benchmarks.chart",
    "curve_cusp.png": "python -m benchmarks.curves",
    "curve_map.png": "python -m benchmarks.curves",
    "attractor_window.png": "python -m benchmarks.curves",
    "harmonic_response.png": "python -m benchmarks.harmonic",
    "attractor_continuation.png": "python -m benchmarks.curves",
    "basins_fig9.png": "python -m benchmarks.attractors",
    "impact_map.png": "python -m benchmarks.attractors",
    "kv_rpm.png": "python -m benchmarks.gear_figures",
    "regimes.png": "python -m benchmarks.gear_figures",
    "orders.png": "python -m benchmarks.gear_figures",
    "campbell.png": "python -m benchmarks.gear_figures",
    "optimize_fig10.png": "gearjax optimize --config examples/optimize_fig10.toml",
    "branch_reference.png": "python -m benchmarks.continuation",
    "branch_hysteresis.png": "python -m benchmarks.continuation",
    **{f"quiet_{name}.png": "python -m benchmarks.quiet_gearbox"
       for name in ("kv", "regimes", "waterfall", "branch", "campbell")},
}

# The size of each run, (default, --quick): points (or a grid), then mesh periods: transient,
# recorded, and the longest transient of points still settling (None: no extension).
SIZES = {
    "reference": ((1000, 300, 100), (60, 40, 16)),  # getting-started.md
    "diagram": ((500, 300, 100, 1500), (40, 40, 16, 80)),  # tutorials/bifurcation.md, stable-ranges.md
    "map": (((40, 20), 300, 100), ((8, 6), 40, 16)),  # tutorials/stability-map.md
    "paper": ((300, 300, 100), (30, 40, 16)),  # tutorials/paper-figure.md
}

# With --quick the notebooks run at these sizes (pattern, replacement in their code cells).
QUICK_NOTEBOOK_SIZES = [
    (r"POINTS, TRANSIENT, RECORD = \d+, \d+, \d+", "POINTS, TRANSIENT, RECORD = 24, 40, 16"),
    (r"\bpoints=\d+", "points=24"),
    (r"(np\.linspace\([^,()]+,[^,()]+,\s*)\d+", r"\g<1>24"),
    (r"\bn_transient=\d+", "n_transient=40"),
    (r"\bn_record=\d+", "n_record=16"),
    (r"\bn_periods=\d+", "n_periods=40"),
    (r"\btransient=\d+", "transient=40"),
    (r"\bperiods=\d+", "periods=16"),
    (r"\bsteps=\d+", "steps=2"),
    (r"(default_state\(p\), )150(, 1,)", r"\g<1>40\g<2>"),
]


def ranges_text(table) -> str:
    """The stable ranges and the located bifurcations of a `gearjax.ranges` table, as the
    pages print them."""
    import gearjax

    lines = []
    for r in table.ranges:
        ends = [e.kind if e else "end of the sweep" for e in (r.lo_end, r.hi_end)]
        lines.append(f"{r.label} on ({r.lo:.6g}, {r.hi:.6g}), {r.n_points} points; ends: {ends[0]}, {ends[1]}")
    for t in table.transitions:
        if t.kind in gearjax.BIFURCATION_NAMES:
            lines.append(f"{t.kind} at omega = {t.value:.7f} ({t.left} -> {t.right}, multiplier {t.multiplier:.4f})")
    return "\n".join(lines)


def class_counts(analysis) -> dict:
    import gearjax

    labels = [gearjax.motion_label(m, k) for m, k in zip(analysis.first("motion"), analysis.first("motion_period"))]
    return {lab: labels.count(lab) for lab in sorted(set(labels), key=labels.count, reverse=True)}


class Runs:
    """The runs behind the figures, each made once and shared by the figures that show it.
    Each is the code of its page at the size of `SIZES`."""

    def __init__(self, quick: bool, work: Path):
        self.quick, self.work, self._done = quick, work, {}

    def size(self, name):
        return SIZES[name][1 if self.quick else 0]

    def get(self, name):
        if name not in self._done:
            t = time.perf_counter()
            self._done[name] = getattr(self, "_" + name)()
            print(f"  run {name}: {time.perf_counter() - t:.1f} s", flush=True)
        return self._done[name]

    def _reference(self):
        """getting-started.md: the reference diagram, as `gearjax sweep` runs it."""
        import gearjax

        n, n_tr, n_rec = self.size("reference")
        pr = gearjax.preset("fig9")
        labels = {"marks": dict(pr.marks), "title": f"{pr.figure}, the reference diagram ({n} points)",
                  "rpm_per_omega": float(pr.design.omega_to_rpm(1.0))}  # fmt: skip
        return gearjax.sweep(pr.params, {"omega": np.linspace(0.1, 3.0, n)}, n_transient=n_tr, n_record=n_rec,
                             path=self.work / "first.h5", output=gearjax.Output(labels=labels),
                             execution=gearjax.Execution(progress=False))  # fmt: skip

    def _diagram(self):
        """tutorials/bifurcation.md: omega in [1.2, 3.0], the transient of settling points
        extended, analysed, its ranges."""
        import gearjax

        n, n_tr, n_rec, longest = self.size("diagram")
        params = gearjax.GearParams()
        path = self.work / "diagram_long.h5"
        run = gearjax.sweep(params, {"omega": np.linspace(1.2, 3.0, n)}, n_transient=n_tr, n_record=n_rec,
                            max_transient=longest, path=path, execution=gearjax.Execution(progress=False))  # fmt: skip
        analysis = gearjax.analyse(path, execution=gearjax.Execution(progress=False))
        table = gearjax.ranges(path)
        print(f"    classes: {class_counts(analysis)}")
        print("    " + ranges_text(table).replace("\n", "\n    "))
        return params, run, analysis, table

    def _interval(self):
        """tutorials/stable-ranges.md: the stable range through omega = 2.4 by gradient."""
        import gearjax

        iv = gearjax.stable_range(gearjax.GearParams(omega=2.4), "omega", bounds=(1.2, 3.0))
        print("    " + iv.describe())
        return iv

    def _map(self):
        """tutorials/stability-map.md: omega x F_e, analysed."""
        import gearjax

        (nx, ny), n_tr, n_rec = self.size("map")
        params = gearjax.GearParams()
        omegas, amps = np.linspace(1.2, 2.6, nx), np.linspace(0.1, 0.9, ny)
        path = self.work / "map.h5"
        grid = gearjax.sweep(params, {"omega": omegas, "F_e": amps}, n_transient=n_tr, n_record=n_rec, path=path,
                             execution=gearjax.Execution(progress=False))  # fmt: skip
        coarse = gearjax.AnalysisOptions(classify=gearjax.ClassifyOptions(rtol=1e-4))
        analysis = gearjax.analyse(path, options=coarse, execution=gearjax.Execution(progress=False))
        print(f"    classes at rtol 1e-4: {class_counts(analysis)}")
        return params, omegas, amps, grid, analysis

    def _edge(self):
        """tutorials/stability-map.md: the edge of the stable period-1 region."""
        import gearjax

        params = self.get("map")[0]
        b = gearjax.boundary(params.replace(omega=1.7, F_e=0.6), ("omega", "F_e"), bounds=((1.2, 2.6), (0.1, 0.9)))
        print(f"    boundary: {len(b.points)} points from {b.points[0]} to {b.points[-1]}, {set(b.kinds)}, "
              f"stop {b.stop}, {b.evaluations} orbit solves")  # fmt: skip
        return b

    def _paper(self):
        """tutorials/paper-figure.md: Figs. 35 and 40 from their presets, analysed, and what
        the paper states against what the analysis finds."""
        import gearjax

        n, n_tr, n_rec = self.size("paper")
        out = {}
        for name in ("fig35", "fig40"):
            pr = gearjax.preset(name, n_points=n)
            (values,) = pr.vary.values()
            axis, unit, scale = pr.axis
            labels = {"axis": {"name": axis, "unit": unit, "values": (scale * values).tolist()},
                      "marks": dict(pr.marks), "title": pr.figure}  # fmt: skip
            path = self.work / f"{name}.h5"
            run = gearjax.sweep(pr.params, pr.vary, n_transient=n_tr, n_record=n_rec, path=path,
                                output=gearjax.Output(labels=labels),
                                execution=gearjax.Execution(progress=False))  # fmt: skip
            analysis = gearjax.analyse(path, execution=gearjax.Execution(progress=False))
            names = np.array([gearjax.motion_label(m, k) for m, k in zip(analysis.first("motion"),
                                                                         analysis.first("motion_period"))])  # fmt: skip
            print(f"    {pr.figure}: period-1 at {np.mean(names == 'period-1'):.0%} of the points")
            for r in pr.stated:
                near = (values >= r.lo) & (values <= r.hi)
                if not near.any():
                    near = np.abs(values - r.lo) == np.abs(values - r.lo).min()
                print(f"      {r.text}: {dict(zip(*np.unique(names[near], return_counts=True)))}")
            out[name] = (pr, run, analysis)
        return out


# --- the figures ---------------------------------------------------------------------------


def getting_started(runs: Runs, out: Path):
    """The reference bifurcation diagram (the paper's Fig. 9), as `gearjax sweep` draws it
    on its defaults, at 1,000 points (getting-started.md)."""
    import gearjax.plot as gplot

    gplot.save(gplot.sweep_figure(runs.get("reference")), out / "getting_started.png")


def tutorial_bifurcation(runs: Runs, out: Path):
    """The diagram over omega in [1.2, 3.0], analysed: coloured by motion class, the
    largest Lyapunov exponent beneath (tutorials/bifurcation.md)."""
    import gearjax.plot as gplot

    _, run, analysis, _ = runs.get("diagram")
    gplot.save(gplot.sweep_figure(run, analysis=analysis), out / "tutorial_bifurcation.png")


def tutorial_orbit(runs: Runs, out: Path):
    """One point of that diagram: the period-5 orbit at omega = 1.825, found by Newton from
    the sweep's final state, and 100 mesh periods of it (tutorials/bifurcation.md)."""
    import gearjax
    import gearjax.plot as gplot

    params, run, _, _ = runs.get("diagram")
    omegas = run.values["omega"]
    i = int(np.argmin(np.abs(omegas - 1.825)))
    p = params.replace(omega=float(omegas[i]))
    orb = gearjax.periodic_orbit(p, period=5, y0=run.final_state[i])
    print("    " + orb.describe())
    o = gearjax.simulate(p, n_periods=16 if runs.quick else 100, y0=orb.y0)
    fig = gplot.orbit_figure(o.ts, o.ys, o.poincare, omega=float(p.omega), params=p, mesh=o.mesh_measures(),
                             shown_periods=10)  # fmt: skip
    gplot.save(fig, out / "tutorial_orbit.png")


def tutorial_map(runs: Runs, out: Path):
    """The omega x F_e map of distinct Poincaré points, before any analysis
    (tutorials/stability-map.md)."""
    import gearjax
    import gearjax.plot as gplot

    _, omegas, amps, grid, _ = runs.get("map")
    xv = [grid.components.index(gearjax.STATE_LABELS.index(name)) for name in ("X", "dX")]
    counts = gearjax.distinct_points(grid.poincare[..., xv]).reshape(grid.grid_shape)
    fig = gplot.map_figure(omegas, amps, counts, xname="omega", yname="F_e", max_count=grid.poincare.shape[1])
    gplot.save(fig, out / "tutorial_map.png")


def tutorial_map_classes(runs: Runs, out: Path):
    """The same map by motion class (classified at `rtol = 1e-4`), with the edge of the stable period-1 region traced by
    `boundary` over it (tutorials/stability-map.md)."""
    import gearjax.plot as gplot

    _, omegas, amps, grid, analysis = runs.get("map")
    b = runs.get("edge")
    motion = analysis.first("motion").reshape(grid.grid_shape)
    period = analysis.first("motion_period").reshape(grid.grid_shape)
    fig = gplot.class_map_figure(omegas, amps, motion, period, xname="omega", yname="F_e", boundaries=(b,))
    gplot.save(fig, out / "tutorial_map_classes.png")


def tutorial_stable_range(runs: Runs, out: Path):
    """The analysed diagram near the period doubling, with the stable range that
    `stable_range` finds from omega = 2.4 shaded and its lower end marked
    (tutorials/stable-ranges.md)."""
    import gearjax.plot as gplot

    _, run, analysis, _ = runs.get("diagram")
    iv = runs.get("interval")
    fig = gplot.sweep_figure(run, analysis=analysis)
    for ax in fig.axes[:2]:
        ax.axvspan(iv.lo, iv.hi, color="0.9", zorder=0)
        ax.axvline(iv.lo, color="k", lw=1, ls="--")
        ax.set_xlim(1.5, 1.9)
    fig.axes[0].set_ylim(0.3, 0.65)
    fig.axes[0].set_title(f"stable_range: the period-1 orbit is stable from omega = {iv.lo:.7f} "
                          f"({iv.lo_kind}) to {iv.hi:g} ({iv.hi_kind})")  # fmt: skip
    gplot.save(fig, out / "tutorial_stable_range.png")


def tutorial_fig35(runs: Runs, out: Path):
    """The paper's Figs. 35 and 40 from their presets, overlaid: X against the
    transmission error e0 in mm at 5.4 and 21.6 N m (tutorials/paper-figure.md)."""
    import gearjax.plot as gplot

    res = runs.get("paper")
    fig = gplot.sweep_figure(res["fig35"][1], overlay=[("Fig. 40, Tc = 21.6 N m", res["fig40"][1])],
                             label="Fig. 35, Tc = 5.4 N m", title="Figs. 35 and 40 from their presets")  # fmt: skip
    gplot.save(fig, out / "tutorial_fig35.png")


def tutorial_fig39(runs: Runs, out: Path):
    """The paper's Fig. 39 (e0 = 0.16 mm) from its orbit preset (tutorials/paper-figure.md)."""
    import gearjax
    import gearjax.plot as gplot

    pr = gearjax.preset("fig39")
    y = gearjax.settle(pr.params, n_periods=40 if runs.quick else pr.n_transient)
    o = gearjax.simulate(pr.params, n_periods=16 if runs.quick else pr.n_record, y0=y,
                         samples_per_period=pr.samples_per_period)  # fmt: skip
    fig = gplot.orbit_figure(o.ts, o.ys, o.poincare, omega=float(pr.params.omega), params=pr.params,
                             mesh=o.mesh_measures(), shown_periods=pr.shown_periods,
                             title=f"{pr.figure}: {pr.varied} = {pr.value:g} (e0 = 0.16 mm)")  # fmt: skip
    gplot.save(fig, out / "tutorial_fig39.png")


FIGURES = {f.__name__: f for f in (getting_started, tutorial_bifurcation, tutorial_orbit, tutorial_map,
                                     tutorial_map_classes, tutorial_stable_range, tutorial_fig35,
                                     tutorial_fig39)}  # fmt: skip


# --- the benchmarks' figures, small --------------------------------------------------------
#
# The pages show these at the size of the benchmarks that measure what they show (their
# numbers are quoted beside them), so the committed files come from those runs
# (`MADE_ELSEWHERE`). With --quick this script makes each of them too, by the same runs and
# the same plotting calls on a few points, so that a test regenerates every figure of the site.


def chart(runs: Runs, out: Path):
    """The class map of omega x F_e at eps = 0.05 with the traced edge and the period-doubling curve over it
    (benchmarks/chart.py)."""
    import gearjax
    import gearjax.plot as gplot

    p = gearjax.GearParams(eps=0.05)
    omegas, amps = np.linspace(1.2, 2.6, 8), np.linspace(0.1, 0.9, 6)
    path = runs.work / "chart.h5"
    grid = gearjax.sweep(p, {"omega": omegas, "F_e": amps}, n_transient=40, n_record=16, path=path,
                         execution=gearjax.Execution(progress=False))
    analysis = gearjax.analyse(path, execution=gearjax.Execution(progress=False))
    b = gearjax.boundary(p.replace(omega=1.6, F_e=0.6), ("omega", "F_e"), bounds=((1.2, 2.6), (0.1, 0.9)),
                         max_points=6)  # fmt: skip
    br = gearjax.continuation(p.replace(omega=2.0, F_e=0.6), "omega", bounds=(1.2, 2.0), direction="down",
                              switch=False)  # fmt: skip
    curve = gearjax.bifurcation_curve(br, br.special_points("period-doubling")[0], "F_e",
                                      bounds=((1.2, 2.6), (0.1, 0.9)), max_points=6)  # fmt: skip
    motion = analysis.first("motion").reshape(grid.grid_shape)
    period = analysis.first("motion_period").reshape(grid.grid_shape)
    fig = gplot.class_map_figure(omegas, amps, motion, period, xname="omega", yname="F_e", boundaries=(b, curve))
    gplot.save(fig, out / "chart.png")


def basins_fig9(runs: Runs, out: Path):
    """The basins of attraction at Fig. 9's point, omega = 1.86 (benchmarks/attractors.py)."""
    import gearjax
    import gearjax.plot as gplot

    p9 = gearjax.preset("fig9").params.replace(omega=1.86)
    b = gearjax.basins(p9, axes=("X", "dX"), bounds=((0.5, 1.7), (-1.0, 1.0)), resolution=(8, 8), n_transient=40,
                       n_record=16)  # fmt: skip
    gplot.save(gplot.basin_figure(b), out / "basins_fig9.png")


def impact_map(runs: Runs, out: Path):
    """The probability of impacts from random starts over speed and error amplitude
    (benchmarks/attractors.py)."""
    import gearjax
    import gearjax.plot as gplot

    design = gearjax.GearDesign()
    dp = design.params()
    rpm = np.linspace(1000, 30000, 6)
    amps = np.linspace(0.5, 3.0, 4) * dp.F_e
    rng = np.random.default_rng(0)
    ics = np.tile(np.asarray(gearjax.default_state(dp)), (4, 1))
    ics[:, 0] += rng.uniform(-1.0, 1.0, 4)
    ics[:, 17] = rng.uniform(-1.0, 1.0, 4)
    path = runs.work / "impact.h5"
    gearjax.sweep(dp, {"omega": np.asarray(design.rpm_to_omega(rpm)), "F_e": amps}, y0=ics, n_transient=40,
                  n_record=16, path=path, execution=gearjax.Execution(progress=False))  # fmt: skip
    gearjax.analyse(path, execution=gearjax.Execution(progress=False))
    fig = gplot.sweep_attractors_figure(gearjax.load(path), gearjax.attractor_fractions(path),
                                        title="Reference design: probability of impacts")  # fmt: skip
    gplot.save(fig, out / "impact_map.png")


def gear_measures(runs: Runs, out: Path):
    """K_v and the DTE against rpm, the order map, the regime map and the Campbell diagram
    (benchmarks/gear_figures.py)."""
    import gearjax
    import gearjax.plot as gplot

    design = gearjax.GearDesign()
    params = design.params()
    rpm = np.linspace(1000, 30000, 24)
    run = gearjax.sweep(params, {"omega": np.asarray(design.rpm_to_omega(rpm))}, n_transient=40, n_record=16,
                        output=gearjax.Output(labels={"rpm_per_omega": float(design.omega_to_rpm(1.0))}),
                        execution=gearjax.Execution(progress=False))  # fmt: skip
    gplot.save(gplot.dynamic_factor_figure(run, rpm=True, design=design, iso=True), out / "kv_rpm.png")
    gplot.save(gplot.order_map_figure(run, rpm=True), out / "orders.png")
    f_m = [float(gearjax.GearDesign(torque=t).params().F_M) for t in np.linspace(2.0, 40.0, 4)]
    grid = gearjax.sweep(params, {"omega": np.asarray(design.rpm_to_omega(np.linspace(1000, 30000, 6))), "F_M": f_m},
                         n_transient=40, n_record=16, execution=gearjax.Execution(progress=False))  # fmt: skip
    gplot.save(gplot.regime_map_figure(grid, design=design), out / "regimes.png")
    gplot.save(gplot.campbell_figure(design, speed_rpm=(0, 30000), max_hz=8000), out / "campbell.png")


def optimize_fig10(runs: Runs, out: Path):
    """The worked optimisation from the chaotic Fig. 10 point (examples/optimize_fig10.toml)."""
    import subprocess

    subprocess.run(["gearjax", "optimize", "--config", str(ROOT / "examples" / "optimize_fig10.toml"),
                    "--starts", "2", "--iterations", "2", "-o", str(runs.work / "opt.h5"),
                    "--png", str(out / "optimize_fig10.png")], check=True, capture_output=True)  # fmt: skip


def branches(runs: Runs, out: Path):
    """The torsional pair's hysteresis and the reference branch over its diagram
    (benchmarks/continuation.py)."""
    import gearjax
    import gearjax.plot as gplot

    s = gearjax.SolverSettings(model="torsional")
    p = gearjax.GearParams(omega=0.8, K1=0.0, eps=0.02, xi=0.12, F_M=0.1, F_e=0.02, B=1.0)
    br = gearjax.continuation(p, "omega", bounds=(0.8, 1.0), settings=s)
    sw = gearjax.sweep(p, {"omega": np.linspace(0.86, 0.96, 12)}, n_transient=40, n_record=4, settings=s,
                       points=gearjax.Points(continuation=True),
                       execution=gearjax.Execution(progress=False))  # fmt: skip
    gplot.save(gplot.branch_figure(br, over=("up and down", sw), quantity="X"), out / "branch_hysteresis.png")
    ref = gearjax.continuation(gearjax.GearParams(omega=2.4, eps=0.05), "omega", bounds=(1.4, 3.0), max_period=2)
    path = runs.work / "ref.h5"
    gearjax.sweep(gearjax.GearParams(eps=0.05), {"omega": np.linspace(1.4, 3.0, 24)}, n_transient=40, n_record=16,
                  path=path, execution=gearjax.Execution(progress=False))  # fmt: skip
    gearjax.analyse(path, execution=gearjax.Execution(progress=False))
    fig = gplot.branch_figure(ref, over=("brute-force sweep", gearjax.load(path)), quantity="X")
    gplot.save(fig, out / "branch_reference.png")


def quiet_gearbox(runs: Runs, out: Path):
    """The rated design's K_v beside ISO's, regime map, run-up waterfall, branch and
    Campbell diagram (benchmarks/quiet_gearbox.py, at its quick sizes)."""
    sys.path.insert(0, str(ROOT))
    from benchmarks.quiet_gearbox import make

    make(out, quick=True)


def curves(runs: Runs, out: Path):
    """The torsional pair's fold curve with its cusp, and the reference point's period-doubling
    and Neimark-Sacker curves over a class map (benchmarks/curves.py, at its quick sizes)."""
    sys.path.insert(0, str(ROOT))
    from benchmarks.curves import make

    make(out, quick=True, work=runs.work)


def harmonic(runs: Runs, out: Path):
    """The torsional pair's branch by harmonic balance, its response curves per harmonic
    (benchmarks/harmonic.py, with 8 harmonics rather than 32)."""
    import gearjax
    import gearjax.plot as gplot

    s = gearjax.SolverSettings(model="torsional")
    p = gearjax.GearParams(omega=0.8, K1=0.0, eps=0.02, xi=0.12, F_M=0.1, F_e=0.02, B=1.0)
    hb = gearjax.continuation(p, "omega", bounds=(0.8, 1.0), settings=s, method="harmonic-balance", n_harmonics=8)
    gplot.save(gplot.harmonic_response_figure(hb, harmonics=(1, 2, 3, 4)), out / "harmonic_response.png")


#: Made with --quick only (the committed ones come from the benchmarks, MADE_ELSEWHERE).
BENCHMARK_FIGURES = {f.__name__: f for f in (chart, basins_fig9, impact_map, gear_measures, optimize_fig10,
                                               branches, quiet_gearbox, curves, harmonic)}  # fmt: skip


# --- the notebooks ---------------------------------------------------------------------------


def execute_notebook(name: str, out: Path, quick: bool) -> None:
    """Execute `notebooks/<name>.ipynb` with nbclient in a temporary directory (as
    `tests/test_notebooks.py` does) and write the
    executed copy to `out/<name>.ipynb`."""
    import nbclient
    import nbformat

    nb = nbformat.read(NOTEBOOK_SOURCES / f"{name}.ipynb", as_version=4)
    if quick:
        for cell in nb.cells:
            if cell.cell_type == "code":
                for pattern, repl in QUICK_NOTEBOOK_SIZES:
                    cell.source = re.sub(pattern, repl, cell.source)
    with tempfile.TemporaryDirectory(prefix="gearjax-nb-") as tmp:
        client = nbclient.NotebookClient(nb, timeout=900, kernel_name="python3",
                                         resources={"metadata": {"path": tmp}})  # fmt: skip
        client.execute()
    out.mkdir(parents=True, exist_ok=True)
    nbformat.write(nb, out / f"{name}.ipynb")


# --- the command line ------------------------------------------------------------------------


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    ap.add_argument("--quick", action="store_true", help="smaller runs still (a test); needs --out")
    ap.add_argument("--out", help="where the figures go (default docs/img; the notebooks to OUT/notebooks, "
                                  "default docs/notebooks)")  # fmt: skip
    ap.add_argument("--only", action="append", metavar="NAME",
                    help=f"make only this figure or notebook (repeatable): {', '.join([*FIGURES, *NOTEBOOKS])}")
    ap.add_argument("--no-notebooks", action="store_true", help="the figures only")
    ap.add_argument("--list", action="store_true", help="list the figures and what each shows")
    a = ap.parse_args(argv)
    if a.list:
        for name, f in FIGURES.items():
            print(f"{name}.png: {' '.join(f.__doc__.split())}")
        for name in NOTEBOOKS:
            print(f"notebooks/{name}.ipynb: executed")
        return 0
    if a.quick and not a.out:
        ap.error("--quick writes smaller figures than the site's: give --out DIR")
    unknown = [n for n in a.only or () if n not in FIGURES and n not in BENCHMARK_FIGURES and n not in NOTEBOOKS]
    if unknown:
        ap.error(f"unknown figure or notebook {', '.join(unknown)}; known: {', '.join([*FIGURES, *NOTEBOOKS])}")
    out = Path(a.out) if a.out else IMG
    nb_out = out / "notebooks" if a.out else NOTEBOOK_OUT
    out.mkdir(parents=True, exist_ok=True)
    everything = {**FIGURES, **BENCHMARK_FIGURES} if a.quick else FIGURES
    figures = [n for n in everything if not a.only or n in a.only]
    notebooks = [] if a.no_notebooks else [n for n in NOTEBOOKS if not a.only or n in a.only]
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="gearjax-figures-") as work:
        runs = Runs(a.quick, Path(work))
        for name in figures:
            t = time.perf_counter()
            print(f"{name}.png", flush=True)
            everything[name](runs, out)
            print(f"  {name}.png: {time.perf_counter() - t:.1f} s", flush=True)
    for name in notebooks:
        t = time.perf_counter()
        execute_notebook(name, nb_out, a.quick)
        print(f"notebooks/{name}.ipynb: {time.perf_counter() - t:.1f} s", flush=True)
    print(f"done in {time.perf_counter() - t0:.0f} s: {len(figures)} figures in {out}, "
          f"{len(notebooks)} notebooks in {nb_out}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
