"""One timed run in a fresh process (so that its compile time and peak memory are its own).

    python -m benchmarks._worker gearjax|numba|scipy|memory JSON_ARGS

Prints one JSON line with the measurements.
"""

from __future__ import annotations

import json
import os
import resource
import sys
import time

import numpy as np


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def run_gearjax(a):
    import jax
    import jax.numpy as jnp

    import gearjax
    from gearjax import GearParams, SolverSettings
    from gearjax._cache import enable_compilation_cache
    from gearjax._sweep import _chunks as _sweep

    settings = SolverSettings(dtype=a.get("dtype", "float64"))
    omegas = np.asarray(a["omegas"])
    chunk = a.get("chunk_size", 256)
    n_dev = a.get("devices") or len(jax.devices())
    enable_compilation_cache()
    # Compile the chunk function on its own, to time it (it lands in the persistent cache).
    t = time.perf_counter()
    f = _sweep._chunk_function(a["transient"], a["record"], (0, 17), settings, n_dev)
    example = _sweep.batch_params(GearParams(), {"omega": np.resize(omegas, chunk)})
    example = jax.tree.map(lambda x: jnp.asarray(x, settings.jnp_dtype), example)
    y = jnp.asarray(np.asarray(gearjax.default_state(example)), settings.jnp_dtype)
    # (on one device the chunk function is the exported program's wrapper: compile its jit)
    getattr(f, "jitted", f).lower(example, y).compile()
    compile_s = time.perf_counter() - t
    t = time.perf_counter()
    r = gearjax.sweep(GearParams(), {"omega": omegas}, n_transient=a["transient"], n_record=a["record"],
                      settings=settings, output=gearjax.Output(components=[0, 17]),
                      execution=gearjax.Execution(devices=a.get("devices"), progress=False, chunk_size=chunk))
    wall = time.perf_counter() - t
    steps = np.asarray(settings.steps(omegas))
    np.save(a["out"], r.poincare)
    return {"wall": wall, "compile": compile_s, "point_steps": float(steps.sum() * (a["transient"] + a["record"])),
            "peak_mb": peak_mb(), "devices": n_dev, "backend": jax.default_backend()}


def run_numba(a):
    import gearjax
    from benchmarks.numba_baseline import pack, poincare
    from gearjax import GearParams

    omegas = np.asarray(a["omegas"])
    p = GearParams(omega=omegas).broadcast((len(omegas),))
    ps = pack(p, len(omegas))
    y0 = np.asarray(gearjax.default_state(p))
    n = np.maximum(a["n_min"], np.ceil(2 * np.pi / (omegas * a["max_step"]))).astype(np.int64)
    comps = np.array([0, 17])
    t = time.perf_counter()
    poincare(y0[:2], ps[:2], n[:2], 0, 1, comps)  # compile (or load numba's cache)
    compile_s = time.perf_counter() - t
    t = time.perf_counter()
    out = poincare(y0, ps, n, a["transient"], a["record"], comps)
    wall = time.perf_counter() - t
    np.save(a["out"], out)
    import numba

    return {"wall": wall, "compile": compile_s, "point_steps": float(n.sum() * (a["transient"] + a["record"])),
            "peak_mb": peak_mb(), "threads": numba.get_num_threads()}


def run_scipy(a):
    from scipy.integrate import solve_ivp

    import gearjax
    from benchmarks.numba_baseline import pack, rhs
    from gearjax import GearParams

    omegas = np.asarray(a["omegas"])
    out = []
    nfev = 0
    t = time.perf_counter()
    if a.get("rhs", "numba") == "python":
        rhs = rhs.py_func  # the same function, uncompiled: the loop a SciPy user writes
    buf = np.empty(34)
    rhs(0.0, np.zeros(34), pack(GearParams(), 1)[0], buf)  # compile the numba right-hand side first
    t = time.perf_counter()
    for om in omegas:
        p = GearParams(omega=om)
        pv = pack(p, 1)[0]
        T = 2 * np.pi / om
        total = a["transient"] + a["record"]

        def f(tt, y):
            d = np.empty(34)
            rhs(tt, y, pv, d)
            return d

        sol = solve_ivp(f, (0.0, total * T), np.asarray(gearjax.default_state(p)), method="DOP853",
                        rtol=a["rtol"], atol=a["rtol"], t_eval=T * np.arange(a["transient"] + 1, total + 1))
        nfev += sol.nfev
        out.append(sol.y.T[:, [0, 17]])
    wall = time.perf_counter() - t
    np.save(a["out"], np.stack(out))
    return {"wall": wall, "nfev": nfev, "peak_mb": peak_mb()}


def run_memory(a):
    import gearjax
    from gearjax import GearParams

    omegas = np.linspace(0.1, 3.0, a["points"])
    t = time.perf_counter()
    gearjax.sweep(GearParams(), {"omega": omegas}, n_transient=a["transient"], n_record=a["record"],
                  path=a["out"], output=gearjax.Output(keep_in_memory=False),
                  execution=gearjax.Execution(progress=False))
    return {"wall": time.perf_counter() - t, "peak_mb": peak_mb(), "points": a["points"]}


if __name__ == "__main__":
    kind, args = sys.argv[1], json.loads(sys.argv[2])
    if args.get("no_cache"):
        os.environ["GEARJAX_NO_CACHE"] = "1"
    result = {"gearjax": run_gearjax, "numba": run_numba, "scipy": run_scipy, "memory": run_memory}[kind](args)
    print("RESULT " + json.dumps(result))
