"""A 10^5-point stability chart on 2 cores: a 316 x 316 sweep of (omega, F_e), 300 + 100
mesh periods, analysed, with the period-doubling boundary traced by `boundary` over it.

    python -m benchmarks.chart                    # the full chart (about 17 minutes on 2 cores)
    python -m benchmarks.chart --n 40 --no-docs   # a small one, to try it

Measures, in one process and beside the 2,000-point reference diagram run first (so
that both see the same machine): the sweep's and the analysis's wall time, the
process's peak memory (`ru_maxrss`), the file's size, and the cost per point-period
and per point-step of each. Writes ``docs/img/chart.png`` (the class map at full
resolution with the traced boundary), ``benchmarks/results/chart.json``, and the table
between the ``<!-- chart -->`` markers of ``docs/performance.md``; with ``--no-docs``
none of them (the numbers are printed).
"""

from __future__ import annotations

import argparse
import json
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks._docs import write_block

ROOT = Path(__file__).resolve().parent.parent


def peak_rss_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # kB on Linux


def point_steps(omegas, periods, settings) -> float:
    """RK4 steps of all the points: each takes `settings.steps(omega)` per mesh period."""
    return float(np.sum(np.asarray(settings.steps(np.asarray(omegas, float)), float)) * periods)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=316, help="points per axis (316: 99,856 points)")
    ap.add_argument("--omega", type=float, nargs=2, default=(1.2, 2.6))
    ap.add_argument("--F-e", dest="F_e", type=float, nargs=2, default=(0.1, 0.9))
    ap.add_argument("--eps", type=float, default=0.05)
    ap.add_argument("--start", type=float, nargs=2, default=(1.6, 0.6),
                    help="where `boundary` starts looking for the edge (omega, F_e)")
    ap.add_argument("--output", default=None, help="the chart's HDF5 file (default a temporary one)")
    ap.add_argument("--no-docs", action="store_true")
    ap.add_argument("--no-reference", action="store_true", help="skip the 2,000-point reference diagram")
    a = ap.parse_args(argv)

    import gearjax as gj
    from gearjax import plot

    settings = gj.SolverSettings()
    periods = 300 + 100
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        if not a.no_reference:
            ref = gj.preset("reference")
            omegas_ref = np.asarray(ref.vary["omega"], float)
            t = time.perf_counter()
            gj.sweep(ref.params, dict(ref.vary), n_transient=ref.n_transient, n_record=ref.n_record,
                     path=Path(tmp) / "reference.h5", output=gj.Output(keep_in_memory=False),
                     execution=gj.Execution(progress=False))
            t_ref = time.perf_counter() - t
            n_ref = len(omegas_ref)
            out["reference"] = dict(points=n_ref, periods=ref.n_transient + ref.n_record, seconds=t_ref,
                                    file_bytes=(Path(tmp) / "reference.h5").stat().st_size,
                                    us_per_point_period=1e6 * t_ref / (n_ref * (ref.n_transient + ref.n_record)),
                                    ns_per_point_step=1e9 * t_ref / point_steps(omegas_ref, ref.n_transient
                                                                                + ref.n_record, settings))
            print(f"reference: {n_ref} points in {t_ref:.1f} s", flush=True)
        path = Path(a.output) if a.output else Path(tmp) / "chart.h5"
        omegas = np.linspace(*a.omega, a.n)
        fes = np.linspace(*a.F_e, a.n)
        base = gj.GearParams(eps=a.eps)
        t = time.perf_counter()
        gj.sweep(base, {"omega": omegas, "F_e": fes}, n_transient=300, n_record=100, path=path,
                 output=gj.Output(overwrite=True, keep_in_memory=False),
                 execution=gj.Execution(progress=True))
        t_sweep = time.perf_counter() - t
        rss_sweep = peak_rss_gb()
        t = time.perf_counter()
        analysis = gj.analyse(path, execution=gj.Execution(progress=True))
        t_analyse = time.perf_counter() - t
        rss = peak_rss_gb()
        n = a.n * a.n
        all_omegas = np.repeat(omegas, a.n)
        motion = np.asarray(analysis.first("motion"))
        counts = {name: int(np.sum(motion == k)) for k, name in enumerate(gj.MOTION_NAMES)}
        # The classes before the not-settled points were resolved: the resolved ones (those
        # `approached` by shooting or a longer integration) were "not settled"; no other moved.
        approached = np.asarray(analysis.first("approached"))
        before = np.where(approached > 0, gj.MOTION_NAMES.index("not settled"), motion)
        counts_before = {name: int(np.sum(before == k)) for k, name in enumerate(gj.MOTION_NAMES)}
        moved = approached > 0
        labels, n_moved = np.unique([gj.motion_label(m, p) for m, p in
                                     zip(motion[moved], np.asarray(analysis.first("motion_period"))[moved])],
                                    return_counts=True)  # fmt: skip
        moved_to = {str(k): int(v) for k, v in zip(labels, n_moved)}
        how = {name: int(np.sum(approached == k)) for k, name in enumerate(gj.APPROACH_NAMES)}
        ext = np.asarray(analysis.first("extended_periods"))
        periods_seen = np.asarray(analysis.first("motion_period"))
        t = time.perf_counter()
        b = gj.boundary(base.replace(omega=a.start[0], F_e=a.start[1]), ("omega", "F_e"),
                        bounds=(tuple(a.omega), tuple(a.F_e)))
        t_boundary = time.perf_counter() - t
        # The same edge as a bifurcation curve: the period doubling of the period-1 branch
        # through (2.0, start F_e), continued in F_e (issue 36), drawn beside the margin's.
        t = time.perf_counter()
        br = gj.continuation(base.replace(omega=2.0, F_e=a.start[1]), "omega", bounds=(a.omega[0], 2.0),
                             direction="down", switch=False)  # fmt: skip
        pd = br.special_points("period-doubling")[0]
        curve = gj.bifurcation_curve(br, pd, "F_e", bounds=(tuple(a.omega), tuple(a.F_e)))
        t_curve = time.perf_counter() - t
        fig = plot.class_map_figure(omegas, fes, motion.reshape(a.n, a.n),
                                    np.asarray(analysis.first("motion_period")).reshape(a.n, a.n), xname="omega",
                                    yname="F_e", boundaries=(b, curve),
                                    title=f"{a.n} x {a.n} = {n:,} points (eps = {a.eps}, 300 + 100 periods): motion "
                                          f"classes,\nthe edge traced by gearjax.boundary and the period-doubling "
                                          f"curve by gearjax.bifurcation_curve")  # fmt: skip
        figure = ROOT / "docs" / "img" / "chart.png"
        if not a.no_docs:
            figure.parent.mkdir(exist_ok=True)
            plot.save(fig, figure)
        out["chart"] = dict(
            points=n, grid=[a.n, a.n], omega=list(a.omega), F_e=list(a.F_e), eps=a.eps, periods=periods,
            sweep_seconds=t_sweep, analyse_seconds=t_analyse, total_seconds=t_sweep + t_analyse,
            peak_rss_gb_sweep=rss_sweep, peak_rss_gb=rss, file_bytes=path.stat().st_size,
            us_per_point_period=1e6 * t_sweep / (n * periods),
            ns_per_point_step=1e9 * t_sweep / point_steps(all_omegas, periods, settings),
            analyse_us_per_point=1e6 * t_analyse / n, classes=counts, classes_before_resolving=counts_before,
            moved_to=moved_to, approached=how, extended_points=int(np.sum(ext > 0)),
            extended_periods_max=int(ext.max()) if ext.size else 0,
            periods_seen={int(k): int(v) for k, v in zip(*np.unique(periods_seen[periods_seen > 0],
                                                                      return_counts=True))},
            boundary_points=len(b.points), boundary_seconds=t_boundary, boundary_status=b.stop,
            boundary_kinds=sorted(set(b.kinds)), curve_points=len(curve), curve_seconds=t_curve,
            curve_stop=curve.stop, curve_ends=[[float(v) for v in s.values] for s in curve.special_points("bounds")],
        )  # fmt: skip
    c = out["chart"]
    print(json.dumps(out, indent=1))
    if a.no_docs:  # a trial run: the record of the full chart is left as it is
        return
    (ROOT / "benchmarks" / "results").mkdir(exist_ok=True)
    (ROOT / "benchmarks" / "results" / "chart.json").write_text(json.dumps(out, indent=1))
    r = out.get("reference")
    lines = ["| | points | mesh periods | time | peak memory | file | per point-period | per point-step |",
             "|---|---|---|---|---|---|---|---|"]
    if r:
        lines.append(f"| reference diagram (`gearjax sweep`, sweep only) | {r['points']:,} | {r['periods']} | "
                     f"{r['seconds']:.1f} s | | {r['file_bytes'] / 1e6:.1f} MB | {r['us_per_point_period']:.1f} µs | "
                     f"{r['ns_per_point_step']:.0f} ns |")  # fmt: skip
    lines.append(f"| chart: sweep | {c['points']:,} | {c['periods']} | {c['sweep_seconds'] / 60:.1f} min | "
                 f"{c['peak_rss_gb_sweep']:.2f} GB | {c['file_bytes'] / 1e9:.2f} GB | "
                 f"{c['us_per_point_period']:.1f} µs | {c['ns_per_point_step']:.0f} ns |")  # fmt: skip
    lines.append(f"| chart: analysis | {c['points']:,} | | {c['analyse_seconds'] / 60:.1f} min | "
                 f"{c['peak_rss_gb']:.2f} GB | | | {c['analyse_us_per_point'] / 1e3:.1f} ms per point |")
    lines.append(f"| chart: sweep + analysis | | | **{c['total_seconds'] / 60:.1f} min** | | | | |")
    classes = ", ".join(f"{k} {v:,}" for k, v in c["classes"].items() if v)
    before = ", ".join(f"{k} {v:,}" for k, v in c.get("classes_before_resolving", {}).items() if v)
    moved = ", ".join(f"{k} {v:,}" for k, v in c.get("moved_to", {}).items())
    how = c.get("approached", {})
    lines += ["", f"Not settled: {c['classes']['not settled'] / c['points']:.1%} of the points. Before the "
                  f"not-settled points were resolved: {before}; resolved ({how.get('shooting', 0):,} by shooting, "
                  f"{how.get('integration', 0):,} by a longer integration, {c.get('extended_points', 0):,} points "
                  f"integrated on, up to {c.get('extended_periods_max', 0):,} periods): {moved}."]  # fmt: skip
    lines += ["", f"Classes: {classes}. Boundary: {c['boundary_points']} points in {c['boundary_seconds']:.0f} s "
                  f"(stopped: {c['boundary_status']}; crossing: {', '.join(c['boundary_kinds'])})."]  # fmt: skip
    if "curve_points" in c:
        ends = "; ".join(f"({v[0]:.6f}, {v[1]:.6f})" for v in c["curve_ends"])
        lines[-1] += (f" Period-doubling curve (`bifurcation_curve` from the branch's period doubling, the branch "
                      f"included): {c['curve_points']} points in {c['curve_seconds']:.0f} s, ends {ends}.")
    write_block("chart", "\n".join(lines), "A 10^5-point stability chart")

if __name__ == "__main__":
    main()
