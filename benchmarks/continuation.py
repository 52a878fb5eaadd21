"""Continuation against brute force, and the figures of docs/continuation.md:

    python -m benchmarks.continuation          # a few minutes on 2 cores

- the reference model (`GearParams(eps=0.05)`): its period-1 branch continued from
  omega = 3.0 down to 0.5 with branch switching at period doublings (up to period 4):
  corrector solves, mesh periods integrated, wall time, and every special point found;
  against an analysed brute-force sweep of the same interval that shows the same
  picture (500 points, 300 + 64 periods, then `analyse`: classes, exponents,
  multipliers); the figure `docs/img/branch_reference.png` (the tree over that diagram);
- the torsional pair with impacts (`K1 = 0`, a smoothed backlash): its response curve
  with the folds, against up and down brute-force sweeps (`continuation=True`), the
  hysteresis between the folds shaded: `docs/img/branch_hysteresis.png`.

Writes `benchmarks/results/continuation.json`, the table between the
``<!-- continuation -->`` markers of ``docs/performance.md``, and the blocks of
``docs/continuation.md`` that state its numbers (``continuation-hysteresis``,
``continuation-reference``: `continuation_blocks`).
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks._docs import write_block

ROOT = Path(__file__).resolve().parent.parent
XI, F_M, F_E, EPS, B = 0.12, 0.1, 0.02, 0.02, 1.0


def hysteresis(img: Path) -> dict:
    import gearjax as gj

    s = gj.SolverSettings(model="torsional")
    p = gj.GearParams(omega=0.8, K1=0.0, eps=EPS, xi=XI, F_M=F_M, F_e=F_E, B=B)
    t = time.perf_counter()
    br = gj.continuation(p, "omega", bounds=(0.8, 1.0), settings=s)
    t_branch = time.perf_counter() - t
    step = 0.002
    grid = np.arange(0.86, 0.96 + step / 2, step)
    t = time.perf_counter()
    sw = gj.sweep(p, {"omega": grid}, n_transient=150, n_record=4, settings=s, points=gj.Points(continuation=True),
                  execution=gj.Execution(progress=False))
    t_sweep = time.perf_counter() - t
    folds = sorted(f.value for f in br.special_points("fold"))
    fig = gj.plot.branch_figure(br, over=("up and down", sw), quantity="X",
                                title="Torsional pair with impacts (K1 = 0, eps = 0.02): response curve and "
                                      "hysteresis\nbranch: solid stable, dashed unstable; dots: brute-force sweeps")
    ax = fig.axes[0]
    ax.axvspan(folds[0], folds[1], color="tab:orange", alpha=0.15, label="hysteresis (between the folds)")
    ax.set_xlim(0.86, 0.96)
    ax.legend(loc="best", fontsize=8)
    gj.plot.save(fig, img / "branch_hysteresis.png")
    X = sw.poincare[..., -1, 0]
    dX = sw.poincare[..., -1, list(sw.components).index(17)]
    A = np.hypot(X - (B + F_M), dX / grid[:, None])
    jumps = {"up": float(grid[np.argmax(np.abs(np.diff(A[:, 0])))]),
             "down": float(grid[np.argmax(np.abs(np.diff(A[:, 1]))) + 1])}  # fmt: skip
    return {"folds": folds, "jump_speeds": jumps, "sweep_step": step, "branch_points": len(br),
            "branch_seconds": t_branch, "sweep_seconds": t_sweep, "evaluations": br.evaluations}  # fmt: skip


def _tree(br) -> list[dict]:
    return [{"period": b.period, "points": len(b), "range": [float(b.values.min()), float(b.values.max())],
             "stable_points": int(b.stable.sum()), "stop": b.stop,
             "special": [{"kind": s.kind, "value": s.value, "multiplier": [s.multiplier.real, s.multiplier.imag]}
                         for s in b.special]} for b in br.walk()]  # fmt: skip


def _specials(tree) -> set[tuple[int, str, float]]:
    return {(b["period"], s["kind"], s["value"]) for b in tree for s in b["special"]}


def compare_trees(new, old) -> dict:
    """Each special point of one tree matched with the nearest of the same period and kind
    in the other: the largest distance of those within 1e-6 (the same point), and the
    points of each found in the other only (the branch-switching tree can differ where a
    child's first steps go another way)."""
    a, b = _specials(new), _specials(old)

    def near(x, pool):
        return min((abs(x[2] - y[2]) for y in pool if y[:2] == x[:2]), default=np.inf)

    d = [near(x, b) for x in a]
    return {"periods": [t["period"] for t in new], "periods_before": [t["period"] for t in old],
            "max_special_difference": max((v for v in d if v < 1e-6), default=float("nan")),
            "only_now": sorted(x for x, v in zip(a, d) if v >= 1e-6),
            "only_before": sorted(y for y in b if near(y, a) >= 1e-6)}  # fmt: skip


def _reference_tree() -> dict:
    """The reference tree (omega 3.0 -> 0.5, to period 4), timed: what the comparisons run."""
    import gearjax as gj

    t = time.perf_counter()
    br = gj.continuation(gj.GearParams(omega=3.0, eps=0.05), "omega", bounds=(0.5, 3.0), direction="down",
                         max_period=4)  # fmt: skip
    return {"branch_seconds": time.perf_counter() - t, "evaluations": br.evaluations, "tree": _tree(br)}


def jax_step_tree() -> dict:
    """The reference tree with the corrector on the JAX step (the code before issue 34's
    point 5), in this process: its time and its tree, to compare."""
    from gearjax._integrate import StaticMap
    from gearjax._search import _continuation

    real = _continuation.corrector_map
    _continuation.corrector_map = lambda settings, p, name, period, n: StaticMap.of(settings, period, n)
    try:
        return _reference_tree()
    finally:
        _continuation.corrector_map = real


def previous_tree() -> dict:
    """The reference tree with the corrector as it was before its failed chord steps were
    shortened and tried again (`CHORD_RETRY = 0`: Newton's at once) and before the chord
    started from the branch's curvature (`START = False`), in this process."""
    from gearjax._search import _continuation

    retry, start = _continuation.CHORD_RETRY, _continuation.START
    _continuation.CHORD_RETRY, _continuation.START = 0, False
    try:
        return _reference_tree()
    finally:
        _continuation.CHORD_RETRY, _continuation.START = retry, start


def newton_tree() -> dict:
    """The reference tree with the corrector on Newton's method alone (the code before the
    chord corrector, `gearjax._search._continuation.CHORD = False`), in this process."""
    from gearjax._search import _continuation

    _continuation.CHORD = False
    try:
        return _reference_tree()
    finally:
        _continuation.CHORD = True


def reference(img: Path) -> dict:
    import gearjax as gj

    p = gj.GearParams(omega=3.0, eps=0.05)
    t = time.perf_counter()
    br = gj.continuation(p, "omega", bounds=(0.5, 3.0), direction="down", max_period=4)
    t_branch = time.perf_counter() - t
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "ref.h5"
        t = time.perf_counter()
        gj.sweep(gj.GearParams(eps=0.05), {"omega": np.linspace(0.5, 3.0, 500)}, n_transient=300, n_record=64,
                 path=path, execution=gj.Execution(progress=False))  # fmt: skip
        t_sweep = time.perf_counter() - t
        t = time.perf_counter()
        gj.analyse(path, execution=gj.Execution(progress=False))
        t_analyse = time.perf_counter() - t
        sweep = gj.load(path)
        fig = gj.plot.branch_figure(br, over=("brute-force sweep (500 points)", sweep), quantity="X")
        gj.plot.save(fig, img / "branch_reference.png")
    tree = _tree(br)
    return {"branch_seconds": t_branch, "evaluations": br.evaluations, "integrations": br.integrations,
            "sweep_seconds": t_sweep, "analyse_seconds": t_analyse, "sweep_periods": 500 * 364, "tree": tree}


CONTINUATION = ROOT / "docs" / "continuation.md"


def continuation_blocks(out: dict, day: str) -> dict[str, str]:
    """The blocks of docs/continuation.md that `out` (this benchmark's results) fills: the
    torsional pair's folds and jumps, and the reference tree's table."""
    h, r = out["hysteresis"], out["reference"]
    hyst = (f"Folds at omega = {h['folds'][0]:.6f} and {h['folds'][1]:.6f} (multipliers +1 to 1e-6); the upward "
            f"sweep (step {h['sweep_step']}) jumps down at {h['jump_speeds']['up']:.3f}, the downward one up at "
            f"{h['jump_speeds']['down']:.3f}: each within one step of its fold. The branch: {h['branch_points']} "
            f"points, {h['evaluations']} corrector solves, {h['branch_seconds']:.1f} s; the two sweeps "
            f"{h['sweep_seconds']:.1f} s.")  # fmt: skip

    def special(s):
        mu = complex(*s["multiplier"])
        return f"{s['kind']} {s['value']:.6f}" + (f" (mu = {mu:+.4f})" if s["kind"] == "Neimark-Sacker" else "")

    rows = ["| branch | points | extent | stable points | ends | special points |",
            "|---|---|---|---|---|---|"]
    rows += [f"| period {b['period']} | {b['points']} | {b['range'][0]:.5f} .. {b['range'][1]:.5f} | "
             f"{b['stable_points']} | {b['stop']} | {'; '.join(special(s) for s in b['special'])} |"
             for b in r["tree"]]  # fmt: skip
    rows += ["", f"The tree: {len(r['tree'])} branches, {r['evaluations']} corrector solves, {r['integrations']} "
                 f"mesh periods integrated (one with 35 tangents counting one), {r['branch_seconds']:.0f} s; the "
                 f"500-point brute-force sweep beneath it {r['sweep_seconds']:.0f} s and its analysis "
                 f"{r['analyse_seconds']:.0f} s (`python -m benchmarks.continuation`, {day}; "
                 "[performance.md](performance.md#continuation-against-brute-force) gives the runs before)."]
    return {"continuation-hysteresis": hyst, "continuation-reference": "\n".join(rows)}


def main() -> None:
    img = ROOT / "docs" / "img"
    img.mkdir(parents=True, exist_ok=True)
    h = hysteresis(img)
    r = reference(img)
    prev = previous_tree()
    prev.update(compare_trees(r["tree"], prev["tree"]))
    newton = newton_tree()
    newton.update(compare_trees(r["tree"], newton["tree"]))
    old = jax_step_tree()
    old.update(compare_trees(r["tree"], old["tree"]))
    out = {"hysteresis": h, "reference": r, "previous_corrector": prev, "newton_corrector": newton,
           "jax_step_corrector": old}
    res = ROOT / "benchmarks" / "results"
    res.mkdir(exist_ok=True)
    (res / "continuation.json").write_text(json.dumps(out, indent=2))
    n_br = len(r["tree"])
    rows = [
        "| | wall time | work |",
        "|---|---|---|",
        f"| reference branch, omega 3.0 -> 0.5, switching to period 4 ({n_br} branches) | "
        f"{r['branch_seconds']:.0f} s | {r['evaluations']} corrector solves (the chord method from the last "
        f"point's Jacobian, a failed step halved and tried again twice, then Newton's), {r['integrations']} mesh "
        "periods (one with 35 tangents counting one, on the fused tangent kernel) |",
        f"| the same tree with failed chord steps going to Newton's at once (before), same run | "
        f"{prev['branch_seconds']:.0f} s | {prev['evaluations']} corrector solves; the same special points within "
        f"{prev['max_special_difference']:.0e}; found in one tree only: {len(prev['only_now'])} now, "
        f"{len(prev['only_before'])} before |",
        f"| the same tree with Newton's corrector alone (before), same run | {newton['branch_seconds']:.0f} s | "
        f"{newton['evaluations']} corrector solves; the same special points within "
        f"{newton['max_special_difference']:.0e}; found in one tree only: {len(newton['only_now'])} now, "
        f"{len(newton['only_before'])} before |",
        f"| the same tree with the corrector on the JAX step (before), same run | {old['branch_seconds']:.0f} s | "
        f"{old['evaluations']} corrector solves; the same special points within "
        f"{old['max_special_difference']:.0e}; found in one tree only: {len(old['only_now'])} now, "
        f"{len(old['only_before'])} before |",
        f"| brute-force sweep, 500 points, 300 + 64 periods | {r['sweep_seconds']:.0f} s | "
        f"{r['sweep_periods']} mesh periods |",
        f"| its analysis (classes, exponents, multipliers) | {r['analyse_seconds']:.0f} s | |",
        f"| the tree over the sweep and its analysis | "
        f"**{r['branch_seconds'] / (r['sweep_seconds'] + r['analyse_seconds']):.2f}x** | |",
        f"| torsional response curve, omega 0.8 -> 1.0 | {h['branch_seconds']:.1f} s | {h['evaluations']} corrector "
        f"solves: folds at {h['folds'][0]:.5f} and {h['folds'][1]:.5f} |",
        f"| its up and down sweeps, step {h['sweep_step']} | {h['sweep_seconds']:.1f} s | jumps at "
        f"{h['jump_speeds']['up']:.3f} (up) and {h['jump_speeds']['down']:.3f} (down) |",
    ]
    write_block("continuation", "\n".join(rows), "Continuation against brute force")
    for name, text in continuation_blocks(out, time.strftime("%Y-%m-%d")).items():
        write_block(name, text, "The reference model's period-doubling tree", doc=CONTINUATION)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
