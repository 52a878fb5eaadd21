"""Integration over whole mesh periods and the stroboscopic (Poincare) section.

Two integrators share one interface, [`SolverSettings`][]:

- `"rk4"` (the default): the classical fourth-order Runge-Kutta method, written to
  diffrax's solver interface as [`RK4`][] with its four stages unrolled, driven with a
  whole number of steps per mesh period. The step follows the point's own period:
  $n = \\max(n_\\min, \\lceil T / h_\\max \\rceil)$ steps of $T / n$, with
  $T = 2\\pi/\\omega$, so a sweep over `omega` is equally accurate at both ends, and the
  Poincare samples fall exactly on step boundaries. Each period is integrated in its
  own local time $[\\tau_0, \\tau_0 + T]$ (the equations are $T$-periodic in time), which
  keeps the forcing phase accurate in float32 over thousands of periods.
- `"adaptive"`: diffrax's `Dopri8` with a PID step-size controller, landing exactly on
  the period boundaries. Slower; for exact backlash (`eps = 0`) and for references.

With `"rk4"`, a batch is stepped by one of two diffrax solvers with the same
arithmetic: [`FusedGearRK4`][], whose step is one compiled CPU loop over the batch
(`gearjax._kernel`, generated from the model's jaxpr; the default on a CPU), or
[`GearRK4`][], the step as JAX operations (GPUs, and `SolverSettings(kernel="jax")`).
[`resolve_kernel`][] is the one place that decides which. [`simulate`][] (one point,
dense output) always uses `GearRK4`. Both take their RK4 step from `gearjax._rk4`.

Per-point outcomes are [`RESULTS`][] (diffrax's, extended); batched results and files
hold them as small integer codes ([`STATUS_CODES`][]).
"""

from __future__ import annotations

import warnings
from typing import ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from .. import _kernel, _model, _rk4
from .._model import (
    N_STATE,
    GearParams,
    _cast,
    check_model,
    default_state,
    hold_state,
    vector_field,
    waveform_coefficients,
)


class RESULTS(diffrax.RESULTS):
    """The outcome of integrating one parameter point: diffrax's `RESULTS`
    (`successful`, `max_steps_reached`, `nonfinite`, ...) and gearjax's own.

    - `diverged`: some state entry grew past `SolverSettings.divergence`.
    - `solver_failed`: the adaptive solver stopped for another of diffrax's reasons.

    Batched results (sweeps, files) store these as the int8 codes of
    [`STATUS_CODES`][]; [`status_result`][] turns codes back into items.
    """

    diverged = "A state entry grew past the divergence bound (SolverSettings.divergence)."
    solver_failed = "The adaptive solver failed (a diffrax result other than success or the step limit)."


STATUS_CODES: tuple = (RESULTS.successful, RESULTS.nonfinite, RESULTS.diverged, RESULTS.max_steps_reached,
                       RESULTS.solver_failed)  # fmt: skip
"""The [`RESULTS`][] item of each status code stored in arrays and files (code = index)."""

STATUS_OK, STATUS_NONFINITE, STATUS_DIVERGED, STATUS_MAX_STEPS, STATUS_SOLVER_FAILED = range(len(STATUS_CODES))

STATUS_NAMES = {
    STATUS_OK: "ok",
    STATUS_NONFINITE: "non-finite state",
    STATUS_DIVERGED: "diverged (|state| above the divergence bound)",
    STATUS_MAX_STEPS: "step limit reached",
    STATUS_SOLVER_FAILED: "solver failed",
}
"""A short name of each status code, for printing (``gearjax info``)."""


def status_result(code) -> RESULTS:
    """The [`RESULTS`][] item of status code(s) `code` (an int or an integer array)."""
    index = jnp.asarray([int(item._value) for item in STATUS_CODES], jnp.int32)[jnp.asarray(code)]
    return type(RESULTS.successful)(index, RESULTS)


def status_code(result) -> Int[Array, "..."]:
    """The status code of a [`RESULTS`][] (or `diffrax.RESULTS`) item; diffrax failures
    other than the step limit are `solver_failed`."""
    if result._enumeration is not RESULTS:
        result = RESULTS.promote(result)
    code = jnp.asarray(STATUS_SOLVER_FAILED, jnp.int32)
    for k, item in enumerate(STATUS_CODES):
        code = jnp.where(result == item, k, code)
    return code


class RK4(diffrax.AbstractSolver):
    """The classical 4-stage, 4th-order Runge-Kutta method, stages unrolled.

    A fixed-step diffrax solver: use it with `diffrax.ConstantStepSize`, or drive
    `step` directly. Linear interpolation for dense output.
    """

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar = diffrax.LocalLinearInterpolation

    def order(self, terms):
        return 4

    def init(self, terms, t0, t1, y0, args):
        return None

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        del solver_state, made_jump
        h = t1 - t0
        y1 = _rk4.step(lambda y, t: terms.vf(t, y, args), y0, h, t0, t0 + 0.5 * h, t1)
        return y1, None, dict(y0=y0, y1=y1), None, diffrax.RESULTS.successful

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)


class GearRK4(diffrax.AbstractSolver):
    """Classical RK4 for the gear model, with the forcing phase in the solver state.

    The equations depend on time only through $\\theta = \\omega\\tau$. This solver
    carries $(\\cos\\theta, \\sin\\theta)$ and the half-step rotation in its state and
    advances them by rotation, so a step evaluates no trigonometric function; its four
    stages are unrolled. Fixed steps only (`diffrax.ConstantStepSize`). The term's vector
    field is not called: the solver evaluates [`gearjax.vector_field`][]'s physics
    through `phase_vector_field`, with `args = (params, waveform_coefficients(params))`
    (already in the state's dtype). It also works on a batch laid out as `(34, batch)`.
    `model` selects the full model or a reduction (`gearjax.MODELS`).
    """

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar = diffrax.LocalLinearInterpolation
    model: str = eqx.field(static=True, default="full")

    def order(self, terms):
        return 4

    def init(self, terms, t0, t1, y0, args):
        return phase_state(args[0], t0, t1 - t0)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        del made_jump
        c, s, ch, sh = solver_state
        y1, c1, s1 = _gear_rk4_step(args[0], args[1], y0, t1 - t0, c, s, ch, sh, self.model)
        return y1, None, dict(y0=y0, y1=y1), (c1, s1, ch, sh), diffrax.RESULTS.successful

    def func(self, terms, t0, y0, args):
        return vector_field(t0, y0, args[0], self.model)


class FusedGearRK4(diffrax.AbstractSolver):
    """[`GearRK4`][] with the whole step of a batch compiled into one CPU loop.

    The same arithmetic as `GearRK4`, generated as one loop over the lanes, compiled
    by numba and called from XLA as an FFI custom call (see `gearjax._kernel`): XLA
    would otherwise split the step into about a hundred separate loops. Fixed steps
    only. The state is the packed batch `(blocks, 36, W)` of `gearjax._kernel`, the
    forcing phase included; `args` is the packed constants (parameters, step, and
    each lane's step count) laid out as `layout` says; the solver state counts the
    steps taken, and a lane whose own step count is reached is held still.
    Forward-mode derivatives pass (through the fused tangent kernel); reverse mode
    does not.

    **Arguments:**

    - `layout`: the `gearjax._kernel.Layout` of the packed constants.
    """

    layout: _kernel.Layout = eqx.field(static=True)

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar = diffrax.LocalLinearInterpolation

    def order(self, terms):
        return 4

    def init(self, terms, t0, t1, y0, args):
        return jnp.asarray(0, jnp.int32)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        del made_jump
        y1 = _kernel.fused_step(y0, args, solver_state, self.layout)
        return y1, None, dict(y0=y0, y1=y1), solver_state + 1, diffrax.RESULTS.successful

    def func(self, terms, t0, y0, args):
        raise NotImplementedError("FusedGearRK4 steps a packed batch; use gearjax.vector_field")


def phase_state(p: GearParams, t0, h):
    """`(cos, sin)` of $\\omega t_0$ and of the half-step angle $\\omega h / 2$."""
    th = p.omega * t0
    half = 0.5 * p.omega * h
    return jnp.cos(th), jnp.sin(th), jnp.cos(half), jnp.sin(half)


def _gear_rk4_step(p, wave, y, h, c, s, ch, sh, model="full"):
    """`gearjax._rk4.phase_step` over the model's `phase_vector_field` (looked up at
    call time, so a changed model is the model stepped)."""

    def f(y, sin_t, cos_t):
        return _model.phase_vector_field(y, p, sin_t, cos_t, wave, model)

    return _rk4.phase_step(f, y, h, c, s, ch, sh)


class SolverSettings(eqx.Module):
    """How the equations are integrated.

    **Arguments:**

    - `method`: `"rk4"` (fixed steps per period, the default) or `"adaptive"`
      (diffrax `Dopri8` with a PID controller).
    - `min_steps_per_period`: with `"rk4"`, the least number of steps per mesh period
      (default 256). (`steps_per_period`, its old name, still works and warns.)
    - `max_step`: with `"rk4"`, the largest step in dimensionless time (default 0.05):
      at low `omega` the period is long and the step count grows as $T/h_\\max$.
    - `rtol`, `atol`: with `"adaptive"`, the controller's tolerances (default 1e-10).
    - `max_steps`: with `"adaptive"`, the step limit of one solve (default 10^7).
    - `divergence`: a state entry larger than this in magnitude marks the point as
      diverged (default 1e6).
    - `dtype`: `"float64"` (default) or `"float32"`, the dtype of the state.
    - `kernel`: how `"rk4"` steps a batch in [`poincare_batch`][] (and so in sweeps) and
      in [`tangent_period`][]: `"fused"`, one compiled CPU loop per step
      ([`FusedGearRK4`][], about 4x faster on a CPU); `"jax"`, the step as JAX
      operations ([`GearRK4`][]); or `"auto"` (default), fused on the CPU backend when
      numba is installed and JAX otherwise (GPUs). Both give the same result to
      rounding, and both pass forward-mode derivatives (`jax.jvp`, `jax.jacfwd`). If
      the fused kernel cannot be used in this process (see [`resolve_kernel`][]),
      `"auto"` and `"fused"` warn and use the JAX step.
    - `model`: `"full"` (default), `"bending-torsion"` or `"torsional"`: the model or
      one of the reductions the paper compares with (`gearjax.MODELS`), the full
      equations with DOFs held at zero in the same 34-entry state. It is here, with
      the other static choices of a solve, so that it reaches every path: `simulate`,
      `sweep`, `resume` (it is stored in the file), continuation and the analysis.

    With the defaults and the reference parameters (`eps = 0.01`), Poincare samples at
    period-1 points are within 1e-6 of a converged solution; see
    ``benchmarks/accuracy.py`` and ``tests/test_solve.py``.
    """

    method: str = eqx.field(static=True)
    min_steps_per_period: int = eqx.field(static=True)
    max_step: float = eqx.field(static=True)
    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)
    divergence: float = eqx.field(static=True)
    dtype: str = eqx.field(static=True)
    kernel: str = eqx.field(static=True)
    model: str = eqx.field(static=True)

    def __init__(
        self,
        method: str = "rk4",
        min_steps_per_period: int = 256,
        max_step: float = 0.05,
        rtol: float = 1e-10,
        atol: float = 1e-10,
        max_steps: int = 10_000_000,
        divergence: float = 1e6,
        dtype: str = "float64",
        kernel: str = "auto",
        model: str = "full",
        *,
        steps_per_period: int | None = None,
    ):
        if steps_per_period is not None:
            warnings.warn("SolverSettings(steps_per_period=...) is now min_steps_per_period=...",
                          DeprecationWarning, stacklevel=2)  # fmt: skip
            min_steps_per_period = steps_per_period
        self.method = method
        self.min_steps_per_period = min_steps_per_period
        self.max_step = max_step
        self.rtol = rtol
        self.atol = atol
        self.max_steps = max_steps
        self.divergence = divergence
        self.dtype = dtype
        self.kernel = kernel
        self.model = model

    def __check_init__(self):
        check_model(self.model)
        # The fused kernel is written by hand from the full model; the kernel generated
        # from phase_vector_field's jaxpr will carry the reductions' mask. Until then a
        # reduction steps batches with the JAX step (GearRK4).
        if self.kernel == "fused" and self.model != "full":
            raise ValueError(f"kernel='fused' implements model='full' only, got model={self.model!r}; "
                             "use kernel='auto' or 'jax'")
        if self.kernel not in ("auto", "fused", "jax"):
            raise ValueError(f"kernel must be 'auto', 'fused' or 'jax', got {self.kernel!r}")
        if self.kernel == "fused" and not _kernel.available():
            raise ValueError("kernel='fused' needs numba, which is not installed (pip install numba)")
        if self.method not in ("rk4", "adaptive"):
            raise ValueError(f"method must be 'rk4' or 'adaptive', got {self.method!r}")
        n = self.min_steps_per_period
        if isinstance(n, bool) or not (isinstance(n, int | np.integer) and n >= 1):
            raise ValueError(f"min_steps_per_period must be a positive integer, got {n!r}")
        for name in ("max_step", "rtol", "atol", "divergence"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive finite number, got {v!r}")
        if not (isinstance(self.max_steps, int | np.integer) and self.max_steps >= 1):
            raise ValueError(f"max_steps must be a positive integer, got {self.max_steps!r}")
        if self.dtype not in ("float64", "float32"):
            raise ValueError(f"dtype must be 'float64' or 'float32', got {self.dtype!r}")

    @property
    def steps_per_period(self) -> int:
        """Deprecated name of `min_steps_per_period`."""
        warnings.warn("SolverSettings.steps_per_period is now min_steps_per_period", DeprecationWarning, stacklevel=2)
        return self.min_steps_per_period

    def replace(self, **changes) -> SolverSettings:
        """A copy with some fields changed (checked like the constructor)."""
        fields = {f: getattr(self, f) for f in ("method", "min_steps_per_period", "max_step", "rtol", "atol",
                                                 "max_steps", "divergence", "dtype", "kernel", "model")}  # fmt: skip
        return SolverSettings(**{**fields, **changes})

    @property
    def fused(self) -> bool:
        """Whether batches are stepped by the fused CPU kernel: [`resolve_kernel`][]."""
        if self.model != "full":  # see __check_init__: reductions use the JAX step for now
            return False
        return resolve_kernel(self) == "fused"

    @property
    def jnp_dtype(self):
        return jnp.float64 if self.dtype == "float64" else jnp.float32

    def steps(self, omega: ArrayLike, multiple: int = 1) -> Int[Array, "*batch"]:
        """RK4 steps per mesh period at `omega`, rounded up to a multiple of `multiple`:
        $\\max(n_\\min, \\lceil T / h_\\max \\rceil)$ with $T = 2\\pi/\\omega$."""
        omega = jnp.asarray(omega)
        n = jnp.maximum(self.min_steps_per_period, jnp.ceil(2 * jnp.pi / (omega * self.max_step)))
        n = multiple * jnp.ceil(n / multiple)
        return n.astype(jnp.int32)


#: Tangent vectors per call of the fused tangent kernel: `tangent_period` with more
#: runs the kernel on groups of this many (each group recomputes the state's step).
#: One: LLVM does not vectorise the loop of the step with two tangents (too large a
#: body), which makes it slower per tangent than two calls with one.
TANGENT_GROUP = 1


def _layout(params: GearParams, dtype) -> _kernel.Layout:
    p = params.broadcast(params.batch_shape)
    nb = len(p.batch_shape)
    shapes = jax.eval_shape(lambda p: (p, waveform_coefficients(p)), p)
    leaves = jax.tree.map(lambda a: np.zeros((1,) + a.shape[nb:], dtype), shapes)
    return _kernel.layout_for(*leaves, dtype)


def resolve_kernel(settings: SolverSettings, params: GearParams | None = None, dtype=None, *, m: int = 0) -> str:
    """Which step a batch with these settings runs: `"fused"` or `"jax"` (the one place
    where `kernel="auto"` is decided).

    `"jax"` gives `"jax"`. Otherwise the fused kernel is used when JAX's default backend
    is the CPU, numba is installed, and the kernel for these parameters (`params`, by
    default the reference point; `dtype`, default `settings.dtype`; `m` tangent vectors,
    0 for the plain step) passes `gearjax._kernel.check`: generated from the model's
    jaxpr, compiled, registered with XLA, and equal to the JAX step on a small batch
    (once per process and model). When that check fails, a `RuntimeWarning` says why
    and the answer is `"jax"`. `kernel="fused"` on another backend raises `ValueError`.
    """
    if settings.kernel == "jax" or settings.model != "full":
        # The generated kernel is the full model's step; reductions take the JAX step.
        return "jax"
    backend = jax.default_backend()
    if backend != "cpu":
        if settings.kernel == "fused":
            raise ValueError(f"kernel='fused' runs on the CPU only, and JAX's default backend is {backend!r}; "
                             "use kernel='auto' or 'jax'")  # fmt: skip
        return "jax"
    if not _kernel.available():
        return "jax"
    dtype = jnp.dtype(settings.dtype if dtype is None else dtype)
    layout = _layout(GearParams() if params is None else params, dtype)
    spec = _kernel.Spec(layout, TANGENT_GROUP if m else 0)
    return "fused" if _kernel.usable(spec) else "jax"


_TERM = diffrax.ODETerm(vector_field)


def _period_steps(p: GearParams, y, t0, h, n, nmax, model="full"):
    """`n` GearRK4 steps of size `h` from local time `t0`, for every lane of a batch.

    `y` is `(34, batch)` (or `(34,)`); `n`, `h` have the batch shape. The loop runs
    `nmax` times; a lane whose `n` is reached stops changing, so each point keeps its
    own step count whatever batch it is in.
    """
    state = phase_state(p, t0, h)
    args = (p, waveform_coefficients(p))
    solver = GearRK4(model=model)

    def body(i, carry):
        y, state = carry
        y1, _, _, state1, _ = solver.step(_TERM, t0, t0 + h, y, args, state, False)
        active = i < n
        y = jnp.where(active, y1, y)
        state = tuple(jnp.where(active, a, b) for a, b in zip(state1, state))
        return y, state

    return jax.lax.fori_loop(0, nmax, body, (y, state))[0]


def _update_status(status, y, divergence):
    finite = jnp.all(jnp.isfinite(y), axis=0)
    big = jnp.max(jnp.abs(jnp.where(jnp.isfinite(y), y, 0.0)), axis=0) > divergence
    code = jnp.where(~finite, STATUS_NONFINITE, jnp.where(big, STATUS_DIVERGED, STATUS_OK))
    return jnp.where(status == STATUS_OK, code, status)


def _step_plan(p, settings, tau0):
    """Each lane's steps per period `n`, their largest, the step `h` and the start time."""
    n = settings.steps(p.omega)
    h = (2 * jnp.pi / p.omega) / n.astype(p.omega.dtype)
    return n, jnp.max(n), h, jnp.asarray(tau0, p.omega.dtype)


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
    if resolve_kernel(settings, params, y0.dtype) == "fused":
        return _poincare_batch_fused(params, y0, n_transient, n_record, settings, components, tau0)
    p = _cast(params, y0.dtype)
    n, nmax, h, t0 = _step_plan(p, settings, tau0)
    bound = settings.divergence
    comps = None if components is None else jnp.asarray(components)

    def period(carry):
        y, status = carry
        y = _period_steps(p, y, t0, h, n, nmax, settings.model)
        status = _update_status(status, y, bound)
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
    padded = -(-lanes // _kernel.W) * _kernel.W

    def pad(a):  # repeat the last lane
        return jnp.concatenate([a, jnp.repeat(a[-1:], padded - lanes, axis=0)])

    p = jax.tree.map(pad, _cast(params.broadcast((lanes,)), dtype))
    n, nmax, h, t0 = _step_plan(p, settings, tau0)
    c0, s0, ch, sh = phase_state(p, t0, h)
    args = (p, waveform_coefficients(p), ch, sh, h)
    layout = _kernel.Layout.of(args)
    consts = layout.constants(args, n)
    phase = _kernel.pack(jnp.stack([c0, s0]))
    bound = settings.divergence
    comps = np.arange(N_STATE) if components is None else np.asarray(components)

    def period(carry):
        y, status = carry
        y = jnp.concatenate([y[:, :N_STATE], phase], axis=1)
        # The period's steps in one kernel call (FusedGearRK4's step, nmax times over).
        y = _kernel.fused_steps(y, consts, 0, nmax, layout)
        status = _update_status(status, _kernel.unpack(y[:, :N_STATE]), bound)
        ok = status.reshape(-1, 1, _kernel.W) == STATUS_OK
        return jnp.where(ok, y, jnp.nan), status

    y = _kernel.pack(jnp.concatenate([pad(y0).T, jnp.stack([c0, s0])]))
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


def tangent_period(
    params: GearParams,
    y: Float[Array, "batch 34"],
    V: Float[Array, "batch 34 m"],
    settings: SolverSettings = SolverSettings(),
    *,
    tau0: float = 0.0,
):
    """One mesh period of a batch of states and of `m` tangent vectors of each.

    Integrates $y' = F(\\tau, y)$ and its variational equation $V' = \\partial_y F\\, V$
    over one period $[\\tau_0, \\tau_0 + T]$ of each point, with the same fixed RK4
    steps as [`poincare_batch`][] (`settings.steps(omega)` per period), so that
    `V1` is the derivative of the Poincare map applied to `V`: with `V` the identity,
    the monodromy matrix. On a CPU it runs the fused tangent kernel (the JVP of the
    model step, generated from its jaxpr, on groups of [`TANGENT_GROUP`][] vectors,
    the last group padded with zeros);
    otherwise `jax.jvp` of the JAX step. No status checks: a point that blows up gives
    non-finite values. [`map_periods`][] does several periods at once.

    **Arguments:**

    - `params`: a batch of parameter points (leaves broadcastable to `(batch,)`).
    - `y`: the states at `tau0`, `(batch, 34)`.
    - `V`: the tangent vectors, `(batch, 34, m)`.
    - `settings`: a [`SolverSettings`][] with `method="rk4"`.
    - `tau0`: the start time (the section's phase).

    **Returns:** `(y1, V1)`, the state and the tangents one period later, shapes as given.
    """
    if V.ndim != 3 or V.shape[:2] != y.shape:
        raise ValueError(f"V must have shape (batch, {N_STATE}, m) with y's batch, got {V.shape} for y {y.shape}")
    return map_periods(params, y, V, jnp.ones(y.shape[:1], jnp.int32), settings, tau0=tau0)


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
    [`resolve_kernel`][] says so (the state alone, or the state and one tangent per
    call, [`TANGENT_GROUP`][]), else the JAX step and `jax.jvp`. The batch is packed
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
    if resolve_kernel(settings, params, dtype, m=m) != "fused":
        return _map_periods_jax(p, y, V, counts, settings, tau0)
    padded = -(-lanes // _kernel.W) * _kernel.W

    def pad(a):
        return jnp.concatenate([a, jnp.repeat(a[-1:], padded - lanes, axis=0)])

    p, y, counts = jax.tree.map(pad, p), pad(y), pad(counts)
    n, nmax, h, t0 = _step_plan(p, settings, tau0)
    c0, s0, ch, sh = phase_state(p, t0, h)
    args = (p, waveform_coefficients(p), ch, sh, h)
    layout = _kernel.Layout.of(args)
    consts = layout.constants(args, n)
    phase = _kernel.pack(jnp.stack([c0, s0]))
    live = counts.reshape(-1, 1, _kernel.W)  # (blocks, 1, W)
    head = jnp.concatenate([y.T, jnp.stack([c0, s0])])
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
    k = TANGENT_GROUP
    groups = -(-m // k)
    V = jnp.concatenate([pad(V), jnp.zeros((padded, N_STATE, groups * k - m), dtype)], axis=2)  # whole groups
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
    n, nmax, h, t0 = _step_plan(p, settings, tau0)

    def f(yT):
        def period(k, yT):
            return jnp.where(k < counts, _period_steps(p, yT, t0, h, n, nmax, settings.model), yT)

        return jax.lax.fori_loop(0, jnp.max(counts), period, hold_state(yT, settings.model, axis=0))

    yT = y.T
    if V is None:
        return f(yT).T
    y1 = f(yT)
    V1 = jax.vmap(lambda v: jax.jvp(f, (yT,), (v,))[1], in_axes=2, out_axes=2)(V.transpose(1, 0, 2))
    return y1.T, V1.transpose(1, 0, 2)


def poincare_point(params, y0, n_transient, n_record, settings, components=None, tau0=0.0):
    """[`poincare_batch`][] for one point: `(samples, final_state, status)`."""
    p = jax.tree.map(lambda a: jnp.asarray(a)[None], params)
    s, y, st = poincare_batch(p, y0[None], n_transient, n_record, settings, components, tau0)
    return s[0], y[0], st[0]


class Orbit(eqx.Module):
    """The time history of one parameter point, from [`simulate`][].

    **Fields:**

    - `ts`: the sample times, `n_periods * samples_per_period + 1` of them.
    - `ys`: the state at `ts`, shape `(len(ts), 34)`.
    - `poincare`: the state at the end of each period, shape `(n_periods, 34)`.
    - `status`: the status code, 0 when the solve succeeded (see `gearjax.STATUS_NAMES`;
      `result` gives it as a [`RESULTS`][] item).
    - `params`, `settings`: what produced it; `samples_per_period`.
    """

    ts: Float[Array, " samples"]
    ys: Float[Array, "samples 34"]
    poincare: Float[Array, "periods 34"]
    status: Int[Array, ""]
    params: GearParams
    settings: SolverSettings = eqx.field(static=True)
    samples_per_period: int = eqx.field(static=True)
    tau0: float = eqx.field(static=True)

    @property
    def mesh_period(self):
        """The mesh period $2\\pi/\\omega$ in dimensionless time (the forcing's period, not
        the period of the motion: see `gearjax.period` for that)."""
        return 2 * jnp.pi / self.params.omega

    @property
    def period(self):
        """Deprecated name of `mesh_period`."""
        warnings.warn("Orbit.period is now Orbit.mesh_period", DeprecationWarning, stacklevel=2)
        return self.mesh_period

    @property
    def result(self) -> RESULTS:
        """The outcome as a [`RESULTS`][] item."""
        return status_result(self.status)


def _check_state(y0, name="y0") -> np.ndarray:
    arr = np.asarray(y0, dtype=np.float64)
    if arr.shape[-1:] != (N_STATE,):
        raise ValueError(f"{name} must have a last axis of length {N_STATE}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (it holds NaN or inf)")
    return arr


def with_model(settings: SolverSettings, model: str | None) -> SolverSettings:
    """`settings` with its `model` replaced (checked), or unchanged when `model` is None."""
    if model is None or model == settings.model:
        return settings
    import dataclasses

    return dataclasses.replace(settings, model=check_model(model))


def _check_count(name, value, minimum):
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")


def simulate(
    params: GearParams,
    *,
    n_periods: int,
    y0: Float[ArrayLike, "34"] | None = None,
    samples_per_period: int = 64,
    settings: SolverSettings = SolverSettings(),
    tau0: float = 0.0,
    model: str | None = None,
) -> Orbit:
    """Integrate one parameter point over whole mesh periods.

    **Arguments:**

    - `params`: one parameter point (scalar leaves).
    - `n_periods`: how many mesh periods $2\\pi/\\omega$ to integrate.
    - `y0`: the initial state; default ``MODEL.md``'s (engaged at rest, X = B + F_M).
    - `samples_per_period`: dense samples per period in `ys` (default 64). With
      `"rk4"` the step count per period is rounded up to a multiple of it.
    - `settings`: a [`SolverSettings`][]; default fixed-step RK4.
    - `tau0`: start time; the Poincare section is at `tau0 + k T`.
    - `model`: `"full"`, `"bending-torsion"` or `"torsional"`; short for
      `settings=SolverSettings(..., model=model)` (default: `settings.model`). The
      removed DOFs of `y0` are set to zero and stay there.

    **Returns:** an [`Orbit`][] with `ts`, `ys`, `poincare` and `status`.
    """
    settings = with_model(settings, model)
    if not isinstance(params, GearParams):
        raise TypeError(f"params must be a GearParams, got {type(params).__name__}")
    if params.batch_shape != ():
        raise ValueError(
            f"simulate takes one parameter point; params has batch shape {params.batch_shape} "
            "(use gearjax.sweep for batches)"
        )
    _check_count("n_periods", n_periods, 1)
    _check_count("samples_per_period", samples_per_period, 1)
    if not np.isfinite(tau0):
        raise ValueError(f"tau0 must be finite, got {tau0!r}")
    dtype = settings.jnp_dtype
    y0 = default_state(params, dtype) if y0 is None else jnp.asarray(_check_state(y0), dtype)
    y0 = hold_state(y0, settings.model, axis=-1)
    if settings.method == "rk4":
        ts, ys, status = _simulate_rk4(params, y0, n_periods, samples_per_period, settings, tau0)
    else:
        ts, ys, status = _simulate_adaptive(params, y0, n_periods, samples_per_period, settings, tau0)
    return Orbit(
        ts=ts,
        ys=ys,
        poincare=ys[samples_per_period::samples_per_period],
        status=status,
        params=params,
        settings=settings,
        samples_per_period=samples_per_period,
        tau0=float(tau0),
    )


@eqx.filter_jit
def _simulate_rk4(params, y0, n_periods, spp, settings, tau0):
    dtype = y0.dtype
    p = _cast(params, dtype)
    T = 2 * jnp.pi / p.omega
    n = settings.steps(p.omega, multiple=spp)
    h = T / n.astype(dtype)
    sub = n // spp
    t0 = jnp.asarray(tau0, dtype)
    k = jnp.arange(spp, dtype=dtype)

    def period(carry, _):
        y, status = carry

        def sample(y, j):
            y = _period_steps(p, y, t0 + j * sub.astype(dtype) * h, h, sub, sub, settings.model)
            return y, y

        y, ys = jax.lax.scan(sample, y, k)
        status = _update_status(status, y, settings.divergence)
        return (y, status), ys

    (_, status), ys = jax.lax.scan(period, (y0, jnp.asarray(0, jnp.int32)), None, length=n_periods)
    ys = jnp.concatenate([y0[None], ys.reshape(-1, N_STATE)])
    ts = t0 + T * jnp.arange(n_periods * spp + 1, dtype=dtype) / spp
    return ts, ys, status


@eqx.filter_jit
def _simulate_adaptive(params, y0, n_periods, spp, settings, tau0):
    dtype = y0.dtype
    p = _cast(params, dtype)
    T = 2 * jnp.pi / p.omega
    t0 = jnp.asarray(tau0, dtype)
    ts = t0 + T * jnp.arange(n_periods * spp + 1, dtype=dtype) / spp
    period_ends = t0 + T * jnp.arange(1, n_periods + 1, dtype=dtype)
    controller = diffrax.ClipStepSizeController(
        diffrax.PIDController(rtol=settings.rtol, atol=settings.atol), step_ts=period_ends
    )
    model = settings.model
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(lambda t, y, p: vector_field(t, y, p, model)),
        diffrax.Dopri8(),
        t0,
        ts[-1],
        T / 64,
        y0,
        args=p,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=controller,
        max_steps=settings.max_steps,
        throw=False,
    )
    status = status_code(sol.result)
    status = _update_status(status, sol.ys[-1], settings.divergence)
    return ts, sol.ys, status.astype(jnp.int32)
