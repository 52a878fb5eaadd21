"""Classification of Poincare samples: how many distinct points, which period."""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import numpy as np

from .._results import Unpacks


def _scale(s: np.ndarray) -> np.ndarray:
    """Per-component range over every finite sample of the whole sweep."""
    flat = s.reshape(-1, s.shape[-1])
    ok = np.all(np.isfinite(flat), axis=1)
    if not ok.any():
        return np.ones(s.shape[-1])
    return np.maximum(np.ptp(flat[ok], axis=0), 1e-12)


def _per_point(samples, rtol, atol, scale):
    """Zeroed output of the leading shape, the finite points' `(flat index, samples)`,
    and the per-component tolerance."""
    s = np.asarray(samples, dtype=float)
    flat = s.reshape((-1,) + s.shape[-2:])
    tol = atol + rtol * (_scale(s) if scale is None else np.asarray(scale))
    rows = ((i, x) for i, x in enumerate(flat) if np.all(np.isfinite(x)))
    return np.zeros(s.shape[:-2], dtype=int), rows, tol


def distinct_points(samples, *, rtol: float = 1e-3, atol: float = 1e-9, scale=None) -> np.ndarray:
    """The number of distinct points among Poincare samples, per sweep point.

    `samples` has shape `(..., n_record, n_components)`. Two samples are the same
    point when every component agrees within `atol + rtol * scale`, where `scale` is
    the component's range over the whole sweep (the resolution of a bifurcation
    diagram). A period-k orbit gives k; quasi-periodic or chaotic motion gives
    (nearly) `n_record`. Samples holding NaN give 0.

    **Returns:** an integer array of shape `samples.shape[:-2]`.
    """
    out, rows, tol = _per_point(samples, rtol, atol, scale)
    for i, x in rows:
        reps: list[np.ndarray] = []
        for row in x:
            if not any(np.all(np.abs(row - r) <= tol) for r in reps):
                reps.append(row)
        out.flat[i] = len(reps)
    return out


def period(samples, *, max_period: int = 32, rtol: float = 1e-3, atol: float = 1e-9, scale=None) -> np.ndarray:
    """The period (in mesh periods) of the stroboscopic sequence, per sweep point.

    The least `k <= max_period` with `samples[j + k] == samples[j]` for all recorded
    `j` (same tolerance as [`distinct_points`][]); 0 when there is none (quasi-periodic,
    chaotic, or a transient not yet settled) or when the samples hold NaN.
    """
    out, rows, tol = _per_point(samples, rtol, atol, scale)
    for i, x in rows:
        for k in range(1, min(max_period, len(x) - 1) + 1):
            if np.all(np.abs(x[k:] - x[:-k]) <= tol):
                out.flat[i] = k
                break
    return out


# Motion classes --------------------------------------------------------------------

MOTION_NAMES: tuple[str, ...] = ("periodic", "quasi-periodic", "chaotic", "not settled", "diverged", "failed")
"""The motion classes, by code (`motion` in a sweep file; -1 there means not analysed)."""
PERIODIC, QUASI_PERIODIC, CHAOTIC, NOT_SETTLED, DIVERGED, FAILED = range(6)
NOT_ANALYSED = -1


class ClassifyOptions(NamedTuple):
    """The thresholds of [`classify`][] (see ``docs/analysis.md``).

    - `max_period`: the longest period looked for, in mesh periods (default 32).
    - `rtol`: samples repeat when every component agrees within `rtol` times the
      attractor's size (default 1e-6, for float64; float32 sweeps need about 1e-4).
    - `lyapunov_tol`: $|\\lambda_1|$ below this (per unit $\\tau$) counts as zero: a
      neutral, quasi-periodic direction (default 2e-3).
    - `settling`: the lag-n differences of a converging point shrink by at least this
      factor from the first to the last quarter of the record (default 0.7).
    """

    max_period: int = 32
    rtol: float = 1e-6
    lyapunov_tol: float = 2e-3
    settling: float = 0.7


def attractor_size(samples: np.ndarray) -> float:
    """The size of the attractor seen in one point's samples `(n_record, n_comp)`: the
    largest magnitude or spread of any component (the state is dimensionless, its
    displacements in half backlashes), floored at 1e-12."""
    x = np.asarray(samples, dtype=float)
    return max(float(np.max(np.abs(x))), float(np.max(np.ptp(x, axis=0))), 1e-12)


def _lag_errors(x: np.ndarray, n: int, size: np.ndarray) -> np.ndarray:
    """max over components of |x[j+n] - x[j]|, relative to `size`, for each j."""
    return np.max(np.abs(x[n:] - x[:-n]) / size, axis=1)


class SamplePeriod(Unpacks):
    """What [`sample_period`][] finds in one point's samples (unpacks as
    `period, settling = sample_period(x)`).

    - `period`: the least period of the samples, in mesh periods (0: none).
    - `settling`: with no period, the period the samples are still settling onto
      (their lag-`n` differences shrink steadily); else 0.
    """

    period: int
    settling: int

    def describe(self) -> str:
        if self.period:
            return f"period {self.period}"
        return f"settling onto period {self.settling}" if self.settling else "no period"


class Classes(Unpacks):
    """The motion class of every point, as [`classify`][] gives it (unpacks as
    `motion, period = classify(...)`).

    - `motion`: codes into [`gearjax.MOTION_NAMES`][] (`names`).
    - `period`: the period in mesh periods (periodic points; not-settled ones: the
      period they approach, when seen; else 0).
    """

    motion: np.ndarray
    period: np.ndarray
    names: tuple = eqx.field(static=True, default=tuple(MOTION_NAMES))

    @property
    def labels(self) -> np.ndarray:
        """Each point's label (`"period-2"`, `"chaotic"`, ...)."""
        flat = [motion_label(m, n) for m, n in zip(np.ravel(self.motion), np.ravel(self.period))]
        return np.array(flat, dtype=object).reshape(np.shape(self.motion))

    def describe(self) -> str:
        labels, counts = np.unique(self.labels.ravel().astype(str), return_counts=True)
        return f"{np.size(self.motion)} point(s): " + ", ".join(f"{c} {lab}" for lab, c in zip(labels, counts))


def sample_period(samples: np.ndarray, options: ClassifyOptions = ClassifyOptions()) -> SamplePeriod:
    """From one point's Poincare samples `(n_record, n_comp)`: its period and, without
    one, the period it is settling onto, a [`SamplePeriod`][] (unpacks as
    `period, settling`).

    `period` is the least `n <= max_period` with every sample equal to the one `n`
    periods later *and* no drift over the whole record (the first and last samples of
    each phase agree), within `rtol` of the attractor's size; 0 when there is none.
    `settling` is, when there is no period, the least `n` whose lag-`n` differences
    shrink steadily (a point still converging onto a period-`n` orbit); else 0.
    """
    return SamplePeriod(*_sample_period(samples, options))


def _sample_period(samples: np.ndarray, options: ClassifyOptions = ClassifyOptions()) -> tuple[int, int]:
    """[`sample_period`][] as a plain `(period, settling)` pair (the analysis calls it
    for every point)."""
    x = np.asarray(samples, dtype=float)
    if x.ndim != 2 or len(x) < 2 or not np.all(np.isfinite(x)):
        return 0, 0
    size = attractor_size(x)
    n_rec = len(x)
    top = min(options.max_period, n_rec - 1)
    for n in range(1, top + 1):
        e = _lag_errors(x, n, size)
        if e.max() > options.rtol:
            continue
        # No drift: each phase's first and last samples agree too.
        k = (n_rec - 1) // n * n
        drift = np.max(np.abs(x[k:] - x[: n_rec - k]) / size) if k else 0.0
        if drift <= options.rtol:
            # A decaying transient that turns by about 1/n of a cycle per period repeats
            # at lag n before it does at lag 1: if the n phases agree at a divisor's lag
            # within 10 rtol, the motion is still settling onto that shorter period.
            for d in (d for d in range(1, n) if n % d == 0):
                if _lag_errors(x, d, size).max() <= 10 * options.rtol:
                    return 0, d
            return n, 0
    for n in range(1, min(options.max_period, n_rec // 4) + 1):
        e = _lag_errors(x, n, size)
        q = max(len(e) // 4, 1)
        first, last = np.median(e[:q]), np.median(e[-q:])
        # Steady shrinking: the last quarter below `settling` times the first, and the
        # sequence mostly decreasing (half-record medians in order).
        half = len(e) // 2
        if last < options.settling * first and np.median(e[half:]) < np.median(e[:half]) and last < 1e-2:
            return 0, n
    return 0, 0


def _sample_periods(samples: np.ndarray, options: ClassifyOptions = ClassifyOptions(),
                    block: int = 512) -> np.ndarray:
    """[`_sample_period`][] of many points at once, `(n_points, n_record, n_comp)` to
    `(n_points, 2)`: the same operations on whole blocks of points (the analysis of a
    10^5-point sweep calls it for every point). Points holding NaN give `(0, 0)`."""
    x = np.asarray(samples, dtype=float)
    out = np.zeros((len(x), 2), np.int32)
    if x.ndim != 3 or x.shape[1] < 2:
        return out
    for b in range(0, len(x), block):
        out[b : b + block] = _sample_periods_block(x[b : b + block], options)
    return out


def _sample_periods_block(x: np.ndarray, options: ClassifyOptions) -> np.ndarray:
    n_pts, n_rec = x.shape[:2]
    out = np.zeros((n_pts, 2), np.int32)
    ok = np.all(np.isfinite(x), axis=(1, 2))
    if not ok.any():
        return out
    x = np.where(ok[:, None, None], x, 0.0)
    size = np.maximum(np.maximum(np.max(np.abs(x), axis=(1, 2)), np.max(np.ptp(x, axis=1), axis=1)), 1e-12)
    size = np.where(ok, size, 1.0)[:, None]
    xt = np.ascontiguousarray(x.transpose(2, 0, 1))  # (n_comp, n_pts, n_rec): the max over components is fast
    top = min(options.max_period, n_rec - 1)
    lag = {}  # n -> (n_pts, n_rec - n): the lag-n errors, as `_lag_errors`

    def errors(n):
        if n not in lag:
            # max |d| / size is max(|d| / size): a division by a positive number keeps the order
            lag[n] = np.max(np.abs(xt[:, :, n:] - xt[:, :, :-n]), axis=0) / size
        return lag[n]

    found = ~ok  # points decided (NaN points: (0, 0))
    for n in range(1, top + 1):
        e = errors(n)
        k = (n_rec - 1) // n * n
        drift = np.max(np.abs(xt[:, :, k:] - xt[:, :, : n_rec - k]), axis=0).max(axis=1) / size[:, 0] if k else 0.0
        hit = ~found & (e.max(axis=1) <= options.rtol) & (drift <= options.rtol)
        if not hit.any():
            continue
        res = np.full(n_pts, n, np.int32)
        settle = np.zeros(n_pts, np.int32)
        for d in (d for d in range(1, n) if n % d == 0):
            onto = hit & (settle == 0) & (errors(d).max(axis=1) <= 10 * options.rtol)
            settle[onto] = d
        out[hit, 0] = np.where(settle[hit] > 0, 0, res[hit])
        out[hit, 1] = settle[hit]
        found |= hit
    rest = np.flatnonzero(~found)
    for n in range(1, min(options.max_period, n_rec // 4) + 1):
        todo = ~found[rest]
        if not todo.any():
            break
        e = errors(n)[rest[todo]]
        q = max(e.shape[1] // 4, 1)
        first, last = np.median(e[:, :q], axis=1), np.median(e[:, -q:], axis=1)
        half = e.shape[1] // 2
        hit = (last < options.settling * first) & (np.median(e[:, half:], axis=1) < np.median(e[:, :half], axis=1)) \
            & (last < 1e-2)
        rows = rest[np.flatnonzero(todo)[hit]]
        out[rows, 1] = n
        found[rows] = True
    return out


def classify(
    samples,
    lyapunov=None,
    status=None,
    *,
    options: ClassifyOptions = ClassifyOptions(),
) -> Classes:
    """The motion class of every point, from its Poincare samples and its largest
    Lyapunov exponent together.

    The rule, in order (thresholds in [`ClassifyOptions`][], ``docs/analysis.md``):

    1. a point whose integration did not finish well is `diverged` (status 2) or
       `failed` (any other non-zero status; -1, not run, gives -1);
    2. samples that repeat with a period `n <= max_period` and do not drift
       ([`sample_period`][]) are `periodic` with period `n`;
    3. otherwise the largest Lyapunov exponent $\\lambda_1$ decides: above
       `lyapunov_tol` `chaotic`, within it `quasi-periodic`, below it (the motion
       contracts, yet has not repeated) `not settled`;
    4. without an exponent (NaN, or `lyapunov=None`), samples whose lag-n
       differences shrink steadily are `not settled`; the rest stay -1 (not
       analysed): samples alone do not tell quasi-periodic from chaotic motion.

    **Arguments:**

    - `samples`: `(..., n_record, n_comp)`.
    - `lyapunov`: `(...)`, the largest exponent per point, or None.
    - `status`: `(...)`, the integration status per point (0 ok), or None.

    **Returns:** [`Classes`][] (unpacks as `motion, period`): integer arrays of shape
    `samples.shape[:-2]`, codes into `gearjax.MOTION_NAMES` and the period in mesh
    periods (for periodic points; for not-settled ones the period they approach, when
    seen; else 0).
    """
    return Classes(*_classify(samples, lyapunov, status, options))


def _classify(samples, lyapunov, status, options: ClassifyOptions, periods=None) -> tuple[np.ndarray, np.ndarray]:
    """[`classify`][] as a `(motion, period)` pair; `periods`, `(n_points, 2)`, the
    [`sample_period`][] of each point when already known (the analysis finds them
    once per point, and uses them three times)."""
    s = np.asarray(samples, dtype=float)
    lead = s.shape[:-2]
    flat = s.reshape((-1,) + s.shape[-2:])
    if lyapunov is None:
        lyap = np.full(len(flat), np.nan)
    else:
        lyap = np.broadcast_to(np.asarray(lyapunov, float), lead).ravel()
    st = np.zeros(len(flat), int) if status is None else np.broadcast_to(np.asarray(status), lead).ravel()
    motion = np.full(len(flat), NOT_ANALYSED, dtype=np.int8)
    period = np.zeros(len(flat), dtype=np.int16)
    for i, x in enumerate(flat):
        if st[i] < 0:
            continue
        if st[i] != 0:
            motion[i] = DIVERGED if st[i] == 2 else FAILED
            continue
        if not np.all(np.isfinite(x)):
            motion[i] = FAILED
            continue
        n, settling = _sample_period(x, options) if periods is None else periods[i]
        if n:
            motion[i], period[i] = PERIODIC, n
            continue
        lam = lyap[i]
        if np.isfinite(lam):
            if lam > options.lyapunov_tol:
                motion[i] = CHAOTIC
            elif lam >= -options.lyapunov_tol:
                motion[i] = QUASI_PERIODIC
            else:
                motion[i], period[i] = NOT_SETTLED, settling
        elif settling:
            motion[i], period[i] = NOT_SETTLED, settling
        else:
            motion[i] = NOT_ANALYSED
    return motion.reshape(lead), period.reshape(lead)


def motion_label(code: int, period: int = 0) -> str:
    """`"period-3"`, `"chaotic"`, ...: the name of a motion class."""
    code = int(code)
    if code == NOT_ANALYSED:
        return "not analysed"
    if code == PERIODIC:
        return f"period-{int(period)}"
    return MOTION_NAMES[code]
