"""HDF5 files of gearjax results. The only module that imports h5py."""

from __future__ import annotations

import datetime
import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np

from ._model import PARAM_NAMES, STATE_LABELS, GearParams

FORMAT = "gearjax"
FORMAT_VERSION = 1


def versions() -> dict[str, str]:
    """Versions of gearjax and the libraries that produce its numbers."""
    import diffrax
    import jax

    from . import __version__

    return {
        "gearjax": __version__,
        "jax": jax.__version__,
        "diffrax": diffrax.__version__ if hasattr(diffrax, "__version__") else "unknown",
        "numpy": np.__version__,
        "h5py": h5py.__version__,
    }


def git_commit() -> str:
    """The commit of the gearjax checkout, or '' when not in a git checkout."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
        )
    except (OSError, subprocess.SubprocessError):
        return ""
    return out.stdout.strip() if out.returncode == 0 else ""


def provenance_attrs() -> dict[str, str]:
    attrs = {f"version_{k}": v for k, v in versions().items()}
    attrs["git_commit"] = git_commit()
    attrs["created"] = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    attrs["command_line"] = " ".join(sys.argv)
    return attrs


def params_to_attrs(params: GearParams, skip=()) -> dict[str, object]:
    """Fixed (scalar) parameters as `param_<name>` attributes."""
    out = {}
    for name in PARAM_NAMES:
        if name in skip:
            continue
        v = np.asarray(getattr(params, name))
        out[f"param_{name}"] = v.item() if v.ndim == 0 else v
    return out


def params_from_attrs(attrs) -> dict[str, object]:
    return {k[len("param_") :]: np.asarray(v) for k, v in attrs.items() if k.startswith("param_")}


def settings_to_attrs(settings) -> dict[str, object]:
    return {
        f"solver_{f}": getattr(settings, f)
        for f in ("method", "steps_per_period", "max_step", "rtol", "atol", "max_steps", "divergence", "dtype")
    }


def settings_from_attrs(attrs):
    from ._solve import SolverSettings

    kw = {k[len("solver_") :]: v for k, v in attrs.items() if k.startswith("solver_")}
    conv = {}
    for k, v in kw.items():
        v = v.item() if hasattr(v, "item") else v
        conv[k] = v.decode() if isinstance(v, bytes) else v
    return SolverSettings(**conv)


def write_orbit(path, orbit, *, n_transient: int = 0) -> None:
    """Write an [`Orbit`][] (one parameter point's time history) to HDF5."""
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    with h5py.File(tmp, "w") as f:
        f.attrs["format"] = FORMAT
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["kind"] = "orbit"
        f.attrs.update(provenance_attrs())
        f.attrs.update(params_to_attrs(orbit.params))
        f.attrs.update(settings_to_attrs(orbit.settings))
        f.attrs["n_transient"] = n_transient
        f.attrs["samples_per_period"] = orbit.samples_per_period
        f.attrs["status"] = int(orbit.status)
        f.attrs["state_names"] = json.dumps(STATE_LABELS)
        opts = dict(compression="gzip", compression_opts=4)
        ts = f.create_dataset("ts", data=np.asarray(orbit.ts), **opts)
        ts.attrs["description"] = "dimensionless time tau = omega_n t"
        ys = f.create_dataset("ys", data=np.asarray(orbit.ys), **opts)
        ys.attrs["description"] = "state at ts (MODEL.md order)"
        pc = f.create_dataset("poincare", data=np.asarray(orbit.poincare), **opts)
        pc.attrs["description"] = "state at the end of each mesh period"
        for ds, dims in ((ys, ("sample", "state")), (pc, ("period", "state"))):
            ds.attrs["dims"] = json.dumps(dims)
    tmp.replace(path)


def read_orbit(path) -> dict:
    """Read an orbit file: `ts`, `ys`, `poincare`, `params` (a `GearParams`), `attrs`."""
    with open_gearjax(path, kind="orbit") as f:
        out = {k: f[k][...] for k in ("ts", "ys", "poincare")}
        attrs = dict(f.attrs)
    out["params"] = GearParams(**params_from_attrs(attrs))
    out["attrs"] = attrs
    return out


class NotAGearjaxFile(ValueError):
    pass


def open_gearjax(path, kind: str | None = None, mode: str = "r") -> h5py.File:
    """Open an HDF5 file written by gearjax, with a clear error when it is not one."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such file: {path}")
    try:
        f = h5py.File(path, mode)
    except OSError as e:
        raise NotAGearjaxFile(f"{path} is not an HDF5 file ({e})") from None
    if f.attrs.get("format") != FORMAT:
        f.close()
        raise NotAGearjaxFile(f"{path} is an HDF5 file but not a gearjax file")
    if kind is not None and f.attrs.get("kind") != kind:
        found = f.attrs.get("kind")
        f.close()
        raise NotAGearjaxFile(f"{path} holds a gearjax {found!r}, not a {kind!r}")
    return f
