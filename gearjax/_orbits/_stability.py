"""Periodic orbits, Floquet multipliers and Lyapunov exponents.

Everything here is computed from the same model and integrator as a sweep: the
stroboscopic map $P$ (the state after whole mesh periods from $\\tau = 0$) is
[`GearRK4`][]'s fixed-step integration with the default step rule
(`SolverSettings.steps`). Its derivatives come from forward-mode autodiff (`jax.jvp`)
of that integration, so the Floquet multipliers are those of the discrete map the
sweep iterates.

- [`periodic_orbit`][]: Newton shooting on $P^n(y) - y = 0$ with `optimistix`
  (the Jacobian by `jax.jacfwd`, the linear solve by `lineax`), then the
  eigenvalues of the monodromy matrix $\\partial P^n/\\partial y$.
- [`lyapunov_exponents`][]: the first `k` Lyapunov exponents of any map, by the
  tangent dynamics with QR re-orthonormalisation after every iteration (Benettin et
  al.); [`lyapunov`][] applies it to the gear model, one iteration per mesh period.

All functions take a batched [`GearParams`][] (the batch is mapped with `jax.vmap`)
and work under the user's own `jax.vmap` and `jax.jit`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import optimistix as optx
from jaxtyping import Array, Bool, Complex, Float, Int

from .._integrate import SolverSettings, period_map
from .._model import N_STATE, GearParams, _cast, default_state

BIFURCATION_NAMES: tuple[str, ...] = ("fold", "period-doubling", "Neimark-Sacker")
"""What the critical (largest-modulus) multiplier means when it crosses the unit
circle, by [`PeriodicOrbit.bifurcation`][] code: a real multiplier through +1 is a fold
(saddle-node, or a pitchfork where a symmetry holds), through -1 a period doubling
(flip), a complex pair a Neimark-Sacker (torus) bifurcation."""

_BIFURCATION_MEANING = (
    "a real multiplier at +1: a fold (saddle-node) or pitchfork, the orbit turns back or splits",
    "a real multiplier at -1: a period doubling (flip), a period-2n orbit is born",
    "a complex pair on the unit circle: a Neimark-Sacker (torus) bifurcation, quasi-periodic motion is born",
)


def _check_period(period) -> int:
    if isinstance(period, bool) or not isinstance(period, int | np.integer) or period < 1:
        raise ValueError(f"period must be an integer >= 1 (mesh periods), got {period!r}")
    return int(period)


def _check_params(params) -> None:
    if not isinstance(params, GearParams):
        raise TypeError(f"params must be a GearParams, got {type(params).__name__}")


def _check_settings(settings) -> SolverSettings:
    settings = SolverSettings() if settings is None else settings
    if not isinstance(settings, SolverSettings):
        raise TypeError(f"settings must be a SolverSettings, got {type(settings).__name__}")
    if settings.method != "rk4":
        raise ValueError("the stroboscopic map is integrated with fixed steps: settings.method must be 'rk4'")
    return settings


def _check_y0(y0, batch_shape, dtype):
    if y0 is None:
        return None
    if not isinstance(y0, jax.core.Tracer):
        arr = np.asarray(y0, dtype=np.float64)
        if arr.shape[-1:] != (N_STATE,):
            raise ValueError(f"y0 must have a last axis of length {N_STATE}, got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError("y0 must be finite (it holds NaN or inf)")
    y0 = jnp.asarray(y0, dtype)
    try:
        return jnp.broadcast_to(y0, batch_shape + (N_STATE,))
    except ValueError:
        raise ValueError(
            f"y0 of shape {y0.shape} does not broadcast to the parameters' batch shape {batch_shape} + (34,)"
        ) from None


def _broadcast_batched(args, batched, size):
    """Give every unbatched leaf of `args` the leading batch axis `size`."""
    return jax.tree.map(lambda a, b: a if b else jnp.broadcast_to(a, (size,) + jnp.shape(a)), tuple(args),
                        tuple(batched))  # fmt: skip


@functools.lru_cache(maxsize=32)
def batched_map(settings: SolverSettings):
    """`(P, tangent)`: the stroboscopic map of one point, written so that `jax.vmap`
    over points runs the whole batch at once in the fused kernels
    ([`gearjax.map_periods`][]) rather than lane by lane.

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
    from .._integrate import map_periods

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


def sharded(f: Callable, n_devices: int) -> Callable:
    """`f(*batched)`, jit-compiled, with its arguments split into `n_devices` equal
    parts along their leading axis, each run on its own device: the calls are
    dispatched asynchronously, so the devices (host cores) work at once, with no
    collective between them (`shard_map` would do, but lineax's solves do not trace
    inside it, and a partitioned while loop can stall the CPU client). **Returns** the
    outputs concatenated back, as NumPy arrays."""
    g = jax.jit(f)
    devices = jax.devices()[:n_devices]

    def run(*args):
        n = jax.tree.leaves(args)[0].shape[0]
        if len(devices) <= 1:
            return jax.tree.map(np.asarray, g(*args))
        k = n // len(devices)
        outs = [g(*jax.device_put(jax.tree.map(lambda a: a[i * k : (i + 1) * k], args), d))
                for i, d in enumerate(devices)]  # fmt: skip
        return jax.tree.map(lambda *parts: np.concatenate([np.asarray(x) for x in parts]), *outs)

    return run


def _flat(params: GearParams, dtype):
    """The batch flattened to one axis `(B,)`, cast to `dtype`."""
    shape = params.batch_shape
    b = params.broadcast(shape)
    size = int(np.prod(shape)) if shape else 1
    flat = jax.tree.map(lambda a: a.reshape((size,) + a.shape[len(shape) :]), b)
    return _cast(flat, dtype), shape


def settle(params: GearParams, *, n_periods: int = 300, y0=None, settings: SolverSettings | None = None):
    """The state after `n_periods` mesh periods from `y0` (default ``MODEL.md``'s
    initial state), for every point of a batch: a start for [`periodic_orbit`][]."""
    _check_params(params)
    settings = _check_settings(settings)
    dtype = settings.jnp_dtype
    flat, shape = _flat(params, dtype)
    y = default_state(flat, dtype) if y0 is None else _check_y0(y0, shape, dtype).reshape(-1, N_STATE)
    out = _settle_batch(flat, y, n_periods, settings)
    return out.reshape(shape + (N_STATE,))


@eqx.filter_jit
def _settle_batch(flat, y, n_periods, settings):
    return jax.vmap(lambda p, y: period_map(p, y, n_periods, settings))(flat, y)


# Periodic orbits -----------------------------------------------------------------


class PeriodicOrbit(eqx.Module):
    """A periodic orbit of the stroboscopic map and its Floquet multipliers.

    **Fields** (leading axes: the batch shape of the parameters):

    - `y0`: `(*batch, 34)`, the state on the orbit at $\\tau = 0$.
    - `multipliers`: `(*batch, 34)` complex, the eigenvalues of the monodromy matrix
      $\\partial P^n / \\partial y$ at `y0`, largest modulus first (of a complex pair,
      the one with positive imaginary part first).
    - `monodromy`: `(*batch, 34, 34)`, that matrix.
    - `converged`: whether Newton's method converged.
    - `residual`: $\\max|P^n(y_0) - y_0|$.
    - `period`: the period in mesh periods (static).
    - `params`: the parameters.

    The motion is stable when every multiplier lies inside the unit circle
    (`stable`). The *critical* multiplier is the largest-modulus one,
    `multipliers[..., 0]`: when it crosses the unit circle the orbit bifurcates, and
    `bifurcation` says how (see `gearjax.BIFURCATION_NAMES`).
    """

    y0: Float[Array, "*batch 34"]
    multipliers: Complex[Array, "*batch 34"]
    monodromy: Float[Array, "*batch 34 34"]
    converged: Bool[Array, "*batch"]
    residual: Float[Array, "*batch"]
    params: GearParams
    period: int = eqx.field(static=True, default=1)

    @property
    def max_multiplier(self) -> Float[Array, "*batch"]:
        """$\\max_i |\\mu_i|$: below 1 the orbit is stable."""
        return jnp.abs(self.multipliers[..., 0])

    @property
    def stable(self) -> Bool[Array, "*batch"]:
        """Converged, with every multiplier strictly inside the unit circle."""
        return self.converged & (self.max_multiplier < 1.0)

    @property
    def critical_multiplier(self) -> Complex[Array, "*batch"]:
        """The largest-modulus multiplier, the one that leaves the unit circle first."""
        return self.multipliers[..., 0]

    @property
    def bifurcation(self) -> Int[Array, "*batch"]:
        """What the critical multiplier means at a crossing, as an index into
        `gearjax.BIFURCATION_NAMES`: 0 real and positive (fold), 1 real and negative
        (period doubling), 2 a complex pair (Neimark-Sacker)."""
        return bifurcation_type(self.critical_multiplier)

    def describe(self) -> str:
        """A sentence on the orbit's stability (one point)."""
        if self.y0.ndim != 1:
            raise ValueError("describe() is for one point; index the batch first")
        if not bool(self.converged):
            return f"period-{self.period} orbit not found (Newton residual {float(self.residual):.2e})"
        mu = complex(self.critical_multiplier)
        kind = int(self.bifurcation)
        state = "stable" if abs(mu) < 1 else "unstable"
        return (f"{state} period-{self.period} orbit; critical multiplier {mu.real:+.6f}{mu.imag:+.6f}j, "
                f"|mu| = {abs(mu):.6f}; at |mu| = 1 this would be {_BIFURCATION_MEANING[kind]}")  # fmt: skip


def bifurcation_type(mu: Complex[Array, "*batch"], rtol: float = 1e-7) -> Int[Array, "*batch"]:
    """0 (fold) for a real positive multiplier, 1 (period doubling) for a real negative
    one, 2 (Neimark-Sacker) for a complex one (`|Im mu| > rtol |mu|`)."""
    real = jnp.abs(mu.imag) <= rtol * jnp.abs(mu)
    return jnp.where(real, jnp.where(mu.real >= 0, 0, 1), 2).astype(jnp.int32)


def _sorted_eigenvalues(m):
    """Eigenvalues of a real square matrix, largest modulus first; of a complex pair,
    positive imaginary part first."""
    ev = jnp.linalg.eigvals(m)
    order = jnp.lexsort((-ev.imag, -jnp.abs(ev)))
    return ev[order]


def _orbit_one(p, y0, period, settings, rtol, atol, max_steps, fused=False, chord=False):
    """Newton (or, with `chord`, the chord method: the Jacobian at `y0` only) on
    $P^n(y) - y$, then the monodromy matrix at the solution. `fused`: the map of
    [`batched_map`][] (for batches under `jax.vmap`; no derivatives in `p`)."""
    if fused:
        P = batched_map(settings)[0]

        def pmap(y):
            return P(p, y, jnp.asarray(period, jnp.int32))
    else:

        def pmap(y):
            return period_map(p, y, period, settings)

    def residual(y, args):
        return pmap(y) - y

    solver = (optx.Chord if chord else optx.Newton)(rtol=rtol, atol=atol, linear_solver=lx.LU())
    sol = optx.root_find(residual, solver, y0, max_steps=max_steps, throw=False)
    y = sol.value
    m = jax.jacfwd(pmap)(y)
    r = jnp.max(jnp.abs(pmap(y) - y))
    scale = 1.0 + jnp.max(jnp.abs(y))
    ok = (sol.result == optx.RESULTS.successful) & jnp.all(jnp.isfinite(m)) & (r <= 1e3 * atol * scale)
    return y, _sorted_eigenvalues(m), m, ok, r


@eqx.filter_jit
def _orbits(flat, y0, period, settings, rtol, atol, max_steps):
    return jax.vmap(lambda p, y: _orbit_one(p, y, period, settings, rtol, atol, max_steps))(flat, y0)


def periodic_orbit(
    params: GearParams,
    *,
    period: int = 1,
    y0: Float[Array, "*batch 34"] | None = None,
    settings: SolverSettings | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-11,
    max_steps: int = 40,
) -> PeriodicOrbit:
    """The period-`period` orbit of the stroboscopic map, and its Floquet multipliers.

    Newton shooting on $P^n(y) - y = 0$, $P^n$ the state after $n$ = `period` mesh
    periods from $\\tau = 0$, with `optimistix.Newton` (the Jacobian of the map by
    forward-mode autodiff through the RK4 integration, the linear solve by `lineax`'s
    LU). The multipliers are the eigenvalues of $\\partial P^n/\\partial y$ at the orbit.
    Newton finds unstable orbits as well as stable ones.

    **Arguments:**

    - `params`: a [`GearParams`][], one point or a batch (every point is solved; the
      batch is `jax.vmap`ped).
    - `period`: the period in mesh periods (an integer >= 1).
    - `y0`: the Newton start(s), `(34,)` or `(*batch, 34)`; default the state after 300
      mesh periods from ``MODEL.md``'s initial state ([`settle`][]).
    - `settings`: a [`SolverSettings`][] (`method="rk4"`); default `SolverSettings()`,
      the sweep's step rule. Its `kernel` is not used: derivatives are taken through
      the JAX step.
    - `rtol`, `atol`, `max_steps`: Newton's termination (on the step and the residual).

    **Returns:** a [`PeriodicOrbit`][]; `converged` is False where Newton did not
    converge (the other fields are then those of the last iterate).
    """
    period = _check_period(period)
    _check_params(params)
    settings = _check_settings(settings)
    dtype = settings.jnp_dtype
    flat, shape = _flat(params, dtype)
    if y0 is None:
        y0 = settle(params, settings=settings)
    y0 = _check_y0(y0, shape, dtype).reshape(-1, N_STATE)
    y, mu, m, ok, r = _orbits(flat, y0, period, settings, rtol, atol, max_steps)

    def unflat(a):
        return a.reshape(shape + a.shape[1:])

    return PeriodicOrbit(
        y0=unflat(y), multipliers=unflat(mu), monodromy=unflat(m), converged=unflat(ok), residual=unflat(r),
        params=params, period=period,
    )  # fmt: skip


# Lyapunov exponents --------------------------------------------------------------


def _initial_frame(n: int, k: int, dtype) -> Array:
    """A fixed orthonormal `(n, k)` frame in general position (no coordinate axes,
    which can lie in an invariant subspace, e.g. the one-way-driven swing DOFs)."""
    a = np.random.default_rng(20221212).standard_normal((n, k))
    q, _ = np.linalg.qr(a)
    return jnp.asarray(q, dtype)


def lyapunov_exponents(
    step: Callable[[Array], Array],
    y0: Float[Array, " n"],
    *,
    n_transient: int,
    n_iter: int,
    k: int = 1,
    dt: float | Array = 1.0,
    n_align: int = 0,
    tangent: Callable[[Array, Array], tuple[Array, Array]] | None = None,
) -> Float[Array, " k"]:
    """The first `k` Lyapunov exponents of the map `step`, per unit of time.

    The Benettin algorithm: `n_transient` iterations of `step` alone, `n_align`
    iterations with `k` tangent vectors (`jax.jvp` of `step`) that only turn the frame
    towards the leading directions, then `n_iter` iterations over which the growth is
    averaged; the frame is re-orthonormalised by a QR decomposition after every
    iteration, and the exponents are the mean logarithms of the diagonal of $R$,
    divided by `dt`. The estimate's error falls as $1/(n_\\mathrm{iter}\\,dt)$; `n_align`
    removes the part that comes from the initial frame. Written for any map:
    a flow sampled every `dt` (one RK4 period of the gear model, or `dt` of the Lorenz
    system) is one user of it.

    **Arguments:**

    - `step`: `y -> y` after one iteration (a pure JAX function of one state).
    - `y0`: the initial state, shape `(n,)`.
    - `n_transient`, `n_iter`: iterations discarded, then averaged over.
    - `k`: how many exponents, 1 to `n`.
    - `dt`: the time one iteration spans.
    - `n_align`: tangent iterations before the averaging starts (default 0).
    - `tangent`: optionally `(y, Q) -> (step(y), D step(y) Q)` for a frame `Q` `(n, k)`,
      when the map has a faster way to propagate tangents than `jax.jvp` (the fused
      tangent kernel); it must agree with `step`.

    **Returns:** the `k` exponents, largest first.
    """
    n = y0.shape[-1]
    y = jax.lax.fori_loop(0, n_transient, lambda _, y: step(y), y0)
    q0 = _initial_frame(n, k, y0.dtype)

    def body(i, carry):
        y, q, acc = carry
        if tangent is None:
            y1, v = jax.vmap(lambda t: jax.jvp(step, (y,), (t,)), in_axes=1, out_axes=(None, 1))(q)
        else:
            y1, v = tangent(y, q)
        q1, r = jnp.linalg.qr(v)
        d = jnp.diagonal(r)
        # Keep the frame's orientation (the sign of R's diagonal); the logs see |d|.
        q1 = q1 * jnp.sign(jnp.where(d == 0, 1.0, d))
        return y1, q1, acc + jnp.where(i >= n_align, jnp.log(jnp.abs(d)), 0.0)

    _, _, acc = jax.lax.fori_loop(0, n_align + n_iter, body, (y, q0, jnp.zeros((k,), y0.dtype)))
    return acc / (n_iter * dt)


def lyapunov(
    params: GearParams,
    *,
    n_transient: int,
    n_periods: int,
    k: int = 1,
    y0: Float[Array, "*batch 34"] | None = None,
    settings: SolverSettings | None = None,
    n_align: int = 0,
) -> Float[Array, "*batch k"]:
    """The first `k` Lyapunov exponents of the gear model, per unit of $\\tau$.

    [`lyapunov_exponents`][] on the mesh-period map (the sweep's RK4 integration):
    `n_transient` mesh periods from `y0`, then `n_periods` periods with `k` tangent
    vectors, re-orthonormalised every mesh period (the batch's integrations run
    together in the fused kernels, [`batched_map`][]: forward-mode derivatives only,
    and none with respect to the parameters). Positive means chaos; zero a
    neutral (quasi-periodic) direction; at a stable period-1 point the first equals
    $\\log|\\mu_1| / T$, $T = 2\\pi/\\omega$.

    **Arguments:**

    - `params`: a [`GearParams`][], one point or a batch.
    - `n_transient`, `n_periods`: mesh periods discarded, then averaged over.
    - `k`: how many exponents, 1 to 34.
    - `y0`: initial state(s); default ``MODEL.md``'s initial state.
    - `settings`: a [`SolverSettings`][] (`method="rk4"`).
    - `n_align`: mesh periods of tangent integration before the averaging starts.

    **Returns:** an array `(*batch, k)`.
    """
    _check_params(params)
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or not 1 <= k <= N_STATE:
        raise ValueError(f"k (the number of Lyapunov exponents) must be an integer in 1..{N_STATE}, got {k!r}")
    for name, v, lo in (("n_transient", n_transient, 0), ("n_periods", n_periods, 1), ("n_align", n_align, 0)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo:
            raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
    settings = _check_settings(settings)
    dtype = settings.jnp_dtype
    flat, shape = _flat(params, dtype)
    y0 = default_state(flat, dtype) if y0 is None else _check_y0(y0, shape, dtype).reshape(-1, N_STATE)

    out = _lyapunov_batch(flat, y0, n_transient, n_periods, int(k), settings, int(n_align))
    return out.reshape(shape + (int(k),))


@eqx.filter_jit
def _lyapunov_batch(flat, y0, n_transient, n_periods, k, settings, n_align):
    P, tangent = batched_map(settings)
    one_period = jnp.asarray(1, jnp.int32)

    def one(p, y):
        T = 2 * jnp.pi / p.omega
        return lyapunov_exponents(lambda y: P(p, y, one_period), y, n_transient=n_transient, n_iter=n_periods,
                                  k=k, dt=T, n_align=n_align,
                                  tangent=lambda y, Q: tangent(p, y, Q, one_period))  # fmt: skip

    return jax.vmap(one)(flat, y0)


# Batches of sweep points (used by the analysis of a sweep) ------------------------


def _pad_to(idx: np.ndarray, n_devices: int, size: int | None = None) -> np.ndarray:
    """`idx` padded (repeating its last entry) to `size` entries (default: a power of
    two), a multiple of `n_devices`: calls of one size share one compilation."""
    size = max(len(idx), size or 1 << max(len(idx) - 1, 0).bit_length(), n_devices)
    size = -(-size // n_devices) * n_devices
    extra = size - len(idx)
    return np.concatenate([idx, np.repeat(idx[-1:], extra)]) if extra else idx


def _take(params: GearParams, idx: np.ndarray, dtype) -> GearParams:
    n = params.batch_shape[0]
    return _cast(jax.tree.map(lambda a: jnp.asarray(np.asarray(a))[idx], params.broadcast((n,))), dtype)


@functools.lru_cache(maxsize=16)
def _orbit_batch_function(settings, n_devices, rtol, atol, max_steps, chord):
    def f(p, y0, period):
        def one(p, y, n):
            return _orbit_one(p, y, n, settings, rtol, atol, max_steps, fused=True, chord=chord)

        y, mu, _, ok, _ = jax.vmap(one)(p, y0, period)
        return y, ok, mu[:, 0], bifurcation_type(mu[:, 0])

    return sharded(f, n_devices)


def orbits_of_batch(params, y0, period, which, settings, n_devices=1, rtol=1e-10, atol=1e-11, max_steps=40,
                    pad=None, chord=False):
    """Newton shooting (or the chord method) for the points `which` of a batch `(B,)`,
    each with its own period `period[i]` (from `y0[i]`), through [`batched_map`][]: the
    batch's integrations run together in the fused kernels. **Returns** `(y,
    converged, critical multiplier, its type)` for those points. `pad`: run `pad`
    lanes (one compilation per size)."""
    dtype = settings.jnp_dtype
    idx = _pad_to(np.asarray(which), n_devices, pad)
    f = _orbit_batch_function(settings, n_devices, rtol, atol, max_steps, bool(chord))
    out = f(_take(params, idx, dtype), jnp.asarray(np.asarray(y0)[idx], dtype),
            jnp.asarray(np.asarray(period)[idx], jnp.int32))  # fmt: skip
    return tuple(np.asarray(a)[: len(which)] for a in out)


@functools.lru_cache(maxsize=16)
def _lyapunov_batch_function(n_periods, settings, n_devices):
    P, tangent = batched_map(settings)
    one_period = jnp.asarray(1, jnp.int32)

    def f(p, y0):
        def one(p, y):
            T = 2 * jnp.pi / p.omega
            return lyapunov_exponents(lambda y: P(p, y, one_period), y, n_transient=0, n_iter=n_periods, k=1, dt=T,
                                      tangent=lambda y, Q: tangent(p, y, Q, one_period))[0]  # fmt: skip

        return jax.vmap(one)(p, y0)

    return sharded(f, n_devices)


def lyapunov_of_batch(params, y0, which, n_periods, settings, n_devices=1, pad=None):
    """The largest Lyapunov exponent of the points `which` of a batch, from `y0`."""
    dtype = settings.jnp_dtype
    idx = _pad_to(np.asarray(which), n_devices, pad)
    f = _lyapunov_batch_function(int(n_periods), settings, n_devices)
    return np.asarray(f(_take(params, idx, dtype), jnp.asarray(np.asarray(y0)[idx], dtype)))[: len(which)]


def locate_crossings(params: GearParams, name: str, brackets, *, settings: SolverSettings, tol: float = 1e-6,
                     batch_size: int = 256, n_devices: int = 1, newton_steps: int = 8):
    """Where each of several stable periodic orbits, continued across a bracket, stops
    being stable: $\\max|\\mu| = 1$, or the orbit is no longer found.

    `brackets` is a list of `(start, far, y0, period)`: a stable period-`period` orbit
    through (or near) `y0` at parameter value `start`, continued towards `far`. All are
    refined together by multisection: each round solves, in one batch of `batch_size`
    lanes, the Newton problem at equally spaced values inside every bracket (each
    started from the orbit at its stable end) and keeps the cell where the margin
    $1 - \\max|\\mu|$ changes sign, until the cells are below `tol`. A round shrinks each
    bracket by a factor of about `batch_size / len(brackets)`, so a grid cell of 1e-3
    reaches 1e-6 in two or three rounds, on the function the analysis has compiled.

    **Returns:** a list of `(value, resolution, kind, multiplier)`: `kind` names the
    crossing (`gearjax.BIFURCATION_NAMES`), or is `"orbit lost"` when the continued
    orbit is not found beyond a stable one, or `"attractor change"` when it stays
    stable up to `far` (the sweep jumped to a coexisting attractor).
    """
    if not brackets:
        return []
    n = len(brackets)
    base = {k: np.asarray(v) for k, v in params.to_dict().items()}

    def solve(values, owners):
        """Newton at `values`; lane i continues the orbit of bracket `owners[i]`."""
        values = np.asarray(values, float)
        fields = {k: np.broadcast_to(v, values.shape + v.shape) for k, v in base.items()}
        fields[name] = values
        batch = GearParams(**fields)
        y0 = np.stack([brackets[o][2] for o in owners])
        per = np.array([brackets[o][3] for o in owners])
        which = np.arange(len(values))
        out = []
        for i in range(0, len(values), batch_size):
            w = which[i : i + batch_size]
            out.append(orbits_of_batch(batch, y0, per, w, settings, n_devices, max_steps=newton_steps,
                                       pad=batch_size))  # fmt: skip
        _, ok, mu, _ = (np.concatenate(a) for a in zip(*out))
        return ok, mu

    # The far ends first: a continued orbit still stable there is no crossing.
    ok, mu = solve([b[1] for b in brackets], range(n))
    lo = np.array([b[0] for b in brackets], float)  # the stable side
    hi = np.array([b[1] for b in brackets], float)  # the unstable (or lost) side
    stable_far = ok & (np.abs(mu) < 1)
    mu_in = np.full(n, np.nan, complex)
    mu_out = np.where(ok, mu, np.nan)
    lost = ~ok
    active = ~stable_far
    while np.any(active & (np.abs(hi - lo) > tol)):
        act = np.flatnonzero(active & (np.abs(hi - lo) > tol))
        k = max(batch_size // len(act), 1)
        frac = np.arange(1, k + 1) / (k + 1)
        values = (lo[act, None] + (hi - lo)[act, None] * frac[None]).ravel()
        owners = np.repeat(act, k)
        ok, mu = solve(values, owners)
        good = (ok & (np.abs(mu) < 1)).reshape(len(act), k)
        ok, mu, values = ok.reshape(len(act), k), mu.reshape(len(act), k), values.reshape(len(act), k)
        for j, b in enumerate(act):
            # The last stable value seen from the stable side, the first one beyond it.
            first_bad = int(np.argmax(~good[j])) if (~good[j]).any() else k
            if first_bad > 0:
                lo[b], mu_in[b] = values[j, first_bad - 1], mu[j, first_bad - 1]
            if first_bad < k:
                hi[b] = values[j, first_bad]
                mu_out[b] = mu[j, first_bad] if ok[j, first_bad] else np.nan
                lost[b] = not ok[j, first_bad]
    results = []
    for b in range(n):
        start, far = brackets[b][0], brackets[b][1]
        if stable_far[b]:
            results.append((0.5 * (start + far), 0.5 * abs(far - start), "attractor change", complex("nan")))
            continue
        value, res = 0.5 * (lo[b] + hi[b]), 0.5 * abs(hi[b] - lo[b])
        if lost[b] and not (np.isfinite(mu_in[b]) and abs(abs(mu_in[b]) - 1) < 1e-2):
            results.append((value, res, "orbit lost", complex(mu_in[b])))
            continue
        mu_c = mu_out[b] if np.isfinite(mu_out[b]) else mu_in[b]
        results.append((value, res, BIFURCATION_NAMES[int(bifurcation_type(jnp.asarray(mu_c)))], complex(mu_c)))
    return results
