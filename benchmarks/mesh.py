"""What the mesh measures cost: the reference diagram (2,000 points, 300 + 100 periods)
swept with and without them (`sweep(..., output=Output(measures=True/False))`), alternating in one
process with warm caches, and the first compile of the `observe` kernel.

    python -m benchmarks.mesh [--repeats 3] [--no-docs]

Writes its table between the ``<!-- mesh -->`` markers of ``docs/performance.md`` and
the raw numbers to ``benchmarks/results/mesh.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks._docs import write_block

ROOT = Path(__file__).resolve().parent.parent

# The observe kernel compiled by numba from nothing (its own kernel folder), in a new
# process: what the first sweep on a machine pays for the measures.
COMPILE = """
import time, jax
import gearjax
from gearjax import _kernel
from gearjax._integrate import kernel_layout
lay = kernel_layout(gearjax.GearParams(), "float64")
t = time.perf_counter()
_kernel.check(_kernel.Spec(lay, observe=True))
print("COMPILE", time.perf_counter() - t)
"""


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-docs", action="store_true")
    args = ap.parse_args(argv)
    import gearjax

    # `gearjax sweep`'s default run: the reference diagram (the paper's Fig. 9 preset)
    ref = gearjax.preset("reference")
    params, vary, n_tr, n_rec = ref.params, ref.vary, ref.n_transient, ref.n_record

    def run(measures):
        t = time.perf_counter()
        r = gearjax.sweep(params, vary, n_transient=n_tr, n_record=n_rec, output=gearjax.Output(measures=measures),
                          execution=gearjax.Execution(progress=False))
        return time.perf_counter() - t, r

    run(True)
    run(False)  # compile both
    plain, observed = [], []
    for _ in range(args.repeats):
        plain.append(run(False)[0])
        t, r = run(True)
        observed.append(t)
    mesh = r.mesh
    with tempfile.TemporaryDirectory() as d:
        env = {**os.environ, "GEARJAX_KERNEL_DIR": d}
        out = subprocess.run([sys.executable, "-c", COMPILE], capture_output=True, text=True, env=env, cwd=ROOT)
        compile_s = float(next(x for x in out.stdout.splitlines() if x.startswith("COMPILE")).split()[1])
    res = dict(points=len(r.status), n_transient=n_tr, n_record=n_rec, plain_s=plain, measures_s=observed,
               ratio=min(observed) / min(plain), observe_kernel_compile_s=compile_s,
               regimes={str(k): int(np.sum(mesh["contact_regime"] == k)) for k in (-1, 0, 1, 2)},
               dynamic_factor_max=float(np.nanmax(mesh["dynamic_factor"])))
    out = ROOT / "benchmarks" / "results" / "mesh.json"
    out.write_text(json.dumps(res, indent=1) + "\n")
    print(json.dumps(res, indent=1))
    if not args.no_docs:
        table = "\n".join([
            "| reference diagram, 2,000 points, 300 + 100 periods | best of runs | |",
            "|---|---|---|",
            f"| samples only (`Output(measures=False)`) | {min(plain):.1f} s | |",
            f"| with the mesh measures (default) | {min(observed):.1f} s | **{res['ratio']:.2f}x** |",
            f"| first compile of the `observe` kernel (once per machine) | {compile_s:.0f} s | |",
        ])
        write_block("mesh", table, "The mesh measures' cost")


if __name__ == "__main__":
    main()
