"""Crash-safe writing: every byte gearjax writes into a file goes through here.

A new file (or a changed copy) is written as `<path>.part`, flushed and renamed into
place ([`publish`][]); the data of an existing file are written raw, at the fixed
offsets of its contiguous datasets ([`Span`][], [`raw_write`][]), never through HDF5.
The fault injection that the tests drive through the `GEARJAX_FAULT_*` variables lives
here too, counted in writes and commits (deterministic, no timing).
"""

from __future__ import annotations

import errno
import os
import shutil
import signal
from pathlib import Path

import h5py
import numpy as np

from ..errors import NotAGearjaxFile
from ._space import human_bytes


def part_path(path: Path) -> Path:
    """Where `path` is written before it is renamed into place: `<path>.part`."""
    return path.with_name(path.name + ".part")


def fsync_dir(path: Path) -> None:
    """Flush the directory holding `path` (so that a rename into it is durable)."""
    try:
        fd = os.open(path.parent, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def publish(tmp: Path, path: Path) -> None:
    """Flush `tmp` to disk and rename it to `path` (atomic on POSIX)."""
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    tmp.replace(path)
    fsync_dir(path)


# Raw writes: every byte written into an existing gearjax file goes through here.
_writes_in_process = 0
_counts_in_process: dict[str, int] = {}


def raw_write(fd: int, data: bytes, offset: int, what: str) -> None:
    """Write `data` at `offset` of the open file `fd` (all of it, or raise `OSError`).

    Fault injection for tests, all deterministic (counted in writes, not time):
    `GEARJAX_FAULT_KILL_AT_WRITE=N` makes the process write the first half of its
    N-th raw write and then kill itself with SIGKILL (a torn write);
    `GEARJAX_FAULT_FAIL_AT_WRITE=N` makes the N-th and every later raw write fail as
    on a full disk; `GEARJAX_TRACE_WRITES=FILE` appends one line per write to FILE
    (its number, what it writes, offset, bytes).
    """
    global _writes_in_process
    _writes_in_process += 1
    n = _writes_in_process
    env = os.environ
    if env.get("GEARJAX_TRACE_WRITES"):
        with open(env["GEARJAX_TRACE_WRITES"], "a") as trace:
            trace.write(f"{n}\t{what}\t{offset}\t{len(data)}\n")
    fail = env.get("GEARJAX_FAULT_FAIL_AT_WRITE")
    if fail is not None and n >= int(fail):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC) + " (injected: GEARJAX_FAULT_FAIL_AT_WRITE)")
    view = memoryview(data)
    if env.get("GEARJAX_FAULT_KILL_AT_WRITE") is not None and n == int(env["GEARJAX_FAULT_KILL_AT_WRITE"]):
        os.pwrite(fd, view[: len(view) // 2], offset)
        os.kill(os.getpid(), signal.SIGKILL)
    while len(view):
        k = os.pwrite(fd, view, offset)
        if k <= 0:
            raise OSError(errno.EIO, f"short write at offset {offset}")
        view, offset = view[k:], offset + k


def kill_after(counter: str, variable: str) -> None:
    """Fault injection for tests: count one more `counter` event (a committed chunk, an
    analysis chunk) in this process, and with `variable=K` in the environment kill the
    process with SIGKILL at the K-th, at a deterministic point of the run."""
    n = _counts_in_process[counter] = _counts_in_process.get(counter, 0) + 1
    k = os.environ.get(variable)
    if k is not None and n == int(k):
        os.kill(os.getpid(), signal.SIGKILL)


def inject_fault_after_commit() -> None:
    """`GEARJAX_FAULT_KILL_AFTER_CHUNKS=K`: SIGKILL right after the K-th committed chunk."""
    kill_after("chunk", "GEARJAX_FAULT_KILL_AFTER_CHUNKS")


def raw_fill(fd: int, offset: int, count: int, dtype, value, what: str) -> None:
    """Write `count` elements of `value` from `offset`, in blocks of at most 4 MiB."""
    dtype = np.dtype(dtype)
    per_block = max(1, min(count, (4 << 20) // dtype.itemsize))
    block = np.full(per_block, value, dtype=dtype).tobytes()
    done = 0
    while done < count:
        k = min(per_block, count - done)
        raw_write(fd, block[: k * dtype.itemsize], offset + done * dtype.itemsize, what)
        done += k


def runs(points: np.ndarray) -> list[tuple[int, int]]:
    """`(start, stop)` positions of the runs of consecutive values in `points`."""
    if len(points) == 0:
        return []
    breaks = np.flatnonzero(np.diff(points) != 1) + 1
    edges = [0, *breaks.tolist(), len(points)]
    return list(zip(edges[:-1], edges[1:]))


class Span:
    """Where a contiguous dataset's bytes lie in its file."""

    def __init__(self, ds, path):
        offset = ds.id.get_offset()
        if offset is None or ds.chunks is not None or ds.compression is not None:
            raise NotAGearjaxFile(
                f"{path}: dataset {ds.name!r} is not stored contiguously (a file of an older format); "
                "it can be read but not written"
            )
        self.offset = int(offset)
        self.shape = tuple(ds.shape)
        self.dtype = ds.dtype
        self.row = int(np.prod(self.shape[1:], dtype=np.int64)) * self.dtype.itemsize

    def memmap(self, path):
        return np.memmap(path, dtype=self.dtype, mode="r", offset=self.offset, shape=self.shape)


def fixed_dataset(f, name, data=None, *, shape=None, dtype=None, fill=None):
    """A contiguous, uncompressed dataset whose space is allocated now (`data` written
    by HDF5; else left for a raw fill with `fill`)."""
    dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
    dcpl.set_alloc_time(h5py.h5d.ALLOC_TIME_EARLY)
    if data is not None:
        return f.create_dataset(name, data=np.asarray(data, dtype=dtype), dcpl=dcpl)
    return f.create_dataset(name, shape=shape, dtype=dtype, fillvalue=fill, fill_time="never", dcpl=dcpl)


def fill_and_publish(tmp: Path, path: Path, fills) -> None:
    """Allocate every byte of `tmp`, write the fill values of `fills` raw, rename."""
    with h5py.File(tmp, "r", locking=False) as f:
        spans = [(name, Span(f[name], tmp), value) for name, value in fills]
    fd = os.open(tmp, os.O_RDWR)
    try:
        size = os.fstat(fd).st_size
        try:
            os.posix_fallocate(fd, 0, size)
        except OSError as e:
            if e.errno == errno.ENOSPC:
                raise OSError(errno.ENOSPC, f"not enough disk space for {path}: the file needs {human_bytes(size)}, "
                                            f"{human_bytes(shutil.disk_usage(tmp.parent).free)} free") from None
            if e.errno not in (errno.EOPNOTSUPP, errno.EINVAL, errno.ENOSYS):
                raise
        for name, span, value in spans:
            count = int(np.prod(span.shape, dtype=np.int64))
            raw_fill(fd, span.offset, count, span.dtype, value, f"fill {name}")
        os.fsync(fd)
    finally:
        os.close(fd)
    tmp.replace(path)
    fsync_dir(path)

