"""The gear model's RK4 step as JAX operations: [`phase_state`][] (the forcing phase a
step carries) and [`gear_rk4_step`][] (one step, one `jax.jit` function). Every JAX-step
loop calls these; the diffrax solver classes of `_solvers` wrap them."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from .. import _model, _rk4
from .._model import GearParams


def phase_state(p: GearParams, t0, h):
    """`(cos, sin)` of $\\omega t_0$ and of the half-step angle $\\omega h / 2$."""
    th = p.omega * t0
    half = 0.5 * p.omega * h
    return jnp.cos(th), jnp.sin(th), jnp.cos(half), jnp.sin(half)


def gear_rk4_step(p, wave, y, h, c, s, ch, sh, model, rolled=True):
    """One RK4 step of the model's `phase_vector_field` (looked up at call time, so a
    changed model is the model stepped): `gearjax._rk4.rolled_phase_step` (the stages
    as a loop over one evaluation), or with `rolled=False` `gearjax._rk4.phase_step`
    (the stages written out: a program four times larger that runs about twice as
    fast, for long forward-only integrations of batches).

    The step is one `jax.jit` function, called from every loop that steps the model:
    JAX traces it once per input signature and reuses that jaxpr, and its derivative
    and batched forms, wherever the step appears again (in Newton's iterations, the
    monodromy, a gradient). Only a change of `phase_vector_field` itself is seen: a
    function it calls, patched in a running process, is not re-traced."""
    return _jitted_step(_model.phase_vector_field, model, rolled)(p, wave, y, h, c, s, ch, sh)


@functools.lru_cache(maxsize=32)
def _jitted_step(vf, model, rolled):
    # Keyed by the vector-field function, so that a patched model gets its own step.
    rk4 = _rk4.rolled_phase_step if rolled else _rk4.phase_step

    def step(p, wave, y, h, c, s, ch, sh):
        def f(y, sin_t, cos_t):
            return vf(y, p, sin_t, cos_t, wave, model)

        return rk4(f, y, h, c, s, ch, sh)

    return jax.jit(step)
