"""Files of kinds `"attractors"` and `"basins"`: a [`gearjax.Attractors`][] and a
[`gearjax.Basins`][] (with its attractors), in the generic result layout
([`write_result`][])."""

from __future__ import annotations

import json

import numpy as np

from ._result_file import _missing, read_result, write_result

#: The datasets of an attractor set.
ATTRACTOR_ARRAYS = ("motion", "period", "regime", "dynamic_factor", "lyapunov", "max_multiplier", "states",
                    "poincare", "labels", "fractions", "errors", "ics")  # fmt: skip


def _attractor_parts(a, prefix=""):
    arrays = {f"{prefix}{k}": np.asarray(getattr(a, k)) for k in ATTRACTOR_ARRAYS}
    attrs = {"failed_fraction": float(a.failed_fraction), "n_transient": int(a.n_transient),
             "n_record": int(a.n_record), "components": list(a.components), "tol": float(a.tol),
             "set_tol": float(a.set_tol)}  # fmt: skip
    return arrays, attrs


def _attractors_from(arrays, attrs, params, settings, prefix=""):
    from .._analysis import Attractors

    return Attractors(
        **{k: arrays[f"{prefix}{k}"] for k in ATTRACTOR_ARRAYS}, failed_fraction=float(attrs["failed_fraction"]),
        params=params, n_transient=int(attrs["n_transient"]), n_record=int(attrs["n_record"]),
        components=tuple(json.loads(attrs["components"])), tol=float(attrs["tol"]), set_tol=float(attrs["set_tol"]),
        settings=settings,
    )  # fmt: skip


def write_attractors(result, path, *, overwrite: bool = False, command_line: str | None = None, settings=None):
    """Write a [`gearjax.Attractors`][] to `path` (kind `"attractors"`, ``docs/hdf5.md``)."""
    from .._integrate import SolverSettings

    arrays, attrs = _attractor_parts(result)
    write_result(path, "attractors", result.params, settings or result.settings or SolverSettings(), arrays, attrs,
                 overwrite=overwrite, command_line=command_line)  # fmt: skip


def read_attractors(path):
    """Read an attractors file written by [`write_attractors`][]."""
    r = read_result(path, "attractors")
    try:
        return _attractors_from(r["arrays"], r["attrs"], r["params"], r["settings"])
    except KeyError as e:
        raise _missing(path, e) from None


def write_basins(result, path, *, overwrite: bool = False, command_line: str | None = None, settings=None):
    """Write a [`gearjax.Basins`][] to `path` (kind `"basins"`, ``docs/hdf5.md``): the image,
    its axes and grid, and its attractors under `attractors/`."""
    from .._integrate import SolverSettings

    arrays, attrs = _attractor_parts(result.attractors, "attractors/")
    arrays.pop("attractors/ics")  # the grid gives them
    arrays.update({"image": result.image, "x": result.x, "y": result.y, "state": result.state})
    attrs["axes"] = list(result.axes)
    settings = settings or result.attractors.settings or SolverSettings()
    write_result(path, "basins", result.attractors.params, settings, arrays, attrs,
                 overwrite=overwrite, command_line=command_line)  # fmt: skip


def read_basins(path):
    """Read a basins file written by [`write_basins`][]."""
    from .._analysis import Basins
    from .._model import STATE_LABELS

    r = read_result(path, "basins")
    a, at = r["arrays"], r["attrs"]
    try:
        axes = tuple(json.loads(at["axes"]))
        X, Y = np.meshgrid(a["x"], a["y"])
        ics = np.tile(a["state"], (X.size, 1))
        ics[:, STATE_LABELS.index(axes[0])] = X.ravel()
        ics[:, STATE_LABELS.index(axes[1])] = Y.ravel()
        a = {**a, "attractors/ics": ics}
        att = _attractors_from(a, at, r["params"], r["settings"], "attractors/")
        return Basins(image=a["image"], axes=axes, x=a["x"], y=a["y"], state=a["state"], attractors=att)
    except KeyError as e:
        raise _missing(path, e) from None
