"""Maps over two parameters: distinct Poincaré points on a grid or at samples, motion classes."""

from __future__ import annotations

import numpy as np

from ._edges import draw_edge
from ._labels import CLASS_COLOURS, class_groups, param_label
from ._mpl import matplotlib, plt


def map_figure(xv, yv, counts, *, xname: str, yname: str, max_count: int, title: str = ""):
    """A 2-D stability map: the number of distinct Poincare points on a grid.

    1 is period-1 motion, k period-k; `max_count` (every sample distinct) marks
    quasi-periodic or chaotic motion; 0 a failed point.
    """
    counts = np.asarray(counts)
    fig, ax = plt.subplots(figsize=(10, 7), constrained_layout=True)
    bounds = [0, 1, 2, 3, 5, 9, 17, max(33, max_count), max_count + 1]
    bounds = sorted(set(b for b in bounds if b <= max_count + 1))
    cmap = plt.get_cmap("viridis", len(bounds) - 1)
    norm = matplotlib.colors.BoundaryNorm(bounds, cmap.N)
    mesh = ax.pcolormesh(xv, yv, counts.T, cmap=cmap, norm=norm, shading="nearest")
    cb = fig.colorbar(mesh, ax=ax, label="distinct Poincaré points (1 = period-1)")
    cb.set_ticks([(a + b) / 2 for a, b in zip(bounds[:-1], bounds[1:])])
    cb.set_ticklabels([f"{a}" if b - a == 1 else f"{a}-{b - 1}" for a, b in zip(bounds[:-1], bounds[1:])])
    ax.set(xlabel=param_label(xname), ylabel=param_label(yname), title=title or "Stability map")
    return fig

def sample_map_figure(xv, yv, counts, *, xname: str, yname: str, title: str = ""):
    """Space-filling samples of two parameters, coloured by distinct Poincaré points."""
    fig, ax = plt.subplots(figsize=(10, 7), constrained_layout=True)
    sc = ax.scatter(xv, yv, c=np.log2(np.maximum(counts, 1)), s=12, cmap="viridis")
    fig.colorbar(sc, ax=ax, label="log2(distinct Poincaré points)")
    ax.set(xlabel=param_label(xname), ylabel=param_label(yname), title=title or "Sampled stability map")
    return fig

def class_map_figure(xv, yv, motion, period, *, xname: str, yname: str, title: str = "", boundaries=()):
    """A 2-D map of motion classes (from `gearjax analyse`), with a legend; each of
    `boundaries` (a [`gearjax.Boundary`][] or [`gearjax.BifurcationCurve`][] in the same two
    parameters, either order) is drawn over it."""
    groups = class_groups(motion, period)
    present = [lab for lab in CLASS_COLOURS if (groups == lab).any()]
    code = np.zeros(groups.shape, int)
    for k, lab in enumerate(present):
        code[groups == lab] = k
    cmap = matplotlib.colors.ListedColormap([CLASS_COLOURS[lab] for lab in present])
    norm = matplotlib.colors.BoundaryNorm(np.arange(len(present) + 1) - 0.5, cmap.N)
    fig, ax = plt.subplots(figsize=(10, 7), constrained_layout=True)
    ax.pcolormesh(xv, yv, code.T, cmap=cmap, norm=norm, shading="nearest")
    handles = [matplotlib.patches.Patch(color=CLASS_COLOURS[lab], label=f"{lab} ({int((groups == lab).sum())})")
               for lab in present]  # fmt: skip
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), title="motion (points)")
    ax.set(xlabel=param_label(xname), ylabel=param_label(yname), title=title or "Map of motion classes")
    for b in boundaries:
        draw_edge(ax, b, (xname, yname))
    if boundaries:
        ax.legend(handles=handles + ax.get_legend_handles_labels()[0], loc="upper left", bbox_to_anchor=(1.01, 1.0),
                  title="motion (points)")  # fmt: skip
    return fig
