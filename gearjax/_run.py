"""`sweep` and `resume`: the sweep engine wired to HDF5 streaming and progress bars."""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping
from pathlib import Path

import equinox as eqx
import jax
import numpy as np
from jaxtyping import Array, Float, Int

from . import _analysis, _io, _sweep
from ._analysis import MOTION_NAMES, AnalysisOptions
from ._model import GearParams
from ._solve import SolverSettings, _check_count


class SweepResult(eqx.Module):
    """What a [`sweep`][] returns.

    **Fields:**

    - `poincare`: `(points, n_record, n_components)`, the stroboscopic samples of the
      last `n_record` periods. With several initial conditions (`y0` of shape
      `(n_ic, 34)` or `(points, n_ic, 34)`) an axis after the points runs over them:
      `(points, n_ic, n_record, n_components)`; with `continuation=True` it runs over
      the direction (0 upward, 1 downward).
    - `values`: the varied parameters, one array of length `points` each.
    - `status`: `(points,)` per-point status (0 ok; see `gearjax.STATUS_NAMES`), or
      `(points, n_ic)`.
    - `final_state`: `(points, 34)` (or `(points, n_ic, 34)`), the full state at the end.
    - `grid_shape`: the shape of the grid (points are in C order over it).
    - `components`: the state indices recorded; `path`: the HDF5 file, if any.

    With `keep_in_memory=False` the samples live only in the file: `poincare` and
    `final_state` are `None` (read them with [`load`][]).
    """

    poincare: Float[Array, "points ic samples components"] | None
    values: dict
    status: Int[Array, "points ic"]
    final_state: Float[Array, "points ic 34"] | None
    grid_shape: tuple = eqx.field(static=True)
    components: tuple = eqx.field(static=True)
    path: str | None = eqx.field(static=True, default=None)


def _enable_compilation_cache() -> None:
    if jax.config.jax_compilation_cache_dir is None and not os.environ.get("GEARJAX_NO_CACHE"):
        cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "gearjax" / "jax"
        try:
            cache.mkdir(parents=True, exist_ok=True)
        except OSError:
            return
        jax.config.update("jax_compilation_cache_dir", str(cache))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


def _progress(total: int, enabled: bool | None, desc: str):
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="pt", desc=desc, dynamic_ncols=True, smoothing=0.3)


def sweep(
    params: GearParams,
    vary: Mapping[str, object],
    *,
    n_transient: int,
    n_record: int,
    mode: str = "grid",
    n_samples: int | None = None,
    seed: int = 0,
    components=None,
    y0=None,
    continuation: bool = False,
    chunk_size: int = 256,
    settings: SolverSettings = SolverSettings(),
    devices: int | None = None,
    path=None,
    keep_in_memory: bool = True,
    scheduler=None,
    shard: tuple[int, int] | None = None,
    progress: bool | None = None,
) -> SweepResult:
    """Integrate many parameter points at once and take their Poincare sections.

    **Arguments:**

    - `params`: the base point; every field not in `vary` is held at its value.
    - `vary`: parameter name to values (see `mode`).
    - `n_transient`, `n_record`: mesh periods discarded, then recorded.
    - `mode`: `"grid"` (all combinations of the listed values: one name is a 1-D
      sweep, two a 2-D map), `"paired"` (points given explicitly), `"sobol"` or
      `"lhs"` (`n_samples` space-filling samples over `(low, high)` bounds, `seed`).
    - `components`: record only these state entries (names or indices); default all 34.
    - `y0`: initial state(s): `(34,)`, `(n_ic, 34)` for several initial conditions per
      point (coexisting attractors), or `(points, n_ic, 34)`. Default ``MODEL.md``'s.
    - `continuation`: sweep a 1-D grid upward and downward, each point starting from
      its neighbour's final state (hysteresis and jumps show).
    - `chunk_size`: points compiled and run together; memory does not grow with the
      number of points.
    - `settings`: a [`SolverSettings`][]; must use `method="rk4"`.
    - `devices`: how many devices to split each chunk over (default all).
    - `path`: stream the results to this HDF5 file chunk by chunk (see ``docs/hdf5.md``);
      an interrupted run finishes with [`resume`][].
    - `keep_in_memory`: also return the samples (default). With `False` (needs `path`)
      they only go to the file, so memory stays flat however many points there are.
    - `scheduler`: run the chunks on Dask distributed workers: a `distributed.Client`
      or a scheduler address (``tcp://host:8786``). Each worker compiles once; results
      stream back to `path`. `devices` is then the number of JAX devices per worker
      (default 1).
    - `shard`: `(i, n)` runs only the chunks `c` with `c % n == i` (Slurm array jobs and
      the like); [`merge`][] joins the `n` files into one.
    - `progress`: a progress bar per chunk (default: when stderr is a terminal).

    **Returns:** a [`SweepResult`][].
    """
    if not isinstance(params, GearParams):
        raise TypeError(f"params must be a GearParams, got {type(params).__name__}")
    _check_count("n_transient", n_transient, 0)
    _check_count("n_record", n_record, 1)
    _check_count("chunk_size", chunk_size, 1)
    if not keep_in_memory and path is None:
        raise ValueError("keep_in_memory=False needs a path to stream the results to")
    if settings.method != "rk4":
        raise ValueError("sweep integrates with fixed steps per period: settings.method must be 'rk4'")
    values, shape = _sweep.make_points(vary, mode, n_samples, seed)
    if continuation and (mode != "grid" or len(values) != 1):
        raise ValueError("continuation needs a 1-D grid: mode='grid' and one varied parameter")
    comps = _sweep.check_components(components)
    batch = _sweep.batch_params(params, values)
    n_points = shape[0] if len(shape) == 1 else int(np.prod(shape))
    y0s = _sweep.initial_states(batch, y0, n_points)
    if continuation and y0s.shape[1] != 1:
        raise ValueError("continuation takes one initial condition")
    if scheduler is not None:
        n_dev = 1 if devices is None else int(devices)
    else:
        n_dev = len(_sweep.host_devices()) if devices is None else int(devices)
        if not 1 <= n_dev <= len(jax.devices()):
            raise ValueError(f"devices must be in [1, {len(jax.devices())}], got {devices!r}")
    n_chunks = 1 if continuation else -(-n_points // chunk_size)
    skip = ()
    if shard is not None:
        if continuation:
            raise ValueError("a continuation sweep is one chain: it cannot be sharded")
        try:
            i_shard, n_shard = (int(v) for v in shard)
        except (TypeError, ValueError):
            raise ValueError(f"shard must be (i, n), got {shard!r}") from None
        if not (n_shard >= 1 and 0 <= i_shard < n_shard):
            raise ValueError(f"shard must be (i, n) with 0 <= i < n, got {shard!r}")
        skip = tuple(c for c in range(n_chunks) if c % n_shard != i_shard)
    single = not continuation and (y0 is None or np.ndim(y0) == 1)
    spec = dict(
        mode=mode, grid_shape=list(shape), n_transient=n_transient, n_record=n_record,
        continuation=bool(continuation), seed=seed, single=bool(single),
        vary={k: (np.asarray(v, float).tolist() if mode in ("grid", "paired") else list(map(float, v)))
              for k, v in vary.items()},
    )  # fmt: skip
    if path is not None:
        path = Path(path)
        if not path.parent.exists():
            raise FileNotFoundError(f"directory {path.parent} does not exist")
        _io.create_sweep_file(
            path, spec=spec, values=values, y0s=y0s, n_record=n_record, components=comps,
            n_chunks=n_chunks, chunk_size=n_points if continuation else chunk_size,
            second_axis="direction" if continuation else ("" if single else "initial_condition"),
            n_second=2 if continuation else y0s.shape[1], base_params=params, settings=settings,
            devices=n_dev, shard=shard,
        )  # fmt: skip
    return _execute(batch, y0s, values, shape, spec, comps, settings, chunk_size, n_dev, path, progress,
                    skip=skip, keep=keep_in_memory, scheduler=scheduler, fresh=True)


def _execute(batch, y0s, values, shape, spec, comps, settings, chunk_size, n_dev, path, progress, skip, keep=True,
             scheduler=None, fresh=False):
    _enable_compilation_cache()
    n_points = y0s.shape[0]
    n_record = spec["n_record"]
    n_comp = 34 if comps is None else len(comps)
    continuation = spec["continuation"]
    n_second = 2 if continuation else y0s.shape[1]
    poincare = np.full((n_points, n_second, n_record, n_comp), np.nan) if keep else None
    final = np.full((n_points, n_second, 34), np.nan) if keep else None
    status = np.full((n_points, n_second), _io.STATUS_NOT_RUN, dtype=np.int8)
    if path is not None and skip and not fresh:
        if keep:
            old = _io.read_sweep(path)
            poincare, final, status = old["poincare"], old["final_state"], old["status"]
        else:
            status = _io.read_status(path)
    n_chunks = -(-n_points // chunk_size)
    bar = _progress(n_points if not skip else (n_chunks - len(skip)) * chunk_size, progress, "sweep")

    def on_chunk(index, idx, s, fs, st):
        status[idx] = st
        if keep:
            poincare[idx], final[idx] = s, fs
        if path is not None:
            _io.write_chunk(path, index, idx, s, fs, st)
        if bar is not None:
            bar.update(len(idx))

    try:
        if continuation:
            if not skip:
                s, fs, st = _sweep.run_continuation(
                    batch, y0s, n_transient=spec["n_transient"], n_record=n_record,
                    components=comps, settings=settings,
                )  # fmt: skip
                on_chunk(0, np.arange(n_points), s, fs, st)
        elif scheduler is not None:
            from ._distributed import run_chunks_dask

            run_chunks_dask(
                batch, y0s, client=scheduler, n_transient=spec["n_transient"], n_record=n_record,
                components=comps, settings=settings, chunk_size=chunk_size, n_devices=n_dev, skip=skip,
                on_chunk=on_chunk,
            )  # fmt: skip
        else:
            _sweep.run_chunks(
                batch, y0s, n_transient=spec["n_transient"], n_record=n_record, components=comps,
                settings=settings, chunk_size=chunk_size, n_devices=n_dev, skip=skip, on_chunk=on_chunk,
            )  # fmt: skip
    finally:
        if bar is not None:
            bar.close()
    if spec.get("single"):
        poincare = None if poincare is None else poincare[:, 0]
        final = None if final is None else final[:, 0]
        status = status[:, 0]
    return SweepResult(
        poincare=poincare, values=values, status=status, final_state=final, grid_shape=tuple(shape),
        components=tuple(range(34)) if comps is None else comps, path=None if path is None else str(path),
    )  # fmt: skip


def resume(path, *, devices: int | None = None, keep_in_memory: bool = True, scheduler=None,
           progress: bool | None = None) -> SweepResult:
    """Finish an interrupted sweep file: run the chunks not marked done.

    Everything needed is read from the file, and the chunks run on as many devices as
    the original run used (unless `devices` says otherwise): the result equals that of
    an uninterrupted run.
    """
    data = _io.read_sweep(path)
    spec, settings = data["spec"], data["settings"]
    values = data["values"]
    base = GearParams(**{k: v for k, v in data["base_params"].items()})
    batch = _sweep.batch_params(base, values)
    comps = tuple(data["components"])
    comps = None if comps == tuple(range(34)) else comps
    chunk_size = int(data["attrs"]["chunk_size"])
    # The same chunks on the same number of devices run the very same compiled code,
    # so the resumed points equal those of an uninterrupted run bit for bit.
    n_dev = int(data["attrs"].get("devices", len(jax.devices()))) if devices is None else int(devices)
    n_dev = min(n_dev, len(jax.devices()))
    done = tuple(int(i) for i in np.flatnonzero(data["chunk_done"]))
    return _execute(batch, data["initial_state"], values, tuple(spec["grid_shape"]), spec, comps, settings,
                    chunk_size, n_dev, Path(path), progress, skip=done, keep=keep_in_memory,
                    scheduler=scheduler)  # fmt: skip


def merge(paths, output) -> SweepResult:
    """Join the shard files of one sweep (`sweep(..., shard=(i, n))`) into one file.

    The shards must describe the same sweep (parameters, grid, solver, chunks); each
    point is taken from the shard that ran it. The result equals a single run's.
    """
    _io.merge_sweep_files([Path(p) for p in paths], Path(output))
    return load(output)


def load(path) -> SweepResult:
    """Read a sweep file back as a [`SweepResult`][]."""
    data = _io.read_sweep(path)
    pc, st, fs = data["poincare"], data["status"], data["final_state"]
    if data["spec"].get("single"):
        pc, st, fs = pc[:, 0], st[:, 0], fs[:, 0]
    return SweepResult(
        poincare=pc, values=data["values"], status=st, final_state=fs,
        grid_shape=tuple(data["spec"]["grid_shape"]), components=tuple(data["components"]), path=str(path),
    )  # fmt: skip


def analyse(path, *, options: AnalysisOptions = AnalysisOptions(), chunk_size: int | None = None,
            devices: int | None = None, redo: bool = False, progress: bool | None = None) -> dict:
    """Add the analysis of every point to a finished sweep file, chunk by chunk.

    Each point's motion class, period, largest Lyapunov exponent and largest Floquet
    multiplier ([`gearjax.analyse_points`][]) go to the datasets `motion`,
    `motion_period`, `lyapunov`, `max_multiplier` and `bifurcation` (see
    ``docs/hdf5.md``). Resumable like a sweep: chunks already analysed (with the same
    options) are kept.

    **Arguments:**

    - `path`: a sweep file whose every chunk is done.
    - `options`: an [`AnalysisOptions`][].
    - `chunk_size`: points analysed together in one compiled batch (default 256).
    - `devices`: how many devices to split each chunk over (default all).
    - `redo`: replace an existing analysis made with other options.
    - `progress`: a progress bar (default: when stderr is a terminal).

    **Returns:** the analysis as a dict of arrays (as [`read_analysis`][]).
    """
    if not isinstance(options, AnalysisOptions):
        raise TypeError(f"options must be an AnalysisOptions, got {type(options).__name__}")
    _check_count("n_lyapunov", options.n_lyapunov, 1)
    _check_count("max_period", options.classify.max_period, 1)
    data = _io.read_sweep(path)
    done = data["chunk_done"]
    if not done.all():
        raise ValueError(f"{path}: the sweep is not finished ({int(done.sum())} of {len(done)} chunks); "
                         f"finish it first with: gearjax sweep --resume -o {path}")  # fmt: skip
    settings = data["settings"]
    if data["final_state"] is None or data["final_state"].shape[-1] != 34:
        raise ValueError(f"{path} has no final_state (34 entries per point), which the analysis starts from")
    base = GearParams(**data["base_params"])
    batch = _sweep.batch_params(base, data["values"])
    status, final, samples = data["status"], data["final_state"], data["poincare"]
    n_points, n_second = status.shape
    ok = status == 0
    if np.any(ok & ~np.all(np.isfinite(final), axis=-1)):
        raise ValueError(f"{path}: final_state holds NaN at points whose status is ok; the file is damaged")
    n_dev = len(jax.devices()) if devices is None else int(devices)
    if not 1 <= n_dev <= len(jax.devices()):
        raise ValueError(f"devices must be in [1, {len(jax.devices())}], got {devices!r}")
    if chunk_size is not None:
        _check_count("chunk_size", chunk_size, 1)
    # Full batches amortise XLA's cost per operation; a small sweep gets one batch.
    n_rows = n_points * n_second
    size = min(256 if chunk_size is None else int(chunk_size), max(1 << (n_rows - 1).bit_length(), n_dev))
    # Every (point, initial condition) row is analysed; rows are point-major.
    host = jax.tree.map(lambda a: np.repeat(np.asarray(a), n_second, axis=0), batch)
    rows_samples = samples.reshape((-1,) + samples.shape[2:])
    rows_final = final.reshape(-1, 34)
    rows_status = status.reshape(-1)
    plan = _analysis.analysis_plan(rows_samples, rows_status, options)
    tasks = _analysis.analysis_tasks(plan, host.omega, settings, size)
    opts = {"classify": options.classify._asdict(), "n_lyapunov": options.n_lyapunov,
            "newton_steps": options.newton_steps, "max_newton_period": options.max_newton_period,
            "chunk_size": size}  # fmt: skip
    finished = _io.prepare_analysis(path, n_chunks=len(tasks), options=opts, motion_names=MOTION_NAMES, redo=redo)
    kw = dict(settings=settings, options=options, batch_size=size, n_devices=n_dev)
    bar = _progress(sum(len(t[1]) for t, d in zip(tasks, finished) if not d), progress, "analyse")
    try:
        for index, (kind, rows) in enumerate(tasks):
            if finished[index]:
                continue
            res = _analysis.run_task(kind, rows, host, rows_final, plan, **kw)
            _io.write_analysis(path, rows, res, done_index=index)
            if bar is not None:
                bar.update(len(rows))
    finally:
        if bar is not None:
            bar.close()
    stored = _io.read_analysis_arrays(path)
    lyap = stored["lyapunov"].reshape(-1)
    rest = _analysis.fallback_points(plan, lyap)
    for i in range(0, len(rest), size):
        rows = rest[i : i + size]
        res = _analysis.run_task("lyapunov", rows, host, rows_final, plan, **kw)
        _io.write_analysis(path, rows, {"lyapunov": res["lyapunov"]})
        lyap[rows] = res["lyapunov"]
    motion, period = _analysis.finish_classes(rows_samples, rows_status, plan, lyap, options)
    _io.write_analysis(path, np.arange(len(plan)), {"motion": motion, "motion_period": period})
    _io.mark_analysis_complete(path)
    return _io.read_analysis(path)


def read_analysis(path) -> dict | None:
    """The analysis of a sweep file (see [`analyse`][]), or None if it has none."""
    return _io.read_analysis(path)


def _transition_dict(t) -> dict | None:
    if t is None:
        return None
    mu = t.multiplier
    return {"value": float(t.value), "resolution": float(t.resolution), "left": t.left, "right": t.right,
            "kind": t.kind, "multiplier": None if np.isnan(mu.real) else f"{mu.real:+.6f}{mu.imag:+.6f}j"}  # fmt: skip


def ranges(path, *, motion_class: str = "period-1", tol: float = 1e-6, refine: bool = True) -> dict:
    """The stable ranges and located transitions of an analysed 1-D sweep file.

    [`gearjax.stable_ranges`][] and [`gearjax.locate_transitions`][] on the file's
    data (the first initial condition, or the upward direction, when there are
    several). **Returns** a JSON-ready dict: `name`, `values`, `ranges` and
    `transitions`.
    """
    from ._analysis import locate_transitions, stable_ranges

    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be a positive number, got {tol!r}")
    data = _io.read_sweep(path)
    analysis = _io.read_analysis(path)
    if analysis is None or not analysis["done"].all():
        raise ValueError(f"{path} is not analysed (or only partly): run `gearjax analyse {path}` first")
    names = list(data["values"])
    if len(names) != 1 or data["spec"]["mode"] != "grid":
        raise ValueError(f"{path} is not a 1-D grid sweep (it varies {', '.join(names)}): ranges need one parameter")
    name = names[0]
    values = data["values"][name]
    order = np.argsort(values, kind="stable")

    def first(a):  # the first initial condition (or the upward direction), in increasing order
        return (a if a.ndim == 1 else a[:, 0])[order]

    motion = first(analysis["motion"])
    period = first(analysis["motion_period"])
    mult = first(analysis["max_multiplier"])
    fs = data["final_state"][:, 0][order]  # read_sweep always has the second axis
    base = GearParams(**data["base_params"])
    kw = dict(settings=data["settings"], tol=tol, refine=refine)
    trans = locate_transitions(base, name, values[order], motion, period, mult, fs, **kw)
    rng = stable_ranges(base, name, values[order], motion, period, mult, fs, motion_class=motion_class,
                        transitions=trans, **kw)
    return {
        "file": str(path), "name": name, "motion_class": motion_class, "values": values[order].tolist(),
        "ranges": [{"lo": r.lo, "hi": r.hi, "n_points": r.n_points, "label": r.label,
                    "lo_end": _transition_dict(r.lo_end), "hi_end": _transition_dict(r.hi_end)} for r in rng],
        "transitions": [_transition_dict(t) for t in trans],
    }  # fmt: skip
