"""Stable ranges and located bifurcations of a 1-D sweep: [`Transition`][],
[`StableRange`][], [`locate_transitions`][], [`stable_ranges`][]."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._compat import renamed
from ._classify import MOTION_NAMES, NOT_SETTLED, PERIODIC, motion_label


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


@renamed("locate_transitions", batch_size="chunk_size", n_devices="devices")
def locate_transitions(params, name: str, values, motion, period, max_multiplier, final_state, *, settings,
                       tol: float = 1e-6, refine: bool = True, chunk_size: int = 256,
                       devices: int = 1) -> list[Transition]:
    """Every change of motion along a 1-D sweep, located.

    Where one side of a grid cell is a stable periodic orbit (both sides: the one of lower
    period), its orbit is continued into the cell and the parameter at which its largest multiplier reaches 1 is found
    to `tol` by multisection ([`gearjax._orbits.locate_crossings`][]: Newton solves
    started from that side's orbit at many values of the cell at once); the critical
    multiplier there names the bifurcation. See [`Transition`][].

    **Arguments:** `params` the sweep's base [`GearParams`][]; `name` the varied
    parameter; `values` its sorted grid; `motion`, `period`, `max_multiplier`,
    `final_state` per point (as [`analyse_points`][] and the sweep give them);
    `settings` the sweep's [`SolverSettings`][]; `chunk_size` (lanes per compiled
    batch) and `devices` (CPU devices each batch is split over) for the Newton batches.
    """
    from .._orbits import locate_crossings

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


@renamed("stable_ranges", batch_size="chunk_size", n_devices="devices")
def stable_ranges(params, name: str, values, motion, period, max_multiplier, final_state, *, settings,
                  motion_class: str = "period-1", tol: float = 1e-6, refine: bool = True,
                  transitions: list[Transition] | None = None, chunk_size: int = 256,
                  devices: int = 1) -> list[StableRange]:
    """The intervals of a 1-D sweep where the motion is `motion_class` (for a periodic
    class, with its orbit stable), each end located by [`locate_transitions`][].

    **Returns:** a list of [`StableRange`][], in increasing order.
    """
    values = np.asarray(values, float)
    labels = point_labels(motion, period, max_multiplier)
    if motion_class not in set(labels) | {"period-1"} and not motion_class.startswith("period-") \
            and motion_class not in MOTION_NAMES:
        raise ValueError(f"unknown motion class {motion_class!r}; classes: period-N, {', '.join(MOTION_NAMES[1:])}")
    inside = np.array([lab == motion_class for lab in labels])
    if motion_class.startswith("period-"):
        inside &= np.isfinite(max_multiplier) & (np.asarray(max_multiplier) < 1)
    if transitions is None:
        transitions = locate_transitions(params, name, values, motion, period, max_multiplier, final_state,
                                         settings=settings, tol=tol, refine=refine, chunk_size=chunk_size,
                                         devices=devices)  # fmt: skip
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
