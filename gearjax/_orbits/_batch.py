"""Orbits and Lyapunov exponents of chosen points of a sweep's batch, as the analysis
of a sweep runs them: padded to a few sizes, sharded over devices, the batch's
integrations together in the fused kernels ([`batched_map`][])."""

from __future__ import annotations

import dataclasses
import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._model import SCALAR_NAMES, WAVEFORM_NAMES, GearParams, _unchecked
from ._batched_map import batched_map, one_at_a_time, sharded
from ._lyapunov import gear_exponents
from ._multipliers import bifurcation_type, sorted_eigenvalues
from ._shooting import Shooting


def _pad_to(idx: np.ndarray, n_devices: int, size: int | None = None) -> np.ndarray:
    """`idx` padded (repeating its last entry) to `size` entries (default: a power of
    two), a multiple of `n_devices`: calls of one size share one compilation."""
    size = max(len(idx), size or 1 << max(len(idx) - 1, 0).bit_length(), n_devices)
    size = -(-size // n_devices) * n_devices
    extra = size - len(idx)
    return np.concatenate([idx, np.repeat(idx[-1:], extra)]) if extra else idx


def host_params(params: GearParams, n: int) -> GearParams:
    """`params` broadcast to `(n,)` as NumPy arrays, on the host: no eager JAX operation
    (each would compile a program for its shape, and callers take batches of many sizes)."""
    out = {k: np.broadcast_to(np.asarray(getattr(params, k)), (n,)) for k in SCALAR_NAMES}
    for k in WAVEFORM_NAMES:
        v = np.asarray(getattr(params, k))
        out[k] = np.broadcast_to(v, (n,) + v.shape[-1:])
    return _unchecked(out)


def _take(params: GearParams, idx: np.ndarray, dtype) -> GearParams:
    """The points `idx` (repeats allowed) of a batch, in `dtype`, cut on the host."""
    host = host_params(params, params.batch_shape[0])
    return jax.tree.map(lambda a: np.asarray(a[idx], dtype=np.dtype(dtype)), host)


class _FusedMap(eqx.Module):
    """$P^n$ of [`batched_map`][] as `fn(y, (p, n))` for [`Shooting.solve`][]."""

    settings: object = eqx.field(static=True)

    def __call__(self, y, args):
        p, n = args
        return batched_map(self.settings)[0](p, y, n)


def orbit_batch_program(settings, shooting):
    """`f(p, y0, period)`: the orbits of a batch of points, before [`sharded`][] splits
    it over devices."""

    def f(p, y0, period):
        def one(p, y, n):
            sol = shooting.solve(_FusedMap(settings), y, (p, n))
            return sol.value, sol.ok, one_at_a_time(sorted_eigenvalues)(sol.monodromy)[0]

        y, ok, mu = jax.vmap(one)(p, y0, period)
        return y, ok, mu, bifurcation_type(mu)

    return f


@functools.lru_cache(maxsize=16)
def _orbit_batch_function(settings, n_devices, shooting):
    f = orbit_batch_program(settings, shooting)
    return sharded(f, n_devices, f"{__name__}.orbits_of_batch({settings!r}, {shooting!r})")


def orbits_of_batch(params, y0, period, which, settings, n_devices=1, *, shooting: Shooting = Shooting(), pad=None):
    """[`Shooting`][] (Newton or the chord method) for the points `which` of a batch
    `(B,)`, each with its own period `period[i]` (from `y0[i]`), through
    [`batched_map`][]: the batch's integrations run together in the fused kernels.
    **Returns** `(y, converged, critical multiplier, its type)` for those points.
    `pad`: run `pad` lanes (one compilation per size)."""
    dtype = settings.jnp_dtype
    idx = _pad_to(np.asarray(which), n_devices, pad)
    # LU one matrix at a time whatever n_devices, so that the results do not depend on it.
    shooting = dataclasses.replace(shooting, one_at_a_time=True)
    f = _orbit_batch_function(settings, n_devices, shooting)
    out = f(_take(params, idx, dtype), jnp.asarray(np.asarray(y0)[idx], dtype),
            np.asarray(np.asarray(period)[idx], np.int32))  # fmt: skip
    return tuple(np.asarray(a)[: len(which)] for a in out)


@functools.lru_cache(maxsize=16)
def _lyapunov_batch_function(n_periods, settings, n_devices):
    def f(p, y0):
        return jax.vmap(lambda p, y: gear_exponents(settings, p, y, n_transient=0, n_record=n_periods)[0])(p, y0)

    return sharded(f, n_devices, f"{__name__}.lyapunov_of_batch({n_periods}, {settings!r})")


def lyapunov_of_batch(params, y0, which, n_periods, settings, n_devices=1, pad=None):
    """The largest Lyapunov exponent of the points `which` of a batch, from `y0`."""
    dtype = settings.jnp_dtype
    idx = _pad_to(np.asarray(which), n_devices, pad)
    f = _lyapunov_batch_function(int(n_periods), settings, n_devices)
    return np.asarray(f(_take(params, idx, dtype), jnp.asarray(np.asarray(y0)[idx], dtype)))[: len(which)]


@functools.lru_cache(maxsize=16)
def _sections_batch_function(n_transient, n_record, settings, n_devices):
    from .._integrate import poincare_batch

    def f(p, y0):
        s = poincare_batch(p, y0, n_transient, n_record, settings)
        return s.samples, s.final_state, s.status

    return sharded(f, n_devices, f"{__name__}.sections_of_batch({n_transient}, {n_record}, {settings!r})")


def sections_of_batch(params, y0, which, n_transient, n_record, settings, n_devices=1, pad=None):
    """The stroboscopic sections ([`gearjax.poincare_batch`][], every state entry) of
    the points `which` of a batch `(B,)`, from `y0[which]`: `n_transient` periods, then
    `n_record` recorded. **Returns** `(samples, final_state, status)` for those points,
    `(len(which), n_record, 34)`, `(len(which), 34)`, `(len(which),)`."""
    dtype = settings.jnp_dtype
    idx = _pad_to(np.asarray(which), n_devices, pad)
    f = _sections_batch_function(int(n_transient), int(n_record), settings, n_devices)
    out = f(_take(params, idx, dtype), jnp.asarray(np.asarray(y0)[idx], dtype))
    return tuple(np.asarray(a)[: len(which)] for a in out)
