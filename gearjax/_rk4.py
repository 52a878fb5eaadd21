"""The classical fourth-order Runge-Kutta step, written once.

Every integrator of gearjax takes its RK4 step from here: the diffrax solvers
`gearjax.RK4` and `gearjax.GearRK4`, the batched period loops of `gearjax._integrate` (`period_steps`), and
the fused CPU kernel, which `gearjax._kernel` generates from the jaxpr of
[`phase_step`][] (so the kernel's arithmetic is this module's, in this order). The JAX
step of the orbits and searches is [`rolled_phase_step`][], the same step with its
stages as a loop (the weighted sum taken stage by stage: equal to rounding).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax


def _axpy(a, x, y):
    """$y + a x$ over matching pytrees (a state may be an array or a tuple of arrays)."""
    return jax.tree.map(lambda xi, yi: yi + a * xi, x, y)


def step(f: Callable[[Any, Any], Any], y, h, a0, am, a1):
    """One classical RK4 step of $y' = f(y, a)$ with step `h`.

    **Arguments:**

    - `f`: the vector field, `f(y, a)`; `a` carries the time dependence.
    - `y`: the state (an array, or a pytree of arrays).
    - `h`: the step.
    - `a0`, `am`, `a1`: what `f` is given at the start, the middle and the end of the
      step (the time $t_0$, $t_0 + h/2$, $t_0 + h$, or the forcing phase there).

    **Returns:** $y + \\tfrac{h}{6}(k_1 + 2(k_2 + k_3) + k_4)$.
    """
    half = 0.5 * h
    k1 = f(y, a0)
    k2 = f(_axpy(half, k1, y), am)
    k3 = f(_axpy(half, k2, y), am)
    k4 = f(_axpy(h, k3, y), a1)
    h6 = h / 6.0
    return jax.tree.map(lambda y, k1, k2, k3, k4: y + h6 * (k1 + 2.0 * (k2 + k3) + k4), y, k1, k2, k3, k4)


def phase_step(f: Callable, y, h, c, s, ch, sh):
    """One RK4 step of a system forced through the phase $\\theta = \\omega\\tau$ only.

    The phase is carried as $(\\cos\\theta, \\sin\\theta)$ and advanced by rotation with
    the half-step $(\\cos\\frac{\\omega h}{2}, \\sin\\frac{\\omega h}{2})$ = `(ch, sh)`, so
    the step evaluates no trigonometric function.

    **Arguments:**

    - `f`: the vector field `f(y, sin_theta, cos_theta)`.
    - `y`, `h`: the state and the step.
    - `c`, `s`: the cosine and sine of the phase at the start of the step.
    - `ch`, `sh`: the cosine and sine of the half-step angle.

    **Returns:** `(y1, c1, s1)`, the state and the phase at the end of the step.
    """
    cm, sm = c * ch - s * sh, s * ch + c * sh
    ce, se = cm * ch - sm * sh, sm * ch + cm * sh
    y1 = step(lambda y, a: f(y, *a), y, h, (s, c), (sm, cm), (se, ce))
    return y1, ce, se


def rolled_phase_step(f: Callable, y, h, c, s, ch, sh):
    """[`phase_step`][] with its four stages as one loop (`lax.scan`) over one
    evaluation of `f`: the same step (to rounding: the weights are summed stage by
    stage), with a quarter of the program, which is what compilation time and the
    size of derivative programs follow."""
    cm, sm = c * ch - s * sh, s * ch + c * sh
    ce, se = cm * ch - sm * sh, sm * ch + cm * sh
    jnp = jax.numpy
    dtype = jnp.result_type(y, h)
    h = jnp.asarray(h, dtype)
    half = 0.5 * h
    nodes = jnp.stack([jnp.zeros_like(h), half, half, h])  # y + nodes[i] * k_{i-1}
    weights = jnp.stack([h / 6.0, h / 3.0, h / 3.0, h / 6.0])
    phases = jnp.broadcast_arrays(s, sm, se, c, cm, ce)
    sins = jnp.stack([phases[0], phases[1], phases[1], phases[2]])
    coss = jnp.stack([phases[3], phases[4], phases[4], phases[5]])
    y = jnp.asarray(y, dtype)

    def stage(carry, x):
        k, acc = carry
        a, b, si, co = x
        k = f(y + a * k, si, co)
        return (k, acc + b * k), None

    zeros = jax.numpy.zeros_like(y)
    (_, acc), _ = jax.lax.scan(stage, (zeros, zeros), (nodes, weights, sins, coss))
    return y + acc, ce, se


# What this module defined, as it ends its import: the fused kernels keep their traced step
# on disk only while every name here is what it defined (`gearjax._kernel._source`).
_AS_DEFINED = dict(globals())
