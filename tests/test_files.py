"""Files that can be trusted: a fixed structure, commits that survive a kill at any
write, honest write failures, one writer per file, readers that never stop it.

Every fault is injected at a deterministic point (the N-th raw write of a process,
`GEARJAX_FAULT_KILL_AT_WRITE` / `GEARJAX_FAULT_FAIL_AT_WRITE`, or after the K-th
commit), never after a wait. "Identical" means every dataset of the file equal bit
for bit (`tobytes`) to that of an uninterrupted run; only the provenance attributes
(creation time, command line) differ between runs.
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from helpers import run_cli

import gearjax
from gearjax import GearParams, _io
from gearjax._io._atomic import Span as _Span

ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}
OMEGAS = "0.2,0.3,0.25,0.35,2.0,2.4"  # chunks {0, 2}, {1, 3}, {4, 5}: rows apart in the file
ARGS = ["--vary", f"omega={OMEGAS}", "--transient", "4", "--record", "3", "--chunk-size", "2", "--devices", "1",
        "--no-png", "-q"]
MESH = gearjax._integrate.SWEEP_DATASETS  # the mesh measures, committed with each chunk
DATASETS = ("poincare", "final_state", "status", "chunk_done", "chunk_checksum", "point_chunk", "initial_state",
            "omega", "point", "sample", "state", "chunk", *MESH)
REPLAY = """
import sys
import numpy as np
from gearjax import _integrate, _io
d = np.load(sys.argv[2])
for k in range(int(sys.argv[3])):
    mesh = {n: d[f"m{k}_{n}"] for n in _integrate.SWEEP_DATASETS}
    _io.write_chunk(sys.argv[1], k, d[f"p{k}"], d[f"s{k}"], d[f"f{k}"], d[f"t{k}"], mesh=mesh)
"""


def cli(*args, env=None, cwd=None):
    return run_cli(*args, env={**ENV, **(env or {})}, cwd=cwd, subprocess=True)


def read_trace(path) -> list[tuple[int, str]]:
    return [(int(n), what) for n, what, *_ in (line.split("\t") for line in Path(path).read_text().splitlines())]


def assert_identical(a, b):
    with h5py.File(a, "r", locking=False) as fa, h5py.File(b, "r", locking=False) as fb:
        for name in DATASETS:
            x, y = fa[name][...], fb[name][...]
            assert x.dtype == y.dtype and x.shape == y.shape, name
            assert x.tobytes() == y.tobytes(), f"{name} differs"


@pytest.fixture(scope="module")
def ref(tmp_path_factory):
    """An uninterrupted CLI run with its trace of raw writes, an empty file of the same
    run (the first commit's first write failed) and each chunk's arrays."""
    d = tmp_path_factory.mktemp("ref")
    r = cli("sweep", *ARGS, "-o", d / "ref.h5", env={"GEARJAX_TRACE_WRITES": str(d / "trace")})
    assert r.returncode == 0, r.stderr
    writes = read_trace(d / "trace")
    first_commit = next(n for n, what in writes if what.endswith("of chunk 0"))
    r = cli("sweep", *ARGS, "-o", d / "empty.h5", env={"GEARJAX_FAULT_FAIL_AT_WRITE": str(first_commit)})
    assert r.returncode == 1 and "0 of 3 chunks are safe" in r.stderr, r.stderr
    data = _io.read_sweep(d / "ref.h5")
    arrays = {}
    for k in range(3):
        rows = np.flatnonzero(data["point_chunk"] == k)
        arrays.update({f"p{k}": rows, f"s{k}": data["poincare"][rows], f"f{k}": data["final_state"][rows],
                       f"t{k}": data["status"][rows]})
        arrays.update({f"m{k}_{n}": data["mesh"][n][rows] for n in MESH})
    np.savez(d / "chunks.npz", **arrays)
    return dict(dir=d, path=d / "ref.h5", empty=d / "empty.h5", writes=writes, npz=d / "chunks.npz", data=data)


def copy_of(src, dst):
    shutil.copyfile(src, dst)
    return dst


def test_structure_is_fixed_at_creation(ref, tmp_path):
    """Every dataset is contiguous, uncompressed and allocated; a commit changes only
    the chunk's rows, its checksum and its flag, and not the file's size."""
    with h5py.File(ref["path"], "r", locking=False) as f:
        names = []
        f.visititems(lambda n, o: names.append(n) if isinstance(o, h5py.Dataset) else None)
        for n in names:
            ds = f[n]
            assert ds.chunks is None and ds.compression is None and ds.id.get_offset() is not None, n
        spans = {n: _Span(f[n], ref["path"]) for n in ("poincare", "final_state", "status", "chunk_done",
                                                            "chunk_checksum", *MESH)}
        rows = np.flatnonzero(f["point_chunk"][...] == 1)
    assert len(rows) == 2 and rows[1] - rows[0] > 1  # the chunk's points are apart: several writes
    path = copy_of(ref["empty"], tmp_path / "x.h5")
    before = np.fromfile(path, np.uint8)
    d = np.load(ref["npz"])
    _io.write_chunk(path, 1, d["p1"], d["s1"], d["f1"], d["t1"], mesh={n: d[f"m1_{n}"] for n in MESH})
    after = np.fromfile(path, np.uint8)
    assert before.shape == after.shape
    allowed = np.zeros(len(before), bool)
    for name in ("poincare", "final_state", "status", *MESH):
        s = spans[name]
        for r in rows:
            allowed[s.offset + r * s.row : s.offset + (r + 1) * s.row] = True
    allowed[spans["chunk_checksum"].offset + 4 : spans["chunk_checksum"].offset + 8] = True
    allowed[spans["chunk_done"].offset + 1] = True
    changed = before != after
    assert changed.any() and not (changed & ~allowed).any()
    assert not (tmp_path / "x.h5.lock").exists()


@pytest.mark.slow  # a killed writer at each write of a commit: 3 processes (35 s)
def test_kill_at_every_write_of_a_commit_then_resume_is_identical(ref, tmp_path):
    """SIGKILL at each raw write of the second chunk's commit (the write itself torn in
    half), then `resume`: identical to the uninterrupted run each time."""
    trace = tmp_path / "trace"
    path = copy_of(ref["empty"], tmp_path / "traced.h5")
    r = subprocess.run([sys.executable, "-c", REPLAY, path, ref["npz"], "2"],
                       env={**ENV, "GEARJAX_TRACE_WRITES": str(trace)}, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    points = [n for n, what in read_trace(trace) if "chunk 1" in what]
    assert len(points) >= 8  # 2 runs of rows in each of 3 datasets, checksum, flag
    identical = 0
    for n in points:
        path = copy_of(ref["empty"], tmp_path / f"k{n}.h5")
        r = subprocess.run([sys.executable, "-c", REPLAY, path, ref["npz"], "2"],
                           env={**ENV, "GEARJAX_FAULT_KILL_AT_WRITE": str(n)}, capture_output=True, text=True)
        assert r.returncode == -9, r.stderr
        assert path.with_name(path.name + ".lock").exists()  # a stale lock, taken over below
        done = _io.read_sweep(path)["chunk_done"]
        assert done.tolist() == [True, False, False]
        gearjax.resume(path, output=gearjax.Output(keep_in_memory=False), execution=gearjax.Execution(progress=False))
        assert not path.with_name(path.name + ".lock").exists()
        assert_identical(path, ref["path"])
        identical += 1
    assert identical == len(points)


@pytest.mark.slow
def test_cli_killed_at_every_write_of_a_run_then_resume_is_identical(ref, tmp_path):
    """The real command line killed at each of its raw writes (the fills at creation,
    every write of every commit): the file is restarted (killed before it was renamed
    into place) or resumed, and ends identical."""
    outcomes = {"resumed": 0, "restarted": 0}
    for n, what in ref["writes"]:
        out = tmp_path / f"w{n}.h5"
        r = cli("sweep", *ARGS, "-o", out, env={"GEARJAX_FAULT_KILL_AT_WRITE": str(n)})
        assert r.returncode == -9, (n, what, r.stderr)
        if what.startswith("fill"):
            assert not out.exists()
            r = cli("sweep", "--resume", "-o", out, "-q", "--no-png")
            assert r.returncode == 2 and "start the run again" in r.stderr
            r = cli("sweep", *ARGS, "-o", out)
            assert r.returncode == 0, r.stderr
            outcomes["restarted"] += 1
        else:
            gearjax.resume(out, output=gearjax.Output(keep_in_memory=False),
                           execution=gearjax.Execution(progress=False))
            outcomes["resumed"] += 1
        assert_identical(out, ref["path"])
    print(f"kill points: {len(ref['writes'])}, {outcomes}")
    assert sum(outcomes.values()) == len(ref["writes"])


def strace_pwrites(cmd, env, out_trace):
    return subprocess.run(["strace", "-f", "-qq", "-e", "trace=pwrite64", "-o", str(out_trace), *cmd],
                          capture_output=True, text=True, env=env, timeout=600)


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("strace") is None, reason="needs strace")
def test_strace_kill_at_every_pwrite_then_resume_is_identical(ref, tmp_path):
    """An independent tool: strace kills the process at its N-th `pwrite64`, HDF5's own
    writes while creating the file included."""
    base = [sys.executable, "-m", "gearjax.cli", "sweep", *ARGS]
    r = strace_pwrites([*base, "-o", str(tmp_path / "count.h5")], ENV, tmp_path / "count.txt")
    assert r.returncode == 0, r.stderr
    n_writes = sum("pwrite64(" in line for line in (tmp_path / "count.txt").read_text().splitlines())
    assert n_writes > 20
    outcomes = {"resumed": 0, "restarted": 0}
    for n in range(1, n_writes + 1):
        out = tmp_path / f"s{n}.h5"
        cmd = ["strace", "-f", "-qq", "-o", "/dev/null", "-e", "trace=pwrite64",
               "-e", f"inject=pwrite64:signal=SIGKILL:when={n}", *base, "-o", str(out)]
        r = subprocess.run(cmd, capture_output=True, text=True, env=ENV, timeout=600)
        assert r.returncode != 0, n
        if out.exists():
            gearjax.resume(out, output=gearjax.Output(keep_in_memory=False),
                           execution=gearjax.Execution(progress=False))
            outcomes["resumed"] += 1
        else:
            r = cli("sweep", *ARGS, "-o", out)
            assert r.returncode == 0, r.stderr
            outcomes["restarted"] += 1
        assert_identical(out, ref["path"])
    print(f"strace kill points: {n_writes}, {outcomes}")


def test_damaged_chunk_is_reported_and_redone(ref, tmp_path):
    path = copy_of(ref["path"], tmp_path / "d.h5")
    with h5py.File(path, "r", locking=False) as f:
        span = _Span(f["poincare"], path)
        row = int(np.flatnonzero(f["point_chunk"][...] == 2)[0])
    with open(path, "r+b") as fh:
        fh.seek(span.offset + row * span.row + 8)
        fh.write(b"\x00" * 8)
    with pytest.raises(_io.DamagedFile, match=r"chunk\(s\) 2 do not match their checksums"):
        gearjax.load(path)
    assert _io.verify_chunks(path)[1] == [2]
    assert "damaged: chunk(s) 2" in cli("info", path).stdout
    gearjax.resume(path, output=gearjax.Output(keep_in_memory=False), execution=gearjax.Execution(progress=False))
    assert_identical(path, ref["path"])


def test_write_failure_stops_with_one_line_and_resume_finishes(ref, tmp_path):
    """A failed write (a full disk, injected) at the second chunk's checksum: exit 1, one
    line saying how many chunks are safe; the chunk is not marked done; resume is
    identical to the uninterrupted run."""
    n = next(n for n, what in ref["writes"] if what == "checksum of chunk 1")
    out = tmp_path / "f.h5"
    r = cli("sweep", *ARGS, "-o", out, env={"GEARJAX_FAULT_FAIL_AT_WRITE": str(n)})
    assert r.returncode == 1
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "No space left on device" in lines[0], r.stderr
    assert "1 of 3 chunks are safe" in lines[0] and f"--resume -o {out}" in lines[0]
    data = _io.read_sweep(out)
    assert data["chunk_done"].tolist() == [True, False, False]
    assert np.all(data["status"][data["point_chunk"] != 0] == -1)
    gearjax.resume(out, output=gearjax.Output(keep_in_memory=False), execution=gearjax.Execution(progress=False))
    assert_identical(out, ref["path"])


@pytest.fixture
def tmpfs(tmp_path):
    """Mount a small tmpfs (needs root and mount rights; skipped otherwise)."""
    mounts = []

    def mount(name, opts):
        d = tmp_path / name
        d.mkdir()
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(d)], capture_output=True, text=True)
        if r.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs: {r.stderr.strip()}")
        mounts.append(d)
        return d

    yield mount
    for d in mounts:
        subprocess.run(["umount", str(d)], capture_output=True)


@pytest.mark.slow  # a tmpfs filled up mid-run, in subprocesses (32 s)
def test_full_disk(ref, tmp_path, tmpfs):
    """On a real small tmpfs: a file that does not fit is refused before work; a run
    whose disk fills up after its file was created still completes (every byte was
    allocated at creation), and the PNG that no longer fits fails with one line."""
    disk = tmpfs("disk", "size=192k")
    r = cli("sweep", "--vary", "omega=0.3:2.5:600", "--transient", "30", "--record", "30", "--chunk-size", "4",
            "--no-png", "-o", disk / "big.h5")
    assert r.returncode == 2 and "not enough disk space" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert list(disk.iterdir()) == []
    out = disk / "f.h5"
    r = cli("sweep", *ARGS, "-o", out, env={"GEARJAX_FAULT_KILL_AFTER_CHUNKS": "1"})
    assert r.returncode == -9
    fd = os.open(disk / "filler", os.O_WRONLY | os.O_CREAT)  # fill the disk to the last byte
    try:
        while os.write(fd, b"\xff" * 4096) > 0:
            pass
    except OSError:
        pass
    finally:
        os.close(fd)
    assert shutil.disk_usage(disk).free < 4096
    r = cli("sweep", "--resume", "-o", out, "-q")
    assert r.returncode == 1, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "f.png" in lines[0] and "No space left" in lines[0] and "is complete" in lines[0]
    assert_identical(out, ref["path"])


def test_read_only_directory(tmpfs):
    ro = tmpfs("ro", "ro,size=64k")
    r = cli("sweep", *ARGS, "-o", ro / "x.h5")
    assert r.returncode == 2 and f"cannot write in {ro} (read-only" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert list(ro.iterdir()) == []


@pytest.mark.slow  # six CLI processes around a held lock (53 s)
def test_second_writer_is_refused_and_readers_do_not_stop_a_writer(ref, tmp_path):
    out = tmp_path / "w.h5"
    r = cli("sweep", *ARGS, "-o", out, env={"GEARJAX_FAULT_KILL_AFTER_CHUNKS": "1"})
    assert r.returncode == -9
    before = out.read_bytes()
    with _io.WriterLock(out, "gearjax sweep (the first run)"):
        for extra in (["--set", "xi=0.2"], ["--set", "xi=0.2", "--overwrite"]):
            r = cli("sweep", *ARGS, *extra, "-o", out)
            assert r.returncode == 2
            lines = r.stderr.strip().splitlines()
            assert len(lines) == 1 and str(out) in lines[0] and f"pid {os.getpid()}" in lines[0], r.stderr
            assert "the first run" in lines[0]
        r = cli("sweep", "--resume", "-o", out, "-q", "--no-png")
        assert r.returncode == 2 and "being written by another run" in r.stderr
        info = cli("info", out)
        assert info.returncode == 0 and f"chunks done: 1 of 3 (being written now by pid {os.getpid()}" in info.stdout
    assert out.read_bytes() == before  # the refused writers did not touch it
    # A third-party reader holding the file (HDF5's own file lock included) does not stop
    # the writer, which never opens the file through HDF5 after creating it.
    with h5py.File(out, "r") as reader:
        r = cli("sweep", "--resume", "-o", out, "-q", "--no-png")
        assert r.returncode == 0, r.stderr
        assert reader["chunk_done"].shape == (3,)
    assert_identical(out, ref["path"])
    assert not out.with_name(out.name + ".lock").exists()
    assert "chunks done: 3 of 3\n" in cli("info", out).stdout


def test_stale_lock_is_recognised(ref, tmp_path):
    out = copy_of(ref["empty"], tmp_path / "s.h5")
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    lock = out.with_name(out.name + ".lock")
    lock.write_text(f'{{"pid": {int(dead.stdout)}, "host": "{os.uname().nodename}", "command": "old"}}')
    assert _io.writer_of(out) is None  # the pid is gone
    with _io.WriterLock(out) as held:
        assert held.stale["command"] == "old"
    assert not lock.exists()


def test_shard_resume_runs_its_shard_only_and_merge(ref, tmp_path):
    s0, s1 = tmp_path / "s0.h5", tmp_path / "s1.h5"
    r = cli("sweep", *ARGS, "--shard", "0/2", "-o", s0, env={"GEARJAX_FAULT_KILL_AFTER_CHUNKS": "1"})
    assert r.returncode == -9
    gearjax.resume(s0, output=gearjax.Output(keep_in_memory=False), execution=gearjax.Execution(progress=False))
    assert _io.read_sweep(s0)["chunk_done"].tolist() == [True, False, True]
    kw = dict(n_transient=4, n_record=3)
    omegas = [float(v) for v in OMEGAS.split(",")]
    gearjax.sweep(GearParams(), {"omega": omegas}, path=s1, **kw,
                  execution=gearjax.Execution(chunk_size=2, devices=1, progress=False, shard=(1, 2)))
    with pytest.raises(ValueError, match="given twice"):
        gearjax.merge([s0, s0], tmp_path / "m.h5")
    dup = copy_of(s0, tmp_path / "dup.h5")
    with pytest.raises(ValueError, match="both shard 0/2"):
        gearjax.merge([s0, dup], tmp_path / "m.h5")
    with pytest.raises(ValueError, match="one of the files to merge"):
        gearjax.merge([s0, s1], s1)
    gearjax.merge([s0, s1], tmp_path / "m.h5")
    assert_identical(tmp_path / "m.h5", ref["path"])
    with pytest.raises(FileExistsError, match="--overwrite"):
        gearjax.merge([s0, s1], tmp_path / "m.h5")
    gearjax.merge([s0, s1], tmp_path / "m.h5", overwrite=True)


def test_existing_output_is_refused(ref, tmp_path):
    omegas = [float(v) for v in OMEGAS.split(",")]
    kw = dict(n_transient=4, n_record=3, execution=gearjax.Execution(chunk_size=2, devices=1, progress=False))
    done = copy_of(ref["path"], tmp_path / "done.h5")
    with pytest.raises(FileExistsError, match="done.h5 exists: pass --overwrite"):
        gearjax.sweep(GearParams(), {"omega": omegas}, path=done, **kw)
    part = copy_of(ref["empty"], tmp_path / "part.h5")
    with pytest.raises(FileExistsError, match=r"interrupted run \(0 of 3 chunks done\): finish it with --resume"):
        gearjax.sweep(GearParams(), {"omega": omegas}, path=part, **kw)
    gearjax.sweep(GearParams(), {"omega": omegas}, path=part, **kw, output=gearjax.Output(overwrite=True))
    assert_identical(part, ref["path"])


def test_point_datasets_added_later(ref, tmp_path):
    """The generic way for analysis steps to store per-point results in a sweep file."""
    path = copy_of(ref["path"], tmp_path / "a.h5")
    specs = {"motion": dict(dtype="i1", fill=-1, attrs={"description": "motion class"}),
             "lyapunov": dict(shape=(2,), dims=("exponent",))}
    _io.add_point_datasets(path, specs)
    before = path.read_bytes()
    _io.add_point_datasets(path, specs)  # the same again: nothing to do
    assert path.read_bytes() == before
    with pytest.raises(ValueError, match="replace=True"):
        _io.add_point_datasets(path, {"motion": dict(dtype="f8")})
    with pytest.raises(ValueError, match="not a point dataset"):
        _io.add_point_datasets(path, {"status": dict(dtype="f8")}, replace=True)
    _io.write_point_dataset(path, "motion", [4, 1], [2, 1])
    _io.write_point_dataset(path, "lyapunov", slice(0, 2), [[-0.1, -0.2], [0.3, -0.4]])
    values, written = _io.read_point_dataset(path, "motion")
    assert values.tolist() == [-1, 1, -1, -1, 2, -1] and written.tolist() == [0, 1, 0, 0, 1, 0]
    lv, lw = _io.read_point_dataset(path, "lyapunov")
    np.testing.assert_array_equal(lv[:2], [[-0.1, -0.2], [0.3, -0.4]])
    assert np.isnan(lv[2:]).all() and lw.tolist() == [1, 1, 0, 0, 0, 0]
    assert_identical(path, ref["path"])  # the sweep's own data are untouched
    # A kill while writing the values leaves those points unwritten, the others intact.
    trace = tmp_path / "trace"
    code = "import sys; from gearjax import _io; _io.write_point_dataset(sys.argv[1], 'motion', [0, 1], [3, 3])"
    r = subprocess.run([sys.executable, "-c", code, path], capture_output=True, text=True,
                       env={**ENV, "GEARJAX_TRACE_WRITES": str(trace)})
    assert r.returncode == 0
    n_values = next(n for n, what in read_trace(trace) if what == "motion values")
    _io.write_point_dataset(path, "motion", [0, 1], [-1, 1])
    r = subprocess.run([sys.executable, "-c", code, path], capture_output=True, text=True,
                       env={**ENV, "GEARJAX_FAULT_KILL_AT_WRITE": str(n_values)})
    assert r.returncode == -9
    values, written = _io.read_point_dataset(path, "motion")
    assert written.tolist() == [0, 0, 0, 0, 1, 0] and values[4] == 2
    xr = pytest.importorskip("xarray")
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        assert ds["motion"].dims == ("point",) and ds["lyapunov"].dims == ("point", "exponent")


def test_batch_shapes_that_do_not_broadcast_are_named():
    with pytest.raises(ValueError, match=r"'xi' has batch shape \(4,\), which does not broadcast with 'omega' \(3,\)"):
        GearParams(omega=np.ones(3), xi=np.full(4, 0.1))
