"""Sweep files back as results: [`load`][], and [`merge`][] of shard files."""

from __future__ import annotations

from pathlib import Path

from .. import _io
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


def load(path, *, components=None, states: bool = True) -> SweepResult:
    """Read a sweep file back as a [`SweepResult`][] (its [`SweepSpec`][] as `.spec`):
    its committed chunks (others read as not run), checked against their checksums
    (a damaged file raises).

    **Arguments:**

    - `path`: the sweep file.
    - `components`: read only these recorded state indices of `poincare` (to keep
      memory small; the checksums are then not checked).
    - `states`: `False` skips `final_state` (None in the result).

    **Returns:** a [`SweepResult`][], which the figures of `gearjax.plot` take.
    """
    return read_result(path, _io.read_sweep(path, components=components, states=states))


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
