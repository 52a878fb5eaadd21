"""How much the chart's classes depend on the RK4 step: a 40 x 40 box of the chart (the
same (omega, F_e) ranges, eps = 0.05, 300 + 100 periods) swept and analysed at 128, 256
(the default) and 512 steps per period (each sweep timed after a small one compiled
it), each point's class and period compared with
the 512-step run's.

    python -m benchmarks.chart_steps              # about 3 minutes on 2 cores
    python -m benchmarks.chart_steps --n 20 --no-docs

The chart cannot be made faster by taking fewer steps without moving classes: this
measures by how much, against how much the default step itself moves them. Writes
``benchmarks/results/chart_steps.json`` and the table between the ``<!-- chart-steps -->``
markers of ``docs/performance.md``; with ``--no-docs`` neither.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks._docs import write_block

ROOT = Path(__file__).resolve().parent.parent
STEPS = (128, 256, 512)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=40, help="points per axis")
    ap.add_argument("--no-docs", action="store_true")
    a = ap.parse_args(argv)

    import gearjax as gj

    omegas, fes = np.linspace(1.2, 2.6, a.n), np.linspace(0.1, 0.9, a.n)
    runs = {}
    with tempfile.TemporaryDirectory() as tmp:
        for n in STEPS:
            path = Path(tmp) / f"box{n}.h5"
            settings = gj.SolverSettings(min_steps_per_period=n)
            # compiled first (a few points, a few periods), so that the times compare the steps
            gj.sweep(gj.GearParams(eps=0.05), {"omega": omegas[:4]}, n_transient=2, n_record=2, settings=settings,
                     execution=gj.Execution(progress=False))  # fmt: skip
            t = time.perf_counter()
            gj.sweep(gj.GearParams(eps=0.05), {"omega": omegas, "F_e": fes}, n_transient=300, n_record=100,
                     path=path, settings=settings, output=gj.Output(keep_in_memory=False),
                     execution=gj.Execution(progress=False))  # fmt: skip
            t_sweep = time.perf_counter() - t
            an = gj.analyse(path, execution=gj.Execution(progress=False))
            motion, period = np.asarray(an.first("motion")), np.asarray(an.first("motion_period"))
            runs[n] = dict(sweep_seconds=t_sweep, motion=motion, period=period,
                           classes={name: int(np.sum(motion == k)) for k, name in enumerate(gj.MOTION_NAMES)})
            print(f"{n} steps: sweep {t_sweep:.1f} s, {runs[n]['classes']}", flush=True)
    ref = runs[STEPS[-1]]
    out = {"points": a.n * a.n, "grid": [a.n, a.n], "runs": {}}
    for n, r in runs.items():
        other_class = r["motion"] != ref["motion"]
        other_period = (r["period"] != ref["period"]) & ~other_class
        out["runs"][n] = dict(sweep_seconds=r["sweep_seconds"], classes=r["classes"],
                              class_differs=int(other_class.sum()), period_differs=int(other_period.sum()),
                              class_differs_from_default=int(np.sum(r["motion"] != runs[256]["motion"])))  # fmt: skip
    print(json.dumps(out, indent=1))
    if a.no_docs:
        return
    (ROOT / "benchmarks" / "results").mkdir(exist_ok=True)
    (ROOT / "benchmarks" / "results" / "chart_steps.json").write_text(json.dumps(out, indent=1))
    rows = [f"| steps per period ({out['points']:,} points of the chart's box) | sweep | classes | "
            f"class not the {STEPS[-1]}-step run's | same class, other period | class not the default's |",
            "|---|---|---|---|---|---|"]  # fmt: skip
    for n, r in out["runs"].items():
        classes = ", ".join(f"{k} {v:,}" for k, v in r["classes"].items() if v)
        rows.append(f"| {n}{' (default)' if n == 256 else ''} | {r['sweep_seconds']:.1f} s | {classes} | "
                    f"{r['class_differs']} ({r['class_differs'] / out['points']:.1%}) | {r['period_differs']} | "
                    f"{r['class_differs_from_default']} |")
    write_block("chart-steps", "\n".join(rows), "A 10^5-point stability chart")


if __name__ == "__main__":
    main()
