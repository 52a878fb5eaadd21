"""A search for the values the paper leaves out: the speed mapping and the error amplitude.

The unknowns searched (see `gearjax.Calibration`):

- `speed_factor` f in [1, 16]: the paper's rpm figures (15, 21, 26, 31) at f times the
  `omega` that Table 1 gives them (1500 rpm -> 0.135; the model is quasi-static there);
- `omega` w in [0.4, 2.4]: the speed of the studies that state none (27, 35, 40);
- `te_ratio` r in [0.25, 2]: the transmission-error amplitude e1 = r e0, where the paper
  states only e0 (docs/model.md uses e1 = e0).

Each study depends on at most two of them, so each is one sweep over (unknowns x its
varied parameter), classified as in `benchmarks/reproduction.py`; the total score of
(f, w, r) is the sum of the studies' scores (stated regimes reproduced, a range at half
of its points). Whole-diagram statements (Figs. 26, 40) are left to the verification run
(`python -m benchmarks.reproduction --calibration f,w,r`).

    python -m benchmarks.calibrate          # about 8 minutes on 2 cores

Writes `benchmarks/results/calibration_search.json`.
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from pathlib import Path

import numpy as np

import gearjax
from benchmarks.reproduction import classify_grid, diagram_statement
from benchmarks.sensitivity import score

RESULTS = Path(__file__).parent / "results"
RPM = ("fig15", "fig21", "fig31")
UNSTATED = ("fig27", "fig35", "fig40")
OWN = ("fig9", "fig14")
F = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 13.0, 16.0)
W = (0.4, 0.6, 0.8, 1.0, 1.2, 1.4, 1.6, 1.8, 2.0, 2.4)
R = (0.25, 0.5, 1.0, 2.0)


def line_score(values, line, classes, stated):
    """`(hits, total)` of the stated regimes along one line of a grid, its jumps
    included."""
    hits, total, _ = score(values, classes, stated)
    for r in stated:
        if r.motion == "jump":
            hits += bool(diagram_statement(r, values, line, classes, [], []))
            total += 1
    return hits, total


def study_scores(name, speeds, ratios, n_varied, n_transient, n_record):
    """`{(speed, ratio): (hits, total)}` for one study; speed is None for Figs. 9/14."""
    pr = gearjax.preset(name, n_points=n_varied)
    (vname, values), = pr.vary.items()
    fe0 = float(pr.params.F_e)
    axes = {}
    if speeds is not None:
        axes["omega"] = np.asarray(speeds, float)
    if vname != "F_e":
        axes["F_e"] = fe0 * np.asarray(ratios, float)
    axes[vname] = values
    res = gearjax.sweep(pr.params, axes, n_transient=n_transient, n_record=n_record,
                        execution=gearjax.Execution(progress=False))
    shape = tuple(len(v) for v in axes.values())
    s, labels = classify_grid(pr, res, shape)  # the analysis's classes, as benchmarks/reproduction.py
    out = {}
    for idx in itertools.product(*(range(n) for n in shape[:-1])):
        hits, total = line_score(values, s[idx], list(labels[idx]), pr.stated)
        k = 0
        speed = float(axes["omega"][idx[k]]) if "omega" in axes and vname != "omega" else None
        k += speed is not None
        ratio = float(ratios[idx[k]]) if vname != "F_e" else None
        out[(speed, ratio)] = (hits, total)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n-varied", type=int, default=40)
    ap.add_argument("--transient", type=int, default=300)
    ap.add_argument("--record", type=int, default=64)
    ap.add_argument("-o", "--output", default=str(RESULTS / "calibration_search.json"))
    args = ap.parse_args(argv)
    kw = dict(n_varied=args.n_varied, n_transient=args.transient, n_record=args.record)
    tables = {}
    for name in RPM + UNSTATED + OWN:
        t = time.perf_counter()
        lit = float(gearjax.preset(name).params.omega)
        speeds = None if name in OWN else ([f * lit for f in F] if name in RPM else list(W))
        tab = study_scores(name, speeds, R, **kw)
        # Index by the calibration's own unknowns: f for the rpm studies, w otherwise.
        keyed = {}
        for (speed, ratio), v in tab.items():
            u = None if speed is None else (round(speed / lit, 6) if name in RPM else speed)
            keyed[(u, ratio)] = v
        tables[name] = keyed
        print(f"{name}: {len(tab)} lines in {time.perf_counter() - t:.0f} s; best "
              f"{max(tab.items(), key=lambda kv: kv[1][0])}")
    results = []
    for f, w, r in itertools.product(F, W, R):
        total = [0, 0]
        per = {}
        for name, tab in tables.items():
            u = f if name in RPM else (w if name in UNSTATED else None)
            key = (u, None if name in ("fig35", "fig40") else r)
            hits, n = tab[key]
            per[name] = [hits, n]
            total[0] += hits
            total[1] += n
        results.append(dict(speed_factor=f, omega=w, te_ratio=r, hits=total[0], total=total[1], per=per))
    results.sort(key=lambda d: -d["hits"])
    literal = next(d for d in results if d["speed_factor"] == 1.0 and d["omega"] == 1.0 and d["te_ratio"] == 1.0)
    print(f"literal (f = 1, w = 1, r = 1): {literal['hits']}/{literal['total']}")
    for d in results[:10]:
        print(f"f = {d['speed_factor']:g}, w = {d['omega']:g}, r = {d['te_ratio']:g}: {d['hits']}/{d['total']}  "
              + " ".join(f"{k}:{h}/{n}" for k, (h, n) in d["per"].items()))
    Path(args.output).write_text(json.dumps(dict(literal=literal, best=results[:50]), indent=1))
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
