"""The JAX step that the fused kernels are checked against (and fall back to)."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from ._layout import N_ROWS_STATE, Layout, W, model_step, observed_model_step, pack, unpack


def reference_step(y, consts, it, layout: Layout):
    """[`fused_step`][] in JAX (the batched [`model_step`][]): the first-use check."""
    Y, C = unpack(y), unpack(consts)
    args, n = layout.arguments(C)
    new = model_step(Y, args, layout.model)
    return pack(jnp.where(jnp.asarray(it, n.dtype) < n, new, Y))


def reference_tangent_step(y, consts, it, layout: Layout, m: int):
    """[`tangent_step`][] in JAX, through `jax.jvp` of [`reference_step`][]."""
    ys, V = y[:, :N_ROWS_STATE], y[:, N_ROWS_STATE:]
    blocks = y.shape[0]
    V = V.reshape(blocks, N_ROWS_STATE, m, W)
    f = functools.partial(reference_step, consts=consts, it=it, layout=layout)
    pairs = [jax.jvp(f, (ys,), (V[:, :, j],)) for j in range(m)]
    dV = jnp.stack([d for _, d in pairs], axis=2).reshape(blocks, N_ROWS_STATE * m, W)
    return jnp.concatenate([pairs[0][0], dV], axis=1)


def reference_observed_step(y, consts, it, layout: Layout):
    """[`observed_steps`][]'s step in JAX (the batched [`observed_model_step`][])."""
    Y, C = unpack(y), unpack(consts)
    args, n = layout.arguments(C)
    new = observed_model_step(Y, args, layout.model)
    return pack(jnp.where(jnp.asarray(it, n.dtype) < n, new, Y))
