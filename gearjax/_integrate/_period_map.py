"""The stroboscopic (period) map, written once.

The steps: `period_steps` (the steps of one mesh period of a batch, as JAX operations).
The map $P^{period}$ in its forms, each carrying its model (`settings.model`), so that
no caller can integrate another model than the one it was given:

- [`PeriodMap`][]: one point with the sweep's step rule (`settings.steps(omega)` steps
  per period, a traced count: forward mode only), the map of [`periodic_orbit`][];
  `period_map` is its function;
- [`StaticMap`][]: one point with a static number of steps per period (one `lax.scan`,
  so reverse mode differentiates it), the map of the searches and of continuation, with
  its samples at every step ([`StaticMap.samples`][]);
- [`map_periods`][]: a batch, each lane its own number of periods, in the fused kernels
  where [`resolve_kernel`][] says so (the form of the analysis, `gearjax._orbits`'
  `batched_map`), and [`tangent_period`][].

Each holds the DOFs its model removes at zero before it steps, so that their
multipliers are 0, not a spurious 1.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int

from .. import _kernel
from .._model import N_STATE, GearParams, _cast, _mesh_force, _unchecked, hold_state, waveform_coefficients
from .._results import Unpacks
from ._lanes import fused_batch
from ._settings import SolverSettings, resolve_kernel, step_plan, tangent_group
from ._step import gear_rk4_step, phase_state


def period_steps(p: GearParams, y, t0, h, n, nmax, model, *, dense: bool = False, rolled: bool = True):
    """`n` GearRK4 steps of size `h` from local time `t0`, for every lane of a batch: one
    mesh period when `h = T / n`. The one step loop of every JAX-step integration.

    `y` is `(34, batch)` (or `(34,)`); `n`, `h` have the batch shape. The loop runs
    `nmax` times; a lane whose `n` is reached stops changing, so each point keeps its
    own step count whatever batch it is in. With a static `nmax` (a Python int) the loop
    is one `lax.scan`, which reverse-mode autodiff (`jax.grad`) differentiates; with
    `n == nmax` static too, no lane is masked. A traced `nmax` gives a `fori_loop` with a
    traced trip count (forward mode only). With `dense` (static `nmax` only), it also
    returns the state and the `(sin, cos)` of the forcing phase at the start of every step.
    `rolled` (default) takes the step with its stages as a loop, a small program for the
    orbits, searches and their derivatives; `rolled=False` the stages written out, for
    long forward-only integrations of a batch (see `gear_rk4_step`).
    """
    state = phase_state(p, t0, h)
    wave = waveform_coefficients(p)
    masked = not (isinstance(n, int) and isinstance(nmax, int) and n == nmax)

    def step(i, y, state):
        # GearRK4's step (its solver state: the phase and the half-step rotation).
        c, s, ch, sh = state
        y1, c1, s1 = gear_rk4_step(p, wave, y, h, c, s, ch, sh, model, rolled)
        state1 = (c1, s1, ch, sh)
        if masked:
            active = i < n
            y1 = jnp.where(active, y1, y)
            state1 = tuple(jnp.where(active, a, b) for a, b in zip(state1, state))
        return y1, state1

    if isinstance(nmax, int):

        def body(carry, i):
            y, state = carry
            y1, state1 = step(i, y, state)
            return (y1, state1), ((y, state[1], state[0]) if dense else None)

        (y, _), out = jax.lax.scan(body, (y, state), jnp.arange(nmax))
        return (y, out) if dense else y
    if dense:
        raise ValueError("dense output needs a static step count")
    return jax.lax.fori_loop(0, nmax, lambda i, c: step(i, *c), (y, state))[0]


class Tangents(Unpacks):
    """A batch of states and their tangent vectors one period later, as
    [`tangent_period`][] gives them (unpacks as `y1, V1`).

    - `y`: the states, `(batch, 34)`; `V`: the tangents, `(batch, 34, m)`.
    - `settings`: the integration (and its model).
    """

    y: Array
    V: Array
    settings: SolverSettings | None = eqx.field(static=True, default=None)


def tangent_period(
    params: GearParams,
    y: Float[Array, "batch 34"],
    V: Float[Array, "batch 34 m"],
    settings: SolverSettings = SolverSettings(),
    *,
    tau0: float = 0.0,
) -> Tangents:
    """One mesh period of a batch of states and of `m` tangent vectors of each.

    Integrates $y' = F(\\tau, y)$ and its variational equation $V' = \\partial_y F\\, V$
    over one period $[\\tau_0, \\tau_0 + T]$ of each point, with the same fixed RK4
    steps as [`poincare_batch`][] (`settings.steps(omega)` per period), so that
    `V1` is the derivative of the Poincare map applied to `V`: with `V` the identity,
    the monodromy matrix. On a CPU it runs the fused tangent kernel (the JVP of the
    model step, generated from its jaxpr, on groups of [`tangent_group`][]`(m)` vectors,
    the last group padded with zeros);
    otherwise `jax.jvp` of the JAX step. No status checks: a point that blows up gives
    non-finite values. [`map_periods`][] does several periods at once.

    **Arguments:**

    - `params`: a batch of parameter points (leaves broadcastable to `(batch,)`).
    - `y`: the states at `tau0`, `(batch, 34)`.
    - `V`: the tangent vectors, `(batch, 34, m)`.
    - `settings`: a [`SolverSettings`][] with `method="rk4"`.
    - `tau0`: the start time (the section's phase).

    **Returns:** [`Tangents`][] (unpacks as `y1, V1`), the state and the tangents one
    period later, shapes as given.
    """
    if V.ndim != 3 or V.shape[:2] != y.shape:
        raise ValueError(f"V must have shape (batch, {N_STATE}, m) with y's batch, got {V.shape} for y {y.shape}")
    y1, V1 = map_periods(params, y, V, jnp.ones(y.shape[:1], jnp.int32), settings, tau0=tau0)
    return Tangents(y1, V1, settings=settings)


def map_periods(
    params: GearParams,
    y: Float[Array, "batch 34"],
    V: Float[Array, "batch 34 m"] | None,
    n_periods: Int[Array, " batch"],
    settings: SolverSettings = SolverSettings(),
    *,
    tau0: float = 0.0,
):
    """`n_periods[i]` mesh periods of lane `i` of a batch: the stroboscopic map
    $P^{n_i}$ of each state, and (with `V`) its derivative applied to `m` tangent
    vectors, $\\partial P^{n_i}/\\partial y \\, V$ (constants held fixed).

    The same fixed RK4 steps as [`poincare_batch`][], in the fused kernels where
    [`resolve_kernel`][] says so (the state alone, or the state and
    [`tangent_group`][]`(m)` tangents a call), else the JAX step and `jax.jvp`. The batch is packed
    once; lanes whose count is reached stop changing, so each lane takes exactly its
    own periods. No status checks.

    **Arguments:** `params` (leaves broadcastable to `(batch,)`), `y` `(batch, 34)`,
    `V` `(batch, 34, m)` or None, `n_periods` `(batch,)` integers, `settings`
    (`method="rk4"`), `tau0` the section's phase.

    **Returns:** `y1`, or `(y1, V1)` when `V` is given.
    """
    if settings.method != "rk4":
        raise ValueError("map_periods integrates with fixed steps per period: settings.method must be 'rk4'")
    if y.ndim != 2 or y.shape[-1] != N_STATE:
        raise ValueError(f"y must have shape (batch, {N_STATE}), got {y.shape}")
    if V is not None and (V.ndim != 3 or V.shape[:2] != y.shape):
        raise ValueError(f"V must have shape (batch, {N_STATE}, m) with y's batch, got {V.shape} for y {y.shape}")
    lanes = y.shape[0]
    m = 0 if V is None else V.shape[-1]
    dtype = y.dtype
    p = _cast(params.broadcast((lanes,)), dtype)
    counts = jnp.broadcast_to(jnp.asarray(n_periods, jnp.int32), (lanes,))
    V = None if V is None else V.astype(dtype)
    if resolve_kernel(settings, p, dtype, m=m) != "fused":
        return _map_periods_jax(p, y, V, counts, settings, tau0)
    # The DOFs a reduction removes are held at zero, their tangents too, as on the JAX
    # step: the held rows of the map's derivative are then zero (not the identity the
    # kernel's frozen DOFs would give, which makes P - I singular for Newton).
    y = hold_state(y, settings.model, axis=-1)
    if V is not None:
        V = jnp.moveaxis(hold_state(jnp.moveaxis(V, 1, -1), settings.model, axis=-1), -1, 1)
    b = fused_batch(p, lanes, settings, tau0)
    padded, phase, consts, layout, nmax = b.padded, b.phase, b.consts, b.layout, b.nmax
    y, counts = b.pad(y), b.pad(counts)
    live = counts.reshape(-1, 1, _kernel.W)  # (blocks, 1, W)
    head = jnp.concatenate([y.T, jnp.stack([b.c0, b.s0])])
    rows = _kernel.N_ROWS_STATE

    def periods(Y, step):
        def period(k, Y):
            # Each period starts from the exact phase, as in the sweep.
            Z = jnp.concatenate([Y[:, :N_STATE], phase, Y[:, rows:]], axis=1)
            Z = step(Z, nmax)  # the period's steps in one kernel call
            return jnp.where(k < live, Z, Y)

        return jax.lax.fori_loop(0, jnp.max(counts), period, Y)

    if m == 0:
        Y = periods(_kernel.pack(head), lambda Z, k: _kernel.fused_steps(Z, consts, 0, k, layout))
        return _kernel.unpack(Y)[:N_STATE].T[:lanes]
    k = tangent_group(m)
    groups = -(-m // k)
    V = jnp.concatenate([b.pad(V), jnp.zeros((padded, N_STATE, groups * k - m), dtype)], axis=2)  # whole groups
    # (groups, padded, 36, k): each group's tangents, with zero phase rows.
    Vg = V.reshape(padded, N_STATE, groups, k).transpose(2, 0, 1, 3)
    Vg = jnp.concatenate([Vg, jnp.zeros((groups, padded, 2, k), dtype)], axis=2)

    def group(Vk):
        Y = _kernel.pack(jnp.concatenate([head, Vk.reshape(padded, -1).T]))
        U = _kernel.unpack(periods(Y, lambda Z, n: _kernel.tangent_steps(Z, consts, 0, n, layout, k)))
        return U[:N_STATE].T, U[rows:].T.reshape(padded, rows, k)[:, :N_STATE]

    # One group at a time (lax.map: one copy of the loop in the compiled graph).
    ys, Vs = jax.lax.map(group, Vg)
    V1 = Vs.transpose(1, 2, 0, 3).reshape(padded, N_STATE, groups * k)
    return ys[0][:lanes], V1[:lanes, :, :m]


def _map_periods_jax(p, y, V, counts, settings, tau0):
    """[`map_periods`][] with the JAX step, in the `(34, batch)` layout."""
    n, nmax, h, t0 = step_plan(p, settings, tau0)

    def f(yT):
        def period(k, yT):
            return jnp.where(k < counts, period_steps(p, yT, t0, h, n, nmax, settings.model), yT)

        return jax.lax.fori_loop(0, jnp.max(counts), period, hold_state(yT, settings.model, axis=0))

    yT = y.T
    if V is None:
        return f(yT).T
    y1 = f(yT)
    V1 = jax.vmap(lambda v: jax.jvp(f, (yT,), (v,))[1], in_axes=2, out_axes=2)(V.transpose(1, 0, 2))
    return y1.T, V1.transpose(1, 0, 2)


def period_map(p: GearParams, y: Float[Array, "34"], n_periods: int | Array, settings: SolverSettings):
    """$P^n(y)$: the state after `n_periods` mesh periods from $\\tau = 0$ (one point).

    `p` must hold scalar leaves already in the state's dtype. The step rule is the
    sweep's (`settings.steps(omega)` steps of $T/n$ per period), so this is the very
    map whose samples a sweep records.
    """
    n, nmax, h, t0 = step_plan(p, settings, 0.0)
    # A reduction (settings.model) holds its removed DOFs at zero: they are zero after
    # the map whatever the input, so their multipliers are 0, not a spurious 1.
    y = hold_state(y, settings.model, axis=-1)
    return jax.lax.fori_loop(0, n_periods, lambda _, y: period_steps(p, y, t0, h, n, nmax, settings.model), y)


class PeriodMap(eqx.Module):
    """$P^{period}$ of one point with the sweep's step rule, as `fn(y, p)` (the form
    of [`Shooting.solve`][]): [`period_map`][] of `settings` (and so of
    `settings.model`)."""

    period: int = eqx.field(static=True)
    settings: SolverSettings = eqx.field(static=True)

    @property
    def model(self) -> str:
        return self.settings.model

    def __call__(self, y, p):
        return period_map(p, y, self.period, self.settings)


def step_size(p: GearParams, n: int):
    """The step of `n` steps per mesh period, $T / n$."""
    return (2 * jnp.pi / p.omega) / n


class StaticMap(eqx.Module):
    """$P^{period}$ of one point of `model` with `n` static RK4 steps per mesh period,
    as `fn(y, p)` (the form of [`Shooting.solve`][] and [`critical_multiplier`][]).

    The steps are one `lax.scan` of `period * n` steps, so that reverse-mode autodiff
    differentiates the map; with the count of the sweep's rule (`settings.steps`) the
    arithmetic is the sweep's own. Build it with [`StaticMap.of`][] from the settings
    of the call it serves: `model` has no default, so a search cannot drop it.
    """

    period: int = eqx.field(static=True)
    n: int = eqx.field(static=True)
    model: str = eqx.field(static=True)

    @classmethod
    def of(cls, settings: SolverSettings, period: int, n: int) -> StaticMap:
        """The map of `settings.model`, `period` mesh periods of `n` steps each."""
        return cls(int(period), int(n), settings.model)

    def __call__(self, y, p):
        k = self.period * self.n
        return period_steps(p, hold_state(y, self.model), 0.0, step_size(p, self.n), k, k, self.model)

    def samples(self, p: GearParams, y):
        """The state and the `(sin, cos)` of the forcing phase at every RK4 step of the
        map's `period` mesh periods from `y` (each period from the exact phase), and the
        model's mesh force there: `(ys, sin, cos, lam, P)`, each with `period * n` rows."""
        h = step_size(p, self.n)
        y = hold_state(y, self.model)
        outs = []
        for _ in range(self.period):
            y, out = period_steps(p, y, 0.0, h, self.n, self.n, self.model, dense=True)
            outs.append(out)
        ys, sin_t, cos_t = jax.tree.map(lambda *a: jnp.concatenate(a), *outs)
        wave = waveform_coefficients(p)
        lam, _, force, _, _ = jax.vmap(lambda y, s, c: _mesh_force(y, p, s, c, wave, self.model))(ys, sin_t, cos_t)
        return ys, sin_t, cos_t, lam, force


class KernelMap(eqx.Module):
    """[`StaticMap`][]'s map (`period` mesh periods of `n` RK4 steps each, of the
    settings' model) on the fused kernels, for Newton on one point with the parameter
    `name` among its unknowns (continuation's corrector), as `fn(y, p)`.

    Its forward-mode derivative is the fused kernels': in `y` by the tangent kernel, every
    tangent direction one lane ([`map_periods`][]: `jax.jacfwd`'s 35 directions run as 35
    lanes of one call, not 35 calls); in the parameter `name` by the five-point central
    difference of the kernel's map (step $10^{-4}(1 + |p|)$, error about 1e-10 relative), which
    Newton and the branch's tangent need only to that accuracy (the orbits themselves
    are the roots, to Newton's tolerance). The other parameters' derivatives are not
    taken: this map serves the continuation in `name`; [`StaticMap`][] differentiates in
    every argument. Build it with [`KernelMap.of`][] where [`resolve_kernel`][] gives
    the fused kernel.
    """

    name: str = eqx.field(static=True)
    period: int = eqx.field(static=True)
    settings: SolverSettings = eqx.field(static=True)

    @classmethod
    def of(cls, settings: SolverSettings, name: str, period: int, n: int) -> KernelMap:
        """The map of `settings.model` with exactly `n` steps per mesh period."""
        fixed = settings.replace(min_steps_per_period=int(n), max_step=1e300, kernel="fused")
        return cls(name, int(period), fixed)

    @property
    def model(self) -> str:
        return self.settings.model

    def __call__(self, y, p):
        # The held DOFs of a reduction are zero, as StaticMap holds them (and so are
        # their tangents: `hold_state` is linear).
        return _kernel_map(self, hold_state(y, self.model), p)


def _lanes_of(p: GearParams, size: int) -> GearParams:
    return p.broadcast((size,))


@jax.custom_batching.custom_vmap
def _kernel_tangent(fn: KernelMap, p, y, dy):
    """$\\partial_y P\\, dy$ of one tangent (one lane)."""
    _, V = map_periods(_lanes_of(p, 1), y[None], dy[None, :, None], jnp.full((1,), fn.period, jnp.int32), fn.settings)
    return V[0, :, 0]


@_kernel_tangent.def_vmap
def _kernel_tangent_rule(size, batched, fn, p, y, dy):
    if any(jax.tree.leaves(batched[:3])):
        raise NotImplementedError("KernelMap's tangents batch over tangent directions only (one point)")
    _, V = map_periods(_lanes_of(p, size), jnp.broadcast_to(y, (size,) + y.shape), dy[:, :, None],
                       jnp.full((size,), fn.period, jnp.int32), fn.settings)  # fmt: skip
    return V[:, :, 0], True


def _kernel_primal(fn: KernelMap, p, ys, values):
    """The map of the lanes `ys` `(k, 34)` at the values `(k,)` of `fn.name`."""
    q = _unchecked({**_lanes_of(p, len(values)).to_dict(), fn.name: values})
    return map_periods(q, ys, None, jnp.full((len(values),), fn.period, jnp.int32), fn.settings)


@jax.custom_jvp
def _kernel_map(fn: KernelMap, y, p):
    v = getattr(p, fn.name)
    return _kernel_primal(fn, p, y[None], jnp.reshape(v, (1,)))[0]


@_kernel_map.defjvp
def _kernel_map_jvp(primals, tangents):
    fn, y, p = primals
    _, dy, dp = tangents
    v = jax.lax.stop_gradient(getattr(p, fn.name))
    p, y = jax.lax.stop_gradient(p), jax.lax.stop_gradient(y)
    h = 1e-4 * (1.0 + jnp.abs(v))
    # The map at v, v -+ h and v -+ 2h in one call of five lanes: the five-point central
    # difference, whose error (h^4 and rounding / h) is about 1e-10 relative (3e-11 measured
    # against forward mode through the JAX step).
    out = _kernel_primal(fn, p, jnp.broadcast_to(y, (5,) + y.shape), jnp.stack([v, v - h, v + h, v - 2 * h, v + 2 * h]))
    dP_dv = (8 * (out[2] - out[1]) - (out[4] - out[3])) / (12 * h)
    return out[0], _kernel_tangent(fn, p, y, hold_state(dy, fn.model)) + dP_dv * getattr(dp, fn.name)
