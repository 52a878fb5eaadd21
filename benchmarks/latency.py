"""Time to first result: every public entry point, cold and warm, in fresh processes.

    python -m benchmarks.latency [--only NAME ...] [--no-docs] [--json PATH]

With `--only`, the named entry points are timed again and merged into the numbers of
the last run in the JSON file (the docs' table is rewritten once every entry is there).

For each entry point below, three numbers, each from a new Python process as a
notebook user would see them:

- **cold**: the first call (with the first use of a gearjax name, which loads JAX:
  `import gearjax` itself is lazy) with empty on-disk caches (a new `GEARJAX_CACHE_DIR`, so
  neither JAX's compilation cache nor the fused kernels' numba cache hold anything);
- **warm**: the first call in a second process that finds the caches the first left;
- **again**: the same call once more in that process, with new parameter values (what
  the call costs once compiled).

The import is timed in every process (the `import gearjax` column is the warm
process's). The work of each call is small (one orbit, 200 points, 50 periods): what
is measured is the time before the first answer. Writes its table between the
``<!-- latency -->`` markers of ``docs/performance.md`` and the raw numbers to
``benchmarks/results/latency.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

from benchmarks._docs import write_block

ROOT = Path(__file__).resolve().parent.parent

SETUP = """
import numpy as np
import jax
import gearjax as gj
P = gj.GearParams(omega=2.4, eps=0.05)
"""

# name -> (label in the table, the first call, the call again with new values).
ENTRIES = {
    "simulate": ("`simulate(GearParams(omega=2.0), n_periods=50)`",
                 "gj.simulate(gj.GearParams(omega=2.0), n_periods=50).poincare",
                 "gj.simulate(gj.GearParams(omega=2.1), n_periods=50).poincare"),
    "sweep": ("`sweep` of 200 points, 40 + 10 periods",
              "gj.sweep(gj.GearParams(), {'omega': np.linspace(1.0, 3.0, 200)}, n_transient=40, n_record=10,"
              " execution=gj.Execution(progress=False)).poincare",
              "gj.sweep(gj.GearParams(), {'omega': np.linspace(1.1, 3.1, 200)}, n_transient=40, n_record=10,"
              " execution=gj.Execution(progress=False)).poincare"),
    "periodic_orbit": ("`periodic_orbit(GearParams(omega=2.4, eps=0.05))`",
                       "gj.periodic_orbit(P).multipliers",
                       "gj.periodic_orbit(P.replace(omega=2.45)).multipliers"),
    "lyapunov": ("`lyapunov(..., n_transient=50, n_record=50)`",
                 "gj.lyapunov(P, n_transient=50, n_record=50)",
                 "gj.lyapunov(P.replace(omega=2.45), n_transient=50, n_record=50)"),
    "analyse_points": ("`analyse_points` of 8 points (classes, periods, exponents, multipliers)",
                       "_analyse(0)", "_analyse(1)"),
    "stability_margin": ("`stability_margin(params)`",
                         "gj.stability_margin(P)",
                         "gj.stability_margin(P.replace(omega=2.45))"),
    "grad_margin": ("`jax.grad(stability_margin)(params)`",
                    "jax.grad(gj.stability_margin)(P).omega",
                    "jax.grad(gj.stability_margin)(P.replace(omega=2.45)).omega"),
    "stable_range": ("`stable_range(..., \"omega\", bounds=(1, 3))`",
                     "gj.stable_range(P.replace(omega=2.0), 'omega', bounds=(1.0, 3.0)).lo",
                     "gj.stable_range(P.replace(omega=2.1), 'omega', bounds=(1.0, 3.0)).lo"),
    "boundary": ("`boundary(..., (\"omega\", \"F_e\"), bounds=((1.5, 1.7), (0.5, 0.7)))`"
                 " from omega 1.6, F_e 0.6, eps 0.05",
                 "gj.boundary(gj.GearParams(eps=0.05, omega=1.6, F_e=0.6), ('omega', 'F_e'),"
                 " bounds=((1.5, 1.7), (0.5, 0.7))).points",
                 "gj.boundary(gj.GearParams(eps=0.05, omega=1.6, F_e=0.62), ('omega', 'F_e'),"
                 " bounds=((1.5, 1.7), (0.5, 0.7))).points"),
    "mesh_measures": ("`mesh_measures(params, n_transient=50, n_record=20)`",
                      "gj.mesh_measures(P, n_transient=50, n_record=20).dynamic_factor",
                      "gj.mesh_measures(P.replace(omega=2.45), n_transient=50, n_record=20).dynamic_factor"),
    "continuation": ("`continuation(..., \"omega\", bounds=(2.3, 2.5), switch=False)`",
                     "gj.continuation(P, 'omega', bounds=(2.3, 2.5), switch=False).values",
                     "gj.continuation(P.replace(omega=2.45), 'omega', bounds=(2.35, 2.55), switch=False).values"),
    "attractors": ("`attractors(params, n_starts=64)`",
                   "gj.attractors(P, n_starts=64).fractions",
                   "gj.attractors(P.replace(omega=2.45), n_starts=64).fractions"),
    "optimize": ("`optimize` of 2 starts, 3 steps, over `xi`",
                 "gj.optimize(P, ('xi',), bounds=((0.05, 0.3),), starts=2, "
                 "options=gj.OptimizeOptions(n_iterations=3, verify=0, compare=False)).x",
                 "gj.optimize(P.replace(omega=2.45), ('xi',), bounds=((0.05, 0.3),), starts=2, "
                 "options=gj.OptimizeOptions(n_iterations=3, verify=0, compare=False)).x"),
    "run_up": ("`run_up(params, omega=(2.0, 2.8), n_periods=500)`",
               "gj.run_up(P, omega=(2.0, 2.8), n_periods=500).dte_rms",
               "gj.run_up(P.replace(xi=0.1), omega=(2.1, 2.9), n_periods=500).dte_rms"),
    "iso_dynamic_factor": ("`iso_dynamic_factor(preset(\"rated\").design, speed_rpm=...)` (200 speeds)",
                           "gj.iso_dynamic_factor(gj.preset('rated').design, speed_rpm=np.linspace(1e3, 3e4, 200)).kv",
                           "gj.iso_dynamic_factor(gj.GearDesign(torque=99.0), speed_rpm=np.linspace(1e3, 2e4, 9)).kv"),
    "natural_frequencies": ("`natural_frequencies(params)`",
                            "gj.natural_frequencies(P).omega",
                            "gj.natural_frequencies(P.replace(F_M=0.2)).omega"),
    "bifurcation_curve": ("`bifurcation_curve` of the torsional pair's fold, 8 points",
                          "gj.bifurcation_curve(_BR, _BR.special_points('fold')[0], 'F_e', "
                          "bounds=((0.7, 1.1), (0.015, 0.03)), max_points=8).values",
                          "gj.bifurcation_curve(_BR, _BR.special_points('fold')[1], 'F_e', "
                          "bounds=((0.7, 1.1), (0.015, 0.03)), max_points=8).values"),
    "harmonic_balance": ("`harmonic_balance(GearParams(omega=2.4, eps=0.05), n_harmonics=8)`",
                         "gj.harmonic_balance(P, n_harmonics=8).multipliers",
                         "gj.harmonic_balance(P.replace(omega=2.45), n_harmonics=8).multipliers"),
    "attractor_continuation": ("`attractor_continuation` over 3 values, 64 starts, 50 + 16 periods",
                               "gj.attractor_continuation(P, 'omega', [2.3, 2.4, 2.5], n_starts=64, n_transient=50,"
                               " n_record=16).fractions",
                               "gj.attractor_continuation(P, 'omega', [2.2, 2.3], n_starts=64, n_transient=50,"
                               " n_record=16).fractions"),
}

# Run before the clock starts: the inputs of `analyse_points` (two sweeps of 8 points,
# 100 + 64 periods), so that what is timed is the analysis alone.
HELPERS = """
_inputs = []
for _omegas in (np.linspace(1.0, 3.0, 8), np.linspace(1.1, 3.1, 8)):
    _pts = gj.GearParams(eps=0.05).replace(omega=_omegas)
    _s, _y, _st = gj.poincare_batch(_pts, np.zeros((8, 34)), 100, 64, gj.SolverSettings())
    _inputs.append((_pts, np.asarray(_s), np.asarray(_y), np.asarray(_st)))

def _analyse(i):
    return gj.analyse_points(*_inputs[i], settings=gj.SolverSettings())["motion"]
"""

# The branch whose folds `bifurcation_curve` continues (before the clock starts).
CURVE_HELPERS = """
_BR = gj.continuation(gj.GearParams(omega=0.8, K1=0.0, eps=0.02, xi=0.12, F_M=0.1, F_e=0.02), "omega",
                      bounds=(0.8, 1.0), settings=gj.SolverSettings(model="torsional"))
"""


# `import gearjax` is lazy: the setup's first name loads JAX and the numerics, and that
# load counts in the first call's time (the time from `import gearjax` to the answer);
# `analyse_points`'s input sweeps (its helpers) are run before the clock starts again.
DRIVER = """
import json, sys, time
t0 = time.perf_counter()
import gearjax
t_import = time.perf_counter() - t0
t = time.perf_counter()
{setup}
t_load = time.perf_counter() - t
{helpers}
def _ready(x):
    jax.block_until_ready(x)
    return x

t = time.perf_counter(); _ready({first}); t_first = time.perf_counter() - t + t_load
t = time.perf_counter(); _ready({again}); t_again = time.perf_counter() - t
print("LATENCY " + json.dumps(dict(import_s=t_import, load_s=t_load, first_s=t_first, again_s=t_again)))
"""


def run_one(name: str, cache: Path, timeout: float) -> dict:
    label, first, again = ENTRIES[name]
    helpers = {"analyse_points": HELPERS, "bifurcation_curve": CURVE_HELPERS}.get(name, "")
    src = DRIVER.format(setup=SETUP, helpers=helpers, first=first, again=again)
    env = {**os.environ, "GEARJAX_CACHE_DIR": str(cache), "XDG_CACHE_HOME": str(cache / "xdg")}
    # As a user's Python does, bytecode is written (the cold process compiles gearjax's
    # modules to it, the warm one reads it): a sandbox's PYTHONDONTWRITEBYTECODE would
    # make every process compile them again (0.2 s).
    for k in ("GEARJAX_KERNEL_DIR", "JAX_COMPILATION_CACHE_DIR", "GEARJAX_NO_CACHE", "PYTHONDONTWRITEBYTECODE"):
        env.pop(k, None)
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(src)], capture_output=True, text=True, env=env,
                         cwd=ROOT, timeout=timeout)  # fmt: skip
    for line in out.stdout.splitlines():
        if line.startswith("LATENCY "):
            return json.loads(line[len("LATENCY "):])
    raise RuntimeError(f"{name} failed:\n{out.stderr[-3000:]}")


def import_time(cache: Path) -> float:
    env = {**os.environ, "GEARJAX_CACHE_DIR": str(cache)}
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    src = "import time; t = time.perf_counter(); import gearjax; print(time.perf_counter() - t)"
    return float(subprocess.run([sys.executable, "-c", src], capture_output=True, text=True, env=env,
                                check=True).stdout.split()[-1])  # fmt: skip


def table(rows: dict, imports: dict) -> str:
    lines = ["| call | cold | warm | again, new values |", "|---|---|---|---|",
             f"| `import gearjax` (lazy) | {imports['cold']:.2f} s | {imports['warm']:.2f} s | |"]  # fmt: skip
    loads = [r for r in rows.values() if "load_s" in r["cold"]]
    if loads:  # the first name loads JAX and gearjax's numerics; counted in every row below
        lines.append(f"| its first name (loads JAX; part of every row below) | {loads[0]['cold']['load_s']:.1f} s | "
                     f"{loads[0]['warm']['load_s']:.1f} s | |")
    for name, r in rows.items():
        lines.append(f"| {ENTRIES[name][0]} | {r['cold']['first_s']:.1f} s | {r['warm']['first_s']:.1f} s | "
                     f"{r['warm']['again_s']:.2f} s |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", nargs="*", choices=list(ENTRIES), help="time only these entry points")
    ap.add_argument("--no-docs", action="store_true", help="do not write docs/performance.md")
    ap.add_argument("--json", default=str(ROOT / "benchmarks" / "results" / "latency.json"))
    ap.add_argument("--timeout", type=float, default=600)
    a = ap.parse_args(argv)
    names = a.only or list(ENTRIES)
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        first_cache = Path(tmp) / "import"
        imports = {"cold": import_time(first_cache), "warm": import_time(first_cache)}
        for name in names:
            cache = Path(tmp) / name  # empty: cold
            try:
                cold = run_one(name, cache, a.timeout)
                warm = run_one(name, cache, a.timeout)
            except (RuntimeError, subprocess.TimeoutExpired) as e:
                print(f"{name}: {e}", flush=True)
                continue
            rows[name] = {"cold": cold, "warm": warm}
            print(f"{name:18s} cold {cold['first_s']:6.1f} s  warm {warm['first_s']:6.1f} s  "
                  f"again {warm['again_s']:6.2f} s  (import {warm['import_s']:.2f} s, load {warm['load_s']:.1f} s)",
                  flush=True)
    if a.only and Path(a.json).exists():
        # Merge into the last full run's numbers (the table keeps ENTRIES' order).
        old = json.loads(Path(a.json).read_text())
        merged = {**old["rows"], **rows}
        rows = {k: merged[k] for k in ENTRIES if k in merged}
        imports = old["imports"]
    text = table(rows, imports)
    print(text)
    Path(a.json).write_text(json.dumps({"imports": imports, "rows": rows}, indent=1))
    if not a.no_docs and set(rows) == set(ENTRIES):
        write_block("latency", text, "Time to first result")

if __name__ == "__main__":
    main()
