"""Orbit files (`gearjax orbit`): one parameter point's time history."""

from __future__ import annotations

import json

import h5py
import numpy as np

from .._model import STATE_LABELS, GearParams
from ._atomic import part_path, publish
from ._header import damaged_error, open_gearjax, params_from_attrs, write_header
from ._paths import check_new_output, check_output_path


def write_orbit(path, orbit, *, n_transient: int = 0, command_line: str | None = None,
                overwrite: bool = False) -> None:
    """Write an [`Orbit`][] (one parameter point's time history) to HDF5, atomically
    (`.h5`/`.hdf5`; an existing file only with `overwrite`)."""
    path = check_output_path(path)
    check_new_output(path, overwrite=overwrite)
    tmp = part_path(path)
    try:
        with h5py.File(tmp, "w") as f:
            write_header(f, "orbit", orbit.params, orbit.settings.replace(kernel="jax"),  # simulate's step
                          command_line=command_line)
            f.attrs["n_transient"] = n_transient
            f.attrs["samples_per_period"] = orbit.samples_per_period
            f.attrs["status"] = int(orbit.status)
            f.attrs["state_names"] = json.dumps(STATE_LABELS)
            opts = dict(compression="gzip", compression_opts=4)
            ts = f.create_dataset("ts", data=np.asarray(orbit.ts), **opts)
            ts.attrs["description"] = "dimensionless time tau = omega_n t"
            ys = f.create_dataset("ys", data=np.asarray(orbit.ys), **opts)
            ys.attrs["description"] = "state at ts (docs/model.md order)"
            pc = f.create_dataset("poincare", data=np.asarray(orbit.poincare), **opts)
            pc.attrs["description"] = "state at the end of each mesh period"
            for ds, dims in ((ys, ("sample", "state")), (pc, ("period", "state"))):
                ds.attrs["dims"] = json.dumps(dims)
        publish(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise


def read_orbit(path) -> dict:
    """Read an orbit file: `ts`, `ys`, `poincare`, `params` (a `GearParams`), `attrs`."""
    with open_gearjax(path, kind="orbit") as f:
        try:
            out = {k: f[k][...] for k in ("ts", "ys", "poincare")}
        except (KeyError, OSError) as e:
            raise damaged_error(path, e) from None
        attrs = dict(f.attrs)
    out["params"] = GearParams(**params_from_attrs(attrs))
    out["attrs"] = attrs
    return out
