"""`sweep` and `resume`: the sweep engine wired to HDF5 streaming and progress bars."""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Mapping
from pathlib import Path

import equinox as eqx
import jax
import numpy as np
from jaxtyping import Array, Float, Int

from .. import _analysis, _io
from .._analysis import MOTION_NAMES, AnalysisOptions
from .._integrate import SolverSettings, check_count, resolve_kernel, with_model
from .._model import GearParams
from . import _chunks as _sweep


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
    - `transient`: `(points,)` (or `(points, n_ic)`), the mesh periods each point ran
      before its recorded ones, when the sweep extended the transient of points still
      settling (`max_transient`); else None (every point ran `n_transient`).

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
    transient: Int[Array, "points ic"] | None = None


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


def _planned_points(vary, mode: str, n_samples) -> int:
    """How many points `make_points` will make, without making them (0 if unclear)."""
    try:
        if mode in ("sobol", "lhs"):
            return int(n_samples)
        sizes = [int(np.size(v)) for v in vary.values()]
        return int(np.prod(sizes, dtype=object)) if mode == "grid" else max(sizes)
    except (TypeError, ValueError, AttributeError):
        return 0


def _available_memory() -> int | None:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, AttributeError):
        return None


def check_size(n_points: int, *, n_ic: int = 1, n_second: int = 1, n_record: int, n_comp: int = 34,
               n_varied: int = 1, chunk_size: int = 256, path=None, keep_in_memory: bool = True) -> None:
    """Refuse a sweep too large for this machine's memory or for the disk of `path`,
    before anything is allocated, saying how large it is (one-line `ValueError` or
    `OSError`)."""
    n_points = int(n_points)
    if n_points <= 0:
        return
    # The points' parameters (every field broadcast), initial states and bookkeeping;
    # with keep_in_memory the results too. A rough lower bound, doubled for temporaries.
    per_point = 8 * (40 + 2 * n_varied + 2 * 34 * n_ic)
    if keep_in_memory:
        per_point += 8 * n_second * (n_record * n_comp + 34)
    need = 2 * n_points * per_point
    avail = _available_memory()
    if avail is not None and need > avail:
        raise ValueError(f"the sweep is too large: {n_points} points need about {_io.human_bytes(need)} of memory, "
                         f"{_io.human_bytes(avail)} available")
    if path is not None:
        n_chunks = -(-n_points // max(1, chunk_size))
        _io.check_space(path, _io.sweep_file_nbytes(n_points, n_ic, n_second, n_record, n_comp, n_chunks,
                                                    n_varied))


def _connect(scheduler):
    """A `distributed.Client` for `scheduler` (an address is connected to now, within
    `GEARJAX_SCHEDULER_TIMEOUT` seconds, default 5), and whether it is ours to close."""
    if scheduler is None or not isinstance(scheduler, str):
        return scheduler, False
    try:
        from distributed import Client
    except ImportError:
        raise ValueError("a scheduler address needs dask.distributed (pip install 'gearjax[dask]')") from None
    timeout = float(os.environ.get("GEARJAX_SCHEDULER_TIMEOUT", "5"))
    try:
        return Client(scheduler, timeout=timeout), True
    except (OSError, TimeoutError, ValueError, TypeError) as e:
        detail = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise ConnectionError(f"cannot reach the Dask scheduler at {scheduler} within {timeout:g} s "
                              f"({detail})") from None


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
    overwrite: bool = False,
    keep_in_memory: bool = True,
    scheduler=None,
    shard: tuple[int, int] | None = None,
    progress: bool | None = None,
    command_line: str | None = None,
    model: str | None = None,
    labels: Mapping[str, object] | None = None,
    max_transient: int | None = None,
    extend: int | None = None,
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
      an interrupted run finishes with [`resume`][]. One run writes a file at a time
      (a second is refused while the first lives).
    - `overwrite`: replace an existing `path` (default: refuse it).
    - `keep_in_memory`: also return the samples (default). With `False` (needs `path`)
      they only go to the file, so memory stays flat however many points there are.
    - `scheduler`: run the chunks on Dask distributed workers: a `distributed.Client`
      or a scheduler address (``tcp://host:8786``), connected to before any work. Each
      worker compiles once; results stream back to `path`. `devices` is then the
      number of JAX devices per worker (default 1).
    - `shard`: `(i, n)` runs only the chunks `c` with `c % n == i` (Slurm array jobs and
      the like); [`merge`][] joins the `n` files into one.
    - `progress`: a progress bar per chunk (default: when stderr is a terminal).
    - `command_line`: recorded in the file as its provenance (default `sys.argv`).
    - `model`: `"full"`, `"bending-torsion"` or `"torsional"`; short for
      `settings=SolverSettings(..., model=model)` (default: `settings.model`).
    - `labels`: how plots label the result in physical units, stored in the file:
      `"axis"`, `{"name": ..., "values": [...], "unit": ...}`, the quantity on the
      horizontal axis when it is not a `GearParams` field (the load torque in N m of a
      sweep over `F_M`; one value per point); `"length_mm"`, the length scale $b_c$ in
      mm (displacements in mm); `"rpm_per_omega"`, input rpm per unit of `omega`;
      `"marks"`, label to value of the varied parameter (orbit figures on the diagram);
      `"quantities"`, the state entries (or `"lam"`) to draw; `"title"`.
    - `max_transient`: extend the transient of the points still settling (samples with
      no period yet, whose lag-n differences shrink steadily: the analysis's "not
      settled", [`gearjax.sample_period`][]). After each chunk, such points run on
      from their final state, `extend` more periods (default `n_transient`) and
      `n_record` recorded ones, until they settle or their transient would pass
      `max_transient` mesh periods; the samples kept are the last ones, and the
      periods each point ran go to `transient` (committed with the chunk). Default
      None: every point runs `n_transient`. Not with `continuation`.

    **Returns:** a [`SweepResult`][].

    Bad arguments, a sweep too large for memory or disk, an existing `path` and an
    unreachable scheduler raise before any work. A failed write raises
    [`gearjax._io.WriteFailed`][] (an `OSError`) saying how many chunks are safe.
    """
    settings = with_model(settings, model)
    if not isinstance(params, GearParams):
        raise TypeError(f"params must be a GearParams, got {type(params).__name__}")
    check_count("n_transient", n_transient, 0)
    check_count("n_record", n_record, 1)
    check_count("chunk_size", chunk_size, 1)
    if not keep_in_memory and path is None:
        raise ValueError("keep_in_memory=False needs a path to stream the results to")
    if max_transient is not None:
        check_count("max_transient", max_transient, 0)
        if max_transient < n_transient:
            raise ValueError(f"max_transient ({max_transient}) must be at least n_transient ({n_transient})")
        if continuation:
            raise ValueError("max_transient does not apply to a continuation sweep (each point starts from "
                             "its neighbour)")  # fmt: skip
        extend = n_transient if extend is None else extend
        check_count("extend", extend, 1)
    elif extend is not None:
        raise ValueError("extend is the step of max_transient: give max_transient too")
    if settings.method != "rk4":
        raise ValueError("sweep integrates with fixed steps per period: settings.method must be 'rk4'")
    if path is not None:
        path = _io.check_output_path(path)
    comps = _sweep.check_components(components)
    n_ic = 1 if y0 is None or np.ndim(y0) < 2 else int(np.shape(y0)[-2])
    check_size(_planned_points(vary, mode, n_samples), n_ic=n_ic, n_second=2 if continuation else n_ic,
               n_record=n_record, n_comp=34 if comps is None else len(comps), n_varied=len(vary or ()),
               chunk_size=chunk_size, path=path, keep_in_memory=keep_in_memory)
    values, shape = _sweep.make_points(vary, mode, n_samples, seed)
    if continuation and (mode != "grid" or len(values) != 1):
        raise ValueError("continuation needs a 1-D grid: mode='grid' and one varied parameter")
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
    # decided once, before any file is written, so that the file records the step that runs
    settings = settings.replace(kernel=resolve_kernel(settings, batch, settings.jnp_dtype))
    single = not continuation and (y0 is None or np.ndim(y0) == 1)
    spec = dict(
        mode=mode, grid_shape=list(shape), n_transient=n_transient, n_record=n_record,
        continuation=bool(continuation), seed=seed, single=bool(single),
        vary={k: (np.asarray(v, float).tolist() if mode in ("grid", "paired") else list(map(float, v)))
              for k, v in vary.items()},
    )  # fmt: skip
    if labels is not None:
        spec["labels"] = _check_labels(labels, n_points)
    if max_transient is not None:
        spec["max_transient"], spec["settle_extend"] = int(max_transient), int(max(extend, 1))
    client, own_client = _connect(scheduler)
    try:
        if path is None:
            return _execute(batch, y0s, values, shape, spec, comps, settings, chunk_size, n_dev, None, progress,
                            skip=skip, keep=keep_in_memory, scheduler=client)
        with _io.WriterLock(path, command_line):
            _io.check_new_output(path, overwrite=overwrite)
            _io.create_sweep_file(
                path, spec=spec, values=values, y0s=y0s, n_record=n_record, components=comps,
                n_chunks=n_chunks, chunk_size=n_points if continuation else chunk_size,
                second_axis="direction" if continuation else ("" if single else "initial_condition"),
                n_second=2 if continuation else y0s.shape[1], base_params=params, settings=settings,
                point_chunk=_point_chunks(batch, settings, chunk_size, n_points, continuation),
                devices=n_dev, shard=shard, command_line=command_line, transient=max_transient is not None,
            )  # fmt: skip
            with _io.SweepWriter(path) as writer:
                return _execute(batch, y0s, values, shape, spec, comps, settings, chunk_size, n_dev, writer,
                                progress, skip=skip, keep=keep_in_memory, scheduler=client)
    finally:
        if own_client:
            client.close()


def _check_labels(labels, n_points: int) -> dict:
    known = ("axis", "length_mm", "rpm_per_omega", "marks", "quantities", "title")
    unknown = sorted(set(labels) - set(known))
    if unknown:
        raise ValueError(f"unknown labels key(s) {', '.join(unknown)}; known: {', '.join(known)}")
    out = {k: float(labels[k]) for k in ("length_mm", "rpm_per_omega") if labels.get(k) is not None}
    if labels.get("marks"):
        out["marks"] = {str(k): float(v) for k, v in dict(labels["marks"]).items()}
    if labels.get("quantities"):
        out["quantities"] = [str(q) for q in labels["quantities"]]
    if labels.get("title"):
        out["title"] = str(labels["title"])
    axis = labels.get("axis")
    if axis is not None:
        try:
            name, values = str(axis["name"]), np.asarray(axis["values"], dtype=float)
        except (KeyError, TypeError, ValueError):
            raise ValueError("labels['axis'] must be a mapping with 'name' and numeric 'values'") from None
        if values.shape != (n_points,):
            raise ValueError(f"labels['axis'] must have one value per point ({n_points}), got shape {values.shape}")
        out["axis"] = {"name": name, "values": values.tolist(), "unit": str(axis.get("unit", ""))}
    return out


def _point_chunks(batch, settings, chunk_size, n_points, continuation) -> np.ndarray:
    """The chunk of each point, as `_sweep.chunk_indices` forms them."""
    out = np.zeros(n_points, dtype=np.int32)
    if not continuation:
        for k, idx in enumerate(_sweep.chunk_indices(np.asarray(batch.omega), settings, chunk_size)):
            out[idx] = k
    return out


def _execute(batch, y0s, values, shape, spec, comps, settings, chunk_size, n_dev, writer, progress, skip, keep=True,
             scheduler=None, prior=None):
    _enable_compilation_cache()
    n_points = y0s.shape[0]
    n_record = spec["n_record"]
    n_comp = 34 if comps is None else len(comps)
    continuation = spec["continuation"]
    n_second = 2 if continuation else y0s.shape[1]
    poincare = np.full((n_points, n_second, n_record, n_comp), np.nan) if keep else None
    final = np.full((n_points, n_second, 34), np.nan) if keep else None
    status = np.full((n_points, n_second), _io.STATUS_NOT_RUN, dtype=np.int8)
    settling = spec.get("max_transient") is not None
    transient = np.full((n_points, n_second), -1, np.int32) if settling else None
    if prior is not None:
        status = np.array(prior["status"])
        if keep:
            poincare, final = np.array(prior["poincare"]), np.array(prior["final_state"])
        if settling and prior.get("transient") is not None:
            transient = np.array(prior["transient"])
    n_chunks = -(-n_points // chunk_size)
    bar = _progress(n_points if not skip else (n_chunks - len(skip)) * chunk_size, progress, "sweep")
    host = jax.tree.map(np.asarray, batch) if settling else None
    lanes = -(-chunk_size * n_second // n_dev) * n_dev

    def on_chunk(index, idx, s, fs, st):
        tr = None
        if settling:  # extend the transient of the chunk's points still settling, then commit them
            rows = np.repeat(np.asarray(idx), n_second)
            k = len(idx)
            s, fs, st, tr = _sweep.settle_rows(
                jax.tree.map(lambda a: a[rows], host), s.reshape(k * n_second, *s.shape[2:]),
                fs.reshape(k * n_second, 34), st.reshape(-1), n_transient=spec["n_transient"], n_record=n_record,
                components=comps, settings=settings, n_devices=n_dev, max_transient=spec["max_transient"],
                extend=spec["settle_extend"], lanes=lanes,
            )  # fmt: skip
            s, fs = s.reshape(k, n_second, *s.shape[1:]), fs.reshape(k, n_second, 34)
            st, tr = st.reshape(k, n_second), tr.reshape(k, n_second)
            transient[idx] = tr
        status[idx] = st
        if keep:
            poincare[idx], final[idx] = s, fs
        if writer is not None:
            writer.commit(index, idx, s, fs, st, tr)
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
        transient = None if transient is None else transient[:, 0]
    return SweepResult(
        poincare=poincare, values=values, status=status, final_state=final, grid_shape=tuple(shape),
        components=tuple(range(34)) if comps is None else comps,
        path=None if writer is None else str(writer.path), transient=transient,
    )  # fmt: skip


def resume(path, *, devices: int | None = None, keep_in_memory: bool = True, scheduler=None,
           progress: bool | None = None, command_line: str | None = None) -> SweepResult:
    """Finish an interrupted sweep file: run the chunks not committed.

    Everything needed is read from the file. Each chunk marked done is first checked
    against its checksum, and one that does not match is redone; a shard file
    (`sweep(..., shard=...)`) runs its own chunks only. The chunks run on as many
    devices as the original run used (unless `devices` says otherwise), so the result
    equals that of an uninterrupted run. Refused while another run writes the file.
    """
    path = Path(path)
    client, own_client = _connect(scheduler)
    try:
        with _io.WriterLock(path, command_line):
            done, bad = _io.verify_chunks(path)
            data = _io.read_sweep(path, damaged="mask") if keep_in_memory else \
                _io.read_sweep(path, components=(), damaged="mask")
            with _io.SweepWriter(path, redo=bad) as writer:
                spec, settings, attrs = data["spec"], data["settings"], data["attrs"]
                values = data["values"]
                base = GearParams(**{k: v for k, v in data["base_params"].items()})
                batch = _sweep.batch_params(base, values)
                comps = tuple(data["recorded"])
                comps = None if comps == tuple(range(34)) else comps
                chunk_size = int(attrs["chunk_size"])
                n_points = len(next(iter(values.values())))
                planned = _point_chunks(batch, settings, chunk_size, n_points, spec["continuation"])
                if not np.array_equal(planned, data["point_chunk"]):
                    raise ValueError(f"{path} was written by a gearjax that forms its chunks differently; "
                                     "resume it with that version")
                # The same chunks on the same number of devices run the very same compiled
                # code, so the resumed points equal those of an uninterrupted run bit for bit.
                n_dev = int(attrs.get("devices", len(jax.devices()))) if devices is None else int(devices)
                n_dev = min(n_dev, len(jax.devices()))
                committed = set(np.flatnonzero(done).tolist()) - set(bad)
                shard = json.loads(attrs["shard"]) if "shard" in attrs else None
                n_chunks = len(done)
                others = set() if shard is None else {c for c in range(n_chunks) if c % shard[1] != shard[0]}
                skip = tuple(sorted(committed | others))
                if keep_in_memory:
                    prior = data
                else:
                    prior = {"status": data["status"], "transient": data["transient"]}
                return _execute(batch, data["initial_state"], values, tuple(spec["grid_shape"]), spec, comps,
                                settings, chunk_size, n_dev, writer, progress, skip=skip, keep=keep_in_memory,
                                scheduler=client, prior=prior)  # fmt: skip
    finally:
        if own_client:
            client.close()


def merge(paths, output, *, overwrite: bool = False, command_line: str | None = None) -> SweepResult:
    """Join the shard files of one sweep (`sweep(..., shard=(i, n))`) into one file.

    The shards must describe the same sweep (parameters, grid, solver, chunks) and must
    not overlap; each point is taken from the shard that ran it, and per-point datasets
    added later are merged the same way. The result equals a single run's. An existing
    `output` is refused unless `overwrite`.
    """
    _io.merge_sweep_files([Path(p) for p in paths], Path(output), overwrite=overwrite, command_line=command_line)
    return load(output)


def load(path) -> SweepResult:
    """Read a sweep file back as a [`SweepResult`][]: its committed chunks (others read
    as not run), checked against their checksums (a damaged file raises)."""
    data = _io.read_sweep(path)
    pc, st, fs, tr = data["poincare"], data["status"], data["final_state"], data["transient"]
    if data["spec"].get("single"):
        pc, st, fs = pc[:, 0], st[:, 0], fs[:, 0]
        tr = None if tr is None else tr[:, 0]
    return SweepResult(
        poincare=pc, values=data["values"], status=st, final_state=fs,
        grid_shape=tuple(data["spec"]["grid_shape"]), components=tuple(data["components"]), path=str(path),
        transient=tr,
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
    _enable_compilation_cache()
    check_count("n_lyapunov", options.n_lyapunov, 1)
    check_count("max_period", options.classify.max_period, 1)
    check_count("newton_steps", options.newton_steps, 1)
    if options.solver not in ("chord", "newton"):
        raise ValueError(f"options.solver must be 'chord' or 'newton', got {options.solver!r}")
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
        check_count("chunk_size", chunk_size, 1)
    # Full batches amortise XLA's cost per operation; a small sweep gets one batch.
    n_rows = n_points * n_second
    size = min(256 if chunk_size is None else int(chunk_size), max(1 << (n_rows - 1).bit_length(), n_dev))
    # Every (point, initial condition) row is analysed; rows are point-major, and the
    # batches hold whole points, so that each point is written once per batch.
    host = jax.tree.map(lambda a: np.repeat(np.asarray(a), n_second, axis=0), batch)
    rows_samples = samples.reshape((-1,) + samples.shape[2:])
    rows_final = final.reshape(-1, 34)
    rows_status = status.reshape(-1)
    plan = _analysis.analysis_plan(rows_samples, rows_status, options)
    point_plan = plan.reshape(n_points, n_second)[:, 0]
    point_tasks = _analysis.analysis_tasks(point_plan, np.asarray(batch.omega), settings, max(size // n_second, 1))
    opts = {"classify": options.classify._asdict(), "n_lyapunov": options.n_lyapunov,
            "newton_steps": options.newton_steps, "max_newton_period": options.max_newton_period,
            "solver": options.solver,
            "batch_size": size}  # fmt: skip
    second_axis = data["attrs"].get("second_axis", "") or "initial_condition"
    _io.prepare_analysis(path, options=opts, motion_names=MOTION_NAMES, n_second=n_second,
                         second_axis=second_axis, redo=redo)  # fmt: skip
    written = _io.read_analysis_arrays(path)["lyapunov_written"]
    kw = dict(settings=settings, options=options, batch_size=size, n_devices=n_dev)
    todo = [(k, pts) for k, pts in point_tasks if not written[pts].all()]
    bar = _progress(sum(len(t[1]) for t in todo), progress, "analyse")

    def rows_of(points):
        return (np.asarray(points)[:, None] * n_second + np.arange(n_second)).ravel()

    def to_points(values, n):
        return np.asarray(values).reshape((n,) + ((n_second,) if n_second > 1 else ()))

    try:
        for _, pts in todo:
            rows = rows_of(pts)
            res = {k: np.empty(len(rows), v.dtype) for k, v in (("lyapunov", np.zeros(0)),
                   ("max_multiplier", np.zeros(0)), ("bifurcation", np.zeros(0, np.int8)))}  # fmt: skip
            for kind, sel in (("orbit", plan[rows] > 0), ("lyapunov", plan[rows] == 0), (None, plan[rows] < 0)):
                if not sel.any():
                    continue
                if kind is None:  # not finished: nothing to compute
                    res["lyapunov"][sel], res["max_multiplier"][sel], res["bifurcation"][sel] = np.nan, np.nan, -1
                    continue
                out = _analysis.run_task(kind, rows[sel], host, rows_final, plan, **kw)
                for k in res:
                    res[k][sel] = out[k]
            _io.write_analysis(path, pts, {k: to_points(v, len(pts)) for k, v in res.items()}, commit=True)
            if bar is not None:
                bar.update(len(pts))
    finally:
        if bar is not None:
            bar.close()
    lyap = _io.read_analysis_arrays(path)["lyapunov"].reshape(-1).copy()
    rest = _analysis.fallback_points(plan, lyap)
    rest_points = np.unique(rest // n_second)
    for i in range(0, len(rest_points), max(size // n_second, 1)):
        pts = rest_points[i : i + max(size // n_second, 1)]
        rows = rows_of(pts)
        redo_rows = rows[np.isin(rows, rest)]
        lyap[redo_rows] = _analysis.run_task("lyapunov", redo_rows, host, rows_final, plan, **kw)["lyapunov"]
        _io.write_analysis(path, pts, {"lyapunov": to_points(lyap[rows], len(pts))})
    motion, period = _analysis.finish_classes(rows_samples, rows_status, plan, lyap, options)
    _io.write_analysis(path, np.arange(n_points), {"motion": to_points(motion, n_points),
                                                   "motion_period": to_points(period, n_points)})  # fmt: skip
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
    from .._analysis import locate_transitions, stable_ranges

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
    _enable_compilation_cache()
    # The analysis's batch size: its compiled Newton batch serves the refinement too.
    kw = dict(settings=data["settings"], tol=tol, refine=refine, batch_size=int(analysis["options"]["batch_size"]),
              n_devices=len(jax.devices()))
    trans = locate_transitions(base, name, values[order], motion, period, mult, fs, **kw)
    rng = stable_ranges(base, name, values[order], motion, period, mult, fs, motion_class=motion_class,
                        transitions=trans, **kw)
    return {
        "file": str(path), "name": name, "motion_class": motion_class, "values": values[order].tolist(),
        "ranges": [{"lo": r.lo, "hi": r.hi, "n_points": r.n_points, "label": r.label,
                    "lo_end": _transition_dict(r.lo_end), "hi_end": _transition_dict(r.hi_end)} for r in rng],
        "transitions": [_transition_dict(t) for t in trans],
    }  # fmt: skip
