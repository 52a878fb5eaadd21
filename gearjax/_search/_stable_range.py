"""The interval of one parameter on which a periodic orbit stays stable, each end
located by safeguarded Newton iteration on the differentiable stability margin."""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Float

from .._analysis import StableRange
from .._integrate import SolverSettings, StaticMap
from .._model import N_STATE, GearParams, _cast, _unchecked, check_continuous
from .._orbits import (
    BIFURCATION_NAMES,
    Shooting,
    bifurcation_name,
    cacheable,
    check_params,
    check_period,
    check_settings,
    check_shooting,
    critical_multiplier,
    is_real,
    settle,
)
from .._orbits._twoway import Counts, two_ways
from ._margin import settled
from ._static import line_of, one_point

_END_KINDS = BIFURCATION_NAMES + ("bound", "orbit lost")


@dataclasses.dataclass
class _Eval:
    s: float
    y: np.ndarray
    dy: np.ndarray
    m: float
    dm: float
    mu: complex
    valid: bool

    @property
    def good(self):
        return self.valid and self.m > 0


@cacheable
@eqx.filter_jit
def _margin_along(p, name, theta, y0, fn, shooting):
    """The margin, the orbit and the critical multiplier at `name = theta`, and their
    derivatives in `theta` (forward mode through the implicit orbit)."""

    def f(theta):
        q = _unchecked({**p.to_dict(), name: theta})
        s = settled(q, y0, fn, shooting)
        mod, re, im = critical_multiplier(fn, s.y, q)
        return (1.0 - mod, s.y, re, im), (s.converged, s.newton_steps)

    (out, dout, aux) = jax.jvp(f, (theta,), (jnp.ones_like(theta),), has_aux=True)
    return out, dout, aux


def stable_range(
    params: GearParams,
    name: str,
    *,
    bounds: tuple[float, float],
    period: int = 1,
    y0: Float[ArrayLike, "34"] | None = None,
    settings: SolverSettings | None = None,
    n_steps: int | None = None,
    tol: float = 1e-6,
    step: float | None = None,
    shooting: Shooting | None = None,
) -> StableRange:
    """The largest interval of parameter `name` around the given point on which its
    period-`period` orbit stays stable.

    From the given point the orbit is continued in both directions (Newton shooting
    from the tangent predictor $y + (dy^*/ds)\\,\\Delta s$, as in [`stability_margin`][]),
    with steps limited by the Newton prediction of the margin's zero,
    $\\Delta s = -m / m'$ ($m' = dm/ds$ by forward-mode autodiff through the implicit
    orbit and the critical multiplier). Once the margin changes sign (or the orbit is
    lost), the end is located by safeguarded Newton iteration on the margin inside the
    bracket (halved Newton steps where the critical multiplier is real and positive,
    since at a fold $m \\propto \\sqrt{s_f - s}$; bisection where Newton leaves the
    bracket), until the bracket is narrower than `tol`. The two directions are searched
    at once, one on each core.

    **Arguments:**

    - `params`: one parameter point (scalar leaves), stable there.
    - `name`: the parameter varied (a scalar field of [`GearParams`][]).
    - `bounds`: `(low, high)`, containing the point's value.
    - `period`: the orbit's period in mesh periods.
    - `y0`: a Newton start for the given point; default the state after 300 mesh periods.
    - `settings`, `n_steps`: the integration (one static step count for the whole
      search; by default the sweep's rule at the largest count over the bounds).
    - `tol`: the resolution of each end in the parameter.
    - `step`: the first continuation step (default 1/20 of the bounds' width).
    - `shooting`: Newton's options for the orbits, a [`Shooting`][] (default `Shooting()`).

    **Returns:** a [`StableRange`][] (the one result of stable ranges, by search or from a
    sweep).
    """
    check_params(params)
    one_point(params, "stable_range")
    check_continuous(name)
    if not (isinstance(tol, int | float) and tol > 0):
        raise ValueError(f"tol must be a positive number, got {tol!r}")
    period = check_period(period)
    settings = check_settings(settings)
    lo_b, hi_b, value, n = line_of(params, name, bounds, settings, n_steps)
    dtype = settings.jnp_dtype
    p = _cast(params, dtype)
    fn, shooting = StaticMap.of(settings, period, n), check_shooting(shooting)
    width = hi_b - lo_b
    step0 = width / 20 if step is None else float(step)
    counts = Counts()

    def ev(s, y):
        out, dout, (ok, k) = _margin_along(p, name, jnp.asarray(s, dtype), jnp.asarray(y, dtype), fn, shooting)
        counts.add(1, period * (int(k) + 5))
        m, yy, re, im = (np.asarray(a) for a in out)
        dm, dy = float(dout[0]), np.asarray(dout[1])
        valid = bool(ok) and np.isfinite(float(m)) and np.isfinite(dm) and bool(np.all(np.isfinite(dy)))
        return _Eval(float(s), yy, dy, float(m), dm, complex(float(re), float(im)), valid)

    # The search's program loads on the other core while the start settles.
    _margin_along.prefetch(p, name, jnp.asarray(value, dtype), jnp.zeros(N_STATE, dtype), fn, shooting)
    if y0 is None:
        y0 = settle(params, settings=settings)
        counts.add(0, 300)
    start = ev(value, np.asarray(y0))
    if not start.valid:
        raise ValueError(f"no period-{period} orbit found at {name} = {value:g} (Newton did not converge)")
    if not start.good:
        raise ValueError(f"the period-{period} orbit at {name} = {value:g} is unstable (margin {start.m:.3g}, "
                         f"critical multiplier {start.mu:.4f}): no stable range contains it")  # fmt: skip

    # The two directions at once, one on each core (each search is the one made alone).
    (lo, lo_kind), (hi, hi_kind) = two_ways(
        lambda: _search(ev, start, -1.0, lo_b, tol, step0, width / 4),
        lambda: _search(ev, start, 1.0, hi_b, tol, step0, width / 4),
    )
    return StableRange(
        label=f"period-{period}", name=name, value=value, period=period, lo=lo.s, hi=hi.s, lo_kind=lo_kind,
        hi_kind=hi_kind,
        lo_multiplier=lo.mu, hi_multiplier=hi.mu, tol=float(tol), lo_state=lo.y, hi_state=hi.y, **counts,
        settings=settings,
    )  # fmt: skip


def _fold_like(e: _Eval) -> bool:
    return bool(is_real(e.mu)) and e.mu.real > 0


def _newton_target(e: _Eval) -> float | None:
    """Where Newton's method puts the margin's zero from `e` (half the step for a
    real positive multiplier: $m \\propto \\sqrt{\\cdot}$ at a fold)."""
    if not e.valid or e.dm == 0:
        return None
    k = 0.5 if _fold_like(e) else 1.0
    return e.s - k * e.m / e.dm


def _search(ev, start: _Eval, direction: float, bound: float, tol: float, step: float, max_step: float):
    """Continue from `start` towards `bound` until the margin's zero is bracketed to
    `tol`: **returns** `(last stable evaluation, kind of the end)`."""
    a, b, last = start, None, start

    def predict(x):
        return a.y + a.dy * (x - a.s)

    while True:
        if b is None:
            if a.s == bound:
                return a, "bound"
            ds = min(step, abs(bound - a.s))
            target = _newton_target(a)
            if target is not None and (target - a.s) * direction > 0 and abs(target - a.s) <= ds:
                d = abs(target - a.s)
                ds = d + tol / 3 if d < tol / 4 else d
                ds = min(ds, abs(bound - a.s))
            x = bound if ds == abs(bound - a.s) else a.s + direction * ds
        else:
            if abs(b.s - a.s) <= tol:
                break
            target = _newton_target(last)
            x = None
            if target is not None:
                if abs(target - last.s) < tol / 4:  # converged: step across the zero to close the bracket
                    target += (direction if last is a else -direction) * tol / 3
                if (target - a.s) * direction > 0 and (b.s - target) * direction > 0:
                    x = target
            if x is None:
                x = 0.5 * (a.s + b.s)
        e = ev(x, predict(x))
        if e.good:
            a = e
            if b is None:
                step = min(1.5 * step, max_step)
        elif b is None and not e.valid and abs(x - a.s) > tol and step > 16 * tol:
            step = abs(x - a.s) / 4  # Newton lost the orbit: retry closer before calling it an end
            continue
        else:
            b = e
        last = e if e.valid else a
    if b.valid and abs(b.mu) >= 1.0:
        kind = bifurcation_name(b.mu)
    elif abs(abs(a.mu) - 1.0) < 1e-2:
        kind = bifurcation_name(a.mu)
    else:
        kind = "orbit lost"
    return a, kind
