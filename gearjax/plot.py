"""Figures of gearjax results. The only module that imports matplotlib.

Conventions follow Jin et al. (2022): `x1` is the dimensionless displacement `X`
along the line of action, `x2` its velocity `X'`, `t` the dimensionless time.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ._model import DESCRIPTIONS, STATE_LABELS  # noqa: E402


def _label(i: int) -> str:
    name = STATE_LABELS[i]
    if i == 0:
        return "x1 = X (displacement along LOA)"
    if i == 17:
        return "x2 = X' (velocity along LOA)"
    return name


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


def orbit_figure(ts, ys, poincare, *, omega: float, title: str = "", component: int = 0):
    """Phase portrait, Poincare map, time history and spectrum of one orbit.

    The layout of the paper's Figs. 10-13, with the spectrum added. `component` picks
    the displacement (default `X`); its velocity is `component + 17`.
    """
    ts, ys, poincare = map(np.asarray, (ts, ys, poincare))
    i, j = component, component + 17
    fig, axes = plt.subplots(2, 2, figsize=(11, 8.5), constrained_layout=True)
    ax = axes[0, 0]
    ax.plot(ys[:, i], ys[:, j], lw=0.6, color="C0")
    ax.set(xlabel=_label(i), ylabel=_label(j), title="Phase portrait")
    ax = axes[0, 1]
    ax.plot(poincare[:, i], poincare[:, j], ".", ms=4, color="C3")
    ax.set(xlabel=_label(i), ylabel=_label(j), title=f"Poincaré map ({len(poincare)} periods)")
    ax = axes[1, 0]
    ax.plot(ts, ys[:, i], lw=0.6, color="C0")
    ax.set(xlabel="t (dimensionless time)", ylabel=_label(i), title="Time history")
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
    fig.suptitle(title or f"ω = {omega:g}")
    return fig


def param_label(name: str) -> str:
    """Axis label for a parameter: its name and meaning."""
    desc = DESCRIPTIONS.get(name, "")
    return f"{name} ({desc})" if desc else name


def save(fig, path) -> None:
    fig.savefig(path, dpi=150)
    plt.close(fig)
