"""HDF5 files of gearjax results. The only module that imports h5py.

A sweep file's structure is fixed when it is created: every dataset is stored
contiguously, uncompressed and allocated at creation, and the file is renamed into
place before the first chunk. From then on gearjax never opens it for writing
through HDF5: committing a chunk writes the chunk's rows at their fixed offsets, then
its checksum, then its done flag (`SweepWriter`). A run killed at any write leaves a
file whose metadata are those written at creation, and `resume` redoes each chunk
that is not marked done or does not match its checksum. See ``docs/hdf5.md``.
"""

from __future__ import annotations

import datetime
import errno
import fcntl
import json
import os
import shutil
import signal
import socket
import struct
import subprocess
import sys
import zlib
from collections.abc import Mapping
from pathlib import Path

import h5py
import numpy as np

from .._model import PARAM_NAMES, STATE_LABELS, GearParams

FORMAT = "gearjax"
FORMAT_VERSION = 2  # 2: fixed structure, per-chunk checksums, `point_chunk`
STATUS_NOT_RUN = -1


class NotAGearjaxFile(ValueError):
    """The path is not a (readable) gearjax file."""


class DamagedFile(NotAGearjaxFile):
    """A gearjax file that lacks something it must hold, or whose committed data do not
    match their checksums."""


class WriterRunning(RuntimeError):
    """Another live process holds the file's writer lock."""


class WriteFailed(OSError):
    """Writing a chunk failed (disk full, I/O error): the file holds the chunks before it."""


def versions() -> dict[str, str]:
    """Versions of gearjax and the libraries that produce its numbers."""
    import diffrax
    import jax

    from .. import __version__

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
    from .._integrate._solve import SolverSettings

    kw = {k[len("solver_") :]: v for k, v in attrs.items() if k.startswith("solver_")}
    conv = {}
    for k, v in kw.items():
        v = v.item() if hasattr(v, "item") else v
        conv[k] = v.decode() if isinstance(v, bytes) else v
    if "steps_per_period" in conv:  # files written before the field was renamed
        conv.setdefault("min_steps_per_period", conv.pop("steps_per_period"))
    return SolverSettings(**conv)


def _write_header(f, kind: str, params, settings, skip=(), command_line: str | None = None) -> None:
    """The root attributes every gearjax file carries (docs/hdf5.md)."""
    f.attrs["format"] = FORMAT
    f.attrs["format_version"] = FORMAT_VERSION
    f.attrs["kind"] = kind
    f.attrs.update(provenance_attrs(command_line))
    f.attrs.update(params_to_attrs(params, skip=skip))
    f.attrs.update(settings_to_attrs(settings))


def _part(path: Path) -> Path:
    return path.with_name(path.name + ".part")


def _fsync_dir(path: Path) -> None:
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


def _publish(tmp: Path, path: Path) -> None:
    """Flush `tmp` to disk and rename it to `path` (atomic on POSIX)."""
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    tmp.replace(path)
    _fsync_dir(path)


def write_orbit(path, orbit, *, n_transient: int = 0, command_line: str | None = None) -> None:
    """Write an [`Orbit`][] (one parameter point's time history) to HDF5, atomically."""
    path = Path(path)
    tmp = _part(path)
    try:
        with h5py.File(tmp, "w") as f:
            _write_header(f, "orbit", orbit.params, orbit.settings.replace(kernel="jax"),  # simulate's step
                          command_line=command_line)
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
        _publish(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise


def read_orbit(path) -> dict:
    """Read an orbit file: `ts`, `ys`, `poincare`, `params` (a `GearParams`), `attrs`."""
    with open_gearjax(path, kind="orbit") as f:
        try:
            out = {k: f[k][...] for k in ("ts", "ys", "poincare")}
        except (KeyError, OSError) as e:
            raise _damaged(path, e) from None
        attrs = dict(f.attrs)
    out["params"] = GearParams(**params_from_attrs(attrs))
    out["attrs"] = attrs
    return out


def write_result(path, kind: str, params, settings, arrays: Mapping[str, object], attrs: Mapping[str, object], *,
                 overwrite: bool = False, command_line: str | None = None) -> None:
    """Write a result file of `kind` ("boundary", "optimize"), atomically: the common
    header, the scalar `attrs` (JSON-encoded when not a number or a string) and the
    `arrays` (a name with "/" makes groups, e.g. "after/ys"). `path` must name an
    `.h5`/`.hdf5` file, and an existing one is replaced only with `overwrite`."""
    path = check_output_path(path)
    check_new_output(path, overwrite=overwrite)
    tmp = _part(path)
    try:
        with h5py.File(tmp, "w") as f:
            _write_header(f, kind, params, settings, command_line=command_line)
            for k, v in attrs.items():
                f.attrs[k] = v if isinstance(v, str | int | float | np.number) else json.dumps(v)
            for k, v in arrays.items():
                a = np.asarray(v)
                if a.dtype.kind in "US":
                    a = a.astype(h5py.string_dtype())
                f.create_dataset(k, data=a)
        _publish(tmp, path)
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
            raise _damaged(path, e) from None
    return {"arrays": arrays, "attrs": attrs, "params": params, "settings": settings}


def _damaged(path, e: BaseException) -> DamagedFile:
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
        if _part(path).exists():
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
        raise _damaged(path, e) from None
    if fmt != FORMAT:
        f.close()
        raise NotAGearjaxFile(f"{path} is an HDF5 file but not a gearjax file")
    if kind is not None and found != kind:
        f.close()
        raise NotAGearjaxFile(f"{path} holds a gearjax {found!r}, not a {kind!r}")
    return f


def file_kind(path) -> str:
    """`"sweep"`, `"orbit"`, `"boundary"` or `"optimize"`, checking that `path` is a gearjax file."""
    with open_gearjax(path) as f:
        return str(f.attrs["kind"])


# Raw writes: every byte written into an existing gearjax file goes through here -----
_writes_in_process = 0
_commits_in_process = 0


def _raw_write(fd: int, data: bytes, offset: int, what: str) -> None:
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


def _inject_fault_after_commit() -> None:
    """Fault injection for tests: with `GEARJAX_FAULT_KILL_AFTER_CHUNKS=K` in the
    environment, the process kills itself with SIGKILL right after committing its K-th
    chunk, at a deterministic point of the run (no timing involved)."""
    global _commits_in_process
    _commits_in_process += 1
    k = os.environ.get("GEARJAX_FAULT_KILL_AFTER_CHUNKS")
    if k is not None and _commits_in_process == int(k):
        os.kill(os.getpid(), signal.SIGKILL)


def _raw_fill(fd: int, offset: int, count: int, dtype, value, what: str) -> None:
    """Write `count` elements of `value` from `offset`, in blocks of at most 4 MiB."""
    dtype = np.dtype(dtype)
    per_block = max(1, min(count, (4 << 20) // dtype.itemsize))
    block = np.full(per_block, value, dtype=dtype).tobytes()
    done = 0
    while done < count:
        k = min(per_block, count - done)
        _raw_write(fd, block[: k * dtype.itemsize], offset + done * dtype.itemsize, what)
        done += k


def _runs(points: np.ndarray) -> list[tuple[int, int]]:
    """`(start, stop)` positions of the runs of consecutive values in `points`."""
    if len(points) == 0:
        return []
    breaks = np.flatnonzero(np.diff(points) != 1) + 1
    edges = [0, *breaks.tolist(), len(points)]
    return list(zip(edges[:-1], edges[1:]))


class _Span:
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


def _fixed_dataset(f, name, data=None, *, shape=None, dtype=None, fill=None):
    """A contiguous, uncompressed dataset whose space is allocated now (`data` written
    by HDF5; else left for a raw fill with `fill`)."""
    dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
    dcpl.set_alloc_time(h5py.h5d.ALLOC_TIME_EARLY)
    if data is not None:
        return f.create_dataset(name, data=np.asarray(data, dtype=dtype), dcpl=dcpl)
    return f.create_dataset(name, shape=shape, dtype=dtype, fillvalue=fill, fill_time="never", dcpl=dcpl)


# The writer lock ---------------------------------------------------------------------
def _lock_path(path: Path) -> Path:
    return path.with_name(path.name + ".lock")


def _read_lock_info(fd) -> dict | None:
    try:
        raw = os.pread(fd, 4096, 0)
        return json.loads(raw) if raw else None
    except (OSError, ValueError):
        return None


def _describe_holder(info: dict | None) -> str:
    if not info:
        return "a process that has not yet said who it is"
    text = f"pid {info.get('pid')} on {info.get('host')}"
    if info.get("started"):
        text += f", since {info['started']}"
    if info.get("command"):
        text += f": {info['command']}"
    return text


class WriterLock:
    """One writer per file: an exclusive `flock` on `<path>.lock`, which also holds the
    writer's pid, host, start time and command (for messages and `gearjax info`).

    The kernel drops the lock when its process ends, SIGKILL included, so the lock of
    a killed run is stale at once and the next writer takes it over (`stale` then
    describes the run that held it). A live holder makes `acquire` raise
    [`WriterRunning`][] at once, before the file is touched.
    """

    def __init__(self, path, command_line: str | None = None):
        self.path = Path(path)
        self.lock_path = _lock_path(self.path)
        self.command_line = command_line if command_line is not None else " ".join(sys.argv)
        self.fd: int | None = None
        self.stale: dict | None = None

    def acquire(self) -> WriterLock:
        if self.path.is_dir():
            raise IsADirectoryError(f"{self.path} is a directory")
        while True:
            try:
                fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as e:
                raise OSError(e.errno, f"cannot write in {self.path.parent}: {e.strerror}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                info = _read_lock_info(fd)
                os.close(fd)
                raise WriterRunning(f"{self.path} is being written by another run ({_describe_holder(info)}); "
                                    "wait for it to finish or stop it") from None
            try:
                same = os.fstat(fd).st_ino == os.stat(self.lock_path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)  # the holder removed the lock file as we opened it: try again
        self.stale = _read_lock_info(fd)
        info = dict(pid=os.getpid(), host=socket.gethostname(), command=self.command_line,
                    started=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"))
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, json.dumps(info).encode(), 0)
        except OSError:
            pass  # a full disk: the lock holds without its description
        self.fd = fd
        return self

    def release(self) -> None:
        if self.fd is None:
            return
        try:
            if os.fstat(self.fd).st_ino == os.stat(self.lock_path).st_ino:
                self.lock_path.unlink()
        except OSError:
            pass
        os.close(self.fd)
        self.fd = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()


def writer_of(path) -> dict | None:
    """The live process writing `path` (its pid, host, start time, command), or None.

    A reader's check: it reads the lock file and asks the kernel whether its pid
    lives (on this host; on another host it trusts the file)."""
    lock = _lock_path(Path(path))
    try:
        info = json.loads(lock.read_text() or "null")
    except (OSError, ValueError):
        return None
    if not isinstance(info, dict) or "pid" not in info:
        return None
    if info.get("host") == socket.gethostname():
        try:
            os.kill(int(info["pid"]), 0)
        except ProcessLookupError:
            return None
        except PermissionError:
            pass
    return info


def check_output_path(path) -> Path:
    """`path` as a `Path`, checked as a place to write a gearjax file before any work:
    named `.h5`/`.hdf5`, not a directory, in a directory that exists and is writable.
    Raises `ValueError`, `IsADirectoryError`, `FileNotFoundError` or `PermissionError`."""
    path = Path(path)
    if path.suffix not in (".h5", ".hdf5"):
        raise ValueError(f"the output must be an .h5 or .hdf5 file, got {str(path)!r}")
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a directory")
    if not path.parent.is_dir():
        raise FileNotFoundError(f"directory {path.parent} does not exist")
    if not os.access(path.parent, os.W_OK):
        raise PermissionError(f"cannot write in {path.parent} (read-only or not permitted)")
    return path


def check_new_output(path, *, overwrite: bool = False) -> None:
    """Refuse to replace an existing file unless `overwrite` (call with the lock held)."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a directory")
    if not path.exists() or overwrite:
        return
    hint = ""
    try:
        with open_gearjax(path, kind="sweep") as f:
            done = f["chunk_done"][...]
        if not done.all():
            hint = (f" and holds an interrupted run ({int(done.sum())} of {len(done)} chunks done): "
                    "finish it with --resume (gearjax.resume), or")
    except (NotAGearjaxFile, KeyError, OSError):
        pass
    raise FileExistsError(f"{path} exists{hint or ':'} pass --overwrite (overwrite=True) to replace it")


def sweep_file_nbytes(n_points: int, n_ic: int, n_second: int, n_record: int, n_comp: int, n_chunks: int,
                      n_varied: int) -> int:
    """About how many bytes a sweep file takes (all of it is allocated at creation)."""
    per_point = 8 * (n_second * (n_record * n_comp + 34) + n_ic * 34 + n_varied + 1) + n_second + 4
    return int(n_points) * per_point + 13 * int(n_chunks) + (64 << 10)


def check_space(path, nbytes: int) -> None:
    """Refuse (one line) when the disk holding `path` has less than `nbytes` free."""
    path = Path(path)
    try:
        free = shutil.disk_usage(path.parent).free
    except OSError:
        return
    if nbytes > free:
        raise OSError(errno.ENOSPC, f"not enough disk space for {path}: the sweep file needs {_human(nbytes)}, "
                                    f"{_human(free)} free in {path.parent}")


def _human(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n} B"


# Sweep files --------------------------------------------------------------------------
_COMMITTED = ("poincare", "final_state", "status")
#: Committed with a chunk when the file has it: the mesh periods each point ran before
#: its recorded ones (sweeps that extend the transient of points still settling).
_OPTIONAL = ("transient",)


def _committed(f) -> tuple[str, ...]:
    """The datasets a chunk's commit writes (and its checksum covers) in file `f`."""
    return _COMMITTED + tuple(n for n in _OPTIONAL if n in f)


def create_sweep_file(path, *, spec: dict, values: dict, y0s, n_record: int, components, n_chunks: int,
                      chunk_size: int, second_axis: str, n_second: int, base_params, settings,
                      point_chunk=None, devices: int = 1, shard=None, command_line: str | None = None,
                      point_datasets: Mapping[str, Mapping] | None = None, transient: bool = False) -> None:
    """Create an empty sweep file (NaN samples, status -1, no chunk done) with its
    whole structure: write it as `<path>.part`, allocate every byte, then rename it.

    `point_chunk[i]` is the chunk of point `i` (default: by position, `chunk_size` a
    chunk). `point_datasets` preallocates per-point datasets (see
    [`add_point_datasets`][]). `transient` adds the dataset `transient` (the mesh
    periods before the recorded ones, per point; committed with each chunk), for
    sweeps that extend the transient of points still settling. The caller holds the
    [`WriterLock`][].
    """
    path = Path(path)
    n_points = len(next(iter(values.values())))
    comps = list(range(34)) if components is None else list(components)
    if point_chunk is None:
        point_chunk = np.arange(n_points) // max(1, chunk_size)
    point_chunk = np.asarray(point_chunk, dtype="<i4")
    if point_chunk.shape != (n_points,) or point_chunk.min() < 0 or point_chunk.max() >= n_chunks:
        raise ValueError(f"point_chunk must give each of the {n_points} points a chunk in [0, {n_chunks})")
    tmp = _part(path)
    tmp.unlink(missing_ok=True)
    single = second_axis == ""
    second = () if single else (n_second,)
    second_dim = () if single else (second_axis,)
    fills = []
    try:
        with h5py.File(tmp, "w", track_order=True) as f:
            _write_header(f, "sweep", base_params, settings, skip=tuple(values), command_line=command_line)
            for k, v in spec.items():
                f.attrs[k] = json.dumps(v)
            f.attrs["varied"] = json.dumps(list(values))
            f.attrs["n_points"] = n_points
            f.attrs["chunk_size"] = chunk_size
            f.attrs["devices"] = devices
            f.attrs["shard"] = json.dumps(None if shard is None else [int(shard[0]), int(shard[1])])
            f.attrs["second_axis"] = second_axis
            scales = {}
            axes = [("point", np.arange(n_points)), ("initial_condition", np.arange(y0s.shape[1])),
                    ("sample", np.arange(n_record)), ("state", np.asarray(comps)), ("full_state", np.arange(34)),
                    ("chunk", np.arange(n_chunks))]
            if second_axis not in ("initial_condition", ""):
                axes.append((second_axis, np.arange(n_second)))
            for name, data in axes:
                ds = _fixed_dataset(f, name, data, dtype="<i8")
                ds.make_scale(name)
                scales[name] = ds
            scales["state"].attrs["names"] = json.dumps([STATE_LABELS[c] for c in comps])
            scales["full_state"].attrs["names"] = json.dumps(list(STATE_LABELS))
            pc = _fixed_dataset(f, "poincare", shape=(n_points, *second, n_record, len(comps)), dtype="<f8",
                                fill=np.nan)
            pc.attrs["description"] = (
                "state at the end of each of the last n_record mesh periods "
                f"({', '.join(('point', *second_dim, 'sample', 'state'))})"
            )
            st = _fixed_dataset(f, "status", shape=(n_points, *second), dtype="i1", fill=STATUS_NOT_RUN)
            st.attrs["description"] = (
                "per-point status: -1 not run, 0 ok, 1 non-finite, 2 diverged, 3 step limit, 4 failed"
            )
            fin = _fixed_dataset(f, "final_state", shape=(n_points, *second, 34), dtype="<f8", fill=np.nan)
            fin.attrs["description"] = "full state at the end of the run (MODEL.md order)"
            fills += [("poincare", np.nan), ("final_state", np.nan), ("status", STATUS_NOT_RUN)]
            if transient:
                tr = _fixed_dataset(f, "transient", shape=(n_points, *second), dtype="<i4", fill=-1)
                tr.attrs["description"] = ("mesh periods integrated before the recorded ones (the transient, "
                                           "extended for points that were still settling); -1 not run")
                for k, d in enumerate(("point", *second_dim)):
                    tr.dims[k].attach_scale(scales[d])
                fills.append(("transient", -1))
            ini = _fixed_dataset(f, "initial_state", np.asarray(y0s), dtype="<f8")
            ini.attrs["description"] = "initial state of each point and initial condition"
            for name, v in values.items():
                ds = _fixed_dataset(f, name, np.asarray(v, float), dtype="<f8")
                ds.attrs["description"] = f"varied parameter {name}"
                ds.dims[0].attach_scale(scales["point"])
            for ds, dims in ((pc, ("point", *second_dim, "sample", "state")), (st, ("point", *second_dim)),
                             (fin, ("point", *second_dim, "full_state")),
                             (ini, ("point", "initial_condition", "full_state"))):
                for k, d in enumerate(dims):
                    ds.dims[k].attach_scale(scales[d])
            pch = _fixed_dataset(f, "point_chunk", point_chunk, dtype="<i4")
            pch.attrs["description"] = "the chunk each point is computed and committed in"
            pch.dims[0].attach_scale(scales["point"])
            done = _fixed_dataset(f, "chunk_done", np.zeros(n_chunks), dtype="u1")
            done.dims[0].attach_scale(scales["chunk"])
            done.attrs["description"] = "1 once a chunk of points is committed (after its data and checksum)"
            crc = _fixed_dataset(f, "chunk_checksum", np.zeros(n_chunks), dtype="<u4")
            crc.dims[0].attach_scale(scales["chunk"])
            crc.attrs["description"] = ("CRC-32 of a committed chunk's rows of poincare, final_state and status, "
                                        "points in increasing order")
            f.create_group("written")
            for name, ps in (point_datasets or {}).items():
                fills.append((name, _create_point_dataset(f, name, n_points, ps)))
        _fill_and_publish(tmp, path, fills)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _fill_and_publish(tmp: Path, path: Path, fills) -> None:
    """Allocate every byte of `tmp`, write the fill values of `fills` raw, rename."""
    with h5py.File(tmp, "r", locking=False) as f:
        spans = [(name, _Span(f[name], tmp), value) for name, value in fills]
    fd = os.open(tmp, os.O_RDWR)
    try:
        size = os.fstat(fd).st_size
        try:
            os.posix_fallocate(fd, 0, size)
        except OSError as e:
            if e.errno == errno.ENOSPC:
                raise OSError(errno.ENOSPC, f"not enough disk space for {path}: the file needs {_human(size)}, "
                                            f"{_human(shutil.disk_usage(tmp.parent).free)} free") from None
            if e.errno not in (errno.EOPNOTSUPP, errno.EINVAL, errno.ENOSYS):
                raise
        for name, span, value in spans:
            count = int(np.prod(span.shape, dtype=np.int64))
            _raw_fill(fd, span.offset, count, span.dtype, value, f"fill {name}")
        os.fsync(fd)
    finally:
        os.close(fd)
    tmp.replace(path)
    _fsync_dir(path)


def _require_writable(f, path) -> None:
    v = int(f.attrs.get("format_version", 1))
    if v < 2:
        raise NotAGearjaxFile(f"{path} was written by an older gearjax (format {v}, without checksums): "
                              "it can be read but not resumed or extended; run the sweep again")


def _chunk_groups(point_chunk: np.ndarray, n_chunks: int) -> list[np.ndarray]:
    """The (increasing) point indices of each chunk."""
    order = np.argsort(point_chunk, kind="stable")
    bounds = np.searchsorted(point_chunk[order], np.arange(n_chunks + 1))
    return [order[bounds[k] : bounds[k + 1]] for k in range(n_chunks)]


def _crc(arrays, rows) -> int:
    crc = 0
    for a in arrays:
        crc = zlib.crc32(np.ascontiguousarray(a[rows]).tobytes(), crc)
    return crc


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
            _require_writable(f, path)
            try:
                self.committed = _committed(f)
                self.spans = {n: _Span(f[n], path) for n in (*self.committed, "chunk_done", "chunk_checksum")}
                done = f["chunk_done"][...]
                self.n_transient = int(json.loads(f.attrs["n_transient"])) if "n_transient" in f.attrs else 0
            except KeyError as e:
                raise _damaged(path, e) from None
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

    def commit(self, index: int, points, samples, final, status, transient=None) -> None:
        """Write chunk `index`: its point indices and arrays shaped `(k, n_second, ...)`
        (the engine's layout; the second axis is dropped for files without one).
        `transient` `(k, n_second)`, for files that have the dataset (default: the
        sweep's `n_transient` for every point)."""
        try:
            was_done = self._commit(int(index), points, samples, final, status, transient)
        except OSError as e:
            raise WriteFailed(
                f"writing chunk {index} of {self.path} failed ({e.strerror or e}); {self.n_safe} of "
                f"{self.n_chunks} chunks are safe in the file: `gearjax sweep --resume -o {self.path}` "
                "(gearjax.resume) finishes the run once the cause is fixed"
            ) from None
        self.n_safe += 0 if was_done else 1
        _inject_fault_after_commit()

    def _commit(self, index, points, samples, final, status, transient=None) -> bool:
        if not 0 <= index < self.n_chunks:
            raise ValueError(f"chunk {index} is out of range: {self.path} has {self.n_chunks} chunks")
        pts = np.asarray(points, dtype=np.int64)
        arrays = [np.asarray(samples), np.asarray(final), np.asarray(status)]
        if "transient" in self.committed:
            arrays.append(np.full(np.shape(status), self.n_transient) if transient is None else np.asarray(transient))
        if self.single:
            arrays = [a[:, 0] for a in arrays]
        order = np.argsort(pts, kind="stable")
        pts = pts[order]
        done_span, crc_span = self.spans["chunk_done"], self.spans["chunk_checksum"]
        was_done = os.pread(self.fd, 1, done_span.offset + index) == b"\x01"
        if was_done:  # a chunk redone after failing verification: not done while rewritten
            _raw_write(self.fd, b"\x00", done_span.offset + index, f"clear done flag of chunk {index}")
        crc = 0
        for name, a in zip(self.committed, arrays):
            span = self.spans[name]
            a = np.ascontiguousarray(a[order], dtype=span.dtype)
            if a.shape != (len(pts), *span.shape[1:]) or (len(pts) and not 0 <= pts[0] <= pts[-1] < span.shape[0]):
                raise ValueError(f"chunk {index}: {name} of shape {a.shape} does not fit {span.shape}")
            for lo, hi in _runs(pts):
                _raw_write(self.fd, a[lo:hi].tobytes(), span.offset + int(pts[lo]) * span.row,
                           f"{name} of chunk {index}")
            crc = zlib.crc32(a.tobytes(), crc)
        os.fdatasync(self.fd)
        _raw_write(self.fd, struct.pack("<I", crc), crc_span.offset + 4 * index, f"checksum of chunk {index}")
        _raw_write(self.fd, b"\x01", done_span.offset + index, f"done flag of chunk {index}")
        os.fdatasync(self.fd)
        return was_done


def write_chunk(path, index: int, points, samples, final, status) -> None:
    """Commit one finished chunk (its increasing point indices and results; arrays
    shaped `(k, n_second, ...)`) to a sweep file, holding the file's writer lock."""
    with WriterLock(path), SweepWriter(path) as w:
        w.commit(index, points, samples, final, status)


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
            spans = [_Span(f[n], path) for n in _committed(f)]
        except KeyError as e:
            raise _damaged(path, e) from None
    maps = [s.memmap(path) for s in spans]
    groups = _chunk_groups(point_chunk, len(done))
    bad = [k for k in np.flatnonzero(done).tolist() if _crc(maps, groups[k]) != int(crcs[k])]
    return done, bad


def read_status(path) -> np.ndarray:
    """`status` as `(points, n_second)`, with points of chunks not committed at -1."""
    with open_gearjax(path, kind="sweep") as f:
        try:
            done = f["chunk_done"][...].astype(bool)
            st = f["status"][...]
            if "point_chunk" in f:
                st[~done[f["point_chunk"][...]]] = STATUS_NOT_RUN
        except (KeyError, OSError) as e:
            raise _damaged(path, e) from None
    return st[:, None] if st.ndim == 1 else st


def read_sweep(path, components=None, states: bool = True, damaged: str = "raise") -> dict:
    """Everything a sweep file holds, as NumPy arrays and plain attributes.

    Only committed chunks are read: the points of chunks not marked done read as not
    run (NaN, status -1), so a file can be read while a run writes it.

    - `components`: read only these recorded state indices of `poincare` (MODEL.md
      indices; those not recorded are left out). `states=False` skips `final_state` and
      `initial_state`. Both keep memory small for large files.
    - `damaged`: when everything is read, committed chunks are checked against their
      checksums: `"raise"` raises [`DamagedFile`][] naming them, `"mask"` reads them
      as not run.
    """
    path = Path(path)
    with open_gearjax(path, kind="sweep") as f:
        try:
            attrs = dict(f.attrs)
            varied = json.loads(attrs["varied"])
            done = f["chunk_done"][...].astype(bool)
            point_chunk = f["point_chunk"][...] if "point_chunk" in f else None
            recorded = f["state"][...].tolist()
            full = components is None and states
            if components is None:
                comps, pc = recorded, f["poincare"][...]
            else:
                pos = [recorded.index(c) for c in components if c in recorded] or [0]
                comps = [recorded[p] for p in pos]
                pc = np.stack([f["poincare"][..., p] for p in pos], axis=-1)
            single = f["poincare"].ndim == 3
            fs = f["final_state"][...] if states else None
            st = f["status"][...]
            tr = f["transient"][...] if "transient" in f else None
            ini = f["initial_state"][...] if states else None
            values = {n: f[n][...] for n in varied}
            if full and point_chunk is not None:
                groups = _chunk_groups(point_chunk, len(done))
                crcs = f["chunk_checksum"][...]
                arrays = (pc, fs, st) if tr is None else (pc, fs, st, tr)
                bad = [k for k in np.flatnonzero(done).tolist() if _crc(arrays, groups[k]) != int(crcs[k])]
                if bad and damaged == "raise":
                    raise DamagedFile(
                        f"{path} is damaged: chunk(s) {', '.join(map(str, bad))} do not match their checksums; "
                        f"`gearjax sweep --resume -o {path}` redoes them"
                    )
                done[bad] = False
        except (KeyError, OSError, ValueError) as e:
            if isinstance(e, DamagedFile):
                raise
            raise _damaged(path, e) from None
    if point_chunk is not None:
        pending = ~done[point_chunk]
        if pending.any():
            pc = np.array(pc)
            pc[pending] = np.nan
            st[pending] = STATUS_NOT_RUN
            if fs is not None:
                fs[pending] = np.nan
            if tr is not None:
                tr[pending] = -1
    # Internally every sweep has a second axis (initial conditions or directions).
    if single:
        pc, st = pc[:, None], st[:, None]
        fs = None if fs is None else fs[:, None]
        tr = None if tr is None else tr[:, None]
    out = {
        "poincare": pc,
        "status": st,
        "transient": tr,
        "final_state": fs,
        "initial_state": ini,
        "chunk_done": done,
        "point_chunk": point_chunk,
        "values": values,
        "components": comps,
        "recorded": recorded,
        "attrs": attrs,
    }
    try:
        out["spec"] = {k: json.loads(attrs[k]) for k in ("mode", "grid_shape", "n_transient", "n_record",
                                                          "continuation", "seed", "vary")}
        out["spec"]["single"] = json.loads(attrs["single"]) if "single" in attrs else False
        for k in ("labels", "max_transient", "settle_extend"):
            if k in attrs:
                out["spec"][k] = json.loads(attrs[k])
        out["settings"] = settings_from_attrs(attrs)
    except (KeyError, ValueError, TypeError) as e:
        raise _damaged(path, e) from None
    out["base_params"] = params_from_attrs(attrs)
    return out


def sweep_point_params(path, index: int) -> dict:
    """The parameter values of point `index` of a sweep file, by name."""
    with open_gearjax(path, kind="sweep") as f:
        try:
            attrs = dict(f.attrs)
            n = int(attrs["n_points"])
            if not 0 <= index < n:
                raise IndexError(f"point {index} is out of range: {path} holds {n} points")
            values = params_from_attrs(attrs)
            for name in json.loads(attrs["varied"]):
                values[name] = float(f[name][index])
        except (KeyError, OSError) as e:
            raise _damaged(path, e) from None
    return values


def summary(path) -> dict:
    """What `gearjax info` prints: the root attributes and, for a sweep, its shape,
    varied ranges, progress (chunks done, those failing their checksum, the live
    writer) and the count of each status among committed points."""
    path = Path(path)
    with open_gearjax(path) as f:
        try:
            attrs = dict(f.attrs)
            out = {"kind": str(attrs["kind"]), "attrs": attrs}
            if out["kind"] == "sweep":
                varied = json.loads(attrs["varied"])
                out["ranges"] = {n: (float(np.min(f[n])), float(np.max(f[n]))) for n in varied}
                out["poincare_shape"] = tuple(f["poincare"].shape)
                out["state_names"] = json.loads(f["state"].attrs["names"])
            elif out["kind"] == "orbit":
                out["n_samples"] = int(f["ys"].shape[0])
                out["n_periods"] = int(f["poincare"].shape[0])
            else:
                out["datasets"] = {}
                f.visititems(lambda k, o: out["datasets"].__setitem__(k, tuple(o.shape))
                             if isinstance(o, h5py.Dataset) else None)  # fmt: skip
        except (KeyError, OSError, ValueError) as e:
            raise _damaged(path, e) from None
    if out["kind"] == "sweep":
        done, bad = verify_chunks(path)
        out["chunks_done"], out["n_chunks"], out["bad_chunks"] = int(done.sum()), len(done), bad
        st = read_status(path)
        out["status_counts"] = {int(k): int(c) for k, c in zip(*np.unique(st, return_counts=True))}
        out["writer"] = writer_of(path)
    return out


# Per-point datasets added later (analysis results) ------------------------------------
_POINT_SPEC_KEYS = {"shape", "dtype", "fill", "attrs", "dims"}


def _create_point_dataset(f, name: str, n_points: int, spec: Mapping) -> object:
    unknown = set(spec) - _POINT_SPEC_KEYS
    if unknown:
        raise ValueError(f"point dataset {name!r}: unknown key(s) {', '.join(sorted(unknown))}; "
                         f"known: {', '.join(sorted(_POINT_SPEC_KEYS))}")
    extra = tuple(int(s) for s in spec.get("shape", ()))
    dtype = np.dtype(spec.get("dtype", "f8")).newbyteorder("<")
    fill = spec.get("fill", np.nan if dtype.kind == "f" else 0)
    ds = _fixed_dataset(f, name, shape=(n_points, *extra), dtype=dtype, fill=fill)
    for k, v in (spec.get("attrs") or {}).items():
        ds.attrs[k] = v
    ds.dims[0].attach_scale(f["point"])
    for k, d in enumerate(spec.get("dims") or (), start=1):
        if d not in f:
            _fixed_dataset(f, d, np.arange(extra[k - 1]), dtype="<i8").make_scale(d)
        if f[d].shape != (extra[k - 1],):
            raise ValueError(f"point dataset {name!r}: axis {d!r} has length {f[d].shape[0]}, not {extra[k - 1]}")
        ds.dims[k].attach_scale(f[d])
    w = _fixed_dataset(f, f"written/{name}", np.zeros(n_points), dtype="u1")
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
            _require_writable(f, path)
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
        tmp = _part(path)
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
                    fills.append((name, _create_point_dataset(f, name, n_points, spec)))
            _fill_and_publish(tmp, path, fills)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise


def _point_index(index, n_points: int) -> np.ndarray:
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
            _require_writable(f, path)
            if name not in f or f"written/{name}" not in f:
                raise KeyError(f"{path} has no point dataset {name!r}; add it with add_point_datasets")
            span, flags = _Span(f[name], path), _Span(f[f"written/{name}"], path)
        pts = _point_index(index, span.shape[0])
        vals = np.broadcast_to(np.asarray(values), (len(pts), *span.shape[1:]))
        order = np.argsort(pts, kind="stable")
        pts, vals = pts[order], np.ascontiguousarray(vals[order], dtype=span.dtype)
        if len(np.unique(pts)) != len(pts):
            raise ValueError("write_point_dataset: a point is given twice")
        fd = os.open(path, os.O_RDWR)
        try:
            runs = _runs(pts)
            for flag in (b"\x00", b"\x01"):
                if flag == b"\x01":
                    for lo, hi in runs:
                        _raw_write(fd, vals[lo:hi].tobytes(), span.offset + int(pts[lo]) * span.row, f"{name} values")
                    os.fdatasync(fd)
                for lo, hi in runs:
                    _raw_write(fd, flag * (hi - lo), flags.offset + int(pts[lo]), f"written/{name} flags")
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


# Merging shards -----------------------------------------------------------------------
_VOLATILE = {"created", "command_line", "shard", "git_commit", "merged_from"}


def merge_sweep_files(paths, output, *, overwrite: bool = False, command_line: str | None = None) -> None:
    """Join shard files of one sweep into `output` (written as `<output>.part`, then
    renamed). Refuses a file given twice, an output among the inputs, files that
    overlap (the same shard, or a chunk done in two), a shard still being written and
    committed chunks that fail their checksums."""
    paths = [Path(p) for p in paths]
    output = Path(output)
    if not paths:
        raise ValueError("merge needs at least one file")
    for i, p in enumerate(paths):
        if not p.exists():
            raise FileNotFoundError(f"no such file: {p}")
        for q in paths[:i]:
            if os.path.samefile(p, q):
                raise ValueError(f"{p} is given twice" + ("" if p == q else f" (as {q} and {p})"))
        if output.exists() and os.path.samefile(p, output):
            raise ValueError(f"the output {output} is one of the files to merge")
    attrs, dones = [], []
    for p in paths:
        with open_gearjax(p, kind="sweep") as f:
            _require_writable(f, p)
            attrs.append(dict(f.attrs))
        w = writer_of(p)
        if w is not None:
            raise ValueError(f"{p} is still being written ({_describe_holder(w)}); merge it once that run ends")
        done, bad = verify_chunks(p)
        if bad:
            raise DamagedFile(f"{p} is damaged: chunk(s) {', '.join(map(str, bad))} do not match their checksums; "
                              f"`gearjax sweep --resume -o {p}` redoes them")
        dones.append(done)
    first = attrs[0]
    for p, a in zip(paths[1:], attrs[1:]):
        for k in set(first) | set(a):
            if k in _VOLATILE or k.startswith("version_"):
                continue
            va, vb = first.get(k), a.get(k)
            if not np.array_equal(np.asarray(va), np.asarray(vb)):
                raise ValueError(f"{p} is not a shard of the same sweep as {paths[0]}: attribute {k!r} differs")
    for i, p in enumerate(paths):
        for j in range(i):
            si, sj = json.loads(attrs[i]["shard"]), json.loads(attrs[j]["shard"])
            if si is not None and si == sj:
                raise ValueError(f"{paths[j]} and {p} are both shard {si[0]}/{si[1]}: they overlap")
            both = np.flatnonzero(dones[i] & dones[j])
            if len(both):
                raise ValueError(f"{paths[j]} and {p} overlap: both hold chunk {int(both[0])}")
    with WriterLock(output, command_line):
        check_new_output(output, overwrite=overwrite)
        tmp = _part(output)
        try:
            shutil.copyfile(paths[0], tmp)
            with h5py.File(tmp, "r+", locking=False) as out:
                groups = _chunk_groups(out["point_chunk"][...], len(dones[0]))
                for p, done in zip(paths[1:], dones[1:]):
                    with h5py.File(p, "r", locking=False) as f:
                        rows = np.sort(np.concatenate([groups[k] for k in np.flatnonzero(done)] or [[]])).astype(int)
                        if len(rows):
                            for name in _committed(out):
                                out[name][rows] = f[name][rows]
                        d = np.flatnonzero(done)
                        if len(d):
                            out["chunk_checksum"][d] = f["chunk_checksum"][d]
                            out["chunk_done"][d] = 1
                        for name in f["written"] if "written" in f else ():
                            w = f[f"written/{name}"][...].astype(bool)
                            if name in out and w.any():
                                out[name][np.flatnonzero(w)] = f[name][np.flatnonzero(w)]
                                out[f"written/{name}"][np.flatnonzero(w)] = 1
                out.attrs["shard"] = json.dumps(None)
                out.attrs["command_line"] = command_line if command_line is not None else " ".join(sys.argv)
                out.attrs["merged_from"] = json.dumps([str(p) for p in paths])
            _publish(tmp, output)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise


# Analysis of a sweep (gearjax analyse) ------------------------------------------------

ANALYSIS_DATASETS = {
    "motion": ("i1", -1, "motion class: index into the attribute 'names' (-1 not analysed)"),
    "motion_period": ("i2", 0, "period in mesh periods (periodic points; for not-settled ones the period approached)"),
    "max_multiplier": ("f8", np.nan, "largest Floquet multiplier modulus of the point's periodic orbit (NaN: none)"),
    "bifurcation": ("i1", -1, "type of the critical multiplier: 0 fold, 1 period-doubling, 2 Neimark-Sacker"),
    "lyapunov": ("f8", np.nan, "largest Lyapunov exponent per unit of dimensionless time tau"),
}
"""The analysis's per-point datasets: name to (dtype, fill value, description)."""

_analysis_commits = 0


def remove_point_datasets(path, names) -> None:
    """Remove per-point datasets (and their `written` flags) from a sweep file,
    crash-safely: the file is copied to `<path>.part`, changed there and renamed."""
    path = Path(path)
    with WriterLock(path):
        with open_gearjax(path, kind="sweep") as f:
            _require_writable(f, path)
            present = [n for n in names if n in f]
        if not present:
            return
        tmp = _part(path)
        try:
            shutil.copyfile(path, tmp)
            with h5py.File(tmp, "r+", locking=False) as f:
                for n in present:
                    for key in (n, f"written/{n}"):
                        if key in f:
                            del f[key]
            _fill_and_publish(tmp, path, [])
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise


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
                             "use --redo to replace it")  # fmt: skip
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
        specs[name] = dict(shape=shape, dtype=dtype, fill=fill, attrs=attrs, dims=dims)
    add_point_datasets(path, specs)


def write_analysis(path, points, results: dict, commit: bool = False) -> None:
    """Write analysis results of whole points (arrays of `(len(points), *trailing)`),
    crash-safely ([`write_point_dataset`][]), `lyapunov` last: a point whose
    `lyapunov` is written has all its batch's results. `commit` counts an analysis
    chunk (for fault injection in tests)."""
    global _analysis_commits
    names = [n for n in ANALYSIS_DATASETS if n in results and n != "lyapunov"]
    names += ["lyapunov"] if "lyapunov" in results else []
    for name in names:
        write_point_dataset(path, name, np.asarray(points), results[name])
    if commit:
        # Fault injection for tests (GEARJAX_FAULT_KILL_AFTER_ANALYSIS_CHUNKS=K): SIGKILL
        # after the K-th committed analysis chunk, at a deterministic point.
        _analysis_commits += 1
        k = os.environ.get("GEARJAX_FAULT_KILL_AFTER_ANALYSIS_CHUNKS")
        if k is not None and _analysis_commits == int(k):
            os.kill(os.getpid(), signal.SIGKILL)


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
    out = {n: arrays[n] for n in ANALYSIS_DATASETS}
    out.update(names=names, options=options, done=arrays["motion_written"])
    return out
