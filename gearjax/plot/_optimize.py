"""The figure of what [`gearjax.optimize`][] did."""

from __future__ import annotations

import numpy as np

from .._model import STATE_LABELS
from ._mpl import plt


def optimize_figure(r, *, title: str = ""):
    """What [`gearjax.optimize`][] did: the objective and the stability margin of every
    start at every iteration (the best design's in bold), and the base point's motion
    beside the best design's (phase portrait with Poincare points, and time history),
    both with the exact backlash."""
    hist = np.asarray(r.history, float)
    fig = plt.figure(figsize=(13, 9), constrained_layout=True)
    grid = fig.add_gridspec(2, 2)
    ax_obj, ax_mar = fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[0, 1])
    ax_ph, ax_t = fig.add_subplot(grid[1, 0]), fig.add_subplot(grid[1, 1])
    it = np.arange(hist.shape[0])
    for j in range(hist.shape[1])[::-1]:
        best = j == 0
        style = dict(color="C0" if best else "0.6", lw=2.0 if best else 0.8, zorder=3 if best else 2)
        ax_obj.plot(it, hist[:, j, 0], **style, label="best design" if best else None)
        ax_mar.plot(it, hist[:, j, 1], **style, label="best design" if best else None)
    lost = int(np.sum(~np.isfinite(hist[-1, :, 0])))
    if lost:
        ax_obj.plot([], [], " ", label=f"{lost} start(s) without a converged orbit (not drawn)")
    if np.nanmin(hist[..., 0], initial=np.inf) > 0:
        ax_obj.set_yscale("log")
    ax_mar.axhline(r.min_margin, color="C3", ls="--", lw=1, label=f"required margin {r.min_margin:g}")
    ax_mar.axhline(0, color="0.3", lw=0.6)
    ax_obj.set(xlabel="iteration", ylabel=r.objective_name.replace("_", " "),
               title=f"Objective of {hist.shape[1]} starts (smoothed backlash)")  # fmt: skip
    ax_mar.set(xlabel="iteration", ylabel="stability margin 1 - max|μ|", title="Stability margin")
    for a in (ax_obj, ax_mar):
        a.grid(alpha=0.3)
        a.legend(loc="best", fontsize=8)
    for which, colour in (("before", "0.45"), ("after", "C0")):
        rec = getattr(r, which)
        if rec is None:
            continue
        label = f"{which}: {rec['motion']}, mesh-force RMS {rec['mesh_force_rms']:.4g}"
        ys, ts, pc = np.asarray(rec["ys"]), np.asarray(rec["ts"]), np.asarray(rec["poincare"])
        ax_ph.plot(ys[:, 0], ys[:, 17], "-", color=colour, lw=0.7, label=label)
        ax_ph.plot(pc[:, 0], pc[:, 17], "o", color="C3" if which == "after" else "k", ms=3, zorder=4)
        ax_t.plot(ts - ts[0], ys[:, 0], "-", color=colour, lw=1.0, label=which)
    ax_ph.set(xlabel=STATE_LABELS[0], ylabel=STATE_LABELS[17],
              title="Phase portrait and Poincaré points, eps = 0 (exact backlash)")  # fmt: skip
    ax_t.set(xlabel="τ (from the start of the last periods shown)", ylabel=STATE_LABELS[0], title="Time history")
    for a in (ax_ph, ax_t):
        a.grid(alpha=0.3)
        a.legend(loc="best", fontsize=8)
    design = ", ".join(f"{k} = {v:.4g}{' ' + u if u else ''}" for k, v, u in
                       zip(r.names, r.x[0], r.units or [""] * len(r.names)))  # fmt: skip
    fig.suptitle(title or f"optimize: {design} (margin {r.margin[0]:.3f})")
    return fig
