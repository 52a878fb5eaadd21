"""Cost of reverse-mode gradients against the forward run, and of a stable-range search.

1. `poincare_samples` over 300 transient + 100 recorded mesh periods (400 periods,
   256 RK4 steps each, the default step rule at omega = 2.4): the forward run, and
   `jax.grad` of a scalar of the 100 samples with respect to every field of
   `GearParams` (compile excluded, best of `--repeat`). Memory: XLA's temporary buffer
   size of the compiled gradient for 100, 400 and 1600 periods (bounded by the
   per-period checkpoints: it grows by one state, 272 bytes, per period).
2. `stability_margin` and `jax.grad(stability_margin)` at the reference point
   (eps = 0.05, omega = 2.4), from a start on the orbit; and a batch of `--batch`
   margins' gradients under `jax.vmap`.
3. `stable_range` of omega around 2.4 within `--bounds` (eps = 0.05): the range, the
   end types, the orbit solves and period integrations, against a grid sweep at the
   same 1e-6 resolution.

    python -m benchmarks.gradient [--repeat 3] [--batch 64] [--bounds 1.6:3.0] [-o gradient.json]

Run on a quiet machine: the timings are meant for docs/performance.md.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

import gearjax


def best(f, *args, repeat=3):
    jax.block_until_ready(f(*args))  # compile
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        jax.block_until_ready(f(*args))
        times.append(time.perf_counter() - t)
    return min(times)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--bounds", default="1.6:3.0")
    ap.add_argument("-o", "--output", default="benchmarks/results/gradient.json")
    args = ap.parse_args(argv)
    out = {"device": str(jax.devices()[0])}
    p = gearjax.GearParams(eps=0.05, omega=2.4)
    n = gearjax.steps_per_period(p)
    w = jnp.linspace(-1.0, 1.0, 34)

    def scalar(p, n_transient=300, n_periods=100):
        s = gearjax.poincare_samples(p, n_record=n_periods, n_transient=n_transient, n_steps=n)
        return jnp.sum(w * s**2)

    fwd = jax.jit(scalar)
    grad = jax.jit(jax.grad(scalar))
    out["poincare_forward_s"] = best(fwd, p, repeat=args.repeat)
    out["poincare_grad_s"] = best(grad, p, repeat=args.repeat)
    out["poincare_grad_over_forward"] = out["poincare_grad_s"] / out["poincare_forward_s"]
    mem = {}
    for periods in (100, 400, 1600):
        c = jax.jit(jax.grad(lambda p, k=periods: scalar(p, k - 100, 100))).lower(p).compile()
        m = c.memory_analysis()
        mem[periods] = None if m is None else int(m.temp_size_in_bytes)
    out["poincare_grad_temp_bytes"] = mem
    print(json.dumps(out, indent=1), flush=True)

    y0 = gearjax.periodic_orbit(p).y0
    margin = jax.jit(lambda p: gearjax.stability_margin(p, y0=y0, n_steps=n))
    gmargin = jax.jit(jax.grad(lambda p: gearjax.stability_margin(p, y0=y0, n_steps=n)))
    out["margin_s"] = best(margin, p, repeat=args.repeat)
    out["margin_grad_s"] = best(gmargin, p, repeat=args.repeat)
    batch = p.replace(omega=np.linspace(1.8, 3.0, args.batch))
    yb = jnp.broadcast_to(y0, (args.batch, 34))
    vg = jax.jit(jax.vmap(jax.grad(lambda p, y: gearjax.stability_margin(p, y0=y, n_steps=n))))
    out["margin_grad_batch"] = args.batch
    out["margin_grad_batch_s"] = best(vg, jax.tree.map(jnp.asarray, batch.broadcast((args.batch,))), yb,
                                      repeat=args.repeat)  # fmt: skip
    print(json.dumps(out, indent=1), flush=True)

    lo, hi = (float(v) for v in args.bounds.split(":"))
    t = time.perf_counter()
    r = gearjax.stable_range(p, "omega", bounds=(lo, hi))
    out["stable_range_s_first_call"] = time.perf_counter() - t
    t = time.perf_counter()
    r = gearjax.stable_range(p, "omega", bounds=(lo, hi))
    out["stable_range_s"] = time.perf_counter() - t
    out["stable_range"] = {
        "lo": r.lo, "hi": r.hi, "lo_kind": r.lo_kind, "hi_kind": r.hi_kind,
        "lo_multiplier": [r.lo_multiplier.real, r.lo_multiplier.imag],
        "hi_multiplier": [r.hi_multiplier.real, r.hi_multiplier.imag],
        "evaluations": r.evaluations, "integrations": r.integrations, "grid_integrations": r.grid_integrations(),
    }  # fmt: skip
    print(r.describe())
    print(json.dumps(out, indent=1))
    with open(args.output, "w") as f:
        json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
