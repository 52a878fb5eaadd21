"""Differentiable measures of the settled motion, and searches that follow their gradients.

The sweep's integrator takes each point's own number of RK4 steps per mesh period
(a traced trip count), which forward-mode autodiff passes but reverse mode cannot.
Here the step count is a Python integer (static), so every loop is a `lax.scan`
that `jax.grad` differentiates; each mesh period is a `jax.checkpoint`, so a
reverse pass over $N$ periods stores $N$ states and recomputes one period at a time.
With the step count of the sweep's rule (`SolverSettings.steps`) the arithmetic is
the sweep's own.

- [`poincare_samples`][]: the stroboscopic samples of a trajectory, differentiable in
  reverse mode (`jax.grad`) with respect to every field of [`GearParams`][] and the
  initial state.
- [`stability_margin`][]: $1 - \\max_i|\\mu_i|$ of the Floquet multipliers of a periodic
  orbit. The orbit is differentiated implicitly (optimistix's `ImplicitAdjoint`
  through the Newton solve) and the critical multiplier by first-order eigenvalue
  perturbation, $d\\mu = z^T (dM) v / z^T v$ with $M v = \\mu v$, $M^T z = \\mu z$, where
  $dM$ is the directional derivative of the monodromy matrix.
- [`mesh_force_rms`][], [`transmission_error_rms`][], [`separation_fraction`][]:
  quantities of the settled orbit (one period sampled at every RK4 step).
- [`stable_range`][]: the interval of one parameter on which an orbit stays stable,
  each end located by safeguarded Newton iteration on the margin.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike, Float

from .._integrate import SolverSettings, gear_rk4_step, phase_state
from .._model import N_STATE, GearParams, _abs_e, _cast, _mesh_force, _unchecked, default_state, waveform_coefficients
from .._orbits._stability import BIFURCATION_NAMES, _check_period, _check_settings, bifurcation_type, settle

# Static-step integration ----------------------------------------------------------


def _is_concrete(x) -> bool:
    try:
        np.asarray(x)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return False
    return True


def steps_per_period(params: GearParams, settings: SolverSettings | None = None, n_steps: int | None = None) -> int:
    """The static number of RK4 steps per mesh period used by this module.

    `n_steps` if given; otherwise the sweep's rule `settings.steps(omega)` at the
    parameters' (concrete) `omega`, the largest over a batch. Where `omega` is traced
    (under `jax.vmap` or `jax.jit`), `settings.min_steps_per_period`: the sweep's count
    whenever $\\omega \\ge 2\\pi / (\\text{steps\\_per\\_period} \\cdot \\text{max\\_step})$
    (0.49 with the defaults); below that, pass `n_steps`.
    """
    settings = SolverSettings() if settings is None else settings
    if n_steps is not None:
        if isinstance(n_steps, bool) or not isinstance(n_steps, int | np.integer) or n_steps < 1:
            raise ValueError(f"n_steps must be a positive integer (RK4 steps per mesh period), got {n_steps!r}")
        return int(n_steps)
    if _is_concrete(params.omega):
        return int(np.max(np.asarray(settings.steps(np.asarray(params.omega, np.float64)))))
    return int(settings.min_steps_per_period)


def _steps(p: GearParams, y, h, n: int, dense: bool = False):
    """`n` GearRK4 steps of size `h` from local time 0 (one mesh period when
    `h = T / n`); with `dense`, also the state and `(sin, cos)` of the forcing phase at
    the start of every step."""
    c, s, ch, sh = phase_state(p, jnp.zeros_like(h), h)
    wave = waveform_coefficients(p)

    def body(carry, _):
        y, c, s = carry
        y1, c1, s1 = gear_rk4_step(p, wave, y, h, c, s, ch, sh)
        return (y1, c1, s1), ((y, s, c) if dense else None)

    (y, _, _), out = jax.lax.scan(body, (y, c, s), None, length=n)
    return (y, out) if dense else y


def _step_size(p: GearParams, n: int):
    return (2 * jnp.pi / p.omega) / n


@functools.partial(jax.checkpoint, static_argnums=(2,))
def _one_period(p, y, n):
    return _steps(p, y, _step_size(p, n), n)


def _map(p: GearParams, y, period: int, n: int):
    """$P^{period}(y)$ with `n` static steps per mesh period (one scan of all the steps)."""
    return _steps(p, y, _step_size(p, n), period * n)


def _trajectory(p: GearParams, y0, n_transient: int, n_record: int, n: int):
    y = jax.lax.fori_loop(0, n_transient, lambda _, y: _one_period(p, y, n), y0) if n_transient else y0

    def record(y, _):
        y = _one_period(p, y, n)
        return y, y

    return jax.lax.scan(record, y, None, length=n_record)[1]


def _prepare(params, settings, n_steps):
    if not isinstance(params, GearParams):
        raise TypeError(f"params must be a GearParams, got {type(params).__name__}")
    settings = _check_settings(settings)
    n = steps_per_period(params, settings, n_steps)
    return settings, n


def _one_point(params: GearParams, what: str):
    if params.batch_shape != ():
        raise ValueError(f"{what} takes one parameter point (scalar leaves); params has batch shape "
                         f"{params.batch_shape}: use jax.vmap for batches")  # fmt: skip


def poincare_samples(
    params: GearParams,
    *,
    n_periods: int,
    n_transient: int = 0,
    y0: Float[ArrayLike, "34"] | None = None,
    settings: SolverSettings | None = None,
    n_steps: int | None = None,
) -> Float[Array, "periods 34"]:
    """The Poincare samples of one trajectory, differentiable in reverse mode.

    The state at the end of each of `n_periods` mesh periods after `n_transient`
    more, from `y0` at $\\tau = 0$: the same samples as `gearjax.simulate(...).poincare`
    and a sweep's (same RK4 steps), computed by `lax.scan` with a static step count and
    one `jax.checkpoint` per period, so that `jax.grad` of any scalar function of them
    runs, with respect to every field of `params` and to `y0`, in memory that grows by
    one state per period.

    **Arguments:**

    - `params`: one parameter point (scalar leaves); `jax.vmap` for batches.
    - `n_periods`: mesh periods recorded; `n_transient`: mesh periods before them.
    - `y0`: the initial state; default ``MODEL.md``'s.
    - `settings`: a [`SolverSettings`][] (`method="rk4"`).
    - `n_steps`: RK4 steps per mesh period (static); default the sweep's rule at the
      concrete `omega` (see [`steps_per_period`][]; needed where `omega` is traced
      below 0.49).

    **Returns:** an array `(n_periods, 34)`.
    """
    _one_point(params, "poincare_samples")
    settings, n = _prepare(params, settings, n_steps)
    for name, v, lo in (("n_periods", n_periods, 1), ("n_transient", n_transient, 0)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo:
            raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
    dtype = settings.jnp_dtype
    p = _cast(params, dtype)
    y0 = default_state(p, dtype) if y0 is None else jnp.asarray(y0, dtype)
    if y0.shape != (N_STATE,):
        raise ValueError(f"y0 must have shape ({N_STATE},), got {y0.shape}")
    return _trajectory_jit(p, y0, int(n_transient), int(n_periods), n)


@eqx.filter_jit
def _trajectory_jit(p, y0, n_transient, n_record, n):
    return _trajectory(p, y0, n_transient, n_record, n)


# The orbit and its critical multiplier ---------------------------------------------


def _orbit(p, y0, period: int, n: int, rtol, atol, max_steps):
    """Newton shooting on $P^n(y) - y$ with the implicit adjoint: **returns**
    `(y, converged, newton_steps)`; `y` differentiates by the implicit function theorem."""

    def residual(y, p):
        return _map(p, y, period, n) - y

    solver = optx.Newton(rtol=rtol, atol=atol, linear_solver=lx.LU())
    sol = optx.root_find(residual, solver, jax.lax.stop_gradient(y0), args=p, max_steps=max_steps, throw=False,
                         adjoint=optx.ImplicitAdjoint(linear_solver=lx.LU()))  # fmt: skip
    y = sol.value
    r = jnp.max(jnp.abs(residual(jax.lax.stop_gradient(y), jax.lax.stop_gradient(p))))
    ok = (sol.result == optx.RESULTS.successful) & (r <= 1e3 * atol * (1.0 + jnp.max(jnp.abs(y))))
    return y, ok, sol.stats["num_steps"]


def _critical_eig(m):
    """The largest-modulus eigenvalue of `m` (positive imaginary part first), its right
    eigenvector `v` and the left one `z` ($m^T z = \\mu z$)."""
    ev, vr = jnp.linalg.eig(m)
    i = jnp.lexsort((-ev.imag, -jnp.abs(ev)))[0]
    mu = ev[i]
    evl, vl = jnp.linalg.eig(m.T)
    j = jnp.argmin(jnp.abs(evl - mu))
    return mu, vr[:, i], vl[:, j]


@functools.partial(jax.custom_jvp, nondiff_argnums=(2, 3))
def _critical(p, y, period: int, n: int):
    """`(|mu|, Re mu, Im mu)` of the critical multiplier of $\\partial P^n/\\partial y$ at `y`."""
    m = jax.jacfwd(lambda y: _map(p, y, period, n))(y)
    mu, _, _ = _critical_eig(m)
    return jnp.abs(mu), mu.real, mu.imag


@_critical.defjvp
def _critical_jvp(period, n, primals, tangents):
    p, y = primals
    dp, dy = tangents
    m = jax.jacfwd(lambda y: _map(p, y, period, n))(y)
    mu, v, z = jax.lax.stop_gradient(_critical_eig(m))

    def jac_times(p, y, u):  # (dP/dy) u
        return jax.jvp(lambda y: _map(p, y, period, n), (y,), (u,))[1]

    def dm_times(u):  # (dM) u: M u differentiated along (dp, dy)
        return jax.jvp(lambda p, y: jac_times(p, y, u), (p, y), (dp, dy))[1]

    dmv = jax.vmap(dm_times)(jnp.stack([v.real, v.imag]))
    dmu = jnp.sum(z * jax.lax.complex(dmv[0], dmv[1])) / jnp.sum(z * v)
    mod = jnp.abs(mu)
    dmod = jnp.real(jnp.conj(mu) * dmu) / mod
    return (mod, mu.real, mu.imag), (dmod, dmu.real, dmu.imag)


class _Settled(eqx.Module):
    y: Array
    converged: Array
    newton_steps: Array


def _settled(p, y0, period, n, opts):
    y, ok, k = _orbit(p, y0, period, n, *opts)
    return _Settled(y, ok, k)


def _default_start(params, y0, settings, n_settle=300):
    """The Newton start: `y0`, or the state after `n_settle` periods (not differentiated)."""
    dtype = settings.jnp_dtype
    if y0 is None:
        return jax.lax.stop_gradient(settle(jax.lax.stop_gradient(params), n_periods=n_settle, settings=settings))
    y0 = jnp.asarray(y0, dtype)
    if y0.shape[-1:] != (N_STATE,):
        raise ValueError(f"y0 must have a last axis of length {N_STATE}, got shape {y0.shape}")
    return jnp.broadcast_to(y0, params.batch_shape + (N_STATE,))


def _orbit_function(fn, params, period, y0, settings, n_steps, rtol, atol, max_steps):
    """`fn(p, settled)` of the orbit of every point of `params` (`vmap`ped over a batch);
    NaN where Newton did not converge."""
    if not isinstance(params, GearParams):
        raise TypeError(f"params must be a GearParams, got {type(params).__name__}")
    period = _check_period(period)
    settings, n = _prepare(params, settings, n_steps)
    start = _default_start(params, y0, settings)
    p = _cast(params, settings.jnp_dtype)
    opts = (rtol, atol, max_steps)
    return _orbit_function_jit(fn, p, start, period, n, opts)


@eqx.filter_jit
def _orbit_function_jit(fn, p, start, period, n, opts):
    def one(p, y0):
        s = _settled(p, y0, period, n, opts)
        out = fn(p, s, period, n)
        return jax.tree.map(lambda a: jnp.where(s.converged, a, jnp.nan), out)

    batch = p.batch_shape
    if batch == ():
        return one(p, start)
    flat = jax.tree.map(lambda a: a.reshape((-1,) + a.shape[len(batch):]), p.broadcast(batch))  # fmt: skip
    out = jax.vmap(one)(flat, start.reshape(-1, N_STATE))
    return jax.tree.map(lambda a: a.reshape(batch), out)


def _margin_fn(p, s, period, n):
    return 1.0 - _critical(p, s.y, period, n)[0]


def stability_margin(
    params: GearParams,
    *,
    period: int = 1,
    y0: Float[ArrayLike, "*batch 34"] | None = None,
    settings: SolverSettings | None = None,
    n_steps: int | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-11,
    max_steps: int = 40,
) -> Float[Array, "*batch"]:
    """$1 - \\max_i |\\mu_i|$ of the period-`period` orbit: positive where it is stable.

    The orbit $y^*$ solves $P^n(y) = y$ (Newton shooting, as [`periodic_orbit`][],
    here with optimistix's `ImplicitAdjoint`, so that its derivative is
    $dy^* = -(M - I)^{-1}\\,\\partial_p P^n\\,dp$ and Newton is not unrolled), $M$ the
    monodromy matrix $\\partial P^n/\\partial y$ at $y^*$. The derivative of the critical
    multiplier is $d\\mu = z^T (dM)\\,v / z^T v$ from its right and left eigenvectors,
    $dM$ the derivative of $M$ along $dp$ and $dy^*$ (second derivatives of the map by
    nested forward mode). Forward mode (`jax.jvp`) and reverse mode (`jax.grad`) both
    work, and so does `jax.vmap`. The margin is continuous in the parameters but has a
    kink where two multipliers exchange the largest modulus.

    **Arguments:**

    - `params`: a [`GearParams`][]: one point (then `jax.grad` gives a `GearParams` of
      derivatives) or a batch (every point is solved, under `jax.vmap`).
    - `period`: the orbit's period in mesh periods.
    - `y0`: the Newton start(s); default the state after 300 mesh periods from
      ``MODEL.md``'s initial state (not differentiated).
    - `settings`: a [`SolverSettings`][] (`method="rk4"`); `n_steps`: RK4 steps per
      mesh period, see [`steps_per_period`][].
    - `rtol`, `atol`, `max_steps`: Newton's termination.

    **Returns:** the margin (shape: the batch shape); NaN where Newton did not converge.
    """
    return _orbit_function(_margin_fn, params, period, y0, settings, n_steps, rtol, atol, max_steps)


def _orbit_samples(p, y, period: int, n: int):
    """The state and the forcing phase at every RK4 step of `period` mesh periods."""
    h = _step_size(p, n)
    outs = []
    for _ in range(period):
        y, out = _steps(p, y, h, n, dense=True)
        outs.append(out)
    return jax.tree.map(lambda *a: jnp.concatenate(a), *outs)


def _mesh_quantities(p, s, period, n):
    ys, sin_t, cos_t = _orbit_samples(p, s.y, period, n)
    wave = waveform_coefficients(p)
    lam, _, force, _, _ = jax.vmap(lambda y, s_, c_: _mesh_force(y, p, s_, c_, wave))(ys, sin_t, cos_t)
    return lam, force


def _rms_dev(x):
    return jnp.sqrt(jnp.mean((x - jnp.mean(x)) ** 2))


class OrbitMeasures(eqx.Module):
    """Differentiable measures of a settled periodic orbit, from one Newton solve.

    **Fields** (shape: the batch shape; NaN where Newton did not converge):

    - `margin`: $1 - \\max_i|\\mu_i|$, as [`stability_margin`][].
    - `mesh_force_rms`: the RMS of the dynamic mesh force,
      $\\sqrt{\\langle (P - \\langle P\\rangle)^2\\rangle}$ ($\\langle P\\rangle = F_M$ on a
      periodic orbit, so this is the RMS of $P - F_M$).
    - `transmission_error_rms`: the RMS of the dynamic transmission error,
      $\\sqrt{\\langle (\\lambda - \\langle\\lambda\\rangle)^2\\rangle}$, $\\lambda$ the mesh
      deflection along the line of action.
    - `separation_fraction`: the fraction of the period with the teeth separated,
      smoothed: the mean of $\\tfrac12(1 + \\tanh((B - |\\lambda|_\\epsilon)/w))$, 1 inside the
      backlash ($|\\lambda| < B$) and 0 in drive- or back-side contact.

    Averages are over every RK4 step of the orbit's `period` mesh periods (the
    trapezoidal rule of a periodic function).
    """

    margin: Array
    mesh_force_rms: Array
    transmission_error_rms: Array
    separation_fraction: Array


class _Measures(eqx.Module):
    width: float = eqx.field(static=True)

    def __call__(self, p, s, period, n):
        lam, force = _mesh_quantities(p, s, period, n)
        frac = jnp.mean(0.5 * (1.0 + jnp.tanh((p.B - _abs_e(lam, p.eps)) / self.width)))
        margin = 1.0 - _critical(p, s.y, period, n)[0]
        return OrbitMeasures(margin, _rms_dev(force), _rms_dev(lam), frac)


def orbit_measures(
    params: GearParams,
    *,
    period: int = 1,
    width: float = 0.05,
    y0: Float[ArrayLike, "*batch 34"] | None = None,
    settings: SolverSettings | None = None,
    n_steps: int | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-11,
    max_steps: int = 40,
) -> OrbitMeasures:
    """The stability margin and the vibration measures of the period-`period` orbit,
    from one Newton solve: objective and constraints of a design search together.

    Differentiable as [`stability_margin`][]: the orbit implicitly, the period sampled
    at every RK4 step by reverse mode through the steps, e.g.
    `jax.grad(lambda p: gearjax.orbit_measures(p).mesh_force_rms)(params)`.

    **Arguments:** as [`stability_margin`][], and `width` (> 0), the smoothing width of
    the separated fraction in the units of $\\lambda$ (the half backlash is `B`).

    **Returns:** an [`OrbitMeasures`][].
    """
    if isinstance(width, bool) or not (isinstance(width, int | float) and math.isfinite(width) and width > 0):
        raise ValueError(f"width must be a positive number, got {width!r}")
    return _orbit_function(_Measures(float(width)), params, period, y0, settings, n_steps, rtol, atol, max_steps)


def mesh_force_rms(params: GearParams, **kwargs) -> Float[Array, "*batch"]:
    """`orbit_measures(params, **kwargs).mesh_force_rms`: the RMS of the dynamic mesh
    force over the settled orbit (see [`OrbitMeasures`][])."""
    return orbit_measures(params, **kwargs).mesh_force_rms


def transmission_error_rms(params: GearParams, **kwargs) -> Float[Array, "*batch"]:
    """`orbit_measures(params, **kwargs).transmission_error_rms`: the RMS of the dynamic
    transmission error over the settled orbit (see [`OrbitMeasures`][])."""
    return orbit_measures(params, **kwargs).transmission_error_rms


def separation_fraction(params: GearParams, **kwargs) -> Float[Array, "*batch"]:
    """`orbit_measures(params, **kwargs).separation_fraction`: the smoothed fraction of
    the period with the teeth separated (see [`OrbitMeasures`][])."""
    return orbit_measures(params, **kwargs).separation_fraction


# Stable ranges --------------------------------------------------------------------

_END_KINDS = BIFURCATION_NAMES + ("bound", "orbit lost")


@dataclasses.dataclass(frozen=True)
class StableInterval:
    """The interval of one parameter on which a periodic orbit stays stable.

    **Fields:**

    - `name`, `value`: the parameter and the given point; `period`: the orbit's period.
    - `lo`, `hi`: the ends, each the last stable point found, within `tol` of the
      boundary (the next point across it was evaluated and is unstable), or the bound.
    - `lo_kind`, `hi_kind`: what happens there: `"fold"`, `"period-doubling"`,
      `"Neimark-Sacker"` (the critical multiplier's type, `gearjax.BIFURCATION_NAMES`),
      `"bound"` (stable up to the bound) or `"orbit lost"` (Newton lost the orbit with
      no multiplier near the unit circle).
    - `lo_multiplier`, `hi_multiplier`: the critical multiplier at each end.
    - `tol`: the resolution in the parameter.
    - `evaluations`: orbit solves (each with the margin's derivative).
    - `integrations`: mesh periods integrated, counting one integration of the map with
      its tangent vectors (up to 34, by forward mode) as one; the starting transient
      included.
    - `lo_state`, `hi_state`: the orbit's state at $\\tau = 0$ at each end.
    """

    name: str
    value: float
    period: int
    lo: float
    hi: float
    lo_kind: str
    hi_kind: str
    lo_multiplier: complex
    hi_multiplier: complex
    tol: float
    evaluations: int
    integrations: int
    lo_state: np.ndarray = dataclasses.field(repr=False, default=None)
    hi_state: np.ndarray = dataclasses.field(repr=False, default=None)

    def grid_integrations(self, n_transient: int = 300, n_record: int = 100) -> int:
        """Mesh periods a grid sweep at spacing `tol` over `(lo, hi)` would integrate
        (`n_transient + n_record` per point), for comparison."""
        return int(math.ceil((self.hi - self.lo) / self.tol) + 1) * (n_transient + n_record)

    def describe(self) -> str:
        def end(x, kind, mu):
            if kind in ("bound", "orbit lost"):
                return f"{x:.7f} ({kind})"
            return f"{x:.7f} ({kind}, critical multiplier {mu:.4f}, |mu| {abs(mu):.6f})"

        lo = end(self.lo, self.lo_kind, self.lo_multiplier)
        hi = end(self.hi, self.hi_kind, self.hi_multiplier)
        return (f"period-{self.period} orbit stable for {self.name} in [{lo}, {hi}] around {self.name} = "
                f"{self.value:g}, to {self.tol:g}; {self.evaluations} orbit solves, {self.integrations} period "
                f"integrations (a grid at that spacing: {self.grid_integrations():.2e})")  # fmt: skip


@dataclasses.dataclass
class _Eval:
    s: float
    y: np.ndarray
    dy: np.ndarray
    m: float
    dm: float
    mu: complex
    valid: bool

    @property
    def good(self):
        return self.valid and self.m > 0


@eqx.filter_jit
def _margin_along(p, name, theta, y0, period, n, opts):
    """The margin, the orbit and the critical multiplier at `name = theta`, and their
    derivatives in `theta` (forward mode through the implicit orbit)."""

    def f(theta):
        q = _unchecked({**p.to_dict(), name: theta})
        s = _settled(q, y0, period, n, opts)
        mod, re, im = _critical(q, s.y, period, n)
        return (1.0 - mod, s.y, re, im), (s.converged, s.newton_steps)

    (out, dout, aux) = jax.jvp(f, (theta,), (jnp.ones_like(theta),), has_aux=True)
    return out, dout, aux


def stable_range(
    params: GearParams,
    name: str,
    *,
    bounds: tuple[float, float],
    period: int = 1,
    y0: Float[ArrayLike, "34"] | None = None,
    settings: SolverSettings | None = None,
    n_steps: int | None = None,
    tol: float = 1e-6,
    step: float | None = None,
) -> StableInterval:
    """The largest interval of parameter `name` around the given point on which its
    period-`period` orbit stays stable.

    From the given point the orbit is continued in both directions (Newton shooting
    from the tangent predictor $y + (dy^*/ds)\\,\\Delta s$, as in [`stability_margin`][]),
    with steps limited by the Newton prediction of the margin's zero,
    $\\Delta s = -m / m'$ ($m' = dm/ds$ by forward-mode autodiff through the implicit
    orbit and the critical multiplier). Once the margin changes sign (or the orbit is
    lost), the end is located by safeguarded Newton iteration on the margin inside the
    bracket (halved Newton steps where the critical multiplier is real and positive,
    since at a fold $m \\propto \\sqrt{s_f - s}$; bisection where Newton leaves the
    bracket), until the bracket is narrower than `tol`.

    **Arguments:**

    - `params`: one parameter point (scalar leaves), stable there.
    - `name`: the parameter varied (a scalar field of [`GearParams`][]).
    - `bounds`: `(low, high)`, containing the point's value.
    - `period`: the orbit's period in mesh periods.
    - `y0`: a Newton start for the given point; default the state after 300 mesh periods.
    - `settings`, `n_steps`: the integration (one static step count for the whole
      search; by default the sweep's rule at the largest count over the bounds).
    - `tol`: the resolution of each end in the parameter.
    - `step`: the first continuation step (default 1/20 of the bounds' width).

    **Returns:** a [`StableInterval`][].
    """
    from .._model import PARAM_NAMES, SCALAR_NAMES

    if not isinstance(params, GearParams):
        raise TypeError(f"params must be a GearParams, got {type(params).__name__}")
    _one_point(params, "stable_range")
    if name not in SCALAR_NAMES or name == "dynamic_phi":
        known = [n for n in PARAM_NAMES if n in SCALAR_NAMES and n != "dynamic_phi"]
        raise ValueError(f"name must be a scalar, continuous parameter ({', '.join(known)}), got {name!r}")
    try:
        lo_b, hi_b = (float(b) for b in bounds)
    except (TypeError, ValueError):
        raise ValueError(f"bounds must be two numbers (low, high), got {bounds!r}") from None
    value = float(getattr(params, name))
    if not (math.isfinite(lo_b) and math.isfinite(hi_b) and lo_b <= value <= hi_b and lo_b < hi_b):
        raise ValueError(f"bounds must be finite with low < high and contain {name} = {value:g}, got {bounds!r}")
    if not (isinstance(tol, int | float) and tol > 0):
        raise ValueError(f"tol must be a positive number, got {tol!r}")
    period = _check_period(period)
    settings = _check_settings(settings)
    for b in (lo_b, hi_b):  # the bounds themselves must be valid parameter values
        params.replace(**{name: b})
    if n_steps is None and name == "omega":
        n_steps = int(settings.steps(lo_b))
    n = steps_per_period(params, settings, n_steps)
    dtype = settings.jnp_dtype
    p = _cast(params, dtype)
    opts = (1e-10, 1e-11, 40)
    width = hi_b - lo_b
    step0 = width / 20 if step is None else float(step)
    counts = {"evaluations": 0, "integrations": 0}

    def ev(s, y):
        out, dout, (ok, k) = _margin_along(p, name, jnp.asarray(s, dtype), jnp.asarray(y, dtype), period, n, opts)
        counts["evaluations"] += 1
        counts["integrations"] += period * (int(k) + 5)
        m, yy, re, im = (np.asarray(a) for a in out)
        dm, dy = float(dout[0]), np.asarray(dout[1])
        valid = bool(ok) and np.isfinite(float(m)) and np.isfinite(dm) and bool(np.all(np.isfinite(dy)))
        return _Eval(float(s), yy, dy, float(m), dm, complex(float(re), float(im)), valid)

    if y0 is None:
        y0 = settle(params, settings=settings)
        counts["integrations"] += 300
    start = ev(value, np.asarray(y0))
    if not start.valid:
        raise ValueError(f"no period-{period} orbit found at {name} = {value:g} (Newton did not converge)")
    if not start.good:
        raise ValueError(f"the period-{period} orbit at {name} = {value:g} is unstable (margin {start.m:.3g}, "
                         f"critical multiplier {start.mu:.4f}): no stable range contains it")  # fmt: skip

    ends = []
    for direction, bound in ((-1.0, lo_b), (1.0, hi_b)):
        a, kind = _search(ev, start, direction, bound, tol, step0, width / 4)
        ends.append((a, kind))
    (lo, lo_kind), (hi, hi_kind) = ends
    return StableInterval(
        name=name, value=value, period=period, lo=lo.s, hi=hi.s, lo_kind=lo_kind, hi_kind=hi_kind,
        lo_multiplier=lo.mu, hi_multiplier=hi.mu, tol=float(tol), lo_state=lo.y, hi_state=hi.y, **counts,
    )  # fmt: skip


def _fold_like(e: _Eval) -> bool:
    return abs(e.mu.imag) <= 1e-7 * abs(e.mu) and e.mu.real > 0


def _newton_target(e: _Eval) -> float | None:
    """Where Newton's method puts the margin's zero from `e` (half the step for a
    real positive multiplier: $m \\propto \\sqrt{\\cdot}$ at a fold)."""
    if not e.valid or e.dm == 0:
        return None
    k = 0.5 if _fold_like(e) else 1.0
    return e.s - k * e.m / e.dm


def _search(ev, start: _Eval, direction: float, bound: float, tol: float, step: float, max_step: float):
    """Continue from `start` towards `bound` until the margin's zero is bracketed to
    `tol`: **returns** `(last stable evaluation, kind of the end)`."""
    a, b, last = start, None, start

    def predict(x):
        return a.y + a.dy * (x - a.s)

    while True:
        if b is None:
            if a.s == bound:
                return a, "bound"
            ds = min(step, abs(bound - a.s))
            target = _newton_target(a)
            if target is not None and (target - a.s) * direction > 0 and abs(target - a.s) <= ds:
                d = abs(target - a.s)
                ds = d + tol / 3 if d < tol / 4 else d
                ds = min(ds, abs(bound - a.s))
            x = bound if ds == abs(bound - a.s) else a.s + direction * ds
        else:
            if abs(b.s - a.s) <= tol:
                break
            target = _newton_target(last)
            x = None
            if target is not None:
                if abs(target - last.s) < tol / 4:  # converged: step across the zero to close the bracket
                    target += (direction if last is a else -direction) * tol / 3
                if (target - a.s) * direction > 0 and (b.s - target) * direction > 0:
                    x = target
            if x is None:
                x = 0.5 * (a.s + b.s)
        e = ev(x, predict(x))
        if e.good:
            a = e
            if b is None:
                step = min(1.5 * step, max_step)
        elif b is None and not e.valid and abs(x - a.s) > tol and step > 16 * tol:
            step = abs(x - a.s) / 4  # Newton lost the orbit: retry closer before calling it an end
            continue
        else:
            b = e
        last = e if e.valid else a
    if b.valid and abs(b.mu) >= 1.0:
        kind = BIFURCATION_NAMES[int(bifurcation_type(jnp.asarray(b.mu)))]
    elif abs(abs(a.mu) - 1.0) < 1e-2:
        kind = BIFURCATION_NAMES[int(bifurcation_type(jnp.asarray(a.mu)))]
    else:
        kind = "orbit lost"
    return a, kind


# Boundary tracing -----------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Boundary:
    """A stretch of the edge of the stable region in a plane of two parameters.

    **Fields:**

    - `names`: the two parameters; `points`: `(k, 2)`, the polyline on which the margin
      is zero (to the corrector's tolerance), in the order traced.
    - `multipliers`: `(k,)` complex, the critical multiplier at each point, and
      `kinds`: its type there (`gearjax.BIFURCATION_NAMES`).
    - `margins`: `(k,)`, the margin at each point (zero to the tolerance).
    - `evaluations`, `integrations`: orbit solves and mesh periods integrated (as
      [`StableInterval`][]), the start's search included.
    - `stop`: why the trace ended, in each direction from the start (`"bounds"`: the
      box's edge; `"closed"`: back at the start; `"max_points"`; `"lost"`: the
      corrector failed at the smallest step), as `"backward / forward"`.
    - `bounds`: `(2, 2)`, the box traced in; `period`: the orbit's period;
      `params`, `settings`: the starting point and the integration; `seconds`: the
      wall time of the trace.

    `save(path)` writes it to HDF5 (kind `"boundary"`, ``docs/hdf5.md``) and
    `Boundary.load(path)` reads it back; `gearjax plot` draws it, over the class map of
    an analysed 2-D sweep with `--over`.
    """

    names: tuple[str, str]
    points: np.ndarray
    multipliers: np.ndarray
    kinds: tuple[str, ...]
    margins: np.ndarray
    evaluations: int
    integrations: int
    stop: str
    bounds: np.ndarray | None = None
    period: int = 1
    params: GearParams | None = None
    settings: SolverSettings | None = None
    seconds: float = float("nan")

    def save(self, path, *, overwrite: bool = False, command_line: str | None = None) -> None:
        """Write the boundary to the HDF5 file `path` (`.h5`/`.hdf5`; an existing file
        only with `overwrite`)."""
        from .. import _io

        arrays = {"points": self.points, "multipliers": self.multipliers, "margins": self.margins,
                  "kinds": np.array(self.kinds, dtype=object).astype(str), "bounds": self.bounds}  # fmt: skip
        attrs = {"names": list(self.names), "evaluations": int(self.evaluations), "period": int(self.period),
                 "integrations": int(self.integrations), "stop": self.stop, "seconds": float(self.seconds)}  # fmt: skip
        _io.write_result(path, "boundary", self.params or GearParams(), self.settings or SolverSettings(), arrays,
                         attrs, overwrite=overwrite, command_line=command_line)  # fmt: skip

    @classmethod
    def load(cls, path) -> "Boundary":
        """Read a boundary file written by `save`."""
        from .. import _io

        r = _io.read_result(path, "boundary")
        a, at = r["arrays"], r["attrs"]
        try:
            return cls(names=tuple(json.loads(at["names"])), points=a["points"], multipliers=a["multipliers"],
                       kinds=tuple(str(k) for k in a["kinds"]), margins=a["margins"],
                       evaluations=int(at["evaluations"]), integrations=int(at["integrations"]), stop=str(at["stop"]),
                       bounds=a["bounds"], period=int(at["period"]), params=r["params"], settings=r["settings"],
                       seconds=float(at["seconds"]))  # fmt: skip
        except KeyError as e:
            raise _io.DamagedFile(f"{path} is damaged or incomplete: {e} is missing") from None


@eqx.filter_jit
def _margin_plane(p, names, x, y0, period, n, opts):
    """The margin, orbit and critical multiplier at `names = x`, and their Jacobians
    in `x` (forward mode)."""

    def f(x):
        q = _unchecked({**p.to_dict(), **{k: x[i] for i, k in enumerate(names)}})
        s = _settled(q, y0, period, n, opts)
        mod, re, im = _critical(q, s.y, period, n)
        return (1.0 - mod, s.y), (re, im, s.converged, s.newton_steps)

    jac, aux = jax.jacfwd(f, has_aux=True)(x)
    (m, y), _ = f(x)  # XLA shares this with the Jacobian's primal computation
    return m, jac[0], y, jac[1], aux


def boundary(
    params: GearParams,
    names: tuple[str, str],
    *,
    bounds: tuple[tuple[float, float], tuple[float, float]],
    period: int = 1,
    step: float | None = None,
    max_points: int = 200,
    y0: Float[ArrayLike, "34"] | None = None,
    settings: SolverSettings | None = None,
    n_steps: int | None = None,
    tol: float = 1e-8,
) -> Boundary:
    """The curve margin = 0 through the plane of parameters `names`, by pseudo-arclength
    continuation.

    The start is the nearer end of [`stable_range`][] of `names[0]` from the given
    (stable) point. From each point $x$ on the curve the predictor steps along the
    tangent $t \\perp \\nabla m$ (the gradient by forward-mode autodiff through the
    implicit orbit and the critical multiplier), $x_p = x + h t$; the corrector is
    Newton's method on $m(x) = 0$, $t \\cdot (x - x_p) = 0$, with the orbit continued
    along. The step $h$ grows after quick corrections and halves after failed ones.
    Where two multipliers' curves cross (a corner of the stable region) the trace
    follows the margin, i.e. turns onto the other curve.

    **Arguments:**

    - `params`: a stable point (scalar leaves); `names`: two scalar parameters.
    - `bounds`: `((lo_a, hi_a), (lo_b, hi_b))`, the box traced in (the trace stops at
      its edge).
    - `period`: the orbit's period; `step`: the first arclength step (default 1/40 of
      the box's diagonal, in units scaled by the box's sides); `max_points`.
    - `y0`, `settings`, `n_steps`: as [`stable_range`][].
    - `tol`: the corrector's tolerance on $|m|$.

    **Returns:** a [`Boundary`][].
    """
    from .._model import SCALAR_NAMES

    t_start = time.perf_counter()
    if not (isinstance(names, tuple | list) and len(names) == 2 and names[0] != names[1]):
        raise ValueError(f"names must be two different parameter names, got {names!r}")
    for k in names:
        if k not in SCALAR_NAMES or k == "dynamic_phi":
            raise ValueError(f"names must be scalar, continuous parameters, got {k!r}")
    try:
        box = np.array([[float(v) for v in b] for b in bounds], dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"bounds must be ((lo_a, hi_a), (lo_b, hi_b)), got {bounds!r}") from None
    x0 = np.array([float(getattr(params, k)) for k in names])
    if box.shape != (2, 2) or not np.all(box[:, 0] < box[:, 1]) or not np.all((box[:, 0] <= x0) & (x0 <= box[:, 1])):
        raise ValueError(f"bounds must be ((lo_a, hi_a), (lo_b, hi_b)) with lo < hi, containing {dict(zip(names, x0))}")
    settings = _check_settings(settings)
    period = _check_period(period)
    if n_steps is None and "omega" in names:
        n_steps = int(settings.steps(box[list(names).index("omega"), 0]))
    n = steps_per_period(params, settings, n_steps)
    r = stable_range(params, names[0], bounds=tuple(box[0]), period=period, y0=y0, settings=settings, n_steps=n)
    ends = [(abs(e - x0[0]), e, ys) for e, kind, ys in ((r.lo, r.lo_kind, r.lo_state), (r.hi, r.hi_kind, r.hi_state))
            if kind != "bound"]  # fmt: skip
    if not ends:
        raise ValueError(f"the orbit is stable on the whole of {names[0]} in {tuple(box[0])}: no boundary to trace")
    _, a_start, y_start = min(ends, key=lambda e: e[0])
    dtype = settings.jnp_dtype
    p = _cast(params, dtype)
    opts = (1e-10, 1e-11, 40)
    scale = box[:, 1] - box[:, 0]
    counts = {"evaluations": r.evaluations, "integrations": r.integrations}
    keys = tuple(names)

    def ev(x, y):
        m, dm, yy, dy, (re, im, ok, k) = _margin_plane(p, keys, jnp.asarray(x, dtype), jnp.asarray(y, dtype),
                                                      period, n, opts)  # fmt: skip
        counts["evaluations"] += 1
        counts["integrations"] += period * (int(k) + 5)
        m, dm, dy = float(m), np.asarray(dm), np.asarray(dy)
        valid = bool(ok) and np.isfinite(m) and np.all(np.isfinite(dm)) and np.all(np.isfinite(dy))
        return m, dm, np.asarray(yy), dy, complex(float(re), float(im)), valid

    def correct(xp, t, y, dy_at, x_at):
        """Newton on (m(x), t.(x - xp)) = 0 from xp; **returns** the converged state or None."""
        x = xp.copy()
        for _ in range(8):
            m, dm, yy, dyy, mu, ok = ev(x, y + dy_at @ (x - x_at))
            if not ok:
                return None
            if abs(m) < tol:
                return x, m, dm, yy, dyy, mu
            jac = np.array([dm * scale, t])  # in scaled coordinates u = x / scale
            rhs = -np.array([m, t @ ((x - xp) / scale)])
            try:
                du = np.linalg.solve(jac, rhs)
            except np.linalg.LinAlgError:
                return None
            x = x + du * scale
            y, dy_at, x_at = yy, dyy, x - du * scale
        return None

    # The start: the end of the stable range, corrected onto m = 0 along names[1] = const.
    x = np.array([a_start, x0[1]])
    m, dm, y, dy, mu, ok = ev(x, y_start)
    got = correct(x, np.array([0.0, 1.0]), y, dy, x) if ok else None
    if got is None:
        raise ValueError(f"could not put the start ({names[0]} = {a_start:.7g}) onto the boundary")
    h0 = (np.sqrt(2.0) / 40) if step is None else float(step)

    def tangent(dm):
        g = dm * scale
        return np.array([-g[1], g[0]]) / np.linalg.norm(g)

    def outside(x):
        return bool(np.any(x < box[:, 0] - 1e-9 * scale) or np.any(x > box[:, 1] + 1e-9 * scale))

    def to_edge(x, y, dy, beyond):
        """Where the curve leaves the box, between `x` (inside) and `beyond`: the
        coordinate that leaves first is held at its edge and the other corrected."""
        d = beyond - x
        with np.errstate(divide="ignore", invalid="ignore"):
            frac = np.where(d > 0, (box[:, 1] - x) / d, np.where(d < 0, (box[:, 0] - x) / d, np.inf))
        k = int(np.argmin(frac))
        if frac[k] < 1e-9:  # already on the edge
            return None
        xe = x + min(frac[k], 1.0) * d
        xe[k] = box[k, 1] if d[k] > 0 else box[k, 0]
        got = correct(xe, np.eye(2)[k], y, dy, x)
        return None if got is None or outside(got[0]) else got

    def trace(start, sign, limit):
        x, m, dm, y, dy, mu = start
        t, h = sign * tangent(dm), h0
        pts, mus, margins = [], [], []

        def add(got):
            pts.append(got[0].copy())
            mus.append(got[5])
            margins.append(got[1])

        while len(pts) < limit:
            xp = x + h * t * scale
            got = None if outside(xp) else correct(xp, t, y, dy, x)
            if outside(xp) or (got is not None and outside(got[0])):
                edge = to_edge(x, y, dy, xp if got is None else got[0])
                if edge is not None:
                    add(edge)
                return pts, mus, margins, "bounds"
            if got is None:
                h /= 2
                if h < 1e-6:
                    return pts, mus, margins, "lost"
                continue
            x, m, dm, y, dy, mu = got
            t_new = tangent(dm)
            t = t_new if t_new @ t >= 0 else -t_new
            add(got)
            h = min(1.5 * h, 0.2)
            if len(pts) > 3 and np.linalg.norm((x - start[0]) / scale) < 0.5 * h:
                return pts, mus, margins, "closed"
        return pts, mus, margins, "max_points"

    fwd = trace(got, 1.0, max_points - 1)
    pts, mus, margins = [got[0]] + fwd[0], [got[5]] + fwd[1], [got[1]] + fwd[2]
    stop = fwd[3]
    if stop != "closed" and len(pts) < max_points:
        back = trace(got, -1.0, max_points - len(pts))
        pts, mus, margins = back[0][::-1] + pts, back[1][::-1] + mus, back[2][::-1] + margins
        stop = f"{back[3]} / {stop}"
    mus = np.array(mus)
    kinds = tuple(BIFURCATION_NAMES[int(k)] for k in np.asarray(bifurcation_type(jnp.asarray(mus))))
    return Boundary(names=keys, points=np.array(pts), multipliers=mus, kinds=kinds, margins=np.array(margins),
                    stop=stop, bounds=box, period=period, params=params, settings=settings,
                    seconds=time.perf_counter() - t_start, **counts)  # fmt: skip


# Design optimisation --------------------------------------------------------------

OBJECTIVES: tuple[str, ...] = ("mesh_force_rms", "transmission_error_rms", "separation_fraction")
"""What [`optimize`][] can minimise: fields of [`OrbitMeasures`][]."""


class _Space:
    """The optimised values `x` (dimensionless `GearParams` fields, or `GearDesign`
    fields in SI units) and the `GearParams` fields they move, `v(x)`, with the
    Jacobian `dv/dx`: the identity for dimensionless names; for design fields, central
    differences of `GearDesign.params` (a closed-form, smooth conversion: relative
    error about 1e-10) through which the gradients in the model's fields are carried."""

    def __init__(self, params, names, box, design):
        from .._design import DESIGN_UNITS, GearDesign, design_replace
        from .._model import SCALAR_NAMES

        if design is not None and not isinstance(design, GearDesign):
            raise TypeError(f"design must be a GearDesign, got {type(design).__name__}")
        self.names, self.box, self.design = names, box, design
        self.si = tuple(design is not None and k in DESIGN_UNITS for k in names)
        for k, si in zip(names, self.si):
            if not si and (k not in SCALAR_NAMES or k == "dynamic_phi"):
                more = "" if design is None else f" or design fields ({', '.join(DESIGN_UNITS)})"
                raise ValueError(f"names must be scalar, continuous parameters{more}, got {k!r}")
        self._replace = design_replace
        fields = [k for k, si in zip(names, self.si) if not si]
        if any(self.si):
            base = design.params().to_dict()
            for i, (k, si) in enumerate(zip(names, self.si)):
                if not si:
                    continue
                moved = set()
                for v in box[i]:
                    try:
                        q = self._design({k: float(v)}).params().to_dict()
                    except ValueError as e:
                        raise ValueError(f"bounds of design field {k!r}: {e}") from None
                    for f, b in base.items():
                        if np.ndim(b) and not np.array_equal(np.asarray(q[f]), np.asarray(b)):
                            raise ValueError(f"design field {k!r} changes the stiffness waveform ({f}); "
                                             "it cannot be optimised")  # fmt: skip
                        if not np.ndim(b) and float(q[f]) != float(b):
                            moved.add(f)
                if not moved:
                    raise ValueError(f"design field {k!r} changes no model parameter in its bounds")
                clash = moved & set(fields)
                if clash:
                    raise ValueError(f"design field {k!r} moves {', '.join(sorted(clash))}, which is optimised too")
                fields += sorted(moved - set(fields))
        self.fields = tuple(fields)
        self.params = params

    def _design(self, changes):
        return self._replace(self.design, **changes)

    def values(self, x) -> np.ndarray:
        x = np.asarray(x, float)
        out = {k: x[i] for i, (k, si) in enumerate(zip(self.names, self.si)) if not si}
        if any(self.si):
            d = self._design({k: float(x[i]) for i, (k, si) in enumerate(zip(self.names, self.si)) if si})
            q = d.params().to_dict()
            out.update({f: float(q[f]) for f in self.fields if f not in out})
        return np.array([out[f] for f in self.fields])

    def jacobian(self, x) -> np.ndarray:
        x = np.asarray(x, float)
        jac = np.zeros((len(self.fields), len(self.names)))
        for i, (k, si) in enumerate(zip(self.names, self.si)):
            if not si:
                jac[self.fields.index(k), i] = 1.0
                continue
            h = 1e-6 * (self.box[i, 1] - self.box[i, 0])
            up, down = x.copy(), x.copy()
            up[i] += h
            down[i] -= h
            jac[:, i] = (self.values(up) - self.values(down)) / (2 * h)
        return jac

    def point(self, x) -> GearParams:
        return self.params.replace(**{f: float(v) for f, v in zip(self.fields, self.values(x))})


def _record(q, y0, settings, *, n_transient=300, n_record=100, shown=12, samples=64) -> dict:
    """A simulated motion for the before/after comparison: its class (samples and the
    largest Lyapunov exponent, as the analysis), the RMS of the dynamic mesh force over
    the `n_record` recorded periods, and the last `shown` periods densely."""
    from .._analysis import analyse_points, point_labels
    from .._integrate import simulate
    from .._model import mesh_force

    orbit = simulate(q, n_periods=n_transient + n_record, y0=y0, samples_per_period=samples, settings=settings)
    ts, ys = np.asarray(orbit.ts), np.asarray(orbit.ys)
    tail = slice(len(ts) - n_record * samples, None)
    force = np.asarray(jax.vmap(lambda t, y: mesh_force(t, y, q)[2])(jnp.asarray(ts[tail]), jnp.asarray(ys[tail])))
    pc = np.asarray(orbit.poincare[-n_record:])
    # The analysis's class (gearjax analyse): a point still settling onto an orbit that
    # Newton finds stable counts as that orbit.
    a = analyse_points(q.broadcast((1,)), pc[None], ys[-1][None], np.array([int(orbit.status)]), settings=settings)
    keep = slice(len(ts) - shown * samples - 1, None)
    return {"ts": ts[keep], "ys": ys[keep], "poincare": pc,
            "motion": point_labels(a["motion"], a["motion_period"], a["max_multiplier"])[0],
            "lyapunov": float(a["lyapunov"][0]), "max_multiplier": float(a["max_multiplier"][0]),
            "mesh_force_rms": float(np.sqrt(np.mean((force - force.mean()) ** 2))),
            "X_range": float(np.ptp(ys[tail, 0]))}  # fmt: skip


_RECORD_ARRAYS = ("ts", "ys", "poincare")


@dataclasses.dataclass(frozen=True)
class OptimizeResult:
    """Designs found by [`optimize`][], best first.

    **Fields** (one row per start, sorted: feasible designs by objective, then the
    rest by constraint violation):

    - `names`: the parameters optimised; `units`: their units (`""`: dimensionless,
      e.g. `"N/m"` for a `GearDesign` field); `x`: `(starts, k)` their final values;
      `x0`: `(starts, k)` the starting values; `bounds`: `(k, 2)`.
    - `objective`, `margin`: `(starts,)` at `x` (smoothed model); `feasible`: margin at
      least `min_margin`.
    - `history`: `(steps + 1, starts, 2)`, the objective and the margin at every
      iteration.
    - `fields`, `values`: the `GearParams` fields the names move (the names themselves
      when dimensionless; `bearing_stiffness` moves `Kbxy`, `Kt1`, `Kt2`) and their
      values `(starts, len(fields))`.
    - `verified`: for the first `verify` designs, the motion class at `eps = 0` (the
      exact backlash) from an RK4 simulation of 300 + 100 mesh periods started on the
      smoothed orbit, e.g. `"period-1"` (`gearjax.motion_label`).
    - `before`, `after`: the base point's motion and the best design's, both at
      `eps = 0` (dicts: `motion`, `lyapunov`, `mesh_force_rms` and `X_range` of the
      100 recorded periods; `ts`, `ys` of the last 12 periods; `poincare`), or None.
    - `evaluations`: orbit solves (each with its gradient); `seconds`: wall time.
    - `base`: the base point; `design`: the base design when SI fields were optimised.
    """

    names: tuple[str, ...]
    objective_name: str
    x: np.ndarray
    x0: np.ndarray
    objective: np.ndarray
    margin: np.ndarray
    feasible: np.ndarray
    history: np.ndarray
    verified: tuple[str, ...]
    evaluations: int
    units: tuple[str, ...] = ()
    bounds: np.ndarray | None = None
    min_margin: float = 0.05
    fields: tuple[str, ...] = ()
    values: np.ndarray | None = None
    before: dict | None = None
    after: dict | None = None
    base: GearParams | None = None
    design: object = None
    settings: SolverSettings | None = None
    seconds: float = float("nan")

    def params(self, base: GearParams | None = None, i: int = 0) -> GearParams:
        """The `GearParams` of design `i` (default the best): `base` (default the
        optimisation's base point) with the fields the names move set to design `i`'s
        values."""
        base = self.base if base is None else base
        if self.values is None or not self.fields:
            return base.replace(**{k: float(v) for k, v in zip(self.names, self.x[i])})
        return base.replace(**{k: float(v) for k, v in zip(self.fields, self.values[i])})

    def describe(self, i: int = 0) -> str:
        """One line per optimised name of design `i`, with its start and units."""
        rows = [f"  {k} = {self.x[i, j]:.6g} {u}".rstrip() + f"  (start {self.x0[i, j]:.6g})"
                for j, (k, u) in enumerate(zip(self.names, self.units or [""] * len(self.names)))]  # fmt: skip
        return "\n".join(rows)

    def save(self, path, *, overwrite: bool = False, command_line: str | None = None) -> None:
        """Write the result to the HDF5 file `path` (kind `"optimize"`, ``docs/hdf5.md``)."""
        from .. import _io

        arrays = {"x": self.x, "x0": self.x0, "objective": self.objective, "margin": self.margin,
                  "feasible": self.feasible, "history": self.history, "bounds": self.bounds,
                  "values": self.values if self.values is not None else np.zeros((len(self.x), 0))}  # fmt: skip
        attrs = {"names": list(self.names), "units": list(self.units), "fields": list(self.fields),
                 "objective": self.objective_name, "min_margin": float(self.min_margin),
                 "verified": list(self.verified), "evaluations": int(self.evaluations), "seconds": float(self.seconds),
                 "steps": int(self.history.shape[0] - 1),
                 "space": "SI" if any(u for u in self.units) else "dimensionless"}  # fmt: skip
        if self.design is not None:
            attrs["design"] = {f.name: getattr(self.design, f.name) for f in dataclasses.fields(self.design)}
        for which in ("before", "after"):
            rec = getattr(self, which)
            if rec is None:
                continue
            for k in _RECORD_ARRAYS:
                arrays[f"{which}/{k}"] = rec[k]
            attrs[which] = {k: v for k, v in rec.items() if k not in _RECORD_ARRAYS}
        _io.write_result(path, "optimize", self.base or GearParams(), self.settings or SolverSettings(), arrays,
                         attrs, overwrite=overwrite, command_line=command_line)  # fmt: skip

    @classmethod
    def load(cls, path) -> "OptimizeResult":
        """Read a file written by `save`."""
        from .. import _io
        from .._design import GearDesign

        r = _io.read_result(path, "optimize")
        a, at = r["arrays"], r["attrs"]
        try:
            recs = {}
            for which in ("before", "after"):
                if which in at:
                    recs[which] = {**json.loads(at[which]), **{k: a[f"{which}/{k}"] for k in _RECORD_ARRAYS}}
            design = None
            if "design" in at:
                d = json.loads(at["design"])
                design = GearDesign(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})
            return cls(names=tuple(json.loads(at["names"])), objective_name=str(at["objective"]), x=a["x"],
                       x0=a["x0"], objective=a["objective"], margin=a["margin"], feasible=a["feasible"].astype(bool),
                       history=a["history"], verified=tuple(json.loads(at["verified"])),
                       evaluations=int(at["evaluations"]), units=tuple(json.loads(at["units"])), bounds=a["bounds"],
                       min_margin=float(at["min_margin"]), fields=tuple(json.loads(at["fields"])), values=a["values"],
                       before=recs.get("before"), after=recs.get("after"), base=r["params"], design=design,
                       settings=r["settings"], seconds=float(at["seconds"]))  # fmt: skip
        except KeyError as e:
            raise _io.DamagedFile(f"{path} is damaged or incomplete: {e} is missing") from None


class _Loss(eqx.Module):
    fields: tuple[str, ...] = eqx.field(static=True)
    objective: str = eqx.field(static=True)
    min_margin: float = eqx.field(static=True)
    penalty: float = eqx.field(static=True)
    period: int = eqx.field(static=True)
    n: int = eqx.field(static=True)

    def __call__(self, v, p, y0):
        q = _unchecked({**p.to_dict(), **{k: v[i] for i, k in enumerate(self.fields)}})
        s = _settled(q, y0, self.period, self.n, (1e-10, 1e-11, 40))
        m = _Measures(0.05)(q, s, self.period, self.n)
        obj = getattr(m, self.objective)
        short = jax.nn.relu(self.min_margin - m.margin)
        return obj + self.penalty * short**2, (obj, m.margin, s.y, s.converged)


@eqx.filter_jit
def _loss_grad(loss, v, p, y0):
    """The loss's gradient in the moved fields `v` `(starts, fields)`, under `vmap`."""
    (_, (obj, margin, y, ok)), g = jax.vmap(jax.value_and_grad(loss, has_aux=True), in_axes=(0, None, 0))(v, p, y0)
    ok = ok & jnp.all(jnp.isfinite(g), axis=-1)
    # A start whose Newton solve failed has no orbit: its measures are NaN (not the
    # values at the last Newton iterate) and it keeps its place and state.
    obj, margin = jnp.where(ok, obj, jnp.nan), jnp.where(ok, margin, jnp.nan)
    return jnp.where(ok[:, None], g, 0.0), obj, margin, jnp.where(ok[:, None], y, y0), ok


@eqx.filter_jit
def _adam_step(opt, g, state, u, ok):
    updates, new_state = opt.update(g, state, u)
    u_new = jnp.clip(u + updates, 0.0, 1.0)
    return jnp.where(ok[:, None], u_new, u), new_state


def optimize(
    params: GearParams,
    names: tuple[str, ...],
    *,
    bounds: tuple[tuple[float, float], ...],
    design=None,
    objective: str = "mesh_force_rms",
    min_margin: float = 0.05,
    starts: int | ArrayLike = 8,
    steps: int = 60,
    learning_rate: float = 0.02,
    penalty: float = 100.0,
    period: int = 1,
    seed: int = 0,
    verify: int = 3,
    compare: bool = True,
    settings: SolverSettings | None = None,
    n_steps: int | None = None,
) -> OptimizeResult:
    """Minimise a measure of the settled orbit over some parameters, keeping it stable.

    Projected Adam (`optax.adam`) on the box `bounds`, scaled to the unit cube, of
    `objective + penalty * max(0, min_margin - margin)^2`, the measures and their
    gradients from [`orbit_measures`][] (implicit orbit, eigenvector derivative of the
    margin); all starts advance together under `jax.vmap`, each orbit continued from
    the previous iterate. A start whose orbit is lost keeps its last iterate. The
    best designs are then checked with the exact backlash (`eps = 0`).

    **Arguments:**

    - `params`: the base point (scalar leaves); `names`: the parameters varied, scalar
      fields of [`GearParams`][], or, with `design`, fields of [`GearDesign`][] in SI
      units (`"bearing_stiffness"` in N/m, `"torque"` in N m, `"xi"`, ...; the keys of
      `gearjax._design.DESIGN_UNITS`), or both; `bounds`: one `(low, high)` per name.
    - `design`: the `GearDesign` that `params` was made from (e.g. a preset's
      `design`). The `GearParams` fields that a design field moves (through
      [`GearDesign.params`][]) are taken from the design; every other field is
      `params`'s, so a preset's dimensionless overrides (its `omega`) stay.
    - `objective`: one of `gearjax.OBJECTIVES` (default `"mesh_force_rms"`).
    - `min_margin`: the least stability margin accepted (default 0.05).
    - `starts`: a number of starting points (the base point's values first, the rest
      uniformly random in the box, by `seed`) or an array `(starts, len(names))`.
    - `steps`, `learning_rate` (in units of the box), `penalty`.
    - `period`: the orbit's period; `verify`: how many of the best designs to verify.
    - `compare`: also simulate the base point and the best design at `eps = 0` for
      the before/after comparison (`OptimizeResult.before`, `.after`).
    - `settings`, `n_steps`: the integration (one static step count, by default the
      sweep's rule at the lowest `omega` reached).

    **Returns:** an [`OptimizeResult`][].
    """
    import optax

    from .._design import DESIGN_UNITS

    t_start = time.perf_counter()
    _one_point(params, "optimize")
    names = tuple(names)
    if not names or len(set(names)) != len(names):
        raise ValueError(f"names must be one or more different parameter names, got {names!r}")
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
    try:
        box = np.array([[float(v) for v in b] for b in bounds], dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"bounds must be one (low, high) per name, got {bounds!r}") from None
    if box.shape != (len(names), 2) or not np.all(np.isfinite(box)) or not np.all(box[:, 0] < box[:, 1]):
        raise ValueError(f"bounds must be one (low, high) with low < high per name, got {bounds!r}")
    space = _Space(params, names, box, design)
    for i, (k, si) in enumerate(zip(names, space.si)):
        if not si:
            params.replace(**{k: box[i, 0]}), params.replace(**{k: box[i, 1]})
    for label, v in (("steps", steps), ("verify", verify)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 0:
            raise ValueError(f"{label} must be an integer >= 0, got {v!r}")
    if not (isinstance(min_margin, int | float) and math.isfinite(min_margin) and min_margin < 1):
        raise ValueError(f"min_margin must be a number below 1, got {min_margin!r}")
    settings = _check_settings(settings)
    period = _check_period(period)
    if isinstance(starts, int | np.integer) and not isinstance(starts, bool):
        if starts < 1:
            raise ValueError(f"starts must be at least 1, got {starts!r}")
        x0 = np.random.default_rng(seed).uniform(box[:, 0], box[:, 1], (int(starts), len(names)))
        here = []
        for k, si in zip(names, space.si):
            v = getattr(design, k) if si else getattr(params, k)
            here.append(float("nan") if v is None else float(v))
        x0[0] = np.where(np.isfinite(here), np.clip(here, box[:, 0], box[:, 1]), x0[0])
    else:
        x0 = np.asarray(starts, dtype=float)
        if x0.ndim != 2 or x0.shape[1] != len(names) or np.any(x0 < box[:, 0]) or np.any(x0 > box[:, 1]):
            raise ValueError(f"starts must be an array (starts, {len(names)}) inside the bounds")
    if n_steps is None and "omega" in space.fields:
        corners = np.array(np.meshgrid(*box, indexing="ij")).reshape(len(names), -1).T
        lowest = min(space.values(c)[space.fields.index("omega")] for c in corners)
        n_steps = int(settings.steps(lowest))
    n = steps_per_period(params, settings, n_steps)
    dtype = settings.jnp_dtype
    p = _cast(params, dtype)
    width = box[:, 1] - box[:, 0]
    u = jnp.asarray((x0 - box[:, 0]) / width, dtype)
    batch = params.replace(**{f: np.array([space.values(x)[j] for x in x0]) for j, f in enumerate(space.fields)})
    y = jnp.asarray(settle(batch, settings=settings), dtype)
    loss = _Loss(space.fields, objective, float(min_margin), float(penalty), period, n)
    opt = optax.adam(learning_rate)
    state = opt.init(u)
    history = []
    evaluations = 0
    for it in range(steps + 1):
        xs = box[:, 0] + np.asarray(u) * width
        v = jnp.asarray(np.array([space.values(x) for x in xs]), dtype)
        g_v, obj, margin, y, ok = _loss_grad(loss, v, p, y)
        history.append(np.stack([np.asarray(obj), np.asarray(margin)], axis=-1))
        evaluations += len(x0)
        if it == steps:
            break
        jac = np.array([space.jacobian(x) for x in xs])  # (starts, fields, names)
        g_u = jnp.asarray(np.einsum("sf,sfk->sk", np.asarray(g_v), jac) * width, dtype)
        with jax.numpy_dtype_promotion("standard"):  # optax mixes its int32 step count with floats
            u, state = _adam_step(opt, g_u, state, u, ok)
    hist = np.array(history)
    x = box[:, 0] + np.asarray(u) * width
    obj, margin = hist[-1, :, 0], hist[-1, :, 1]
    feasible = np.isfinite(obj) & (margin >= min_margin)
    violation = np.where(np.isfinite(margin), np.maximum(min_margin - margin, 0.0), np.inf)
    order = np.lexsort((np.where(feasible, obj, violation), ~feasible))
    values = np.array([space.values(xi) for xi in x])
    verified, after = [], None
    for rank, i in enumerate(order[:max(verify, int(compare))]):
        rec = _record(space.point(x[i]).replace(eps=0.0), np.asarray(y[i]), settings)
        if rank < verify:
            verified.append(rec["motion"])
        if rank == 0 and compare:
            after = rec
    before = _record(params.replace(eps=0.0), None, settings) if compare else None
    units = tuple(DESIGN_UNITS[k] if si else "" for k, si in zip(names, space.si))
    return OptimizeResult(
        names=names, objective_name=objective, x=x[order], x0=x0[order], objective=obj[order], margin=margin[order],
        feasible=feasible[order], history=hist[:, order], verified=tuple(verified), evaluations=evaluations,
        units=units, bounds=box, min_margin=float(min_margin), fields=space.fields, values=values[order],
        before=before, after=after, base=params, design=design, settings=settings,
        seconds=time.perf_counter() - t_start,
    )  # fmt: skip
