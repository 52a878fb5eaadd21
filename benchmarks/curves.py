"""Two parameters and many attractors: bifurcation curves (`gearjax.bifurcation_curve`)
and attractors continued across a parameter (`gearjax.attractor_continuation`), what
they find and what they cost.

    python -m benchmarks.curves            # about five minutes on 2 cores
    python -m benchmarks.curves --no-docs  # the numbers only

- the torsional pair with impacts (`K1 = 0`, eps = 0.02): its two folds in omega at
  F_e = 0.02 continued in F_e, down to the cusp where they meet
  (`docs/img/curve_cusp.png`);
- the reference point (eps = 0.05): the period doubling of its period-1 branch continued
  over the plane (omega, F_e) in [1.1, 2.6] x [0.1, 0.9], drawn over the analysed class map
  of that box (40 x 20 points, 300 + 100 periods) with the Neimark-Sacker curve of the same
  branch (`docs/img/curve_map.png`); beside it, in the same process, `gearjax.boundary`
  traced over the same box (the margin's curve, which follows the same period doubling);
- the attractors of Fig. 9's parameters followed over omega in [1.80, 1.92] (25 values,
  200 starts each in the basin image's slice, 500 + 64 periods), and of the torsional pair across its coexistence
  window (`docs/img/attractor_continuation.png`, `docs/img/attractor_window.png`), beside
  `attractors` at one value (the cost of a value without seeds or matching).

Writes `benchmarks/results/curves.json` and the table between the `<!-- curves -->`
markers of `docs/performance.md` (with `--no-docs`, neither).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from benchmarks._docs import write_block

ROOT = Path(__file__).resolve().parent.parent

#: (full, quick): the class map's points, its periods, the curves' most points.
SIZES = {"map": ((40, 20), (6, 4)), "periods": ((300, 100), (40, 16)), "max_points": (200, 6)}


def make(img: Path, quick: bool = False, work: Path | None = None) -> dict:
    """Trace the curves, draw the figures to `img`; **returns** what they show and cost."""
    import tempfile

    import gearjax as gj
    import gearjax.plot as gplot

    k = 1 if quick else 0
    ex = gj.Execution(progress=False)
    out: dict = {}
    tmp = tempfile.TemporaryDirectory() if work is None else None
    work = Path(tmp.name) if work is None else work

    def timed(label, f):
        t = time.perf_counter()
        r = f()
        out.setdefault("seconds", {})[label] = time.perf_counter() - t
        return r

    # The torsional pair: two folds joined by a cusp.
    s = gj.SolverSettings(model="torsional")
    p = gj.GearParams(omega=0.8, K1=0.0, eps=0.02, xi=0.12, F_M=0.1, F_e=0.02, B=1.0)
    br = timed("torsional branch", lambda: gj.continuation(p, "omega", bounds=(0.8, 1.0), settings=s))
    fold = br.special_points("fold")[0]
    cusp_curve = timed("fold curve", lambda: gj.bifurcation_curve(br, fold, "F_e", bounds=((0.7, 1.1), (0.0, 0.03)),
                                                                   max_points=SIZES["max_points"][k]))  # fmt: skip
    gplot.save(gplot.curve_figure(cusp_curve, title="The torsional pair's folds (F_e = 0.02) continued in F_e: "
                                  "they meet in a cusp"), img / "curve_cusp.png")  # fmt: skip
    out["fold"] = _summary(cusp_curve)

    # The reference point: the period doubling and the Neimark-Sacker point of its period-1 branch.
    ref = gj.GearParams(omega=2.0, eps=0.05, F_e=0.6)
    box = ((1.1, 2.6), (0.1, 0.9))
    rb = timed("reference branch", lambda: gj.continuation(ref, "omega", bounds=(1.1, 2.0), direction="down",
                                                           switch=False))  # fmt: skip
    pd = rb.special_points("period-doubling")[0]
    ns = rb.special_points("Neimark-Sacker")[0]
    pd_curve = timed("period-doubling curve", lambda: gj.bifurcation_curve(rb, pd, "F_e", bounds=box,
                                                                          max_points=SIZES["max_points"][k]))
    ns_curve = timed("Neimark-Sacker curve", lambda: gj.bifurcation_curve(rb, ns, "F_e", bounds=(box[0], (0.3, 0.9)),
                                                                         max_points=SIZES["max_points"][k]))
    edge = timed("boundary", lambda: gj.boundary(ref.replace(omega=1.6), ("omega", "F_e"), bounds=box,
                                                 max_points=SIZES["max_points"][k]))  # fmt: skip
    out["period-doubling"], out["Neimark-Sacker"] = _summary(pd_curve), _summary(ns_curve)
    out["boundary"] = {"points": len(edge.points), "evaluations": edge.evaluations, "stop": edge.stop,
                       "ends": [list(map(float, edge.points[0])), list(map(float, edge.points[-1]))]}
    # the class map under them
    (nx, ny), (n_tr, n_rec) = SIZES["map"][k], SIZES["periods"][k]
    omegas, amps = np.linspace(*box[0], nx), np.linspace(*box[1], ny)
    path = work / "curve_map.h5"
    grid = timed("map sweep", lambda: gj.sweep(gj.GearParams(eps=0.05), {"omega": omegas, "F_e": amps},
                                               n_transient=n_tr, n_record=n_rec, path=path, execution=ex))
    analysis = timed("map analysis", lambda: gj.analyse(path, execution=ex))
    motion = analysis.first("motion").reshape(grid.grid_shape)
    period = analysis.first("motion_period").reshape(grid.grid_shape)
    fig = gplot.class_map_figure(omegas, amps, motion, period, xname="omega", yname="F_e",
                                 title="Period-doubling and Neimark-Sacker curves of the reference branch",
                                 boundaries=(pd_curve, ns_curve))  # fmt: skip
    gplot.save(fig, img / "curve_map.png")

    # Attractors continued: the torsional pair's window, and Fig. 9's neighbourhood.
    n_st = (200, 16)[k]
    window = np.round(np.arange(0.9, 0.93001, (0.0025, 0.01)[k]), 6)
    tw = timed("window", lambda: gj.attractor_continuation(p.replace(omega=0.9), "omega", window, n_starts=n_st,
                                                           n_transient=150, n_record=16, settings=s))  # fmt: skip
    gplot.save(gplot.attractor_continuation_figure(tw, title="The torsional pair's coexistence window: two "
                                                   "period-1 orbits"), img / "attractor_window.png")  # fmt: skip
    p9 = gj.preset("fig9").params
    w9 = np.round(np.linspace(1.8, 1.92, (25, 4)[k]), 6)
    n_tr, n_rec = (500, 64) if not quick else (40, 16)
    box9 = {"X": (0.5, 1.7), "dX": (-1.0, 1.0)}  # the basin image's slice (docs/analysis.md)
    a9 = timed("fig9", lambda: gj.attractor_continuation(p9.replace(omega=1.86), "omega", w9, n_starts=n_st,
                                                         bounds=box9, n_transient=n_tr, n_record=n_rec, execution=ex))
    one = timed("attractors at one value", lambda: gj.attractors(p9.replace(omega=1.86), n_starts=n_st, bounds=box9,
                                                                  n_transient=n_tr, n_record=n_rec, execution=ex))
    gplot.save(gplot.attractor_continuation_figure(a9, title="Fig. 9's parameters: attractors followed over omega"),
               img / "attractor_continuation.png")  # fmt: skip
    out["window"] = {"values": len(window), "ids": tw.n_ids, "events": [e.describe() for e in tw.events],
                     "seconds": tw.seconds}
    out["fig9"] = {"values": len(w9), "ids": a9.n_ids, "events": [e.describe() for e in a9.events],
                   "seconds": a9.seconds, "attractors_one_value": out["seconds"]["attractors at one value"],
                   "one_value_count": len(one), "describe": a9.describe()}
    if tmp is not None:
        tmp.cleanup()
    return out


def _summary(c) -> dict:
    return {"points": len(c), "evaluations": c.evaluations, "seconds": c.seconds, "stop": c.stop,
            "seconds_per_point": c.seconds / len(c), "model": c.model,
            "special": [(s.kind, [float(v) for v in s.values]) for s in c.special]}  # fmt: skip


def table(out: dict) -> str:
    rows = ["| curve | model | points | corrector solves | time | per point | stops |", "|---|---|---|---|---|---|---|"]
    for kind in ("fold", "period-doubling", "Neimark-Sacker"):
        r = out[kind]
        rows.append(f"| {kind} | {r['model']} | {r['points']} | {r['evaluations']} | {r['seconds']:.1f} s | "
                    f"{r['seconds_per_point']:.2f} s | {r['stop']} |")  # fmt: skip
    b = out["boundary"]
    t = out["seconds"]["boundary"]
    rows.append(f"| `boundary` (margin = 0), same box | full | {b['points']} | {b['evaluations']} | {t:.1f} s | "
                f"{t / b['points']:.2f} s | {b['stop']} |")  # fmt: skip
    lines = ["\n".join(rows), ""]
    for kind in ("fold", "period-doubling", "Neimark-Sacker"):
        sp = "; ".join(f"{k} at ({v[0]:.6f}, {v[1]:.6f})" for k, v in out[kind]["special"]) or "none"
        lines.append(f"- {kind} curve: {sp}.")
    e = out["boundary"]["ends"]
    lines.append(f"- `boundary`'s ends: ({e[0][0]:.6f}, {e[0][1]:.6f}) and ({e[1][0]:.6f}, {e[1][1]:.6f}).")
    w, f9 = out["window"], out["fig9"]
    lines += ["", "| attractors followed | values | ids | time | per value | `attractors` at one value |",
              "|---|---|---|---|---|---|",
              f"| torsional window (200 starts, 150 + 16 periods) | {w['values']} | {w['ids']} | "
              f"{w['seconds']:.1f} s | {w['seconds'] / w['values']:.2f} s | |",
              f"| Fig. 9, omega 1.80-1.92 (200 starts in X 0.5-1.7, X' -1-1; 500 + 64 periods) | {f9['values']} | "
              f"{f9['ids']} | "
              f"{f9['seconds']:.1f} s | {f9['seconds'] / f9['values']:.2f} s | {f9['attractors_one_value']:.2f} s |",
              "", f"- torsional window: {'; '.join(w['events'])}.", f"- Fig. 9: {'; '.join(f9['events']) or 'none'}."]
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--no-docs", action="store_true")
    a = ap.parse_args(argv)
    img = ROOT / "docs" / "img"
    if a.no_docs:
        import tempfile

        img = Path(tempfile.mkdtemp())
    t = time.perf_counter()
    out = make(img)
    out["total_seconds"] = time.perf_counter() - t
    text = table(out)
    print(text)
    if not a.no_docs:
        (ROOT / "benchmarks" / "results" / "curves.json").write_text(json.dumps(out, indent=2) + "\n")
        write_block("curves", text, "Bifurcation curves")


if __name__ == "__main__":
    main()
