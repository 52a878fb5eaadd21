"""Pseudo-arclength continuation of periodic orbits in one parameter: branches through
folds, their stable and unstable parts alike, special points located on them, and
branch switching at period doublings ([`continuation`][])."""

from __future__ import annotations

import functools
import math
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Float

from .. import _observe
from .._integrate import KernelMap, SolverSettings, StaticMap, resolve_kernel, step_size
from .._model import (
    N_STATE,
    GearParams,
    _cast,
    _mesh_force,
    _unchecked,
    check_continuous,
    waveform_coefficients,
)
from .._orbits import (
    Shooting,
    cacheable,
    check_count,
    check_params,
    check_period,
    check_settings,
    hermite_least,
    is_real,
    least_deflections,
    settle,
    sort_multipliers,
)
from ._branch import GRAZING_FLANKS, Branch, SpecialPoint
from ._static import line_of, one_point

_N = N_STATE + 1  # unknowns of the continuation: the state and the parameter
_SHOOTING = Shooting()


class _Extended(eqx.Module):
    """The corrector's map of $u = (y, p)$ as [`Shooting.solve`][] takes it:
    $u \\mapsto (P^n(y; p),\\; p + t\\cdot(u - u_p))$, whose fixed points are the orbits
    on the hyperplane through the predictor $u_p$ normal to the tangent $t$."""

    name: str = eqx.field(static=True)
    fn: StaticMap | KernelMap  # the period map (of the settings' model)

    def __call__(self, u, args):
        p, t, u_pred = args
        q = _unchecked({**p.to_dict(), self.name: u[-1]})
        y = self.fn(u[:-1], q)
        return jnp.concatenate([y, (u[-1] + t @ (u - u_pred))[None]])


def corrector_map(settings: SolverSettings, p, name: str, period: int, n: int) -> StaticMap | KernelMap:
    """The corrector's period map: on the fused kernels where [`resolve_kernel`][] gives
    them for the corrector's 35 tangent lanes ([`KernelMap`][]: the Jacobian of each
    corrector step in one kernel call), else the JAX step ([`StaticMap`][])."""
    lanes = p.broadcast((_N,))
    if resolve_kernel(settings, lanes, settings.jnp_dtype, m=1) == "fused":
        return KernelMap.of(settings, name, period, n)
    return StaticMap.of(settings, period, n)


class _Chorded(eqx.Module):
    """[`_Extended`][] whose derivative is the fixed matrix `A` (the last point's
    extended Jacobian): the chord method's iterations then integrate the state alone
    (one lane), not its 35 tangents; optimistix's `Chord` linearises it once, at the
    predictor, and gets `A`."""

    ext: _Extended

    def __call__(self, u, args):
        return _fixed_jvp(self.ext, u, jax.lax.stop_gradient(args))


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def _fixed_jvp(ext, u, args):
    p, t, u_pred, _ = args
    return ext(u, (p, t, u_pred))


@_fixed_jvp.defjvp
def _fixed_jvp_rule(ext, primals, tangents):
    u, args = primals
    du, _ = tangents
    return _fixed_jvp(ext, u, args), args[3] @ du


#: Whether the corrector first tries the chord method with the last point's Jacobian
#: (falling back to Newton's): `benchmarks/continuation.py` turns it off for the code
#: before, in the same run.
CHORD = True
#: Whether the chord method starts from a guess nearer the point than the predictor (the
#: curvature of the branch along a step; the cubic between the two points around a
#: located zero), on the same hyperplane: the same points, fewer iterations.
START = True
#: How many times a step whose chord corrector failed is halved and tried again by the
#: chord method before Newton's takes it (0: Newton's at once, the code before).
CHORD_RETRY = 2
_CHORD = Shooting(chord=True, max_steps=24)


@cacheable
@eqx.filter_jit
def _correct_chord(p, u_pred, t, ext, J0, shooting, u_start):
    """[`_correct`][] by the chord method from the last point's Jacobian `J0` `(34, 35)`:
    iterations on the state alone, then the Jacobian once, at the point found. The
    iterations start from `u_start` (on the hyperplane through `u_pred` normal to `t`:
    the same point, found in fewer iterations from a start nearer it)."""
    e = jnp.zeros(_N, u_pred.dtype).at[-1].set(1.0)
    A = jnp.concatenate([J0, (e + t)[None]])  # d ext / du: [M, J_p]; e_p + t
    sol = shooting.solve(_Chorded(ext), u_start, (p, t, u_pred, A), monodromy=False)
    u = sol.value

    def jacobian(u):
        return jax.jacfwd(lambda u: ext(u, (p, t, u_pred)))(u)[:-1]

    # The Jacobian (the 35 tangents) only where the chord method converged.
    J = jax.lax.cond(sol.ok, jacobian, lambda u: jnp.full((N_STATE, _N), jnp.nan, u.dtype), u)
    ok = sol.ok & jnp.all(jnp.isfinite(J))
    return u, J, ok, sol.residual, sol.num_steps


@cacheable
@eqx.filter_jit
def _correct(p, u_pred, t, ext, shooting):
    """Newton from the predictor `u_pred` on the hyperplane normal to `t`: the point, the
    Jacobian $[\\partial_y P^n, \\partial_p P^n]$ `(34, 35)` there, whether it was accepted,
    the residual and Newton's iterations."""
    sol = shooting.solve(ext, u_pred, (p, t, u_pred), monodromy=True)
    return sol.value, sol.monodromy[:-1], sol.ok, sol.residual, sol.num_steps


def _extreme(x):
    """The largest value of the periodic samples `x`, refined by the parabola through the
    largest sample and its two neighbours (cyclically): $O(h^4)$ rather than $O(h^2)$."""
    k = jnp.argmax(x)
    n = x.shape[0]
    return _observe._vertex(x[(k - 1) % n], x[k], x[(k + 1) % n])


@cacheable
@eqx.filter_jit
def _measures(p, name, values, states, fn: StaticMap):
    """Per point: the Poincare states `(period, 34)`, the range of X, the RMS of lam (and
    about its mean), the largest mesh force over F_M, the contact regime and the least lam
    (the grazings' test function), from every RK4 step of the orbit's `period` mesh
    periods (the extremes refined by parabolas, the least lam by the cubic Hermite
    interpolant of lam and lam', as [`least_deflections`][])."""
    n = fn.n

    def one(value, y):
        q = _unchecked({**p.to_dict(), name: value})
        ys, s, c, lam, force = fn.samples(q, y)
        wave = waveform_coefficients(q)
        dlam = jax.vmap(lambda y, s, c: _mesh_force(y, q, s, c, wave, fn.model)[1])(ys, s, c)
        least = hermite_least(lam, dlam, step_size(q, n))
        sep = jnp.any(jnp.abs(lam) < q.B)
        back = jnp.any(lam <= -q.B)
        regime = jnp.where(back, 2, jnp.where(sep, 1, 0))
        mean = jnp.mean(lam)
        x = ys[:, 0]
        return (ys[::n], -_extreme(-x), _extreme(x), jnp.sqrt(jnp.mean(lam**2)), jnp.sqrt(jnp.mean((lam - mean) ** 2)),
                _extreme(force) / q.F_M, regime, least)  # fmt: skip

    return jax.vmap(one)(values, states)


class _Point:
    """A point of a branch: `u = (y, p)`, the Jacobian `J`, and (once finished) the unit
    tangent `t` and the sorted multipliers `mu`."""

    __slots__ = ("u", "J", "steps", "t", "mu", "least")

    def __init__(self, u, J, steps):
        self.u, self.J, self.steps = u, J, steps
        self.t = self.mu = self.least = None

    @property
    def value(self) -> float:
        return float(self.u[-1])

    @property
    def M(self) -> np.ndarray:
        return self.J[:, :N_STATE]

    def finish(self, t_prev) -> _Point:
        """Its tangent, oriented along `t_prev` (the null vector of the Jacobian of
        $P^n(y;p) - y$, normalised by $t_{prev}\\cdot t = 1$), and its multipliers."""
        A = np.vstack([self.J - np.eye(N_STATE, _N), t_prev[None]])
        b = np.zeros(_N)
        b[-1] = 1.0
        t = np.linalg.solve(A, b)
        self.t = t / np.linalg.norm(t)
        self.mu = sort_multipliers(np.linalg.eigvals(self.M))
        return self


def _hermite(a: _Point, b: _Point, x: float) -> np.ndarray:
    """The cubic Hermite interpolant between the finished points `a` and `b` (their
    states and tangents) at the fraction `x` of the way."""
    L = float(np.linalg.norm(b.u - a.u))
    h00, h10, h01, h11 = 2 * x**3 - 3 * x**2 + 1, x**3 - 2 * x**2 + x, -2 * x**3 + 3 * x**2, x**3 - x**2
    return h00 * a.u + h10 * L * a.t + h01 * b.u + h11 * L * b.t


def _curved(pts: list, h: float) -> np.ndarray | None:
    """The point an arclength `h` past the last of `pts` along the branch's curvature
    (from its last two tangents), for the chord method's start; None with one point."""
    if len(pts) < 2:
        return None
    prev, a = pts[-2], pts[-1]
    ds = float(np.linalg.norm(a.u - prev.u))
    return a.u + h * a.t + 0.5 * h**2 * (a.t - prev.t) / ds if ds > 0 else None


def _det_plus(pt) -> float:
    return float(np.linalg.det(pt.M + np.eye(N_STATE)))


def _det_minus(pt) -> float:
    return float(np.linalg.det(pt.M - np.eye(N_STATE)))


def _complex_upper(mu):
    return mu[~is_real(mu) & (mu.imag > 0)]


class _NeimarkSacker:
    """The test of a complex pair through the unit circle between two points: a complex
    multiplier of `a` whose nearest complex multiplier at `b` lies on the other side of
    the circle; its test function is $|\\mu| - 1$ of the complex multiplier nearest the
    last one seen (continuous while the pair stays complex)."""

    def __init__(self):
        self.ref = None

    def changes(self, a, b) -> bool:
        ca, cb = _complex_upper(a.mu), _complex_upper(b.mu)
        for m in ca:
            if len(cb):
                n = cb[np.argmin(np.abs(cb - m))]
                if (abs(m) - 1.0) * (abs(n) - 1.0) < 0 and abs(n - m) < 0.5:
                    self.ref = m
                    return True
        return False

    def __call__(self, pt) -> float:
        c = _complex_upper(pt.mu)
        if not len(c):
            return float("nan")
        m = c[np.argmin(np.abs(c - self.ref))]
        return float(abs(m) - 1.0)


def _tests():
    """The test functions of the special points: kind -> (phi(point), does the segment
    (a, b) hold a zero?)."""
    ns = _NeimarkSacker()
    return {
        "fold": (lambda pt: float(pt.t[-1]), lambda a, b: a.t[-1] * b.t[-1] < 0),
        "period-doubling": (_det_plus, lambda a, b: _det_plus(a) * _det_plus(b) < 0),
        "Neimark-Sacker": (ns, ns.changes),
    }




def _critical(kind: str, mu: np.ndarray) -> complex:
    """The multiplier of `kind` on the unit circle: the real one nearest +1 or -1, or
    the complex one (positive imaginary part) nearest the circle; of a grazing, the
    largest in modulus (it crosses nothing there)."""
    if kind == "grazing":
        return complex(mu[np.argmax(np.abs(mu))])
    real = is_real(mu)
    if kind == "fold" and real.any():
        return complex(mu[real][np.argmin(np.abs(mu[real] - 1.0))])
    if kind == "period-doubling" and real.any():
        return complex(mu[real][np.argmin(np.abs(mu[real] + 1.0))])
    c = mu[~real & (mu.imag > 0)]
    pool = c if len(c) else mu
    return complex(pool[np.argmin(np.abs(np.abs(pool) - 1.0))])


class _Tracer:
    """The continuation of one branch (one period): the corrector, the predictor-corrector
    loop with its adaptive step, and the location of special points."""

    def __init__(self, p, name, period, n, settings, box, h0, h_max, counts, dtype):
        self.p, self.name, self.period, self.n = p, name, period, n
        self.map = StaticMap.of(settings, period, n)  # the branch's measures are sampled on it
        self.ext = _Extended(name, corrector_map(settings, p, name, period, n))
        self.box, self.h0, self.h_max, self.counts, self.dtype = box, h0, h_max, counts, dtype
        self.h_min = 1e-7 * (box[1] - box[0])
        self.ends: list = []  # a child: its parent's period doublings (SpecialPoint, _Point), where it merges back
        self.merged: SpecialPoint | None = None  # the one it merged back at

    def passes_end(self, a: _Point, b: _Point):
        """The parent's period doubling `(SpecialPoint, _Point)` that the step from `a` to
        `b` of a child passes through (within a quarter of the step), or None: there the
        child meets its parent (the two halves of the child and the parent's orbit counted
        twice cross), and the corrector may go on along either."""
        d = b.u - a.u
        L2 = float(d @ d)
        for e, q in self.ends:
            x = q.u - a.u
            t = min(max(float(x @ d) / L2, 0.0), 1.0) if L2 > 0 else 0.0
            if np.linalg.norm(x - t * d) < 0.25 * np.sqrt(L2) and 0.0 < t <= 1.0:
                return e, q
        return None

    def merges(self, s: SpecialPoint) -> SpecialPoint | None:
        """The parent's period doubling that the special point `s` of a child is (the
        child's orbit collapsing back onto the parent's there, which the child's test
        functions see as a fold), or None."""
        for e, _ in self.ends:
            scale = 1.0 + np.max(np.abs(e.state))
            if abs(s.value - e.value) < 1e-6 * (1 + abs(e.value)) and np.max(np.abs(s.state - e.state)) < 1e-4 * scale:
                return e
        return None

    def correct(self, u_pred, t, J0=None, newton: bool = True, start=None) -> _Point | None:
        """The corrector from the predictor `u_pred` on the hyperplane normal to `t`: the
        chord method with the Jacobian `J0` of the point it steps from, where given (its
        iterations integrate the state alone), else (or where it fails, unless not
        `newton`) Newton's. `start`: where the chord method's iterations start (a guess
        of the point, projected onto the hyperplane; default the predictor)."""
        if start is None or not START:
            start = u_pred
        else:  # onto the hyperplane
            tt = np.asarray(t, float)
            start = np.asarray(start, float) - tt * float(tt @ (np.asarray(start, float) - np.asarray(u_pred, float)))
        u_pred, t = jnp.asarray(u_pred, self.dtype), jnp.asarray(t, self.dtype)
        if J0 is not None and CHORD:
            u, J, ok, r, k = _correct_chord(self.p, u_pred, t, self.ext, jnp.asarray(J0, self.dtype), _CHORD,
                                            jnp.asarray(start, self.dtype))  # fmt: skip
            k = int(k)
            self.counts["evaluations"] += 1
            # The Jacobian once; each iteration a period of the state alone, 1/35 of one with its tangents.
            self.counts["integrations"] += self.period * (1 + -(-k // 35))
            pt = self._point(u, J, ok, max(1, -(-k // 3)))  # its steps in Newton's terms, for the step control
            if pt is not None or not newton:
                return pt
        u, J, ok, r, k = _correct(self.p, u_pred, t, self.ext, _SHOOTING)
        k = int(k)
        self.counts["evaluations"] += 1
        self.counts["integrations"] += self.period * (k + 2)
        # Where the chord method failed and Newton's did not, the step is too long for the
        # chord: the step control shortens it (as after a slow Newton solve).
        return self._point(u, J, ok, k if J0 is None or not CHORD else max(k, 7))

    def _point(self, u, J, ok, k) -> _Point | None:
        u, J = np.asarray(u, float), np.asarray(J, float)
        if not bool(ok) or not (np.all(np.isfinite(u)) and np.all(np.isfinite(J))):
            return None
        return _Point(u, J, k)

    def at_value(self, u_guess, value) -> _Point | None:
        """The orbit at the parameter `value` (the hyperplane p = value) from `u_guess`."""
        e = np.zeros(_N)
        e[-1] = 1.0
        u = np.array(u_guess, float)
        u[-1] = value
        return self.correct(u, e)

    def trace(self, a: _Point, max_points: int):
        """Points from `a` (finished) along its tangent until the bounds, `max_points`
        or a lost corrector: **returns** `(points, special points, stop)`."""
        lo, hi = self.box
        pts, special = [a], []
        h, start = self.h0, a
        retries = 0
        if (a.value <= lo and a.t[-1] < 0) or (a.value >= hi and a.t[-1] > 0):  # started on a bound, outwards
            return pts, special, "bounds"
        while len(pts) < max_points:
            p_next = a.value + h * a.t[-1]
            if p_next > hi or p_next < lo:  # the last point, on the bound
                edge = hi if p_next > hi else lo
                b = self.at_value(a.u + ((edge - a.value) / a.t[-1]) * a.t, edge)
                if b is not None and np.linalg.norm(b.u - a.u) < 2 * h:
                    b.finish(a.t)
                    special += self.locate(a, b, len(pts) - 1)
                    pts.append(b)
                    return pts, special, "bounds"
                h /= 2
                if h < self.h_min:
                    return pts, special, "bounds"
                continue
            # Where the chord method fails, a shorter step (its predictor nearer the branch)
            # before Newton's, whose every iteration integrates the 35 tangents.
            may_retry = retries < CHORD_RETRY and h / 2 >= self.h_min
            b = self.correct(a.u + h * a.t, a.t, a.J, newton=not may_retry, start=_curved(pts, h))
            if b is None and may_retry:
                retries += 1
                h /= 2
                continue
            retries = 0
            if b is not None:
                b.finish(a.t)
            if b is None or b.t @ a.t < 0.9 or np.linalg.norm(b.u - a.u) > 2 * h:
                h /= 2
                if h < self.h_min:
                    return pts, special, "newton failed"
                continue
            end = self.passes_end(a, b)
            if end is not None:  # a child through its parent's other period doubling: it ends there
                e, q = end
                self.merged = e
                special += [(x, r) for x, r in self.locate(a, b, len(pts) - 1) if self.merges(x) is None
                            and (x.value - e.value) * (a.value - e.value) > 0]  # fmt: skip
                m = _Point(q.u.copy(), _doubled_jacobian(q.J), 0)
                m.t, m.mu = b.t, sort_multipliers(np.linalg.eigvals(m.M))
                pts.append(m)
                return pts, special, "parent"
            if self.ends and _det_minus(a) * _det_minus(b) < 0 and a.t[-1] * b.t[-1] >= 0:
                # A child through a branch point (a real multiplier through +1, no fold): it
                # meets its parent there (a period-doubling bubble's other end), where the
                # corrector may step onto the parent's orbit counted twice. It ends there.
                q = self.zero(a, b, _det_minus) or b
                near = min((e for e, _ in self.ends), key=lambda e: abs(e.value - q.value))
                at_parent = abs(near.value - q.value) < 1e-4 * (1 + abs(near.value))
                self.merged = near if at_parent else None
                special += [(x, r) for x, r in self.locate(a, q, len(pts) - 1) if self.merges(x) is None]
                pts.append(q)
                return pts, special, "parent" if at_parent else "branch point"
            found = self.locate(a, b, len(pts) - 1)
            merged = [x for x, _ in found if self.merges(x) is not None]
            if merged:  # a child back on its parent: it ends there, at that period doubling
                self.merged = self.merges(merged[0])
                special += [(x, q) for x, q in found if self.merges(x) is None]
                pts.append(next(q for x, q in found if x is merged[0]))
                return pts, special, "parent"
            special += found
            pts.append(b)
            a = b
            h = min(1.5 * h, self.h_max) if b.steps <= 3 else (0.7 * h if b.steps > 6 else h)
            if len(pts) > 10 and np.linalg.norm(b.u - start.u) < 0.5 * h:
                return pts, special, "closed"
        return pts, special, "max_points"

    def zero(self, a: _Point, b: _Point, phi) -> _Point | None:
        """The point between `a` and `b` where `phi` (of opposite signs at them) is zero, by
        Brent's method in the arclength along `a`'s tangent (each evaluation a corrector
        solve on the hyperplane at that arclength); None where the corrector is lost or
        Brent does not converge."""
        h = float(a.t @ (b.u - a.u))
        found = {}

        def f(s):
            if s <= 0.0:
                return phi(a)
            if s >= h:
                return phi(b)
            pt = self.correct(a.u + s * a.t, a.t, a.J, start=_hermite(a, b, s / h))
            if pt is None:
                raise _Lost
            found[s] = pt.finish(a.t)
            return phi(pt)

        try:
            from scipy.optimize import brentq  # half a second to import: when first needed

            # To 1e-10 in the arclength, so the parameter to about 1e-10: the corrector's
            # tolerance bounds what more evaluations would give.
            s = brentq(f, 0.0, h, xtol=1e-10, rtol=4 * np.finfo(float).eps, maxiter=40)
        except (_Lost, ValueError, RuntimeError):  # lost, or not converged: not located
            return None
        return found.get(s) or (a if s <= 0 else b)

    def least(self, pt: _Point) -> float:
        """The orbit's least mesh deflection ([`least_deflections`][]), computed once."""
        if pt.least is None:
            out = least_deflections(self.p, self.name, jnp.asarray([pt.value], self.dtype),
                                    jnp.asarray(pt.u[None, :-1], self.dtype), self.map)  # fmt: skip
            pt.least = float(np.asarray(out)[0])
            self.counts["integrations"] += self.period
        return pt.least

    def measures(self, pts: list) -> tuple:
        """[`_measures`][] of the traced points `pts`, in one batched call (after the trace:
        the trace does not wait for them)."""
        k = len(pts)
        m = max(16, 1 << (k - 1).bit_length())  # padded to a power of two: few shapes to compile
        vv = np.array([q.value for q in pts] + [pts[-1].value] * (m - k))
        ss = np.array([q.u[:-1] for q in pts] + [pts[-1].u[:-1]] * (m - k))
        out = _measures(self.p, self.name, jnp.asarray(vv, self.dtype), jnp.asarray(ss, self.dtype), self.map)
        self.counts["integrations"] += k * self.period
        return tuple(np.asarray(a)[:k] for a in out)

    def grazings(self, pts: list, least) -> list[tuple[SpecialPoint, _Point]]:
        """The grazings of a traced branch `pts` (in order), whose least mesh deflections
        are `least`: where the least deflection minus $\\pm B$ ([`GRAZING_FLANKS`][])
        changes sign between consecutive points, its zero by [`zero`][]."""
        k = len(pts)
        for q, v in zip(pts, least):
            q.least = float(v)
        B = float(self.p.B)
        out = []
        for i in range(k - 1):
            for flank, sign in GRAZING_FLANKS.items():
                if (least[i] - sign * B) * (least[i + 1] - sign * B) < 0:
                    out += self.locate(pts[i], pts[i + 1], i, {("grazing", flank): self._grazing_test(sign * B)})
        return out

    def _grazing_test(self, level: float):
        def phi(pt):
            return self.least(pt) - level

        return phi, lambda a, b: phi(a) * phi(b) < 0

    def locate(self, a: _Point, b: _Point, index: int, tests=None) -> list[tuple[SpecialPoint, _Point]]:
        """The special points between the consecutive points `a` and `b`: each test
        function's zero ([`zero`][]); `tests` (default the bifurcations') maps
        `(kind, flank)` to `(phi, changes)`."""
        out = []
        tests = {(k, ""): v for k, v in _tests().items()} if tests is None else tests
        for (kind, flank), (phi, changes) in tests.items():
            if not changes(a, b):
                continue
            pt = self.zero(a, b, phi)
            if pt is None:
                continue
            res = abs(phi(pt))
            if kind == "Neimark-Sacker" and res > 1e-6:  # a jump of the test function, not a zero
                continue
            mu = _critical(kind, pt.mu)
            out.append((SpecialPoint(kind=kind, value=pt.value, state=pt.u[:-1].copy(), multiplier=mu,
                                     angle=float(np.angle(mu)), index=index, residual=float(res), flank=flank),
                        pt))  # fmt: skip
        return out


class _Lost(Exception):
    """The corrector failed while a special point was being located."""


def continuation(
    params: GearParams,
    name: str,
    *,
    bounds: tuple[float, float],
    period: int = 1,
    y0: Float[ArrayLike, "34"] | None = None,
    settings: SolverSettings | None = None,
    step: float | None = None,
    max_points: int = 500,
    switch: bool | None = None,
    max_period: int = 8,
    direction: str = "both",
    n_steps: int | None = None,
    method: str = "shooting",
    n_harmonics: int | None = None,
) -> Branch:
    """The branch of period-`period` orbits through `params`, continued in the parameter
    `name` by pseudo-arclength continuation, through folds and along its unstable parts.

    The unknowns are $u = (y, p)$, the orbit's state at $\\tau = 0$ and the parameter.
    From a point $u$ with unit tangent $t$ (the null vector of the Jacobian of
    $P^n(y; p) - y$, by forward-mode autodiff through the RK4 steps) the predictor is
    $u + h\\,t$ and the corrector (optimistix, through the one [`Shooting`][] solver)
    solves $P^n(y;p) = y$, $t\\cdot(u - u_p) = 0$ by the chord method with the Jacobian of
    the point it steps from (iterations on the state alone, the Jacobian once at the
    point found); where that fails, the step is halved and the chord method tried again
    (twice), then Newton's method takes it. The step $h$ (an arclength in
    the space of $(y, p)$) grows after quick corrections and halves after failed ones or
    where the tangent turns by more than about 25 degrees.

    Between consecutive points, test functions locate the special points (Brent's method
    in the arclength, each evaluation a corrector solve): folds where $dp/ds$ changes
    sign, period doublings where $\\det(M + I)$ does, Neimark-Sacker points where a complex
    pair of multipliers crosses the unit circle. With `switch`, at each period doubling
    the branch of the doubled period is started along the critical eigenvector $v$
    ($M v = -v$): Newton for a fixed point of $P^{2n}$ at $v\\cdot(y - y^*) = h_0$, then
    continued away from its birth (its first point is the birth itself), and so on up to
    `max_period`.

    **Arguments:**

    - `params`: the starting point (scalar leaves); `name`: the parameter varied (a
      scalar, continuous field).
    - `bounds`: `(low, high)`, containing the start: each end of the branch stops there.
    - `period`: the orbit's period in mesh periods.
    - `y0`: a Newton start at `params`; default the state after 300 mesh periods.
    - `settings`: a [`SolverSettings`][] (`method="rk4"`; its `model` is followed);
      `n_steps`: RK4 steps per mesh period, the same for the whole tree (default the
      sweep's rule at the lower bound when `name` is `omega`, else at `params`).
    - `step`: the first arclength step (default 1/100 of the bounds' width; at most 1/20).
    - `max_points`: the most points of each branch.
    - `switch`, `max_period`: branch switching at period doublings, up to this period
      (default: on, for shooting; harmonic balance continues the one branch and refuses
      `switch=True`).
    - `direction`: `"both"` (default), `"down"` or `"up"` in the parameter from the start.
    - `method`: `"shooting"` (default: the RK4 period map) or `"harmonic-balance"`: the
      orbits as Fourier series of `n_harmonics` harmonics ([`harmonic_balance`][]'s
      balance of the model's vector field), the corrector Newton's on their
      coefficients and the parameter, the multipliers by Hill's method (from which the
      folds, period doublings and Neimark-Sacker points are located as above), each
      orbit's coefficients in `harmonics`. Its measures (`x_min`, `dte_rms`, ...) are
      those of the RK4 orbit through its state at $\tau = 0$.

    **Returns:** a [`Branch`][] (its `children` the branches born at period doublings).
    """
    t_start = time.perf_counter()
    check_params(params)
    one_point(params, "continuation")
    check_continuous(name)
    settings = check_settings(settings)
    if method not in ("shooting", "harmonic-balance"):
        raise ValueError(f"method must be 'shooting' or 'harmonic-balance', got {method!r}")
    if method == "harmonic-balance":
        if isinstance(n_harmonics, bool) or not isinstance(n_harmonics, int | np.integer) or n_harmonics < 1:
            raise ValueError(f"method='harmonic-balance' needs n_harmonics, an integer >= 1, got {n_harmonics!r}")
        if switch:
            raise ValueError("harmonic balance continues one branch: branch switching (switch=True) is shooting's "
                             "(leave switch unset or False)")  # fmt: skip
    elif n_harmonics is not None:
        raise ValueError("n_harmonics belongs to method='harmonic-balance'")
    switch = True if switch is None else bool(switch)
    lo, hi, value, n = line_of(params, name, bounds, settings, n_steps)
    period = check_period(period)
    if isinstance(max_period, bool) or not isinstance(max_period, int | np.integer) or max_period < period:
        raise ValueError(f"max_period must be an integer >= period ({period}), got {max_period!r}")
    check_count("max_points", max_points, 2)
    if direction not in ("both", "down", "up"):
        raise ValueError(f"direction must be 'both', 'down' or 'up', got {direction!r}")
    width = hi - lo
    if step is not None and not (isinstance(step, int | float) and math.isfinite(step) and step > 0):
        raise ValueError(f"step must be a positive number, got {step!r}")
    h0 = width / 100 if step is None else min(float(step), width / 20)
    dtype = settings.jnp_dtype
    if method == "harmonic-balance":
        from ._hb_branch import hb_continuation

        counts = {"evaluations": 0, "integrations": 0}
        y_start = None if y0 is None else np.asarray(y0, float)
        b = hb_continuation(params, name, lo=lo, hi=hi, value=value, n=n, period=period, y0=y_start,
                            settings=settings, h0=h0, h_max=width / 20, max_points=max_points, direction=direction,
                            n_harmonics=int(n_harmonics), counts=counts, measures=_measures,
                            critical=_critical)  # fmt: skip
        return _finish_tree(b, params, settings, (lo, hi), n, counts, time.perf_counter() - t_start)
    p = _cast(params, dtype)
    # The corrector's program loads on the other core while the start settles.
    u0 = jnp.zeros(_N, dtype)
    _correct.prefetch(p, u0, u0, _Extended(name, corrector_map(settings, p, name, period, n)), _SHOOTING)
    if y0 is None:
        y0 = settle(params, settings=settings)
    y0 = np.asarray(y0, float)
    if y0.shape != (N_STATE,) or not np.all(np.isfinite(y0)):
        raise ValueError(f"y0 must be a finite state of shape ({N_STATE},), got shape {y0.shape}")
    counts = {"evaluations": 0, "integrations": 0}

    def tracer(per):
        return _Tracer(p, name, per, n, settings, (lo, hi), h0, width / 20, counts, dtype)

    root = tracer(period)
    start = root.at_value(np.append(y0, value), value)
    if start is None:
        raise ValueError(f"no period-{period} orbit found at {name} = {value:g} (Newton did not converge from y0)")
    e = np.zeros(_N)
    e[-1] = 1.0
    start.finish(e)

    def grow(tr: _Tracer, runs: list, birth: int, born: _Point | None) -> Branch:
        """The branch of the `runs` (`[(first point, sign)]`, one or two ways from a start),
        then, with `switch`, the branches born at its period doublings."""
        traced = []
        for first, sign in runs:
            a = _Point(first.u, first.J, first.steps)
            a.t, a.mu = sign * first.t, first.mu
            traced.append(tr.trace(a, max_points if len(runs) == 1 else (max_points + 1) // 2))
        if born is not None:  # a child: its birth, then one way away from it
            pts, special, stop = traced[0]
            pts, stop = [born] + pts, f"start / {stop}"
            special = [(_reindex(s, s.index + 1), q) for s, q in special]
        elif len(traced) == 1:
            pts, special, stop = traced[0][0], traced[0][1], f"start / {traced[0][2]}"
        else:  # the second way reversed (tangents too), then the first: one branch, in order
            (fw, fs, fstop), (bw, bs, bstop) = traced
            k = len(bw) - 1
            for q in bw:
                q.t = -q.t
            pts = bw[::-1] + fw[1:]
            special = [(_reindex(s, k - 1 - s.index), q) for s, q in bs[::-1]]
            special += [(_reindex(s, s.index + k), q) for s, q in fs]
            stop = f"{bstop} / {fstop}"
        meas = tr.measures(pts)

        def along(sq):
            s, q = sq
            a = pts[s.index]
            return s.index, float(a.t @ (q.u - a.u)) if a.t is not None else 0.0

        # The grazings, in their places among the special points (before the switching,
        # whose births are indices into them).
        special = sorted(special + tr.grazings(pts, meas[-1]), key=along)
        children = []
        pds = [(i, s, q) for i, (s, q) in enumerate(special) if s.kind == "period-doubling"]
        done = set()
        for i, s, q in pds if switch and 2 * tr.period <= max_period else ():
            if i in done:  # a child born elsewhere merged back here: the same branch
                continue
            child = tracer(2 * tr.period)
            child.ends = [(e, q2) for j, e, q2 in pds if j != i]
            c = _switch(child, q, i, grow)
            if c is not None:
                children.append(c)
                done |= {j for j, e, _ in pds if e is child.merged}
        return _branch(tr, pts, meas, [s for s, _ in special], tuple(children), stop, birth, name)

    signs = {"both": (1.0, -1.0), "up": (1.0,), "down": (-1.0,)}[direction]
    tree = grow(root, [(start, s) for s in signs], -1, None)
    return _finish_tree(tree, params, settings, (lo, hi), n, counts, time.perf_counter() - t_start)


def _reindex(s: SpecialPoint, index: int) -> SpecialPoint:
    return eqx.tree_at(lambda x: x.index, s, int(index))


def _switch(child: _Tracer, q: _Point, birth: int, grow) -> Branch | None:
    """The branch of doubled period born at the period doubling `q`, or None
    where no start off the parent's branch was found."""
    ev, V = np.linalg.eig(q.M)
    i = int(np.argmin(np.abs(ev + 1.0)))
    v = np.real(V[:, i])
    v /= np.linalg.norm(v)
    tv = np.append(v, 0.0)
    t_y, t_p = q.t[:-1], q.t[-1]
    # The smaller offsets first: near the birth Newton's basin is the child's (from
    # farther it may fall onto the parent's orbit counted twice, or somewhere else).
    for delta in (child.h0 / 4, child.h0 / 16, child.h0, 4 * child.h0):
        b = child.correct(q.u + delta * tv, tv)
        if b is None:
            continue
        # On the child, not back on the parent (also a fixed point of the doubled map):
        # off the parent's tangent line by about delta.
        on_parent = q.u[:-1] + (t_y / t_p) * (b.value - q.value) if abs(t_p) > 1e-12 else q.u[:-1]
        if np.linalg.norm(b.u[:-1] - on_parent) > 0.5 * delta:
            b.finish(tv)
            born = _Point(q.u.copy(), _doubled_jacobian(q.J), 0)
            born.t = tv
            born.mu = sort_multipliers(np.linalg.eigvals(born.M))
            return grow(child, [(b, 1.0)], birth, born)
    return None


def _doubled_jacobian(J: np.ndarray) -> np.ndarray:
    """$[\\partial_y P^{2n}, \\partial_p P^{2n}]$ at a fixed point of $P^n$ from
    $[\\partial_y P^n, \\partial_p P^n]$ there (the chain rule)."""
    M, Jp = J[:, :N_STATE], J[:, N_STATE]
    return np.hstack([M @ M, (M @ Jp + Jp)[:, None]])


def _branch(tr: _Tracer, pts, meas, special, children, stop, birth, name) -> Branch:
    values = np.array([q.value for q in pts])
    states = np.array([q.u[:-1] for q in pts])
    poincare, x_min, x_max, lam_rms, dte_rms, kv, regime, _ = meas
    mu = np.array([q.mu for q in pts])
    return Branch(name=name, period=tr.period, values=values, states=states, tangents=np.array([q.t for q in pts]),
                  multipliers=mu, stable=np.max(np.abs(mu), axis=1) < 1.0, poincare=poincare, x_min=x_min,
                  x_max=x_max, lam_rms=lam_rms, dte_rms=dte_rms, dynamic_factor=kv,
                  regime=regime.astype(np.int8), special=tuple(special), children=children, stop=stop,
                  birth=birth)  # fmt: skip


def _finish_tree(b: Branch, params, settings, bounds, n, counts, seconds) -> Branch:
    """The tree with its shared fields set on every branch (the costs are the whole tree's)."""
    children = tuple(_finish_tree(c, params, settings, bounds, n, counts, seconds) for c in b.children)
    return eqx.tree_at(lambda x: (x.children, x.bounds, x.n_steps, x.params, x.settings, x.evaluations,
                                  x.integrations, x.seconds), b,
                       (children, tuple(bounds), int(n), params, settings, int(counts["evaluations"]),
                        int(counts["integrations"]), float(seconds)), is_leaf=lambda x: x is None)  # fmt: skip
