"""Periodic orbits of the stroboscopic map and their Floquet multipliers."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Bool, Complex, Float, Int

from .._compat import renamed
from .._integrate import PeriodMap, SolverSettings, period_map
from .._model import N_STATE, GearParams, default_state
from .._results import Result
from ._cacheable import cacheable
from ._inputs import check_params, check_period, check_settings, check_y0, flat, map_points
from ._multipliers import BIFURCATION_MEANING, bifurcation_type, sorted_eigenvalues
from ._shooting import MOVED_INTO_SHOOTING, Shooting, check_shooting


def settle(params: GearParams, *, n_periods: int = 300, y0=None, settings: SolverSettings | None = None):
    """The state after `n_periods` mesh periods from `y0` (default ``docs/model.md``'s
    initial state), for every point of a batch: a start for [`periodic_orbit`][]."""
    check_params(params)
    settings = check_settings(settings)
    dtype = settings.jnp_dtype
    p, shape = flat(params, dtype)
    y = default_state(p, dtype) if y0 is None else check_y0(y0, shape, dtype).reshape(-1, N_STATE)
    out = _settle_batch(p, y, n_periods, settings)
    return out.reshape(shape + (N_STATE,))


@cacheable
@eqx.filter_jit
def _settle_batch(flat, y, n_periods, settings):
    return map_points(lambda p, y: period_map(p, y, n_periods, settings), flat, y)


class PeriodicOrbit(Result):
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
    - `params`: the parameters; `settings`: the [`SolverSettings`][] (and so the
      model, `model`) of the integration.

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
    settings: SolverSettings | None = eqx.field(static=True, default=None)

    @property
    def result(self):
        """The outcome as the one enumeration of results, [`gearjax.RESULTS`][] (as
        `Orbit.result`): `successful` where the orbit was found, `solver_failed` where
        Newton did not converge (`converged` is the same as a bool)."""
        from .._integrate._outcomes import RESULTS

        return RESULTS.where(self.converged, RESULTS.successful, RESULTS.solver_failed)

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
                f"|mu| = {abs(mu):.6f}; at |mu| = 1 this would be {BIFURCATION_MEANING[kind]}")  # fmt: skip


@cacheable
@eqx.filter_jit
def _orbits(flat, y0, period, settings, shooting):
    def one(p, y):
        sol = shooting.solve(PeriodMap(period, settings), y, p)
        return sol.value, sorted_eigenvalues(sol.monodromy), sol.monodromy, sol.ok, sol.residual

    return map_points(one, flat, y0)


@renamed("periodic_orbit", **MOVED_INTO_SHOOTING)
def periodic_orbit(
    params: GearParams,
    *,
    period: int = 1,
    y0: Float[Array, "*batch 34"] | None = None,
    settings: SolverSettings | None = None,
    shooting: Shooting | None = None,
) -> PeriodicOrbit:
    """The period-`period` orbit of the stroboscopic map, and its Floquet multipliers.

    Newton shooting on $P^n(y) - y = 0$ ([`Shooting`][]), $P^n$ the state after $n$ =
    `period` mesh periods from $\\tau = 0$, with `optimistix.Newton` (the Jacobian of the
    map by forward-mode autodiff through the RK4 integration, the linear solve by
    `lineax`'s LU). The multipliers are the eigenvalues of $\\partial P^n/\\partial y$ at
    the orbit. Newton finds unstable orbits as well as stable ones.

    **Arguments:**

    - `params`: a [`GearParams`][], one point or a batch (every point is solved; the
      batch is `jax.vmap`ped).
    - `period`: the period in mesh periods (an integer >= 1).
    - `y0`: the Newton start(s), `(34,)` or `(*batch, 34)`; default the state after 300
      mesh periods from ``docs/model.md``'s initial state ([`settle`][]).
    - `settings`: a [`SolverSettings`][] (`method="rk4"`); default `SolverSettings()`,
      the sweep's step rule. Its `kernel` is not used: derivatives are taken through
      the JAX step.
    - `shooting`: Newton's options, a [`Shooting`][] (its termination `rtol`, `atol`,
      `max_steps`, or the chord method); default `Shooting()`.

    **Returns:** a [`PeriodicOrbit`][]; `converged` is False where Newton did not
    converge (the other fields are then those of the last iterate).
    """
    period = check_period(period)
    check_params(params)
    settings = check_settings(settings)
    shooting = check_shooting(shooting)
    dtype = settings.jnp_dtype
    p, shape = flat(params, dtype)
    if y0 is None:
        y0 = settle(params, settings=settings)
    y0 = check_y0(y0, shape, dtype).reshape(-1, N_STATE)
    y, mu, m, ok, r = _orbits(p, y0, period, settings, shooting)

    def unflat(a):
        return a.reshape(shape + a.shape[1:])

    return PeriodicOrbit(
        y0=unflat(y), multipliers=unflat(mu), monodromy=unflat(m), converged=unflat(ok), residual=unflat(r),
        params=params, period=period, settings=settings,
    )  # fmt: skip
