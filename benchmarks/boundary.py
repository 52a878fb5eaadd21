"""Boundary tracing against a brute-force 2-D sweep classified by the analysis.

The edge of the stable period-1 region of the reference parameters (eps = 0.05) in
(omega, F_e) over [1.5, 1.7] x [0.5, 0.7], where the orbit period-doubles:

1. `gearjax.boundary` from omega = 1.6, F_e = 0.6: its points, orbit solves, period
   integrations and wall time (one process; compilation included and reported
   apart by tracing twice).
2. For each grid of `--grids` (omega points x F_e points): `gearjax.sweep` of 300 + 100
   periods and `gearjax.analyse`, timed; each row's period-2 -> period-1 change
   (a point still settling onto a stable orbit counting as that orbit, as `gearjax
   ranges` does) against the traced curve, as the distance in grid cells.

Both use the same solver settings (`--steps-per-period`, default 256, the sweep's).

    python -m benchmarks.boundary [--grids 21x5,81x21] [-o benchmarks/results/boundary.json]

Run on a quiet machine.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

import gearjax
from gearjax._analysis import point_labels

BOX = ((1.5, 1.7), (0.5, 0.7))


def edge_at(b, f):
    order = np.argsort(b.points[:, 1])
    return float(np.interp(f, b.points[order, 1], b.points[order, 0]))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grids", default="21x5,81x21")
    ap.add_argument("--steps-per-period", type=int, default=256)
    ap.add_argument("-o", "--output", default="benchmarks/results/boundary.json")
    args = ap.parse_args(argv)
    settings = gearjax.SolverSettings(min_steps_per_period=args.steps_per_period)
    base = gearjax.GearParams(eps=0.05)
    out = {"box": BOX, "settings": {"min_steps_per_period": args.steps_per_period}}

    runs = []
    for _ in range(2):  # the first includes compilation
        t = time.perf_counter()
        b = gearjax.boundary(base.replace(omega=1.6), ("omega", "F_e"), bounds=BOX, settings=settings)
        runs.append(time.perf_counter() - t)
    out["boundary"] = {"points": len(b.points), "kinds": sorted(set(b.kinds)), "stop": b.stop,
                       "evaluations": b.evaluations, "integrations": b.integrations,
                       "seconds_first": runs[0], "seconds_warm": runs[1],
                       "curve": b.points.tolist()}  # fmt: skip
    print(f"boundary: {len(b.points)} points, {b.evaluations} orbit solves, {b.integrations} period integrations, "
          f"{runs[0]:.1f} s (first), {runs[1]:.1f} s (warm)")

    out["grids"] = []
    for spec in args.grids.split(","):
        n_om, n_fe = (int(v) for v in spec.split("x"))
        om, fe = np.linspace(*BOX[0], n_om), np.linspace(*BOX[1], n_fe)
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "map.h5"
            t = time.perf_counter()
            gearjax.sweep(base, {"omega": om, "F_e": fe}, n_transient=300, n_record=100, settings=settings, path=path,
                          execution=gearjax.Execution(progress=False))  # fmt: skip
            t_sweep = time.perf_counter() - t
            t = time.perf_counter()
            a = gearjax.analyse(path, execution=gearjax.Execution(progress=False))
            t_analyse = time.perf_counter() - t
        labels = np.array(point_labels(a["motion"], a["motion_period"], a["max_multiplier"])).reshape(n_om, n_fe)
        cell = om[1] - om[0]
        rows = []
        for i, f in enumerate(fe):
            row = labels[:, i]
            ones, twos = np.flatnonzero(row == "period-1"), np.flatnonzero(row == "period-2")
            if not (len(ones) and len(twos)):
                rows.append({"F_e": float(f), "cells": None})
                continue
            lo, hi = om[twos.max()], om[ones.min()]
            e = edge_at(b, f)
            dist = max(lo - e, e - hi, 0.0) / cell  # 0: between the last period-2 and the first period-1 point
            rows.append({"F_e": float(f), "last_period_2": float(lo), "first_period_1": float(hi), "edge": e,
                         "cells": float(dist)})  # fmt: skip
        worst = max((r["cells"] for r in rows if r["cells"] is not None), default=None)
        g = {"grid": [n_om, n_fe], "points": n_om * n_fe, "periods": n_om * n_fe * 400, "sweep_s": t_sweep,
             "analyse_s": t_analyse, "worst_cells": worst, "rows": rows}  # fmt: skip
        out["grids"].append(g)
        print(f"grid {n_om}x{n_fe}: sweep {t_sweep:.1f} s + analyse {t_analyse:.1f} s, {n_om * n_fe * 400} periods; "
              f"the curve is at most {worst:.2f} cells outside each row's period-2 -> period-1 change")
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    Path(args.output).write_text(json.dumps(out, indent=1))
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
