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

from ._model import N_STATE, GearParams, _cast, default_state
from ._solve import SolverSettings, _period_steps, _step_plan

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


def period_map(p: GearParams, y: Float[Array, "34"], n_periods: int | Array, settings: SolverSettings):
    """$P^n(y)$: the state after `n_periods` mesh periods from $\\tau = 0$ (one point).

    `p` must hold scalar leaves already in the state's dtype. The step rule is the
    sweep's (`settings.steps(omega)` steps of $T/n$ per period), so this is the very
    map whose samples a sweep records.
    """
    n, nmax, h, t0 = _step_plan(p, settings, 0.0)
    return jax.lax.fori_loop(0, n_periods, lambda _, y: _period_steps(p, y, t0, h, n, nmax), y)


def sharded(f: Callable, n_devices: int) -> Callable:
    """`f(*batched)`, jit-compiled, with its arguments split over the first `n_devices`
    devices along their leading axis (which must divide evenly); XLA partitions the
    batch (`shard_map` would do, but lineax's solves do not trace inside it)."""
    g = jax.jit(f)
    if n_devices <= 1:
        return g
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    mesh = Mesh(np.array(jax.devices()[:n_devices]), ("d",))
    spec = NamedSharding(mesh, PartitionSpec("d"))

    def run(*args):
        return g(*jax.device_put(args, spec))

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


def _orbit_one(p, y0, period, settings, rtol, atol, max_steps):
    def residual(y, args):
        return period_map(p, y, period, settings) - y

    solver = optx.Newton(rtol=rtol, atol=atol, linear_solver=lx.LU())
    sol = optx.root_find(residual, solver, y0, max_steps=max_steps, throw=False)
    y = sol.value
    m = jax.jacfwd(lambda y: period_map(p, y, period, settings))(y)
    r = jnp.max(jnp.abs(period_map(p, y, period, settings) - y))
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

    **Returns:** the `k` exponents, largest first.
    """
    n = y0.shape[-1]
    y = jax.lax.fori_loop(0, n_transient, lambda _, y: step(y), y0)
    q0 = _initial_frame(n, k, y0.dtype)

    def body(i, carry):
        y, q, acc = carry
        y1, v = jax.vmap(lambda t: jax.jvp(step, (y,), (t,)), in_axes=1, out_axes=(None, 1))(q)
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
    vectors, re-orthonormalised every mesh period. Positive means chaos; zero a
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
    def one(p, y):
        T = 2 * jnp.pi / p.omega
        return lyapunov_exponents(lambda y: period_map(p, y, 1, settings), y, n_transient=n_transient,
                                  n_iter=n_periods, k=k, dt=T, n_align=n_align)  # fmt: skip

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
def _orbit_batch_function(settings, n_devices, rtol, atol, max_steps):
    def f(p, y0, period):
        y, mu, _, ok, _ = jax.vmap(lambda p, y, n: _orbit_one(p, y, n, settings, rtol, atol, max_steps))(p, y0, period)
        return y, ok, mu[:, 0], bifurcation_type(mu[:, 0])

    return sharded(f, n_devices)


def orbits_of_batch(params, y0, period, which, settings, n_devices=1, rtol=1e-10, atol=1e-11, max_steps=40,
                    pad=None):
    """Newton shooting for the points `which` of a batch `(B,)`, each with its own
    period `period[i]` (from `y0[i]`). **Returns** `(y, converged, critical multiplier,
    its type)` for those points. `pad`: run `pad` lanes (one compilation per size)."""
    dtype = settings.jnp_dtype
    idx = _pad_to(np.asarray(which), n_devices, pad)
    f = _orbit_batch_function(settings, n_devices, rtol, atol, max_steps)
    out = f(_take(params, idx, dtype), jnp.asarray(np.asarray(y0)[idx], dtype),
            jnp.asarray(np.asarray(period)[idx], jnp.int32))  # fmt: skip
    return tuple(np.asarray(a)[: len(which)] for a in out)


@functools.lru_cache(maxsize=16)
def _lyapunov_batch_function(n_periods, settings, n_devices):
    def f(p, y0):
        def one(p, y):
            T = 2 * jnp.pi / p.omega
            return lyapunov_exponents(lambda y: period_map(p, y, 1, settings), y, n_transient=0, n_iter=n_periods,
                                      k=1, dt=T)[0]  # fmt: skip

        return jax.vmap(one)(p, y0)

    return sharded(f, n_devices)


def lyapunov_of_batch(params, y0, which, n_periods, settings, n_devices=1, pad=None):
    """The largest Lyapunov exponent of the points `which` of a batch, from `y0`."""
    dtype = settings.jnp_dtype
    idx = _pad_to(np.asarray(which), n_devices, pad)
    f = _lyapunov_batch_function(int(n_periods), settings, n_devices)
    return np.asarray(f(_take(params, idx, dtype), jnp.asarray(np.asarray(y0)[idx], dtype)))[: len(which)]


def locate_crossing(params: GearParams, name: str, start: float, far: float, y0, period: int, *,
                    settings: SolverSettings, tol: float = 1e-6, newton_steps: int = 12):
    """Where, between `start` (a stable period-`period` orbit through `y0`) and `far`,
    the orbit continued from `start` stops being stable: $\\max|\\mu| = 1$, or the orbit
    is no longer found. Bisection with `optimistix.Bisection` to `tol` in the parameter
    `name`; each evaluation is a Newton solve started from the orbit at `start`.

    **Returns:** `(value, resolution, kind, multiplier)`: `kind` names the crossing
    (`gearjax.BIFURCATION_NAMES`, `"orbit lost"` when the continued orbit is not found
    beyond it, or `"attractor change"` when it stays stable up to `far`).
    """
    dtype = settings.jnp_dtype
    base = _cast(params, dtype)
    y0 = jnp.asarray(y0, dtype)
    orbit0 = _margin_function(name, period, settings, newton_steps)
    g_far, ok_far, mu_far, y_start = orbit0(base, jnp.asarray(far, dtype), y0)
    if bool(ok_far) and float(g_far) < 0:
        return 0.5 * (start + far), 0.5 * abs(far - start), "attractor change", complex("nan")
    lo, hi = (start, far) if start < far else (far, start)
    g = _bisect_function(name, period, settings, newton_steps)
    value = float(g(base, y0, jnp.asarray(lo, dtype), jnp.asarray(hi, dtype), jnp.asarray(start, dtype), tol))
    # The orbit just on the stable side, and just beyond: name the crossing.
    step = tol if far > start else -tol
    m_in, ok_in, mu_in, _ = orbit0(base, jnp.asarray(value - step, dtype), y0)
    m_out, ok_out, mu_out, _ = orbit0(base, jnp.asarray(value + step, dtype), y0)
    if not bool(ok_out) and bool(ok_in) and float(m_in) < -1e-3:
        return value, tol, "orbit lost", complex(mu_in)
    mu = complex(mu_out if bool(ok_out) else mu_in)
    return value, tol, BIFURCATION_NAMES[int(bifurcation_type(jnp.asarray(mu)))], mu


@functools.lru_cache(maxsize=32)
def _margin_function(name, period, settings, newton_steps):
    """`(params, value, y0) -> (max|mu| - 1, converged, critical multiplier, orbit)`."""

    @jax.jit
    def f(base, value, y0):
        p = eqx.tree_at(lambda q: getattr(q, name), base, value)
        y, mu, _, ok, _ = _orbit_one(p, y0, period, settings, 1e-10, 1e-11, newton_steps)
        return jnp.abs(mu[0]) - 1.0, ok, mu[0], y

    return f


@functools.lru_cache(maxsize=32)
def _bisect_function(name, period, settings, newton_steps):
    margin = _margin_function(name, period, settings, newton_steps)

    def f(base, y0, lo, hi, start, tol):
        # Signed so that the stable side (start) is negative: the orbit not found counts
        # as unstable.
        def g(v, _):
            m, ok, _, _ = margin(base, v, y0)
            return jnp.where(ok, m, 1.0) * jnp.where(start <= lo, 1.0, -1.0)

        solver = optx.Bisection(rtol=0.0, atol=tol, flip="detect")
        sol = optx.root_find(g, solver, 0.5 * (lo + hi), options=dict(lower=lo, upper=hi), throw=False,
                             max_steps=200)  # fmt: skip
        return sol.value

    return f
