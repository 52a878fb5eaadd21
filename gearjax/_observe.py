"""What a run observes between its Poincare samples: accumulators of the mesh deflection
$\\lambda$ and the dynamic mesh force $P$ (``docs/model.md``'s `P = K f(lam) + xi lam'`),
updated after every integration step of the recorded periods, so that nothing per step
is stored.

One function, [`observe`][], updates them; the JAX step loops call it after each step
and the fused CPU kernel is generated from the jaxpr of the step followed by it
(`gearjax._kernel`, the `observe` kernel), so both paths compute the same numbers.
The accumulators are rows of the state (one column per lane) after the 36 rows of the
stepped state and phase:

- the extremes of $\\lambda$ and the largest $P$ (each refined by the parabola through
  the last three steps where the middle one is an extreme, which makes them accurate
  to $O(h^4)$ rather than $O(h^2)$);
- the steps with the teeth apart ($|\\lambda| < B$) and in back-side contact
  ($\\lambda \\le -B$);
- the sums of $\\lambda$, $\\lambda^2$, $P$, $P^2$ over the steps;
- the Fourier sums $\\sum x\\,e^{-i q\\theta}$ of $x = \\lambda, P$ at the mesh orders
  $q = k/m$ ([`ORDERS`][]: $k = 1..8$, $m = 1..4$, 22 distinct values), $\\theta$ the mesh
  phase since the recording began. $e^{i\\theta/12}$ is carried as a rotator (advanced
  by a constant rotation each step, reset to $e^{2\\pi i j/12}$ at the start of period
  $j$) and the orders are its powers $12q$, so no trigonometric function is evaluated
  per step. An order of denominator $m$ is summed over the first $\\lfloor N/m\\rfloor m$
  of the $N$ recorded periods only (the weight rows, set per period), so that a motion
  of period $m$ leaks nothing into it.

The sums are over steps at the ends of the steps: over whole periods of equal steps,
the rectangle rule is the trapezoidal rule of a periodic function.
"""

from __future__ import annotations

from fractions import Fraction

import jax.numpy as jnp
import numpy as np

from . import _model

#: The mesh orders observed: $k/m$ for $k = 1..8$ and $m = 1..4$ (harmonics of the mesh
#: frequency and the sub-harmonics of period-$m$ motion), distinct and increasing.
ORDERS: tuple[Fraction, ...] = tuple(sorted({Fraction(k, m) for k in range(1, 9) for m in range(1, 5)}))
N_ORDERS = len(ORDERS)
_POWERS = tuple(int(12 * q) for q in ORDERS)  # powers of e^{i theta / 12}
_GROUPS = tuple(q.denominator for q in ORDERS)  # the window of each order: whole multiples of m periods

LAM_MIN, LAM_MAX, P_MAX, N_SEP, N_BACK, S_LAM, S_LAM2, S_P, S_P2 = range(9)
LAM_1, LAM_2, P_1, P_2, COUNT = range(9, 14)  # the last two steps' values, and points seen
ROT_C, ROT_S, STEP_C, STEP_S = range(14, 18)  # e^{i theta/12} and its rotation per step
WEIGHT = 18  # rows 18..21: this period's weight of the orders of denominator 1..4
FOURIER = 22  # per order: Re, Im of the sums of lam, then of P
N_ROWS = FOURIER + 4 * N_ORDERS


def _vertex(y0, y1, y2):
    """The extreme value of the parabola through `(-1, y0), (0, y1), (1, y2)`."""
    d = y0 - 2.0 * y1 + y2
    safe = jnp.where(d == 0, 1.0, d)
    return jnp.where(d == 0, y1, y1 - (y0 - y2) ** 2 / (8.0 * safe))


def _powers(c, s):
    """`{n: (cos n phi, sin n phi)}` for the powers of the orders, from `(cos phi, sin phi)`,
    by products (each a complex multiplication)."""
    out = {1: (c, s)}

    def get(n):
        if n not in out:
            a = n // 2
            b = n - a
            (ca, sa), (cb, sb) = get(a), get(b)
            out[n] = (ca * cb - sa * sb, sa * cb + ca * sb)
        return out[n]

    for n in _POWERS:
        get(n)
    return out


def observe(y, sin_t, cos_t, acc, p, wave, model: str):
    """The accumulators `acc` (rows first, `(N_ROWS, ...)`) after a step that ended in
    the state `y` (`(34, ...)`) at mesh phase `(sin_t, cos_t)`, of `model`'s mesh force."""
    lam, _, P, _, _ = _model._mesh_force(y, p, sin_t, cos_t, wave, model)
    a = [acc[i] for i in range(N_ROWS)]
    seen = a[COUNT] >= 2.0
    l2, l1, p2, p1 = a[LAM_2], a[LAM_1], a[P_2], a[P_1]
    v_lam, v_p = _vertex(l2, l1, lam), _vertex(p2, p1, P)
    lam_lo = jnp.where(seen & (l1 <= l2) & (l1 <= lam), v_lam, lam)
    lam_hi = jnp.where(seen & (l1 >= l2) & (l1 >= lam), v_lam, lam)
    p_hi = jnp.where(seen & (p1 >= p2) & (p1 >= P), v_p, P)
    one, zero = jnp.ones_like(lam), jnp.zeros_like(lam)
    rows = [
        jnp.minimum(a[LAM_MIN], jnp.minimum(lam, lam_lo)),
        jnp.maximum(a[LAM_MAX], jnp.maximum(lam, lam_hi)),
        jnp.maximum(a[P_MAX], jnp.maximum(P, p_hi)),
        a[N_SEP] + jnp.where(jnp.abs(lam) < p.B, one, zero),
        a[N_BACK] + jnp.where(lam <= -p.B, one, zero),
        a[S_LAM] + lam,
        a[S_LAM2] + lam * lam,
        a[S_P] + P,
        a[S_P2] + P * P,
        lam,
        l1,
        P,
        p1,
        a[COUNT] + 1.0,
    ]
    rc = a[ROT_C] * a[STEP_C] - a[ROT_S] * a[STEP_S]
    rs = a[ROT_S] * a[STEP_C] + a[ROT_C] * a[STEP_S]
    rows += [rc, rs, a[STEP_C], a[STEP_S]] + a[WEIGHT : WEIGHT + 4]
    powers = _powers(rc, rs)
    for o, (n, m) in enumerate(zip(_POWERS, _GROUPS)):
        cn, sn = powers[n]
        w = a[WEIGHT + m - 1]
        f = FOURIER + 4 * o
        rows += [a[f] + w * lam * cn, a[f + 1] - w * lam * sn, a[f + 2] + w * P * cn, a[f + 3] - w * P * sn]
    return jnp.stack(rows)


def observe_start(y, sin_t, cos_t, p, h, wave, model: str):
    """The accumulators at the start of the recording, from the state `y` (`(34, ...)`)
    there at phase `(sin_t, cos_t)`; `h` the lanes' steps."""
    lam, _, P, _, _ = _model._mesh_force(y, p, sin_t, cos_t, wave, model)
    zero = jnp.zeros_like(lam)
    one = jnp.ones_like(lam)
    angle = p.omega * h / 12.0
    rows = [lam, lam, P] + [zero] * 6 + [lam, lam, P, P, one]
    rows += [one, zero, jnp.cos(angle) + zero, jnp.sin(angle) + zero] + [one] * 4 + [zero] * (4 * N_ORDERS)
    return jnp.stack(rows)


def period_rows(j, n_record):
    """The rotator `(cos, sin)` of $e^{2\\pi i j/12}$ and the four weights for recorded
    period `j` (traced or not) of `n_record`: `(6,)` values for rows `ROT_C, ROT_S` and
    `WEIGHT..WEIGHT+3` (the rows between them, the rotation per step, are kept)."""
    angle = (2 * np.pi / 12.0) * (jnp.asarray(j) % 12).astype(jnp.result_type(float))
    windows = [(n_record // m) * m for m in (1, 2, 3, 4)]
    weights = [jnp.where(j < w, 1.0, 0.0) for w in windows]
    return jnp.stack([jnp.cos(angle), jnp.sin(angle)] + weights)


def set_period(acc, j, n_record):
    """`acc` (rows first) with the rotator and weights of recorded period `j`."""
    r = period_rows(j, n_record).astype(acc.dtype)
    shape = (1,) * (acc.ndim - 1)
    acc = acc.at[ROT_C].set(jnp.broadcast_to(r[0].reshape(shape), acc.shape[1:]))
    acc = acc.at[ROT_S].set(jnp.broadcast_to(r[1].reshape(shape), acc.shape[1:]))
    return acc.at[WEIGHT : WEIGHT + 4].set(jnp.broadcast_to(r[2:].reshape((4,) + shape), (4,) + acc.shape[1:]))


#: The measures [`finish`][] gives, in this order.
MEASURES = ("separated_fraction", "back_contact_fraction", "lam_min", "lam_max", "mesh_force_max",
            "mesh_force_mean", "mesh_force_rms", "dte_mean", "dte_rms", "dte_pp", "dynamic_factor")  # fmt: skip


def finish(acc, n_record: int, n_steps, F_M):
    """The measures of accumulators `acc` (rows first, `(N_ROWS, ...)`) after `n_record`
    periods of `n_steps` steps: a dict of [`MEASURES`][], `regime` (0, 1, 2: no impact,
    single-sided, double-sided impact), and `orders` / `force_orders` (the amplitudes of
    $\\lambda$ and $P$ at [`ORDERS`][], order last). NumPy or JAX arrays alike."""
    xp = jnp if not isinstance(acc, np.ndarray) else np
    total = n_record * xp.asarray(n_steps, acc.dtype)
    mean_l, mean_p = acc[S_LAM] / total, acc[S_P] / total
    out = dict(
        separated_fraction=acc[N_SEP] / total,
        back_contact_fraction=acc[N_BACK] / total,
        lam_min=acc[LAM_MIN],
        lam_max=acc[LAM_MAX],
        mesh_force_max=acc[P_MAX],
        mesh_force_mean=mean_p,
        mesh_force_rms=xp.sqrt(xp.maximum(acc[S_P2] / total - mean_p**2, 0.0)),
        dte_mean=mean_l,
        dte_rms=xp.sqrt(xp.maximum(acc[S_LAM2] / total - mean_l**2, 0.0)),
        dte_pp=acc[LAM_MAX] - acc[LAM_MIN],
        dynamic_factor=acc[P_MAX] / F_M,
    )
    out["regime"] = xp.where(acc[N_BACK] > 0, 2, xp.where(acc[N_SEP] > 0, 1, 0)).astype(np.int8)
    windows = np.array([(n_record // m) * m for m in _GROUPS], float)
    norm = xp.asarray(np.where(windows > 0, 2.0 / np.maximum(windows, 1), np.nan), acc.dtype)
    F = acc[FOURIER:].reshape((N_ORDERS, 4) + acc.shape[1:])
    scale = norm.reshape((N_ORDERS,) + (1,) * (acc.ndim - 1)) / xp.asarray(n_steps, acc.dtype)
    out["orders"] = xp.moveaxis(xp.hypot(F[:, 0], F[:, 1]) * scale, 0, -1)
    out["force_orders"] = xp.moveaxis(xp.hypot(F[:, 2], F[:, 3]) * scale, 0, -1)
    return out


# What this module defined, as it ends its import: the fused kernels keep their traced step
# on disk only while every name here is what it defined (`gearjax._kernel._source`).
_AS_DEFINED = dict(globals())
