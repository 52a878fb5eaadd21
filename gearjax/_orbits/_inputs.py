"""Checks and conversions of the orbit functions' inputs, made in plain Python
before `jit`."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._integrate import SolverSettings
from .._model import N_STATE, GearParams, _cast


def check_period(period) -> int:
    """`period` as an int, or a `ValueError` unless it is an integer >= 1."""
    if isinstance(period, bool) or not isinstance(period, int | np.integer) or period < 1:
        raise ValueError(f"period must be an integer >= 1 (mesh periods), got {period!r}")
    return int(period)


def check_count(name: str, value, low: int) -> int:
    """`value` as an int, or a `ValueError` (naming `name`) unless it is an integer >= `low`."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def check_params(params) -> None:
    """A `TypeError` unless `params` is a [`GearParams`][]."""
    if not isinstance(params, GearParams):
        raise TypeError(f"params must be a GearParams, got {type(params).__name__}")


def check_settings(settings) -> SolverSettings:
    """`settings` (default `SolverSettings()`), which must integrate with fixed steps."""
    settings = SolverSettings() if settings is None else settings
    if not isinstance(settings, SolverSettings):
        raise TypeError(f"settings must be a SolverSettings, got {type(settings).__name__}")
    if settings.method != "rk4":
        raise ValueError("the stroboscopic map is integrated with fixed steps: settings.method must be 'rk4'")
    return settings


def check_y0(y0, batch_shape, dtype):
    """`y0` (finite, last axis 34) broadcast to `batch_shape + (34,)`; None stays None."""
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


def flat(params: GearParams, dtype):
    """The batch flattened to one axis `(B,)`, cast to `dtype`, and its batch shape."""
    shape = params.batch_shape
    b = params.broadcast(shape)
    size = int(np.prod(shape)) if shape else 1
    out = jax.tree.map(lambda a: a.reshape((size,) + a.shape[len(shape) :]), b)
    return _cast(out, dtype), shape


def map_points(fn, *args):
    """`jax.vmap(fn)(*args)` over the leading axis of `args`; for a batch of one, `fn`
    of that point with the axis put back. `vmap` of a loop batches its body until the
    batched carries settle, which for the integration loops inside a Newton solve costs
    seconds of tracing; one point (the common call) needs none of it."""
    if jax.tree.leaves(args)[0].shape[0] == 1:
        out = fn(*jax.tree.map(lambda a: a[0], args))
        return jax.tree.map(lambda a: a[None], out)
    return jax.vmap(fn)(*args)
