"""The figures a gear engineer draws from a sweep's mesh measures: the dynamic factor and
the dynamic transmission error against speed with the contact regime shaded, the map of
contact regimes, and the order map (waterfall)."""

from __future__ import annotations

import numpy as np

from .._integrate import CONTACT_REGIMES, MESH_ORDERS
from ._labels import param_label
from ._mpl import plt

#: One colour per contact regime (no impact, single-sided, double-sided), and failed.
REGIME_COLOURS = ("#4daf4a", "#ff7f00", "#e41a1c")
FAILED_COLOUR = "0.6"

_LABELS = {
    "dynamic_factor": "dynamic factor $K_v$",
    "dte_rms": "DTE RMS",
    "dte_pp": "DTE peak to peak",
    "mesh_force_max": "largest mesh force $P$",
    "mesh_force_rms": "mesh force RMS",
    "separated_fraction": "time with the teeth apart",
    "back_contact_fraction": "time in back-side contact",
}


def design_of(result, design=None):
    """`design`, or the [`gearjax.GearDesign`][] a sweep file records (its `labels`'
    `design`: presets and `--design` write it), or None."""
    if design is not None:
        return design
    spec = getattr(result, "spec", None)
    fields = None if spec is None else spec.label("design")
    if not fields:
        return None
    from .._design import GearDesign

    return GearDesign.from_dict(fields)


def si_axis(name: str, values, design):
    """`(values, label)` of a varied dimensionless parameter in SI units through
    `design`: `omega` in input rpm, `F_M` as the load torque in N m, `F_e` as the
    transmission-error amplitude in µm; None for the others (or without a design)."""
    if design is None:
        return None
    v = np.asarray(values, float)
    bc = design.length_scale
    if name == "omega":
        return np.asarray(design.omega_to_rpm(v), float), "input speed [rpm]"
    if name == "F_M":
        return v * design.base_radii[1] * design.mesh_stiffness * bc, "load torque [N m]"
    if name == "F_e":
        return v * bc * 1e6, "transmission error amplitude [µm]"
    return None


def _mesh_of(result):
    """`(result with the second axis, its mesh dict)`, or a `ValueError`."""
    from ._sweep_figure import sweep_of

    r, _ = sweep_of(result)
    if r.mesh is None:
        raise ValueError("this sweep has no mesh measures (it was run with measures=False, or before gearjax "
                         "recorded them): run it again to draw them")  # fmt: skip
    return r, {k: np.asarray(v)[:, 0] for k, v in r.mesh.items()}


def _speed_axis(r, rpm: bool):
    """`(x, label, resonance)` of a 1-D sweep's axis, in input rpm when asked (a sweep
    over `omega` of a run with a design, which records its rpm per unit of omega, or
    over `speed_rpm`); `resonance` is where omega = 1 falls on it (None if unknown)."""
    from ._sweep_figure import axis_of

    x, name, label = axis_of(r)
    per = r.spec.label("rpm_per_omega")
    if rpm:
        if per and "omega" in r.values:
            return np.asarray(r.values["omega"], float) * per, "input speed [rpm]", per
        if name == "speed_rpm":
            return x, "input speed [rpm]", per
        raise ValueError("rpm needs a sweep over omega of a run with a design (a preset, or --design), or over "
                         "speed_rpm")  # fmt: skip
    return x, label, 1.0 if name == "omega" else None


def _shade(ax, x, regime):
    """Shade runs of equal contact regime along the horizontal axis."""
    order = np.argsort(x)
    x, regime = x[order], regime[order]
    edges = np.concatenate([[x[0]], 0.5 * (x[1:] + x[:-1]), [x[-1]]])
    start = 0
    for i in range(1, len(x) + 1):
        if i == len(x) or regime[i] != regime[start]:
            r = int(regime[start])
            colour = REGIME_COLOURS[r] if r >= 0 else FAILED_COLOUR
            ax.axvspan(edges[start], edges[i], color=colour, alpha=0.15, lw=0)
            start = i


def _legend_patches():
    from matplotlib.patches import Patch

    return [Patch(color=c, alpha=0.4, label=n) for c, n in zip(REGIME_COLOURS, CONTACT_REGIMES)]


def dynamic_factor_figure(result, *, quantities=("dynamic_factor", "dte_rms"), rpm: bool = False, design=None,
                          title: str = "", iso=None):
    """The dynamic factor and the DTE RMS (or other mesh measures, one panel each)
    against speed for a 1-D sweep (a [`gearjax.SweepResult`][] with mesh measures),
    the contact regime shaded along the axis and the mesh resonance ($\\omega = 1$)
    marked. `rpm`: speed in input rpm (a sweep over `omega` of a run with a design, or
    over `speed_rpm`); `design`: a [`gearjax.GearDesign`][] to give the DTE in µm and
    forces in N (default: the design the sweep file records, if any); `iso`: a
    [`gearjax.GearDesign`][] (or True: `design`) whose ISO 6336-1
    Method B dynamic factor ([`gearjax.iso_dynamic_factor`][]) is drawn beside the
    simulated one, the sweep's speeds read through it."""
    r, mesh = _mesh_of(result)
    design = design_of(r, design)
    if iso is True:
        iso = design
        if iso is None:
            raise ValueError("iso=True draws ISO 6336-1's dynamic factor of `design`: give design=GearDesign(...)")
    if len(r.values) != 1 and not r.spec.label("axis"):
        raise ValueError("the dynamic factor figure takes a 1-D sweep")
    x, xlabel, resonance = _speed_axis(r, rpm)
    fig, axs = plt.subplots(len(quantities), 1, figsize=(10, 3.4 * len(quantities) + 0.8), sharex=True,
                            squeeze=False, constrained_layout=True)  # fmt: skip
    regime = mesh["contact_regime"]
    order = np.argsort(x)
    for q, ax in zip(quantities, axs[:, 0]):
        y = np.asarray(mesh[q], float)
        unit = ""
        if design is not None and q.startswith("dte"):
            y, unit = np.asarray(design.to_mm(y)) * 1e3, " [µm]"
        elif design is not None and q.startswith("mesh_force"):
            y, unit = np.asarray(design.to_newton(y)), " [N]"
        _shade(ax, x, regime)
        ax.plot(x[order], y[order], "-", lw=1.0, color="k", label="simulation" if iso is not None else None)
        if iso is not None and q == "dynamic_factor":
            from .._iso import iso_dynamic_factor

            if "omega" in r.values:
                k = iso_dynamic_factor(iso, omega=np.asarray(r.values["omega"], float)).kv
            elif "speed_rpm" in r.values:
                k = iso_dynamic_factor(iso, speed_rpm=np.asarray(r.values["speed_rpm"], float)).kv
            else:
                raise ValueError("the ISO dynamic factor needs a sweep over omega or speed_rpm")
            ax.plot(x[order], np.asarray(k)[order], "--", lw=1.4, color="C3", label="ISO 6336-1 Method B")
            ax.add_artist(ax.legend(loc="upper left", fontsize=8))  # kept beside the regimes' legend
        ax.set_ylabel(_LABELS.get(q, q) + unit)
        ax.grid(alpha=0.3)
        if resonance is not None and x.min() <= resonance <= x.max():
            ax.axvline(resonance, color="C0", ls="--", lw=1)
            if q == quantities[0]:
                where = f"{resonance:.0f} rpm" if rpm else "ω = 1"
                ax.annotate(f"mesh resonance ({where})", (resonance, 1), xycoords=("data", "axes fraction"),
                            xytext=(4, -12), textcoords="offset points", color="C0", fontsize=8)  # fmt: skip
    axs[0, 0].legend(handles=_legend_patches(), loc="upper right", fontsize=8, title="contact regime")
    axs[-1, 0].set_xlabel(xlabel)
    fig.suptitle(title or r.spec.label("title", "") or "Dynamic factor and transmission error")
    return fig


def regime_map_figure(result, *, title: str = "", design=None, si: bool = True):
    """A 2-D grid sweep coloured by contact regime (the Kahraman-Singh map). With a
    design (`design`, or the one the sweep file records) and `si`, the axes are in SI
    units: `omega` as input rpm, `F_M` as load torque in N m, `F_e` in µm ([`si_axis`][])."""
    from matplotlib.colors import ListedColormap

    r, mesh = _mesh_of(result)
    names = list(r.values)
    if r.spec.mode != "grid" or len(names) != 2:
        raise ValueError("the regime map takes a 2-D grid sweep")
    shape = r.spec.grid_shape
    xv, yv = np.asarray(r.spec.vary[names[0]]), np.asarray(r.spec.vary[names[1]])
    labels = [param_label(names[0]), param_label(names[1])]
    d = design_of(r, design) if si else None
    for k, (name, vals) in enumerate(((names[0], xv), (names[1], yv))):
        got = si_axis(name, vals, d)
        if got is not None:
            (xv, yv) = (got[0], yv) if k == 0 else (xv, got[0])
            labels[k] = got[1]
    reg = mesh["contact_regime"].reshape(shape).astype(float)
    reg[reg < 0] = np.nan
    fig, ax = plt.subplots(figsize=(8, 6), constrained_layout=True)
    cmap = ListedColormap(REGIME_COLOURS)
    cmap.set_bad(FAILED_COLOUR)
    ax.pcolormesh(xv, yv, reg.T, cmap=cmap, vmin=-0.5, vmax=2.5, shading="nearest")
    ax.set(xlabel=labels[0], ylabel=labels[1])
    ax.legend(handles=_legend_patches(), loc="upper right", fontsize=8, framealpha=0.9)
    counts = ", ".join(f"{n} {int(np.sum(mesh['contact_regime'] == k))}" for k, n in enumerate(CONTACT_REGIMES))
    fig.suptitle(title or f"Contact regimes ({counts})")
    return fig


def order_map_figure(result, *, rpm: bool = False, floor: float = 1e-6, title: str = "", design=None):
    """The order map (waterfall) of a 1-D sweep: the amplitude of the mesh deflection at
    each mesh order ([`gearjax.MESH_ORDERS`][]) against speed, on a logarithmic colour
    scale (amplitudes below `floor` times the largest are drawn at it). With a design
    (`design`, or the one the sweep file records) the amplitudes are in µm."""
    from matplotlib.colors import LogNorm

    r, mesh = _mesh_of(result)
    if len(r.values) != 1 and not r.spec.label("axis"):
        raise ValueError("the order map takes a 1-D sweep")
    x, xlabel, _ = _speed_axis(r, rpm)
    amp = np.asarray(mesh["orders"], float)
    design = design_of(r, design)
    unit = ""
    if design is not None:
        amp, unit = np.asarray(design.to_mm(amp)) * 1e3, " [µm]"
    order = np.argsort(x)
    top = np.nanmax(amp) if np.isfinite(amp).any() else 1.0
    amp = np.clip(np.nan_to_num(amp, nan=0.0), floor * top, None)
    fig, ax = plt.subplots(figsize=(10, 5.5), constrained_layout=True)
    rows = np.arange(len(MESH_ORDERS))
    mesh_ = ax.pcolormesh(x[order], rows, amp[order].T, norm=LogNorm(vmin=floor * top, vmax=top),
                          shading="nearest", cmap="magma")  # fmt: skip
    ax.set_yticks(rows, [_order_label(q) for q in MESH_ORDERS], fontsize=7)
    ax.set(xlabel=xlabel, ylabel="mesh order")
    fig.colorbar(mesh_, ax=ax, label="amplitude of λ" + unit)
    fig.suptitle(title or "Order map of the mesh deflection")
    return fig


def _order_label(q: float) -> str:
    from fractions import Fraction

    f = Fraction(q).limit_denominator(4)
    return str(f.numerator) if f.denominator == 1 else f"{f.numerator}/{f.denominator}"


def campbell_figure(design, *, speed_rpm=(0.0, 30000.0), orders=(0.5, 1, 2, 3), settings=None, modes=None,
                    max_hz: float | None = None, title: str = ""):  # fmt: skip
    """The Campbell diagram of a [`gearjax.GearDesign`][]: the natural frequencies of the
    pair linearised at its mean mesh stiffness ([`gearjax.natural_frequencies`][], in Hz:
    horizontal lines, as they do not change with speed) against input speed, with the
    lines of the mesh orders $k$ ($f = k z_1 n / 60$) and their crossings marked: the
    speeds where an order excites a mode ([`gearjax.Modes.crossings`][]).

    `speed_rpm`: the speed range; `orders`: the mesh orders drawn; `settings`: the model
    (default the full one); `modes`: a [`gearjax.Modes`][] already computed; `max_hz`:
    the top of the frequency axis (default: a little above the highest order at the top
    speed, or the highest mode drawn)."""
    from .._integrate import SolverSettings
    from .._orbits import natural_frequencies

    if modes is None:
        modes = natural_frequencies(design.params(), settings or SolverSettings())
    lo, hi = (float(v) for v in speed_rpm)
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo < hi):
        raise ValueError(f"speed_rpm must be a range (low, high) with 0 <= low < high, got {speed_rpm!r}")
    n = np.linspace(lo, hi, 200)
    top = max_hz or 1.1 * max(float(max(orders)) * design.z1 * hi / 60, 0.0)
    hz = modes.hz(design)
    fig, ax = plt.subplots(figsize=(10, 6), constrained_layout=True)
    shown = sorted(set(np.round(hz[hz <= top], 1)))
    last = -np.inf
    for f in shown:
        ax.axhline(f, color="0.4", lw=0.9)
        if f - last >= 0.025 * top:  # a label where it does not overlap the one below
            ax.annotate(f"{f:,.0f} Hz", (hi, f), xytext=(3, 0), textcoords="offset points", va="center",
                        fontsize=7, color="0.3", annotation_clip=False)  # fmt: skip
            last = f
    for j, k in enumerate(orders):
        ax.plot(n, float(k) * design.z1 * n / 60, color=f"C{j}", lw=1.3, label=f"mesh order {_order_label(k)}")
    marked = [(r, f) for _, k, r, f in modes.crossings(design, orders) if lo <= r <= hi and f <= top]
    if marked:
        r, f = zip(*marked)
        ax.plot(r, f, "o", ms=5, mfc="none", mec="C3", label="crossings (resonances)")
    ax.set(xlim=(lo, hi), ylim=(0, top), xlabel="input speed [rpm]", ylabel="frequency [Hz]")
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    fig.suptitle(title or f"Campbell diagram ({len(modes.omega)} modes of the {modes.model} model, "
                          f"{len(shown)} below {top:,.0f} Hz)")  # fmt: skip
    return fig


def waterfall_figure(*runs, design=None, orders=(0.5, 1, 2, 3), floor: float = 1e-3, title: str = ""):
    """The waterfall of one or more [`gearjax.RunUp`][]s (a run-up and its run-down):
    on top, the amplitude of the dynamic transmission error at each mesh order
    ([`gearjax.MESH_ORDERS`][]) against speed on a logarithmic colour scale, for the
    first run (amplitudes below `floor` times its largest drawn at it); below, the
    `orders` amplitudes of every run against speed, each run in its own line style, with
    its jumps ([`gearjax.RunUp.jumps`][]) marked by arrows in the run's direction.

    `design`: a [`gearjax.GearDesign`][] (the one whose `params()` the runs used) to draw
    the speed in input rpm and the DTE in µm; else $\\omega$ and $\\lambda$ in $b_c$."""
    from matplotlib.colors import LogNorm

    if not runs:
        raise ValueError("waterfall_figure takes at least one RunUp")

    def axes(run):
        if design is None:
            return np.asarray(run.omega), np.asarray(run.orders), 1.0
        si = run.to_si(design)
        return si["speed_rpm"], si["orders_um"], design.to_mm(1.0) * 1e3

    xlabel = "input speed [rpm]" if design is not None else param_label("omega")
    unit = " [µm]" if design is not None else r" [$b_c$]"
    fig, (top_ax, ax) = plt.subplots(2, 1, figsize=(10, 8), sharex=True, constrained_layout=True,
                                     gridspec_kw={"height_ratios": (1.2, 1)})  # fmt: skip
    x, amp, _ = axes(runs[0])
    order = np.argsort(x)
    top = np.nanmax(amp) if np.isfinite(amp).any() else 1.0
    amp = np.clip(np.nan_to_num(amp, nan=floor * top), floor * top, None)
    rows = np.arange(len(MESH_ORDERS))
    m = top_ax.pcolormesh(x[order], rows, amp[order].T, norm=LogNorm(vmin=floor * top, vmax=top), shading="nearest",
                          cmap="magma", rasterized=True)  # fmt: skip
    top_ax.set_yticks(rows, [_order_label(q) for q in MESH_ORDERS], fontsize=7)
    top_ax.set(ylabel="mesh order", title=f"run-{runs[0].direction}: DTE order amplitudes")
    fig.colorbar(m, ax=top_ax, label="amplitude" + unit)
    styles = ("-", "--", ":", "-.")
    for i, run in enumerate(runs):
        x, amp, scale = axes(run)
        for j, q in enumerate(orders):
            k = int(np.argmin(np.abs(np.asarray(MESH_ORDERS) - float(q))))
            ax.plot(x, amp[:, k], styles[i % 4], color=f"C{j}", lw=1.1,
                    label=f"order {_order_label(q)}" if i == 0 else None)  # fmt: skip
        jumps = run.jumps()
        if len(jumps):
            xs = np.asarray(design.omega_to_rpm(jumps)) if design is not None else jumps
            for xj in xs:
                ax.axvline(xj, color="0.3", ls=styles[i % 4], lw=0.8)
                ax.annotate("", xy=(xj + (0.03 if run.direction == "up" else -0.03) * np.ptp(x), 0.96),
                            xytext=(xj, 0.96), xycoords=("data", "axes fraction"),
                            arrowprops=dict(arrowstyle="->", color="0.3"))  # fmt: skip
        ax.plot([], [], styles[i % 4], color="0.3", label=f"run-{run.direction}"
                + (f", jumps at {', '.join(f'{v:.0f}' if design is not None else f'{v:.3f}' for v in xs)}"
                   if len(jumps) else ""))  # fmt: skip
    ax.set_yscale("log")
    ax.set(xlabel=xlabel, ylabel="amplitude" + unit)
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3, which="both")
    fig.suptitle(title or "Waterfall of the dynamic transmission error (order tracking)")
    return fig
