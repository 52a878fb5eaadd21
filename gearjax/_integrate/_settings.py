"""[`SolverSettings`][]: how the equations are integrated, and [`resolve_kernel`][], the
one place that decides which step a batch runs."""

from __future__ import annotations

import dataclasses
import functools
import math
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Int

from .. import _kernel
from .._model import N_STATE, GearParams, check_model, waveform_coefficients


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
        self.model = check_model(model)  # canonical: "full", "torsional+paper-sign", "paper", ...

    def __check_init__(self):
        check_model(self.model)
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
        return resolve_kernel(self) == "fused"

    @property
    def jnp_dtype(self):
        return jnp.float64 if self.dtype == "float64" else jnp.float32

    def steps(self, omega: ArrayLike, multiple: int = 1) -> Int[Array, "*batch"]:
        """RK4 steps per mesh period at `omega`, rounded up to a multiple of `multiple`:
        $\\max(n_\\min, \\lceil T / h_\\max \\rceil)$ with $T = 2\\pi/\\omega$."""
        # NumPy for concrete values: eager jnp operations would each compile a program.
        xp = jnp if isinstance(omega, jax.core.Tracer) else np
        omega = xp.asarray(omega)
        n = xp.maximum(self.min_steps_per_period, xp.ceil(2 * np.pi / (omega * self.max_step)))
        n = multiple * xp.ceil(n / multiple)
        return jnp.asarray(n.astype(np.int32))


#: Tangent vectors per call of the fused tangent kernel when there are three or more
#: ([`tangent_group`][]): each call steps the state once for all of its tangents, so a
#: monodromy matrix (34 tangents) takes 9 calls of 4 instead of 34 of 1. Measured on
#: one core (AVX2, 16 lanes; ``docs/performance.md``): 205 ns a point-step with one
#: tangent, 170 a tangent with 2, 167 with 3, 152 with 4, 143 with 8 (whose kernel takes
#: three times as long to compile as 4's).
TANGENT_GROUP = 4


def tangent_group(m: int) -> int:
    """Tangents per call of the fused tangent kernel for `m` tangent vectors:
    [`TANGENT_GROUP`][] from three on (the last group padded with zeros: 34 tangents in
    9 calls of 4), else one a call (one or two tangents: padding them to 4 would cost
    more than it saves). Two kernels at most, whatever `m`."""
    return TANGENT_GROUP if m >= 3 else 1


def _with_waveform(p):
    return p, waveform_coefficients(p)


def kernel_layout(params: GearParams, dtype, model: str = "full") -> _kernel.Layout:
    """The packed constants' layout for a batch of `params` (it depends on the shapes of
    the leaves beyond the batch axes only, and is worked out once per shape) and the
    model the kernel steps."""
    p = params.broadcast(params.batch_shape)
    nb = len(p.batch_shape)
    leaves, tree = jax.tree.flatten(p)
    return _layout_of(tree, tuple(np.shape(a)[nb:] for a in leaves), jnp.dtype(dtype), check_model(model))


@functools.lru_cache(maxsize=64)
def _layout_of(tree, shapes, dtype, model) -> _kernel.Layout:
    one = jax.tree.unflatten(tree, [np.zeros((1,) + s, dtype) for s in shapes])
    out = jax.eval_shape(_with_waveform, one)
    leaves = jax.tree.map(lambda a: np.zeros(a.shape, dtype), out)
    return _kernel.layout_for(*leaves, dtype, model)


def resolve_kernel(settings: SolverSettings, params: GearParams | None = None, dtype=None, *, m: int = 0,
                   observe: bool = False) -> str:
    """Which step a batch with these settings runs: `"fused"` or `"jax"` (the one place
    where `kernel="auto"` is decided: a sweep records its answer in its file's settings,
    and the section it runs, [`poincare_batch`][], asks the same question).

    `"jax"` gives `"jax"`. With `"auto"`, tangents (`m >= 1`) of a batch of fewer points
    than one block of lanes (`gearjax._kernel.W`, 16) take the JAX step: there the fused
    tangent kernel saves little and its first compilation takes about a minute.
    Otherwise the fused kernel is used when JAX's default backend
    is the CPU, numba is installed, and the kernel for these parameters (`params`, by
    default the reference point; `dtype`, default `settings.dtype`; `m` tangent vectors,
    0 for the plain step; `observe`: the step with the run's observations) passes
    `gearjax._kernel.check`: generated from the model's
    jaxpr, compiled, registered with XLA, and equal to the JAX step on a small batch
    (once per process and model). When that check fails, a `RuntimeWarning` says why
    and the answer is `"jax"`. `kernel="fused"` on another backend raises `ValueError`.
    """
    if settings.kernel == "jax":
        return "jax"
    backend = jax.default_backend()
    if backend != "cpu":
        if settings.kernel == "fused":
            raise ValueError(f"kernel='fused' runs on the CPU only, and JAX's default backend is {backend!r}; "
                             "use kernel='auto' or 'jax'")  # fmt: skip
        return "jax"
    if not _kernel.available():
        return "jax"
    if m and settings.kernel == "auto" and params is not None and math.prod(params.batch_shape) < _kernel.W:
        # Fewer points than one block of lanes: the fused tangent kernel would leave most
        # lanes idle, and its first compilation (numba, once per machine) takes a minute.
        return "jax"
    dtype = jnp.dtype(settings.dtype if dtype is None else dtype)
    layout = kernel_layout(GearParams() if params is None else params, dtype, settings.model)
    spec = _kernel.Spec(layout, tangent_group(m) if m else 0, observe=observe)
    if observe or m:
        # The same run steps its transient with the plain step: compiled meanwhile
        # in another process, where it is not in numba's cache yet, and a run that
        # observes must be able to take both (its transient, then its recorded periods).
        plain = _kernel.Spec(layout)
        _kernel.prefetch(plain)
        if observe and not m and not _kernel.usable(plain):
            return "jax"
    return "fused" if _kernel.usable(spec) else "jax"


def with_model(settings: SolverSettings, model: str | None) -> SolverSettings:
    """`settings` with its `model` replaced (checked), or unchanged when `model` is None."""
    if model is None or model == settings.model:
        return settings

    return dataclasses.replace(settings, model=check_model(model))


def check_count(name, value, minimum):
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")


def check_state(y0, name="y0") -> np.ndarray:
    arr = np.asarray(y0, dtype=np.float64)
    if arr.shape[-1:] != (N_STATE,):
        raise ValueError(f"{name} must have a last axis of length {N_STATE}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (it holds NaN or inf)")
    return arr


def step_plan(p, settings, tau0):
    """Each lane's steps per period `n`, their largest, the step `h` and the start time."""
    n = settings.steps(p.omega)
    h = (2 * jnp.pi / p.omega) / n.astype(p.omega.dtype)
    return n, jnp.max(n), h, jnp.asarray(tau0, p.omega.dtype)
