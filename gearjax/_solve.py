"""Integration over whole mesh periods and the stroboscopic (Poincare) section.

Two integrators share one interface, [`SolverSettings`][]:

- `"rk4"` (the default): the classical fourth-order Runge-Kutta method, written to
  diffrax's solver interface as [`RK4`][] with its four stages unrolled, driven with a
  whole number of steps per mesh period. The step follows the point's own period:
  $n = \\max(n_\\min, \\lceil T / h_\\max \\rceil)$ steps of $T / n$, with
  $T = 2\\pi/\\omega$, so a sweep over `omega` is equally accurate at both ends, and the
  Poincare samples fall exactly on step boundaries. Each period is integrated in its
  own local time $[\\tau_0, \\tau_0 + T]$ (the equations are $T$-periodic in time), which
  keeps the forcing phase accurate in float32 over thousands of periods.
- `"adaptive"`: diffrax's `Dopri8` with a PID step-size controller, landing exactly on
  the period boundaries. Slower; for exact backlash (`eps = 0`) and for references.
"""

from __future__ import annotations

from typing import ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from ._model import N_STATE, GearParams, _cast, default_state, vector_field

# Per-point status codes, stored with every result.
STATUS_OK = 0
STATUS_NONFINITE = 1
STATUS_DIVERGED = 2
STATUS_MAX_STEPS = 3
STATUS_SOLVER_FAILED = 4
STATUS_NAMES = {
    STATUS_OK: "ok",
    STATUS_NONFINITE: "non-finite state",
    STATUS_DIVERGED: "diverged (|state| above the divergence bound)",
    STATUS_MAX_STEPS: "step limit reached",
    STATUS_SOLVER_FAILED: "solver failed",
}


class RK4(diffrax.AbstractSolver):
    """The classical 4-stage, 4th-order Runge-Kutta method, stages unrolled.

    A fixed-step diffrax solver: use it with `diffrax.ConstantStepSize`, or drive
    `step` directly. Linear interpolation for dense output.
    """

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar = diffrax.LocalLinearInterpolation

    def order(self, terms):
        return 4

    def init(self, terms, t0, t1, y0, args):
        return None

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        del solver_state, made_jump
        h = t1 - t0
        half = 0.5 * h
        tm = t0 + half
        k1 = terms.vf(t0, y0, args)
        k2 = terms.vf(tm, y0 + half * k1, args)
        k3 = terms.vf(tm, y0 + half * k2, args)
        k4 = terms.vf(t1, y0 + h * k3, args)
        y1 = y0 + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        return y1, None, dict(y0=y0, y1=y1), None, diffrax.RESULTS.successful

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)


class SolverSettings(eqx.Module):
    """How the equations are integrated.

    **Arguments:**

    - `method`: `"rk4"` (fixed steps per period, the default) or `"adaptive"`
      (diffrax `Dopri8` with a PID controller).
    - `steps_per_period`: with `"rk4"`, the least number of steps per mesh period
      (default 256).
    - `max_step`: with `"rk4"`, the largest step in dimensionless time (default 0.05):
      at low `omega` the period is long and the step count grows as $T/h_\\max$.
    - `rtol`, `atol`: with `"adaptive"`, the controller's tolerances (default 1e-10).
    - `max_steps`: with `"adaptive"`, the step limit of one solve (default 10^7).
    - `divergence`: a state entry larger than this in magnitude marks the point as
      diverged (default 1e6).
    - `dtype`: `"float64"` (default) or `"float32"`, the dtype of the state.

    With the defaults and the reference parameters (`eps = 0.01`), Poincare samples at
    period-1 points are within 1e-6 of a converged solution; see
    ``benchmarks/accuracy.py`` and ``tests/test_solve.py``.
    """

    method: str = eqx.field(static=True, default="rk4")
    steps_per_period: int = eqx.field(static=True, default=256)
    max_step: float = eqx.field(static=True, default=0.05)
    rtol: float = eqx.field(static=True, default=1e-10)
    atol: float = eqx.field(static=True, default=1e-10)
    max_steps: int = eqx.field(static=True, default=10_000_000)
    divergence: float = eqx.field(static=True, default=1e6)
    dtype: str = eqx.field(static=True, default="float64")

    def __check_init__(self):
        if self.method not in ("rk4", "adaptive"):
            raise ValueError(f"method must be 'rk4' or 'adaptive', got {self.method!r}")
        if not (isinstance(self.steps_per_period, int | np.integer) and self.steps_per_period >= 1):
            raise ValueError(f"steps_per_period must be a positive integer, got {self.steps_per_period!r}")
        for name in ("max_step", "rtol", "atol", "divergence"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive finite number, got {v!r}")
        if not (isinstance(self.max_steps, int | np.integer) and self.max_steps >= 1):
            raise ValueError(f"max_steps must be a positive integer, got {self.max_steps!r}")
        if self.dtype not in ("float64", "float32"):
            raise ValueError(f"dtype must be 'float64' or 'float32', got {self.dtype!r}")

    @property
    def jnp_dtype(self):
        return jnp.float64 if self.dtype == "float64" else jnp.float32

    def steps(self, omega: ArrayLike, multiple: int = 1) -> Int[Array, "*batch"]:
        """RK4 steps per mesh period at `omega`, rounded up to a multiple of `multiple`."""
        omega = jnp.asarray(omega)
        n = jnp.maximum(self.steps_per_period, jnp.ceil(2 * jnp.pi / (omega * self.max_step)))
        n = multiple * jnp.ceil(n / multiple)
        return n.astype(jnp.int32)


_TERM = diffrax.ODETerm(vector_field)
_RK4 = RK4()


def _period_step_loop(p: GearParams, y, t0, h, n):
    """`n` RK4 steps of size `h` from local time `t0`."""

    def body(i, y):
        t = t0 + i.astype(h.dtype) * h
        return _RK4.step(_TERM, t, t + h, y, p, None, False)[0]

    return jax.lax.fori_loop(0, n, body, y)


def _update_status(status, y, divergence):
    finite = jnp.all(jnp.isfinite(y))
    big = jnp.max(jnp.abs(jnp.where(finite, y, 0.0))) > divergence
    code = jnp.where(~finite, STATUS_NONFINITE, jnp.where(big, STATUS_DIVERGED, STATUS_OK))
    return jnp.where(status == STATUS_OK, code, status)


def poincare_point(
    params: GearParams,
    y0: Float[Array, "34"],
    n_transient: int,
    n_record: int,
    settings: SolverSettings,
    components: tuple[int, ...] | None = None,
    tau0: float = 0.0,
):
    """The stroboscopic section of one parameter point, with fixed RK4 steps.

    Integrates `n_transient + n_record` periods from `y0` (at time `tau0`) and
    returns `(samples, final_state, status)`: the state (or its `components`) at the
    end of each of the last `n_record` periods, the state at the end, and the status
    code. A point that goes non-finite or diverges gets NaN samples from then on.
    Pure JAX; `vmap` it for a batch (each point keeps its own step count).
    """
    dtype = y0.dtype
    p = _cast(params, dtype)
    T = 2 * jnp.pi / p.omega
    n = settings.steps(p.omega)
    h = T / n.astype(dtype)
    t0 = jnp.asarray(tau0, dtype)
    bound = settings.divergence

    def period(carry):
        y, status = carry
        y = _period_step_loop(p, y, t0, h, n)
        status = _update_status(status, y, bound)
        y = jnp.where(status == STATUS_OK, y, jnp.nan)
        return y, status

    carry = (y0, jnp.asarray(STATUS_OK, jnp.int32))
    carry = jax.lax.fori_loop(0, n_transient, lambda _, c: period(c), carry)

    def record(c, _):
        c = period(c)
        y = c[0]
        return c, (y if components is None else y[jnp.asarray(components)])

    (y_end, status), samples = jax.lax.scan(record, carry, None, length=n_record)
    return samples, y_end, status


class Orbit(eqx.Module):
    """The time history of one parameter point, from [`simulate`][].

    **Fields:**

    - `ts`: the sample times, `n_periods * samples_per_period + 1` of them.
    - `ys`: the state at `ts`, shape `(len(ts), 34)`.
    - `poincare`: the state at the end of each period, shape `(n_periods, 34)`.
    - `status`: 0 when the solve succeeded (see `gearjax.STATUS_NAMES`).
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
    def period(self):
        """The mesh period $2\\pi/\\omega$ in dimensionless time."""
        return 2 * jnp.pi / self.params.omega


def _check_state(y0, name="y0") -> np.ndarray:
    arr = np.asarray(y0, dtype=np.float64)
    if arr.shape[-1:] != (N_STATE,):
        raise ValueError(f"{name} must have a last axis of length {N_STATE}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (it holds NaN or inf)")
    return arr


def _check_count(name, value, minimum):
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")


def simulate(
    params: GearParams,
    *,
    n_periods: int,
    y0: Float[ArrayLike, "34"] | None = None,
    samples_per_period: int = 64,
    settings: SolverSettings = SolverSettings(),
    tau0: float = 0.0,
) -> Orbit:
    """Integrate one parameter point over whole mesh periods.

    **Arguments:**

    - `params`: one parameter point (scalar leaves).
    - `n_periods`: how many mesh periods $2\\pi/\\omega$ to integrate.
    - `y0`: the initial state; default ``MODEL.md``'s (engaged at rest, X = B + F_M).
    - `samples_per_period`: dense samples per period in `ys` (default 64). With
      `"rk4"` the step count per period is rounded up to a multiple of it.
    - `settings`: a [`SolverSettings`][]; default fixed-step RK4.
    - `tau0`: start time; the Poincare section is at `tau0 + k T`.

    **Returns:** an [`Orbit`][] with `ts`, `ys`, `poincare` and `status`.
    """
    if not isinstance(params, GearParams):
        raise TypeError(f"params must be a GearParams, got {type(params).__name__}")
    if params.batch_shape != ():
        raise ValueError(
            f"simulate takes one parameter point; params has batch shape {params.batch_shape} "
            "(use gearjax.sweep for batches)"
        )
    _check_count("n_periods", n_periods, 1)
    _check_count("samples_per_period", samples_per_period, 1)
    if not np.isfinite(tau0):
        raise ValueError(f"tau0 must be finite, got {tau0!r}")
    dtype = settings.jnp_dtype
    y0 = default_state(params, dtype) if y0 is None else jnp.asarray(_check_state(y0), dtype)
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
            y = _period_step_loop(p, y, t0 + j * sub.astype(dtype) * h, h, sub)
            return y, y

        y, ys = jax.lax.scan(sample, y, k)
        status = _update_status(status, y, settings.divergence)
        return (y, status), ys

    (_, status), ys = jax.lax.scan(period, (y0, jnp.asarray(0, jnp.int32)), None, length=n_periods)
    ys = jnp.concatenate([y0[None], ys.reshape(-1, N_STATE)])
    ts = t0 + T * jnp.arange(n_periods * spp + 1, dtype=dtype) / spp
    return ts, ys, status


@eqx.filter_jit
def _simulate_adaptive(params, y0, n_periods, spp, settings, tau0):
    dtype = y0.dtype
    p = _cast(params, dtype)
    T = 2 * jnp.pi / p.omega
    t0 = jnp.asarray(tau0, dtype)
    ts = t0 + T * jnp.arange(n_periods * spp + 1, dtype=dtype) / spp
    period_ends = t0 + T * jnp.arange(1, n_periods + 1, dtype=dtype)
    controller = diffrax.ClipStepSizeController(
        diffrax.PIDController(rtol=settings.rtol, atol=settings.atol), step_ts=period_ends
    )
    sol = diffrax.diffeqsolve(
        _TERM,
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
    status = jnp.where(
        sol.result == diffrax.RESULTS.successful,
        STATUS_OK,
        jnp.where(sol.result == diffrax.RESULTS.max_steps_reached, STATUS_MAX_STEPS, STATUS_SOLVER_FAILED),
    )
    status = _update_status(status, sol.ys[-1], settings.divergence)
    return ts, sol.ys, status.astype(jnp.int32)
