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


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def _fixed_jvp(fn, y, args):
    p, n, _ = args
    return fn(y, (p, n))


@_fixed_jvp.defjvp
def _fixed_jvp_rule(fn, primals, tangents):
    y, args = primals
    dy, _ = tangents
    return _fixed_jvp(fn, y, args), args[2] @ dy


class _ChordMap(eqx.Module):
    """[`_FusedMap`][] whose derivative is the fixed matrix `args[2]` (the monodromy at
    the start): the chord method's iterations integrate the state alone."""

    settings: object = eqx.field(static=True)

    def __call__(self, y, args):
        return _fixed_jvp(_FusedMap(self.settings), y, jax.lax.stop_gradient(args))


#: Whether [`orbits_of_batch`][] keeps the monodromy matrix at the start as the orbit's
#: where the chord method moved the state by at most [`REUSE_TOL`][] (one Jacobian a
#: point instead of two); False computes it again at every orbit found.
REUSE_START = True
#: The largest move of the chord method, relative to $1 + \max|y|$, with which the
#: start's monodromy is kept: the multipliers' error is first order in it. Measured on
#: the 10^4 points of a chart of (omega, F_e): the largest multiplier within 5.1e-10
#: (relative) of the one at the orbit found, the classes, periods and bifurcation types
#: the same (a 1e-10 tolerance gave 6.6e-9 on 256 period-1 points).
REUSE_TOL = 1e-11


def orbit_batch_program(settings, shooting, reuse: bool | None = None):
    """`f(p, y0, period)`: the orbits of a batch of points, before [`sharded`][] splits
    it over devices: `(y, ok, critical multiplier, its type, fresh)`, `fresh` where the
    monodromy must be computed again at `y` ([`monodromy_batch_program`][]): the chord
    method from the start's monodromy moved the state by more than [`REUSE_TOL`][]."""
    reuse = (REUSE_START if reuse is None else reuse) and shooting.chord

    def f(p, y0, period):
        def one(p, y, n):
            if not reuse:
                sol = shooting.solve(_FusedMap(settings), y, (p, n))
                return sol.value, sol.ok, one_at_a_time(sorted_eigenvalues)(sol.monodromy)[0], jnp.zeros((), bool)
            M = jax.jacfwd(lambda y: _FusedMap(settings)(y, (p, n)))(y)
            sol = shooting.solve(_ChordMap(settings), y, (p, n, M), monodromy=False)
            moved = jnp.max(jnp.abs(sol.value - y)) / (1.0 + jnp.max(jnp.abs(y)))
            ok = sol.ok & jnp.all(jnp.isfinite(M))
            return sol.value, ok, one_at_a_time(sorted_eigenvalues)(M)[0], ok & (moved > REUSE_TOL)

        y, ok, mu, fresh = jax.vmap(one)(p, y0, period)
        return y, ok, mu, bifurcation_type(mu), fresh

    return f


def monodromy_batch_program(settings):
    """`f(p, y, period)`: the critical multiplier and its type at the orbits `y`."""

    def f(p, y, period):
        def one(p, y, n):
            M = jax.jacfwd(lambda y: _FusedMap(settings)(y, (p, n)))(y)
            return one_at_a_time(sorted_eigenvalues)(M)[0], jnp.all(jnp.isfinite(M))

        mu, finite = jax.vmap(one)(p, y, period)
        return mu, bifurcation_type(mu), finite

    return f


@functools.lru_cache(maxsize=16)
def _monodromy_batch_function(settings, n_devices):
    return sharded(monodromy_batch_program(settings), n_devices, f"{__name__}.monodromies_of_batch({settings!r})")


@functools.lru_cache(maxsize=16)
def _orbit_batch_function(settings, n_devices, shooting, reuse):
    f = orbit_batch_program(settings, shooting, reuse)
    return sharded(f, n_devices, f"{__name__}.orbits_of_batch({settings!r}, {shooting!r}, reuse={reuse})")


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
    f = _orbit_batch_function(settings, n_devices, shooting, bool(REUSE_START))
    p, n = _take(params, idx, dtype), np.asarray(np.asarray(period)[idx], np.int32)
    y, ok, mu, kind, fresh = (np.array(a) for a in f(p, jnp.asarray(np.asarray(y0)[idx], dtype), n))
    todo = np.flatnonzero(fresh[: len(which)])
    if len(todo):  # the monodromy again at the orbits the chord method moved to, in a batch of their own
        sub = _pad_to(todo, n_devices, min(len(idx), 1 << max(len(todo) - 1, 0).bit_length()))
        g = _monodromy_batch_function(settings, n_devices)
        m2, k2, fin = g(jax.tree.map(lambda a: a[sub], p), jnp.asarray(y[sub], dtype), n[sub])
        k = len(todo)
        mu[todo], kind[todo] = np.asarray(m2)[:k], np.asarray(k2)[:k]
        ok[todo] &= np.asarray(fin)[:k]
    return tuple(a[: len(which)] for a in (y, ok, mu, kind))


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
