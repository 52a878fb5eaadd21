"""Result files of the searches: the generic layout ([`write_result`][], [`read_result`][])
and the kinds `"boundary"` ([`gearjax.Boundary`][]) and `"optimize"`
([`gearjax.OptimizeResult`][]) written in it."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping

import h5py
import numpy as np

from .._model import GearParams
from ..errors import DamagedFile
from ._atomic import part_path, publish
from ._header import damaged_error, open_gearjax, params_from_attrs, settings_from_attrs, write_header
from ._paths import check_new_output, check_output_path

#: The arrays of an optimisation's `before`/`after` orbit records (stored as datasets;
#: the rest of a record is a JSON attribute).
RECORD_ARRAYS = ("ts", "ys", "poincare")


def write_result(path, kind: str, params, settings, arrays: Mapping[str, object], attrs: Mapping[str, object], *,
                 overwrite: bool = False, command_line: str | None = None) -> None:
    """Write a result file of `kind` ("boundary", "optimize"), atomically: the common
    header, the scalar `attrs` (JSON-encoded when not a number or a string) and the
    `arrays` (a name with "/" makes groups, e.g. "after/ys"). `path` must name an
    `.h5`/`.hdf5` file, and an existing one is replaced only with `overwrite`."""
    path = check_output_path(path)
    check_new_output(path, overwrite=overwrite)
    tmp = part_path(path)
    try:
        with h5py.File(tmp, "w") as f:
            write_header(f, kind, params, settings, command_line=command_line)
            for k, v in attrs.items():
                f.attrs[k] = v if isinstance(v, str | int | float | np.number) else json.dumps(v)
            for k, v in arrays.items():
                a = np.asarray(v)
                if a.dtype.kind in "US":
                    a = a.astype(h5py.string_dtype())
                f.create_dataset(k, data=a)
        publish(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise


def read_result(path, kind: str) -> dict:
    """Read a file written by [`write_result`][]: `arrays` (name to array, groups
    flattened with "/"), `attrs`, `params` (a `GearParams`) and `settings`."""
    with open_gearjax(path, kind=kind) as f:
        try:
            arrays = {}

            def take(name, obj):
                if isinstance(obj, h5py.Dataset):
                    a = obj[...]
                    arrays[name] = a.astype(str) if a.dtype.kind == "O" else a

            f.visititems(take)
            attrs = dict(f.attrs)
            params = GearParams(**params_from_attrs(attrs))
            settings = settings_from_attrs(attrs)
        except (KeyError, OSError, TypeError, ValueError) as e:
            raise damaged_error(path, e) from None
    return {"arrays": arrays, "attrs": attrs, "params": params, "settings": settings}


def _missing(path, e: KeyError) -> DamagedFile:
    return DamagedFile(f"{path} is damaged or incomplete: {e} is missing")


def write_boundary(result, path, *, overwrite: bool = False, command_line: str | None = None) -> None:
    """Write a [`gearjax.Boundary`][] to the HDF5 file `path` (kind `"boundary"`,
    ``docs/hdf5.md``; `.h5`/`.hdf5`, an existing file only with `overwrite`)."""
    from .._integrate import SolverSettings

    b = result
    arrays = {"points": b.points, "multipliers": b.multipliers, "margins": b.margins,
              "kinds": np.array(b.kinds, dtype=object).astype(str), "bounds": b.bounds}  # fmt: skip
    attrs = {"names": list(b.names), "evaluations": int(b.evaluations), "period": int(b.period),
             "integrations": int(b.integrations), "stop": b.stop, "seconds": float(b.seconds)}  # fmt: skip
    write_result(path, "boundary", b.params or GearParams(), b.settings or SolverSettings(), arrays, attrs,
                 overwrite=overwrite, command_line=command_line)


def read_boundary(path, cls=None):
    """Read a boundary file written by [`write_boundary`][], as a [`gearjax.Boundary`][]
    (or `cls`)."""
    if cls is None:
        from .._search import Boundary as cls
    r = read_result(path, "boundary")
    a, at = r["arrays"], r["attrs"]
    try:
        return cls(names=tuple(json.loads(at["names"])), points=a["points"], multipliers=a["multipliers"],
                   kinds=tuple(str(k) for k in a["kinds"]), margins=a["margins"],
                   evaluations=int(at["evaluations"]), integrations=int(at["integrations"]), stop=str(at["stop"]),
                   bounds=a["bounds"], period=int(at["period"]), params=r["params"], settings=r["settings"],
                   seconds=float(at["seconds"]))  # fmt: skip
    except KeyError as e:
        raise _missing(path, e) from None


def write_optimize(result, path, *, overwrite: bool = False, command_line: str | None = None) -> None:
    """Write a [`gearjax.OptimizeResult`][] to the HDF5 file `path` (kind `"optimize"`,
    ``docs/hdf5.md``; `.h5`/`.hdf5`, an existing file only with `overwrite`)."""
    from .._integrate import SolverSettings

    r = result
    arrays = {"x": r.x, "x0": r.x0, "objective": r.objective, "margin": r.margin,
              "feasible": r.feasible, "history": r.history, "bounds": r.bounds,
              "values": r.values if r.values is not None else np.zeros((len(r.x), 0))}  # fmt: skip
    attrs = {"names": list(r.names), "units": list(r.units), "fields": list(r.fields),
             "objective": r.objective_name, "min_margin": float(r.min_margin),
             "verified": list(r.verified), "evaluations": int(r.evaluations), "seconds": float(r.seconds),
             "steps": int(r.history.shape[0] - 1),
             "space": "SI" if any(u for u in r.units) else "dimensionless"}  # fmt: skip
    if r.design is not None:
        attrs["design"] = {f.name: getattr(r.design, f.name) for f in dataclasses.fields(r.design)}
    for which in ("before", "after"):
        rec = getattr(r, which)
        if rec is None:
            continue
        for k in RECORD_ARRAYS:
            arrays[f"{which}/{k}"] = rec[k]
        attrs[which] = {k: v for k, v in rec.items() if k not in RECORD_ARRAYS}
    write_result(path, "optimize", r.base or GearParams(), r.settings or SolverSettings(), arrays, attrs,
                 overwrite=overwrite, command_line=command_line)


def read_optimize(path, cls=None):
    """Read an optimisation file written by [`write_optimize`][], as a
    [`gearjax.OptimizeResult`][] (or `cls`)."""
    from .._design import GearDesign

    if cls is None:
        from .._search import OptimizeResult as cls
    r = read_result(path, "optimize")
    a, at = r["arrays"], r["attrs"]
    try:
        recs = {}
        for which in ("before", "after"):
            if which in at:
                recs[which] = {**json.loads(at[which]), **{k: a[f"{which}/{k}"] for k in RECORD_ARRAYS}}
        design = None
        if "design" in at:
            d = json.loads(at["design"])
            design = GearDesign(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})
        return cls(names=tuple(json.loads(at["names"])), objective_name=str(at["objective"]), x=a["x"],
                   x0=a["x0"], objective=a["objective"], margin=a["margin"], feasible=a["feasible"].astype(bool),
                   history=a["history"], verified=tuple(json.loads(at["verified"])),
                   evaluations=int(at["evaluations"]), units=tuple(json.loads(at["units"])), bounds=a["bounds"],
                   min_margin=float(at["min_margin"]), fields=tuple(json.loads(at["fields"])), values=a["values"],
                   before=recs.get("before"), after=recs.get("after"), base=r["params"], design=design,
                   settings=r["settings"], seconds=float(at["seconds"]))  # fmt: skip
    except KeyError as e:
        raise _missing(path, e) from None
