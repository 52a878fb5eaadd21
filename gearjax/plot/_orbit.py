"""Figures of one orbit: phase portrait, time history, spectrum, Poincaré points."""

from __future__ import annotations

import numpy as np

from .._model import STATE_LABELS
from ._labels import state_label
from ._mpl import plt


def spectrum(ts, x):
    """One-sided amplitude spectrum of a uniformly sampled signal (mean removed).

    **Returns:** `(freq, amp)`, frequencies in cycles per unit dimensionless time
    scaled by $2\\pi$ (so that they compare with `omega`), and amplitudes.
    """
    ts, x = np.asarray(ts), np.asarray(x)
    dt = ts[1] - ts[0]
    x = x - x.mean()
    window = np.hanning(len(x))
    amp = 2 * np.abs(np.fft.rfft(x * window)) / window.sum()
    freq = 2 * np.pi * np.fft.rfftfreq(len(x), dt)
    return freq, amp

def poincare_clusters(points, tol: float):
    """Group Poincare points closer than `tol` (per component, max norm).

    **Returns:** `(centres, spread)`: one mean point per group, in order of first
    appearance, and the largest distance of a point from its group's centre.
    """
    pts = np.asarray(points, dtype=float)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    groups: list[list[np.ndarray]] = []
    for row in pts:
        for g in groups:
            if np.all(np.abs(row - g[0]) <= tol):
                g.append(row)
                break
        else:
            groups.append([row])
    centres = np.array([np.mean(g, axis=0) for g in groups]) if groups else np.zeros((0, pts.shape[1]))
    spread = max((float(np.max(np.abs(np.asarray(g) - c))) for g, c in zip(groups, centres)), default=0.0)
    return centres, spread

def orbit_figure(ts, ys, poincare, *, omega: float, title: str = "", component: int = 0,
                 shown_periods: int | None = None, accuracy: float = 1e-6, resolution: float = 1e-3,
                 scale: float = 1.0, unit: str = "", params=None, mesh=None, model: str = "full"):
    """Phase portrait, Poincare map, time history and spectrum of one orbit.

    The layout of the paper's Figs. 10-13, with the spectrum added. `component` picks
    the displacement (default `X`); its velocity is `component + 17`.

    - `shown_periods`: the time history shows only the last this many mesh periods, as
      the paper's figures do (default: all).
    - `accuracy`, `resolution`: the Poincare points are grouped at `resolution` times
      the orbit's range (never finer than `accuracy`, the solver's, 1e-6 for the
      default settings); when they fall into at most 32 groups (a period-k orbit,
      settled or converging), each group is drawn as one point and the largest spread
      is written on the map, instead of a cloud of rounding on offset axes.
    - `scale`, `unit`: displacements are drawn as `scale * value` (e.g. mm); velocities
      stay dimensionless.
    - `params`: the orbit's [`gearjax.GearParams`][]: the time history is then of the mesh
      deflection $\\lambda$, with $\\pm B$ marked (contact lost between them, back-side
      contact below $-B$).
    - `mesh`: its [`gearjax.MeshMeasures`][] (`Orbit.mesh_measures()`): the contact regime
      and the dynamic factor go into the title.
    - `model`: the model that made the orbit (`orbit.model`), whose $\\lambda$ is drawn
      (the paper's sign with `"paper-sign"`; [`gearjax.mesh_deflection`][]).
    """
    ts, ys, poincare = map(np.asarray, (ts, ys, poincare))
    i, j = component, component + 17
    xl = state_label(i) + (f" [{unit}]" if unit else "")
    fig, axes = plt.subplots(2, 2, figsize=(11, 8.5), constrained_layout=True)
    ax = axes[0, 0]
    ax.plot(scale * ys[:, i], ys[:, j], lw=0.6, color="C0")
    ax.set(xlabel=xl, ylabel=state_label(j), title="Phase portrait")
    ax = axes[0, 1]
    pts = poincare[:, [i, j]]
    # Group at the figure's resolution (1e-3 of the orbit's range), never finer than the
    # solver's accuracy: a settled period-k orbit is k points, whatever its rounding.
    extent = np.ptp(ys[:, [i, j]], axis=0) if len(ys) > 1 else np.ones(2)
    tol = max(accuracy, float(resolution * np.max(extent)))
    centres, spread = poincare_clusters(pts, tol)
    if 0 < len(centres) <= 32:
        ax.plot(scale * centres[:, 0], centres[:, 1], "o", ms=6, color="C3")
        for x, v in centres if len(centres) <= 4 else ():
            ax.annotate(f"({x:.6g}, {v:.6g})", (scale * x, v), textcoords="offset points", xytext=(6, 6), fontsize=8)
        below = "below" if spread <= accuracy else "above"
        ax.text(0.02, 0.02, f"{len(centres)} point(s) of {len(pts)} periods; spread {spread:.1e} "
                f"({below} the solver's accuracy {accuracy:.0e})", transform=ax.transAxes, fontsize=8)
        ax.margins(0.3)
    else:
        ax.plot(scale * pts[:, 0], pts[:, 1], ".", ms=4, color="C3")
    ax.set(xlabel=xl, ylabel=state_label(j), title=f"Poincaré map ({len(poincare)} periods)")
    ax = axes[1, 0]
    keep = slice(None)
    if shown_periods is not None and len(ts) > 1:
        period = 2 * np.pi / omega
        keep = ts >= ts[-1] - shown_periods * period - 1e-9 * period
    shown = "" if shown_periods is None else f" (last {shown_periods} periods)"
    if params is not None and i == 0:
        from .._model import mesh_deflection

        lam = np.asarray(mesh_deflection(ys[keep], params, model))
        b = float(params.B)
        ax.plot(ts[keep], scale * lam, lw=0.8, color="C0")
        for v, text in ((b, "+B"), (-b, "−B")):
            ax.axhline(scale * v, color="C3", ls="--", lw=0.8)
            ax.annotate(text, (ts[keep][0], scale * v), xytext=(2, 2), textcoords="offset points", color="C3",
                        fontsize=8)  # fmt: skip
        ax.set(xlabel="t (dimensionless time)", ylabel="λ (mesh deflection)" + (f" [{unit}]" if unit else ""),
               title="Mesh deflection" + shown)  # fmt: skip
    else:
        ax.plot(ts[keep], scale * ys[keep, i], lw=0.8, color="C0")
        ax.set(xlabel="t (dimensionless time)", ylabel=xl, title="Time history" + shown)
    ax = axes[1, 1]
    freq, amp = spectrum(ts, ys[:, i])
    ax.semilogy(freq / omega, np.maximum(amp, 1e-12), lw=0.7, color="C2")
    ax.set(
        xlabel="frequency / mesh frequency",
        ylabel=f"amplitude of {STATE_LABELS[i]}",
        title="Spectrum",
        xlim=(0, 5),
    )
    ax.set_ylim(bottom=max(amp.max() * 1e-8, 1e-12))
    for k in range(1, 5):
        ax.axvline(k, color="0.8", lw=0.5, zorder=0)
    for a in axes.flat:
        a.grid(alpha=0.3)
    for a in axes.flat[:3]:
        a.ticklabel_format(useOffset=False, style="plain")
    title = title or f"ω = {omega:g}"
    if mesh is not None:
        r = int(np.asarray(mesh.regime))
        from .._integrate import CONTACT_REGIMES

        title += f"; {CONTACT_REGIMES[r] if r >= 0 else 'failed'}, K_v = {float(mesh.dynamic_factor):.3g}"
    fig.suptitle(title)
    return fig
