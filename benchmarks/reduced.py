"""Reduced models at kernel speed (issue 34, point 4): the same lanes swept under every
model, by the fused kernel generated for the model (the default now) and by the JAX step
(what reductions ran before), with `poincare_batch` of the same lanes beside them.

    python -m benchmarks.reduced [--repeats 3] [--points 3] [--starts 32] [--no-docs]

The lanes: `--points` values of omega around the reference point, `--starts` initial
conditions each, 300 + 16 mesh periods (the case of the issue: 3 x 32 x 316). Every
program is compiled first; the times are the best of `--repeats`, each model's runs
alternating, in one process. Writes the table between the ``<!-- reduced -->``
markers of ``docs/performance.md`` and ``benchmarks/results/reduced.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from benchmarks._docs import write_block

ROOT = Path(__file__).resolve().parent.parent
MODELS = ("full", "bending-torsion", "torsional", "full+paper-damping", "torsional+paper-sign")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--points", type=int, default=3)
    ap.add_argument("--starts", type=int, default=32)
    ap.add_argument("--no-docs", action="store_true")
    args = ap.parse_args(argv)
    import jax
    import jax.numpy as jnp

    import gearjax
    from gearjax._analysis import sample_ics

    p = gearjax.GearParams(eps=0.05)
    omegas = np.linspace(1.8, 2.4, args.points)
    ics = sample_ics(p, args.starts, {"X": (0.5, 1.7), "dX": (-1, 1)})
    n_tr, n_rec = 300, 16
    lanes = p.replace(omega=jnp.asarray(np.repeat(omegas, args.starts)))
    y0 = jnp.asarray(np.tile(ics, (args.points, 1)))

    def timed(f):
        t = time.perf_counter()
        jax.block_until_ready(f())
        return time.perf_counter() - t

    def runs(model, kernel):
        s = gearjax.SolverSettings(model=model, kernel=kernel)
        kind = gearjax.resolve_kernel(s, lanes, observe=True)
        return {
            "sweep": lambda: gearjax.sweep(p, {"omega": omegas}, y0=ics, n_transient=n_tr, n_record=n_rec, settings=s,
                                           execution=gearjax.Execution(progress=False)).poincare,
            "poincare_batch": lambda: gearjax.poincare_batch(lanes, y0, n_tr, n_rec, s.replace(kernel=kind)).samples,
        }  # fmt: skip

    table = {m: {k: runs(m, k) for k in ("auto", "jax")} for m in MODELS}
    kinds = {m: gearjax.resolve_kernel(gearjax.SolverSettings(model=m), lanes, observe=True) for m in MODELS}
    for m in MODELS:  # compile everything first
        for k in table[m]:
            for f in table[m][k].values():
                f()
    best = {m: {k: {w: np.inf for w in table[m][k]} for k in table[m]} for m in MODELS}
    for _ in range(args.repeats):
        for m in MODELS:
            for k in table[m]:
                for w, f in table[m][k].items():
                    best[m][k][w] = min(best[m][k][w], timed(f))
    full = best["full"]["auto"]["sweep"]
    res = dict(points=args.points, starts=args.starts, n_transient=n_tr, n_record=n_rec, kernels=kinds, best_s=best,
               ratio_to_full={m: best[m]["auto"]["sweep"] / full for m in MODELS})  # fmt: skip
    out = ROOT / "benchmarks" / "results" / "reduced.json"
    out.write_text(json.dumps(res, indent=1) + "\n")
    print(json.dumps(res, indent=1))
    if not args.no_docs:
        rows = [f"| {args.points} points x {args.starts} starts x {n_tr + n_rec} periods, warm | step | `sweep` "
                "| `poincare_batch` | `sweep` on the JAX step (before) | now / full model's |",
                "|---|---|---|---|---|---|"]  # fmt: skip
        for m in MODELS:
            b = best[m]
            rows.append(f"| `{m}` | {kinds[m]} | {b['auto']['sweep']:.2f} s | {b['auto']['poincare_batch']:.2f} s "
                        f"| {b['jax']['sweep']:.2f} s | {res['ratio_to_full'][m]:.2f}x |")  # fmt: skip
        write_block("reduced", "\n".join(rows), "Reduced models and the paper's variants")


if __name__ == "__main__":
    main()
