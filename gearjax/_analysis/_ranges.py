"""Stable ranges and located bifurcations of a 1-D sweep: [`Transition`][],
[`StableRange`][], [`locate_transitions`][], [`stable_ranges`][]."""

from __future__ import annotations

import functools
import math
import warnings

import equinox as eqx
import numpy as np

from .._compat import Into, renamed
from .._options import Execution, check_option
from .._results import Result
from ._classify import MOTION_NAMES, NOT_SETTLED, PERIODIC, motion_label


class Transition(eqx.Module):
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
    - `flank`: of a contact-regime boundary ([`locate_grazings`][], kind `"grazing"`,
      `left` and `right` the contact regimes): `"drive"` where the orbit's least mesh
      deflection reaches $B$, `"back"` where it reaches $-B$; `""` for the others.
    """

    value: float
    resolution: float
    left: str
    right: str
    kind: str
    multiplier: complex
    flank: str = ""


_NAN = complex("nan")


class StableRange(Result):
    """An interval `(lo, hi)` of one parameter on which the motion is of one class (for
    a periodic class, with its orbit stable), and what happens at each end.

    Made two ways, one result: from an analysed 1-D sweep ([`stable_ranges`][],
    [`gearjax.ranges`][]), each end located between two grid points; and by gradient from
    one stable point ([`gearjax.stable_range`][]), each end to `tol`.

    **Fields:**

    - `lo`, `hi`: the ends (the last stable point found, within `tol` of the boundary,
      or the bound / the sweep's end); `name`: the parameter.
    - `label`: the motion class on the interval (`"period-1"`, ...); `period`: the
      orbit's period (searches).
    - `lo_kind`, `hi_kind`: what happens at each end: `"fold"`, `"period-doubling"`,
      `"Neimark-Sacker"` (the critical multiplier's type, `gearjax.BIFURCATION_NAMES`),
      `"bound"` (stable up to the bound, or the sweep's end), `"orbit lost"` (Newton
      lost the orbit with no multiplier near the unit circle), or for sweeps the
      [`Transition`][] kinds (`"attractor change"`, `"class change"`).
    - `lo_multiplier`, `hi_multiplier`: the critical multiplier at each end (NaN where
      none was located).
    - Sweeps: `n_points`, the grid points inside; `lo_end`, `hi_end`, the located
      [`Transition`][]s (None at the sweep's ends).
    - Searches: `value`, the given point; `tol`, the resolution; `evaluations`, orbit
      solves (each with the margin's derivative); `integrations`, mesh periods
      integrated (one integration of the map with its tangents counting one, the
      starting transient included); `lo_state`, `hi_state`, the orbit's state at
      $\\tau = 0$ at each end; `settings`, the integration (and its model).
    """

    lo: float
    hi: float
    label: str = "period-1"
    n_points: int | None = None
    lo_end: Transition | None = None
    hi_end: Transition | None = None
    name: str | None = None
    lo_kind: str = "bound"
    hi_kind: str = "bound"
    lo_multiplier: complex = _NAN
    hi_multiplier: complex = _NAN
    value: float | None = None
    period: int | None = None
    tol: float | None = None
    evaluations: int = 0
    integrations: int = 0
    lo_state: np.ndarray | None = eqx.field(repr=False, default=None)
    hi_state: np.ndarray | None = eqx.field(repr=False, default=None)
    settings: object = eqx.field(static=True, default=None)

    @classmethod
    def of_sweep(cls, lo: float, hi: float, label: str, n_points: int, lo_end, hi_end, name=None, settings=None):
        """The range of a sweep between the located transitions `lo_end`, `hi_end`."""

        def kind(t):
            return ("bound", _NAN) if t is None else (t.kind, t.multiplier)

        (lk, lm), (hk, hm) = kind(lo_end), kind(hi_end)
        return cls(lo=float(lo), hi=float(hi), label=label, n_points=int(n_points), lo_end=lo_end, hi_end=hi_end,
                   name=name, lo_kind=lk, hi_kind=hk, lo_multiplier=lm, hi_multiplier=hm,
                   settings=settings)  # fmt: skip

    def grid_integrations(self, n_transient: int = 300, n_record: int = 100) -> int:
        """Mesh periods a grid sweep at spacing `tol` over `(lo, hi)` would integrate
        (`n_transient + n_record` per point), for comparison with a search's."""
        return int(math.ceil((self.hi - self.lo) / self.tol) + 1) * (n_transient + n_record)

    def describe(self) -> str:
        def end(x, kind, mu):
            if kind in ("bound", "orbit lost") or mu != mu:
                return f"{x:.7f} ({kind})"
            return f"{x:.7f} ({kind}, critical multiplier {mu:.4f}, |mu| {abs(mu):.6f})"

        lo = end(self.lo, self.lo_kind, self.lo_multiplier)
        hi = end(self.hi, self.hi_kind, self.hi_multiplier)
        name = self.name or "the parameter"
        if self.value is None:  # a sweep's range
            return f"{self.label} for {name} in [{lo}, {hi}] ({self.n_points} points of the sweep)"
        return (f"period-{self.period} orbit stable for {name} in [{lo}, {hi}] around {name} = "
                f"{self.value:g}, to {self.tol:g}; {self.evaluations} orbit solves, {self.integrations} period "
                f"integrations (a grid at that spacing: {self.grid_integrations():.2e})")  # fmt: skip


def point_labels(motion, period, max_multiplier=None) -> list[str]:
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


def _point_analysis(analysis):
    """`(motion, period, max_multiplier)` of an [`AnalysisResult`][] (or a mapping with
    its keys `motion`, `motion_period`, `max_multiplier`), checked."""
    try:
        out = tuple(np.asarray(analysis[k]) for k in ("motion", "motion_period", "max_multiplier"))
    except (KeyError, TypeError, IndexError):
        raise TypeError("analysis must be an AnalysisResult (or a mapping with 'motion', 'motion_period' and "
                        f"'max_multiplier'), got {type(analysis).__name__}") from None  # fmt: skip
    if not out[0].shape == out[1].shape == out[2].shape or out[0].ndim != 1:
        raise ValueError(f"the analysis must hold one value per point of a 1-D sweep, got shapes "
                         f"{[a.shape for a in out]}")  # fmt: skip
    return out


def _old_arrays(fn):
    """The form of 0.1, `f(params, name, values, motion, period, max_multiplier,
    final_state, ...)`, kept for one release with a `DeprecationWarning`."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        if len(args) == 7:
            params, name, values, motion, period, mu, final_state = args
            warnings.warn(f"{fn.__name__}(params, name, values, motion, period, max_multiplier, final_state) is now "
                          f"{fn.__name__}(params, name, values, analysis, final_state): pass the AnalysisResult; "
                          "the old form will be removed in the next release (docs/vocabulary.md)",
                          DeprecationWarning, stacklevel=2)  # fmt: skip
            args = (params, name, values, dict(motion=motion, motion_period=period, max_multiplier=mu), final_state)
        return fn(*args, **kwargs)

    return wrapper


_MOVED = {"batch_size": Into("execution", "chunk_size", Execution),
          "n_devices": Into("execution", "devices", Execution),
          **{k: Into("execution", k, Execution) for k in ("chunk_size", "devices")}}  # fmt: skip


@renamed("locate_transitions", **_MOVED)
@_old_arrays
def locate_transitions(params, name: str, values, analysis, final_state, *, settings, tol: float = 1e-6,
                       refine: bool = True, execution: Execution = Execution()) -> list[Transition]:
    """Every change of motion along a 1-D sweep, located.

    Where one side of a grid cell is a stable periodic orbit (both sides: the one of lower
    period), its orbit is continued into the cell and the parameter at which its largest multiplier reaches 1 is found
    to `tol` by multisection ([`gearjax._orbits.locate_crossings`][]: Newton solves
    started from that side's orbit at many values of the cell at once); the critical
    multiplier there names the bifurcation. See [`Transition`][].

    **Arguments:** `params` the sweep's base [`GearParams`][]; `name` the varied
    parameter; `values` its sorted grid; `analysis` the points' [`AnalysisResult`][]
    (of [`analyse_points`][]: `motion`, `motion_period`, `max_multiplier`) and
    `final_state` their final states, as the sweep gives them; `settings` the sweep's
    [`SolverSettings`][]; `execution` an [`Execution`][]: `chunk_size` (lanes per
    compiled batch, default 256) and `devices` (CPU devices each batch is split over,
    default 1) for the Newton batches.
    """
    from .._orbits import locate_crossings

    motion, period, max_multiplier = _point_analysis(analysis)
    chunk_size = check_option(execution, Execution, "execution", "locate_transitions")._chunk(256)
    devices = 1 if execution.devices is None else execution.devices
    values = np.asarray(values, float)
    labels = point_labels(motion, period, max_multiplier)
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
        # Continue the stable orbit into the cell; where both sides are stable orbits of
        # different periods, the lower period's: a period-2n orbit continued towards its
        # period doubling collapses onto the period-n orbit counted twice, which stays
        # stable, so only the period-n orbit's multiplier shows the crossing.
        if all(stable) and int(period[i]) != int(period[i + 1]):
            side = i if int(period[i]) < int(period[i + 1]) else i + 1
        else:
            side = i if stable[0] else i + 1
        far = b if side == i else a
        brackets.append((values[side], far, np.asarray(final_state[side], float), int(period[side])))
        where.append((len(out), labels[i], labels[i + 1]))
        out.append(None)
    found = locate_crossings(params, name, brackets, settings=settings, tol=tol, batch_size=chunk_size,
                             n_devices=devices)
    for (k, left, right), (value, res, kind, mu) in zip(where, found):
        out[k] = Transition(float(value), float(res), left, right, kind, mu)
    return out


@renamed("stable_ranges", **_MOVED)
@_old_arrays
def stable_ranges(params, name: str, values, analysis, final_state, *, settings, motion_class: str = "period-1",
                  tol: float = 1e-6, refine: bool = True, transitions: list[Transition] | None = None,
                  execution: Execution = Execution()) -> list[StableRange]:
    """The intervals of a 1-D sweep where the motion is `motion_class` (for a periodic
    class, with its orbit stable), each end located by [`locate_transitions`][] (its
    arguments; `transitions`, when given, are used instead of locating them).

    **Returns:** a list of [`StableRange`][], in increasing order.
    """
    motion, period, max_multiplier = _point_analysis(analysis)
    values = np.asarray(values, float)
    labels = point_labels(motion, period, max_multiplier)
    if motion_class not in set(labels) | {"period-1"} and not motion_class.startswith("period-") \
            and motion_class not in MOTION_NAMES:
        raise ValueError(f"unknown motion class {motion_class!r}; classes: period-N, {', '.join(MOTION_NAMES[1:])}")
    inside = np.array([lab == motion_class for lab in labels])
    if motion_class.startswith("period-"):
        inside &= np.isfinite(max_multiplier) & (np.asarray(max_multiplier) < 1)
    if transitions is None:
        transitions = locate_transitions(params, name, values, analysis, final_state, settings=settings, tol=tol,
                                         refine=refine, execution=execution)  # fmt: skip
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
        ranges.append(StableRange.of_sweep(lo, hi, motion_class, j - i + 1, lo_end, hi_end, name, settings))
        i = j + 1
    return ranges


def locate_grazings(params, name: str, values, regime, analysis, final_state, *, settings, tol: float = 1e-6,
                    execution: Execution = Execution()) -> list[Transition]:
    """The contact-regime boundaries of a 1-D sweep, located as [`gearjax.continuation`][]
    locates its grazings: wherever neighbouring points differ in contact regime
    (`regime`, the sweep's `contact_regime`: no impact, single-sided, double-sided), the
    stable periodic orbit of one side (the lower regime's where both are) is continued
    into the cell by Newton and the parameter where its least mesh deflection
    ([`gearjax._orbits.least_deflections`][], refined between the RK4 steps) reaches $B$
    (no impact to single-sided: the drive flank) or $-B$ (single- to double-sided: the
    back flank) is found to `tol` by multisection, each round the Newton solves and the
    deflections of many values of every cell at once.

    A cell is left out where neither side is a stable periodic orbit (chaos has no
    grazing to locate) or where the continued orbit's least deflection does not reach
    the level in the cell (the regime changed by a jump to a coexisting attractor, which
    [`locate_transitions`][] reports). **Arguments** as [`locate_transitions`][]'s, with
    `regime` the points' contact regimes. **Returns** a list of [`Transition`][]s of kind
    `"grazing"` (`left`, `right` the contact regimes, `flank` the flank), by value.
    """
    from .._integrate import CONTACT_REGIMES, StaticMap
    from .._model import _cast
    from .._orbits import Shooting, least_deflections
    from .._orbits._crossings import continued_orbits

    motion, period, max_multiplier = _point_analysis(analysis)
    regime = np.asarray(regime)
    values = np.asarray(values, float)
    chunk_size = check_option(execution, Execution, "execution", "locate_grazings")._chunk(256)
    devices = 1 if execution.devices is None else execution.devices
    labels = point_labels(motion, period, max_multiplier)
    stable = np.array([lab.startswith("period-") for lab in labels]) & np.isfinite(max_multiplier) \
        & (np.asarray(max_multiplier) < 1)  # fmt: skip
    brackets = []  # (side value, far value, y0, period, level, flank, left, right)
    B = float(np.asarray(params.B))
    for i in range(len(values) - 1):
        r0, r1 = int(regime[i]), int(regime[i + 1])
        if r0 < 0 or r1 < 0 or r0 == r1 or abs(r0 - r1) != 1:
            continue
        sides = [j for j in (i, i + 1) if stable[j]]
        if not sides:
            continue
        side = min(sides, key=lambda j: regime[j])
        far = i + 1 if side == i else i
        low = min(r0, r1)  # 0 -> 1: the drive flank at B; 1 -> 2: the back flank at -B
        level, flank = (B, "drive") if low == 0 else (-B, "back")
        brackets.append((values[side], values[far], np.asarray(final_state[side], float), int(period[side]), level,
                         flank, CONTACT_REGIMES[r0], CONTACT_REGIMES[r1]))  # fmt: skip
    if not brackets:
        return []
    n_steps = int(np.max(np.asarray(settings.steps(np.asarray([min(b[0], b[1]) for b in brackets])))))
    maps = {per: StaticMap.of(settings, per, n_steps) for per in {b[3] for b in brackets}}
    shooting = Shooting(max_steps=8)

    def phi(vals, owners):
        """The least deflection minus the level at `vals`, the orbit of bracket `owners[i]`
        continued there (NaN where Newton does not find it)."""
        vals = np.asarray(vals, float)
        y0 = np.stack([brackets[o][2] for o in owners])
        per = np.array([brackets[o][3] for o in owners])
        y, ok, _ = continued_orbits(params, name, vals, y0, per, settings=settings, shooting=shooting,
                                    batch_size=chunk_size, n_devices=devices)  # fmt: skip
        out = np.full(len(vals), np.nan)
        dtype = settings.jnp_dtype
        for p_, fn in maps.items():
            sel = np.flatnonzero((per == p_) & ok)
            if len(sel):
                size = max(16, 1 << (len(sel) - 1).bit_length())  # padded: few shapes to compile
                pad = np.concatenate([sel, np.repeat(sel[-1:], size - len(sel))])
                least = least_deflections(_cast(params, dtype), name, np.asarray(vals[pad], dtype),
                                          np.asarray(y[pad], dtype), fn)
                out[sel] = np.asarray(least)[: len(sel)]
        levels = np.array([brackets[o][4] for o in owners])
        return out - levels

    n = len(brackets)
    lo = np.array([b[0] for b in brackets])
    hi = np.array([b[1] for b in brackets])
    f_lo = phi(lo, range(n))
    f_hi = phi(hi, range(n))
    f_at_lo = f_lo.copy()  # the test function at the moving `lo`
    active = np.isfinite(f_lo) & (np.isnan(f_hi) | (f_lo * f_hi < 0))
    while np.any(active & (np.abs(hi - lo) > tol)):
        act = np.flatnonzero(active & (np.abs(hi - lo) > tol))
        k = max(chunk_size // len(act), 1)
        frac = np.arange(1, k + 1) / (k + 1)
        vals = (lo[act, None] + (hi - lo)[act, None] * frac[None]).ravel()
        f = phi(vals, np.repeat(act, k)).reshape(len(act), k)
        vals = vals.reshape(len(act), k)
        for j, b in enumerate(act):
            # The first value, from the orbit's side, where it is lost or past the level.
            past = ~np.isfinite(f[j]) | (np.sign(f[j]) != np.sign(f_lo[b]))
            first = int(np.argmax(past)) if past.any() else k
            if first > 0:
                lo[b], f_at_lo[b] = vals[j, first - 1], f[j, first - 1]
            if first < k:
                hi[b] = vals[j, first]
                f_hi[b] = f[j, first]
    out = []
    for b in np.flatnonzero(active):
        if not np.isfinite(f_hi[b]):  # the orbit was lost before its deflection reached the level
            continue
        _, _, _, _, _, flank, left, right = brackets[b]
        # Linear interpolation of the test function inside the last cell.
        t = f_at_lo[b] / (f_at_lo[b] - f_hi[b])
        value = float(lo[b] + t * (hi[b] - lo[b]))
        out.append(Transition(value, float(0.5 * abs(hi[b] - lo[b])), left, right, "grazing", complex("nan"), flank))
    return sorted(out, key=lambda t: t.value)
