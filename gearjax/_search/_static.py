"""Integration with a static number of RK4 steps per mesh period, so that `jax.grad`
differentiates it.

The sweep's integrator takes each point's own number of RK4 steps per mesh period
(a traced trip count), which forward-mode autodiff passes but reverse mode cannot.
The searches use the map's static form, `gearjax._integrate.StaticMap` (of the
settings' model); here: its step count, the checks of a search, and the Poincare
samples of a trajectory with each mesh period a `jax.checkpoint`, so that a reverse
pass over $N$ periods stores $N$ states and recomputes one period at a time.
"""

from __future__ import annotations

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._compat import renamed
from .._integrate import SolverSettings, StaticMap
from .._model import N_STATE, GearParams, _cast, default_state
from .._orbits import check_count, check_params, check_settings


def _is_concrete(x) -> bool:
    try:
        np.asarray(x)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return False
    return True


def steps_per_period(params: GearParams, settings: SolverSettings | None = None, n_steps: int | None = None) -> int:
    """The static number of RK4 steps per mesh period used by the searches.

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


@functools.partial(jax.checkpoint, static_argnums=(2,))
def _one_period(p, y, fn: StaticMap):
    return fn(y, p)


def _trajectory(p: GearParams, y0, n_transient: int, n_record: int, fn: StaticMap):
    y = jax.lax.fori_loop(0, n_transient, lambda _, y: _one_period(p, y, fn), y0) if n_transient else y0

    def record(y, _):
        y = _one_period(p, y, fn)
        return y, y

    return jax.lax.scan(record, y, None, length=n_record)[1]


def prepare(params, settings, n_steps):
    """The checked settings and the static step count of a search."""
    check_params(params)
    settings = check_settings(settings)
    n = steps_per_period(params, settings, n_steps)
    return settings, n


def line_of(params: GearParams, name: str, bounds, settings: SolverSettings, n_steps: int | None):
    """The checked interval of a search along one parameter: `(low, high, value, n)`, the
    bounds (finite, low < high, valid parameter values, containing the point's `value`)
    and the static step count (by default the sweep's rule at the lower bound when `name`
    is `omega`: the largest count over the interval)."""
    try:
        lo, hi = (float(b) for b in bounds)
    except (TypeError, ValueError):
        raise ValueError(f"bounds must be two numbers (low, high), got {bounds!r}") from None
    value = float(getattr(params, name))
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= value <= hi and lo < hi):
        raise ValueError(f"bounds must be finite with low < high and contain {name} = {value:g}, got {bounds!r}")
    for b in (lo, hi):  # the bounds themselves must be valid parameter values
        params.replace(**{name: b})
    if n_steps is None and name == "omega":
        n_steps = int(settings.steps(lo))
    return lo, hi, value, steps_per_period(params, settings, n_steps)


def one_point(params: GearParams, what: str):
    """A `ValueError` unless `params` is one point (scalar leaves)."""
    if params.batch_shape != ():
        raise ValueError(f"{what} takes one parameter point (scalar leaves); params has batch shape "
                         f"{params.batch_shape}: use jax.vmap for batches")  # fmt: skip


@renamed("poincare_samples", n_periods="n_record")
def poincare_samples(
    params: GearParams,
    *,
    n_record: int,
    n_transient: int = 0,
    y0: Float[ArrayLike, "34"] | None = None,
    settings: SolverSettings | None = None,
    n_steps: int | None = None,
) -> Float[Array, "periods 34"]:
    """The Poincare samples of one trajectory, differentiable in reverse mode.

    The state at the end of each of `n_record` mesh periods after `n_transient`
    more, from `y0` at $\\tau = 0$: the same samples as `gearjax.simulate(...).poincare`
    and a sweep's (same RK4 steps), computed by `lax.scan` with a static step count and
    one `jax.checkpoint` per period, so that `jax.grad` of any scalar function of them
    runs, with respect to every field of `params` and to `y0`, in memory that grows by
    one state per period.

    **Arguments:**

    - `params`: one parameter point (scalar leaves); `jax.vmap` for batches.
    - `n_record`: mesh periods recorded; `n_transient`: mesh periods before them.
    - `y0`: the initial state; default ``docs/model.md``'s.
    - `settings`: a [`SolverSettings`][] (`method="rk4"`).
    - `n_steps`: RK4 steps per mesh period (static); default the sweep's rule at the
      concrete `omega` (see [`steps_per_period`][]; needed where `omega` is traced
      below 0.49).

    **Returns:** an array `(n_record, 34)`.
    """
    check_params(params)
    one_point(params, "poincare_samples")
    settings, n = prepare(params, settings, n_steps)
    check_count("n_record", n_record, 1)
    check_count("n_transient", n_transient, 0)
    dtype = settings.jnp_dtype
    p = _cast(params, dtype)
    y0 = default_state(p, dtype) if y0 is None else jnp.asarray(y0, dtype)
    if y0.shape != (N_STATE,):
        raise ValueError(f"y0 must have shape ({N_STATE},), got {y0.shape}")
    return _trajectory_jit(p, y0, int(n_transient), int(n_record), StaticMap.of(settings, 1, n))


@eqx.filter_jit
def _trajectory_jit(p, y0, n_transient, n_record, fn):
    return _trajectory(p, y0, n_transient, n_record, fn)
