"""How the paper's stated regimes depend on the values it does not give: the speed.

For each bifurcation study, a grid over a second, assumed parameter (by default the
dimensionless speed `omega`; for Figs. 9/14, which sweep `omega`, the
transmission-error amplitude `F_e`) by the study's own varied parameter, classified as
in `benchmarks/reproduction.py`. For each value of the assumed parameter it counts the
stated regimes reproduced (a range counts when at least half of its points agree): the
score of the study as a function of the unknown, the first step of a calibration.

    python -m benchmarks.sensitivity                 # about 5 minutes on 2 cores
    python -m benchmarks.sensitivity --studies fig15 --n-assumed 12 --n-varied 40

Writes `benchmarks/results/sensitivity.json` and prints the best values per study.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import gearjax
from benchmarks.reproduction import agrees, classify_grid

RESULTS = Path(__file__).parent / "results"
STUDIES = ("fig9", "fig15", "fig21", "fig27", "fig31", "fig35", "fig40")


def score(values, classes, stated):
    """Stated regimes reproduced, and decidable, along one line of the grid."""
    hits, total, detail = 0, 0, []
    for r in stated:
        if r.lo == r.hi:
            sel = [int(np.argmin(np.abs(values - r.lo)))]
        else:
            sel = [i for i, v in enumerate(values) if r.lo <= v <= r.hi]
        verdicts = [agrees(r.motion, classes[i]) for i in sel]
        if not verdicts or any(v is None for v in verdicts):
            continue
        ok = float(np.mean(verdicts)) >= 0.5
        hits += ok
        total += 1
        detail.append(bool(ok))
    return hits, total, detail


def study(name, n_assumed, n_varied, n_transient, n_record):
    pr = gearjax.preset(name, n_points=n_varied)
    (vname, values), = pr.vary.items()
    if vname == "omega":
        aname, assumed = "F_e", np.linspace(0.1, 2.0, n_assumed)
    else:
        aname, assumed = "omega", np.linspace(0.3, 3.0, n_assumed)
    t = time.perf_counter()
    res = gearjax.sweep(pr.params, {aname: assumed, vname: values}, n_transient=n_transient, n_record=n_record,
                        execution=gearjax.Execution(progress=False))  # fmt: skip
    _, labels = classify_grid(pr, res, (n_assumed, n_varied))  # the analysis's classes
    rows = []
    for k, a in enumerate(assumed):
        classes = list(labels[k])
        hits, total, detail = score(values, classes, pr.stated)
        rows.append(dict(value=float(a), hits=hits, total=total, detail=detail,
                         classes={c: classes.count(c) for c in sorted(set(classes))}))
    return dict(name=name, assumed=aname, varied=vname, literal=float(getattr(pr.params, aname)), rows=rows,
                seconds=time.perf_counter() - t)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--studies", nargs="*", default=list(STUDIES))
    ap.add_argument("--n-assumed", type=int, default=28)
    ap.add_argument("--n-varied", type=int, default=60)
    ap.add_argument("--transient", type=int, default=300)
    ap.add_argument("--record", type=int, default=64)
    ap.add_argument("-o", "--output", default=str(RESULTS / "sensitivity.json"))
    args = ap.parse_args(argv)
    out = {}
    for name in args.studies:
        r = study(name, args.n_assumed, args.n_varied, args.transient, args.record)
        out[name] = r
        best = max(r["rows"], key=lambda row: row["hits"])
        print(f"{name}: {r['varied']} against {r['assumed']} (literal {r['literal']:.4g}), {r['seconds']:.0f} s")
        print("  " + "  ".join(f"{row['value']:.2f}:{row['hits']}/{row['total']}" for row in r["rows"]))
        print(f"  best {r['assumed']} = {best['value']:.3f}: {best['hits']}/{best['total']} stated regimes")
    Path(args.output).write_text(json.dumps(out, indent=1))
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
