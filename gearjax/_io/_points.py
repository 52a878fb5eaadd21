"""Per-point datasets added to a sweep file after its run (analysis results: motion
classes, Lyapunov exponents, ...), each with a `written/<name>` flag per point, so that
a crash leaves points unwritten, never torn."""

from __future__ import annotations

import os
import shutil
from collections.abc import Mapping
from pathlib import Path

import h5py
import numpy as np

from ._atomic import Span, fill_and_publish, fixed_dataset, part_path, raw_write, runs
from ._header import open_gearjax, require_writable
from ._lock import WriterLock

_POINT_SPEC_KEYS = {"shape", "dtype", "fill", "attrs", "dims"}


def create_point_dataset(f, name: str, n_points: int, spec: Mapping) -> object:
    """Create the point dataset `name` (see [`add_point_datasets`][]) and its `written`
    flags in the open file `f`, without writing its fill; returns the fill value."""
    unknown = set(spec) - _POINT_SPEC_KEYS
    if unknown:
        raise ValueError(f"point dataset {name!r}: unknown key(s) {', '.join(sorted(unknown))}; "
                         f"known: {', '.join(sorted(_POINT_SPEC_KEYS))}")
    extra = tuple(int(s) for s in spec.get("shape", ()))
    dtype = np.dtype(spec.get("dtype", "f8")).newbyteorder("<")
    fill = spec.get("fill", np.nan if dtype.kind == "f" else 0)
    ds = fixed_dataset(f, name, shape=(n_points, *extra), dtype=dtype, fill=fill)
    for k, v in (spec.get("attrs") or {}).items():
        ds.attrs[k] = v
    ds.dims[0].attach_scale(f["point"])
    for k, d in enumerate(spec.get("dims") or (), start=1):
        if d not in f:
            fixed_dataset(f, d, np.arange(extra[k - 1]), dtype="<i8").make_scale(d)
        if f[d].shape != (extra[k - 1],):
            raise ValueError(f"point dataset {name!r}: axis {d!r} has length {f[d].shape[0]}, not {extra[k - 1]}")
        ds.dims[k].attach_scale(f[d])
    w = fixed_dataset(f, f"written/{name}", np.zeros(n_points), dtype="u1")
    w.attrs["description"] = f"1 where {name} holds a committed value"
    return fill


def add_point_datasets(path, specs: Mapping[str, Mapping], *, replace: bool = False) -> None:
    """Add per-point datasets (analysis results: motion classes, Lyapunov exponents,
    ...) to an existing sweep file, crash-safely.

    Each dataset has shape `(point, *shape)` and starts at its fill value, with a
    companion `written/<name>` flag per point that [`write_point_dataset`][] sets
    after the values. Adding datasets changes the file's structure, so the file is
    copied to `<path>.part`, extended there and renamed into place: a crash leaves the
    old file. Adding a dataset that exists with the same shape and type does nothing
    (so an analysis step can call this each time it starts); `replace=True` recreates
    one that differs (its old space is not reclaimed).

    **Arguments:**

    - `specs`: name to a mapping with `shape` (the axes after the point axis, default
      `()`), `dtype` (default float64), `fill` (default NaN, or 0 for integers),
      `attrs` (HDF5 attributes) and `dims` (names of the axes after the point axis,
      attached as dimension scales; created when absent).
    """
    path = Path(path)
    for name in specs:
        if not isinstance(name, str) or not name or "/" in name or name.startswith("written"):
            raise ValueError(f"point dataset name {name!r} must be a plain name")
    with WriterLock(path):
        with open_gearjax(path, kind="sweep") as f:
            require_writable(f, path)
            n_points = int(f.attrs["n_points"])
            todo = {}
            for name, spec in specs.items():
                if name in f:
                    ds = f[name]
                    dt = np.dtype(spec.get("dtype", "f8")).newbyteorder("<")
                    same = ds.shape == (n_points, *tuple(spec.get("shape", ()))) and ds.dtype == dt
                    if f"written/{name}" not in f:
                        raise ValueError(f"{path} already holds a dataset {name!r} that is not a point dataset")
                    if same:
                        continue
                    if not replace:
                        raise ValueError(f"{path} already holds {name!r} with shape {ds.shape} and type {ds.dtype}; "
                                         "pass replace=True to recreate it")
                todo[name] = spec
        if not todo:
            return
        tmp = part_path(path)
        try:
            shutil.copyfile(path, tmp)
            fills = []
            with h5py.File(tmp, "r+", locking=False) as f:
                if "written" not in f:
                    f.create_group("written")
                for name, spec in todo.items():
                    for old in (name, f"written/{name}"):
                        if old in f:
                            del f[old]
                    fills.append((name, create_point_dataset(f, name, n_points, spec)))
            fill_and_publish(tmp, path, fills)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise


def _point_index(index, n_points: int) -> np.ndarray:
    """The point indices that `index` (an int, slice, index array or mask) selects."""
    if isinstance(index, slice):
        return np.arange(n_points)[index]
    idx = np.asarray(index)
    if idx.dtype == bool:
        if idx.shape != (n_points,):
            raise ValueError(f"a boolean index must have shape ({n_points},), got {idx.shape}")
        return np.flatnonzero(idx)
    idx = np.atleast_1d(idx).astype(np.int64)
    if idx.ndim != 1 or (len(idx) and (idx.min() < -n_points or idx.max() >= n_points)):
        raise IndexError(f"point index out of range for {n_points} points")
    return np.where(idx < 0, idx + n_points, idx)


def write_point_dataset(path, name: str, index, values) -> None:
    """Write `values` of the per-point dataset `name` at the points `index` (an int,
    slice, index array or boolean mask), in place and crash-safely: the points'
    `written` flags are cleared, the values written at their fixed offsets and
    flushed, then the flags set. A crash leaves those points unwritten, never torn.
    The dataset must exist ([`add_point_datasets`][]); writes take the file's writer
    lock, so they wait for no one and are refused while a sweep writes the file."""
    path = Path(path)
    with WriterLock(path):
        with open_gearjax(path, kind="sweep") as f:
            require_writable(f, path)
            if name not in f or f"written/{name}" not in f:
                raise KeyError(f"{path} has no point dataset {name!r}; add it with add_point_datasets")
            span, flags = Span(f[name], path), Span(f[f"written/{name}"], path)
        pts = _point_index(index, span.shape[0])
        vals = np.broadcast_to(np.asarray(values), (len(pts), *span.shape[1:]))
        order = np.argsort(pts, kind="stable")
        pts, vals = pts[order], np.ascontiguousarray(vals[order], dtype=span.dtype)
        if len(np.unique(pts)) != len(pts):
            raise ValueError("write_point_dataset: a point is given twice")
        fd = os.open(path, os.O_RDWR)
        try:
            pieces = runs(pts)
            for flag in (b"\x00", b"\x01"):
                if flag == b"\x01":
                    for lo, hi in pieces:
                        raw_write(fd, vals[lo:hi].tobytes(), span.offset + int(pts[lo]) * span.row, f"{name} values")
                    os.fdatasync(fd)
                for lo, hi in pieces:
                    raw_write(fd, flag * (hi - lo), flags.offset + int(pts[lo]), f"written/{name} flags")
                os.fdatasync(fd)
        finally:
            os.close(fd)


def read_point_dataset(path, name: str) -> tuple[np.ndarray, np.ndarray]:
    """`(values, written)`: a per-point dataset and the mask of the points whose values
    were committed (the others hold the fill value or an interrupted write)."""
    with open_gearjax(path, kind="sweep") as f:
        try:
            written = f[f"written/{name}"][...].astype(bool)
            values = f[name][...]
        except KeyError:
            raise KeyError(f"{path} has no point dataset {name!r}") from None
    return values, written


def remove_point_datasets(path, names) -> None:
    """Remove per-point datasets (and their `written` flags) from a sweep file,
    crash-safely: the file is copied to `<path>.part`, changed there and renamed."""
    path = Path(path)
    with WriterLock(path):
        with open_gearjax(path, kind="sweep") as f:
            require_writable(f, path)
            present = [n for n in names if n in f]
        if not present:
            return
        tmp = part_path(path)
        try:
            shutil.copyfile(path, tmp)
            with h5py.File(tmp, "r+", locking=False) as f:
                for n in present:
                    for key in (n, f"written/{n}"):
                        if key in f:
                            del f[key]
            fill_and_publish(tmp, path, [])
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
