"""[`run_up`][]: the gear pair driven through a range of speeds, as a test rig's run-up
or run-down records it ([`RunUp`][])."""

from __future__ import annotations

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _rk4
from .._integrate import SolverSettings
from .._integrate._mesh import CONTACT_REGIMES, MESH_ORDERS
from .._model import N_DOF, N_STATE, GearParams, _cast, _mesh_force, _unchecked, phase_vector_field
from .._results import Result
from ._inputs import check_count, check_params, check_settings

#: Mesh periods of the window each period's order amplitudes are taken over (centred on
#: it): a multiple of every sub-harmonic's period (1 to 4), so that each order is whole.
ORDER_WINDOW = 12


@functools.partial(jax.jit, static_argnames=("n_periods", "n_steps", "model"))
def _ramp(p, y0, w0, w1, n_periods: int, n_steps: int, model: str):
    """The integration over `n_periods` mesh periods with the speed going linearly in time
    from `w0` to `w1`, in the forcing phase $\\theta$ as the independent variable
    (`n_steps` RK4 steps of $2\\pi/n$ per mesh period): $dy/d\\theta = F(y;\\omega(\\theta))
    / \\omega(\\theta)$ with $\\omega(\\theta)^2 = \\omega_0^2 + 2\\alpha\\theta$. **Returns**
    the states at the start of each period `(n_periods + 1, 34)` and $\\lambda$, $P$ at the
    end of every step `(n_periods, n_steps)`."""
    dtype = y0.dtype
    total = 2 * np.pi * n_periods
    alpha = (w1**2 - w0**2) / (2 * total)  # d omega / d tau: constant for a speed linear in time
    h = jnp.asarray(2 * np.pi / n_steps, dtype)

    def speed(theta):
        return jnp.sqrt(jnp.maximum(w0**2 + 2 * alpha * theta, 0.0))

    def f(y, a):
        theta, s, c = a
        w = speed(theta)
        q = _unchecked({**p.to_dict(), "omega": w})
        dy = phase_vector_field(y, q, s, c, None, model)
        # The error's second derivative at a changing speed: e = e_r sin(theta(tau)) gives
        # F_e (omega^2 sin theta - omega' cos theta) on X'' (omega' = alpha).
        dy = dy.at[N_DOF].add(-p.F_e * alpha * c)
        return dy / w

    def at(theta):
        return theta, jnp.sin(theta), jnp.cos(theta)

    def one_step(y, theta0):
        y1 = _rk4.step(f, y, h, at(theta0), at(theta0 + 0.5 * h), at(theta0 + h))
        th = theta0 + h
        q = _unchecked({**p.to_dict(), "omega": speed(th)})
        lam, _, P, _, _ = _mesh_force(y1, q, jnp.sin(th), jnp.cos(th), None, model)
        return y1, (lam, P)

    def period(y, k):
        thetas = 2 * np.pi * k + h * jnp.arange(n_steps, dtype=dtype)
        y1, out = jax.lax.scan(one_step, y, thetas)
        return y1, (y1, out)

    _, (ys, (lam, P)) = jax.lax.scan(period, y0, jnp.arange(n_periods, dtype=dtype))
    return jnp.concatenate([y0[None], ys]), lam, P


def _period_speed(w0, w1, n_periods):
    """The speed at the middle of each mesh period (in phase) of the ramp."""
    theta = 2 * np.pi * (np.arange(n_periods) + 0.5)
    alpha = (w1**2 - w0**2) / (4 * np.pi * n_periods)
    return np.sqrt(w0**2 + 2 * alpha * theta)


def _vertex_max(x):
    """The largest value of each row of `x`, refined by the parabola through the largest
    sample and its neighbours (the row's ends left as they are)."""
    k = np.argmax(x, axis=-1)
    i = np.arange(x.shape[0])
    n = x.shape[1]
    y1 = x[i, k]
    inner = (k > 0) & (k < n - 1)
    y0 = x[i, np.clip(k - 1, 0, n - 1)]
    y2 = x[i, np.clip(k + 1, 0, n - 1)]
    d = y0 - 2 * y1 + y2
    refined = np.where(d != 0, y1 - (y0 - y2) ** 2 / (8 * np.where(d != 0, d, 1.0)), y1)
    return np.where(inner, refined, y1)


def _orders(lam, n_steps):
    """The amplitudes of $\\lambda$ at [`MESH_ORDERS`][] in the window of [`ORDER_WINDOW`][]
    periods centred on each period (`(n_periods, orders)`, NaN where the window leaves the
    run): $|2/L\\,\\sum \\lambda_j e^{-i q \\theta_j}|$ over the window's $L$ samples, uniform in
    the phase."""
    n_periods = lam.shape[0]
    out = np.full((n_periods, len(MESH_ORDERS)), np.nan)
    W = ORDER_WINDOW
    if n_periods < W:
        return out
    theta = 2 * np.pi * (np.arange(1, W * n_steps + 1) / n_steps)
    basis = np.exp(-1j * np.outer(MESH_ORDERS, theta)) * (2.0 / (W * n_steps))  # (orders, L)
    flat = lam.reshape(-1)
    # Each window starts at a whole period, so its phases are those of `theta` (mod 2 pi m).
    windows = np.lib.stride_tricks.sliding_window_view(flat, W * n_steps)[::n_steps]  # (n - W + 1, L)
    amp = np.abs(windows @ basis.T)
    lo = W // 2 - 1  # the window of periods [k - 5, k + 6] for W = 12
    out[lo : lo + amp.shape[0]] = amp
    return out


class RunUp(Result):
    """A run-up (or run-down) of the gear pair: the speed going linearly in time from
    `omega[0]` to `omega[-1]` over the run's mesh periods ([`run_up`][]). Per mesh period
    (first axis):

    - `omega`: the speed at the middle of the period (in units of $\\omega_n$).
    - `regime`: the contact regime in it, an index into [`CONTACT_REGIMES`][].
    - `dynamic_factor`: the largest mesh force over the static one, $\\max P / F_M$.
    - `dte_rms`: the RMS of $\\lambda$ about its mean in the period (dimensionless, in
      $b_c$; [`RunUp.to_si`][] converts it).
    - `lam_min`, `lam_max`: the extremes of $\\lambda$ in the period.
    - `orders`: the amplitudes of $\\lambda$ at [`MESH_ORDERS`][] over the
      [`ORDER_WINDOW`][] periods centred on the period, `(periods, orders)` (NaN where
      that window leaves the run).
    - `states`: the state at the start of each period, `(periods + 1, 34)` (the last one
      the end of the run: the start of a run continuing from here).
    - `n_steps`: RK4 steps per mesh period; `params`, `settings`: the point and model.
    """

    omega: np.ndarray
    regime: np.ndarray
    dynamic_factor: np.ndarray
    dte_rms: np.ndarray
    lam_min: np.ndarray
    lam_max: np.ndarray
    orders: np.ndarray
    states: np.ndarray
    n_steps: int
    params: GearParams
    settings: SolverSettings | None = eqx.field(static=True, default=None)

    @property
    def direction(self) -> str:
        """`"up"` or `"down"`: whether the speed rises or falls."""
        return "up" if float(self.omega[-1]) > float(self.omega[0]) else "down"

    @property
    def regime_names(self):
        """The contact regime of each period by name (`"failed"` where it failed)."""
        return np.array(CONTACT_REGIMES + ("failed",), dtype=object)[np.asarray(self.regime)]

    def jumps(self, threshold: float = 0.5, window: int = 20) -> np.ndarray:
        """The speeds where the response jumps: where the median of $\\log$ DTE RMS over the
        `window` periods after a period differs from that over the `window` periods
        before it by more than `threshold` (a factor $e^{0.5} = 1.65$ by default), one
        speed per jump (the period of the largest difference), in the order the run
        meets them. A steady response that changes as fast (a sharp resonance run through
        quickly) reads as a jump too: the run must be slow enough for its steady response
        to change by less than that within `window` periods (a linear resonance with the
        paper's damping changes by a factor of 1.4 at 2e-3 in omega per period).
        Meaningful where the motion is periodic on either side: chaotic motion has no
        steady level to jump from."""
        x = np.log(np.maximum(np.asarray(self.dte_rms, float), 1e-300))
        n = len(x)
        if n < 2 * window + 1:
            return np.zeros(0)
        windows = np.lib.stride_tricks.sliding_window_view(x, window)
        med = np.median(windows, axis=1)  # med[i]: periods [i, i + window)
        diff = np.abs(med[window:] - med[: len(med) - window])  # at period i + window: after minus before
        hot = np.flatnonzero(diff > threshold)
        out = []
        if len(hot):
            groups = np.split(hot, np.flatnonzero(np.diff(hot) > window) + 1)
            for g in groups:
                k = int(g[np.argmax(diff[g])]) + window
                out.append(float(self.omega[k]))
        return np.asarray(out)

    def to_si(self, design) -> dict[str, np.ndarray]:
        """The run in a [`GearDesign`][]'s units: `speed_rpm` (input speed), `dte_rms_um`,
        `orders_um` and `mesh_frequency_hz`; the dynamic factor and regime as they are."""
        um = design.to_mm(1.0) * 1e3
        omega = np.asarray(self.omega)
        return {
            "speed_rpm": np.asarray(design.omega_to_rpm(omega)),
            "mesh_frequency_hz": omega * design.natural_frequency / (2 * np.pi),
            "dte_rms_um": np.asarray(self.dte_rms) * um,
            "orders_um": np.asarray(self.orders) * um,
            "dynamic_factor": np.asarray(self.dynamic_factor),
            "regime": np.asarray(self.regime),
        }

    def describe(self) -> str:
        w = np.asarray(self.omega)
        jumps = ", ".join(f"{x:.4f}" for x in self.jumps()) or "none"
        names, counts = np.unique(self.regime_names, return_counts=True)
        share = ", ".join(f"{n} {100 * c / len(w):.0f} %" for n, c in zip(names, counts))
        return (f"run-{self.direction} (model {self.model}) omega {w[0]:.4g} -> {w[-1]:.4g} over {len(w)} mesh "
                f"periods ({self.n_steps} RK4 steps each); K_v up to {np.nanmax(self.dynamic_factor):.3f}; "
                f"{share}; jumps at omega {jumps}")  # fmt: skip


def run_up(
    params: GearParams,
    *,
    omega: tuple[float, float],
    n_periods: int,
    y0=None,
    settings: SolverSettings | None = None,
) -> RunUp:
    """Drive the gear pair through a range of speeds, as a rig's run-up (or, with
    `omega[0] > omega[1]`, run-down): the speed goes linearly in time from `omega[0]` to
    `omega[1]` over `n_periods` mesh periods, the forcing phase being the integral of the
    speed ($\\theta' = \\omega(\\tau)$, so the stiffness and the error turn with the
    shaft), and the error's acceleration taken at the changing speed
    ($F_e(\\omega^2 \\sin\\theta - \\omega' \\cos\\theta)$ on $X''$; $\\omega'$ is the
    ramp's constant rate). The integration is RK4 in the phase with
    `settings.steps(min(omega))` steps per mesh period, so that every step is at most the
    sweep's `max_step` in time.

    A slow run follows the stable orbit of each speed and leaves it where it ends: the
    jumps ([`RunUp.jumps`][]) fall at the folds that [`continuation`][] finds on the way
    up and at others on the way down (hysteresis), a little past them in the direction
    of the run (the slower the run, the less).

    **Arguments:**

    - `params`: one parameter point (its `omega` is replaced by the run's speed).
    - `omega`: `(start, stop)`, the speeds at the two ends (positive, different).
    - `n_periods`: mesh periods of the run (at least 2).
    - `y0`: the state at the start; default the state after 300 mesh periods at the
      start speed from ``docs/model.md``'s initial state ([`settle`][]'s).
    - `settings`: a [`SolverSettings`][] (`method="rk4"`; its `model` and `dtype` are
      followed).

    **Returns:** a [`RunUp`][], per mesh period.
    """
    check_params(params)
    if params.batch_shape != ():
        raise ValueError(f"run_up takes one parameter point, got a batch of shape {params.batch_shape}")
    settings = check_settings(settings)
    try:
        w0, w1 = (float(x) for x in omega)
    except (TypeError, ValueError):
        raise ValueError(f"omega must be a pair (start, stop) of speeds, got {omega!r}") from None
    if not (math.isfinite(w0) and math.isfinite(w1) and w0 > 0 and w1 > 0):
        raise ValueError(f"omega must be two positive, finite speeds, got {omega!r}")
    if w0 == w1:
        raise ValueError(f"omega's start and stop must differ (a run at one speed is gearjax.simulate), got {omega!r}")
    n_periods = check_count("n_periods", n_periods, 2)
    dtype = settings.jnp_dtype
    start = params.replace(omega=w0)
    if y0 is None:
        from ._periodic import settle

        y = settle(start, settings=settings)
    else:
        y = np.asarray(y0, dtype=np.float64)
        if y.shape != (N_STATE,) or not np.all(np.isfinite(y)):
            raise ValueError(f"y0 must be a finite state of shape ({N_STATE},), got shape {y.shape}")
    n_steps = int(settings.steps(min(w0, w1)))
    p = _cast(start, dtype)
    ys, lam, P = _ramp(p, jnp.asarray(y, dtype), jnp.asarray(w0, dtype), jnp.asarray(w1, dtype), n_periods=n_periods,
                       n_steps=n_steps, model=settings.model)  # fmt: skip
    ys, lam, P = (np.asarray(a, float) for a in (ys, lam, P))
    B, F_M = float(params.B), float(params.F_M)
    sep = np.any(np.abs(lam) < B, axis=1)
    back = np.any(lam <= -B, axis=1)
    regime = np.where(back, 2, np.where(sep, 1, 0)).astype(np.int8)
    failed = ~np.all(np.isfinite(lam), axis=1)
    regime = np.where(failed, -1, regime).astype(np.int8)
    kv = _vertex_max(P) / F_M if F_M != 0 else np.full(n_periods, np.nan)
    return RunUp(omega=_period_speed(w0, w1, n_periods), regime=regime, dynamic_factor=kv,
                 dte_rms=np.sqrt(np.mean((lam - lam.mean(axis=1, keepdims=True)) ** 2, axis=1)),
                 lam_min=-_vertex_max(-lam), lam_max=_vertex_max(lam), orders=_orders(lam, n_steps), states=ys,
                 n_steps=n_steps, params=start, settings=settings)  # fmt: skip
