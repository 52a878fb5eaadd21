"""Bifurcation diagrams: Poincaré samples against the varied parameter, plain or by motion class."""

from __future__ import annotations

import numpy as np

from ._labels import CLASS_COLOURS, class_groups, param_label
from ._mpl import plt


def bifurcation_figure(values: np.ndarray, samples: np.ndarray, *, name: str, second_axis: str = "",
                       component_name: str = "X", density: bool | None = None, title: str = "",
                       marks=None, overlay=None, xlabel: str | None = None, ylabel: str | None = None,
                       xscale: float = 1.0, yscale: float = 1.0, label: str | None = None, ax=None):
    """A bifurcation diagram: Poincare samples against the varied parameter (paper Fig. 9).

    `samples` has shape `(points, n_second, n_record)` for one state component. Large
    sweeps are drawn as a density (log-shaded 2-D histogram); small ones as dots.
    With `second_axis == "direction"` (a continuation sweep) the upward and downward
    branches are drawn in two colours; several initial conditions likewise.

    - `marks`: label to value of the varied parameter, drawn as labelled vertical lines
      (the paper's orbit figures on its diagram).
    - `overlay`: a list of `(values, samples, label)`, more runs drawn in the same axes
      in other colours (the paper's Figs. 9/14 and 35/40); dots, not a density.
    - `xscale`, `yscale`, `xlabel`, `ylabel`: draw `xscale * values` and
      `yscale * samples` with these labels (physical units).
    - `ax`: draw into these axes (a panel of a larger figure).
    """
    values = np.asarray(values, dtype=float) * xscale
    samples = np.asarray(samples, dtype=float) * yscale
    n_points, n_second, n_rec = samples.shape
    if density is None:
        density = n_points * n_rec > 50_000 and n_second == 1 and not overlay
    if ax is None:
        fig, ax = plt.subplots(figsize=(11, 6), constrained_layout=True)
    else:
        fig = ax.figure
    if ylabel is None:
        ylabel = "x1 = X (displacement along LOA)" if component_name == "X" else component_name
    if density:
        x = np.repeat(values, n_rec * n_second)
        y = samples.reshape(-1)
        ok = np.isfinite(y)
        nx = min(1200, max(200, n_points))
        h, xe, ye = np.histogram2d(x[ok], y[ok], bins=(nx, 600))
        h = np.ma.masked_equal(h.T, 0)
        mesh = ax.pcolormesh(xe, ye, np.ma.log10(h), cmap="viridis", shading="auto", rasterized=True)
        fig.colorbar(mesh, ax=ax, label="log10(Poincaré samples per bin)")
    else:
        ms = 1.0 if n_points * n_rec * n_second > 5000 else 2.5
        default = [f"initial condition {k}" for k in range(n_second)]
        labels = {"direction": ["upward", "downward"]}.get(second_axis, default)
        if n_second == 1 and label is not None:
            labels = [label]
        for k in range(n_second):
            ax.plot(np.repeat(values, n_rec), samples[:, k].reshape(-1), marker=".", ms=ms,
                    ls="none", alpha=0.6, color=f"C{k}",
                    label=labels[k] if (n_second > 1 or overlay or label) else None, rasterized=True)
        for m, (ov, os_, ol) in enumerate(overlay or ()):
            os_ = np.asarray(os_, dtype=float) * yscale
            ax.plot(np.repeat(np.asarray(ov, float) * xscale, os_[:, 0].size // len(ov)), os_[:, 0].reshape(-1),
                    marker=".", ms=ms, ls="none", alpha=0.5, color=f"C{n_second + m}", label=ol, rasterized=True)
        if n_second > 1 or overlay or label:
            ax.legend(markerscale=10, loc="best")
    failed = ~np.all(np.isfinite(samples.reshape(n_points, -1)), axis=1)
    if failed.any():
        ax.plot(values[failed], np.full(failed.sum(), np.nanmin(samples) if np.isfinite(samples).any() else 0),
                "x", color="red", ms=4, label="failed points")
    for text, v in (marks or {}).items():
        ax.axvline(v * xscale, color="0.3", ls="--", lw=0.8)
        ax.annotate(text, (v * xscale, 1.0), xycoords=("data", "axes fraction"), rotation=90, va="top",
                    ha="right", fontsize=8, color="0.2")
    ax.set(xlabel=xlabel or param_label(name), ylabel=ylabel,
           title=title or f"Bifurcation diagram with respect to {name}")
    ax.grid(alpha=0.3)
    return fig

def classified_bifurcation_figure(values, samples, analysis: dict, *, name: str, component_name: str = "X",
                                  title: str = ""):
    """A bifurcation diagram coloured by motion class, with the largest Lyapunov
    exponent in a panel beneath (from `gearjax analyse`). `samples` is `(points,
    n_record)` for one component; `analysis` has `motion`, `motion_period` and
    `lyapunov` per point."""
    values = np.asarray(values, float)
    samples = np.asarray(samples, float)
    groups = class_groups(analysis["motion"], analysis["motion_period"])
    fig, (ax, lx) = plt.subplots(2, 1, figsize=(11, 8), sharex=True, height_ratios=(3, 1), constrained_layout=True)
    n_rec = samples.shape[1]
    for lab, colour in CLASS_COLOURS.items():
        sel = groups == lab
        if not sel.any():
            continue
        ax.plot(np.repeat(values[sel], n_rec), samples[sel].reshape(-1), ".", ms=1.0, color=colour,
                rasterized=True, label=f"{lab} ({int(sel.sum())})")  # fmt: skip
    ax.legend(markerscale=10, loc="best", fontsize=8, title="motion (points)")
    label = "x1 = X (displacement along LOA)" if component_name == "X" else component_name
    ax.set(ylabel=label, title=title or f"Bifurcation diagram with respect to {name}, by motion class")
    ax.grid(alpha=0.3)
    lam = np.asarray(analysis["lyapunov"], float)
    for lab, colour in CLASS_COLOURS.items():
        sel = (groups == lab) & np.isfinite(lam)
        if sel.any():
            lx.plot(values[sel], lam[sel], ".", ms=2, color=colour)
    lx.axhline(0, color="0.3", lw=0.6)
    lx.set(xlabel=param_label(name), ylabel="λ₁ (per unit τ)", title="Largest Lyapunov exponent")
    lx.grid(alpha=0.3)
    return fig
