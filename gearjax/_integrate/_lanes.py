"""A batch laid out for the fused kernels, in one place: lanes padded to whole blocks of
`gearjax._kernel.W`, the constants packed as the kernel's `Layout` says, and the
forcing phase at the start of a period."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .. import _kernel
from .._model import GearParams, waveform_coefficients
from ._settings import step_plan
from ._step import phase_state


def pad_lanes(tree, padded: int):
    """Every leaf of `tree` (leading axis: lanes) padded to `padded` lanes by repeating
    its last lane: padding lanes run a real point, so they stay finite."""

    def pad(a):
        return jnp.concatenate([a, jnp.repeat(a[-1:], padded - a.shape[0], axis=0)])

    return jax.tree.map(pad, tree)


class FusedBatch(NamedTuple):
    """A batch packed for the fused kernels: `p` (padded parameters), each lane's steps
    per period `n`, their largest `nmax`, the step `h`, the packed constants `consts` and
    their `layout`, the phase `(c0, s0)` at the period's start, and `phase` packed."""

    lanes: int
    padded: int
    p: GearParams
    n: jax.Array
    nmax: jax.Array
    h: jax.Array
    consts: jax.Array
    layout: _kernel.Layout
    c0: jax.Array
    s0: jax.Array
    phase: jax.Array

    def pad(self, tree):
        """`tree`'s lanes padded like the parameters."""
        return pad_lanes(tree, self.padded)


def fused_batch(p: GearParams, lanes: int, settings, tau0) -> FusedBatch:
    """`p` (leaves of shape `(lanes, ...)`, in the state's dtype) packed for the fused
    kernels with the step rule of `settings` (`settings.steps(omega)` steps per period);
    the lanes that pad it to whole blocks take no steps (they keep the state they are
    given, a copy of the last lane's)."""
    padded = -(-lanes // _kernel.W) * _kernel.W
    p = pad_lanes(p, padded)
    n, nmax, h, t0 = step_plan(p, settings, tau0)
    c0, s0, ch, sh = phase_state(p, t0, h)
    args = (p, waveform_coefficients(p), ch, sh, h)
    layout = _kernel.Layout.of(args, settings.model)
    # The padding lanes take no steps: the kernel computes no lane after the last one
    # still stepping, so a batch of one point steps one lane, not a block of 16.
    consts = layout.constants(args, jnp.where(jnp.arange(padded) < lanes, n, 0))
    phase = _kernel.pack(jnp.stack([c0, s0]))
    return FusedBatch(lanes, padded, p, n, nmax, h, consts, layout, c0, s0, phase)
