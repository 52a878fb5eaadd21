"""A bifurcation's parameter located again at other parameters, differentiable
([`bifurcation_value`][])."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._integrate import SolverSettings, StaticMap
from .._model import N_STATE, GearParams, _cast, check_continuous
from .._orbits import cacheable, check_period, check_settings
from ._branch import SpecialPoint
from ._curve import _SHOOTING, _SIGMA, _augmented, _check_point, _Curve
from ._static import one_point, steps_per_period


class _Square(eqx.Module):
    """The augmented system with one free parameter, as [`Shooting.solve`][] takes it:
    $z \\mapsto z + (P^n(y) - y, g)$, square (35 or 36 unknowns)."""

    curve: _Curve

    def __call__(self, z, args):
        p, borders = args
        return z + _augmented(self.curve, z, p, borders)


@cacheable
@eqx.filter_jit
def _located_value(curve, p, z0):
    # The borders: the singular vectors of A's smallest singular values at the start
    # (constants of the system: not differentiated).
    y0, q0, kappa = curve.unpack(jax.lax.stop_gradient(p), z0)
    M = curve.monodromy(y0, q0)
    eye = jnp.eye(N_STATE, dtype=M.dtype)
    A = M @ M - 2.0 * kappa * M + eye if curve.kind == "Neimark-Sacker" else M - _SIGMA[curve.kind] * eye
    U, _, Vt = jnp.linalg.svd(A)
    k = curve.n_test
    borders = jax.lax.stop_gradient((U[:, -k:], Vt[-k:].T))
    sol = _SHOOTING.solve(_Square(curve), z0, (p, borders), monodromy=False)
    return jnp.where(sol.ok, sol.value[N_STATE], jnp.nan)


def bifurcation_value(
    params: GearParams,
    point: SpecialPoint,
    name: str,
    *,
    period: int = 1,
    settings: SolverSettings | None = None,
    n_steps: int | None = None,
):
    """The value of the parameter `name` at which the orbit of `point` (a fold,
    period-doubling or Neimark-Sacker [`SpecialPoint`][] of a branch in `name`) has its
    bifurcation, the other parameters at `params`: differentiable with respect to
    `params` (`jax.grad`, `jax.jacfwd`), as the stability margin is.

    The augmented system of [`bifurcation_curve`][] with `name` its one free parameter
    ($P^n(y; a) = y$, $g(y, a) = 0$, square) is solved by Newton from the point's state
    and value, and differentiated by the implicit function theorem (optimistix's
    `ImplicitAdjoint`): $d a/d p = -[\\partial_z R]^{-1} \\partial_p R$, whose
    $\\partial_p g$ is again $-w^T (\\partial_p A)\\,v$. Moving `params` moves the point
    along its bifurcation curve: the derivative is the slope of that curve.

    **Arguments:**

    - `params`: the parameters (scalar leaves; `name`'s own value is ignored: the point's
      starts Newton). Traced values are fine: the function may sit inside `jax.jit`.
    - `point`: the branch's special point (its `state`, `value`, `kind`,
      `multiplier`); `name`: the branch's parameter.
    - `period`, `settings`, `n_steps`: the branch's (default period 1, the default
      settings, the sweep's rule at the point). A Neimark-Sacker point holds the
      entries (1, 1) and (2, 2) of its bordered $G$ at zero.

    **Returns:** a scalar (NaN where Newton does not converge).
    """
    point = _check_point(point)
    check_continuous(name)
    settings = check_settings(settings)
    one_point(params, "bifurcation_value")
    dtype = settings.jnp_dtype
    n = int(settings.steps(float(point.value))) if (n_steps is None and name == "omega") else n_steps
    n = steps_per_period(params, settings, n)
    fn = StaticMap.of(settings, check_period(period), n)
    kind = point.kind
    y = np.asarray(point.state, float)
    kappa = float(np.real(point.multiplier)) if kind == "Neimark-Sacker" else _SIGMA[kind]
    z0 = np.concatenate([y, [float(point.value)]] + ([[kappa]] if kind == "Neimark-Sacker" else []))
    curve = _Curve(kind=kind, names=(name,), pair=((0, 0), (1, 1)), fn=fn)
    return _located_value(curve, _cast(params, dtype), jnp.asarray(z0, dtype))
