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
                 scale: float = 1.0, unit: str = ""):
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
    """
    ts, ys, poincare = map(np.asarray, (ts, ys, poincare))
    i, j = component, component + 17
    xl = _label(i) + (f" [{unit}]" if unit else "")
    fig, axes = plt.subplots(2, 2, figsize=(11, 8.5), constrained_layout=True)
    ax = axes[0, 0]
    ax.plot(scale * ys[:, i], ys[:, j], lw=0.6, color="C0")
    ax.set(xlabel=xl, ylabel=_label(j), title="Phase portrait")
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
    ax.set(xlabel=xl, ylabel=_label(j), title=f"Poincaré map ({len(poincare)} periods)")
    ax = axes[1, 0]
    keep = slice(None)
    if shown_periods is not None and len(ts) > 1:
        period = 2 * np.pi / omega
        keep = ts >= ts[-1] - shown_periods * period - 1e-9 * period
    ax.plot(ts[keep], scale * ys[keep, i], lw=0.8, color="C0")
    shown = "" if shown_periods is None else f" (last {shown_periods} periods)"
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


def _sweep_of(data):
    """`(result, label)` of a sweep given as a [`gearjax.SweepResult`][] (as
    [`gearjax.load`][] reads it; its label the file's name), a `(label, result)` pair,
    or the dict of `gearjax._io.read_sweep` (its label `data["label"]`, if any); the
    result with its axis after the points ([`gearjax.SweepResult.with_second_axis`][])."""
    from ._sweep import SweepResult

    if isinstance(data, tuple) and len(data) == 2 and isinstance(data[0], str):
        return _sweep_of(data[1])[0], data[0]
    if isinstance(data, SweepResult):
        if data.spec is None or data.poincare is None:
            raise ValueError("the sweep result has no samples in memory (or no spec): load it with gearjax.load")
        from pathlib import Path

        return data.with_second_axis(), "" if data.path is None else Path(data.path).stem
    return SweepResult.from_data(data).with_second_axis(), data.get("label", "")


def _analysis_first(analysis, keys) -> dict:
    """The datasets `keys` of an analysis (an [`gearjax.AnalysisResult`][] or its dict)
    for the first initial condition (or the upward direction)."""
    return {k: (np.asarray(analysis[k])[:, 0] if np.ndim(analysis[k]) == 2 else np.asarray(analysis[k]))
            for k in keys}  # fmt: skip


def sweep_quantity(data, name: str) -> np.ndarray:
    """One quantity of a sweep's Poincare samples, shape `(points, n_second, n_record)`.

    `data` is a [`gearjax.SweepResult`][] (or the dict of `gearjax._io.read_sweep`).
    `name` is a state label (`"X"`, `"Xb1"`, `"dX"`, ...) or `"lam"`, the mesh deflection
    along the line of action ([`gearjax.mesh_deflection`][]; needs `X, X1, Y1, X2, Y2`).
    """
    from ._model import GearParams, mesh_deflection

    r, _ = _sweep_of(data)
    comps = list(r.components)
    if name == "lam":
        need = [0, 1, 2, 9, 10]
        missing = [STATE_LABELS[c] for c in need if c not in comps]
        if missing:
            raise ValueError(f"lam needs the state entries {', '.join(missing)}, which were not recorded")
        y = np.zeros(r.poincare.shape[:-1] + (34,))
        for k, c in enumerate(comps):
            y[..., c] = r.poincare[..., k]
        base = {k: getattr(r.spec.params, k) for k in ("l0", "rho", "dynamic_phi")}
        return np.asarray(mesh_deflection(y, GearParams(**base)))
    if name not in STATE_LABELS:
        raise ValueError(f"unknown quantity {name!r}; use a state name ({', '.join(STATE_LABELS[:17])}, ...) or lam")
    c = STATE_LABELS.index(name)
    if c not in comps:
        raise ValueError(f"state entry {name!r} was not recorded in this sweep")
    return r.poincare[..., comps.index(c)]


QUANTITY_LABELS = {"X": "x1 = X (displacement along LOA)", "lam": "λ (mesh deflection along LOA)"}


def _axis_of(r):
    """The horizontal axis of a 1-D sweep (a [`gearjax.SweepResult`][]): `(values,
    name, label)`, physical when the file carries one (a sweep over a design quantity,
    or a preset's)."""
    names = list(r.values)
    ax = r.spec.label("axis")
    if ax:
        unit = ax.get("unit", "")
        vals = np.asarray(ax["values"], float)
        if unit == "m":  # lengths in mm
            vals, unit = vals * 1e3, "mm"
        return vals, ax["name"], f"{ax['name']} [{unit}]" if unit else ax["name"]
    return np.asarray(r.values[names[0]], float), names[0], param_label(names[0])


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


def class_map_figure(xv, yv, motion, period, *, xname: str, yname: str, title: str = "", boundaries=()):
    """A 2-D map of motion classes (from `gearjax analyse`), with a legend; each of
    `boundaries` (a [`gearjax.Boundary`][] in the same two parameters, either order) is
    drawn over it."""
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
    for b in boundaries:
        _draw_boundary(ax, b, (xname, yname))
    if boundaries:
        ax.legend(handles=handles + ax.get_legend_handles_labels()[0], loc="upper left", bbox_to_anchor=(1.01, 1.0),
                  title="motion (points)")  # fmt: skip
    return fig


_KIND_STYLES = {"period-doubling": ("k", "-"), "fold": ("navy", "--"), "Neimark-Sacker": ("darkgreen", "-.")}


def _draw_boundary(ax, b, names) -> None:
    """The polyline of a [`gearjax.Boundary`][] on axes whose x and y are `names`,
    split where the critical multiplier changes type."""
    if set(b.names) != set(names):
        raise ValueError(f"the boundary is in ({', '.join(b.names)}), the map in ({', '.join(names)})")
    pts = np.asarray(b.points, float)
    if tuple(b.names) != tuple(names):
        pts = pts[:, ::-1]
    kinds = list(b.kinds)
    start = 0
    seen = set()
    for i in range(1, len(kinds) + 1):
        if i == len(kinds) or kinds[i] != kinds[start]:
            colour, ls = _KIND_STYLES.get(kinds[start], ("m", ":"))
            seg = pts[start:min(i + 1, len(pts))]
            label = None if kinds[start] in seen else f"margin = 0: {kinds[start]}"
            seen.add(kinds[start])
            ax.plot(seg[:, 0], seg[:, 1], ls, color=colour, lw=2.2, label=label)
            start = i
    ax.plot(pts[[0, -1], 0], pts[[0, -1], 1], "o", color="k", ms=4)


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
        data, analysis = over
        spec = _sweep_of(data)[0].spec
        varied = list(spec.names)
        if spec.mode != "grid" or len(varied) != 2 or set(varied) != set(names):
            raise ValueError(f"--over needs a 2-D grid sweep of {names[0]} and {names[1]}, got one of "
                             f"{', '.join(varied)} ({spec.mode})")  # fmt: skip
        if analysis is None or not np.all(analysis["done"]):
            raise ValueError("the sweep under the boundary must be analysed first (gearjax analyse FILE)")
        shape = spec.grid_shape
        first = _analysis_first(analysis, ("motion", "motion_period"))
        return class_map_figure(np.asarray(spec.vary[varied[0]]), np.asarray(spec.vary[varied[1]]),
                                first["motion"].reshape(shape), first["motion_period"].reshape(shape),
                                xname=varied[0], yname=varied[1], title=title, boundaries=(b,))  # fmt: skip
    fig, ax = plt.subplots(figsize=(9, 7), constrained_layout=True)
    _draw_boundary(ax, b, names)
    if b.bounds is not None:
        (x0, x1), (y0, y1) = np.asarray(b.bounds, float)
        ax.set(xlim=(x0, x1), ylim=(y0, y1))
    ax.legend(loc="best")
    ax.grid(alpha=0.3)
    ax.set(xlabel=param_label(names[0]), ylabel=param_label(names[1]), title=title)
    return fig


def sweep_figure(data, component: int = 0, analysis=None, *, quantities=None, marks=None,
                 overlay=None, mm: bool = False, title: str = "", label: str | None = None):
    """The natural figure of a sweep: a [`gearjax.SweepResult`][] (`gearjax.load(path)`),
    or the dict of `gearjax._io.read_sweep` as before.

    A 1-D sweep (or a sweep along a path of paired values with a physical axis) gives
    a bifurcation diagram, a 2-D grid a stability map, two sampled parameters a
    scatter map. With `analysis` (`gearjax.read_analysis`: an [`gearjax.AnalysisResult`][],
    or its dict), a 1-D sweep of one quantity
    is coloured by motion class with the Lyapunov exponent beneath, and a 2-D grid is
    a map of motion classes.

    - `quantities`: for a bifurcation diagram, the vertical quantities, one panel each
      (state names or `"lam"`; default the file's preset's, else the state entry
      `component`).
    - `marks`: label to value of the varied parameter, drawn as vertical lines
      (default the file's, from its preset).
    - `overlay`: more sweeps over the same parameter (results, labelled by their files'
      names; `(label, result)` pairs; or dicts with a `"label"`), drawn in the same panels
      (the paper's Figs. 9/14 and 35/40).
    - `label`: the legend label of `data` beside an overlay (default: its file's name).
    - `mm`: displacements in mm, when the file knows its length scale.
    """
    from ._analysis import distinct_points

    data, own_label = _sweep_of(data)
    own_label = own_label if label is None else label
    spec = data.spec
    comps = list(data.components)
    ci = _component_index(comps, component)
    names = list(data.values)
    second = spec.second_axis or "initial_condition"
    samples = data.poincare[..., ci]
    cname = STATE_LABELS[comps[ci]]
    hints = spec.labels or {}
    qs = list(quantities or hints.get("quantities") or [cname])
    if analysis is not None and not overlay and len(qs) == 1:
        samples, cname = sweep_quantity(data, qs[0]), qs[0]
        first = _analysis_first(analysis, ("motion", "motion_period", "lyapunov"))
        if len(names) == 1:
            return classified_bifurcation_figure(data.values[names[0]], samples[:, 0], first, name=names[0],
                                                 component_name=cname)  # fmt: skip
        if spec.mode == "grid" and len(names) == 2:
            shape = spec.grid_shape
            return class_map_figure(np.asarray(spec.vary[names[0]]), np.asarray(spec.vary[names[1]]),
                                    first["motion"].reshape(shape), first["motion_period"].reshape(shape),
                                    xname=names[0], yname=names[1])  # fmt: skip
    one_d = len(names) == 1 or (spec.mode == "paired" and hints.get("axis"))
    if one_d:
        quantities = list(quantities or hints.get("quantities") or [STATE_LABELS[comps[ci]]])
        marks = hints.get("marks") if marks is None else marks
        title = title or hints.get("title", "")
        xvals, xname, xlabel = _axis_of(data)
        xscale = 1.0
        if xname != names[0] and marks:  # marks are in the varied parameter; map them onto the axis
            base = np.asarray(data.values[names[0]], float)
            order = np.argsort(base)
            marks = {k: float(np.interp(v, base[order], xvals[order])) for k, v in marks.items()}
        length_mm = spec.label("length_mm")
        fig, axs = plt.subplots(len(quantities), 1, figsize=(11, 4.5 * len(quantities) + 1.5), squeeze=False,
                                constrained_layout=True)
        for q, ax in zip(quantities, axs[:, 0]):
            samples = sweep_quantity(data, q)
            yscale, unit = 1.0, ""
            if mm and length_mm and not q.startswith("d"):
                yscale, unit = float(length_mm), " [mm]"
            ov = [(_axis_of(o)[0], sweep_quantity(o, q), lab) for o, lab in map(_sweep_of, overlay or ())]
            ylabel = QUANTITY_LABELS.get(q, q) + unit
            bifurcation_figure(xvals, samples, name=xname, second_axis=second, component_name=q, marks=marks,
                               overlay=ov, xlabel=xlabel, ylabel=ylabel, xscale=xscale, yscale=yscale,
                               label=(own_label or None) if ov else None, ax=ax,
                               title=title if q == quantities[0] else " ")
            rpm = hints.get("rpm_per_omega")
            if xname == "omega" and rpm and q == quantities[0]:  # the input speed of the design, on top
                top = ax.secondary_xaxis("top", functions=(lambda w, r=rpm: w * r, lambda n, r=rpm: n / r))
                top.set_xlabel("input speed [rpm]")
        return fig
    # Classify on the torsional pair (X, X'): the swing and bearing states settle slowly.
    cls = [i for i, c in enumerate(comps) if c in (0, 17)] or [ci]
    counts = distinct_points(data.poincare[:, 0][..., cls])
    n_rec = data.poincare.shape[2]
    if spec.mode == "grid" and len(names) == 2:
        shape = spec.grid_shape
        xv = np.asarray(spec.vary[names[0]])
        yv = np.asarray(spec.vary[names[1]])
        return map_figure(xv, yv, counts.reshape(shape), xname=names[0], yname=names[1], max_count=n_rec)
    return sample_map_figure(data.values[names[0]], data.values[names[1]], counts,
                             xname=names[0], yname=names[1])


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
