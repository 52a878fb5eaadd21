"""Lyapunov exponents of a map, by the tangent dynamics with QR re-orthonormalisation
(Benettin et al.), and of the gear model's mesh-period map."""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._compat import renamed
from .._integrate import SolverSettings
from .._model import N_STATE, GearParams, default_state
from ._batched_map import batched_map
from ._cacheable import cacheable
from ._inputs import check_count, check_params, check_settings, check_y0, flat


def _initial_frame(n: int, k: int, dtype) -> Array:
    """A fixed orthonormal `(n, k)` frame in general position (no coordinate axes,
    which can lie in an invariant subspace, e.g. the one-way-driven swing DOFs)."""
    a = np.random.default_rng(20221212).standard_normal((n, k))
    q, _ = np.linalg.qr(a)
    return jnp.asarray(q, dtype)


@renamed("lyapunov_exponents", n_iter="n_record", step="fn")
def lyapunov_exponents(
    fn: Callable[[Array], Array],
    y0: Float[Array, " n"],
    *,
    n_transient: int,
    n_record: int,
    k: int = 1,
    dt: float | Array = 1.0,
    n_align: int = 0,
    tangent: Callable[[Array, Array], tuple[Array, Array]] | None = None,
) -> Float[Array, " k"]:
    """The first `k` Lyapunov exponents of the map `fn`, per unit of time.

    The Benettin algorithm: `n_transient` iterations of `fn` alone, `n_align`
    iterations with `k` tangent vectors (`jax.jvp` of `fn`) that only turn the frame
    towards the leading directions, then `n_record` iterations over which the growth is
    averaged; the frame is re-orthonormalised by a QR decomposition after every
    iteration, and the exponents are the mean logarithms of the diagonal of $R$,
    divided by `dt`. The estimate's error falls as $1/(n_\\mathrm{record}\\,dt)$; `n_align`
    removes the part that comes from the initial frame. Written for any map:
    a flow sampled every `dt` (one RK4 period of the gear model, or `dt` of the Lorenz
    system) is one user of it.

    **Arguments:**

    - `fn`: `y -> y` after one iteration (a pure JAX function of one state).
    - `y0`: the initial state, shape `(n,)`.
    - `n_transient`, `n_record`: iterations discarded, then averaged over.
    - `k`: how many exponents, 1 to `n`.
    - `dt`: the time one iteration spans.
    - `n_align`: tangent iterations before the averaging starts (default 0).
    - `tangent`: optionally `(y, Q) -> (fn(y), D fn(y) Q)` for a frame `Q` `(n, k)`,
      when the map has a faster way to propagate tangents than `jax.jvp` (the fused
      tangent kernel); it must agree with `fn`.

    **Returns:** the `k` exponents, largest first.
    """
    n = y0.shape[-1]
    y = jax.lax.fori_loop(0, n_transient, lambda _, y: fn(y), y0)
    q0 = _initial_frame(n, k, y0.dtype)

    def body(i, carry):
        y, q, acc = carry
        if tangent is None:
            y1, v = jax.vmap(lambda t: jax.jvp(fn, (y,), (t,)), in_axes=1, out_axes=(None, 1))(q)
        else:
            y1, v = tangent(y, q)
        q1, r = jnp.linalg.qr(v)
        d = jnp.diagonal(r)
        # Keep the frame's orientation (the sign of R's diagonal); the logs see |d|.
        q1 = q1 * jnp.sign(jnp.where(d == 0, 1.0, d))
        return y1, q1, acc + jnp.where(i >= n_align, jnp.log(jnp.abs(d)), 0.0)

    _, _, acc = jax.lax.fori_loop(0, n_align + n_record, body, (y, q0, jnp.zeros((k,), y0.dtype)))
    return acc / (n_record * dt)


def gear_exponents(settings: SolverSettings, p: GearParams, y, *, n_transient: int, n_record: int, k: int = 1,
                   n_align: int = 0) -> Array:  # fmt: skip
    """[`lyapunov_exponents`][] of one point of the gear model, one iteration per mesh
    period of [`batched_map`][] (under `jax.vmap`, the batch in the fused kernels)."""
    P, tangent = batched_map(settings)
    one_period = jnp.asarray(1, jnp.int32)
    T = 2 * jnp.pi / p.omega
    return lyapunov_exponents(lambda y: P(p, y, one_period), y, n_transient=n_transient, n_record=n_record, k=k, dt=T,
                              n_align=n_align, tangent=lambda y, Q: tangent(p, y, Q, one_period))  # fmt: skip


@renamed("lyapunov", n_periods="n_record")
def lyapunov(
    params: GearParams,
    *,
    n_transient: int,
    n_record: int,
    k: int = 1,
    y0: Float[Array, "*batch 34"] | None = None,
    settings: SolverSettings | None = None,
    n_align: int = 0,
) -> Float[Array, "*batch k"]:
    """The first `k` Lyapunov exponents of the gear model, per unit of $\\tau$.

    [`lyapunov_exponents`][] on the mesh-period map (the sweep's RK4 integration):
    `n_transient` mesh periods from `y0`, then `n_record` periods with `k` tangent
    vectors, re-orthonormalised every mesh period (the batch's integrations run
    together in the fused kernels, [`batched_map`][]: forward-mode derivatives only,
    and none with respect to the parameters). Positive means chaos; zero a
    neutral (quasi-periodic) direction; at a stable period-1 point the first equals
    $\\log|\\mu_1| / T$, $T = 2\\pi/\\omega$.

    **Arguments:**

    - `params`: a [`GearParams`][], one point or a batch.
    - `n_transient`, `n_record`: mesh periods discarded, then averaged over.
    - `k`: how many exponents, 1 to 34.
    - `y0`: initial state(s); default ``docs/model.md``'s initial state.
    - `settings`: a [`SolverSettings`][] (`method="rk4"`).
    - `n_align`: mesh periods of tangent integration before the averaging starts.

    **Returns:** an array `(*batch, k)`.
    """
    check_params(params)
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or not 1 <= k <= N_STATE:
        raise ValueError(f"k (the number of Lyapunov exponents) must be an integer in 1..{N_STATE}, got {k!r}")
    for name, v, lo in (("n_transient", n_transient, 0), ("n_record", n_record, 1), ("n_align", n_align, 0)):
        check_count(name, v, lo)
    settings = check_settings(settings)
    dtype = settings.jnp_dtype
    p, shape = flat(params, dtype)
    y0 = default_state(p, dtype) if y0 is None else check_y0(y0, shape, dtype).reshape(-1, N_STATE)

    out = _lyapunov_batch(p, y0, n_transient, n_record, int(k), settings, int(n_align))
    return out.reshape(shape + (int(k),))


@cacheable
@eqx.filter_jit
def _lyapunov_batch(flat, y0, n_transient, n_record, k, settings, n_align):
    def one(p, y):
        return gear_exponents(settings, p, y, n_transient=n_transient, n_record=n_record, k=k, n_align=n_align)

    return jax.vmap(one)(flat, y0)
