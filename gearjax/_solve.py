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
(`gearjax._kernel`; the default on a CPU), or [`GearRK4`][], the step as JAX operations
(GPUs, and `SolverSettings(kernel="jax")`). [`simulate`][] (one point, dense output)
always uses `GearRK4`.
"""

from __future__ import annotations

from typing import ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from . import _kernel
from ._model import (
    N_STATE,
    GearParams,
    _cast,
    check_model,
    default_state,
    hold_state,
    phase_vector_field,
    vector_field,
    waveform_coefficients,
)

# Per-point status codes, stored with every result.
STATUS_OK = 0
STATUS_NONFINITE = 1
STATUS_DIVERGED = 2
STATUS_MAX_STEPS = 3
STATUS_SOLVER_FAILED = 4
STATUS_NAMES = {
    STATUS_OK: "ok",
    STATUS_NONFINITE: "non-finite state",
    STATUS_DIVERGED: "diverged (|state| above the divergence bound)",
    STATUS_MAX_STEPS: "step limit reached",
    STATUS_SOLVER_FAILED: "solver failed",
}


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
        half = 0.5 * h
        tm = t0 + half
        k1 = terms.vf(t0, y0, args)
        k2 = terms.vf(tm, y0 + half * k1, args)
        k3 = terms.vf(tm, y0 + half * k2, args)
        k4 = terms.vf(t1, y0 + h * k3, args)
        y1 = y0 + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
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
    each lane's step count); the solver state counts the steps taken, and a lane
    whose own step count is reached is held still. Forward-mode derivatives pass
    (the kernel has a JVP rule); reverse mode does not.
    """

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar = diffrax.LocalLinearInterpolation

    def order(self, terms):
        return 4

    def init(self, terms, t0, t1, y0, args):
        return jnp.asarray(0, jnp.int32)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        del made_jump
        y1 = _kernel.fused_step(y0, args, solver_state)
        return y1, None, dict(y0=y0, y1=y1), solver_state + 1, diffrax.RESULTS.successful

    def func(self, terms, t0, y0, args):
        raise NotImplementedError("FusedGearRK4 steps a packed batch; use gearjax.vector_field")


def phase_state(p: GearParams, t0, h):
    """`(cos, sin)` of $\\omega t_0$ and of the half-step angle $\\omega h / 2$."""
    th = p.omega * t0
    half = 0.5 * p.omega * h
    return jnp.cos(th), jnp.sin(th), jnp.cos(half), jnp.sin(half)


def _gear_rk4_step(p, wave, y, h, c, s, ch, sh, model="full"):
    cm, sm = c * ch - s * sh, s * ch + c * sh
    ce, se = cm * ch - sm * sh, sm * ch + cm * sh
    half = 0.5 * h
    k1 = phase_vector_field(y, p, s, c, wave, model)
    k2 = phase_vector_field(y + half * k1, p, sm, cm, wave, model)
    k3 = phase_vector_field(y + half * k2, p, sm, cm, wave, model)
    k4 = phase_vector_field(y + h * k3, p, se, ce, wave, model)
    return y + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4), ce, se


class SolverSettings(eqx.Module):
    """How the equations are integrated.

    **Arguments:**

    - `method`: `"rk4"` (fixed steps per period, the default) or `"adaptive"`
      (diffrax `Dopri8` with a PID controller).
    - `steps_per_period`: with `"rk4"`, the least number of steps per mesh period
      (default 256).
    - `max_step`: with `"rk4"`, the largest step in dimensionless time (default 0.05):
      at low `omega` the period is long and the step count grows as $T/h_\\max$.
    - `rtol`, `atol`: with `"adaptive"`, the controller's tolerances (default 1e-10).
    - `max_steps`: with `"adaptive"`, the step limit of one solve (default 10^7).
    - `divergence`: a state entry larger than this in magnitude marks the point as
      diverged (default 1e6).
    - `dtype`: `"float64"` (default) or `"float32"`, the dtype of the state.
    - `kernel`: how `"rk4"` steps a batch in [`poincare_batch`][] (and so in sweeps):
      `"fused"`, one compiled CPU loop per step ([`FusedGearRK4`][], about 4x faster
      on a CPU); `"jax"`, the step as JAX operations ([`GearRK4`][]); or `"auto"`
      (default), fused on the CPU backend when numba is installed and JAX otherwise
      (GPUs). Both give the same result to rounding, and both pass forward-mode
      derivatives (`jax.jvp`, `jax.jacfwd`).
    - `model`: `"full"` (default), `"bending-torsion"` or `"torsional"`: the model or
      one of the reductions the paper compares with (`gearjax.MODELS`), the full
      equations with DOFs held at zero in the same 34-entry state. It is here, with
      the other static choices of a solve, so that it reaches every path: `simulate`,
      `sweep`, `resume` (it is stored in the file), continuation and the analysis.

    With the defaults and the reference parameters (`eps = 0.01`), Poincare samples at
    period-1 points are within 1e-6 of a converged solution; see
    ``benchmarks/accuracy.py`` and ``tests/test_solve.py``.
    """

    method: str = eqx.field(static=True, default="rk4")
    steps_per_period: int = eqx.field(static=True, default=256)
    max_step: float = eqx.field(static=True, default=0.05)
    rtol: float = eqx.field(static=True, default=1e-10)
    atol: float = eqx.field(static=True, default=1e-10)
    max_steps: int = eqx.field(static=True, default=10_000_000)
    divergence: float = eqx.field(static=True, default=1e6)
    dtype: str = eqx.field(static=True, default="float64")
    kernel: str = eqx.field(static=True, default="auto")
    model: str = eqx.field(static=True, default="full")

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
        if not (isinstance(self.steps_per_period, int | np.integer) and self.steps_per_period >= 1):
            raise ValueError(f"steps_per_period must be a positive integer, got {self.steps_per_period!r}")
        for name in ("max_step", "rtol", "atol", "divergence"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive finite number, got {v!r}")
        if not (isinstance(self.max_steps, int | np.integer) and self.max_steps >= 1):
            raise ValueError(f"max_steps must be a positive integer, got {self.max_steps!r}")
        if self.dtype not in ("float64", "float32"):
            raise ValueError(f"dtype must be 'float64' or 'float32', got {self.dtype!r}")

    @property
    def fused(self) -> bool:
        """Whether batches are stepped by the fused CPU kernel (see `kernel`)."""
        backend = jax.default_backend()
        if self.model != "full":  # see __check_init__: reductions use the JAX step for now
            return False
        if self.kernel == "auto":
            return backend == "cpu" and _kernel.available()
        if self.kernel == "fused" and backend != "cpu":
            raise ValueError(f"kernel='fused' runs on the CPU only, and JAX's default backend is {backend!r}; "
                             "use kernel='auto' or 'jax'")  # fmt: skip
        return self.kernel == "fused"

    @property
    def jnp_dtype(self):
        return jnp.float64 if self.dtype == "float64" else jnp.float32

    def steps(self, omega: ArrayLike, multiple: int = 1) -> Int[Array, "*batch"]:
        """RK4 steps per mesh period at `omega`, rounded up to a multiple of `multiple`."""
        omega = jnp.asarray(omega)
        n = jnp.maximum(self.steps_per_period, jnp.ceil(2 * jnp.pi / (omega * self.max_step)))
        n = multiple * jnp.ceil(n / multiple)
        return n.astype(jnp.int32)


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
    `settings.fused` (the default on a CPU) the steps run in [`FusedGearRK4`][]'s
    compiled kernel; otherwise in pure JAX ([`GearRK4`][]).
    """
    if settings.fused:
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


_FUSED_SOLVER = FusedGearRK4()


def _poincare_batch_fused(params, y0, n_transient, n_record, settings, components, tau0):
    """[`poincare_batch`][] with [`FusedGearRK4`][]: the batch padded to whole blocks of
    lanes and packed once; each period resets the phase rows to the period's start."""
    dtype = y0.dtype
    lanes = y0.shape[0]
    padded = -(-lanes // _kernel.W) * _kernel.W

    def pad(a):  # repeat the last lane
        return jnp.concatenate([a, jnp.repeat(a[-1:], padded - lanes, axis=0)])

    p = jax.tree.map(pad, _cast(params.broadcast((lanes,)), dtype))
    n, nmax, h, t0 = _step_plan(p, settings, tau0)
    c0, s0, ch, sh = phase_state(p, t0, h)
    consts = _kernel.constants(p, waveform_coefficients(p), ch, sh, h, n)
    phase = _kernel.pack(jnp.stack([c0, s0]))
    bound = settings.divergence
    comps = np.arange(N_STATE) if components is None else np.asarray(components)

    def period(carry):
        y, status = carry
        y = jnp.concatenate([y[:, :N_STATE], phase], axis=1)

        def body(_, c):
            y, i = c
            y, _, _, i, _ = _FUSED_SOLVER.step(_TERM, t0, t0, y, consts, i, False)
            return y, i

        y = jax.lax.fori_loop(0, nmax, body, (y, jnp.asarray(0, jnp.int32)))[0]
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
    - `status`: 0 when the solve succeeded (see `gearjax.STATUS_NAMES`).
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
    def period(self):
        """The mesh period $2\\pi/\\omega$ in dimensionless time."""
        return 2 * jnp.pi / self.params.omega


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
    status = jnp.where(
        sol.result == diffrax.RESULTS.successful,
        STATUS_OK,
        jnp.where(sol.result == diffrax.RESULTS.max_steps_reached, STATUS_MAX_STEPS, STATUS_SOLVER_FAILED),
    )
    status = _update_status(status, sol.ys[-1], settings.divergence)
    return ts, sol.ys, status.astype(jnp.int32)
