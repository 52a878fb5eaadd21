"""What [`bifurcation_curve`][] returns: a [`BifurcationCurve`][] and its
[`CurveSpecialPoint`][]s."""

from __future__ import annotations

import equinox as eqx
import numpy as np

from .._integrate import SolverSettings
from .._model import GearParams
from .._results import Result

CURVE_KINDS: tuple[str, ...] = ("fold", "period-doubling", "Neimark-Sacker", "grazing")
"""The kinds of [`BifurcationCurve`][]: the codimension-1 point continued, which holds a
multiplier on the unit circle (+1, -1; a Neimark-Sacker point its pair
$e^{\\pm i\\theta}$, $\\kappa = \\cos\\theta$ free along the curve), or (a grazing) the
orbit's least mesh deflection at $\\pm B$."""

CURVE_SPECIAL_NAMES: tuple[str, ...] = ("cusp", "fold-flip", "1:1 resonance", "1:2 resonance", "1:3 resonance",
                                        "1:4 resonance", "fold-Neimark-Sacker", "flip-Neimark-Sacker",
                                        "grazing-fold", "grazing-flip", "bounds")
"""The kinds of a [`CurveSpecialPoint`][]: the codimension-2 points located on a curve
(see [`CurveSpecialPoint`][] for each), and `"bounds"`, where it leaves its box."""


class CurveSpecialPoint(eqx.Module):
    """A special point of a [`BifurcationCurve`][].

    **Fields:**

    - `kind`: one of `gearjax.CURVE_SPECIAL_NAMES`:
      `"cusp"` (on a fold curve: two fold curves meet and the fold's quadratic
      coefficient vanishes), `"fold-flip"` (a fold curve meets a period-doubling curve:
      multipliers at +1 and -1 at once), `"1:1 resonance"` (a double multiplier +1: a
      fold curve meets a Neimark-Sacker curve, whose angle reaches 0 there),
      `"1:2 resonance"` (a double -1: a period-doubling curve meets a Neimark-Sacker
      curve, angle pi), `"1:3 resonance"`, `"1:4 resonance"` (on a Neimark-Sacker curve,
      angle 2pi/3 and pi/2), `"fold-Neimark-Sacker"`, `"flip-Neimark-Sacker"` (a fold or
      period-doubling curve crossed by a Neimark-Sacker curve: a complex pair on the
      circle beside the real multiplier), `"grazing-fold"`, `"grazing-flip"` (on a
      grazing curve: a real multiplier through +1 or -1, where the grazing curve meets a
      fold or period-doubling curve), `"bounds"` (where the curve leaves the box).
    - `values`: `(2,)`, the two parameters there (first, second); `state`: `(34,)`.
    - `multipliers`: `(34,)`, largest modulus first; `index`: it lies between points
      `index` and `index + 1` of the curve.
    - `residual`: $|\\phi|$ of its test function where it was located.
    """

    kind: str
    values: np.ndarray
    state: np.ndarray
    multipliers: np.ndarray
    index: int
    residual: float = 0.0

    def describe(self) -> str:
        a, b = (float(v) for v in np.asarray(self.values))
        return f"{self.kind} at ({a:.8f}, {b:.8f})"


class BifurcationCurve(Result):
    """A curve of codimension-1 points (folds, period doublings, Neimark-Sacker points or
    grazings of period-`period` orbits) in the plane of two parameters, from
    [`bifurcation_curve`][].

    **Fields** (one row per point, in the order traced):

    - `kind`: one of `gearjax.CURVE_KINDS`; `names`: `(first, second)`, the branch's
      parameter and the second one; `period`.
    - `values`: `(k, 2)`, the two parameters, in `names`' order; `states`: `(k, 34)`,
      the orbit's state at $\\tau = 0$ (a fixed point of $P^{period}$).
    - `multipliers`: `(k, 34)` complex, the monodromy matrix's eigenvalues, largest
      modulus first: one is at +1 (fold) or -1 (period doubling) or a pair at
      $e^{\\pm i\\theta}$ (Neimark-Sacker), to the corrector's tolerance.
    - `kappa`: `(k,)`, $\\kappa = \\cos\\theta$ of a Neimark-Sacker curve (+1 on a fold
      curve, -1 on a period-doubling one, NaN on a grazing curve);
      where $|\\kappa| > 1$ the curve has become a neutral saddle (a real pair
      $\\mu_1\\mu_2 = 1$, no bifurcation: `neutral`).
    - `stable`: `(k,)`, every other multiplier inside the unit circle (the curve then
      bounds a region of stable orbits); `stable_side`: `(k, 2)`, the unit normal in the
      plane (first, second) toward the side where the continued orbit is stable (of a
      fold curve: where its two orbits exist, one of them stable), NaN where not
      `stable` or not determined (and on a grazing curve, across which the contact
      changes, not the stability: there `stable` is every multiplier inside).
    - `special`: the [`CurveSpecialPoint`][]s located along the curve.
    - `stop`: why the curve ended at each end (`"bounds"`, `"max_points"`,
      `"newton failed"`, `"closed"`, `"start"`).
    - `bounds`: `((lo, hi), (lo, hi))`; `n_steps`, `params` (the start), `settings`,
      `evaluations` (corrector solves), `seconds`.
    """

    kind: str
    names: tuple[str, str]
    period: int
    values: np.ndarray
    states: np.ndarray
    multipliers: np.ndarray
    kappa: np.ndarray
    stable: np.ndarray
    stable_side: np.ndarray
    special: tuple[CurveSpecialPoint, ...]
    stop: str
    bounds: tuple = ((float("nan"), float("nan")), (float("nan"), float("nan")))
    n_steps: int = 0
    params: GearParams | None = None
    settings: SolverSettings | None = None
    evaluations: int = 0
    seconds: float = float("nan")

    def __len__(self) -> int:
        return len(self.values)

    @property
    def neutral(self) -> np.ndarray:
        """`(k,)`: a Neimark-Sacker curve's points where $|\\kappa| > 1$ (neutral saddles)."""
        return np.abs(np.asarray(self.kappa)) > 1.0

    def special_points(self, kind: str | None = None) -> tuple[CurveSpecialPoint, ...]:
        """The special points of the curve, of `kind` only if given."""
        return tuple(s for s in self.special if kind is None or s.kind == kind)

    def describe(self) -> str:
        a, b = self.names
        v = np.asarray(self.values)
        lines = [f"{self.kind} curve of period-{self.period} orbits in ({a}, {b}): {len(self)} points, "
                 f"{a} in [{v[:, 0].min():.6g}, {v[:, 0].max():.6g}], {b} in [{v[:, 1].min():.6g}, "
                 f"{v[:, 1].max():.6g}], {int(np.sum(self.stable))} bounding stable orbits; stops: {self.stop}"]
        lines += [f"  {s.describe()}" for s in self.special]
        lines.append(f"{self.evaluations} corrector solves, {self.seconds:.1f} s (model {self.model})")
        return "\n".join(lines)
