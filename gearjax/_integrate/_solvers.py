"""The RK4 solvers, written to diffrax's solver interface: [`RK4`][], [`GearRK4`][] (the
gear model with its forcing phase in the solver state) and [`FusedGearRK4`][] (the same
step compiled into one CPU loop over a batch, `gearjax._kernel`)."""

from __future__ import annotations

from typing import ClassVar

import diffrax
import equinox as eqx
import jax.numpy as jnp

from .. import _kernel, _rk4
from .._model import vector_field
from ._step import gear_rk4_step, phase_state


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
    stages are one loop (`gearjax._rk4.rolled_phase_step`). Fixed steps only
    (`diffrax.ConstantStepSize`). The term's vector field is not called: the solver
    evaluates [`gearjax.vector_field`][]'s physics through `phase_vector_field`, with
    `args = (params, waveform_coefficients(params))` (already in the state's dtype).
    It also works on a batch laid out as `(34, batch)`.
    `model` selects the full model or a reduction (`gearjax.MODELS`); `rolled=False`
    writes the stages out (a larger program that runs about twice as fast).
    """

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar = diffrax.LocalLinearInterpolation
    model: str = eqx.field(static=True, default="full")
    rolled: bool = eqx.field(static=True, default=True)

    def order(self, terms):
        return 4

    def init(self, terms, t0, t1, y0, args):
        return phase_state(args[0], t0, t1 - t0)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        del made_jump
        c, s, ch, sh = solver_state
        y1, c1, s1 = gear_rk4_step(args[0], args[1], y0, t1 - t0, c, s, ch, sh, self.model, self.rolled)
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
