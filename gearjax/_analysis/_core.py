"""Classification of Poincare samples: how many distinct points, which period."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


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


def sample_period(samples: np.ndarray, options: ClassifyOptions = ClassifyOptions()) -> tuple[int, int]:
    """From one point's Poincare samples `(n_record, n_comp)`: `(period, settling)`.

    `period` is the least `n <= max_period` with every sample equal to the one `n`
    periods later *and* no drift over the whole record (the first and last samples of
    each phase agree), within `rtol` of the attractor's size; 0 when there is none.
    `settling` is, when there is no period, the least `n` whose lag-`n` differences
    shrink steadily (a point still converging onto a period-`n` orbit); else 0.
    """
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


def classify(
    samples,
    lyapunov=None,
    status=None,
    *,
    options: ClassifyOptions = ClassifyOptions(),
) -> tuple[np.ndarray, np.ndarray]:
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

    **Returns:** `(motion, period)`, integer arrays of shape `samples.shape[:-2]`:
    codes into `gearjax.MOTION_NAMES`, and the period in mesh periods (for periodic
    points; for not-settled ones the period they approach, when seen; else 0).
    """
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
        n, settling = sample_period(x, options)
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


# Analysis of a batch of sweep points -------------------------------------------------


class AnalysisOptions(NamedTuple):
    """How [`analyse_points`][] works (see ``docs/analysis.md``).

    - `classify`: the [`ClassifyOptions`][] thresholds.
    - `n_lyapunov`: mesh periods of tangent integration for the Lyapunov exponent of
      points without a periodic orbit (default 100), from the sweep's final state.
    - `solver`: how the periodic orbits are found from the sweep's final states:
      `"chord"` (default; the monodromy matrix at the start only, then cheap
      iterations: the start is already close to the orbit) or `"newton"` (the
      Jacobian at every iterate).
    - `newton_steps`: the most iterations of the solver (default 40 for the chord
      method; about 8 suit Newton's).
    - `max_newton_period`: the longest period shot for (default 8 mesh periods);
      points of longer period get their exponent from tangent integration.
    """

    classify: ClassifyOptions = ClassifyOptions()
    n_lyapunov: int = 100
    newton_steps: int = 40
    max_newton_period: int = 8
    solver: str = "chord"


def analysis_plan(samples, status, options: AnalysisOptions = AnalysisOptions()):
    """Per point, from the samples alone: the period to shoot for (`> 0`: Newton on a
    period-n orbit; `0`: no period seen, or one longer than `max_newton_period`, so
    tangent integration gives the exponent; `-1`: nothing to do, the point did not
    finish). Deterministic, so a resumed analysis forms the
    same chunks."""
    s = np.asarray(samples, dtype=float)
    st = np.asarray(status)
    plan = np.full(len(s), -1, dtype=np.int32)
    for i, x in enumerate(s):
        if st[i] != 0 or not np.all(np.isfinite(x)):
            continue
        n, settling = sample_period(x, options.classify)
        n = n or settling
        plan[i] = n if n <= options.max_newton_period else 0
    return plan


def analysis_tasks(plan, omega, settings, batch_size: int = 256) -> list[tuple[str, np.ndarray]]:
    """The batches of work of an analysis, deterministic (a resumed analysis forms the
    same ones): `("orbit", points)`, Newton shooting for points with a period to shoot
    for, and `("lyapunov", points)`, tangent integration for points without one.

    XLA on a CPU pays a fixed cost per operation, so batches are full: points of one
    period go together, sorted by step count; periods too rare to fill a batch share
    one (each lane integrates its own period; the batch runs as long as its longest).
    """
    plan = np.asarray(plan)
    steps = np.asarray(settings.steps(np.asarray(omega, dtype=float)))
    tasks = []
    # `plan` has already been capped at `max_newton_period` (see analysis_plan).

    def batches(kind, idx):
        idx = idx[np.argsort(-steps[idx], kind="stable")]
        for i in range(0, len(idx), batch_size):
            tasks.append((kind, np.sort(idx[i : i + batch_size])))

    periods, counts = np.unique(plan[plan > 0], return_counts=True)
    common = periods[counts >= batch_size // 4]
    for n in common:
        batches("orbit", np.flatnonzero(plan == n))
    rare = np.flatnonzero((plan > 0) & ~np.isin(plan, common))
    if len(rare):
        batches("orbit", rare[np.argsort(plan[rare], kind="stable")])
    batches("lyapunov", np.flatnonzero(plan == 0))
    return tasks


def _lanes(n: int, batch_size: int) -> int:
    """Lanes for a batch of `n` points: a power of two from 32 (two devices' blocks of
    the fused kernel) up to `batch_size`, so that a few compilations serve every batch
    and a small batch does not pay for a full one."""
    return max(min(batch_size, max(32, 1 << max(n - 1, 0).bit_length())), n)


def run_task(kind: str, points, params, final_state, plan, *, settings, options: AnalysisOptions,
             batch_size: int, n_devices: int = 1) -> dict[str, np.ndarray]:
    """Run one batch of [`analysis_tasks`][] (padded to a power of two of lanes, so that
    batches share a few compilations). **Returns** `lyapunov`, `max_multiplier` and
    `bifurcation` for its points (NaN and -1 where the orbit was not found)."""
    from .._orbits import _stability as _stability

    points = np.asarray(points)
    lanes = _lanes(len(points), batch_size)
    omega = np.broadcast_to(np.asarray(params.omega, float), (len(final_state),))[points]
    if kind == "lyapunov":
        lyap = _stability.lyapunov_of_batch(params, final_state, points, options.n_lyapunov, settings, n_devices,
                                            pad=lanes)  # fmt: skip
        return dict(lyapunov=lyap, max_multiplier=np.full(len(points), np.nan),
                    bifurcation=np.full(len(points), -1, np.int8))  # fmt: skip
    _, ok, mu, kind_ = _stability.orbits_of_batch(params, final_state, plan, points, settings, n_devices,
                                                  max_steps=options.newton_steps, pad=lanes,
                                                  chord=options.solver == "chord")  # fmt: skip
    n = np.asarray(plan)[points]
    with np.errstate(divide="ignore", invalid="ignore"):
        lyap = np.where(ok, np.log(np.abs(mu)) * omega / (2 * np.pi * n), np.nan)
    return dict(lyapunov=lyap, max_multiplier=np.where(ok, np.abs(mu), np.nan),
                bifurcation=np.where(ok, kind_, -1).astype(np.int8))  # fmt: skip


def fallback_points(plan, lyapunov) -> np.ndarray:
    """Points whose orbit was not found (a period was seen, Newton failed): their
    Lyapunov exponent comes from tangent integration instead."""
    return np.flatnonzero((np.asarray(plan) > 0) & ~np.isfinite(np.asarray(lyapunov)))


def finish_classes(samples, status, plan, lyapunov, options: AnalysisOptions):
    """`(motion, motion_period)` from the samples and the exponents ([`classify`][]);
    points that approach a period-n orbit keep that period (shown as not settled)."""
    motion, period = classify(samples, lyapunov, status, options=options.classify)
    approach = (motion == NOT_SETTLED) & (np.asarray(plan) > 0)
    return motion, np.where(approach, plan, period).astype(np.int16)


def analyse_points(params, samples, final_state, status, *, settings, options: AnalysisOptions = AnalysisOptions(),
                   batch_size: int = 256, n_devices: int = 1) -> dict[str, np.ndarray]:
    """Motion class, period, largest Lyapunov exponent and largest Floquet multiplier of
    a batch of sweep points.

    For each point whose samples show a period `n` (or approach one), the period-`n`
    orbit is found by Newton shooting from the point's final state
    ([`gearjax.periodic_orbit`][]); its largest multiplier gives `max_multiplier` and
    the exponent $\\log|\\mu_1| / (nT)$. The other points (and those whose orbit Newton
    does not find) get the exponent from `n_lyapunov` mesh periods of tangent
    integration ([`gearjax.lyapunov`][]). Then [`classify`][].

    **Arguments:** `params` a batch `(B,)` of [`GearParams`][]; `samples` `(B, n_record,
    n_comp)`; `final_state` `(B, 34)`; `status` `(B,)`; `settings` the sweep's
    [`SolverSettings`][]; `batch_size` lanes per compiled batch; `n_devices` to split
    each batch over.

    **Returns:** a dict of `(B,)` arrays: `motion`, `motion_period`, `lyapunov`,
    `max_multiplier` (NaN where no orbit was found) and `bifurcation` (the critical
    multiplier's type, -1 where none).
    """
    samples = np.asarray(samples, dtype=float)
    final_state = np.asarray(final_state, dtype=float)
    status = np.asarray(status)
    plan = analysis_plan(samples, status, options)
    B = len(samples)
    out = dict(lyapunov=np.full(B, np.nan), max_multiplier=np.full(B, np.nan), bifurcation=np.full(B, -1, np.int8))
    kw = dict(settings=settings, options=options, batch_size=batch_size, n_devices=n_devices)
    tasks = analysis_tasks(plan, params.omega, settings, batch_size)
    for kind, pts in tasks:
        for k, v in run_task(kind, pts, params, final_state, plan, **kw).items():
            out[k][pts] = v
    rest = fallback_points(plan, out["lyapunov"])
    for i in range(0, len(rest), batch_size):
        pts = rest[i : i + batch_size]
        out["lyapunov"][pts] = run_task("lyapunov", pts, params, final_state, plan, **kw)["lyapunov"]
    out["motion"], out["motion_period"] = finish_classes(samples, status, plan, out["lyapunov"], options)
    return out


# Stable ranges and located bifurcations ---------------------------------------------


class Transition(NamedTuple):
    """A change of motion between two neighbouring points of a 1-D sweep.

    - `value`: where it happens, refined to `resolution` when a periodic orbit loses
      (or gains) stability there; else the midpoint of the grid cell.
    - `resolution`: how well `value` is known (the bisection's bracket, or the cell).
    - `left`, `right`: the motion labels on either side (lower, higher parameter).
    - `kind`: `"fold"`, `"period-doubling"`, `"Neimark-Sacker"` (a multiplier crossed
      the unit circle there), `"orbit lost"` (Newton's continuation failed: the orbit
      ended, e.g. at a grazing contact or a fold), `"attractor change"` (the orbit stays
      stable across the cell: the sweep's attractor jumped to a coexisting one),
      `"class change"` (no periodic orbit on either side, e.g. chaotic to
      quasi-periodic: located to the grid cell).
    - `multiplier`: the critical multiplier at `value` (NaN when not refined).
    """

    value: float
    resolution: float
    left: str
    right: str
    kind: str
    multiplier: complex


class StableRange(NamedTuple):
    """An interval `(lo, hi)` of a 1-D sweep where the motion is of the chosen class
    (and, for periodic classes, its orbit stable); each end is a [`Transition`][] or
    `None` at the ends of the sweep."""

    lo: float
    hi: float
    label: str
    n_points: int
    lo_end: Transition | None
    hi_end: Transition | None


def _labels(motion, period, max_multiplier=None) -> list[str]:
    """Each point's label for ranges and transitions: its motion class, except that a
    point still settling onto a period-n orbit that was found stable counts as that
    orbit (the orbit exists and attracts; the sweep had not finished converging)."""
    out = []
    for i, (m, n) in enumerate(zip(motion, period)):
        if (m == NOT_SETTLED and n > 0 and max_multiplier is not None and np.isfinite(max_multiplier[i])
                and max_multiplier[i] < 1):  # fmt: skip
            m = PERIODIC
        out.append(motion_label(m, n))
    return out


def locate_transitions(params, name: str, values, motion, period, max_multiplier, final_state, *, settings,
                       tol: float = 1e-6, refine: bool = True, batch_size: int = 256,
                       n_devices: int = 1) -> list[Transition]:
    """Every change of motion along a 1-D sweep, located.

    Where one side of a grid cell is a stable periodic orbit, its orbit is continued
    into the cell and the parameter at which its largest multiplier reaches 1 is found
    to `tol` by multisection ([`gearjax._stability.locate_crossings`][]: Newton solves
    started from that side's orbit at many values of the cell at once); the critical
    multiplier there names the bifurcation. See [`Transition`][].

    **Arguments:** `params` the sweep's base [`GearParams`][]; `name` the varied
    parameter; `values` its sorted grid; `motion`, `period`, `max_multiplier`,
    `final_state` per point (as [`analyse_points`][] and the sweep give them);
    `settings` the sweep's [`SolverSettings`][]; `batch_size`, `n_devices` for the
    Newton batches.
    """
    from .._orbits import _stability as _stability

    values = np.asarray(values, float)
    labels = _labels(motion, period, max_multiplier)
    settled = np.asarray(motion) == PERIODIC
    settled |= np.array([lab.startswith("period-") for lab in labels])
    out, brackets, where = [], [], []
    for i in range(len(values) - 1):
        if labels[i] == labels[i + 1]:
            continue
        a, b = values[i], values[i + 1]
        stable = [settled[j] and np.isfinite(max_multiplier[j]) and max_multiplier[j] < 1
                  for j in (i, i + 1)]  # fmt: skip
        if not refine or not any(stable):
            kind = "attractor change" if all(settled[j] for j in (i, i + 1)) else "class change"
            out.append(Transition(0.5 * (a + b), 0.5 * (b - a), labels[i], labels[i + 1], kind, complex("nan")))
            continue
        side = i if stable[0] else i + 1  # continue the stable orbit into the cell
        far = b if side == i else a
        brackets.append((values[side], far, np.asarray(final_state[side], float), int(period[side])))
        where.append((len(out), labels[i], labels[i + 1]))
        out.append(None)
    found = _stability.locate_crossings(params, name, brackets, settings=settings, tol=tol, batch_size=batch_size,
                                        n_devices=n_devices)  # fmt: skip
    for (k, left, right), (value, res, kind, mu) in zip(where, found):
        out[k] = Transition(float(value), float(res), left, right, kind, mu)
    return out


def stable_ranges(params, name: str, values, motion, period, max_multiplier, final_state, *, settings,
                  motion_class: str = "period-1", tol: float = 1e-6, refine: bool = True,
                  transitions: list[Transition] | None = None, batch_size: int = 256,
                  n_devices: int = 1) -> list[StableRange]:
    """The intervals of a 1-D sweep where the motion is `motion_class` (for a periodic
    class, with its orbit stable), each end located by [`locate_transitions`][].

    **Returns:** a list of [`StableRange`][], in increasing order.
    """
    values = np.asarray(values, float)
    labels = _labels(motion, period, max_multiplier)
    if motion_class not in set(labels) | {"period-1"} and not motion_class.startswith("period-") \
            and motion_class not in MOTION_NAMES:
        raise ValueError(f"unknown motion class {motion_class!r}; classes: period-N, {', '.join(MOTION_NAMES[1:])}")
    inside = np.array([lab == motion_class for lab in labels])
    if motion_class.startswith("period-"):
        inside &= np.isfinite(max_multiplier) & (np.asarray(max_multiplier) < 1)
    if transitions is None:
        transitions = locate_transitions(params, name, values, motion, period, max_multiplier, final_state,
                                         settings=settings, tol=tol, refine=refine, batch_size=batch_size,
                                         n_devices=n_devices)  # fmt: skip
    ts = list(transitions)
    ranges = []
    i = 0
    while i < len(values):
        if not inside[i]:
            i += 1
            continue
        j = i
        while j + 1 < len(values) and inside[j + 1]:
            j += 1
        lo_end = next((t for t in ts if values[i - 1] <= t.value <= values[i] + 1e-15), None) if i > 0 else None
        hi_end = next((t for t in ts if values[j] - 1e-15 <= t.value <= values[j + 1]), None) \
            if j + 1 < len(values) else None  # fmt: skip
        lo = values[i] if lo_end is None else lo_end.value
        hi = values[j] if hi_end is None else hi_end.value
        ranges.append(StableRange(float(lo), float(hi), motion_class, j - i + 1, lo_end, hi_end))
        i = j + 1
    return ranges
