"""The stroboscopic map of one point written for `jax.vmap` over a batch: the whole
batch in the fused kernels at once."""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from .._integrate import SolverSettings, map_periods
from ._cacheable import exported


def _broadcast_batched(args, batched, size):
    """Give every unbatched leaf of `args` the leading batch axis `size`."""
    return jax.tree.map(lambda a, b: a if b else jnp.broadcast_to(a, (size,) + jnp.shape(a)), tuple(args),
                        tuple(batched))  # fmt: skip


@functools.lru_cache(maxsize=32)
def batched_map(settings: SolverSettings):
    """`(P, tangent)`: the stroboscopic map of one point, written so that `jax.vmap`
    over points runs the whole batch at once in the fused kernels
    ([`gearjax._integrate.map_periods`][]) rather than lane by lane.

    - `P(p, y, n)` is $P^n(y)$ (as [`period_map`][]). Its forward-mode derivative with
      respect to `y` is the fused tangent kernel's: `jax.jvp`, `jax.jacfwd` and
      `jax.linearize` (hence optimistix's Newton and chord solvers) work, and under
      `jax.vmap` every tangent of every point goes into one kernel call. Derivatives
      with respect to `p` are not taken (they are zero here: this map serves the
      analysis of sweeps; [`period_map`][] differentiates in every argument).
    - `tangent(p, y, V, n)` is $(P^n(y), \\partial P^n/\\partial y\\, V)$ for a frame `V`
      `(34, m)`.

    Both are `jax.custom_batching.custom_vmap` functions: the batching rule hands the
    batch to `map_periods`; a batch of tangent vectors of one point (as `jax.jacfwd`
    makes) is folded into the frame's columns.
    """

    def lanes(a):
        return jax.tree.map(lambda x: jnp.asarray(x)[None], a)

    @jax.custom_batching.custom_vmap
    def primal(p, y, n):
        return map_periods(lanes(p), y[None], None, jnp.asarray(n)[None], settings)[0]

    @primal.def_vmap
    def _primal_rule(size, batched, p, y, n):
        p, y, n = _broadcast_batched((p, y, n), batched, size)
        return map_periods(p, y, None, n, settings), True

    @jax.custom_batching.custom_vmap
    def tangent(p, y, V, n):
        y1, V1 = map_periods(lanes(p), y[None], V[None], jnp.asarray(n)[None], settings)
        return y1[0], V1[0]

    @tangent.def_vmap
    def _tangent_rule(size, batched, p, y, V, n):
        bp, by, bV, bn = batched
        if not (any(jax.tree.leaves(bp)) or by or bn):
            # Only the tangents are batched (jax.jacfwd of one point): more columns.
            m = V.shape[-1]
            y1, W = tangent(p, y, jnp.moveaxis(V, 0, -1).reshape(V.shape[1], m * size), n)
            return (y1, jnp.moveaxis(W.reshape(W.shape[0], m, size), -1, 0)), (False, True)
        p, y, V, n = _broadcast_batched((p, y, V, n), batched, size)
        return map_periods(p, y, V, n, settings), (True, True)

    @jax.custom_jvp
    def P(p, y, n):
        return primal(p, y, n)

    @P.defjvp
    def _P_jvp(primals, tangents):
        p, y, n = primals
        _, dy, _ = tangents
        # The primal from its own call, so that jax.linearize knows it without the
        # tangent (the tangent call recomputes the state alongside).
        _, dP = tangent(jax.lax.stop_gradient(p), y, dy[:, None], n)
        return primal(p, y, n), dP[:, 0]

    return P, tangent


def one_at_a_time(f: Callable) -> Callable:
    """`f` (positional arrays in, arrays out), whose `jax.vmap` runs the batch's
    elements one after another (`jax.lax.map`) instead of as one batched call.

    For the LAPACK calls (LU, eigenvalues) of programs that [`sharded`][] runs on
    several CPU devices at once. jaxlib's CPU LAPACK kernels split a large batch of
    matrices over the process's one intra-op thread pool (a thread per core) and wait
    for the parts; when each core's thread is running a device's program and both
    reach such a call, each waits for work that no free thread is left to do, and the
    process hangs. One matrix at a time, a kernel runs on the calling thread. The cost
    is nil here: a 34 x 34 factorisation takes microseconds beside the integration
    that made the matrix."""
    g = jax.custom_batching.custom_vmap(f)

    @g.def_vmap
    def _rule(size, batched, *args):
        args = _broadcast_batched(args, batched, size)
        out = jax.lax.map(lambda a: g(*a), tuple(args))
        return out, jax.tree.map(lambda _: True, out)

    return g


def sharded(f: Callable, n_devices: int, name: str | None = None) -> Callable:
    """`f(*batched)`, jit-compiled, with its arguments split into `n_devices` equal
    parts along their leading axis, each run on its own device at once (host cores),
    with no collective between them (`shard_map` would do, but lineax's solves do not
    trace inside it). The parts are cut on the host and put on their devices before
    any is dispatched: a part cut from a device array would wait behind the program
    already running on that device. `f`'s batched LAPACK calls must go through
    [`one_at_a_time`][] (two programs at once in batched LAPACK kernels hang the CPU
    client). **Returns** the outputs concatenated back, as NumPy arrays. With `name`
    (naming all that `f` closes over), its program is [`exported`][] so that a new
    process does not trace it again."""
    g = jax.jit(f)
    if name is not None:
        g = exported(g, name)
    devices = jax.devices()[:n_devices]

    def run(*args):
        n = jax.tree.leaves(args)[0].shape[0]
        if len(devices) <= 1:
            return jax.tree.map(np.asarray, g(*args))
        k = n // len(devices)
        host = jax.tree.map(np.asarray, args)
        parts = [jax.device_put(jax.tree.map(lambda a: a[i * k : (i + 1) * k], host), d)
                 for i, d in enumerate(devices)]  # fmt: skip
        outs = [g(*part) for part in parts]
        return jax.tree.map(lambda *parts: np.concatenate([np.asarray(x) for x in parts]), *outs)

    return run
