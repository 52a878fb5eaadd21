"""Bifurcation curves: a fold, period doubling, Neimark-Sacker point or grazing of a [`Branch`][]
continued in a second parameter ([`bifurcation_curve`][]), by minimally augmented
systems on the one shooting solver and period map, with the codimension-2 points
located on the curve ([`BifurcationCurve`][])."""

from __future__ import annotations

import functools
import math
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._integrate import SolverSettings, StaticMap
from .._model import N_STATE, GearParams, _cast, _unchecked, check_continuous
from .._orbits import (
    Shooting,
    cacheable,
    check_count,
    check_params,
    check_settings,
    is_real,
    sort_multipliers,
)
from ._along import next_step, zero_along
from ._branch import Branch, SpecialPoint
from ._curve_result import CURVE_KINDS, BifurcationCurve, CurveSpecialPoint
from ._static import line_of, one_point

_SIGMA = {"fold": 1.0, "period-doubling": -1.0}


# -- the augmented system ---------------------------------------------------------------


class _Curve(eqx.Module):
    """The minimally augmented system of a curve of `kind`: unknowns
    $z = (y, a, b[, \\kappa])$ (the state, the two parameters, a Neimark-Sacker curve's
    $\\kappa$), equations $P^n(y; a, b) - y = 0$ and $g(z) = 0$, the bordered test
    function(s) of $A(z)$: $M - I$ (fold), $M + I$ (period doubling),
    $M^2 - 2\\kappa M + I$ (Neimark-Sacker), $M = \\partial_y P^n$."""

    kind: str = eqx.field(static=True)
    names: tuple[str, ...] = eqx.field(static=True)  # the free parameters: two on a curve, one at a point
    pair: tuple[tuple[int, int], tuple[int, int]] = eqx.field(static=True)  # the entries of G kept (NS)
    fn: StaticMap

    @property
    def n_test(self) -> int:
        return 2 if self.kind == "Neimark-Sacker" else 1

    def unpack(self, p, z):
        k = len(self.names)
        q = _unchecked({**p.to_dict(), **{nm: z[N_STATE + i] for i, nm in enumerate(self.names)}})
        kappa = z[N_STATE + k] if self.kind == "Neimark-Sacker" else jnp.asarray(_SIGMA[self.kind], z.dtype)
        return z[:N_STATE], q, kappa

    def monodromy(self, y, q):
        return jax.jacfwd(lambda y: self.fn(y, q))(y)

    def matrix(self, y, q, kappa):
        M = self.monodromy(y, q)
        eye = jnp.eye(N_STATE, dtype=M.dtype)
        if self.kind == "Neimark-Sacker":
            return M @ M - 2.0 * kappa * M + eye
        return M - _SIGMA[self.kind] * eye

    def apply(self, y, q, kappa, v):
        """$A(z) v$ by forward-mode derivatives of the map (differentiable again)."""
        mv = jax.jvp(lambda y: self.fn(y, q), (y,), (v,))[1]
        if self.kind == "Neimark-Sacker":
            mmv = jax.jvp(lambda y: self.fn(y, q), (y,), (mv,))[1]
            return mmv - 2.0 * kappa * mv + v
        return mv - _SIGMA[self.kind] * v

    def entries(self):
        """The entries of $G$ kept as the test functions (one of a fold's or period
        doubling's $1 \\times 1$ $G$)."""
        return self.pair if self.kind == "Neimark-Sacker" else ((0, 0),)

    def parts(self, z, p, borders):
        """$(P^n(y) - y, g)$, the Jacobian $\\partial_z P^n$ `(34, len(z))` (its first 34
        columns the monodromy matrix) and the bordered system's `V`, `W`."""
        y, q, kappa = self.unpack(p, z)

        def value(z):
            fy = self.fn(z[:N_STATE], self.unpack(p, z)[1])
            return fy, fy

        Jz, fy = jax.jacfwd(value, has_aux=True)(z)
        M = Jz[:, :N_STATE]
        eye = jnp.eye(N_STATE, dtype=M.dtype)
        A = M @ M - 2.0 * kappa * M + eye if self.kind == "Neimark-Sacker" else M - _SIGMA[self.kind] * eye
        V, G, W = _bordered(A, borders)
        g = jnp.stack([G[i, j] for i, j in self.entries()])
        return jnp.concatenate([fy - y, g]), Jz, V, W

    def __call__(self, z, args):
        """The corrector's map for [`Shooting.solve`][]: $z \\mapsto z + (P^n(y) - y, g, t\\cdot(z - z_p))$."""
        p, borders, t, z_pred = args
        r = _augmented(self, z, p, borders)
        return z + jnp.concatenate([r, (t @ (z - z_pred))[None]])


def _bordered(A, borders):
    """$[[A, B], [C^T, 0]]\\,[V; G] = [0; I]$ and its transpose: `(V, G, W)`."""
    Bm, Cm = borders
    n, k = Bm.shape
    K = jnp.block([[A, Bm], [Cm.T, jnp.zeros((k, k), A.dtype)]])
    rhs = jnp.concatenate([jnp.zeros((n, k), A.dtype), jnp.eye(k, dtype=A.dtype)])
    VG = jnp.linalg.solve(K, rhs)
    WH = jnp.linalg.solve(K.T, rhs)
    return VG[:n], VG[n:], WH[:n]


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def _augmented(curve, z, p, borders):
    """$(P^n(y) - y, g)$ of the augmented system, differentiable in `z` and in the other
    parameters `p` (the borders are constants)."""
    return curve.parts(z, p, borders)[0]


def _zero(t) -> bool:
    from jax.custom_derivatives import SymbolicZero

    return all(isinstance(x, SymbolicZero) for x in jax.tree.leaves(t, is_leaf=lambda x: isinstance(x, SymbolicZero)))


def _augmented_jvp(curve, primals, tangents):
    # The map's rows: the Jacobian from the primal pass. The test functions': dg =
    # -w^T (dA) v (the bordered system's derivative), whose gradient is one reverse-mode
    # pass through the forward-mode A(z) v: not the derivative of M in each direction.
    # Everything here is independent of the tangent, so under `jacfwd` it is computed
    # once and only the products are batched; a tangent that is zero (the parameters',
    # while Newton takes the Jacobian in z) costs nothing.
    from jax.custom_derivatives import SymbolicZero

    z, p, borders = primals
    dz, dp, _ = tangents
    r, Jz, V, W = curve.parts(z, p, borders)

    def h(z, p, i, j):
        y, q, kappa = curve.unpack(p, z)
        return W[:, i] @ curve.apply(y, q, kappa, V[:, j])

    out = jnp.zeros_like(r)
    if not _zero(dz):
        grads = jnp.stack([jax.grad(h)(z, p, i, j) for i, j in curve.entries()])
        out = out + jnp.concatenate([Jz @ dz - dz[:N_STATE], -(grads @ dz)])
    if not _zero(dp):
        dp = jax.tree.map(lambda t, x: jnp.zeros_like(x) if isinstance(t, SymbolicZero) else t, dp, p,
                          is_leaf=lambda x: isinstance(x, SymbolicZero))  # fmt: skip
        y = z[:N_STATE]
        dF = jax.jvp(lambda p: curve.fn(y, curve.unpack(p, z)[1]), (p,), (dp,))[1]
        dg = [sum(jnp.sum(a * b) for a, b in zip(jax.tree.leaves(jax.grad(h, argnums=1)(z, p, i, j)),
                                                  jax.tree.leaves(dp))) for i, j in curve.entries()]  # fmt: skip
        out = out + jnp.concatenate([dF, -jnp.stack(dg)])
    return r, out


_augmented.defjvp(_augmented_jvp, symbolic_zeros=True)


_SHOOTING = Shooting(max_steps=12)


@cacheable
@eqx.filter_jit
def _correct(curve, p, z_pred, t, borders):
    """Newton from `z_pred` on the hyperplane normal to `t`: the point, the augmented
    system's Jacobian there (the arclength row dropped), accepted, Newton's iterations."""
    sol = _SHOOTING.solve(curve, z_pred, (p, borders, t, z_pred), monodromy=True)
    J = sol.monodromy[:-1] - jnp.eye(z_pred.shape[0], dtype=z_pred.dtype)[:-1]
    return sol.value, J, sol.ok, sol.num_steps


@cacheable
@eqx.filter_jit
def _vectors(curve, p, z, borders):
    """At `z`: the monodromy matrix, the bordered system's `V`, `W`, and (fold, period
    doubling) the quadratic coefficient $w^T P_{yy}[v, v]$ (the cusp's test function) with
    $v$, $w$ the right and left null vectors of $A$, normalised $|v| = 1$, $w\\cdot v = 1$."""
    y, q, kappa = curve.unpack(p, z)
    M = curve.monodromy(y, q)
    V, _, W = _bordered(curve.matrix(y, q, kappa), borders)
    v = V[:, 0] / jnp.linalg.norm(V[:, 0])
    w = W[:, 0] / (W[:, 0] @ v)

    def mv(y):
        return jax.jvp(lambda y: curve.fn(y, q), (y,), (v,))[1]

    pyy = jax.jvp(mv, (y,), (v,))[1]
    return M, V, W, w @ pyy


@cacheable
@eqx.filter_jit
def _multiplier_gradient(curve, p, z, vr, vi, dys):
    """$\\partial_k (M(y, p)\\,v)$ along the orbit family (state tangents `dys` `(2, 34)`,
    the parameters `e_k`) for the real and imaginary parts of an eigenvector: `(2, 2, 34)`."""
    y, q, kappa = curve.unpack(p, z)

    def m_apply(y, q, v):
        return jax.jvp(lambda y: curve.fn(y, q), (y,), (v,))[1]

    def along(k, dy):
        def f(y, a, b):
            qq = _unchecked({**q.to_dict(), curve.names[0]: a, curve.names[1]: b})
            return jnp.stack([m_apply(y, qq, vr), m_apply(y, qq, vi)])

        a, b = z[N_STATE], z[N_STATE + 1]
        e = jnp.zeros(2, z.dtype).at[k].set(1.0)
        return jax.jvp(f, (y, a, b), (dy, e[0], e[1]))[1]

    return jnp.stack([along(0, dys[0]), along(1, dys[1])])


# -- the points and their test functions ------------------------------------------------


class _Pt:
    """A curve point: `z`, the augmented Jacobian `J` `(len(z) - 1, len(z))`, its unit
    tangent `t`, the monodromy `M`, multipliers `mu`, the bordered `V`, `W` and the
    quadratic coefficient `c2`."""

    __slots__ = ("z", "J", "steps", "t", "M", "mu", "V", "W", "c2")

    def __init__(self, z, J, steps):
        self.z, self.J, self.steps = z, J, steps
        self.t = self.M = self.mu = self.V = self.W = self.c2 = None

    @property
    def values(self) -> np.ndarray:
        return self.z[N_STATE : N_STATE + 2]

    @property
    def kappa(self) -> float:
        return float(self.z[N_STATE + 2]) if len(self.z) > N_STATE + 2 else float("nan")


def _null(J, t_prev):
    A = np.vstack([J, t_prev[None]])
    b = np.zeros(A.shape[1])
    b[-1] = 1.0
    t = np.linalg.solve(A, b)
    return t / np.linalg.norm(t)


def _det(M, s):
    sign, logdet = np.linalg.slogdet(M - s * np.eye(len(M)))
    return float(sign)  # the sign is what changes; the log-magnitude spans hundreds of decades


def _crossing_pair(mu):
    """The complex multipliers (upper half plane) off the real axis."""
    return mu[~is_real(mu) & (mu.imag > 0)]


class _Tests:
    """The codimension-2 test functions of a curve of `kind`: name -> phi(point)."""

    def __init__(self, kind):
        self.kind = kind

    def functions(self):
        k = self.kind
        if k == "Neimark-Sacker":
            return {
                "1:1 resonance": lambda pt: pt.kappa - 1.0,
                "1:2 resonance": lambda pt: pt.kappa + 1.0,
                "1:3 resonance": lambda pt: pt.kappa + 0.5,
                "1:4 resonance": lambda pt: pt.kappa,
                "fold-Neimark-Sacker": lambda pt: _det(pt.M, 1.0) if abs(pt.kappa) < 1 else float("nan"),
                "flip-Neimark-Sacker": lambda pt: _det(pt.M, -1.0) if abs(pt.kappa) < 1 else float("nan"),
            }
        out = {"fold-flip": (lambda pt: _det(pt.M, -1.0)) if k == "fold" else (lambda pt: _det(pt.M, 1.0))}
        if k == "fold":
            out["cusp"] = lambda pt: pt.c2
        # a second multiplier at the critical value: the null vectors become orthogonal
        out["1:1 resonance" if k == "fold" else "1:2 resonance"] = lambda pt: float(
            (pt.W[:, 0] @ pt.V[:, 0]) / (np.linalg.norm(pt.W[:, 0]) * np.linalg.norm(pt.V[:, 0])))
        ns = "fold-Neimark-Sacker" if k == "fold" else "flip-Neimark-Sacker"
        out[ns] = _PairModulus()
        return out


class _PairModulus:
    """$|\\mu| - 1$ of the complex multiplier nearest the one seen last (NaN without one)."""

    def __init__(self):
        self.ref = None

    def __call__(self, pt):
        c = _crossing_pair(pt.mu)
        if not len(c):
            return float("nan")
        m = c[np.argmax(np.abs(c))] if self.ref is None else c[np.argmin(np.abs(c - self.ref))]
        self.ref = m
        return float(abs(m) - 1.0)


# -- the trace -------------------------------------------------------------------------


class _CurveTracer:
    def __init__(self, curve, p, box, h0, h_max, dtype, counts):
        self.curve, self.p, self.box, self.h0, self.h_max, self.dtype = curve, p, box, h0, h_max, dtype
        self.counts = counts
        self.borders = None
        self.h_min = 1e-6 * h0

    def set_borders(self, pt: _Pt):
        """The borders from the point's null vectors (MatCont's update: the bordered
        system stays well conditioned along the curve)."""
        V, W = np.asarray(pt.V), np.asarray(pt.W)
        self.borders = (jnp.asarray(W / np.linalg.norm(W, axis=0), self.dtype),
                        jnp.asarray(V / np.linalg.norm(V, axis=0), self.dtype))  # fmt: skip

    def finish(self, pt: _Pt, t_prev) -> _Pt:
        pt.t = _null(pt.J, t_prev)
        M, V, W, c2 = _vectors(self.curve, self.p, jnp.asarray(pt.z, self.dtype), self.borders)
        pt.M, pt.V, pt.W, pt.c2 = np.asarray(M), np.asarray(V), np.asarray(W), float(c2)
        pt.mu = sort_multipliers(np.linalg.eigvals(pt.M))
        return pt

    def correct(self, z_pred, t) -> _Pt | None:
        z, J, ok, steps = _correct(self.curve, self.p, jnp.asarray(z_pred, self.dtype), jnp.asarray(t, self.dtype),
                                   self.borders)  # fmt: skip
        self.counts["evaluations"] += 1
        if not bool(ok):
            return None
        z = np.asarray(z, float)
        return _Pt(z, np.asarray(J, float), int(steps))

    def at(self, z_pred, index: int, value: float) -> _Pt | None:
        """The curve point with parameter `index` (0, 1) at `value`, from `z_pred`."""
        e = np.zeros(len(z_pred))
        e[N_STATE + index] = 1.0
        z = np.array(z_pred, float)
        z[N_STATE + index] = value
        return self.correct(z, e)

    def tests(self):
        """The curve's test functions of its codimension-2 points: name -> phi(point)."""
        return _Tests(self.curve.kind).functions()

    def outside(self, z) -> int | None:
        """The index of the parameter outside its bounds, or None."""
        for i, (lo, hi) in enumerate(self.box):
            v = z[N_STATE + i]
            if v < lo or v > hi:
                return i
        return None

    def trace(self, a: _Pt, max_points: int):
        pts, special = [a], []
        h, start = self.h0, a
        tests = self.tests()
        values = {k: f(a) for k, f in tests.items()}
        for i, (lo, hi) in enumerate(self.box):  # started on a bound, outwards: the curve ends there
            v, dv = a.z[N_STATE + i], a.t[N_STATE + i]
            tol = 1e-12 * (1 + abs(v))
            if (abs(v - hi) <= tol and dv > 0) or (abs(v - lo) <= tol and dv < 0):
                special.append(CurveSpecialPoint(kind="bounds", values=a.values.copy(), state=a.z[:N_STATE].copy(),
                                                 multipliers=a.mu, index=0))  # fmt: skip
                return pts, special, "bounds"
        while len(pts) < max_points:
            z_next = a.z + h * a.t
            i = self.outside(z_next)
            b = None
            if i is None:
                b = self.correct(z_next, a.t)
                if b is not None and self.outside(b.z) is not None:  # corrected out of the box: end on the bound
                    i, z_next = self.outside(b.z), b.z
            if i is not None:  # the last point, on the bound
                lo, hi = self.box[i]
                edge = hi if z_next[N_STATE + i] > hi else lo
                ti = a.t[N_STATE + i]
                b = self.at(a.z + ((edge - a.z[N_STATE + i]) / ti) * a.t, i, edge) if abs(ti) > 1e-12 else None
                if b is not None and np.linalg.norm(b.z - a.z) < 2 * h:
                    self.finish(b, a.t)
                    special += self._located(a, b, len(pts) - 1, tests, values)
                    pts.append(b)
                    special.append(CurveSpecialPoint(kind="bounds", values=b.values.copy(), state=b.z[:N_STATE].copy(),
                                                     multipliers=b.mu, index=len(pts) - 1))  # fmt: skip
                    return pts, special, "bounds"
                h /= 2
                if h < self.h_min:
                    return pts, special, "bounds"
                continue
            if b is not None:
                self.finish(b, a.t)
            if b is None or b.t @ a.t < 0.9 or np.linalg.norm(b.z - a.z) > 2 * h:
                h /= 2
                if h < self.h_min:
                    return pts, special, "newton failed"
                continue
            special += self._located(a, b, len(pts) - 1, tests, values)
            pts.append(b)
            self.set_borders(b)
            a = b
            h = next_step(h, b.steps, self.h_max)
            if len(pts) > 10 and np.linalg.norm(b.z - start.z) < 0.5 * h:
                return pts, special, "closed"
        return pts, special, "max_points"

    def _located(self, a, b, index, tests, values):
        out = []
        for kind, phi in tests.items():
            fa, fb = values[kind], phi(b)
            values[kind] = fb
            if not (np.isfinite(fa) and np.isfinite(fb)) or fa * fb >= 0:
                continue
            if kind == "fold-flip" and not _is_crossing(self.curve.kind, a, b):
                continue
            pt = self.zero(a, b, phi, fa, fb)
            if pt is None:
                continue
            out.append(CurveSpecialPoint(kind=kind, values=pt.values.copy(), state=pt.z[:N_STATE].copy(),
                                         multipliers=pt.mu, index=index, residual=abs(float(phi(pt)))))  # fmt: skip
        return out

    def zero(self, a, b, phi, fa, fb) -> _Pt | None:
        """The zero of `phi` between `a` and `b`, by Brent in the arclength along `a`'s tangent."""
        saved = self.borders
        self.set_borders(a)

        def point_at(s):
            pt = self.correct(a.z + s * a.t, a.t)
            return None if pt is None else self.finish(pt, a.t)

        try:
            got = zero_along(float(a.t @ (b.z - a.z)), fa, fb, point_at, phi)
        finally:
            self.borders = saved
        if got is None:
            return None
        s, pt = got
        return pt or (a if s <= 0 else b)


def _is_crossing(curve_kind, a, b) -> bool:
    """Whether a sign change of $\\det(M \\mp I)$ between `a` and `b` is a real multiplier
    through -1 (on a fold curve) or +1 (on a period-doubling curve), near that value at
    both ends, rather than a jump."""
    s = -1.0 if curve_kind == "fold" else 1.0
    for pt in (a, b):
        r = pt.mu[is_real(pt.mu)]
        if not len(r) or np.min(np.abs(r - s)) > 0.5:
            return False
    return True



# -- the entry point -------------------------------------------------------------------


def _check_point(point, kind_of_branch=None) -> SpecialPoint:
    if not isinstance(point, SpecialPoint):
        raise TypeError(f"point must be a gearjax.SpecialPoint of a Branch (or its index in branch.special), "
                        f"got {type(point).__name__}")  # fmt: skip
    if point.kind not in CURVE_KINDS:
        raise ValueError(f"a {point.kind} point has no bifurcation curve: continue a fold, period-doubling, "
                         "Neimark-Sacker or grazing point")  # fmt: skip
    return point


def _borders_at(M, kind, kappa):
    """Initial borders: the singular vectors of $A$ of its smallest singular values."""
    n = len(M)
    eye = np.eye(n)
    A = M @ M - 2 * kappa * M + eye if kind == "Neimark-Sacker" else M - _SIGMA[kind] * eye
    U, s, Vt = np.linalg.svd(A)
    k = 2 if kind == "Neimark-Sacker" else 1
    return U[:, -k:], Vt[-k:].T


def _stable_side(curve, p, pt: _Pt, dtype) -> np.ndarray:
    """The unit normal in the plane toward the stable side ([`BifurcationCurve`][])."""
    k = curve.kind
    if k == "grazing":  # the contact changes across it, not the stability
        return np.full(2, np.nan)
    mu = pt.mu
    n_crit = 2 if k == "Neimark-Sacker" else 1
    crit = _critical_indices(k, mu, pt.kappa)
    others = np.delete(mu, crit)
    if np.any(np.abs(others) >= 1.0) or len(crit) != n_crit:
        return np.full(2, np.nan)
    Fp = pt.J[:N_STATE, N_STATE : N_STATE + 2]  # dP/d(a, b)
    if k == "fold":
        v = pt.V[:, 0] / np.linalg.norm(pt.V[:, 0])
        w = pt.W[:, 0] / (pt.W[:, 0] @ v)
        d = -np.sign(pt.c2) * (w @ Fp)
    else:
        M = pt.M
        ev, R = np.linalg.eig(M)
        i = int(np.argmin(np.abs(ev - mu[crit[0]])))
        evl, L = np.linalg.eig(M.T)
        j = int(np.argmin(np.abs(evl - ev[i])))
        v, w, m = R[:, i], L[:, j], ev[i]
        dys = -np.linalg.solve(M - np.eye(N_STATE), Fp).T  # (2, 34): the orbit's state along each parameter
        dMv = np.asarray(_multiplier_gradient(curve, p, jnp.asarray(pt.z, dtype), jnp.asarray(v.real, dtype),
                                              jnp.asarray(v.imag, dtype), jnp.asarray(dys, dtype)))  # fmt: skip
        dmu = np.array([(w @ (dMv[c, 0] + 1j * dMv[c, 1])) / (w @ v) for c in range(2)])
        d = -np.real(np.conj(m) * dmu) / abs(m)  # minus the gradient of |mu|
    norm = np.linalg.norm(d)
    return d / norm if norm > 0 else np.full(2, np.nan)


def _critical_indices(kind, mu, kappa):
    if kind == "grazing":  # no multiplier is held on the circle
        return []
    real = is_real(mu)
    if kind in _SIGMA:
        s = _SIGMA[kind]
        cand = np.where(real)[0]
        return [int(cand[np.argmin(np.abs(mu[cand] - s))])] if len(cand) else []
    # the pair with mu + 1/mu = 2 kappa
    score = np.abs(mu + 1.0 / np.where(mu == 0, np.inf, mu) - 2.0 * kappa)
    return [int(i) for i in np.argsort(score)[:2]]


def bifurcation_curve(
    params: GearParams | Branch,
    point: SpecialPoint | int,
    second: str,
    *,
    bounds,
    name: str | None = None,
    period: int | None = None,
    settings: SolverSettings | None = None,
    step: float | None = None,
    max_points: int = 200,
    direction: str = "both",
    n_steps: int | None = None,
) -> BifurcationCurve:
    """The curve through a fold, period-doubling, Neimark-Sacker or grazing `point` of a
    [`Branch`][], continued in the plane of the branch's parameter and `second`.

    A curve point is an orbit with a multiplier held at the point's value: the unknowns
    $z = (y, a, b)$ (a Neimark-Sacker curve also $\\kappa = \\cos\\theta$) solve
    $P^n(y; a, b) = y$ and the minimally augmented condition $g(z) = 0$ (as MatCont
    and BifurcationKit continue the bifurcations of periodic orbits): $g$ is the last
    entry of the solution of the bordered system
    $[[A, b], [c^T, 0]]\\,[v; g] = [0; 1]$ with $A = M - I$ (fold), $M + I$ (period
    doubling), or two entries of the $2\\times 2$ $G$ of the doubly bordered
    $A = M^2 - 2\\kappa M + I$ (Neimark-Sacker), $M = \\partial_y P^n$. $g$ vanishes
    exactly where $A$ is singular, and its gradient is $-w^T (\\partial A)\\, v$: one
    reverse-mode pass through the forward-mode product $A(z)v$, not the derivative of
    $M$ in every direction. The curve is followed by pseudo-arclength continuation in $z$,
    each corrector Newton's (the one [`Shooting`][] solver, optimistix), the borders
    updated to the null vectors at each point.

    Along it, test functions locate the codimension-2 points
    (`gearjax.CURVE_SPECIAL_NAMES`, [`CurveSpecialPoint`][]), by Brent in the arclength:
    on a fold curve the cusp ($w^T P_{yy}[v, v]$ changes sign), the fold-flip
    ($\\det(M + I)$), the 1:1 resonance ($w\\cdot v$) and a fold-Neimark-Sacker point (a
    complex pair through the circle); on a period-doubling curve the fold-flip
    ($\\det(M - I)$), the 1:2 resonance and a flip-Neimark-Sacker point; on a
    Neimark-Sacker curve the strong resonances $\\kappa = 1, -1, -1/2, 0$ (1:1, 1:2, 1:3,
    1:4), beyond $|\\kappa| = 1$ a neutral saddle (`neutral`), and the fold- and
    flip-Neimark-Sacker points. Degeneracies of the normal forms of period doubling and
    Neimark-Sacker (generalised flip, Chenciner) are not located.

    A grazing point (`SpecialPoint(kind="grazing")`) is continued with the condition
    $\\min_\\tau \\lambda = \\pm B$ (its flank's) in place of $g$: the orbit's least
    mesh deflection over every RK4 step, refined by the cubic Hermite interpolant, the
    boundary of a contact regime; the folds and period doublings that cross it are
    located (`"grazing-fold"`, `"grazing-flip"`).

    **Arguments:**

    - `params`: the [`Branch`][] the point is on (its parameter, period, settings and
      step count are taken from it), or the `GearParams` it was traced from (then
      `name` and `period` say the parameter and the period).
    - `point`: a [`SpecialPoint`][] of the branch (fold, period doubling,
      Neimark-Sacker) or its index in `branch.special`.
    - `second`: the second parameter (a scalar, continuous field).
    - `bounds`: `((low, high), (low, high))` for (first, second): the curve stops at them.
    - `settings`: a [`SolverSettings`][] (default the branch's); its `model` is followed.
    - `step`: the first arclength step (default 1/50 of the second bound's width).
    - `max_points`: the most points each way; `direction`: `"both"`, `"up"` or
      `"down"` (in the second parameter, from the point).
    - `n_steps`: RK4 steps per mesh period (default the branch's).

    **Returns:** a [`BifurcationCurve`][].
    """
    t0 = time.perf_counter()
    if isinstance(params, Branch):
        branch = params
        if isinstance(point, int | np.integer) and not isinstance(point, bool):
            if not 0 <= int(point) < len(branch.special):
                raise ValueError(f"point {point} is not an index into the branch's {len(branch.special)} special "
                                 "points")
            point = branch.special[int(point)]
        name = branch.name if name is None else name
        period = branch.period if period is None else period
        settings = branch.settings if settings is None else settings
        n_steps = branch.n_steps if (n_steps is None and branch.n_steps) else n_steps
        params = branch.params
        if params is None:
            raise ValueError("the branch carries no params: pass the GearParams it was traced from, with name=")
    elif isinstance(point, int | np.integer):
        raise TypeError("point may be an index only with the Branch as params")
    if name is None:
        raise ValueError("name (the branch's parameter) is required when params is a GearParams")
    point = _check_point(point)
    check_params(params)
    one_point(params, "bifurcation_curve")
    check_continuous(name)
    check_continuous(second)
    if second == name:
        raise ValueError(f"second must differ from the branch's parameter {name!r}")
    settings = check_settings(settings)
    period = 1 if period is None else int(period)
    check_count("max_points", max_points, 2)
    if direction not in ("both", "down", "up"):
        raise ValueError(f"direction must be 'both', 'down' or 'up', got {direction!r}")
    try:
        (lo1, hi1), (lo2, hi2) = ((float(a), float(b)) for a, b in bounds)
    except (TypeError, ValueError):
        raise ValueError(f"bounds must be ((low, high), (low, high)) for ({name}, {second}), got {bounds!r}") from None
    start = params.replace(**{name: float(point.value)})
    _, _, _, n1 = line_of(start, name, (lo1, hi1), settings, n_steps)
    _, _, _, n2 = line_of(start, second, (lo2, hi2), settings, n_steps)
    n = max(n1, n2)
    if step is not None and not (isinstance(step, int | float) and math.isfinite(step) and step > 0):
        raise ValueError(f"step must be a positive number, got {step!r}")
    h0 = (hi2 - lo2) / 50 if step is None else float(step)
    dtype = settings.jnp_dtype
    p = _cast(start, dtype)
    fn = StaticMap.of(settings, period, n)
    kind = point.kind
    y = np.asarray(point.state, float)
    counts = {"evaluations": 0}
    box = ((lo1, hi1), (lo2, hi2))
    if kind == "grazing":
        from ._curve_grazing import grazing_curve_of, grazing_tracer

        curve = grazing_curve_of((name, second), point.flank, fn)
        tr = grazing_tracer(_CurveTracer, _Pt)(curve, p, box, h0, 20 * h0, dtype, counts)
        z0 = np.concatenate([y, [float(point.value), float(getattr(params, second))]])
        tr.direction, tr.max_points = direction, max_points
        return _trace_curve(tr, z0, point, name, second, params, settings, period, n, box, dtype, t0)
    M0 = np.asarray(jax.jacfwd(lambda y: fn(y, p))(jnp.asarray(y, dtype)), float)
    kappa = float(np.real(point.multiplier)) if kind == "Neimark-Sacker" else _SIGMA[kind]
    z0 = np.concatenate([y, [float(point.value), float(getattr(params, second))]] +
                        ([[kappa]] if kind == "Neimark-Sacker" else []))  # fmt: skip
    Bm, Cm = _borders_at(M0, kind, kappa)
    pair = _best_pair(kind, fn, (name, second), p, z0, (Bm, Cm), dtype)
    curve = _Curve(kind=kind, names=(name, second), pair=pair, fn=fn)
    tr = _CurveTracer(curve, p, box, h0, 20 * h0, dtype, counts)
    tr.borders = (jnp.asarray(Bm, dtype), jnp.asarray(Cm, dtype))
    tr.direction, tr.max_points = direction, max_points
    return _trace_curve(tr, z0, point, name, second, params, settings, period, n, box, dtype, t0)


def _trace_curve(tr, z0, point, name, second, params, settings, period, n, box, dtype, t0) -> BifurcationCurve:
    """The curve from the point `z0` both ways (or one), as [`bifurcation_curve`][] returns it."""
    kind, curve, p, counts = point.kind, tr.curve, tr.p, tr.counts
    (lo1, hi1), (lo2, hi2) = box
    # The start: the point itself, corrected on the augmented system at its first parameter.
    a = tr.at(z0, 0, float(point.value))
    if a is None:
        raise ValueError(f"the {kind} point at {name} = {point.value:g} does not solve its augmented system "
                         "(Newton did not converge): was it traced with these settings?")  # fmt: skip
    e = np.zeros(len(z0))
    e[N_STATE + 1] = 1.0
    tr.finish(a, e)
    tr.set_borders(a)
    signs = {"both": (1.0, -1.0), "up": (1.0,), "down": (-1.0,)}[tr.direction]
    runs = []
    for s in signs:
        b = _Pt(a.z.copy(), a.J, a.steps)
        b.t, b.M, b.mu, b.V, b.W, b.c2 = s * a.t, a.M, a.mu, a.V, a.W, a.c2
        tr.set_borders(a)
        runs.append(tr.trace(b, tr.max_points))
    if len(runs) == 1:
        pts, special, stop = runs[0][0], runs[0][1], f"start / {runs[0][2]}"
    else:
        (fw, fs, fstop), (bw, bs, bstop) = runs
        k = len(bw) - 1
        pts = bw[::-1] + fw[1:]
        special = [eqx.tree_at(lambda x: x.index, s, max(k - 1 - s.index, 0)) for s in bs[::-1]]
        special += [eqx.tree_at(lambda x: x.index, s, s.index + k) for s in fs]
        stop = f"{bstop} / {fstop}"
    sides = np.array([_stable_side(curve, p, q, dtype) for q in pts])
    mu = np.array([q.mu for q in pts])
    kap = np.array([q.kappa if kind == "Neimark-Sacker" else _SIGMA.get(kind, np.nan) for q in pts])
    stable = np.array([_others_inside(kind, q.mu, kp) for q, kp in zip(pts, kap)])
    return BifurcationCurve(kind=kind, names=(name, second), period=period, values=np.array([q.values for q in pts]),
                            states=np.array([q.z[:N_STATE] for q in pts]), multipliers=mu, kappa=kap, stable=stable,
                            stable_side=sides, special=tuple(special), stop=stop,
                            bounds=((lo1, hi1), (lo2, hi2)), n_steps=int(n), params=params, settings=settings,
                            evaluations=counts["evaluations"], seconds=time.perf_counter() - t0)  # fmt: skip


def _others_inside(kind, mu, kappa) -> bool:
    crit = _critical_indices(kind, mu, kappa)
    return bool(np.all(np.abs(np.delete(mu, crit)) < 1.0))


def _best_pair(kind, fn, names, p, z0, borders, dtype):
    """The two entries of a Neimark-Sacker curve's $G$ whose augmented Jacobian is best
    conditioned at the start (MatCont's choice); `((0, 0), (0, 0))` for the others."""
    if kind != "Neimark-Sacker":
        return ((0, 0), (0, 0))
    pairs = [((0, 0), (1, 1)), ((0, 0), (0, 1)), ((0, 0), (1, 0)), ((0, 1), (1, 0)), ((0, 1), (1, 1)),
             ((1, 0), (1, 1))]  # fmt: skip
    bj = tuple(jnp.asarray(b, dtype) for b in borders)
    rows = {}
    for pair in (((0, 0), (1, 1)), ((0, 1), (1, 0))):
        J = np.asarray(_jacobian(_Curve(kind=kind, names=names, pair=pair, fn=fn), p, jnp.asarray(z0, dtype), bj))
        rows[pair[0]], rows[pair[1]] = J[N_STATE], J[N_STATE + 1]
        F = J[:N_STATE]
    best, score = pairs[0], -1.0
    for e1, e2 in pairs:
        rows_ = np.vstack([F, rows[e1], rows[e2]])
        s = np.linalg.svd(rows_, compute_uv=False)
        if s[-1] / s[0] > score:
            best, score = (e1, e2), s[-1] / s[0]
    return best


@cacheable
@eqx.filter_jit
def _jacobian(curve, p, z, borders):
    return jax.jacfwd(lambda z: _augmented(curve, z, p, borders))(z)


