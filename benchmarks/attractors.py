"""Coexisting attractors at kernel speed, and the figures of docs/analysis.md:

    python -m benchmarks.attractors          # about ten minutes on 2 cores

- a 200 x 200 basin image of the full model at Fig. 9's point, omega = 1.86 (X x dX,
  300 + 64 periods: 40,000 trajectories): `docs/img/basins_fig9.png`;
- a 1-D fraction sweep of the reference diagram's parameters (`GearParams()`), 200 points
  over omega in [0.5, 3.0] x 256 initial conditions (51,200 trajectories, 300 + 64
  periods), analysed: `docs/img/fractions_reference.png`;
- the map of the probability of impacting motion over speed and transmission-error
  amplitude for the reference design (`GearDesign()`): 24 speeds x 10 amplitudes x 16
  initial conditions: `docs/img/impact_map.png`;
- beside them, a plain sweep of 5,120 points (300 + 64 periods, one start each): the
  cost per trajectory.

Writes `benchmarks/results/attractors.json` and the table between the
``<!-- attractors -->`` markers of ``docs/performance.md``.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks._docs import write_block

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    import gearjax as gj
    from gearjax._analysis import sample_ics

    img = ROOT / "docs" / "img"
    out = {}
    p9 = gj.preset("fig9").params.replace(omega=1.86)
    # warm the kernels and programs, so that what is timed is the work
    gj.attractors(p9, n_starts=64, bounds={"X": (0.5, 1.7), "dX": (-1, 1)})
    t = time.perf_counter()
    b = gj.basins(p9, axes=("X", "dX"), bounds=((0.5, 1.7), (-1.0, 1.0)), resolution=(200, 200))
    out["basins"] = {"seconds": time.perf_counter() - t, "trajectories": 40000, "attractors": b.attractors.names(),
                     "fractions": [float(f) for f in b.attractors.fractions],
                     "failed_fraction": float(b.attractors.failed_fraction)}  # fmt: skip
    gj.plot.save(gj.plot.basin_figure(b), img / "basins_fig9.png")
    print(json.dumps(out["basins"]), flush=True)

    base = gj.GearParams()
    omegas = np.linspace(0.5, 3.0, 200)
    ics = sample_ics(base, 256, {"X": (base.B + base.F_M - 1.0, base.B + base.F_M + 1.0), "dX": (-1.0, 1.0)})
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fractions.h5"
        t = time.perf_counter()
        gj.sweep(base, {"omega": omegas}, y0=ics, n_transient=300, n_record=64, path=path,
                 execution=gj.Execution(progress=False))
        t_sweep = time.perf_counter() - t
        t = time.perf_counter()
        gj.analyse(path, execution=gj.Execution(progress=False))
        t_analyse = time.perf_counter() - t
        print(f"fraction sweep: {t_sweep:.0f} s, analysis {t_analyse:.0f} s", flush=True)
        fr = gj.attractor_fractions(path)
        np.savez_compressed(ROOT / "benchmarks" / "results" / "attractor_fractions.npz", omega=omegas, **fr)
        r = gj.load(path)
        title = "Reference parameters: attractor fractions of 256 random starts per speed"
        gj.plot.save(gj.plot.sweep_attractors_figure(r, fr, title=title), img / "fractions_reference.png")
        multi = omegas[fr["count"] > 1]
        out["fraction_sweep"] = {"sweep_seconds": t_sweep, "analyse_seconds": t_analyse, "trajectories": 200 * 256,
                                 "points_with_several_attractors": int(np.sum(fr["count"] > 1)),
                                 "several_between": [float(multi.min()), float(multi.max())] if len(multi) else None,
                                 "max_count": int(fr["count"].max())}  # fmt: skip
        plain = Path(tmp) / "plain.h5"
        t = time.perf_counter()
        gj.sweep(base, {"omega": np.linspace(0.5, 3.0, 5120)}, n_transient=300, n_record=64, path=plain,
                 execution=gj.Execution(progress=False))  # fmt: skip
        out["plain_sweep"] = {"seconds": time.perf_counter() - t, "trajectories": 5120}

        design = gj.GearDesign()
        rpm = np.linspace(1000, 30000, 24)
        amps = np.linspace(0.5, 3.0, 10) * design.params().F_e  # the transmission-error amplitude, x the reference
        dp = design.params()
        grid = Path(tmp) / "map.h5"
        ics2 = sample_ics(dp, 16, {"X": (dp.B + dp.F_M - 1.0, dp.B + dp.F_M + 1.0), "dX": (-1.0, 1.0)})
        t = time.perf_counter()
        gj.sweep(dp, {"omega": np.asarray(design.rpm_to_omega(rpm)), "F_e": amps}, y0=ics2, n_transient=300,
                 n_record=64, path=grid, execution=gj.Execution(progress=False))  # fmt: skip
        gj.analyse(grid, execution=gj.Execution(progress=False))
        t_map = time.perf_counter() - t
        fm = gj.attractor_fractions(grid)
        rm = gj.load(grid)
        fig = gj.plot.sweep_attractors_figure(rm, fm, title="Reference design: probability of impacts from 16 "
                                                            "random starts (omega x transmission-error amplitude)")
        gj.plot.save(fig, img / "impact_map.png")
        imp = fm["impact_fraction"].reshape(24, 10)
        back = fm["back_impact_fraction"].reshape(24, 10)
        out["impact_map"] = {"seconds": t_map, "trajectories": 24 * 10 * 16, "rpm": [float(rpm[0]), float(rpm[-1])],
                             "F_e": [float(amps[0]), float(amps[-1])],
                             "impact_fraction_mean_by_rpm": [float(v) for v in imp.mean(axis=1)],
                             "back_fraction_mean_by_rpm": [float(v) for v in back.mean(axis=1)],
                             "uncertain_cells": int(np.sum((imp > 0) & (imp < 1))),
                             "uncertain_back_cells": int(np.sum((back > 0) & (back < 1)))}  # fmt: skip
    per = out["plain_sweep"]["seconds"] / 5120
    rows = [
        "| run | trajectories | wall time | per trajectory |",
        "|---|---|---|---|",
        f"| basin image 200 x 200 (Fig. 9's point, omega 1.86) | 40,000 | {out['basins']['seconds']:.0f} s | "
        f"{1e3 * out['basins']['seconds'] / 40000:.2f} ms |",
        f"| fraction sweep: 200 points x 256 starts, the sweep | 51,200 | "
        f"{out['fraction_sweep']['sweep_seconds']:.0f} s | "
        f"{1e3 * out['fraction_sweep']['sweep_seconds'] / 51200:.2f} ms |",
        f"| its analysis (classes, exponents, attractors) | | {out['fraction_sweep']['analyse_seconds']:.0f} s | |",
        f"| plain sweep, 5,120 points, one start each | 5,120 | {out['plain_sweep']['seconds']:.0f} s | "
        f"{1e3 * per:.2f} ms |",
        f"| impact map: 24 speeds x 10 amplitudes x 16 starts, with its analysis | 3,840 | "
        f"{out['impact_map']['seconds']:.0f} s | |",
    ]
    write_block("attractors", "\n".join(rows), "Attractors and basins")
    (ROOT / "benchmarks" / "results" / "attractors.json").write_text(json.dumps(out, indent=2))
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
