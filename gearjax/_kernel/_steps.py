"""The fused steps as JAX functions: the FFI calls, their JVP rule, and the JAX reference."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from . import _reference
from ._compile import _call
from ._layout import N_ROWS_STATE, Layout
from ._source import Spec


@functools.partial(jax.custom_jvp, nondiff_argnums=(4,))
def fused_steps(y, consts, it, count, layout: Layout):
    """RK4 steps `it, ..., it + count - 1` of a packed batch, in one call: `y`
    `(blocks, 36, W)`, `consts` `(blocks, layout.rows, W)`; a lane stops at its own step
    count. Returns the new packed state. Forward-mode derivatives (`jax.jvp`,
    `jax.jacfwd`) run the fused tangent kernel."""
    return _call(Spec(layout), y, consts, it=it, count=count)


@fused_steps.defjvp
def _fused_steps_jvp(layout, primals, tangents):
    y, consts, it, count = primals
    dy, dconsts, _, _ = tangents
    spec = Spec(layout, 1, True)
    from ._check import usable

    if not usable(spec):

        def f(y, consts):
            return jax.lax.fori_loop(it, it + count, lambda i, z: _reference.reference_step(z, consts, i, layout), y)

        return fused_steps(y, consts, it, count, layout), jax.jvp(f, (y, consts), (dy, dconsts))[1]
    out = _call(spec, jnp.concatenate([y, dy], axis=1), consts, dconsts, it=it, count=count)
    # The primal from its own call: under `jax.jacfwd` (a vmap over tangents) the
    # tangent call is batched, and the primal output must not be.
    return fused_steps(y, consts, it, count, layout), out[:, N_ROWS_STATE:]


def fused_step(y, consts, it, layout: Layout):
    """One RK4 step of a packed batch ([`fused_steps`][] with `count = 1`), `it` the
    step index."""
    return fused_steps(y, consts, it, 1, layout)


def tangent_steps(y, consts, it, count, layout: Layout, m: int):
    """RK4 steps `it, ..., it + count - 1` of a packed batch and of `m` tangent vectors
    of it (constants held fixed): `y` `(blocks, 36 (1 + m), W)` as in the module's
    layout. Returns the same."""
    return _call(Spec(layout, m), y, consts, it=it, count=count)


def tangent_step(y, consts, it, layout: Layout, m: int):
    """One step of [`tangent_steps`][]."""
    return tangent_steps(y, consts, it, 1, layout, m)


def observed_steps(y, consts, it, count, layout: Layout):
    """[`fused_steps`][] with the observation after each step: `y` `(blocks, 36 +
    gearjax._observe.N_ROWS, W)`, the accumulator rows after the state. Not
    differentiable (the accumulators are measures of a run, not of its derivative)."""
    return _call(Spec(layout, observe=True), y, consts, it=it, count=count)
