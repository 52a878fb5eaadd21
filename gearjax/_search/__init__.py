"""Differentiable measures of the settled motion, and searches that follow their gradients.

- [`poincare_samples`][]: the stroboscopic samples of a trajectory, differentiable in
  reverse mode (`jax.grad`) with respect to every field of [`GearParams`][] and the
  initial state (a static step count, [`steps_per_period`][]).
- [`stability_margin`][]: $1 - \\max_i|\\mu_i|$ of the Floquet multipliers of a periodic
  orbit. The orbit is differentiated implicitly (optimistix's `ImplicitAdjoint`
  through the one [`Shooting`][] solver) and the critical multiplier by first-order
  eigenvalue perturbation ([`critical_multiplier`][]).
- [`orbit_measures`][], [`mesh_force_rms`][], [`dte_rms`][],
  [`separated_fraction`][]: quantities of the settled orbit (one period sampled at
  every RK4 step).
- [`stable_range`][]: the interval of one parameter on which an orbit stays stable;
  [`boundary`][]: the edge of the stable region in a plane of two parameters;
  [`optimize`][]: a design search with the margin as a constraint;
  [`continuation`][]: branches of periodic orbits through folds, with their special
  points and the branches born at period doublings ([`Branch`][]);
  [`bifurcation_curve`][]: a branch's fold, period doubling or Neimark-Sacker point
  continued in a second parameter, with its codimension-2 points ([`BifurcationCurve`][]).
"""

from ._boundary import Boundary as Boundary
from ._boundary import boundary as boundary
from ._branch import Branch as Branch
from ._branch import SpecialPoint as SpecialPoint
from ._continuation import continuation as continuation
from ._curve import bifurcation_curve as bifurcation_curve
from ._curve_result import CURVE_KINDS as CURVE_KINDS
from ._curve_result import CURVE_SPECIAL_NAMES as CURVE_SPECIAL_NAMES
from ._curve_result import BifurcationCurve as BifurcationCurve
from ._curve_result import CurveSpecialPoint as CurveSpecialPoint
from ._curve_value import bifurcation_value as bifurcation_value
from ._design_space import _Space as _Space
from ._margin import stability_margin as stability_margin
from ._measures import OBJECTIVES as OBJECTIVES
from ._measures import OrbitMeasures as OrbitMeasures
from ._measures import dte_rms as dte_rms
from ._measures import mesh_force_rms as mesh_force_rms
from ._measures import orbit_measures as orbit_measures
from ._measures import separated_fraction as separated_fraction
from ._optimize import OptimizeOptions as OptimizeOptions
from ._optimize import OptimizeResult as OptimizeResult
from ._optimize import optimize as optimize
from ._stable_range import stable_range as stable_range
from ._static import poincare_samples as poincare_samples
from ._static import steps_per_period as steps_per_period
