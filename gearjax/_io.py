"""HDF5 files of gearjax results. The only module that imports h5py."""

from __future__ import annotations

import datetime
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np

from ._model import PARAM_NAMES, STATE_LABELS, GearParams

FORMAT = "gearjax"
COMMAND_LINE: str | None = None  # set by the command line; else sys.argv is recorded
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
    attrs["command_line"] = COMMAND_LINE or " ".join(sys.argv)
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
        for f in (
            "method", "steps_per_period", "max_step", "rtol", "atol", "max_steps", "divergence", "dtype", "kernel"
        )
    }


def settings_from_attrs(attrs):
    from ._solve import SolverSettings

    kw = {k[len("solver_") :]: v for k, v in attrs.items() if k.startswith("solver_")}
    conv = {}
    for k, v in kw.items():
        v = v.item() if hasattr(v, "item") else v
        conv[k] = v.decode() if isinstance(v, bytes) else v
    return SolverSettings(**conv)


def _write_header(f, kind: str, params, settings, skip=()) -> None:
    """The root attributes every gearjax file carries (docs/hdf5.md)."""
    f.attrs["format"] = FORMAT
    f.attrs["format_version"] = FORMAT_VERSION
    f.attrs["kind"] = kind
    f.attrs.update(provenance_attrs())
    f.attrs.update(params_to_attrs(params, skip=skip))
    f.attrs.update(settings_to_attrs(settings))


def write_orbit(path, orbit, *, n_transient: int = 0) -> None:
    """Write an [`Orbit`][] (one parameter point's time history) to HDF5."""
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    with h5py.File(tmp, "w") as f:
        _write_header(f, "orbit", orbit.params, orbit.settings)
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


# Sweeps ---------------------------------------------------------------------------
STATUS_NOT_RUN = -1


def create_sweep_file(path, *, spec: dict, values: dict, y0s, n_record: int, components, n_chunks: int,
                      chunk_size: int, second_axis: str, n_second: int, base_params, settings,
                      devices: int = 1, shard=None) -> None:
    """Create an empty sweep file (all NaN, status -1), atomically."""
    path = Path(path)
    n_points = len(next(iter(values.values())))
    comps = list(range(34)) if components is None else list(components)
    tmp = path.with_name(path.name + ".part")
    with h5py.File(tmp, "w") as f:
        _write_header(f, "sweep", base_params, settings, skip=tuple(values))
        for k, v in spec.items():
            f.attrs[k] = json.dumps(v)
        f.attrs["varied"] = json.dumps(list(values))
        f.attrs["n_points"] = n_points
        f.attrs["chunk_size"] = chunk_size
        f.attrs["devices"] = devices
        f.attrs["shard"] = json.dumps(None if shard is None else [int(shard[0]), int(shard[1])])
        f.attrs["second_axis"] = second_axis
        opts = dict(compression="gzip", compression_opts=4, shuffle=True)
        scales = {}
        single = second_axis == ""
        axes = [("point", np.arange(n_points)), ("initial_condition", np.arange(y0s.shape[1])),
                ("sample", np.arange(n_record)), ("state", np.asarray(comps)), ("full_state", np.arange(34))]
        if second_axis not in ("initial_condition", ""):
            axes.append((second_axis, np.arange(n_second)))
        for name, data in axes:
            ds = f.create_dataset(name, data=data)
            ds.make_scale(name)
            scales[name] = ds
        scales["state"].attrs["names"] = json.dumps([STATE_LABELS[c] for c in comps])
        scales["full_state"].attrs["names"] = json.dumps(list(STATE_LABELS))
        rows = max(1, min(chunk_size, n_points))
        # A sweep with one initial condition per point has no initial-condition axis.
        second = () if single else (n_second,)
        second_dim = () if single else (second_axis,)
        pc_shape = (n_points, *second, n_record, len(comps))
        pc_chunks = (rows, *second, n_record, len(comps))
        if np.prod(pc_chunks) * 8 >= 2**26:
            pc_chunks = (1, *second, n_record, len(comps))
        pc = f.create_dataset("poincare", shape=pc_shape, dtype="f8", chunks=pc_chunks, fillvalue=np.nan, **opts)
        pc.attrs["description"] = (
            "state at the end of each of the last n_record mesh periods "
            f"({', '.join(('point', *second_dim, 'sample', 'state'))})"
        )
        st = f.create_dataset("status", shape=(n_points, *second), dtype="i1", fillvalue=STATUS_NOT_RUN,
                              chunks=(rows, *second), **opts)
        st.attrs["description"] = "per-point status: -1 not run, 0 ok, 1 non-finite, 2 diverged, 3 step limit, 4 failed"
        fin = f.create_dataset("final_state", shape=(n_points, *second, 34), dtype="f8", fillvalue=np.nan,
                               chunks=(rows, *second, 34), **opts)
        fin.attrs["description"] = "full state at the end of the run (MODEL.md order)"
        ini = f.create_dataset(
            "initial_state", data=np.asarray(y0s, dtype="f8"), chunks=(rows, y0s.shape[1], 34), **opts
        )
        ini.attrs["description"] = "initial state of each point and initial condition"
        for name, v in values.items():
            ds = f.create_dataset(name, data=np.asarray(v, float))
            ds.attrs["description"] = f"varied parameter {name}"
            ds.dims[0].attach_scale(scales["point"])
        for ds, dims in ((pc, ("point", *second_dim, "sample", "state")), (st, ("point", *second_dim)),
                         (fin, ("point", *second_dim, "full_state")),
                         (ini, ("point", "initial_condition", "full_state"))):
            for k, d in enumerate(dims):
                ds.dims[k].attach_scale(scales[d])
        f.create_dataset("chunk", data=np.arange(n_chunks)).make_scale("chunk")
        done = f.create_dataset("chunk_done", data=np.zeros(n_chunks, dtype="u1"))
        done.dims[0].attach_scale(f["chunk"])
        done.attrs["description"] = "1 once a chunk of points is written"
    tmp.replace(path)


def write_chunk(path, index: int, points, samples, final, status) -> None:
    """Write one finished chunk (its increasing point indices and results), then mark it
    done: the mark is the commit, so a run killed in between redoes the chunk."""
    points = np.asarray(points)
    contiguous = len(points) > 0 and np.all(np.diff(points) == 1)
    sel = slice(int(points[0]), int(points[-1]) + 1) if contiguous else points
    with h5py.File(path, "r+") as f:
        if f["poincare"].ndim == 3:  # one initial condition per point: no such axis in the file
            samples, final, status = samples[:, 0], final[:, 0], status[:, 0]
        f["poincare"][sel] = samples
        f["final_state"][sel] = final
        f["status"][sel] = status
        f.flush()
        f["chunk_done"][index] = 1
        f.flush()
    _inject_fault_after_commit("GEARJAX_FAULT_KILL_AFTER_CHUNKS")


_commits_in_process: dict[str, int] = {}


def _inject_fault_after_commit(variable: str) -> None:
    """Fault injection for tests: with `variable=K` in the environment
    (`GEARJAX_FAULT_KILL_AFTER_CHUNKS` for sweep chunks,
    `GEARJAX_FAULT_KILL_AFTER_ANALYSIS_CHUNKS` for analysis chunks), the process kills
    itself with SIGKILL right after committing its K-th chunk, at a deterministic
    point of the run (no timing involved)."""
    _commits_in_process[variable] = _commits_in_process.get(variable, 0) + 1
    k = os.environ.get(variable)
    if k is not None and _commits_in_process[variable] == int(k):
        os.kill(os.getpid(), signal.SIGKILL)


def read_status(path) -> np.ndarray:
    """`status` as `(points, n_second)`, whatever the file's layout."""
    with open_gearjax(path, kind="sweep") as f:
        st = f["status"][...]
    return st[:, None] if st.ndim == 1 else st


def read_sweep(path, components=None, states: bool = True) -> dict:
    """Everything a sweep file holds, as NumPy arrays and plain attributes.

    `components`: read only these recorded state indices of `poincare` (MODEL.md
    indices; those not recorded are left out). `states=False` skips `final_state` and
    `initial_state`. Both keep memory small for large files.
    """
    with open_gearjax(path, kind="sweep") as f:
        attrs = dict(f.attrs)
        varied = json.loads(attrs["varied"])
        recorded = f["state"][...].tolist()
        if components is None:
            comps, pc = recorded, f["poincare"][...]
        else:
            pos = [recorded.index(c) for c in components if c in recorded] or [0]
            comps = [recorded[p] for p in pos]
            pc = np.stack([f["poincare"][..., p] for p in pos], axis=-1)
        single = f["poincare"].ndim == 3
        # Internally every sweep has a second axis (initial conditions or directions).
        fs = f["final_state"][...] if states else None
        st = f["status"][...]
        if single:
            pc, st = pc[:, None], st[:, None]
            fs = None if fs is None else fs[:, None]
        out = {
            "poincare": pc,
            "status": st,
            "final_state": fs,
            "initial_state": f["initial_state"][...] if states else None,
            "chunk_done": f["chunk_done"][...].astype(bool),
            "values": {n: f[n][...] for n in varied},
            "components": comps,
            "attrs": attrs,
        }
    out["spec"] = {k: json.loads(attrs[k]) for k in ("mode", "grid_shape", "n_transient", "n_record",
                                                      "continuation", "seed", "vary")}
    out["spec"]["single"] = json.loads(attrs["single"]) if "single" in attrs else False
    out["base_params"] = params_from_attrs(attrs)
    out["settings"] = settings_from_attrs(attrs)
    return out


def sweep_point_params(path, index: int) -> dict:
    """The parameter values of point `index` of a sweep file, by name."""
    with open_gearjax(path, kind="sweep") as f:
        n = int(f.attrs["n_points"])
        if not 0 <= index < n:
            raise IndexError(f"point {index} is out of range: {path} holds {n} points")
        values = params_from_attrs(f.attrs)
        for name in json.loads(f.attrs["varied"]):
            values[name] = float(f[name][index])
    return values


_VOLATILE = {"created", "command_line", "shard", "git_commit"}


def merge_sweep_files(paths, output) -> None:
    """Join shard files of one sweep into `output` (written atomically)."""
    import shutil

    if not paths:
        raise ValueError("merge needs at least one file")
    attrs = []
    for p in paths:
        with open_gearjax(p, kind="sweep") as f:
            attrs.append(dict(f.attrs))
    first = attrs[0]
    for p, a in zip(paths[1:], attrs[1:]):
        for k in set(first) | set(a):
            if k in _VOLATILE or k.startswith("version_"):
                continue
            va, vb = first.get(k), a.get(k)
            if not np.array_equal(np.asarray(va), np.asarray(vb)):
                raise ValueError(f"{p} is not a shard of the same sweep as {paths[0]}: attribute {k!r} differs")
    output = Path(output)
    tmp = output.with_name(output.name + ".part")
    shutil.copyfile(paths[0], tmp)
    with h5py.File(tmp, "r+") as out:
        done = out["chunk_done"][...]
        for p in paths[1:]:
            with h5py.File(p, "r") as f:
                d = f["chunk_done"][...]
                st = f["status"][...]
                ran = np.flatnonzero((st if st.ndim == 1 else st[:, 0]) != STATUS_NOT_RUN)
                if len(ran):
                    for name in ("poincare", "final_state", "status"):
                        out[name][ran] = f[name][ran]
                done = np.maximum(done, d)
        out["chunk_done"][...] = done
        out.attrs["shard"] = json.dumps(None)
        out.attrs["command_line"] = COMMAND_LINE or " ".join(sys.argv)
        out.attrs["merged_from"] = json.dumps([str(p) for p in paths])
    tmp.replace(output)


# Analysis of a sweep (gearjax analyse) ------------------------------------------------

ANALYSIS_DATASETS = {
    "motion": ("i1", -1, "motion class: index into the attribute 'names' (-1 not analysed)"),
    "motion_period": ("i2", 0, "period in mesh periods (periodic points; for not-settled ones the period approached)"),
    "lyapunov": ("f8", np.nan, "largest Lyapunov exponent per unit of dimensionless time tau"),
    "max_multiplier": ("f8", np.nan, "largest Floquet multiplier modulus of the point's periodic orbit (NaN: none)"),
    "bifurcation": ("i1", -1, "type of the critical multiplier: 0 fold, 1 period-doubling, 2 Neimark-Sacker"),
}


def prepare_analysis(path, *, n_chunks: int, options: dict, motion_names, redo: bool = False) -> np.ndarray:
    """Create (or reopen, to resume) the analysis datasets of a sweep file.

    The datasets have the shape of `status`; `analysis_chunk_done` marks the analysed
    chunks. An existing analysis made with other options is refused unless `redo`.

    **Returns:** the done flags of the analysis chunks.
    """
    with open_gearjax(path, kind="sweep", mode="r+") as f:
        st = f["status"]
        old = f.attrs.get("analysis_options")
        if "analysis_chunk_done" in f and not redo:
            if old is not None and json.loads(old) != options:
                raise ValueError(f"{path} already holds an analysis made with other options ({old}); "
                                 "use --redo to replace it")  # fmt: skip
            return f["analysis_chunk_done"][...].astype(bool)
        for name in (*ANALYSIS_DATASETS, "analysis_chunk_done"):
            if name in f:
                del f[name]
        for name, (dtype, fill, desc) in ANALYSIS_DATASETS.items():
            ds = f.create_dataset(name, shape=st.shape, dtype=dtype, fillvalue=fill, chunks=st.chunks)
            ds.attrs["description"] = desc
            for k in range(st.ndim):
                for scale in st.dims[k].values():
                    ds.dims[k].attach_scale(scale)
        f["motion"].attrs["names"] = json.dumps(list(motion_names))
        f["bifurcation"].attrs["names"] = json.dumps(["fold", "period-doubling", "Neimark-Sacker"])
        done = f.create_dataset("analysis_chunk_done", data=np.zeros(n_chunks, dtype="u1"))
        if "chunk" in f and len(f["chunk"]) == n_chunks:
            done.dims[0].attach_scale(f["chunk"])
        done.attrs["description"] = "1 once a chunk of points is analysed"
        f.attrs["analysis_options"] = json.dumps(options)
        f.attrs["analysis_complete"] = False
        f.flush()
        return np.zeros(n_chunks, dtype=bool)


def write_analysis(path, rows, results: dict, done_index: int | None = None) -> None:
    """Write analysis results for some rows (indices into the flattened `status`
    shape, point-major) and then, if `done_index` is given, mark that analysis chunk
    done: the mark is the commit."""
    rows = np.asarray(rows)
    with h5py.File(path, "r+") as f:
        for name, values in results.items():
            ds = f[name]
            a = ds[...]
            a.reshape(-1)[rows] = np.asarray(values).reshape(-1)
            ds[...] = a
        f.flush()
        if done_index is not None:
            f["analysis_chunk_done"][done_index] = 1
            f.flush()
    if done_index is not None:
        _inject_fault_after_commit("GEARJAX_FAULT_KILL_AFTER_ANALYSIS_CHUNKS")


def mark_analysis_complete(path) -> None:
    with h5py.File(path, "r+") as f:
        f.attrs["analysis_complete"] = True
        f.flush()


def read_analysis(path) -> dict | None:
    """The analysis datasets of a sweep file (None when it has none), with `names`
    (the motion class names), `done` and `options`."""
    with open_gearjax(path, kind="sweep") as f:
        if "analysis_chunk_done" not in f:
            return None
        out = {name: f[name][...] for name in ANALYSIS_DATASETS}
        out["names"] = json.loads(f["motion"].attrs["names"])
        # Done once every chunk is and the classes are written (the last step).
        out["done"] = f["analysis_chunk_done"][...].astype(bool) & bool(f.attrs.get("analysis_complete", False))
        out["options"] = json.loads(f.attrs["analysis_options"])
    return out


def read_analysis_arrays(path) -> dict:
    """The analysis datasets as they stand (also of an unfinished analysis)."""
    with open_gearjax(path, kind="sweep") as f:
        return {name: f[name][...] for name in ANALYSIS_DATASETS if name in f}
