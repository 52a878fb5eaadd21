"""Points that contract but have not settled, resolved: the periodic orbit such a point
approaches, found by shooting from its final state and checked, or its integration
carried on until its samples repeat ([`resolve_approach`][])."""

from __future__ import annotations

import numpy as np

from ._classify import NOT_SETTLED, PERIODIC, ClassifyOptions, _sample_periods, attractor_size

APPROACH_NAMES: tuple[str, ...] = ("samples", "shooting", "integration")
"""How each point's class was reached, by code (`approached` in a sweep file): `0` from
its samples alone, `1` the periodic orbit it approaches found by shooting (and
checked), `2` its samples repeating after a longer integration."""
BY_SAMPLES, BY_SHOOTING, BY_INTEGRATION = range(3)

#: How much nearer to repeating (its least lag difference, [`end_lag_error`][]) a point
#: must come over a round of its longer integration to be integrated on.
NEARER = 0.9

#: The largest distance to the orbit, relative to the attractor's size, at which the
#: last sample may still be for the point to count as approaching it.
MAX_APPROACH_DISTANCE = 1e-2


def _lanes(n: int, batch_size: int) -> int:
    """Lanes for a batch of `n` points: a power of two from 32 (two devices' blocks of
    the fused kernel) up to `batch_size`, so that a few compilations serve every batch
    and a small batch does not pay for a full one."""
    return max(min(batch_size, max(32, 1 << max(n - 1, 0).bit_length())), n)


def least_period(orbit: np.ndarray, n: int, tol: float) -> int:
    """The least period of a period-`n` orbit: the least divisor `d` of `n` with
    $|P^d(y^*) - y^*| \\le$ `tol` (max norm), `orbit` `(n, 34)` being $P^1(y^*), \\dots,
    P^n(y^*) = y^*$."""
    y = orbit[n - 1]
    for d in range(1, n):
        if n % d == 0 and np.max(np.abs(orbit[d - 1] - y)) <= tol:
            return d
    return n


def approach_check(samples: np.ndarray, orbit: np.ndarray, n: int, components, options: ClassifyOptions):
    """Whether one point's samples `(n_record, n_comp)` approach the period-`n` orbit
    `orbit` `(n, 34)` ($P^1(y^*), \\dots, P^n(y^*)$), and how far they still are.

    **Returns** `(ok, d, distance)`: `d` the orbit's least period, `distance` the last
    sample's distance to the orbit (max norm over the recorded components, relative to
    the attractor's size, the measure of `rtol`). `ok` when the distance falls from the
    first quarter of the record to the last (below `options.settling` times it), the
    last is at most [`MAX_APPROACH_DISTANCE`][], and the last quarter's samples visit
    the orbit's points in its order.
    """
    x = np.asarray(samples, float)
    size = attractor_size(x)
    d = least_period(orbit, n, options.rtol * size)
    pts = orbit[:d][:, list(components)]  # (d, n_comp)
    gaps = np.max(np.abs(x[:, None, :] - pts[None]), axis=2) / size  # (n_record, d)
    near, dist = np.argmin(gaps, axis=1), np.min(gaps, axis=1)
    q = max(len(x) // 4, 1)
    shrinking = np.median(dist[-q:]) < options.settling * np.median(dist[:q]) or dist[-1] <= options.rtol
    in_order = np.all(near[-q + 1 :] == (near[-q:-1] + 1) % d) if q > 1 else True
    ok = bool(shrinking and in_order and dist[-1] <= MAX_APPROACH_DISTANCE)
    return ok, d, float(dist[-1])


def candidate_periods(samples: np.ndarray, max_period: int, size: float) -> list[int]:
    """The periods up to `max_period` a point may be approaching: those whose lag-`n`
    differences at the end of the record are below [`MAX_APPROACH_DISTANCE`][] of the
    attractor's size and smaller than at its start, least first."""
    x = np.asarray(samples, float)
    q = max(len(x) // 4, 1)
    out = []
    for n in range(1, min(max_period, len(x) - q) + 1):
        e = np.max(np.abs(x[n:] - x[:-n]), axis=1) / size
        if np.median(e[-q:]) <= MAX_APPROACH_DISTANCE and np.median(e[-q:]) < np.median(e[:q]):
            out.append(n)
    return out


def end_lag_error(samples: np.ndarray, max_period: int) -> np.ndarray:
    """Per point of `samples` `(points, n_record, n_comp)`: the least, over the lags
    `n <= max_period`, median lag-`n` difference of the last quarter of the record,
    relative to the attractor's size (how far the point still is from repeating)."""
    x = np.asarray(samples, float)
    size = np.maximum(np.maximum(np.max(np.abs(x), axis=(1, 2)), np.max(np.ptp(x, axis=1), axis=1)), 1e-12)
    q = max(x.shape[1] // 4, 1)
    best = np.full(len(x), np.inf)
    for n in range(1, min(max_period, x.shape[1] - q) + 1):
        e = np.median(np.max(np.abs(x[:, n:] - x[:, :-n]), axis=2)[:, -q:], axis=1) / size
        best = np.minimum(best, e)
    return best


def resolve_approach(params, samples, final_state, status, motion, period, results, plan, *, components, settings,
                     options, batch_size: int, n_devices: int = 1) -> dict[str, np.ndarray]:  # fmt: skip
    """Resolve the not-settled points of a batch: those that contract (their exponent is
    negative) yet whose samples have not repeated.

    For each, the orbit it approaches: the analysis's own period-`n` orbit (`plan`, from
    its final state), else shooting from the final state for each period up to
    `options.max_newton_period` that its samples may be approaching
    ([`candidate_periods`][]). An orbit is accepted where the solver converged, it is
    stable (largest multiplier below 1), its points, integrated again, close on
    themselves, and the samples approach it ([`approach_check`][]); the point is then
    periodic with the orbit's least period. Points that no orbit decides are integrated
    on from their final state, `2 n_record` periods at a time, up to
    `options.max_extension` periods (a point whose samples come no nearer to repeating
    over a round, by [`NEARER`][], is left), until their samples repeat (or, settling onto a
    period, an orbit shot from the new state, after 1, 2, 4, ... rounds and the last,
    passes the same checks).

    **Arguments:** `params` `(B,)`, `samples` `(B, n_record, n_comp)` of the state
    entries `components`, `final_state` `(B, 34)`, `status` `(B,)`, `motion` and `period`
    ([`finish_classes`][]), `results` the analysis's per-point `lyapunov`,
    `max_multiplier`, `bifurcation` and `orbit_state` `(B, 34)` (NaN where no orbit),
    `plan` ([`analysis_plan`][]).

    **Returns:** `motion`, `motion_period`, `approached` (codes into
    [`APPROACH_NAMES`][]), `approach_distance` (NaN where not approached by shooting),
    `extended_periods`, and the updated `lyapunov`, `max_multiplier`, `bifurcation` and
    `orbit_state`, all `(B, ...)`.
    """
    import jax

    from .._orbits import orbits_of_batch, sections_of_batch
    from .._orbits._batch import host_params
    from .._orbits._shooting import Shooting
    cls = options.classify
    samples = np.asarray(samples, float)
    B = len(samples)
    out = {"motion": np.array(motion, np.int8), "motion_period": np.array(period, np.int16),
           "approached": np.zeros(B, np.int8), "approach_distance": np.full(B, np.nan),
           "extended_periods": np.zeros(B, np.int32)}  # fmt: skip
    for k in ("lyapunov", "max_multiplier", "bifurcation", "orbit_state"):
        out[k] = np.array(results[k])
    todo = np.flatnonzero((out["motion"] == NOT_SETTLED) & (np.asarray(status) == 0))
    if not len(todo) or not options.resolve:
        return out
    host = host_params(params, B)
    omega = np.asarray(host.omega, float)
    shooting = Shooting(max_steps=options.newton_steps, chord=options.solver == "chord")
    finals = np.array(final_state, float)
    recs = {int(i): samples[i] for i in todo}  # each point's latest samples
    top = options.max_newton_period

    def batches(rows):
        """`(part, params of part's rows)` in batches of `batch_size` lanes (rows may repeat)."""
        for i in range(0, len(rows), batch_size):
            part = rows[i : i + batch_size]
            yield i, part, jax.tree.map(lambda a: a[part], host)

    def orbit_points(rows, starts):
        """$P^1, \\dots, P^{top}$ of each start (every state entry), `(rows, top, 34)`:
        one compiled program serves every batch."""
        got = []
        for i, part, p in batches(rows):
            s, _, st = sections_of_batch(p, starts[i : i + len(part)], np.arange(len(part)), 0, top, settings,
                                         n_devices, pad=_lanes(len(part), batch_size))  # fmt: skip
            got.append(np.where((st == 0)[:, None, None], s, np.nan))
        return np.concatenate(got)

    def accept(rows, ns, ystar, mu, kind, how):
        """Check the orbits `ystar` (period `ns`) of `rows` (least period first where a
        row repeats); relabel each row at its first orbit that passes. **Returns** the
        rows relabelled."""
        keep = np.isfinite(mu) & (mu < 1) & np.all(np.isfinite(ystar), axis=1)
        rows, ns, ystar, mu, kind = rows[keep], ns[keep], ystar[keep], mu[keep], kind[keep]
        if not len(rows):
            return np.zeros(0, int)
        orbit = orbit_points(rows, ystar)
        passed = set()
        for j, i in enumerate(rows):
            i, n = int(i), int(ns[j])
            if i in passed:
                continue
            tol = 1e3 * shooting.atol * (1 + np.max(np.abs(ystar[j])))
            if not np.max(np.abs(orbit[j, n - 1] - ystar[j])) <= tol:  # the orbit closes (NaN fails)
                continue
            ok, d, dist = approach_check(recs[i], orbit[j], n, components, cls)
            if not ok:
                continue
            out["motion"][i], out["motion_period"][i] = PERIODIC, d
            out["approached"][i], out["approach_distance"][i] = how, dist
            out["orbit_state"][i] = ystar[j]
            out["max_multiplier"][i], out["bifurcation"][i] = mu[j], kind[j]
            out["lyapunov"][i] = np.log(mu[j]) * omega[i] / (2 * np.pi * n)
            passed.add(i)
        return np.asarray(sorted(passed), int)

    def shoot(cands, how):
        """Shooting from the latest final states for each row's candidate periods
        (`cands`, row to periods), all in the same batches (least period first);
        **returns** the rows relabelled."""
        pairs = sorted((n, i) for i, ns in cands.items() for n in ns)
        if not pairs:
            return np.zeros(0, int)
        ns, rows = (np.asarray(v, int) for v in zip(*pairs))
        got = [[], [], [], []]
        for i, part, p in batches(rows):
            y, ok, mu, kind = orbits_of_batch(p, finals[part], ns[i : i + len(part)], np.arange(len(part)), settings,
                                              n_devices, shooting=shooting, pad=_lanes(len(part), batch_size))
            for g, v in zip(got, (y, ok, np.abs(mu), kind)):
                g.append(v)
        y, ok, mu, kind = (np.concatenate(g) for g in got)
        order = np.lexsort((ns, rows))  # per row, least period first
        return accept(rows[order], ns[order], y[order], np.where(ok, mu, np.nan)[order], kind[order], how)

    # 1. The analysis's own orbits (its plan, shot from the final state).
    own = todo[(np.asarray(plan)[todo] > 0) & np.isfinite(out["orbit_state"][todo, 0])]
    done = accept(own, np.asarray(plan)[own], out["orbit_state"][own], out["max_multiplier"][own],
                  out["bifurcation"][own], BY_SHOOTING)  # fmt: skip
    rest = todo[~np.isin(todo, done)]
    # 2. Shooting for the other periods each point may be approaching.
    tried = {int(i): {int(plan[i])} for i in rest}
    cands = {int(i): [n for n in candidate_periods(recs[int(i)], top, attractor_size(recs[int(i)]))
                      if n not in tried[int(i)]] for i in rest}  # fmt: skip
    rest = rest[~np.isin(rest, shoot(cands, BY_SHOOTING))]
    # 3. A longer integration: until the samples repeat, or they settle onto a period
    # whose orbit, shot from the new state, passes the same checks.
    n_record = samples.shape[1]
    extended = 0
    # A point whose samples come no nearer to repeating over a round is not integrated
    # on (a torus or a slow drift: more periods would not decide it).
    gap = end_lag_error(np.asarray([recs[int(i)] for i in rest]).reshape((-1,) + samples.shape[1:]),
                        cls.max_period)  # fmt: skip
    while len(rest) and extended + 2 * n_record <= options.max_extension:
        extended += 2 * n_record
        new = np.zeros((len(rest), n_record, samples.shape[2]))
        stat = np.zeros(len(rest), np.int32)
        for i, part, p in batches(rest):
            s, f, st = sections_of_batch(p, finals[part], np.arange(len(part)), n_record, n_record, settings,
                                         n_devices, pad=_lanes(len(part), batch_size))  # fmt: skip
            new[i : i + len(part)], finals[part], stat[i : i + len(part)] = s[:, :, list(components)], f, st
        for j, i in enumerate(rest):
            recs[int(i)] = new[j]
        out["extended_periods"][rest] = extended
        per = _sample_periods(new, cls)
        per[stat != 0] = 0
        repeat = per[:, 0] > 0
        out["motion"][rest[repeat]] = PERIODIC
        out["motion_period"][rest[repeat]] = per[repeat, 0]
        out["approached"][rest[repeat]] = BY_INTEGRATION
        new_gap = end_lag_error(new, cls.max_period)
        closer = new_gap < NEARER * gap
        keep = (stat == 0) & ~repeat
        rest, per, gap, closer = rest[keep], per[keep], new_gap[keep], closer[keep]
        rounds = extended // (2 * n_record)
        left = closer
        # shooting again after 1, 2, 4, 8, ... rounds and the last (each costs a batch)
        if not rounds & (rounds - 1) or extended + 2 * n_record > options.max_extension:
            settling = (per[:, 1] > 0) & (per[:, 1] <= top)
            done = shoot({int(i): [int(n)] for i, n in zip(rest[settling], per[settling, 1])}, BY_INTEGRATION)
            left = left & ~np.isin(rest, done)
        rest, gap = rest[left], gap[left]
    return out
