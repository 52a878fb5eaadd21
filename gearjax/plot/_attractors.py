"""Figures of coexisting attractors: a basin image ([`gearjax.Basins`][]), the fractions
of one point's attractors, and fractions along a sweep."""

from __future__ import annotations

import numpy as np

from ._labels import param_label
from ._mpl import plt

_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive",
            "tab:cyan", "0.6")  # fmt: skip


def _legend_names(att) -> list[str]:
    from .._integrate import CONTACT_REGIMES

    out = []
    for i, name in enumerate(att.names()):
        reg = CONTACT_REGIMES[int(att.regime[i])] if att.regime[i] >= 0 else "?"
        out.append(f"{i}: {name}, {reg} ({100 * att.fractions[i]:.1f} %)")
    return out


def basin_figure(b, *, title: str = ""):
    """The basin image of a [`gearjax.Basins`][]: one colour per attractor (grey where the
    integration diverged or failed), the Poincare points on top of each attractor that
    holds 1 % of the starts or more (where both axes are recorded; the axes widen to show
    them), and a legend naming each attractor's class, contact regime and fraction."""
    from matplotlib.colors import ListedColormap

    from .._model import STATE_LABELS

    att = b.attractors
    k = len(att)
    colours = ["0.85"] + [_COLOURS[i % len(_COLOURS)] for i in range(k)]
    fig, ax = plt.subplots(figsize=(9, 7.5), constrained_layout=True)
    ax.imshow(np.asarray(b.image) + 1, origin="lower", aspect="auto", cmap=ListedColormap(colours),
              vmin=-0.5, vmax=k + 0.5, interpolation="nearest",
              extent=(b.x[0], b.x[-1], b.y[0], b.y[-1]))  # fmt: skip
    comps = list(att.components)
    ia, ib = (STATE_LABELS.index(a) for a in b.axes)
    names = _legend_names(att)
    for i in range(k):
        ax.plot([], [], "s", ms=10, color=colours[i + 1], label=names[i])
        if ia in comps and ib in comps and att.fractions[i] >= 0.01:
            pts = att.poincare[i]
            ax.plot(pts[:, comps.index(ia)], pts[:, comps.index(ib)], "o", ms=7, mfc=colours[i + 1], mec="k",
                    mew=1.0, zorder=3)  # fmt: skip
    if att.failed_fraction:
        ax.plot([], [], "s", ms=10, color=colours[0], label=f"diverged or failed ({100 * att.failed_fraction:.1f} %)")
    # the axes hold the slice and every attractor's Poincare points (which may lie outside it)
    xs, ys = [b.x[0], b.x[-1]], [b.y[0], b.y[-1]]
    major = [i for i in range(k) if att.fractions[i] >= 0.01]  # the attractors of 1 % of the starts or more
    if ia in comps and ib in comps and major:
        pts = np.concatenate([att.poincare[i] for i in major])
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        xs += [float(pts[:, comps.index(ia)].min()), float(pts[:, comps.index(ia)].max())]
        ys += [float(pts[:, comps.index(ib)].min()), float(pts[:, comps.index(ib)].max())]
    pad_x, pad_y = 0.03 * (max(xs) - min(xs)), 0.03 * (max(ys) - min(ys))
    ax.set(xlabel=b.axes[0], ylabel=b.axes[1], xlim=(min(xs) - pad_x, max(xs) + pad_x),
           ylim=(min(ys) - pad_y, max(ys) + pad_y))
    if xs[2:] and (min(xs) < b.x[0] or max(xs) > b.x[-1] or min(ys) < b.y[0] or max(ys) > b.y[-1]):
        ax.add_patch(plt.Rectangle((b.x[0], b.y[0]), b.x[-1] - b.x[0], b.y[-1] - b.y[0], fill=False, ec="k",
                                   lw=0.8))  # fmt: skip
    p = att.params
    ax.set_title(title or f"Basins of attraction at omega = {float(p.omega):.4g} ({len(b.x)} x {len(b.y)} initial "
                          f"conditions, {att.n_transient} + {att.n_record} periods)\nmarkers: the Poincaré points "
                          "of each attractor of 1 % or more")  # fmt: skip
    ax.legend(loc="upper right", fontsize=8, framealpha=0.9)
    return fig


def fractions_figure(values, fractions, names, *, name: str, title: str = "", impact=None):
    """Stacked attractor fractions along a 1-D sweep: `fractions` `(points, k)` (NaN for
    attractors a point does not have), `names` `(points, k)` their class labels; with
    `impact` `(points,)`, the fraction of initial conditions in impacting motion as a
    line on top."""
    values = np.asarray(values, float)
    f = np.nan_to_num(np.asarray(fractions, float))
    fig, ax = plt.subplots(figsize=(11, 5), constrained_layout=True)
    labels = sorted({n for row in names for n in row if n}, key=lambda s: (not s.startswith("period-"), s))
    colours = {lab: _COLOURS[i % len(_COLOURS)] for i, lab in enumerate(labels)}
    bottom = np.zeros(len(values))
    width = np.gradient(values) if len(values) > 1 else np.ones(1)
    shown = set()
    for j in range(f.shape[1]):
        col = [colours.get(names[i][j], "0.8") for i in range(len(values))]
        ax.bar(values, f[:, j], width=width, bottom=bottom, color=col, linewidth=0, align="center")
        bottom += f[:, j]
        shown |= {names[i][j] for i in range(len(values)) if names[i][j] and f[i, j] > 0}
    from matplotlib.patches import Patch

    handles = [Patch(color=colours[lab], label=lab) for lab in labels if lab in shown]
    if impact is not None:
        handles += ax.plot(values, impact, "k-", lw=1.5, label="fraction in impacting motion")
    ax.set(xlabel=param_label(name), ylabel="fraction of initial conditions", ylim=(0, 1.02),
           title=title or "Attractor fractions along the sweep (each bar: one point's attractors, stacked)")
    ax.legend(handles=handles, loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8)
    return fig


def attractors_figure(att, *, title: str = ""):
    """The attractors of one point ([`gearjax.Attractors`][]): each one's Poincare set in
    the (X, X') plane, and the fraction of initial conditions on each with its standard
    error."""
    comps = list(att.components)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 5.5), constrained_layout=True,
                                 gridspec_kw={"width_ratios": (3, 2)})  # fmt: skip
    names = _legend_names(att)
    ix, iv = comps.index(0), comps.index(17)
    for i in range(len(att)):
        pts = att.poincare[i]
        ax.plot(pts[:, ix], pts[:, iv], "o", ms=4, color=_COLOURS[i % len(_COLOURS)], label=names[i])
    ax.set(xlabel="X", ylabel="dX/dτ", title="Poincaré sets")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    k = np.arange(len(att))
    bx.bar(k, att.fractions, yerr=att.errors, color=[_COLOURS[i % len(_COLOURS)] for i in k], capsize=4)
    bx.set_xticks(k, [n.split(":")[0] + ": " + att.names()[i] for i, n in enumerate(names)], rotation=20, fontsize=8)
    bx.set(ylabel="fraction of initial conditions", ylim=(0, 1), title=f"{len(att.labels)} initial conditions")
    p = att.params
    fig.suptitle(title or f"Attractors at omega = {float(p.omega):.4g} ({att.n_transient} + {att.n_record} periods)")
    return fig


def impact_map_figure(xv, yv, impact, back=None, *, xname: str, yname: str, title: str = ""):
    """2-D maps of the fraction of initial conditions that end in impacting motion
    (`impact` `(len(xv), len(yv))`, from [`gearjax.attractor_fractions`][]: the
    probability of rattle over two parameters) and, with `back`, in motion that strikes
    the back flank."""
    panels = [("impacting motion (single- or double-sided)", impact)] + ([] if back is None else
                                                                        [("back-flank impacts", back)])
    fig, axs = plt.subplots(1, len(panels), figsize=(8 * len(panels), 6.5), constrained_layout=True, squeeze=False)
    for ax, (what, v) in zip(axs[0], panels):
        m = ax.pcolormesh(np.asarray(xv), np.asarray(yv), np.asarray(v, float).T, cmap="magma", vmin=0, vmax=1,
                          shading="nearest", rasterized=True)  # fmt: skip
        fig.colorbar(m, ax=ax, label=f"fraction of initial conditions: {what}")
        ax.set(xlabel=param_label(xname), ylabel=param_label(yname))
    fig.suptitle(title or "Probability of impacts from random starts (each point: its initial conditions' attractors)")
    return fig


def sweep_attractors_figure(result, fractions, *, title: str = ""):
    """The attractors of an analysed sweep with several initial conditions: stacked
    fractions along a 1-D sweep, the map of the impacting fraction over a 2-D grid."""
    from .._analysis import motion_label
    from ._sweep_figure import sweep_of

    r, _ = sweep_of(result)
    names = list(r.values)
    if len(names) == 1:
        k = fractions["motion"].shape[1]
        labels = [[motion_label(int(fractions["motion"][i, j]), int(fractions["period"][i, j]))
                   if fractions["motion"][i, j] >= 0 else "" for j in range(k)]
                  for i in range(len(fractions["count"]))]  # fmt: skip
        return fractions_figure(r.values[names[0]], fractions["fraction"], labels, name=names[0], title=title,
                                impact=fractions["impact_fraction"])  # fmt: skip
    if r.spec.mode == "grid" and len(names) == 2:
        shape = r.spec.grid_shape
        return impact_map_figure(np.asarray(r.spec.vary[names[0]]), np.asarray(r.spec.vary[names[1]]),
                                 fractions["impact_fraction"].reshape(shape),
                                 fractions["back_impact_fraction"].reshape(shape), xname=names[0], yname=names[1],
                                 title=title)  # fmt: skip
    raise ValueError("attractor figures are for 1-D sweeps and 2-D grids")


def attractor_continuation_figure(ac, *, title: str = ""):
    """Attractors followed across a parameter ([`gearjax.AttractorContinuation`][]): the
    stacked fractions of the fresh starts on each attractor (each id keeps its colour
    along the parameter), and beneath, each attractor's Poincare set in X at every value
    in the same colour (the brute-force diagram with its attractors told apart); births,
    deaths and mergers marked."""
    v = np.asarray(ac.values, float)
    order = np.argsort(v)
    v = v[order]
    f = np.asarray(ac.fractions, float)[order]
    k = f.shape[1]
    if k <= len(_COLOURS):
        colours = [_COLOURS[j] for j in range(k)]
    else:  # more ids than the ten colours: distinct colours from a wider map, none repeated
        cmap = plt.get_cmap("tab20" if k <= 20 else "gist_ncar")
        colours = [cmap(j / max(k - 1, 1)) if k > 20 else cmap(j) for j in range(k)]
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(11, 8), sharex=True, constrained_layout=True,
                                 gridspec_kw={"height_ratios": (2, 3)})  # fmt: skip
    ax.stackplot(v, np.nan_to_num(f).T, colors=colours, alpha=0.85, step=None)
    comps = list(ac.components)
    ix = comps.index(0)
    names = ac.names()
    for j in range(k):
        at = np.where(np.isfinite(f[:, j]))[0]
        if not len(at):
            continue
        seen = []
        for i in at:
            name = names[int(order[i]), j]
            if name not in seen:
                seen.append(name)
        lab = f"{j}: {', '.join(seen[:3])}" + (", ..." if len(seen) > 3 else "")
        pts = np.asarray(ac.poincare, float)[order][:, j, :, ix]  # (m, n_record)
        xs = np.repeat(v[:, None], pts.shape[1], axis=1)
        ok = np.isfinite(pts)
        bx.plot(xs[ok], pts[ok], ".", ms=2.5, color=colours[j], label=lab)
    named = len(ac.events) <= 12  # more would overprint: the lines alone
    for e in ac.events:
        for axis in (ax, bx):
            axis.axvline(e.value, color="0.3", lw=0.8, ls=":" if e.kind == "birth" else "--")
        if named:
            ax.annotate(f"{e.kind} {e.id}" + (f"→{e.into}" if e.kind == "merger" else ""), (e.value, 1.0),
                        textcoords="offset points", xytext=(2, -10), fontsize=7, rotation=90, va="top")  # fmt: skip
    ax.set(ylabel="fraction of starts", ylim=(0, 1.0),
           title=title or f"Attractors followed over {ac.name} ({ac.n_starts} starts per value, model {ac.model})")
    bx.set(xlabel=param_label(ac.name), ylabel="X at the Poincaré section")
    bx.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8, markerscale=4, title="attractor")
    bx.grid(alpha=0.3)
    return fig
