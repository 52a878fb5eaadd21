"""The figure of a traced boundary or bifurcation curve, alone or over an analysed 2-D sweep."""

from __future__ import annotations

import numpy as np

from ._edges import draw_boundary, draw_curve
from ._labels import param_label
from ._maps import class_map_figure
from ._mpl import plt
from ._sweep_figure import analysis_first, sweep_of


def boundary_figure(b, *, over: tuple | None = None, title: str = ""):
    """The traced edge of the stable region ([`gearjax.Boundary`][]) in its box; with
    `over = (sweep, analysis)` (an analysed 2-D grid sweep in the same parameters: a
    [`gearjax.SweepResult`][] or `gearjax._io.read_sweep`'s dict, and
    `gearjax.read_analysis`), drawn over that sweep's map of motion classes."""
    names = tuple(b.names)
    cost = f"{b.evaluations} orbit solves, {b.integrations} period integrations"
    title = title or (f"Edge of the stable period-{b.period} region (margin = 0)\n"
                      f"traced: {len(b.points)} points, {cost}")
    if over is not None:
        return _over_map(b, names, over, title)
    fig, ax = plt.subplots(figsize=(9, 7), constrained_layout=True)
    draw_boundary(ax, b, names)
    if b.bounds is not None:
        (x0, x1), (y0, y1) = np.asarray(b.bounds, float)
        ax.set(xlim=(x0, x1), ylim=(y0, y1))
    ax.legend(loc="best")
    ax.grid(alpha=0.3)
    ax.set(xlabel=param_label(names[0]), ylabel=param_label(names[1]), title=title)
    return fig


def curve_figure(c, *, over: tuple | None = None, title: str = ""):
    """A [`gearjax.BifurcationCurve`][] in the plane of its two parameters (solid where it
    bounds stable orbits, dotted elsewhere, its codimension-2 points marked), alone or
    with `over = (sweep, analysis)` over an analysed 2-D sweep's class map, as
    [`boundary_figure`][]."""
    names = tuple(c.names)
    title = title or (f"{c.kind} curve of period-{c.period} orbits ({c.model} model): {len(c)} points, "
                      f"{c.evaluations} corrector solves")  # fmt: skip
    if over is not None:
        return _over_map(c, names, over, title)
    fig, ax = plt.subplots(figsize=(9, 7), constrained_layout=True)
    draw_curve(ax, c, names)
    # the curve's extent (padded), within its bounds
    v = np.asarray(c.values, float)
    lo, hi = v.min(axis=0), v.max(axis=0)
    pad = 0.08 * np.maximum(hi - lo, 1e-9 * (1 + np.abs(hi)))
    box = np.asarray(c.bounds, float)
    lim = [(max(lo[i] - pad[i], box[i, 0]) if np.isfinite(box[i, 0]) else lo[i] - pad[i],
            min(hi[i] + pad[i], box[i, 1]) if np.isfinite(box[i, 1]) else hi[i] + pad[i]) for i in range(2)]
    ax.set(xlim=lim[0], ylim=lim[1])
    ax.legend(loc="best")
    ax.grid(alpha=0.3)
    ax.set(xlabel=param_label(names[0]), ylabel=param_label(names[1]), title=title)
    return fig


def _over_map(b, names, over, title):
    """`b` (a boundary or a curve) over the class map of `over` = (sweep, analysis)."""
    data, analysis = over
    spec = sweep_of(data)[0].spec
    varied = list(spec.names)
    if spec.mode != "grid" or len(varied) != 2 or set(varied) != set(names):
        raise ValueError(f"--over needs a 2-D grid sweep of {names[0]} and {names[1]}, got one of "
                         f"{', '.join(varied)} ({spec.mode})")  # fmt: skip
    if analysis is None or not np.all(analysis["done"]):
        raise ValueError("the sweep under the boundary must be analysed first (gearjax analyse FILE)")
    shape = spec.grid_shape
    first = analysis_first(analysis, ("motion", "motion_period"))
    return class_map_figure(np.asarray(spec.vary[varied[0]]), np.asarray(spec.vary[varied[1]]),
                            first["motion"].reshape(shape), first["motion_period"].reshape(shape),
                            xname=varied[0], yname=varied[1], title=title, boundaries=(b,))  # fmt: skip
