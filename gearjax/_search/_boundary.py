"""The edge of the stable region in a plane of two parameters, traced by
pseudo-arclength continuation of the stability margin's zero."""

from __future__ import annotations

import threading
import time

import equinox as eqx
import jax
import numpy as np
from jaxtyping import ArrayLike, Float

from .._integrate import SolverSettings, StaticMap
from .._model import N_STATE, GearParams, _cast, _unchecked, check_continuous
from .._orbits import (
    Shooting,
    bifurcation_name,
    cacheable,
    check_period,
    check_settings,
    check_shooting,
    critical_multiplier,
    settle,
)
from .._orbits._twoway import Counts, two_ways
from .._results import Result, SavedByMethods
from ._margin import settled
from ._stable_range import _Eval, _search
from ._static import steps_per_period


class Boundary(SavedByMethods, Result):
    """A stretch of the edge of the stable region in a plane of two parameters.

    **Fields:**

    - `names`: the two parameters; `points`: `(k, 2)`, the polyline on which the margin
      is zero (to the corrector's tolerance), in the order traced.
    - `multipliers`: `(k,)` complex, the critical multiplier at each point, and
      `kinds`: its type there (`gearjax.BIFURCATION_NAMES`).
    - `margins`: `(k,)`, the margin at each point (zero to the tolerance).
    - `evaluations`, `integrations`: orbit solves and mesh periods integrated (as
      [`StableRange`][]), the start's search included.
    - `stop`: why the trace ended, in each direction from the start (`"bounds"`: the
      box's edge; `"closed"`: back at the start; `"max_points"`; `"lost"`: the
      corrector failed at the smallest step), as `"backward / forward"`.
    - `bounds`: `(2, 2)`, the box traced in; `period`: the orbit's period;
      `params`, `settings`: the starting point and the integration; `seconds`: the
      wall time of the trace.

    `gearjax.save(boundary, path)` writes it to HDF5 (kind `"boundary"`, ``docs/hdf5.md``)
    and `gearjax.load(path)` reads it back; `gearjax plot` draws it, over the class map of
    an analysed 2-D sweep with `--over`.
    """

    names: tuple[str, str]
    points: np.ndarray
    multipliers: np.ndarray
    kinds: tuple[str, ...]
    margins: np.ndarray
    evaluations: int
    integrations: int
    stop: str
    bounds: np.ndarray | None = None
    period: int = 1
    params: GearParams | None = None
    settings: SolverSettings | None = None
    seconds: float = float("nan")



@cacheable
@eqx.filter_jit
def _margin_plane(p, names, x, y0, fn, shooting):
    """The margin, orbit and critical multiplier at `names = x`, and their Jacobians
    in `x` (forward mode)."""

    def f(x):
        q = _unchecked({**p.to_dict(), **{k: x[i] for i, k in enumerate(names)}})
        s = settled(q, y0, fn, shooting)
        mod, re, im = critical_multiplier(fn, s.y, q)
        out = (1.0 - mod, s.y)
        return out, (out, (re, im, s.converged, s.newton_steps))

    # The value comes out of the Jacobian's own primal pass (as aux): the solve is
    # traced and compiled once, not again for the value.
    jac, ((m, y), aux) = jax.jacfwd(f, has_aux=True)(x)
    return m, jac[0], y, jac[1], aux


def boundary(
    params: GearParams,
    names: tuple[str, str],
    *,
    bounds: tuple[tuple[float, float], tuple[float, float]],
    period: int = 1,
    step: float | None = None,
    max_points: int = 200,
    y0: Float[ArrayLike, "34"] | None = None,
    settings: SolverSettings | None = None,
    n_steps: int | None = None,
    tol: float = 1e-8,
    shooting: Shooting | None = None,
) -> Boundary:
    """The curve margin = 0 through the plane of parameters `names`, by pseudo-arclength
    continuation.

    The start is the nearer end of [`stable_range`][] of `names[0]` from the given
    (stable) point. From each point $x$ on the curve the predictor steps along the
    tangent $t \\perp \\nabla m$ (the gradient by forward-mode autodiff through the
    implicit orbit and the critical multiplier), $x_p = x + h t$; the corrector is
    Newton's method on $m(x) = 0$, $t \\cdot (x - x_p) = 0$, with the orbit continued
    along. After the first step the predictor is of second order, bent by the
    curvature $(t_k - t_{k-1}) / |x_k - x_{k-1}|$ the last two points show, so that the
    corrector starts within $O(h^3)$ of the curve. The step $h$ grows after quick
    corrections and halves after failed ones. The two directions from the start are
    traced at once, one on each core.
    Where two multipliers' curves cross (a corner of the stable region) the trace
    follows the margin, i.e. turns onto the other curve.

    **Arguments:**

    - `params`: a stable point (scalar leaves); `names`: two scalar parameters.
    - `bounds`: `((lo_a, hi_a), (lo_b, hi_b))`, the box traced in (the trace stops at
      its edge).
    - `period`: the orbit's period; `step`: the first arclength step (default 1/40 of
      the box's diagonal, in units scaled by the box's sides); `max_points`.
    - `y0`, `settings`, `n_steps`: as [`stable_range`][].
    - `tol`: the corrector's tolerance on $|m|$.
    - `shooting`: Newton's options for the orbits, a [`Shooting`][] (default `Shooting()`).

    **Returns:** a [`Boundary`][].
    """
    t_start = time.perf_counter()
    if not (isinstance(names, tuple | list) and len(names) == 2 and names[0] != names[1]):
        raise ValueError(f"names must be two different parameter names, got {names!r}")
    for k in names:
        check_continuous(k, "each of names")
    try:
        box = np.array([[float(v) for v in b] for b in bounds], dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"bounds must be ((lo_a, hi_a), (lo_b, hi_b)), got {bounds!r}") from None
    x0 = np.array([float(getattr(params, k)) for k in names])
    if box.shape != (2, 2) or not np.all(box[:, 0] < box[:, 1]) or not np.all((box[:, 0] <= x0) & (x0 <= box[:, 1])):
        raise ValueError(f"bounds must be ((lo_a, hi_a), (lo_b, hi_b)) with lo < hi, containing {dict(zip(names, x0))}")
    settings = check_settings(settings)
    period = check_period(period)
    if n_steps is None and "omega" in names:
        n_steps = int(settings.steps(box[list(names).index("omega"), 0]))
    n = steps_per_period(params, settings, n_steps)
    dtype = settings.jnp_dtype
    p = _cast(params, dtype)
    fn, shooting = StaticMap.of(settings, period, n), check_shooting(shooting)
    scale = box[:, 1] - box[:, 0]
    counts = Counts()
    keys = tuple(names)

    def ev(x, y):
        m, dm, yy, dy, (re, im, ok, k) = _margin_plane(p, keys, np.asarray(x, dtype), np.asarray(y, dtype),
                                                      fn, shooting)  # fmt: skip
        counts.add(1, period * (int(k) + 5))
        m, dm, dy = float(m), np.asarray(dm), np.asarray(dy)
        valid = bool(ok) and np.isfinite(m) and np.all(np.isfinite(dm)) and np.all(np.isfinite(dy))
        return m, dm, np.asarray(yy), dy, complex(float(re), float(im)), valid

    # The plane's program loads on the other core while the start settles.
    _margin_plane.prefetch(p, keys, np.zeros(2, dtype), np.zeros(N_STATE, dtype), fn, shooting)
    a_start, at_start = _start(params, names, x0, box, y0, period, settings, ev, counts)

    def correct(xp, t, y, dy_at, x_at, first=None):
        """Newton on (m(x), t.(x - xp)) = 0 from xp (`first`: the evaluation at xp,
        when made already); **returns** the converged state or None."""
        x = xp.copy()
        for i in range(8):
            m, dm, yy, dyy, mu, ok = first if i == 0 and first is not None else ev(x, y + dy_at @ (x - x_at))
            if not ok:
                return None
            if abs(m) < tol:
                return x, m, dm, yy, dyy, mu
            jac = np.array([dm * scale, t])  # in scaled coordinates u = x / scale
            rhs = -np.array([m, t @ ((x - xp) / scale)])
            try:
                du = np.linalg.solve(jac, rhs)
            except np.linalg.LinAlgError:
                return None
            x = x + du * scale
            y, dy_at, x_at = yy, dyy, x - du * scale
        return None

    # The start: the end of the stable range, corrected onto m = 0 along names[1] = const.
    # (The search's own evaluation there is the corrector's first.)
    x = np.array([a_start, x0[1]])
    got = correct(x, np.array([0.0, 1.0]), at_start[2], at_start[3], x, first=at_start)
    if got is None:
        raise ValueError(f"could not put the start ({names[0]} = {a_start:.7g}) onto the boundary")
    h0 = (np.sqrt(2.0) / 40) if step is None else float(step)

    def tangent(dm):
        g = dm * scale
        return np.array([-g[1], g[0]]) / np.linalg.norm(g)

    def outside(x):
        return bool(np.any(x < box[:, 0] - 1e-9 * scale) or np.any(x > box[:, 1] + 1e-9 * scale))

    def to_edge(x, y, dy, beyond):
        """Where the curve leaves the box, between `x` (inside) and `beyond`: the
        coordinate that leaves first is held at its edge and the other corrected."""
        d = beyond - x
        with np.errstate(divide="ignore", invalid="ignore"):
            frac = np.where(d > 0, (box[:, 1] - x) / d, np.where(d < 0, (box[:, 0] - x) / d, np.inf))
        k = int(np.argmin(frac))
        if frac[k] < 1e-9:  # already on the edge
            return None
        xe = x + min(frac[k], 1.0) * d
        xe[k] = box[k, 1] if d[k] > 0 else box[k, 0]
        got = correct(xe, np.eye(2)[k], y, dy, x)
        return None if got is None or outside(got[0]) else got

    h_edge = 1e-3  # the shortest step tried before a failed step out of the box ends the trace

    def on_edge(x, t):
        """Whether `x` lies on the box's edge with the tangent `t` pointing out of it."""
        lo = (np.abs(x - box[:, 0]) <= 1e-9 * scale) & (t < 0)
        hi = (np.abs(x - box[:, 1]) <= 1e-9 * scale) & (t > 0)
        return bool(np.any(lo | hi))

    def trace(start, sign, limit, cancel=None):
        x, m, dm, y, dy, mu = start
        t, h = sign * tangent(dm), h0
        pts, mus, margins = [], [], []
        bend = np.zeros(2)  # the curve's curvature vector (scaled units), from the last two points

        def add(got):
            pts.append(got[0].copy())
            mus.append(got[5])
            margins.append(got[1])

        while len(pts) < limit:
            if cancel is not None and cancel.is_set():
                return pts, mus, margins, "cancelled"
            # A second-order predictor: along the tangent, bent by the curvature the
            # last two points' tangents show (the corrector then starts within O(h^3)),
            # unless the tangent turned by a radian or more over the step (a corner of
            # the region, where the curvature says nothing of the curve ahead).
            curve = 0.5 * h * h * bend if h * np.linalg.norm(bend) < 1.0 else 0.0
            xp = x + (h * t + curve) * scale
            got = None if outside(xp) else correct(xp, t, y, dy, x)
            if outside(xp) or (got is not None and outside(got[0])):
                edge = to_edge(x, y, dy, xp if got is None else got[0])
                if edge is not None:
                    add(edge)
                    return pts, mus, margins, "bounds"
                if h > h_edge and not on_edge(x, t):
                    # No zero on the box's edge where the step left it: the curve bends
                    # back inside before the edge. A shorter step follows it.
                    h /= 2
                    continue
                return pts, mus, margins, "bounds"
            if got is None:
                h /= 2
                if h < 1e-6:
                    return pts, mus, margins, "lost"
                continue
            ds = np.linalg.norm((got[0] - x) / scale)
            x, m, dm, y, dy, mu = got
            t_new = tangent(dm)
            t_new = t_new if t_new @ t >= 0 else -t_new
            bend = (t_new - t) / ds if ds > 0 else np.zeros(2)
            t = t_new
            add(got)
            h = min(1.5 * h, 0.2)
            if len(pts) > 3 and np.linalg.norm((x - start[0]) / scale) < 0.5 * h:
                return pts, mus, margins, "closed"
        return pts, mus, margins, "max_points"

    # The two directions at once, one on each core. The trace backwards is the one made
    # after the forward one's: cut to the points left of `max_points` (a trace's first
    # points do not depend on its limit), and not wanted once the curve closed.
    cancel = threading.Event()

    def forward():
        out = trace(got, 1.0, max_points - 1)
        if out[3] == "closed" or len(out[0]) + 1 >= max_points:
            cancel.set()
        return out

    fwd, back = two_ways(forward, lambda: trace(got, -1.0, max_points - 1, cancel), cancel)
    pts, mus, margins = [got[0]] + fwd[0], [got[5]] + fwd[1], [got[1]] + fwd[2]
    stop = fwd[3]
    if stop != "closed" and len(pts) < max_points:
        left = max_points - len(pts)
        if len(back[0]) > left:
            back = (back[0][:left], back[1][:left], back[2][:left], "max_points")
        pts, mus, margins = back[0][::-1] + pts, back[1][::-1] + mus, back[2][::-1] + margins
        stop = f"{back[3]} / {stop}"
    mus = np.array(mus)
    kinds = tuple(bifurcation_name(mu) for mu in mus)  # in Python: no program for a few numbers
    return Boundary(names=keys, points=np.array(pts), multipliers=mus, kinds=kinds, margins=np.array(margins),
                    stop=stop, bounds=box, period=period, params=params, settings=settings,
                    seconds=time.perf_counter() - t_start, **counts)  # fmt: skip


def _start(params, names, x0, box, y0, period, settings, ev, counts):
    """The nearer end of the stable range of `names[0]` from `x0` (the search of
    [`stable_range`][], on the plane's own evaluations `ev`, so that one compiled
    program serves the whole trace). The corrector then puts
    it onto the boundary, so it is located to 1e-4 of the box's side only. The two
    directions are searched at once, one on each core, each only until it is stable
    beyond an end the other found. **Returns** `(value, the evaluation there)` (as
    `ev`'s)."""
    name = names[0]
    if y0 is None:
        y0 = settle(params, settings=settings)
        counts.add(0, 300)
    y0 = np.asarray(y0)
    if y0.shape != (N_STATE,):
        raise ValueError(f"y0 must have shape ({N_STATE},), got {y0.shape}")

    made = {}  # s -> the plane's evaluation there, the last made

    def ev_line(s, y):
        made[float(s)] = got = ev(np.array([s, x0[1]]), y)
        m, dm, yy, dy, mu, ok = got
        return _Eval(float(s), yy, dy[:, 0], m, float(dm[0]), mu, bool(ok))

    start = ev_line(x0[0], y0)
    if not start.valid:
        raise ValueError(f"no period-{period} orbit found at {name} = {x0[0]:g} (Newton did not converge)")
    if not start.good:
        raise ValueError(f"the period-{period} orbit at {name} = {x0[0]:g} is unstable (margin {start.m:.3g}, "
                         f"critical multiplier {start.mu:.4f}): no stable range contains it")  # fmt: skip
    width = box[0, 1] - box[0, 0]
    tol = 1e-4 * width
    nearest = [np.inf]  # the distance of the nearest end found so far, by either side
    lock = threading.Lock()

    def side(direction, bound):
        """This direction's end `(distance, value, evaluation)`, or None where the
        search met the box's edge or went stable beyond the other side's end."""

        def ev_side(s, y):
            e = ev_line(s, y)
            if e.good and abs(s - x0[0]) > nearest[0]:
                raise _Farther  # its end lies beyond this point: not the nearer one
            return e

        try:
            a, kind = _search(ev_side, start, direction, bound, tol, width / 20, width / 4)
        except _Farther:
            return None
        if kind == "bound":
            return None
        d = abs(a.s - x0[0])
        with lock:
            nearest[0] = min(nearest[0], d)
        return d, a.s, made[a.s]

    ends = [e for e in two_ways(lambda: side(-1.0, box[0, 0]), lambda: side(1.0, box[0, 1])) if e is not None]
    best = min(ends, key=lambda e: e[0]) if ends else None  # the lower side's on a tie
    if best is None:
        raise ValueError(f"the orbit is stable on the whole of {name} in {tuple(box[0])}: no boundary to trace")
    return best[1], best[2]


class _Farther(Exception):
    """A side of the start's search gone stable beyond the other side's end."""
