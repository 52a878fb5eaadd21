"""The stability margin $1 - \\max_i|\\mu_i|$ of a periodic orbit, differentiable:
the orbit implicitly (the one [`Shooting`][] solver, optimistix's `ImplicitAdjoint`),
the critical multiplier by eigenvalue perturbation ([`critical_multiplier`][])."""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
from jax.custom_derivatives import SymbolicZero
from jaxtyping import Array, ArrayLike, Float

from .._compat import renamed
from .._integrate import SolverSettings, StaticMap
from .._model import N_STATE, GearParams, _cast
from .._orbits import (
    MOVED_INTO_SHOOTING,
    Shooting,
    cacheable,
    check_params,
    check_period,
    check_shooting,
    critical_multiplier,
    map_points,
    settle,
)
from ._forward import active_fields, apply_jacobian, value_and_jacobian, zero_tangent
from ._static import prepare

DEFAULT_SHOOTING = Shooting()
"""The shooting solver of the searches (its defaults)."""


class Settled(eqx.Module):
    """A solved orbit: its state `y` (differentiable implicitly), whether it was
    accepted, and the solver's iterations."""

    y: Array
    converged: Array
    newton_steps: Array


def settled(p, y0, fn: StaticMap, shooting: Shooting) -> Settled:
    """The orbit of the static-step map `fn` at `p`, from `y0`."""
    sol = shooting.solve(fn, y0, p, monodromy=False)
    return Settled(sol.value, sol.ok, sol.num_steps)


def margin(p, s: Settled, fn: StaticMap):
    """$1 - |\\mu|$ of the critical multiplier of the orbit `s`."""
    return 1.0 - critical_multiplier(fn, s.y, p)[0]


def _default_start(params, y0, settings, n_settle=300):
    """The Newton start: `y0`, or the state after `n_settle` periods (not differentiated)."""
    dtype = settings.jnp_dtype
    if y0 is None:
        return jax.lax.stop_gradient(settle(jax.lax.stop_gradient(params), n_periods=n_settle, settings=settings))
    y0 = jnp.asarray(y0, dtype)
    if y0.shape[-1:] != (N_STATE,):
        raise ValueError(f"y0 must have a last axis of length {N_STATE}, got shape {y0.shape}")
    return jnp.broadcast_to(y0, params.batch_shape + (N_STATE,))


def orbit_function(fn, params, period, y0, settings, n_steps, shooting: Shooting | None):
    """`fn(p, settled, map)` of the orbit of every point of `params` (`vmap`ped over a
    batch); NaN where the orbit was not found.

    Differentiable in `params` by its forward-mode Jacobian ([`value_and_jacobian`][]),
    computed by one compiled program: the rule of `jax.jvp` sits here, outside `jit`,
    so that `jax.grad` called eagerly (a notebook's `jax.grad(stability_margin)(p)`)
    runs that program and a product with the tangent, instead of linearising the
    traced solve operation by operation (which took most of a minute)."""
    check_params(params)
    period = check_period(period)
    settings, n = prepare(params, settings, n_steps)
    shooting = check_shooting(shooting)
    start = _default_start(params, y0, settings)
    p = _cast(params, settings.jnp_dtype)
    return _orbit_value(fn, StaticMap.of(settings, period, n), shooting, p, start)


@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 1, 2))
def _orbit_value(fn, pmap, shooting, p, start):
    return _orbit_function_jit(fn, p, start, pmap, shooting, None)


def _orbit_value_jvp(fn, pmap, shooting, primals, tangents):
    p, start = primals
    d_leaves = jax.tree.leaves(tangents[0], is_leaf=lambda x: isinstance(x, SymbolicZero))
    active = active_fields(d_leaves)
    if not any(active):
        out = _orbit_value(fn, pmap, shooting, p, start)
        return out, zero_tangent(out)
    out, jac = _orbit_function_jit(fn, p, start, pmap, shooting, active)
    batch = p.batch_shape
    pb = jax.tree.leaves(p.broadcast(batch))
    d_full = [d if isinstance(d, SymbolicZero) else jnp.broadcast_to(d, a.shape) for d, a in zip(d_leaves, pb)]
    return out, apply_jacobian(out, jac, d_full, active, batch_ndim=len(batch))


_orbit_value.defjvp(_orbit_value_jvp, symbolic_zeros=True)


@cacheable
@eqx.filter_jit
def _orbit_function_jit(fn, p, start, pmap, shooting, active):
    """The function of every point (`active` None), or `(value, Jacobian)` in the
    `active` leaves of `p`."""

    def one(p, y0):
        s = settled(p, y0, pmap, shooting)
        out = fn(p, s, pmap)
        return jax.tree.map(lambda a: jnp.where(s.converged, a, jnp.nan), out)

    point = one if active is None else value_and_jacobian(one, active)
    batch = p.batch_shape
    flat = jax.tree.map(lambda a: a.reshape((-1,) + a.shape[len(batch):]), p.broadcast(batch))  # fmt: skip
    out = map_points(point, flat, start.reshape(-1, N_STATE))
    return jax.tree.map(lambda a: a.reshape(batch + a.shape[1:]), out)


@renamed("stability_margin", **MOVED_INTO_SHOOTING)
def stability_margin(
    params: GearParams,
    *,
    period: int = 1,
    y0: Float[ArrayLike, "*batch 34"] | None = None,
    settings: SolverSettings | None = None,
    n_steps: int | None = None,
    shooting: Shooting | None = None,
) -> Float[Array, "*batch"]:
    """$1 - \\max_i |\\mu_i|$ of the period-`period` orbit: positive where it is stable.

    The orbit $y^*$ solves $P^n(y) = y$ (Newton shooting, [`Shooting`][], as
    [`periodic_orbit`][], with optimistix's `ImplicitAdjoint`, so that its derivative is
    $dy^* = -(M - I)^{-1}\\,\\partial_p P^n\\,dp$ and Newton is not unrolled), $M$ the
    monodromy matrix $\\partial P^n/\\partial y$ at $y^*$. The derivative of the critical
    multiplier is $d\\mu = z^T (dM)\\,v / z^T v$ from its right and left eigenvectors,
    $dM$ the derivative of $M$ along $dp$ and $dy^*$ (second derivatives of the map by
    nested forward mode). Forward mode (`jax.jvp`) and reverse mode (`jax.grad`) both
    work, and so does `jax.vmap`; both are computed in forward mode, `jax.grad` by
    applying the forward-mode Jacobian in the fields that carry a tangent (a program
    a third the size of reverse mode through the solve). The margin is continuous in
    the parameters but has a kink where two multipliers exchange the largest modulus.

    **Arguments:**

    - `params`: a [`GearParams`][]: one point (then `jax.grad` gives a `GearParams` of
      derivatives) or a batch (every point is solved, under `jax.vmap`).
    - `period`: the orbit's period in mesh periods.
    - `y0`: the Newton start(s); default the state after 300 mesh periods from
      ``docs/model.md``'s initial state (not differentiated).
    - `settings`: a [`SolverSettings`][] (`method="rk4"`); `n_steps`: RK4 steps per
      mesh period, see [`steps_per_period`][].
    - `shooting`: Newton's options, a [`Shooting`][] (default `Shooting()`).

    **Returns:** the margin (shape: the batch shape); NaN where Newton did not converge.
    """
    return orbit_function(margin, params, period, y0, settings, n_steps, shooting)
