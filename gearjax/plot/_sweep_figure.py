"""The natural figure of a sweep ([`gearjax.SweepResult`][], or `gearjax._io.read_sweep`'s dict)."""

from __future__ import annotations

import numpy as np

from .._model import STATE_LABELS
from ._bifurcation import bifurcation_figure, classified_bifurcation_figure
from ._labels import QUANTITY_LABELS, component_index, param_label
from ._maps import class_map_figure, map_figure, sample_map_figure
from ._mpl import plt


def sweep_of(data):
    """`(result, label)` of a sweep given as a [`gearjax.SweepResult`][] (as
    [`gearjax.load`][] reads it; its label the file's name), a `(label, result)` pair,
    or the dict of `gearjax._io.read_sweep` (its label `data["label"]`, if any); the
    result with its axis after the points ([`gearjax.SweepResult.with_second_axis`][])."""
    from .._sweep import SweepResult

    if isinstance(data, tuple) and len(data) == 2 and isinstance(data[0], str):
        return sweep_of(data[1])[0], data[0]
    if isinstance(data, SweepResult):
        if data.spec is None or data.poincare is None:
            raise ValueError("the sweep result has no samples in memory (or no spec): load it with gearjax.load")
        from pathlib import Path

        return data.with_second_axis(), "" if data.path is None else Path(data.path).stem
    return SweepResult.from_data(data).with_second_axis(), data.get("label", "")

def analysis_first(analysis, keys) -> dict:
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
    from .._model import GearParams, mesh_deflection

    r, _ = sweep_of(data)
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
        model = r.spec.model if r.spec is not None else "full"
        return np.asarray(mesh_deflection(y, GearParams(**base), model))
    if name not in STATE_LABELS:
        raise ValueError(f"unknown quantity {name!r}; use a state name ({', '.join(STATE_LABELS[:17])}, ...) or lam")
    c = STATE_LABELS.index(name)
    if c not in comps:
        raise ValueError(f"state entry {name!r} was not recorded in this sweep")
    return r.poincare[..., comps.index(c)]

def axis_of(r):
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
    from .._analysis import distinct_points

    data, own_label = sweep_of(data)
    own_label = own_label if label is None else label
    spec = data.spec
    comps = list(data.components)
    ci = component_index(comps, component)
    names = list(data.values)
    second = spec.second_axis or "initial_condition"
    samples = data.poincare[..., ci]
    cname = STATE_LABELS[comps[ci]]
    hints = spec.labels or {}
    qs = list(quantities or hints.get("quantities") or [cname])
    if analysis is not None and not overlay and len(qs) == 1:
        samples, cname = sweep_quantity(data, qs[0]), qs[0]
        first = analysis_first(analysis, ("motion", "motion_period", "lyapunov"))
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
        xvals, xname, xlabel = axis_of(data)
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
            ov = [(axis_of(o)[0], sweep_quantity(o, q), lab) for o, lab in map(sweep_of, overlay or ())]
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
