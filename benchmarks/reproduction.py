"""The paper's stated regimes against what gearjax finds with the literal presets.

Runs every bifurcation preset of `gearjax._presets` (at `--points` values of its varied
parameter, the preset's 300 transient + 100 recorded periods) and every orbit preset
(`--orbit-transient` + 128 recorded periods), classifies each point from its Poincare
samples of (X, X'), and compares with the preset's `stated` regimes. Writes
`benchmarks/results/reproduction_literal.json` and prints one table per figure
(the source of ``docs/reproduction.md``).

    python -m benchmarks.reproduction              # about 5 minutes on 2 cores
    python -m benchmarks.reproduction --points 100 --quick

The classes (until the analysis issue's motion classes land): `P<k>`, period k at a
tolerance of 1e-3 of the range of the diagram (or of the orbit); `QP<k>`, no period
at that tolerance but period k <= 8 at 3e-2 (a cloud in k places: the paper's
"quasi-period-k" motion); `NP`, no period up to 32 at either tolerance
(quasi-periodic or chaotic; the two are not told apart without Lyapunov exponents).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import gearjax
from gearjax._presets import BIFURCATION_PRESETS, ORBIT_PRESETS

RESULTS = Path(__file__).parent / "results"


def classify(samples, scale):
    """Classes of Poincare samples `(points, n_record, 2)` (see the module docstring)."""
    fine = gearjax.period(samples, rtol=1e-3, scale=scale)
    coarse = gearjax.period(samples, rtol=3e-2, scale=scale, max_period=8)
    out = []
    for k, kc, s in zip(fine, coarse, samples):
        if not np.all(np.isfinite(s)):
            out.append("failed")
        elif k:
            out.append(f"P{k}")
        elif kc:
            out.append(f"QP{kc}")
        else:
            out.append("NP")
    return out


def agrees(stated: str, found: str) -> bool | None:
    """Whether a found class is the stated motion; None where the class cannot decide."""
    if stated in ("jump", "decreasing"):
        return None
    if stated == "periodic":
        return found.startswith("P")
    if stated in ("chaos", "QP", "unstable"):
        return found == "NP" or found.startswith("QP")
    if stated.startswith("QP"):
        return found == stated
    return found == stated


def run_bifurcation(name, n_points, quick):
    pr = gearjax.preset(name, n_points=n_points)
    nt, nr = (60, 40) if quick else (pr.n_transient, pr.n_record)
    t = time.perf_counter()
    res = gearjax.sweep(pr.params, pr.vary, n_transient=nt, n_record=nr, components=["X", "dX"], progress=False,
                        model=pr.model)
    elapsed = time.perf_counter() - t
    (vname, values), = pr.vary.items()
    s = np.asarray(res.poincare)
    ok = np.all(np.isfinite(s.reshape(len(s), -1)), axis=1)
    scale = np.maximum(np.ptp(s[ok].reshape(-1, 2), axis=0), 1e-12) if ok.any() else np.ones(2)
    classes = classify(s, scale)
    rows = []
    for r in pr.stated:
        if r.lo == r.hi:
            i = int(np.argmin(np.abs(values - r.lo)))
            sel = [i]
        else:
            sel = [i for i, v in enumerate(values) if r.lo <= v <= r.hi]
        found = [classes[i] for i in sel]
        verdicts = [agrees(r.motion, f) for f in found]
        share = None if any(v is None for v in verdicts) else float(np.mean(verdicts)) if verdicts else None
        counts = {c: found.count(c) for c in sorted(set(found))}
        rows.append(dict(lo=r.lo, hi=r.hi, stated=r.motion, text=r.text, found=counts, agree=share))
    return dict(name=name, figure=pr.figure, varied=vname, values=values.tolist(), classes=classes, rows=rows,
                amplitude=np.nanmax(np.abs(s[..., 0]), axis=1).tolist(), seconds=elapsed, n_transient=nt,
                n_record=nr)


def run_orbits(n_transient, quick):
    """Every orbit preset, one paired sweep per diagram (its points share the speed, so
    they take the same steps)."""
    nr = 64 if quick else 128
    groups: dict[str, list] = {}
    for name in ORBIT_PRESETS:
        pr = gearjax.preset(name)
        groups.setdefault(pr.doc.split("(preset ")[1].split(")")[0], []).append(pr)
    out = {}
    t = time.perf_counter()
    for diagram, presets in groups.items():
        base = presets[0].params
        varied = presets[0].varied
        values = np.array([pr.value for pr in presets])
        res = gearjax.sweep(base, {varied: values}, mode="paired", n_transient=n_transient, n_record=nr,
                            components=["X", "dX"], progress=False, model=presets[0].model)
        for k, pr in enumerate(presets):
            s = np.asarray(res.poincare[k : k + 1])
            orbit = gearjax.simulate(pr.params, n_periods=4, y0=np.asarray(res.final_state[k]),
                                     samples_per_period=64, model=pr.model)
            scale = np.maximum(np.ptp(np.asarray(orbit.ys)[:, [0, 17]], axis=0), 1e-12)
            found = classify(s, scale)[0]
            stated = pr.stated[0].motion if pr.stated else ""
            out[pr.name] = dict(figure=pr.figure, varied=pr.varied, value=pr.value, stated=stated, found=found,
                                agree=agrees(stated, found) if stated else None,
                                distinct=int(gearjax.distinct_points(s, scale=scale)[0]),
                                x_range=[float(np.min(orbit.ys[:, 0])), float(np.max(orbit.ys[:, 0]))])
    return out, time.perf_counter() - t


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--points", type=int, default=300)
    ap.add_argument("--orbit-transient", type=int, default=1000)
    ap.add_argument("--quick", action="store_true", help="short transients (a smoke run, not for the doc)")
    ap.add_argument("-o", "--output", default=str(RESULTS / "reproduction_literal.json"))
    args = ap.parse_args(argv)
    report = {"bifurcation": {}, "orbit": {}}
    for name in BIFURCATION_PRESETS:
        r = run_bifurcation(name, args.points, args.quick)
        report["bifurcation"][name] = r
        print(f"\n{r['figure']} ({name}, {r['varied']}, {args.points} points, {r['seconds']:.0f} s)")
        for row in r["rows"]:
            where = f"{row['lo']:g}" if row["lo"] == row["hi"] else f"({row['lo']:g}, {row['hi']:g})"
            agree = "n/a" if row["agree"] is None else f"{100 * row['agree']:.0f}%"
            print(f"  {where:>16}  stated {row['stated']:<9} found {row['found']}  agree {agree}")
    report["orbit"], secs = run_orbits(args.orbit_transient, args.quick)
    print(f"\norbit presets ({args.orbit_transient} transient periods, {secs:.0f} s)")
    for name, r in report["orbit"].items():
        print(f"  {r['figure']:<8} {r['varied']} = {r['value']:<6g} stated {r['stated']:<9} found {r['found']:<5} "
              f"({r['distinct']} distinct)  X in [{r['x_range'][0]:.2f}, {r['x_range'][1]:.2f}]")
    Path(args.output).write_text(json.dumps(report, indent=1))
    print(f"\nwrote {args.output}")


if __name__ == "__main__":
    main()
