"""The stroboscopic (Poincare) section of a batch: [`poincare_batch`][] and
[`poincare_point`][], with fixed RK4 steps, sampled inside the compiled graph."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .. import _kernel, _model
from .._model import N_STATE, GearParams, _cast, hold_state
from ._lanes import fused_batch
from ._period_map import period_steps
from ._settings import SolverSettings, resolve_kernel, step_plan
from ._status import STATUS_OK, update_status


def poincare_batch(
    params: GearParams,
    y0: Float[Array, "batch 34"],
    n_transient: int,
    n_record: int,
    settings: SolverSettings,
    components: tuple[int, ...] | None = None,
    tau0: float = 0.0,
):
    """The stroboscopic section of a batch of parameter points, with fixed RK4 steps.

    Integrates `n_transient + n_record` periods from `y0` (at time `tau0`) and returns
    `(samples, final_state, status)`: shapes `(batch, n_record, n_comp)`, `(batch, 34)`
    and `(batch,)`. Each point takes its own steps (`settings.steps(omega)`); the batch is
    laid out as `(34, batch)` inside, so that every state entry is a contiguous vector.
    A point that goes non-finite or diverges gets NaN samples from then on. With
    the fused kernel (see [`resolve_kernel`][]; the default on a CPU) the steps run in
    [`FusedGearRK4`][]'s compiled kernel; otherwise in pure JAX ([`GearRK4`][]).
    """
    fused = resolve_kernel(settings, params, y0.dtype) == "fused"
    components = None if components is None else tuple(int(c) for c in components)
    # A Python count is a static argument (one program per count); a traced one (under a
    # caller's jit) stays traced.
    static = isinstance(n_transient, int | np.integer)
    return _poincare_batch(fused, _model.phase_vector_field, int(n_transient) if static else None, params, y0,
                           None if static else n_transient, n_record, settings, components, tau0)  # fmt: skip


@functools.partial(jax.jit, static_argnums=(0, 1, 2, 6, 7, 8))
def _poincare_batch(fused, model_fn, static_transient, params, y0, n_transient, n_record, settings, components, tau0):
    # One compiled program per sizes and settings, whatever the parameter values (and
    # inlined where a caller's own program calls it); `model_fn`, the model's function,
    # is a key only, so that a changed model (a patched `_model`) is traced anew.
    del model_fn
    if static_transient is not None:
        n_transient = static_transient
    if fused:
        return _poincare_batch_fused(params, y0, n_transient, n_record, settings, components, tau0)
    p = _cast(params, y0.dtype)
    n, nmax, h, t0 = step_plan(p, settings, tau0)
    bound = settings.divergence
    comps = None if components is None else jnp.asarray(components)

    def period(carry):
        y, status = carry
        y = period_steps(p, y, t0, h, n, nmax, settings.model, rolled=False)  # bulk: the faster step
        status = update_status(status, y, bound)
        y = jnp.where(status == STATUS_OK, y, jnp.nan)
        return y, status

    carry = (hold_state(y0, settings.model, axis=-1).T, jnp.zeros(y0.shape[:1], jnp.int32))
    carry = jax.lax.fori_loop(0, n_transient, lambda _, c: period(c), carry)

    def record(c, _):
        c = period(c)
        y = c[0]
        return c, (y if comps is None else y[comps])

    (y_end, status), samples = jax.lax.scan(record, carry, None, length=n_record)
    return jnp.moveaxis(samples, -1, 0), y_end.T, status


def _poincare_batch_fused(params, y0, n_transient, n_record, settings, components, tau0):
    """[`poincare_batch`][] with [`FusedGearRK4`][]'s step: the batch padded to whole blocks of
    lanes and packed once; each period resets the phase rows to the period's start."""
    dtype = y0.dtype
    lanes = y0.shape[0]
    b = fused_batch(_cast(params.broadcast((lanes,)), dtype), lanes, settings, tau0)
    padded, phase, consts, layout, nmax = b.padded, b.phase, b.consts, b.layout, b.nmax
    bound = settings.divergence
    comps = np.arange(N_STATE) if components is None else np.asarray(components)

    def period(carry):
        y, status = carry
        y = jnp.concatenate([y[:, :N_STATE], phase], axis=1)
        # The period's steps in one kernel call (FusedGearRK4's step, nmax times over).
        y = _kernel.fused_steps(y, consts, 0, nmax, layout)
        status = update_status(status, _kernel.unpack(y[:, :N_STATE]), bound)
        ok = status.reshape(-1, 1, _kernel.W) == STATUS_OK
        return jnp.where(ok, y, jnp.nan), status

    y = _kernel.pack(jnp.concatenate([b.pad(y0).T, jnp.stack([b.c0, b.s0])]))
    carry = (y, jnp.zeros((padded,), jnp.int32))
    carry = jax.lax.fori_loop(0, n_transient, lambda _, c: period(c), carry)

    def record(c, _):
        c = period(c)
        return c, c[0][:, comps]

    (y_end, status), samples = jax.lax.scan(record, carry, None, length=n_record)
    # samples: (n_record, blocks, n_comp, W) -> (lanes, n_record, n_comp)
    samples = samples.transpose(1, 3, 0, 2).reshape(padded, n_record, len(comps))
    y_end = _kernel.unpack(y_end)[:N_STATE].T
    return samples[:lanes], y_end[:lanes], status[:lanes]


def poincare_point(params, y0, n_transient, n_record, settings, components=None, tau0=0.0):
    """[`poincare_batch`][] for one point: `(samples, final_state, status)`."""
    p = jax.tree.map(lambda a: jnp.asarray(a)[None], params)
    s, y, st = poincare_batch(p, y0[None], n_transient, n_record, settings, components, tau0)
    return s[0], y[0], st[0]
