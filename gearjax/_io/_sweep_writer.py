"""Committing chunks to a sweep file ([`SweepWriter`][]), and checking the committed
ones against their checksums ([`verify_chunks`][])."""

from __future__ import annotations

import json
import os
import struct
import zlib
from pathlib import Path

import numpy as np

from ..errors import WriteFailed
from ._atomic import Span, inject_fault_after_commit, raw_write, runs
from ._header import damaged_error, open_gearjax, require_writable
from ._lock import WriterLock
from ._sweep_file import chunk_crc, chunk_groups, committed_datasets


class SweepWriter:
    """Commits chunks to a sweep file without changing its structure.

    A commit writes the chunk's rows of `poincare`, `final_state` and `status` at their
    fixed offsets, flushes them, then writes the chunk's CRC-32 and last its done flag.
    A write that fails raises [`WriteFailed`][] saying how many chunks are safe; the
    chunk stays not done. The caller holds the file's [`WriterLock`][].

    **Arguments:**

    - `path`: an existing sweep file (format 2).
    - `redo`: chunks marked done that failed verification (they are cleared before
      being rewritten).
    """

    def __init__(self, path, redo=()):
        self.path = Path(path)
        with open_gearjax(path, kind="sweep") as f:
            require_writable(f, path)
            try:
                self.committed = committed_datasets(f)
                self.spans = {n: Span(f[n], path) for n in (*self.committed, "chunk_done", "chunk_checksum")}
                done = f["chunk_done"][...]
                self.n_transient = int(json.loads(f.attrs["n_transient"])) if "n_transient" in f.attrs else 0
            except KeyError as e:
                raise damaged_error(path, e) from None
        self.single = len(self.spans["status"].shape) == 1
        self.n_chunks = len(done)
        self.n_safe = int(done.sum()) - len(set(redo) & set(np.flatnonzero(done).tolist()))
        self.fd = os.open(self.path, os.O_RDWR)

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def commit(self, index: int, points, samples, final, status, transient=None, mesh=None) -> None:
        """Write chunk `index`: its point indices and arrays shaped `(k, n_second, ...)`
        (the engine's layout; the second axis is dropped for files without one).
        `transient` `(k, n_second)`, for files that have the dataset (default: the
        sweep's `n_transient` for every point); `mesh`, the mesh measures' datasets by
        name, for files that have them."""
        try:
            was_done = self._commit(int(index), points, samples, final, status, transient, mesh)
        except OSError as e:
            raise WriteFailed(
                f"writing chunk {index} of {self.path} failed ({e.strerror or e}); {self.n_safe} of "
                f"{self.n_chunks} chunks are safe in the file: `gearjax sweep --resume -o {self.path}` "
                "(gearjax.resume) finishes the run once the cause is fixed"
            ) from None
        self.n_safe += 0 if was_done else 1
        inject_fault_after_commit()

    def _commit(self, index, points, samples, final, status, transient=None, mesh=None) -> bool:
        if not 0 <= index < self.n_chunks:
            raise ValueError(f"chunk {index} is out of range: {self.path} has {self.n_chunks} chunks")
        pts = np.asarray(points, dtype=np.int64)
        arrays = [np.asarray(samples), np.asarray(final), np.asarray(status)]
        for name in self.committed[3:]:
            if name == "transient":
                arrays.append(np.full(np.shape(status), self.n_transient) if transient is None
                              else np.asarray(transient))  # fmt: skip
            elif mesh is None or name not in mesh:
                raise ValueError(f"chunk {index}: {self.path} keeps the mesh measures, and {name} was not given")
            else:
                arrays.append(np.asarray(mesh[name]))
        if self.single:
            arrays = [a[:, 0] for a in arrays]
        order = np.argsort(pts, kind="stable")
        pts = pts[order]
        done_span, crc_span = self.spans["chunk_done"], self.spans["chunk_checksum"]
        was_done = os.pread(self.fd, 1, done_span.offset + index) == b"\x01"
        if was_done:  # a chunk redone after failing verification: not done while rewritten
            raw_write(self.fd, b"\x00", done_span.offset + index, f"clear done flag of chunk {index}")
        crc = 0
        for name, a in zip(self.committed, arrays):
            span = self.spans[name]
            a = np.ascontiguousarray(a[order], dtype=span.dtype)
            if a.shape != (len(pts), *span.shape[1:]) or (len(pts) and not 0 <= pts[0] <= pts[-1] < span.shape[0]):
                raise ValueError(f"chunk {index}: {name} of shape {a.shape} does not fit {span.shape}")
            for lo, hi in runs(pts):
                raw_write(self.fd, a[lo:hi].tobytes(), span.offset + int(pts[lo]) * span.row,
                           f"{name} of chunk {index}")
            crc = zlib.crc32(a.tobytes(), crc)
        os.fdatasync(self.fd)
        raw_write(self.fd, struct.pack("<I", crc), crc_span.offset + 4 * index, f"checksum of chunk {index}")
        raw_write(self.fd, b"\x01", done_span.offset + index, f"done flag of chunk {index}")
        os.fdatasync(self.fd)
        return was_done


def write_chunk(path, index: int, points, samples, final, status, transient=None, mesh=None) -> None:
    """Commit one finished chunk (its increasing point indices and results; arrays
    shaped `(k, n_second, ...)`) to a sweep file, holding the file's writer lock."""
    with WriterLock(path), SweepWriter(path) as w:
        w.commit(index, points, samples, final, status, transient, mesh)


def verify_chunks(path) -> tuple[np.ndarray, list[int]]:
    """`(done, bad)`: the chunks marked done, and those of them whose data do not match
    their checksum (damaged, or torn by a crash of the storage below). Reads the file
    once, a chunk at a time. Files of format 1 have no checksums: `bad` is empty."""
    path = Path(path)
    with open_gearjax(path, kind="sweep") as f:
        try:
            done = f["chunk_done"][...].astype(bool)
            if int(f.attrs.get("format_version", 1)) < 2:
                return done, []
            crcs = f["chunk_checksum"][...]
            point_chunk = f["point_chunk"][...]
            spans = [Span(f[n], path) for n in committed_datasets(f)]
        except KeyError as e:
            raise damaged_error(path, e) from None
    maps = [s.memmap(path) for s in spans]
    groups = chunk_groups(point_chunk, len(done))
    bad = [k for k in np.flatnonzero(done).tolist() if chunk_crc(maps, groups[k]) != int(crcs[k])]
    return done, bad

