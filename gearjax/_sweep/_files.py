"""Every result to a file and back: [`save`][] and [`load`][], which dispatch on the
file layer's registry of kinds (`gearjax._registry`), and [`merge`][] of sweep shard
files."""

from __future__ import annotations

import shutil
from pathlib import Path

from .. import _io, _registry
from .._compat import renamed
from ..errors import DamagedFile
from ._result import SweepResult


def read_result(path, data=None) -> SweepResult:
    """The [`SweepResult`][] of sweep file `path` (from `data`, its contents as
    [`gearjax._io.read_sweep`][] read them, when given); a file whose spec
    attributes are missing or malformed raises [`gearjax.errors.DamagedFile`][]."""
    data = _io.read_sweep(path) if data is None else data
    try:
        return SweepResult.from_data(data, path)
    except (KeyError, ValueError, TypeError) as e:
        text = f"attribute {e.args[0]!r} is missing" if isinstance(e, KeyError) and e.args else str(e)
        raise DamagedFile(f"{path} is damaged or incomplete: {text}") from None


def load(path, *, components=None, states: bool = True):
    """Read any gearjax file back as the result it holds, by its kind (`gearjax info
    FILE` says which): a sweep as a [`SweepResult`][] (its [`SweepSpec`][] as `.spec`),
    an orbit as an [`Orbit`][], a periodic orbit as a [`PeriodicOrbit`][], and so on for
    every kind [`save`][] writes.

    A sweep file is read as far as its committed chunks (others read as not run),
    checked against their checksums (a damaged file raises).

    **Arguments:**

    - `path`: the file.
    - `components` (sweeps): read only these recorded state indices of `poincare` (to
      keep memory small; the checksums are then not checked).
    - `states` (sweeps): `False` skips `final_state` (None in the result).

    **Returns:** the result, equal to the one saved.
    """
    kind = _io.file_kind(path)
    if kind == "sweep":
        return load_sweep(path, components=components, states=states)
    if components is not None or not states:
        raise ValueError(f"components and states are options of sweep files; {path} is a file of kind {kind!r}")
    return _registry.load(kind, path)


def load_sweep(path, *, components=None, states: bool = True) -> SweepResult:
    """[`load`][] of a sweep file, refusing a file of another kind by name
    ([`gearjax.errors.NotAGearjaxFile`][]): for what takes sweeps only."""
    return read_result(path, _io.read_sweep(path, components=components, states=states))


def save(result, path, *, overwrite: bool = False, command_line: str | None = None, **options) -> None:
    """Write a result to the HDF5 file `path` (`.h5`/`.hdf5`), as its kind
    (``docs/hdf5.md``); [`load`][] reads it back. Every result of gearjax can be saved:
    an [`Orbit`][], a [`PeriodicOrbit`][], [`MeshMeasures`][], [`OrbitMeasures`][], a
    [`StableRange`][], a [`Boundary`][], a [`Branch`][], an [`OptimizeResult`][],
    [`Attractors`][], [`Basins`][], an [`AnalysisResult`][] and a [`SweepResult`][]
    (whose file is written as the sweep runs: saving copies it).

    **Arguments:**

    - `result`: the result.
    - `path`: the file; an existing one is replaced only with `overwrite`.
    - `command_line`: recorded in the header (default: this process's).
    - `options`: of some kinds: `design` (a [`GearDesign`][]) for a [`Branch`][], so
      that `gearjax plot --rpm` draws it against speed.
    """
    if isinstance(result, SweepResult):
        if options:
            raise TypeError(f"save() of a sweep takes no options, got {', '.join(options)}")
        if result.path is None:
            raise ValueError("this sweep ran in memory only: run it with path=... to have its file")
        dest = _io.check_output_path(path)
        _io.check_new_output(dest, overwrite=overwrite)
        shutil.copyfile(result.path, dest)
        return
    _registry.save(result, path, overwrite=overwrite, command_line=command_line, **options)


@renamed("merge", output="path")
def merge(paths, path, *, overwrite: bool = False, command_line: str | None = None) -> SweepResult:
    """Join the shard files of one sweep (`sweep(..., shard=(i, n))`) into one file.

    The shards must describe the same sweep (parameters, grid, solver, chunks) and must
    not overlap; each point is taken from the shard that ran it, and per-point datasets
    added later are merged the same way. The result equals a single run's. An existing
    `path` is refused unless `overwrite`.

    **Returns:** the merged file, [`load`][]ed.
    """
    _io.merge_sweep_files([Path(p) for p in paths], Path(path), overwrite=overwrite, command_line=command_line)
    return load(path)
