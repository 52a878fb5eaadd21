"""Accuracy of the default solver settings at period-1 points of the reference parameters.

For omega across [0.1, 3.0], integrates 300 mesh periods from docs/model.md's initial state
with the default `sweep` (fixed-step GearRK4) and with diffrax's Dopri8 at rtol = atol
= 1e-12 (the converged reference), and reports the largest difference of the last 20
Poincare samples at the points where the reference has settled on a period-1 orbit
(its last Poincare sample moved by less than 1e-6). Points still creeping towards a
period-1 orbit after a chaotic transient are listed apart: there the two integrators'
difference is the transient's sensitivity, not the discretisation error (it does not
shrink as the step does).

    python -m benchmarks.accuracy [--points 24] [--periods 300] [-o accuracy.json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import gearjax
from gearjax import GearParams, SolverSettings


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, default=24)
    ap.add_argument("--periods", type=int, default=300)
    ap.add_argument("-o", "--output", default="benchmarks/results/accuracy.json")
    args = ap.parse_args(argv)
    omegas = np.linspace(0.1, 3.0, args.points)
    t = time.perf_counter()
    fast = gearjax.sweep(GearParams(), {"omega": omegas}, n_transient=args.periods - 20, n_record=20,
                         output=gearjax.Output(components="all"))
    t_fast = time.perf_counter() - t
    ref_settings = SolverSettings(method="adaptive", rtol=1e-12, atol=1e-12)
    rows = []
    for i, om in enumerate(omegas):
        ref = gearjax.simulate(GearParams(omega=om), n_periods=args.periods, samples_per_period=1,
                               settings=ref_settings)
        r = np.asarray(ref.poincare[-20:])
        drift = float(np.max(np.abs(r[-1] - r[-2])))
        err = float(np.max(np.abs(fast.poincare[i] - r)))
        kind = "period-1" if drift < 1e-6 else ("settling" if drift < 1e-4 else "not period-1")
        rows.append({"omega": float(om), "kind": kind, "last_period_change": drift, "error": err,
                     "steps_per_period": int(SolverSettings().steps(om))})
        print(f"omega {om:6.3f}  steps/period {rows[-1]['steps_per_period']:5d}  {kind:>12}  "
              f"last change {drift:.1e}  error {err:.2e}")
    p1 = [r for r in rows if r["kind"] == "period-1"]
    worst = max(r["error"] for r in p1) if p1 else float("nan")
    print(f"\n{len(p1)} settled period-1 points of {len(rows)}; largest error there {worst:.2e} "
          f"(default sweep {t_fast:.1f} s)")
    out = {"points": rows, "worst_period1_error": worst, "n_period1": len(p1), "periods": args.periods}
    import os

    os.makedirs(os.path.dirname(args.output) or ".", exist_ok=True)
    with open(args.output, "w") as f:
        json.dump(out, f, indent=1)
    return out


if __name__ == "__main__":
    main()
