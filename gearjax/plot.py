"""Figures of gearjax results. The only module that imports matplotlib.

Conventions follow Jin et al. (2022): `x1` is the dimensionless displacement `X`
along the line of action, `x2` its velocity `X'`, `t` the dimensionless time.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.patches  # noqa: E402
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


def _component_index(components, preferred: int = 0) -> int:
    comps = list(components)
    return comps.index(preferred) if preferred in comps else 0


def bifurcation_figure(values: np.ndarray, samples: np.ndarray, *, name: str, second_axis: str = "",
                       component_name: str = "X", density: bool | None = None, title: str = ""):
    """A bifurcation diagram: Poincare samples against the varied parameter (paper Fig. 9).

    `samples` has shape `(points, n_second, n_record)` for one state component. Large
    sweeps are drawn as a density (log-shaded 2-D histogram); small ones as dots.
    With `second_axis == "direction"` (a continuation sweep) the upward and downward
    branches are drawn in two colours; several initial conditions likewise.
    """
    values = np.asarray(values, dtype=float)
    samples = np.asarray(samples, dtype=float)
    n_points, n_second, n_rec = samples.shape
    if density is None:
        density = n_points * n_rec > 50_000 and n_second == 1
    fig, ax = plt.subplots(figsize=(11, 6), constrained_layout=True)
    label = "x1 = X (displacement along LOA)" if component_name == "X" else component_name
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
        default = [f"initial condition {k}" for k in range(n_second)]
        labels = {"direction": ["upward", "downward"]}.get(second_axis, default)
        for k in range(n_second):
            ax.plot(np.repeat(values, n_rec), samples[:, k].reshape(-1), marker=".", ms=1.0,
                    ls="none", alpha=0.6, color=f"C{k}", label=labels[k] if n_second > 1 else None,
                    rasterized=True)
        if n_second > 1:
            ax.legend(markerscale=10, loc="best")
    failed = ~np.all(np.isfinite(samples.reshape(n_points, -1)), axis=1)
    if failed.any():
        ax.plot(values[failed], np.full(failed.sum(), np.nanmin(samples) if np.isfinite(samples).any() else 0),
                "x", color="red", ms=4, label="failed points")
    ax.set(xlabel=param_label(name), ylabel=label, title=title or f"Bifurcation diagram with respect to {name}")
    ax.grid(alpha=0.3)
    return fig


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


_CLASS_COLOURS = {
    "period-1": "#1f77b4", "period-2": "#2ca02c", "period-3": "#17becf", "period-4": "#9467bd",
    "period-n": "#8c564b", "quasi-periodic": "#ff7f0e", "chaotic": "#d62728", "not settled": "#7f7f7f",
    "diverged": "#000000", "failed": "#e377c2", "not analysed": "#dddddd",
}  # fmt: skip


def _class_groups(motion, period):
    """Plot groups of motion classes: period-1 to 4 each, longer periods together."""
    from ._analysis import motion_label

    labels = []
    for m, n in zip(np.ravel(motion), np.ravel(period)):
        lab = motion_label(m, n)
        if lab.startswith("period-") and int(n) > 4:
            lab = "period-n"
        labels.append(lab)
    return np.array(labels).reshape(np.shape(motion))


def classified_bifurcation_figure(values, samples, analysis: dict, *, name: str, component_name: str = "X",
                                  title: str = ""):
    """A bifurcation diagram coloured by motion class, with the largest Lyapunov
    exponent in a panel beneath (from `gearjax analyse`). `samples` is `(points,
    n_record)` for one component; `analysis` has `motion`, `motion_period` and
    `lyapunov` per point."""
    values = np.asarray(values, float)
    samples = np.asarray(samples, float)
    groups = _class_groups(analysis["motion"], analysis["motion_period"])
    fig, (ax, lx) = plt.subplots(2, 1, figsize=(11, 8), sharex=True, height_ratios=(3, 1), constrained_layout=True)
    n_rec = samples.shape[1]
    for lab, colour in _CLASS_COLOURS.items():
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
    for lab, colour in _CLASS_COLOURS.items():
        sel = (groups == lab) & np.isfinite(lam)
        if sel.any():
            lx.plot(values[sel], lam[sel], ".", ms=2, color=colour)
    lx.axhline(0, color="0.3", lw=0.6)
    lx.set(xlabel=param_label(name), ylabel="λ₁ (per unit τ)", title="Largest Lyapunov exponent")
    lx.grid(alpha=0.3)
    return fig


def class_map_figure(xv, yv, motion, period, *, xname: str, yname: str, title: str = ""):
    """A 2-D map of motion classes (from `gearjax analyse`), with a legend."""
    groups = _class_groups(motion, period)
    present = [lab for lab in _CLASS_COLOURS if (groups == lab).any()]
    code = np.zeros(groups.shape, int)
    for k, lab in enumerate(present):
        code[groups == lab] = k
    cmap = matplotlib.colors.ListedColormap([_CLASS_COLOURS[lab] for lab in present])
    norm = matplotlib.colors.BoundaryNorm(np.arange(len(present) + 1) - 0.5, cmap.N)
    fig, ax = plt.subplots(figsize=(10, 7), constrained_layout=True)
    ax.pcolormesh(xv, yv, code.T, cmap=cmap, norm=norm, shading="nearest")
    handles = [matplotlib.patches.Patch(color=_CLASS_COLOURS[lab], label=f"{lab} ({int((groups == lab).sum())})")
               for lab in present]  # fmt: skip
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), title="motion (points)")
    ax.set(xlabel=param_label(xname), ylabel=param_label(yname), title=title or "Map of motion classes")
    return fig


def sweep_figure(data: dict, component: int = 0, analysis: dict | None = None):
    """The natural figure of a sweep file's contents (see `gearjax.load`).

    A 1-D sweep gives a bifurcation diagram, a 2-D grid a stability map, two sampled
    parameters a scatter map. With `analysis` (`gearjax.read_analysis`), a 1-D sweep
    is coloured by motion class with the Lyapunov exponent beneath, and a 2-D grid is
    a map of motion classes.
    """
    from ._analysis import distinct_points

    spec = data["spec"]
    comps = list(data["components"])
    ci = _component_index(comps, component)
    names = list(data["values"])
    samples = data["poincare"][..., ci]
    cname = STATE_LABELS[comps[ci]]
    second = data["attrs"].get("second_axis", "initial_condition")
    if isinstance(second, bytes):
        second = second.decode()
    second = second or "initial_condition"
    if analysis is not None:
        first = {k: (np.asarray(v)[:, 0] if np.ndim(v) == 2 else np.asarray(v))
                 for k, v in analysis.items() if k in ("motion", "motion_period", "lyapunov")}  # fmt: skip
        if len(names) == 1:
            return classified_bifurcation_figure(data["values"][names[0]], samples[:, 0], first, name=names[0],
                                                 component_name=cname)  # fmt: skip
        if spec["mode"] == "grid" and len(names) == 2:
            shape = spec["grid_shape"]
            return class_map_figure(np.asarray(spec["vary"][names[0]]), np.asarray(spec["vary"][names[1]]),
                                    first["motion"].reshape(shape), first["motion_period"].reshape(shape),
                                    xname=names[0], yname=names[1])  # fmt: skip
    if len(names) == 1:
        return bifurcation_figure(data["values"][names[0]], samples, name=names[0], second_axis=second,
                                  component_name=cname)
    # Classify on the torsional pair (X, X'): the swing and bearing states settle slowly.
    cls = [i for i, c in enumerate(comps) if c in (0, 17)] or [ci]
    counts = distinct_points(data["poincare"][:, 0][..., cls])
    n_rec = data["poincare"].shape[2]
    if spec["mode"] == "grid" and len(names) == 2:
        shape = spec["grid_shape"]
        xv = np.asarray(spec["vary"][names[0]])
        yv = np.asarray(spec["vary"][names[1]])
        return map_figure(xv, yv, counts.reshape(shape), xname=names[0], yname=names[1], max_count=n_rec)
    return sample_map_figure(data["values"][names[0]], data["values"][names[1]], counts,
                             xname=names[0], yname=names[1])
