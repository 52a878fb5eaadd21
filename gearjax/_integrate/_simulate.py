"""[`simulate`][]: one parameter point integrated over whole mesh periods, with dense
output ([`Orbit`][])."""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from .._compat import renamed
from .._model import N_STATE, GearParams, _cast, default_state, hold_state, vector_field
from .._results import Result
from ._mesh import MeshMeasures, orbit_measures_of_samples
from ._period_map import period_steps
from ._settings import SolverSettings, check_count, check_state, with_model
from ._status import update_status

if TYPE_CHECKING:
    from ._outcomes import RESULTS


class Orbit(Result):
    """The time history of one parameter point, from [`simulate`][].

    **Fields:**

    - `ts`: the sample times, `n_periods * samples_per_period + 1` of them.
    - `ys`: the state at `ts`, shape `(len(ts), 34)`.
    - `poincare`: the state at the end of each period, shape `(n_periods, 34)`.
    - `status`: the status code, 0 when the solve succeeded (see `gearjax.STATUS_NAMES`;
      `result` gives it as a [`RESULTS`][] item).
    - `params`, `settings`: what produced it; `samples_per_period`.
    """

    ts: Float[Array, " samples"]
    ys: Float[Array, "samples 34"]
    poincare: Float[Array, "periods 34"]
    status: Int[Array, ""]
    params: GearParams
    settings: SolverSettings = eqx.field(static=True)
    samples_per_period: int = eqx.field(static=True)
    tau0: float = eqx.field(static=True)

    @property
    def mesh_period(self):
        """The mesh period $2\\pi/\\omega$ in dimensionless time (the forcing's period, not
        the period of the motion: see `gearjax.period` for that)."""
        return 2 * jnp.pi / self.params.omega

    @property
    def period(self):
        """Deprecated name of `mesh_period`."""
        warnings.warn("Orbit.period is now Orbit.mesh_period", DeprecationWarning, stacklevel=2)
        return self.mesh_period

    @property
    def result(self) -> RESULTS:
        """The outcome as a [`RESULTS`][] item."""
        from ._outcomes import status_result

        return status_result(self.status)

    @renamed("Orbit.mesh_measures", n_periods="n_record")
    def mesh_measures(self, n_record: int | None = None) -> MeshMeasures:
        """The [`MeshMeasures`][] of the last `n_record` periods (default: all).

        With fixed RK4 steps (the default), those periods are integrated again from the
        orbit's state at their start with the observations after every step, as
        [`gearjax.mesh_measures`][] and sweeps take them (the sweep's step rule; the
        same trajectory to the integration's accuracy). With `"adaptive"` settings they
        are taken from the orbit's samples (the same accumulators, updated at every
        sample)."""
        total = (len(self.ts) - 1) // self.samples_per_period
        n = total if n_record is None else int(n_record)
        if not 1 <= n <= total:
            raise ValueError(f"n_record must be between 1 and the orbit's {total} periods, got {n_record!r}")
        if self.settings.method != "rk4":
            return orbit_measures_of_samples(
                self.ys, self.ts, self.params, self.samples_per_period, n, self.settings
            )
        from ._section import poincare_batch

        start = len(self.ts) - 1 - n * self.samples_per_period
        dtype = self.settings.jnp_dtype
        p = jax.tree.map(lambda a: jnp.asarray(a, dtype)[None], self.params)
        y = jnp.asarray(self.ys[start], dtype)[None]
        _, _, status, acc = poincare_batch(p, y, 0, n, self.settings, (0,), tau0=float(self.ts[start]),
                                           observe=True)  # fmt: skip
        m = MeshMeasures.of_run(acc, status, n, np.asarray(p.omega), np.asarray(p.F_M), self.settings)
        return jax.tree.map(lambda a: a[0], m)


def simulate(
    params: GearParams,
    *,
    n_periods: int,
    y0: Float[ArrayLike, "34"] | None = None,
    samples_per_period: int = 64,
    settings: SolverSettings = SolverSettings(),
    tau0: float = 0.0,
    model: str | None = None,
) -> Orbit:
    """Integrate one parameter point over whole mesh periods.

    **Arguments:**

    - `params`: one parameter point (scalar leaves).
    - `n_periods`: how many mesh periods $2\\pi/\\omega$ to integrate.
    - `y0`: the initial state; default ``docs/model.md``'s (engaged at rest, X = B + F_M).
    - `samples_per_period`: dense samples per period in `ys` (default 64). With
      `"rk4"` the step count per period is rounded up to a multiple of it.
    - `settings`: a [`SolverSettings`][]; default fixed-step RK4.
    - `tau0`: start time; the Poincare section is at `tau0 + k T`.
    - `model`: `"full"`, `"bending-torsion"` or `"torsional"`; short for
      `settings=SolverSettings(..., model=model)` (default: `settings.model`). The
      removed DOFs of `y0` are set to zero and stay there.

    **Returns:** an [`Orbit`][] with `ts`, `ys`, `poincare` and `status`.
    """
    settings = with_model(settings, model)
    if not isinstance(params, GearParams):
        raise TypeError(f"params must be a GearParams, got {type(params).__name__}")
    if params.batch_shape != ():
        raise ValueError(
            f"simulate takes one parameter point; params has batch shape {params.batch_shape} "
            "(use gearjax.sweep for batches)"
        )
    check_count("n_periods", n_periods, 1)
    check_count("samples_per_period", samples_per_period, 1)
    if not np.isfinite(tau0):
        raise ValueError(f"tau0 must be finite, got {tau0!r}")
    dtype = settings.jnp_dtype
    y0 = default_state(params, dtype) if y0 is None else jnp.asarray(check_state(y0), dtype)
    y0 = hold_state(y0, settings.model, axis=-1)
    if settings.method == "rk4":
        ts, ys, status = _simulate_rk4(params, y0, n_periods, samples_per_period, settings, tau0)
    else:
        ts, ys, status = _simulate_adaptive(params, y0, n_periods, samples_per_period, settings, tau0)
    return Orbit(
        ts=ts,
        ys=ys,
        poincare=ys[samples_per_period::samples_per_period],
        status=status,
        params=params,
        settings=settings,
        samples_per_period=samples_per_period,
        tau0=float(tau0),
    )


@eqx.filter_jit
def _simulate_rk4(params, y0, n_periods, spp, settings, tau0):
    dtype = y0.dtype
    p = _cast(params, dtype)
    T = 2 * jnp.pi / p.omega
    n = settings.steps(p.omega, multiple=spp)
    h = T / n.astype(dtype)
    sub = n // spp
    t0 = jnp.asarray(tau0, dtype)
    k = jnp.arange(spp, dtype=dtype)

    def period(carry, _):
        y, status = carry

        def sample(y, j):
            y = period_steps(p, y, t0 + j * sub.astype(dtype) * h, h, sub, sub, settings.model)
            return y, y

        y, ys = jax.lax.scan(sample, y, k)
        status = update_status(status, y, settings.divergence)
        return (y, status), ys

    (_, status), ys = jax.lax.scan(period, (y0, jnp.asarray(0, jnp.int32)), None, length=n_periods)
    ys = jnp.concatenate([y0[None], ys.reshape(-1, N_STATE)])
    ts = t0 + T * jnp.arange(n_periods * spp + 1, dtype=dtype) / spp
    return ts, ys, status


@eqx.filter_jit
def _simulate_adaptive(params, y0, n_periods, spp, settings, tau0):
    import diffrax  # loaded only for the adaptive method (the rk4 path does not need it)

    from ._outcomes import status_code

    dtype = y0.dtype
    p = _cast(params, dtype)
    T = 2 * jnp.pi / p.omega
    t0 = jnp.asarray(tau0, dtype)
    ts = t0 + T * jnp.arange(n_periods * spp + 1, dtype=dtype) / spp
    period_ends = t0 + T * jnp.arange(1, n_periods + 1, dtype=dtype)
    controller = diffrax.ClipStepSizeController(
        diffrax.PIDController(rtol=settings.rtol, atol=settings.atol), step_ts=period_ends
    )
    model = settings.model
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(lambda t, y, p: vector_field(t, y, p, model)),
        diffrax.Dopri8(),
        t0,
        ts[-1],
        T / 64,
        y0,
        args=p,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=controller,
        max_steps=settings.max_steps,
        throw=False,
    )
    status = status_code(sol.result)
    status = update_status(status, sol.ys[-1], settings.divergence)
    return ts, sol.ys, status.astype(jnp.int32)
