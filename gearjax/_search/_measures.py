"""Differentiable measures of a settled periodic orbit: the stability margin and the
vibration (mesh force, transmission error, tooth separation) over one period sampled
at every RK4 step, from one orbit solve."""

from __future__ import annotations

import dataclasses
import math
import warnings

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .._compat import renamed
from .._integrate import SolverSettings, StaticMap
from .._model import GearParams, _abs_e
from .._orbits import MOVED_INTO_SHOOTING, Shooting, check_settings
from .._results import Result
from ._margin import margin, orbit_function

OBJECTIVES: tuple[str, ...] = ("mesh_force_rms", "dte_rms", "separated_fraction")
"""What [`optimize`][] can minimise: fields of [`OrbitMeasures`][] (the names of the
same quantities of [`MeshMeasures`][])."""

#: The objectives' names before 0.2 (old -> new), accepted with a warning.
RENAMED_OBJECTIVES = {"transmission_error_rms": "dte_rms", "separation_fraction": "separated_fraction"}


def check_objective(objective: str) -> str:
    """`objective`, one of [`OBJECTIVES`][] (an old name warns and gives the new one)."""
    if objective in RENAMED_OBJECTIVES:
        new = RENAMED_OBJECTIVES[objective]
        warnings.warn(f"objective {objective!r} is now {new!r} (the name of the same quantity of MeshMeasures); "
                      "the old name will be removed in the next release (docs/vocabulary.md)", DeprecationWarning,
                      stacklevel=3)  # fmt: skip
        return new
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
    return objective


def _mesh_quantities(p, s, fn: StaticMap):
    _, _, _, lam, force = fn.samples(p, s.y)
    return lam, force


def _rms_dev(x):
    return jnp.sqrt(jnp.mean((x - jnp.mean(x)) ** 2))


class OrbitMeasures(Result):
    """Differentiable measures of a settled periodic orbit, from one Newton solve.

    The mesh measures here are those of [`MeshMeasures`][] (the same names, the same
    definitions), taken over the orbit's period and differentiable; with the margin,
    which only an orbit has. They are two classes because they are two things: a
    trajectory's statistics (every mesh measure, by hard thresholds, of any motion)
    and the smooth objectives and constraint of a design search (of a periodic orbit,
    with gradients); `tests/test_model_matrix.py` holds the shared ones equal.

    **Fields** (shape: the batch shape; NaN where Newton did not converge):

    - `margin`: $1 - \\max_i|\\mu_i|$, as [`stability_margin`][].
    - `mesh_force_rms`: the RMS of the dynamic mesh force,
      $\\sqrt{\\langle (P - \\langle P\\rangle)^2\\rangle}$ ($\\langle P\\rangle = F_M$ on a
      periodic orbit, so this is the RMS of $P - F_M$): `MeshMeasures.mesh_force_rms`.
    - `dte_rms`: the RMS of the dynamic transmission error,
      $\\sqrt{\\langle (\\lambda - \\langle\\lambda\\rangle)^2\\rangle}$, $\\lambda$ the mesh
      deflection along the line of action: `MeshMeasures.dte_rms`.
    - `separated_fraction`: the fraction of the period with the teeth separated,
      smoothed (so that it has a gradient): the mean of
      $\\tfrac12(1 + \\tanh((B - |\\lambda|_\\epsilon)/w))$, 1 inside the backlash
      ($|\\lambda| < B$) and 0 in drive- or back-side contact; `MeshMeasures.separated_fraction`
      as the width `w` goes to 0.

    Averages are over every RK4 step of the orbit's `period` mesh periods (the
    trapezoidal rule of a periodic function).
    """

    margin: Array
    mesh_force_rms: Array
    dte_rms: Array
    separated_fraction: Array
    settings: SolverSettings | None = eqx.field(static=True, default=None)

    @property
    def transmission_error_rms(self) -> Array:
        """The old name of `dte_rms` (warns)."""
        warnings.warn("OrbitMeasures.transmission_error_rms is now OrbitMeasures.dte_rms (MeshMeasures' name); the "
                      "old name will be removed in the next release", DeprecationWarning, stacklevel=2)  # fmt: skip
        return self.dte_rms

    @property
    def separation_fraction(self) -> Array:
        """The old name of `separated_fraction` (warns)."""
        warnings.warn("OrbitMeasures.separation_fraction is now OrbitMeasures.separated_fraction (MeshMeasures' "
                      "name); the old name will be removed in the next release", DeprecationWarning,
                      stacklevel=2)  # fmt: skip
        return self.separated_fraction


class _Measures(eqx.Module):
    width: float = eqx.field(static=True)

    def __call__(self, p, s, fn):
        lam, force = _mesh_quantities(p, s, fn)
        frac = jnp.mean(0.5 * (1.0 + jnp.tanh((p.B - _abs_e(lam, p.eps)) / self.width)))
        return OrbitMeasures(margin(p, s, fn), _rms_dev(force), _rms_dev(lam), frac)


@renamed("orbit_measures", **MOVED_INTO_SHOOTING)
def orbit_measures(
    params: GearParams,
    *,
    period: int = 1,
    y0: Float[ArrayLike, "*batch 34"] | None = None,
    settings: SolverSettings | None = None,
    width: float = 0.05,
    n_steps: int | None = None,
    shooting: Shooting | None = None,
) -> OrbitMeasures:
    """The stability margin and the vibration measures of the period-`period` orbit,
    from one Newton solve: objective and constraints of a design search together.

    Differentiable as [`stability_margin`][]: the orbit implicitly, the period sampled
    at every RK4 step by forward mode through the steps, and `jax.grad` through the
    forward-mode Jacobian (see [`stability_margin`][]), e.g.
    `jax.grad(lambda p: gearjax.orbit_measures(p).mesh_force_rms)(params)`.

    **Arguments:** as [`stability_margin`][], and `width` (> 0), the smoothing width of
    the separated fraction in the units of $\\lambda$ (the half backlash is `B`).

    **Returns:** an [`OrbitMeasures`][].
    """
    if isinstance(width, bool) or not (isinstance(width, int | float) and math.isfinite(width) and width > 0):
        raise ValueError(f"width must be a positive number, got {width!r}")
    settings = check_settings(settings)
    out = orbit_function(_Measures(float(width)), params, period, y0, settings, n_steps, shooting)
    return dataclasses.replace(out, settings=settings)


def mesh_force_rms(params: GearParams, **kwargs) -> Float[Array, "*batch"]:
    """`orbit_measures(params, **kwargs).mesh_force_rms`: the RMS of the dynamic mesh
    force over the settled orbit (see [`OrbitMeasures`][])."""
    return orbit_measures(params, **kwargs).mesh_force_rms


def dte_rms(params: GearParams, **kwargs) -> Float[Array, "*batch"]:
    """`orbit_measures(params, **kwargs).dte_rms`: the RMS of the dynamic
    transmission error over the settled orbit (see [`OrbitMeasures`][])."""
    return orbit_measures(params, **kwargs).dte_rms


def separated_fraction(params: GearParams, **kwargs) -> Float[Array, "*batch"]:
    """`orbit_measures(params, **kwargs).separated_fraction`: the smoothed fraction of
    the period with the teeth separated (see [`OrbitMeasures`][])."""
    return orbit_measures(params, **kwargs).separated_fraction
