"""Where the time of one RK4 step goes: the step measured at each layer, on one core.

    python -m benchmarks.profile [--lanes 256] [--steps 2560] [--tangents 1] [--no-docs]
    GEARJAX_KERNEL_WIDTH=8 python -m benchmarks.profile --no-docs   # another block width W

Times one point-step (one RK4 step of one parameter point) of the reference model:

- the fused kernel called directly from Python (numba, no XLA around it);
- the fused kernel inside a compiled `lax.fori_loop` (what a sweep does per step);
- the JAX step (`GearRK4`) in the same loop, in its `(34, batch)` layout;
- the fused tangent kernel (the step and `--tangents` tangent vectors), and `jax.jvp`
  of the JAX step with as many tangents: ns per point-step, and the cost of one
  tangent vector (the tangent step's time less the primal step's, per vector);
- both in float32;
- a whole `poincare_batch` period loop (masks, period boundaries, status checks).

Writes the table between ``<!-- profile -->`` markers of ``docs/performance.md``.
"""

from __future__ import annotations

import argparse
import os
import re
import time
from pathlib import Path

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=1")

ROOT = Path(__file__).resolve().parent.parent


def best_of(f, repeats=3):
    f()  # compile / warm up
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return min(times)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--lanes", type=int, default=256)
    ap.add_argument("--steps", type=int, default=2560)
    ap.add_argument("--tangents", type=int, default=1)
    ap.add_argument("--no-docs", action="store_true")
    a = ap.parse_args(argv)

    import jax
    import jax.numpy as jnp
    import numpy as np

    from gearjax import GearParams, SolverSettings, _kernel
    from gearjax._integrate import gear_rk4_step, phase_state, poincare_batch
    from gearjax._model import default_state, waveform_coefficients

    B, n, m = a.lanes, a.steps, a.tangents
    rows = []

    def add(name, seconds, steps):
        rows.append((name, seconds / (steps * B) * 1e9))
        print(f"{name}: {rows[-1][1]:.0f} ns per point-step", flush=True)
        return rows[-1][1]

    for dtype in ("float64", "float32"):
        om = np.linspace(0.5, 3.0, B)
        p = jax.tree.map(lambda x: jnp.asarray(x, dtype), GearParams(omega=om).broadcast((B,)))
        wave = waveform_coefficients(p)
        h = (2 * jnp.pi / p.omega) / 256
        c, s, ch, sh = phase_state(p, jnp.asarray(0.0, dtype), h)
        y0 = default_state(p).T
        args = (p, wave, ch, sh, h)
        layout = _kernel.Layout.of(args)
        consts = layout.constants(args, jnp.full((B,), n + 1))
        y = _kernel.pack(jnp.concatenate([y0, c[None], s[None]]))

        if dtype == "float64":
            _, module = _kernel.load(_kernel.Spec(layout))
            Y = np.asarray(y).ravel().copy()
            Yo = np.empty_like(Y)
            C = np.asarray(consts).ravel().copy()

            def direct_each():
                for i in range(n // 2):
                    module.step(Y, C, 2 * i, 1, Yo, B // _kernel.W)
                    module.step(Yo, C, 2 * i + 1, 1, Y, B // _kernel.W)

            def direct():
                module.step(Y, C, 0, n, Yo, B // _kernel.W)

            add("fused kernel, called directly (numba), one step per call", best_of(direct_each), n)
            add("fused kernel, called directly (numba), all steps in one call", best_of(direct), n)

        each = jax.jit(lambda y: jax.lax.fori_loop(0, n, lambda i, y: _kernel.fused_step(y, consts, i, layout), y))
        add(f"fused kernel in a compiled loop, one step per call, {dtype}",
            best_of(lambda: each(y).block_until_ready()), n)  # fmt: skip
        fused = jax.jit(lambda y: _kernel.fused_steps(y, consts, 0, n, layout))
        primal = add(f"fused kernel, the steps in one call (as a sweep's period), {dtype}",
                     best_of(lambda: fused(y).block_until_ready()), n)  # fmt: skip

        def jax_body(i, carry):
            yy, cc, ss = carry
            return gear_rk4_step(p, wave, yy, h, cc, ss, ch, sh, "full")

        plain = jax.jit(lambda y: jax.lax.fori_loop(0, n, jax_body, (y, c, s))[0])
        jax_primal = add(f"JAX step (GearRK4) in a compiled loop, {dtype}",
                         best_of(lambda: plain(y0).block_until_ready()), n)  # fmt: skip

        # the state and m tangent vectors
        rng = np.random.default_rng(0)
        V = jnp.asarray(rng.normal(0, 1, (36 * m, B)), dtype)
        yt = _kernel.pack(jnp.concatenate([y0, c[None], s[None], V]))
        tang = jax.jit(lambda y: _kernel.tangent_steps(y, consts, 0, n, layout, m))
        t = add(f"fused tangent kernel, state + {m} tangents, {dtype}",
                best_of(lambda: tang(yt).block_until_ready()), n)  # fmt: skip
        rows.append((f"  per tangent vector (fused), {dtype}", (t - primal) / m))
        print(f"{rows[-1][0]}: {rows[-1][1]:.0f}", flush=True)
        V34 = jnp.asarray(rng.normal(0, 1, (m, 34, B)), dtype)

        def jvp_loop(y, V):
            f = jax.jit(lambda y: jax.lax.fori_loop(0, n, jax_body, (y, c, s))[0])
            return jax.vmap(lambda v: jax.jvp(f, (y,), (v,)))(V)

        jt = jax.jit(jvp_loop)
        t = add(f"jax.jvp of the JAX step, state + {m} tangents, {dtype}",
                best_of(lambda: jax.block_until_ready(jt(y0, V34))), n)  # fmt: skip
        rows.append((f"  per tangent vector (JAX), {dtype}", (t - jax_primal) / m))
        print(f"{rows[-1][0]}: {rows[-1][1]:.0f}", flush=True)

        periods = max(1, n // 256)
        for kernel in ("fused", "jax"):
            st = SolverSettings(kernel=kernel, dtype=dtype, max_step=1e3)  # 256 steps at every omega
            f = jax.jit(lambda p, y, st=st: poincare_batch(p, y, periods - 1, 1, st, (0,)))
            y0b = default_state(p)
            add(f"poincare_batch, {kernel} step, {dtype}",
                best_of(lambda f=f, y0b=y0b: jax.block_until_ready(f(p, y0b))), periods * 256)  # fmt: skip

    table = "\n".join(
        [f"| one core, batch of {B} | ns per point-step |", "|---|---|"]
        + [f"| {name} | {ns:.0f} |" for name, ns in rows]
    )
    print("\n" + table)
    if not a.no_docs:
        doc = ROOT / "docs" / "performance.md"
        text = doc.read_text()
        block = f"<!-- profile -->\n{table}\n<!-- /profile -->"
        text = re.sub(r"<!-- profile -->.*<!-- /profile -->", lambda _: block, text, flags=re.S)
        doc.write_text(text)
    return rows


if __name__ == "__main__":
    main()
