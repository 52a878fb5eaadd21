"""The second stage of the calibration: the bearing masses and the shaft stiffness.

The paper gives neither (docs/model.md assumes 0.1 kg per bearing and k_b = k0). With the
first stage's speed mapping and error amplitude (`gearjax._presets.CALIBRATED`, from
`benchmarks/calibrate.py`), this searches

- `bearing_mass` m_b in {0.02, 0.05, 0.1, 0.2, 0.5} kg (each of the four bearings; the
  gears weigh 0.6 and 0.85 kg, a bearing of 20-30 mm bore 0.03-0.2 kg), which sets
  Mb1..Mb4 = m / m_b;
- `shaft_stiffness` k_b in {0.25, 0.5, 1, 2, 4} k0 (6e7 to 1e9 N/m: a 0.1 m steel
  shaft of 15-30 mm diameter, simply supported, has 48 E I / L^3 = 2.5e7 to 4e8 N/m),
  which sets Kb = k_b / k0,

scoring each pair by the regimes the paper states that the calibrated studies reproduce,
classified by the analysis as in `benchmarks/reproduction.py` (one sweep of (Kb x the study's varied
parameter) per bearing mass and study).

    python -m benchmarks.calibrate_structure     # about 5 minutes on 2 cores

Writes `benchmarks/results/calibration_structure.json`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

import gearjax
from benchmarks.calibrate import line_score
from benchmarks.reproduction import classify_grid
from gearjax._presets import CALIBRATED

RESULTS = Path(__file__).parent / "results"
STUDIES = ("fig9", "fig14", "fig15", "fig21", "fig27", "fig31", "fig35", "fig40")
MASSES = (0.02, 0.05, 0.1, 0.2, 0.5)
STIFFNESS = (0.25, 0.5, 1.0, 2.0, 4.0)  # multiples of k0


def study_scores(name, n_varied, n_transient, n_record):
    """`{(m_b, k_b / k0): (hits, total)}` for one calibrated study."""
    out = {}
    for mb in MASSES:
        cal = dataclasses.replace(CALIBRATED, bearing_mass=mb)
        pr = gearjax.preset(name, n_points=n_varied, calibration=cal)
        ((vname, values),) = pr.vary.items()
        axes = {"Kb": np.asarray(STIFFNESS, float), vname: values}  # Kb = k_b / k0
        res = gearjax.sweep(pr.params, axes, n_transient=n_transient, n_record=n_record,
                            execution=gearjax.Execution(progress=False))
        s, labels = classify_grid(pr, res, (len(STIFFNESS), n_varied))  # as benchmarks/reproduction.py
        for i, kb in enumerate(STIFFNESS):
            out[(mb, kb)] = line_score(values, s[i], list(labels[i]), pr.stated)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n-varied", type=int, default=40)
    ap.add_argument("--transient", type=int, default=300)
    ap.add_argument("--record", type=int, default=64)
    ap.add_argument("-o", "--output", default=str(RESULTS / "calibration_structure.json"))
    args = ap.parse_args(argv)
    tables = {}
    for name in STUDIES:
        t = time.perf_counter()
        tables[name] = study_scores(name, args.n_varied, args.transient, args.record)
        best = max(tables[name].items(), key=lambda kv: kv[1][0])
        print(f"{name}: {time.perf_counter() - t:.0f} s; at docs/model.md's values {tables[name][(0.1, 1.0)]}, "
              f"best {best}")
    results = []
    for mb in MASSES:
        for kb in STIFFNESS:
            per = {name: list(tab[(mb, kb)]) for name, tab in tables.items()}
            hits = sum(h for h, _ in per.values())
            total = sum(n for _, n in per.values())
            results.append(dict(bearing_mass=mb, shaft_stiffness_k0=kb, hits=hits, total=total, per=per))
    results.sort(key=lambda d: -d["hits"])
    model = next(d for d in results if d["bearing_mass"] == 0.1 and d["shaft_stiffness_k0"] == 1.0)
    print(f"docs/model.md's values (m_b = 0.1 kg, k_b = k0): {model['hits']}/{model['total']}")
    for d in results[:8]:
        print(f"m_b = {d['bearing_mass']:g} kg, k_b = {d['shaft_stiffness_k0']:g} k0: {d['hits']}/{d['total']}  "
              + " ".join(f"{k}:{h}/{n}" for k, (h, n) in d["per"].items()))
    Path(args.output).write_text(json.dumps(dict(model=model, results=results), indent=1))
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
