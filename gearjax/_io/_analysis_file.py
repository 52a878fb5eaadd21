"""The analysis of a sweep (`gearjax analyse`) in its file: per-point datasets of
motion classes, periods, multipliers, bifurcation kinds and Lyapunov exponents."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ._atomic import kill_after
from ._header import open_gearjax
from ._points import add_point_datasets, read_point_dataset, remove_point_datasets, write_point_dataset

ANALYSIS_DATASETS = {
    "motion": ("i1", -1, "motion class: index into the attribute 'names' (-1 not analysed)"),
    "motion_period": ("i2", 0, "period in mesh periods (periodic points; for not-settled ones the period approached)"),
    "max_multiplier": ("f8", np.nan, "largest Floquet multiplier modulus of the point's periodic orbit (NaN: none)"),
    "bifurcation": ("i1", -1, "type of the critical multiplier: 0 fold, 1 period-doubling, 2 Neimark-Sacker"),
    "lyapunov": ("f8", np.nan, "largest Lyapunov exponent per unit of dimensionless time tau"),
    "approached": ("i1", 0, "how the class was reached: 0 the samples alone, 1 the orbit approached found by "
                            "shooting, 2 the samples repeating after a longer integration (attribute 'names')"),
    "approach_distance": ("f8", np.nan, "approached by shooting: the last sample's distance to the orbit, relative "
                                        "to the attractor's size (NaN otherwise)"),
    "extended_periods": ("i4", 0, "mesh periods integrated beyond the sweep's to resolve the point"),
    "orbit_state": ("f8", np.nan, "the state on the point's periodic orbit at the section, 34 entries (NaN: none)"),
}
"""The analysis's per-point datasets: name to (dtype, fill value, description)."""

#: Datasets of [`ANALYSIS_DATASETS`][] with axes after the point's (and its second axis's).
_TRAILING = {"orbit_state": ((34,), ("full_state",))}
#: Datasets added after the first release of the analysis: files analysed before lack them.
_LATER = ("approached", "approach_distance", "extended_periods", "orbit_state")


def prepare_analysis(path, *, options: dict, motion_names, n_second: int, second_axis: str,
                     redo: bool = False) -> None:
    """Add the analysis datasets to a sweep file ([`add_point_datasets`][]), or keep
    them to resume an analysis made with the same `options`. One made with other
    options is refused unless `redo`, which replaces it."""
    path = Path(path)
    with open_gearjax(path, kind="sweep") as f:
        old = f["motion"].attrs.get("analysis_options") if "motion" in f else None
    if old is not None and json.loads(old) != options:
        if not redo:
            raise ValueError(f"{path} already holds an analysis made with other options ({old}); "
                             "use --overwrite to replace it")  # fmt: skip
    if old is not None and (redo or json.loads(old) != options):
        remove_point_datasets(path, list(ANALYSIS_DATASETS))
    shape = () if n_second == 1 else (n_second,)
    dims = () if n_second == 1 else (second_axis,)
    specs = {}
    for name, (dtype, fill, desc) in ANALYSIS_DATASETS.items():
        attrs = {"description": desc}
        if name == "motion":
            attrs.update(names=json.dumps(list(motion_names)), analysis_options=json.dumps(options))
        if name == "bifurcation":
            attrs["names"] = json.dumps(["fold", "period-doubling", "Neimark-Sacker"])
        if name == "approached":
            attrs["names"] = json.dumps(["samples", "shooting", "integration"])
        extra, extra_dims = _TRAILING.get(name, ((), ()))
        specs[name] = dict(shape=shape + extra, dtype=dtype, fill=fill, attrs=attrs, dims=dims + extra_dims)
    add_point_datasets(path, specs)


def write_analysis(path, points, results: dict, commit: bool = False) -> None:
    """Write analysis results of whole points (arrays of `(len(points), *trailing)`),
    crash-safely ([`write_point_dataset`][]), `lyapunov` last: a point whose
    `lyapunov` is written has all its batch's results. `commit` counts an analysis
    chunk (for fault injection in tests)."""
    names = [n for n in ANALYSIS_DATASETS if n in results and n != "lyapunov"]
    names += ["lyapunov"] if "lyapunov" in results else []
    for name in names:
        write_point_dataset(path, name, np.asarray(points), results[name])
    if commit:
        # Fault injection for tests (GEARJAX_FAULT_KILL_AFTER_ANALYSIS_CHUNKS=K): SIGKILL
        # after the K-th committed analysis chunk, at a deterministic point.
        kill_after("analysis chunk", "GEARJAX_FAULT_KILL_AFTER_ANALYSIS_CHUNKS")


def read_analysis_arrays(path) -> dict:
    """The analysis datasets as they stand, with `<name>_written` masks (also of an
    unfinished analysis); empty when the file has none."""
    out = {}
    with open_gearjax(path, kind="sweep") as f:
        present = [n for n in ANALYSIS_DATASETS if n in f]
    for name in present:
        out[name], out[f"{name}_written"] = read_point_dataset(path, name)
    return out


def read_analysis(path) -> dict | None:
    """The analysis of a sweep file (None when it has none): the datasets, `names`
    (the motion classes), `done` (per point: its class is written, the last step)
    and `options`."""
    arrays = read_analysis_arrays(path)
    if "motion" not in arrays:
        return None
    with open_gearjax(path, kind="sweep") as f:
        names = json.loads(f["motion"].attrs["names"])
        options = json.loads(f["motion"].attrs["analysis_options"])
    out = {n: arrays.get(n) if n in _LATER else arrays[n] for n in ANALYSIS_DATASETS}
    out.update(names=names, options=options, done=arrays["motion_written"])
    return out
