"""The stroboscopic (Poincare) section of a batch: [`poincare_batch`][] and
[`poincare_point`][], with fixed RK4 steps, sampled inside the compiled graph."""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .. import _kernel, _model, _observe
from .._model import N_STATE, GearParams, _cast, hold_state, waveform_coefficients
from .._results import Unpacks
from ._lanes import fused_batch
from ._period_map import period_steps
from ._settings import SolverSettings, resolve_kernel, step_plan
from ._status import STATUS_OK, update_status
from ._step import gear_rk4_step, phase_state


class Section(Unpacks):
    """The stroboscopic section of a batch of points ([`poincare_batch`][],
    [`poincare_point`][]).

    - `samples`: `(batch, n_record, n_comp)`, the recorded components at the end of
      each recorded mesh period (NaN from where a point failed).
    - `final_state`: `(batch, 34)`, the state at the end.
    - `status`: `(batch,)`, the status codes (`gearjax.STATUS_CODES`; `result` gives
      them as a [`RESULTS`][] item).
    - `accumulators`: `(batch, gearjax._observe.N_ROWS)`, the mesh measures'
      accumulators of the recorded periods (with `observe`; else None).
    - `settings`: the integration (and its model).

    It unpacks like the tuple earlier versions returned:
    `samples, final_state, status = poincare_batch(...)` (and `accumulators` fourth
    with `observe`).
    """

    samples: Array
    final_state: Array
    status: Array
    accumulators: Array | None = None
    settings: SolverSettings | None = eqx.field(static=True, default=None)

    def _parts(self) -> tuple:
        return (self.samples, self.final_state, self.status) + (() if self.accumulators is None else
                                                                (self.accumulators,))  # fmt: skip

    @property
    def result(self):
        """The outcome of each point as a [`RESULTS`][] item."""
        from ._outcomes import status_result

        return status_result(self.status)

    def describe(self) -> str:
        st = np.asarray(self.status)
        return (f"section of {st.size} point(s), {np.shape(self.samples)[-2]} recorded periods (model {self.model}): "
                f"{int(np.sum(st == 0))} ok")  # fmt: skip


def poincare_batch(
    params: GearParams,
    y0: Float[Array, "batch 34"],
    n_transient: int,
    n_record: int,
    settings: SolverSettings,
    components: tuple[int, ...] | None = None,
    tau0: float = 0.0,
    observe: bool = False,
):
    """The stroboscopic section of a batch of parameter points, with fixed RK4 steps.

    Integrates `n_transient + n_record` periods from `y0` (at time `tau0`) and returns
    `(samples, final_state, status)`: shapes `(batch, n_record, n_comp)`, `(batch, 34)`
    and `(batch,)`, as a [`Section`][]. Each point takes its own steps (`settings.steps(omega)`); the batch is
    laid out as `(34, batch)` inside, so that every state entry is a contiguous vector.
    A point that goes non-finite or diverges gets NaN samples from then on. With
    the fused kernel (see [`resolve_kernel`][]; the default on a CPU) the steps run in
    [`FusedGearRK4`][]'s compiled kernel; otherwise in pure JAX ([`GearRK4`][]).

    With `observe`, the recorded periods also update the accumulators of
    `gearjax._observe` after every step (in the fused `observe` kernel, or after each
    JAX step), returned fourth as `(batch, gearjax._observe.N_ROWS)`: turn them into
    measures with `gearjax._observe.finish`.
    """
    fused = resolve_kernel(settings, params, y0.dtype, observe=observe) == "fused"
    components = None if components is None else tuple(int(c) for c in components)
    # A Python count is a static argument (one program per count); a traced one (under a
    # caller's jit) stays traced.
    static = isinstance(n_transient, int | np.integer)
    out = _poincare_batch(fused, _model.phase_vector_field, int(n_transient) if static else None, params, y0,
                          None if static else n_transient, n_record, settings, components, tau0,
                          bool(observe))  # fmt: skip
    return Section(*out, settings=settings)


@functools.partial(jax.jit, static_argnums=(0, 1, 2, 6, 7, 8, 10))
def _poincare_batch(fused, model_fn, static_transient, params, y0, n_transient, n_record, settings, components, tau0,
                    observe=False):  # fmt: skip
    # One compiled program per sizes and settings, whatever the parameter values (and
    # inlined where a caller's own program calls it); `model_fn`, the model's function,
    # is a key only, so that a changed model (a patched `_model`) is traced anew.
    del model_fn
    if static_transient is not None:
        n_transient = static_transient
    if fused:
        return _poincare_batch_fused(params, y0, n_transient, n_record, settings, components, tau0, observe)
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
    if observe:
        return _record_observed(p, carry, n, nmax, h, t0, n_record, settings, comps)

    def record(c, _):
        c = period(c)
        y = c[0]
        return c, (y if comps is None else y[comps])

    (y_end, status), samples = jax.lax.scan(record, carry, None, length=n_record)
    return jnp.moveaxis(samples, -1, 0), y_end.T, status


def _record_observed(p, carry, n, nmax, h, t0, n_record, settings, comps):
    """The recorded periods of the JAX path with the observations after every step."""
    wave = waveform_coefficients(p)
    c0, s0, ch, sh = phase_state(p, t0, h)
    bound = settings.divergence

    def record(c, j):
        y, status, acc = c
        acc = _observe.set_period(acc, j, n_record)

        def body(i, c):
            y, cc, ss, acc = c
            y1, c1, s1 = gear_rk4_step(p, wave, y, h, cc, ss, ch, sh, settings.model, False)
            acc1 = _observe.observe(y1, s1, c1, acc, p, wave, settings.model)
            active = i < n
            return (jnp.where(active, y1, y), jnp.where(active, c1, cc), jnp.where(active, s1, ss),
                    jnp.where(active, acc1, acc))  # fmt: skip

        y, _, _, acc = jax.lax.fori_loop(0, nmax, body, (y, c0, s0, acc))
        status = update_status(status, y, bound)
        ok = status == STATUS_OK
        y, acc = jnp.where(ok, y, jnp.nan), jnp.where(ok, acc, jnp.nan)
        return (y, status, acc), (y if comps is None else y[comps])

    y, status = carry
    acc = _observe.observe_start(y, s0, c0, p, h, wave, settings.model)
    (y_end, status, acc), samples = jax.lax.scan(record, (y, status, acc), jnp.arange(n_record))
    return jnp.moveaxis(samples, -1, 0), y_end.T, status, acc.T


def _poincare_batch_fused(params, y0, n_transient, n_record, settings, components, tau0, observe=False):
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
    acc = None
    if observe:
        y, status = carry
        start = _observe.observe_start(_kernel.unpack(y)[:N_STATE], b.s0, b.c0, b.p, b.h, None, settings.model)
        base = _kernel.N_ROWS_STATE
        ow = _observe.WEIGHT

        def record(c, j):
            y, status = c
            r = _observe.period_rows(j, n_record).astype(dtype)
            y = y.at[:, base + _observe.ROT_C].set(r[0]).at[:, base + _observe.ROT_S].set(r[1])
            y = y.at[:, base + ow : base + ow + 4].set(r[2:, None])
            y = jnp.concatenate([y[:, :N_STATE], phase, y[:, base:]], axis=1)
            # The period's steps and their observations in one kernel call.
            y = _kernel.observed_steps(y, consts, 0, nmax, layout)
            status = update_status(status, _kernel.unpack(y[:, :N_STATE]), bound)
            ok = status.reshape(-1, 1, _kernel.W) == STATUS_OK
            y = jnp.where(ok, y, jnp.nan)
            return (y, status), y[:, comps]

        y = jnp.concatenate([y, _kernel.pack(start)], axis=1)
        (y_end, status), samples = jax.lax.scan(record, (y, status), jnp.arange(n_record))
        acc = _kernel.unpack(y_end[:, base:]).T[:lanes]
        y_end = y_end[:, :base]
    else:

        def record(c, _):
            c = period(c)
            return c, c[0][:, comps]

        (y_end, status), samples = jax.lax.scan(record, carry, None, length=n_record)
    # samples: (n_record, blocks, n_comp, W) -> (lanes, n_record, n_comp)
    samples = samples.transpose(1, 3, 0, 2).reshape(padded, n_record, len(comps))
    y_end = _kernel.unpack(y_end)[:N_STATE].T
    if observe:
        return samples[:lanes], y_end[:lanes], status[:lanes], acc
    return samples[:lanes], y_end[:lanes], status[:lanes]


def poincare_point(params, y0, n_transient, n_record, settings, components=None, tau0=0.0, observe=False):
    """[`poincare_batch`][] for one point: a [`Section`][] of one point's `samples`,
    `final_state`, `status` (and the accumulators of the mesh measures, with `observe`)."""
    p = jax.tree.map(lambda a: jnp.asarray(a)[None], params)
    out = poincare_batch(p, y0[None], n_transient, n_record, settings, components, tau0, observe=observe)
    return Section(*(a[0] for a in out), settings=settings)
