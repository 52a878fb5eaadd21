"""Attractors continued across a parameter: seeded from the previous value's attractors,
grouped as [`attractors`][] groups them, and matched from value to value
([`attractor_continuation`][])."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping

import numpy as np

from .._integrate import SolverSettings
from .._model import N_STATE, GearParams, check_continuous
from .._options import Execution, check_option
from .._orbits import check_count, check_params, check_settings
from .._results import Result
from ._attractors import FAILED_LABEL, _ics_bounds, _set_distance, attractors, sample_ics
from ._classify import motion_label

ATTRACTOR_EVENTS: tuple[str, ...] = ("birth", "death", "merger")
"""The kinds of an [`AttractorEvent`][]: an attractor first found, one no longer found,
one whose trajectories now end on another."""


@dataclasses.dataclass(frozen=True)
class AttractorEvent:
    """A change in the set of attractors between two consecutive values of an
    [`AttractorContinuation`][].

    - `kind`: `"birth"` (attractor `id` is first found at `value`), `"death"` (it was at
      the value before `value`, and neither its seed nor any start reaches it at
      `value`) or `"merger"` (its seed, the state it ended on, lands at `value` on the
      attractor `into`, which goes on: the two basins have joined, as where an orbit
      dies at a fold and its trajectories fall onto the other branch).
    - `id`, `value`; `into`: the attractor it merged into (-1 for the others).
    """

    kind: str
    id: int
    value: float
    into: int = -1

    def describe(self) -> str:
        tail = f" into attractor {self.into}" if self.kind == "merger" else ""
        return f"{self.kind} of attractor {self.id} at {self.value:.6g}{tail}"


class AttractorContinuation(Result):
    """Attractors followed across the values of one parameter ([`attractor_continuation`][]).

    **Fields** (`m` values, `k` attractor ids; an id keeps its number, and its colour in
    the figure, along the parameter):

    - `name`, `values` `(m,)`.
    - `fractions` `(m, k)`: the fraction of the fresh starts (not the seeds) on each
      attractor, NaN where the attractor does not exist (0 where only its seed reached
      it); `errors` `(m, k)`: the binomial standard error; `failed_fraction` `(m,)`.
    - `motion`, `period`, `regime` `(m, k)` (indices into `gearjax.MOTION_NAMES`,
      periods, `gearjax.CONTACT_REGIMES`; -1 where absent), `dynamic_factor` `(m, k)`
      (NaN where absent): each attractor's analysis, as [`Attractors`][].
    - `states` `(m, k, 34)`: a state on each attractor (NaN where absent); `poincare`
      `(m, k, n_record, n_comp)`: its Poincare set (`components`, as [`Attractors`][]).
    - `distance` `(m, k)`: the set distance from each attractor to the one it continues
      at the value before (NaN at its birth and where absent).
    - `events`: the [`AttractorEvent`][]s, in order of value.
    - `n_starts`, `n_transient`, `n_record`, `components`, `tol`, `set_tol`,
      `match_tol`, `params`, `settings`, `seconds`.
    """

    name: str
    values: np.ndarray
    fractions: np.ndarray
    errors: np.ndarray
    failed_fraction: np.ndarray
    motion: np.ndarray
    period: np.ndarray
    regime: np.ndarray
    dynamic_factor: np.ndarray
    states: np.ndarray
    poincare: np.ndarray
    distance: np.ndarray
    events: tuple[AttractorEvent, ...]
    n_starts: int = 0
    n_transient: int = 0
    n_record: int = 0
    components: tuple[int, ...] = ()
    tol: float = 1e-3
    set_tol: float = 3.0
    match_tol: float = math.inf
    params: GearParams | None = None
    settings: SolverSettings | None = None
    seconds: float = float("nan")

    @property
    def n_ids(self) -> int:
        return int(np.asarray(self.fractions).shape[1])

    def exists(self) -> np.ndarray:
        """`(m, k)`: where each attractor exists."""
        return np.isfinite(np.asarray(self.fractions))

    def names(self) -> np.ndarray:
        """`(m, k)`: each attractor's class at each value (`"period-2"`, `"chaotic"`, ...),
        `""` where it does not exist."""
        ex = self.exists()
        m, k = ex.shape
        return np.array([[motion_label(int(self.motion[i, j]), int(self.period[i, j])) if ex[i, j] else ""
                          for j in range(k)] for i in range(m)], dtype=object).reshape(m, k)  # fmt: skip

    def describe(self) -> str:
        from .._integrate import CONTACT_REGIMES

        v = np.asarray(self.values)
        ex = self.exists()
        names = self.names()
        lines = [f"{self.n_ids} attractor(s) followed over {self.name} in [{v.min():.6g}, {v.max():.6g}] "
                 f"({len(v)} values, {self.n_starts} starts each):"]  # fmt: skip
        for j in range(self.n_ids):
            at = np.where(ex[:, j])[0]
            i0, i1 = int(at[0]), int(at[-1])
            kinds = sorted({names[i, j] for i in at})
            regimes = sorted({CONTACT_REGIMES[int(self.regime[i, j])] for i in at if self.regime[i, j] >= 0})
            lines.append(f"  {j}: {self.name} {v[i0]:.6g} .. {v[i1]:.6g} ({len(at)} values), {', '.join(kinds)}; "
                         f"{', '.join(regimes)}; fraction {np.nanmin(self.fractions[at, j]):.3f} .. "
                         f"{np.nanmax(self.fractions[at, j]):.3f}")  # fmt: skip
        lines += [f"  {e.describe()}" for e in self.events]
        lines.append(f"{self.seconds:.1f} s (model {self.model})")
        return "\n".join(lines)


class _Value:
    """One value's attractors: those of the fresh starts ([`attractors`][]), then those only
    the seeds reached (fraction 0); fields as [`Attractors`][]'s, as arrays to append to."""

    def __init__(self, att, n_starts):
        self.components = att.components
        self.n_starts = n_starts
        self.failed_fraction = float(att.failed_fraction)
        self.fractions = list(np.asarray(att.fractions, float))
        self.motion, self.period = list(att.motion), list(att.period)
        self.regime, self.dynamic_factor = list(att.regime), list(att.dynamic_factor)
        self.states, self.poincare = list(att.states), list(att.poincare)

    @classmethod
    def of(cls, att, n_starts):
        return cls(att, n_starts)

    def __len__(self) -> int:
        return len(self.fractions)

    def join(self, s, *, tol, set_tol) -> np.ndarray:
        """The attractor each seed of `s` (the [`Attractors`][] of the seeds alone) is on:
        a fresh one where its group's Poincare set matches one by `attractors`' rule (the
        representatives grouped together), else a new one appended (fraction 0)."""
        from ._attractors import label_trajectories

        k, m = len(self), len(s)
        if m == 0:
            return np.full(len(s.labels), FAILED_LABEL)
        samples = np.concatenate([np.asarray(self.poincare).reshape(k, *s.poincare.shape[1:]), s.poincare])
        labels, _, _, _ = label_trajectories(samples, np.zeros(k + m, int), tol=tol, set_tol=set_tol,
                                             components=self.components)  # fmt: skip
        where = {}
        for g in range(m):
            same = [j for j in range(k) if labels[j] >= 0 and labels[j] == labels[k + g]]
            if same:
                where[g] = same[0]
            else:  # reached by a seed alone
                where[g] = len(self)
                self.fractions.append(0.0)
                self.motion.append(s.motion[g])
                self.period.append(s.period[g])
                self.regime.append(s.regime[g])
                self.dynamic_factor.append(s.dynamic_factor[g])
                self.states.append(s.states[g])
                self.poincare.append(s.poincare[g])
        return np.array([where[int(g)] if g >= 0 else FAILED_LABEL for g in s.labels])


def _xy(p: np.ndarray, components) -> np.ndarray:
    """A Poincare set's points in the plane (X, X') of the recorded components."""
    comps = list(components)
    return np.asarray(p)[:, [comps.index(0), comps.index(17)]]


def attractor_continuation(
    params: GearParams,
    name: str,
    values,
    *,
    n_starts: int = 200,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    n_transient: int = 300,
    n_record: int = 64,
    settings: SolverSettings | None = None,
    seed: int = 0,
    tol: float = 1e-3,
    set_tol: float = 3.0,
    match_tol: float = math.inf,
    execution: Execution = Execution(),
) -> AttractorContinuation:
    """The attractors of `params` followed across the `values` of the parameter `name`,
    with their basin fractions, as Attractors.jl's global continuation does it
    (seed, continue, match).

    At each value, in the order given: [`attractors`][] of the point from the same
    `n_starts` Sobol starts in `bounds` plus one seed per attractor of the value before
    (the state it ended on), grouped by their Poincare sets as `attractors` groups them.
    Each attractor is then matched to one of the value before: first the one whose seed
    reached it, then by the median Hausdorff distance of their Poincare sets in the plane
    $(X, X')$, closest pairs first, a pair farther than `match_tol` not matched. An
    attractor matched keeps its id; one not matched is a birth (a new id); an id of the
    value before not matched is a merger where its seed reached an attractor that goes on
    under another id, else a death ([`AttractorEvent`][]). The fractions are of the fresh
    starts only, so they are those of `attractors` at that value.

    **Arguments:**

    - `params`: the point (scalar leaves); `name`: the parameter (a scalar, continuous
      field); `values`: its values, in the order followed (at least 2, finite).
    - `n_starts`, `bounds`, `n_transient`, `n_record`, `settings`, `seed`, `tol`,
      `set_tol`, `execution`: as [`attractors`][], at every value.
    - `match_tol`: the largest set distance (in units of the state) at which two
      attractors at consecutive values may be the same (default no limit: the closest
      pairs are matched).

    **Returns:** an [`AttractorContinuation`][].
    """
    t0 = time.perf_counter()
    check_params(params)
    if params.batch_shape != ():
        raise ValueError(f"attractor_continuation takes one parameter point (scalar leaves); params has batch shape "
                         f"{params.batch_shape}")  # fmt: skip
    check_continuous(name)
    try:
        vals = np.asarray(values, float).ravel()
    except (TypeError, ValueError):
        raise ValueError(f"values must be numbers, got {values!r}") from None
    if len(vals) < 2 or not np.all(np.isfinite(vals)):
        raise ValueError(f"values must be at least two finite numbers, got {values!r}")
    for v in (vals.min(), vals.max()):
        params.replace(**{name: float(v)})  # an invalid value of the parameter raises here
    n_starts = check_count("n_starts", n_starts, 1)
    n_transient = check_count("n_transient", n_transient, 0)
    n_record = check_count("n_record", n_record, 2)
    settings = check_settings(settings)
    check_option(execution, Execution, "execution", "attractor_continuation")
    if not (isinstance(match_tol, int | float) and match_tol > 0):
        raise ValueError(f"match_tol must be a positive number (or inf), got {match_tol!r}")
    _ics_bounds(params, bounds)
    rows = []  # per value: {id: (Attractors index)}, the Attractors
    events: list[AttractorEvent] = []
    next_id = 0
    prev = None  # (Attractors, ids)
    kw = dict(n_transient=n_transient, n_record=n_record, settings=settings, tol=tol, set_tol=set_tol,
              execution=execution)  # fmt: skip
    for v in vals:
        q = params.replace(**{name: float(v)})
        fresh = sample_ics(q, n_starts, bounds, seed)
        # The fresh starts alone, as `attractors` groups them (so the fractions are its own),
        # and the seeds apart: each seed then joins the fresh group its set matches, or is an
        # attractor that no fresh start reached (fraction 0).
        a = _Value.of(attractors(q, y0=fresh, **kw), n_starts)
        landed = np.zeros(0, int)
        if prev is not None:
            s = attractors(q, y0=np.asarray(prev[0].states, float), **kw)
            landed = a.join(s, tol=tol, set_tol=set_tol)
        k = len(a)
        ids = [-1] * k
        dist = [float("nan")] * k
        if prev is None:
            for j in range(k):
                ids[j], next_id = next_id, next_id + 1
        else:
            pa, pids = prev
            pairs = []
            for i in range(len(pa)):
                for j in range(k):
                    d = _set_distance(_xy(pa.poincare[i], pa.components), _xy(a.poincare[j], a.components))
                    if d <= match_tol or landed[i] == j:
                        pairs.append((0 if landed[i] == j else 1, d, i, j))
            used_i, used_j = set(), set()
            for _, d, i, j in sorted(pairs):
                if i in used_i or j in used_j:
                    continue
                used_i.add(i)
                used_j.add(j)
                ids[j], dist[j] = pids[i], d
            for i in range(len(pa)):
                if i in used_i:
                    continue
                j = int(landed[i])
                if j >= 0 and j in used_j:
                    events.append(AttractorEvent("merger", pids[i], float(v), ids[j]))
                else:
                    events.append(AttractorEvent("death", pids[i], float(v)))
            for j in range(k):
                if ids[j] < 0:
                    ids[j], next_id = next_id, next_id + 1
                    events.append(AttractorEvent("birth", ids[j], float(v)))
        rows.append((a, ids, dist))
        prev = (a, ids)
    return _assemble(name, vals, rows, next_id, tuple(events), params, settings, n_starts, n_transient, n_record,
                     tol, set_tol, match_tol, time.perf_counter() - t0)  # fmt: skip


def _assemble(name, vals, rows, k, events, params, settings, n_starts, n_transient, n_record, tol, set_tol, match_tol,
              seconds) -> AttractorContinuation:
    m = len(vals)
    comps = rows[0][0].components
    frac = np.full((m, k), np.nan)
    err = np.full((m, k), np.nan)
    motion = np.full((m, k), -1, np.int64)
    period = np.full((m, k), -1, np.int64)
    regime = np.full((m, k), -1, np.int8)
    kv = np.full((m, k), np.nan)
    states = np.full((m, k, N_STATE), np.nan)
    poincare = np.full((m, k, n_record, len(comps)), np.nan)
    distance = np.full((m, k), np.nan)
    failed = np.zeros(m)
    for r, (a, ids, dist) in enumerate(rows):
        n = a.n_starts
        failed[r] = a.failed_fraction
        for j, c in enumerate(ids):
            f = float(a.fractions[j])
            frac[r, c], err[r, c] = f, math.sqrt(f * (1 - f) / n)
            motion[r, c], period[r, c] = int(a.motion[j]), int(a.period[j])
            regime[r, c], kv[r, c] = int(a.regime[j]), float(a.dynamic_factor[j])
            states[r, c], poincare[r, c], distance[r, c] = a.states[j], a.poincare[j], dist[j]
    return AttractorContinuation(name=name, values=np.asarray(vals, float), fractions=frac, errors=err,
                                 failed_fraction=failed, motion=motion, period=period, regime=regime,
                                 dynamic_factor=kv, states=states, poincare=poincare, distance=distance,
                                 events=events, n_starts=int(n_starts), n_transient=int(n_transient),
                                 n_record=int(n_record), components=tuple(int(c) for c in comps), tol=float(tol),
                                 set_tol=float(set_tol), match_tol=float(match_tol), params=params, settings=settings,
                                 seconds=float(seconds))  # fmt: skip
