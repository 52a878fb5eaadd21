"""The header every gearjax file carries: the format marker, provenance (versions, git
commit, creation time, command line), the parameters and the solver settings as root
attributes; and opening a file as a gearjax file of a given kind. See ``docs/hdf5.md``.
"""

from __future__ import annotations

import datetime
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np

from .._model import PARAM_NAMES, GearParams
from ..errors import DamagedFile, NotAGearjaxFile
from ._atomic import part_path

FORMAT = "gearjax"
FORMAT_VERSION = 2  # 2: fixed structure, per-chunk checksums, `point_chunk`


def versions() -> dict[str, str]:
    """Versions of gearjax and the libraries that produce its numbers."""
    import diffrax
    import jax

    from .._version import __version__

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


def provenance_attrs(command_line: str | None = None) -> dict[str, str]:
    """Versions, commit, creation time and `command_line` (default: `sys.argv`)."""
    attrs = {f"version_{k}": v for k, v in versions().items()}
    attrs["git_commit"] = git_commit()
    attrs["created"] = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    attrs["command_line"] = command_line if command_line is not None else " ".join(sys.argv)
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
    """The `param_<name>` attributes back as a dict of arrays, by parameter name."""
    return {k[len("param_") :]: np.asarray(v) for k, v in attrs.items() if k.startswith("param_")}


def settings_to_attrs(settings) -> dict[str, object]:
    """The `SolverSettings` as `solver_<field>` attributes. Give the settings with the
    kernel that actually ran (`kernel` "fused" or "jax"), not "auto"."""
    return {
        f"solver_{f}": getattr(settings, f)
        for f in (
            "method", "min_steps_per_period", "max_step", "rtol", "atol", "max_steps", "divergence", "dtype", "kernel",
            "model",
        )
    }


def settings_from_attrs(attrs):
    from .._integrate import SolverSettings

    kw = {k[len("solver_") :]: v for k, v in attrs.items() if k.startswith("solver_")}
    conv = {}
    for k, v in kw.items():
        v = v.item() if hasattr(v, "item") else v
        conv[k] = v.decode() if isinstance(v, bytes) else v
    if "steps_per_period" in conv:  # files written before the field was renamed
        conv.setdefault("min_steps_per_period", conv.pop("steps_per_period"))
    return SolverSettings(**conv)


def write_header(f, kind: str, params, settings, skip=(), command_line: str | None = None) -> None:
    """The root attributes every gearjax file carries (docs/hdf5.md)."""
    f.attrs["format"] = FORMAT
    f.attrs["format_version"] = FORMAT_VERSION
    f.attrs["kind"] = kind
    f.attrs.update(provenance_attrs(command_line))
    f.attrs.update(params_to_attrs(params, skip=skip))
    f.attrs.update(settings_to_attrs(settings))


def damaged_error(path, e: BaseException) -> DamagedFile:
    """The [`DamagedFile`][] error for a file `path` whose read failed with `e` (a missing
    dataset or attribute, an unreadable block)."""
    text = str(e.args[0]) if isinstance(e, KeyError) and e.args else str(e)
    if isinstance(e, KeyError) and "doesn't exist" not in text:
        text = f"attribute {text!r} is missing"
    return DamagedFile(f"{path} is damaged or incomplete: {text}")


def open_gearjax(path, kind: str | None = None) -> h5py.File:
    """Open a gearjax file for reading, with a clear error when it is not one.

    Files are opened without HDF5's file lock (`locking=False`), so reading never
    blocks or stops a writer; gearjax's writers never change a file's metadata after
    creating it, and its readers take only committed chunks.
    """
    path = Path(path)
    if path.is_dir():
        raise NotAGearjaxFile(f"{path} is a directory, not a gearjax file")
    if not path.exists():
        if part_path(path).exists():
            raise FileNotFoundError(f"no such file: {path} (its run stopped while creating it, before any "
                                    "point was computed: start the run again)")
        raise FileNotFoundError(f"no such file: {path}")
    try:
        f = h5py.File(path, "r", locking=False)
    except OSError as e:
        raise NotAGearjaxFile(f"{path} is not an HDF5 file or is damaged ({e})") from None
    try:
        fmt = f.attrs.get("format")
        found = f.attrs.get("kind")
    except OSError as e:
        f.close()
        raise damaged_error(path, e) from None
    if fmt != FORMAT:
        f.close()
        raise NotAGearjaxFile(f"{path} is an HDF5 file but not a gearjax file")
    if kind is not None and found != kind:
        f.close()
        raise NotAGearjaxFile(f"{path} holds a gearjax {found!r}, not a {kind!r}")
    return f


def file_kind(path) -> str:
    """`"sweep"`, `"orbit"`, `"boundary"`, `"optimize"` or `"branch"`, checking that `path` is a gearjax file."""
    with open_gearjax(path) as f:
        return str(f.attrs["kind"])


def require_writable(f, path) -> None:
    """Refuse to write into `f` (at `path`) when its format predates the checksums."""
    v = int(f.attrs.get("format_version", 1))
    if v < 2:
        raise NotAGearjaxFile(f"{path} was written by an older gearjax (format {v}, without checksums): "
                              "it can be read but not resumed or extended; run the sweep again")

