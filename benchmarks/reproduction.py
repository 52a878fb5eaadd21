"""The paper's stated regimes against what gearjax finds with the literal presets.

Runs every bifurcation preset of `gearjax._presets` (at `--points` values of its varied
parameter, the preset's 300 transient + 100 recorded periods) and every orbit preset
(`--orbit-transient` + 128 recorded periods), classifies each point from its Poincare
samples of (X, X'), and compares with the preset's `stated` regimes. Writes
`benchmarks/results/reproduction_literal.json` and prints one table per figure
(the source of ``docs/reproduction.md``).

    python -m benchmarks.reproduction              # about 14 minutes on 2 cores
    python -m benchmarks.reproduction --points 100 --quick
    python -m benchmarks.reproduction --model paper-sign   # under the paper's printed sign (PAPER_VARIANTS)

The classes are the analysis's (`gearjax.analyse_points`: Poincare samples, Floquet
multipliers and the largest Lyapunov exponent, ``docs/analysis.md``): `period-k`
(a point still settling onto a stable period-k orbit counts as that orbit, as in
`gearjax ranges`), `quasi-periodic`, `chaotic`, `not settled`, `diverged`, `failed`. The
paper's "quasi-period-k" (a cloud in k places) is a quasi-periodic point whose samples
repeat with period k <= 8 at 3e-2 of the diagram's range. Each diagram also gets the
stable period-1 ranges of `gearjax.stable_ranges` (each end located to 1e-6 and
named), the numbers behind `gearjax ranges`.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import numpy as np

import gearjax
from gearjax._presets import BIFURCATION_PRESETS, ORBIT_PRESETS

RESULTS = Path(__file__).parent / "results"


def classify(params, res, scale, model):
    """The analysis's label of every point of a sweep result (see the module
    docstring), and the analysis itself."""
    from gearjax._analysis import point_labels

    samples = np.asarray(res.poincare)
    flat = samples.reshape((-1,) + samples.shape[-2:])
    settings = gearjax.SolverSettings(model=model or "full")
    an = gearjax.analyse_points(params, flat, np.asarray(res.final_state).reshape(-1, 34),
                                np.asarray(res.status).reshape(-1), settings=settings,
                                execution=gearjax.Execution(devices=len(jax.devices())))  # fmt: skip
    labels = point_labels(an["motion"], an["motion_period"], an["max_multiplier"])
    coarse = gearjax.period(flat[..., :2], rtol=3e-2, scale=scale, max_period=8)
    out = []
    for lab, kc in zip(labels, coarse):
        out.append(f"quasi-period-{kc}" if lab == "quasi-periodic" and kc > 1 else lab)
    return out, an


def classify_grid(pr, res, shape):
    """A grid sweep `res` around preset `pr`, of `shape` (the last axis the preset's
    varied parameter): its (X, X') samples `(*shape, n_record, 2)` and each point's
    label from `classify`, `(*shape,)`."""
    n_record = np.asarray(res.poincare).shape[-2]
    cols = [list(res.components).index(c) for c in (0, 17)]  # X and X' wherever they were recorded
    s = np.asarray(res.poincare)[..., cols].reshape(tuple(shape) + (n_record, 2))
    flat = s.reshape(-1, n_record, 2)
    ok = np.all(np.isfinite(flat.reshape(len(flat), -1)), axis=1)
    scale = np.maximum(np.ptp(flat[ok].reshape(-1, 2), axis=0), 1e-12) if ok.any() else np.ones(2)
    labels, _ = classify(gearjax._sweep._chunks.batch_params(pr.params, res.values), res, scale, model_of(pr))
    return s, np.array(labels, dtype=object).reshape(shape)


def agrees(stated: str, found: str) -> bool | None:
    """Whether a found class is the stated motion; None where the class cannot decide.
    Chaos needs `NP` (a near-periodic `QP<k>` is not chaos); "unstable" (not periodic)
    takes `NP` or `QP<k>`."""
    if stated in ("jump", "decreasing", "wider"):
        return None
    if found in ("not settled", "not analysed"):
        return False
    if stated == "periodic":
        return found.startswith("period-")
    if stated == "chaos":
        return found == "chaotic"
    if stated in ("QP", "unstable"):
        return not found.startswith("period-") and found not in ("diverged", "failed")
    if stated.startswith("QP"):
        return found == f"quasi-period-{stated[2:]}"
    if stated.startswith("P"):
        return found == f"period-{stated[1:]}"
    return found == stated


def diagram_statement(r, values, s, classes, bearings, other):
    """The statements about a diagram as a whole (see `gearjax.Regime`): True or False."""
    amp = np.nanmax(np.abs(s[..., 0]), axis=1)
    if r.motion == "jump":  # the amplitude jumps by a quarter of its range within 0.05 of lo
        near = np.flatnonzero(np.abs(values - r.lo) <= 0.05)
        jumps = np.abs(np.diff(amp))[near[:-1]] if len(near) > 1 else np.zeros(0)
        return bool(jumps.size and jumps.max() >= 0.25 * np.nanmax(np.ptp(amp[np.isfinite(amp)])))
    if r.motion == "decreasing":  # bearings: the upper fifth of the range far below the lower fifth; x below y
        xb, yb = (np.nanmax(np.abs(b), axis=1) for b in bearings)
        n = max(1, len(values) // 5)
        return bool(yb[-n:].max() < 0.2 * yb[:n].max() and xb.max() < yb.max())
    if r.motion == "wider":
        return bool(np.mean([c == "period-1" for c in classes]) > np.mean([c == "period-1" for c in other]))
    return None


CALIBRATION = None  # set by --calibration
VARIANT = None  # set by --model: the paper's printed equations (gearjax.PAPER_VARIANTS)


def model_of(pr) -> str:
    """The preset's model, with `--model`'s variants added."""
    base = pr.model or "full"
    return base if VARIANT is None else gearjax._model.check_model(f"{base}+{VARIANT}")


NO_RANGES = False  # set by --no-ranges


def run_bifurcation(name, n_points, quick, done=None):
    pr = gearjax.preset(name, n_points=n_points, calibration=CALIBRATION)
    nt, nr = (60, 40) if quick else (pr.n_transient, pr.n_record)
    t = time.perf_counter()
    comps = ["X", "dX"] + [q for q in pr.quantities if q not in ("X", "lam")]
    res = gearjax.sweep(pr.params, pr.vary, n_transient=nt, n_record=nr,
                        settings=gearjax.SolverSettings(model=model_of(pr)), output=gearjax.Output(components=comps),
                        execution=gearjax.Execution(progress=False))
    elapsed = time.perf_counter() - t
    (vname, values), = pr.vary.items()
    bearings = [np.asarray(res.poincare)[..., k] for k in range(2, len(comps))]
    s = np.asarray(res.poincare)[..., :2]
    ok = np.all(np.isfinite(s.reshape(len(s), -1)), axis=1)
    scale = np.maximum(np.ptp(s[ok].reshape(-1, 2), axis=0), 1e-12) if ok.any() else np.ones(2)
    batch = gearjax._sweep._chunks.batch_params(pr.params, pr.vary)
    classes, an = classify(batch, res, scale, model_of(pr))
    t_an = time.perf_counter() - t - elapsed
    settings = gearjax.SolverSettings(model=model_of(pr))
    ranges = [] if NO_RANGES else gearjax.stable_ranges(
        pr.params, vname, values, an, np.asarray(res.final_state), settings=settings,
        execution=gearjax.Execution(devices=len(jax.devices())))  # fmt: skip
    found_ranges = [dict(lo=r.lo, hi=r.hi, n_points=r.n_points,
                         lo_end=None if r.lo_end is None else r.lo_end.kind,
                         hi_end=None if r.hi_end is None else r.hi_end.kind) for r in ranges]  # fmt: skip
    rows = []
    for r in pr.stated:
        if r.motion in ("jump", "decreasing", "wider"):
            other = (done or {}).get(pr.compare, {}).get("classes", [])
            verdict = diagram_statement(r, values, s, classes, bearings, other)
            rows.append(dict(lo=r.lo, hi=r.hi, stated=r.motion, text=r.text, found={}, agree=float(verdict)))
            continue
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
                n_record=nr, ranges=found_ranges, analysis_seconds=t_an,
                ranges_seconds=time.perf_counter() - t - elapsed - t_an)


def run_orbits(n_transient, quick):
    """Every orbit preset, one paired sweep per diagram (its points share the speed, so
    they take the same steps)."""
    nr = 64 if quick else 128
    groups: dict[str, list] = {}
    for name in ORBIT_PRESETS:
        pr = gearjax.preset(name, calibration=CALIBRATION)
        groups.setdefault(pr.doc.split("(preset ")[1].split(")")[0], []).append(pr)
    out = {}
    t = time.perf_counter()
    for diagram, presets in groups.items():
        base = presets[0].params
        varied = presets[0].varied
        values = np.array([pr.value for pr in presets])
        res = gearjax.sweep(base, {varied: values}, n_transient=n_transient, n_record=nr,
                            settings=gearjax.SolverSettings(model=model_of(presets[0])),
                            points=gearjax.Points(mode="paired"), output=gearjax.Output(components=["X", "dX"]),
                            execution=gearjax.Execution(progress=False))
        batch = gearjax._sweep._chunks.batch_params(base, {varied: values})
        scales, x_ranges = [], []
        for k, pr in enumerate(presets):
            y_end = np.asarray(res.final_state[k])
            if not np.all(np.isfinite(y_end)):  # a diverged point: no orbit to draw
                scales.append(np.ones(2))
                x_ranges.append([float("nan"), float("nan")])
                continue
            orbit = gearjax.simulate(pr.params, n_periods=4, y0=y_end, samples_per_period=64, model=model_of(pr))
            scales.append(np.maximum(np.ptp(np.asarray(orbit.ys)[:, [0, 17]], axis=0), 1e-12))
            x_ranges.append([float(np.min(orbit.ys[:, 0])), float(np.max(orbit.ys[:, 0]))])
        labels, _ = classify(batch, res, np.max(scales, axis=0), model_of(presets[0]))
        for k, pr in enumerate(presets):
            s = np.asarray(res.poincare[k : k + 1])
            scale = scales[k]
            found = labels[k]
            stated = pr.stated[0].motion if pr.stated else ""
            out[pr.name] = dict(figure=pr.figure, varied=pr.varied, value=pr.value, stated=stated, found=found,
                                agree=agrees(stated, found) if stated else None,
                                distinct=int(gearjax.distinct_points(s, scale=scale)[0]),
                                x_range=x_ranges[k])
    return out, time.perf_counter() - t


def summary(report) -> dict:
    """Stated regimes reproduced per figure: `name -> (reproduced, stated)`."""
    out = {}
    for name, b in report["bifurcation"].items():
        hits = 0
        for row in b["rows"]:
            if row["lo"] == row["hi"] and row["stated"] not in ("jump",):
                o = next((o for o in report["orbit"].values() if o["varied"] == b["varied"]
                          and o["value"] == row["lo"] and o["stated"] == row["stated"]
                          and o["figure"] in gearjax.preset(name).marks), None)
                ok = o["agree"] if o is not None else row["agree"] == 1.0
            else:
                ok = row["agree"] is not None and row["agree"] >= 0.8
            row["reproduced"] = bool(ok)
            hits += bool(ok)
        out[name] = (hits, len(b["rows"]))
    return out


def markdown(report) -> str:
    """One table per figure: the paper's statements beside what gearjax finds."""
    lines = []
    orbits = report["orbit"]
    for name, b in report["bifurcation"].items():
        hits, n = report["summary"][name]
        lines += [f"### {b['figure']} (`{name}`): {hits} of {n} reproduced", "",
                  "| the paper states | where | diagram (300 + 100 periods) | orbit preset (1000 + 128) | reproduced |",
                  "|---|---|---|---|---|"]
        ranges = "; ".join(f"({r['lo']:.6g}, {r['hi']:.6g}) [{r['n_points']} pts; {r['lo_end'] or 'end'} / "
                           f"{r['hi_end'] or 'end'}]" for r in b.get("ranges", []) if r["n_points"] >= 3)
        lines[-2:-2] = [f"gearjax ranges, stable period-1 (3 points or more): {ranges or 'none'}", ""]
        for row in b["rows"]:
            v = b["varied"]
            where = f"{v} = {row['lo']:g}" if row["lo"] == row["hi"] else f"{v} in ({row['lo']:g}, {row['hi']:g})"
            if row["stated"] in ("jump", "decreasing", "wider"):
                found = "yes" if row["agree"] else "no"
            elif row["lo"] == row["hi"]:
                found = ", ".join(row["found"])
            else:
                k = sum(row["found"].values())
                found = ", ".join(f"{c} {100 * m / k:.0f}%" for c, m in sorted(row["found"].items(),
                                                                              key=lambda cm: -cm[1]))
            o = next((o for o in orbits.values() if o["varied"] == v and o["value"] == row["lo"] == row["hi"]
                      and o["stated"] == row["stated"] and o["figure"] in gearjax.preset(name).marks), None)
            lines.append(f"| {row['text']} | {where} | {found} | {o['found'] if o else ''} | "
                         f"{'yes' if row.get('reproduced') else 'no'} |")
        lines.append("")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--points", type=int, default=300)
    ap.add_argument("--orbit-transient", type=int, default=1000)
    ap.add_argument("--quick", action="store_true", help="short transients (a smoke run, not for the doc)")
    ap.add_argument("--calibration", metavar="F,W,R",
                    help="run the presets under gearjax.Calibration(speed_factor=F, omega=W, te_ratio=R)")
    ap.add_argument("--model", help="add the paper's printed equations to every preset's model: 'paper' (all), "
                    "or one of gearjax.PAPER_VARIANTS ('paper-sign', 'paper-damping', 'paper-harmonics'), or several "
                    "joined by '+'")
    ap.add_argument("--no-ranges", action="store_true",
                    help="skip the located stable ranges (the scores do not use them; they take most of the time)")
    ap.add_argument("-o", "--output", help="JSON output (default results/reproduction_literal.json, or "
                    "reproduction_calibrated.json with --calibration)")
    args = ap.parse_args(argv)
    global CALIBRATION, VARIANT, NO_RANGES
    NO_RANGES = args.no_ranges
    if args.model:
        VARIANT = args.model
        gearjax._model.check_model(f"full+{VARIANT}")
    if args.calibration:
        f, w, r = (float(v) for v in args.calibration.split(","))
        CALIBRATION = gearjax.Calibration(speed_factor=f, omega=w, te_ratio=r)
    if args.output is None:
        stem = "reproduction_calibrated" if args.calibration else "reproduction_literal"
        args.output = str(RESULTS / (stem + (f"_{VARIANT}" if VARIANT else "") + ".json"))
    report = {"bifurcation": {}, "orbit": {}}
    for name in BIFURCATION_PRESETS:
        r = run_bifurcation(name, args.points, args.quick, report["bifurcation"])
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
    report["summary"] = summary(report)
    total = [0, 0]
    print("\nscore (a range counts at >= 80% of its points; a point by its orbit preset where there is one)")
    for name, (hits, n) in report["summary"].items():
        print(f"  {name:<6} {hits}/{n}")
        total[0] += hits
        total[1] += n
    print(f"  all    {total[0]}/{total[1]}")
    Path(args.output).write_text(json.dumps(report, indent=1))
    Path(args.output).with_suffix(".md").write_text(markdown(report))
    print(f"\nwrote {args.output}")


if __name__ == "__main__":
    main()
