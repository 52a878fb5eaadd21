"""Nothing slower: the reference diagram and the fused kernel's time per point-step,
for this checkout and another one (an earlier commit), side by side on one machine.

    git worktree add /tmp/base <commit>
    python -m benchmarks.regression /tmp/base [--repeats 2]

Each measurement is a fresh process of the checkout it names (its own `gearjax`), with
warm caches (a first, untimed run fills them); old and new alternate, so that drifts of
the machine's speed fall on both:

- `gearjax sweep`: the README's main job (2,000 points, 300 + 100 periods, HDF5 and
  PNG), its wall time as the command prints it ("2000 points in ... s");
- the kernel: `fused_steps` over a packed batch of 4,096 points at the reference
  parameters, 256 steps a call, the best of 5 calls, in ns per point-step.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

KERNEL = r"""
import time, json, numpy as np, jax, jax.numpy as jnp
import gearjax
from gearjax import _kernel
from gearjax._integrate import kernel_layout
from gearjax._model import waveform_coefficients
n, k = 4096, 256
p = gearjax.GearParams(omega=jnp.linspace(1.0, 3.0, n)).broadcast((n,))
lay = kernel_layout(p, "float64")
h = (2 * jnp.pi / p.omega) / k
consts = lay.constants((p, waveform_coefficients(p), jnp.cos(0.5 * p.omega * h), jnp.sin(0.5 * p.omega * h), h),
                       jnp.full((n,), k, jnp.int32))
y = np.zeros((36, n)); y[0] = 1.0; y[34] = 1.0
y = _kernel.pack(jnp.asarray(y))
f = jax.jit(lambda y, c: _kernel.fused_steps(y, c, 0, k, lay))
jax.block_until_ready(f(y, consts))
best = 1e9
for _ in range(5):
    t = time.perf_counter(); jax.block_until_ready(f(y, consts)); best = min(best, time.perf_counter() - t)
print("KERNEL " + json.dumps(1e9 * best / (n * k)))
"""


def _env(checkout: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH",)}
    env["PYTHONPATH"] = str(checkout)
    return env


def sweep_seconds(checkout: Path, work: Path) -> float:
    out = subprocess.run([sys.executable, "-m", "gearjax.cli", "sweep", "-o", str(work / "b.h5"), "--overwrite"],
                         cwd=work, env=_env(checkout), capture_output=True, text=True, check=True)  # fmt: skip
    m = re.search(r"(\d+) points in ([\d.]+) s", out.stdout + out.stderr)
    if not m:
        raise RuntimeError(out.stdout + out.stderr)
    return float(m.group(2))


def kernel_ns(checkout: Path) -> float:
    out = subprocess.run([sys.executable, "-c", KERNEL], cwd=checkout, env=_env(checkout), capture_output=True,
                         text=True, check=True)  # fmt: skip
    return json.loads(out.stdout.split("KERNEL ")[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("base", help="the other checkout (e.g. a git worktree of the commit before the change)")
    ap.add_argument("--repeats", type=int, default=2)
    a = ap.parse_args(argv)
    checkouts = {"base": Path(a.base).resolve(), "this": ROOT}
    res = {k: {"sweep_s": [], "kernel_ns": []} for k in checkouts}
    with tempfile.TemporaryDirectory() as tmp:
        for name, c in checkouts.items():  # fill the caches
            w = Path(tmp) / name
            w.mkdir()
            sweep_seconds(c, w)
        for _ in range(a.repeats):
            for name, c in checkouts.items():
                res[name]["sweep_s"].append(sweep_seconds(c, Path(tmp) / name))
                res[name]["kernel_ns"].append(kernel_ns(c))
    print(json.dumps(res, indent=1))
    b, t = res["base"], res["this"]
    print(f"gearjax sweep: base {min(b['sweep_s']):.1f} s, this {min(t['sweep_s']):.1f} s "
          f"(ratio {min(t['sweep_s']) / min(b['sweep_s']):.3f})")
    print(f"kernel: base {min(b['kernel_ns']):.1f} ns, this {min(t['kernel_ns']):.1f} ns per point-step "
          f"(ratio {min(t['kernel_ns']) / min(b['kernel_ns']):.3f})")
    (ROOT / "benchmarks" / "results").mkdir(exist_ok=True)
    (ROOT / "benchmarks" / "results" / "regression.json").write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
