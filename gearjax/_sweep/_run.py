"""[`sweep`][] and [`resume`][]: a [`SweepSpec`][] run chunk by chunk, streamed to its
HDF5 file, with a progress bar."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

import jax
import numpy as np

from .. import _io
from .._compat import Into, renamed
from .._integrate import (
    STATUS_NOT_RUN,
    SolverSettings,
    check_count,
    empty_columns,
    resolve_kernel,
    sweep_columns,
)
from .._model import GearParams
from .._options import Execution, Output, Points, check_option
from . import _chunks as _sweep
from ._files import read_result
from ._host import check_size, connect, planned_points, progress_bar
from ._result import SweepResult
from ._spec import SweepSpec, check_labels

_MOVED = {
    **{k: Into("points", k, Points) for k in ("mode", "n_samples", "seed", "continuation")},
    **{k: Into("output", k, Output) for k in ("components", "measures", "labels", "overwrite", "keep_in_memory",
                                              "command_line")},
    **{k: Into("execution", k, Execution) for k in ("chunk_size", "devices", "scheduler", "shard", "progress")},
    "model": Into("settings", "model", SolverSettings),
}  # fmt: skip


@renamed("sweep", **_MOVED)
def sweep(
    params: GearParams,
    vary: Mapping[str, object],
    *,
    n_transient: int,
    n_record: int,
    y0=None,
    settings: SolverSettings = SolverSettings(),
    path=None,
    max_transient: int | None = None,
    extend: int | None = None,
    points: Points = Points(),
    output: Output = Output(),
    execution: Execution = Execution(),
) -> SweepResult:
    """Integrate many parameter points at once and take their Poincare sections.

    **Arguments:**

    - `params`: the base point; every field not in `vary` is held at its value.
    - `vary`: parameter name to values: for a grid (the default) or paired points, a
      1-D sequence of values each; for space-filling samples, `(low, high)` bounds (see
      `points`).
    - `n_transient`, `n_record`: mesh periods discarded, then recorded.
    - `y0`: initial state(s): `(34,)`, `(n_ic, 34)` for several initial conditions per
      point (coexisting attractors), or `(points, n_ic, 34)`. Default ``docs/model.md``'s.
    - `settings`: a [`SolverSettings`][] (its model is the model of every point); must
      use `method="rk4"`.
    - `path`: stream the results to this HDF5 file chunk by chunk (see ``docs/hdf5.md``);
      an interrupted run finishes with [`resume`][]. One run writes a file at a time
      (a second is refused while the first lives).
    - `max_transient`: extend the transient of the points still settling (samples with
      no period yet, whose lag-n differences shrink steadily: the analysis's "not
      settled", [`gearjax.sample_period`][]). After each chunk, such points run on
      from their final state, `extend` more periods (default `n_transient`) and
      `n_record` recorded ones, until they settle or their transient would pass
      `max_transient` mesh periods; the samples kept are the last ones, and the
      periods each point ran go to `transient` (committed with the chunk). Default
      None: every point runs `n_transient`. Not with a continuation.
    - `points`: how the points are made from `vary` and the order they run in, a
      [`Points`][]: `mode` (`"grid"`, `"paired"`, `"sobol"`, `"lhs"`), `n_samples`,
      `seed`, and `continuation` (a 1-D grid run upward and downward, each point from
      its neighbour's final state).
    - `output`: what is recorded and how the file is written, an [`Output`][]:
      `components` (default `"chart"`, the 10 entries of
      [`gearjax.CHART_COMPONENTS`][]; `"all"` every one), `measures` (the per-point
      mesh measures: `SweepResult.mesh` and the datasets `contact_regime`,
      `dynamic_factor`, `separated_fraction`, `back_contact_fraction`,
      `mesh_force_max`, `mesh_force_rms`, `dte_rms`, `dte_pp` and `orders`; default
      True), `labels`, `overwrite`, `keep_in_memory` and `command_line`. The `labels`,
      how plots label the result in physical units, stored in the file: `"axis"`,
      `{"name": ..., "values": [...], "unit": ...}`, the quantity on the horizontal
      axis when it is not a `GearParams` field (the load torque in N m of a sweep over
      `F_M`; one value per point); `"length_mm"`, the length scale $b_c$ in mm;
      `"rpm_per_omega"`, input rpm per unit of `omega`; `"marks"`, label to value of the
      varied parameter; `"quantities"`, the state entries (or `"lam"`) to draw;
      `"title"`; `"design"`, the [`GearDesign`][] of the run (or its `to_dict()`), from
      which `gearjax plot --iso` draws ISO 6336-1's dynamic factor.
    - `execution`: how the chunks run, an [`Execution`][]: `chunk_size` (points
      compiled and run together, default 256; a sweep of fewer points runs as one
      chunk of the next power of two; the results do not depend on it), `devices`
      (default all), `scheduler` (Dask workers), `shard` (`(i, n)`, joined by
      [`merge`][]) and `progress`.

    **Returns:** a [`SweepResult`][].

    Bad arguments, a sweep too large for memory or disk, an existing `path` and an
    unreachable scheduler raise before any work. A failed write raises
    [`gearjax.WriteFailed`][] (an `OSError`) saying how many chunks are safe.
    """
    for name, value, kind in (("points", points, Points), ("output", output, Output),
                              ("execution", execution, Execution)):  # fmt: skip
        check_option(value, kind, name)
    mode, n_samples, seed, continuation = points.mode, points.n_samples, points.seed, points.continuation
    components, measures, labels = output.components, output.measures, output.labels
    overwrite, keep_in_memory, command_line = output.overwrite, output.keep_in_memory, output.command_line
    chunk_size, devices, scheduler = execution._chunk(256), execution.devices, execution.scheduler
    shard, progress = execution.shard, execution.progress
    if not isinstance(settings, SolverSettings):
        raise TypeError(f"settings must be a SolverSettings, got {type(settings).__name__}")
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
    shown = labels.get("quantities") if isinstance(labels, Mapping) else None
    comps = _sweep.check_components(components, extra=[shown] if isinstance(shown, str) else shown or ())
    n_ic = 1 if y0 is None or np.ndim(y0) < 2 else int(np.shape(y0)[-2])
    check_size(planned_points(vary, mode, n_samples), n_ic=n_ic, n_second=2 if continuation else n_ic,
               n_record=n_record, n_comp=34 if comps is None else len(comps), n_varied=len(vary or ()),
               chunk_size=chunk_size, path=path, keep_in_memory=keep_in_memory)
    values, shape = _sweep._make_points(vary, mode, n_samples, seed)
    if continuation and (mode != "grid" or len(values) != 1):
        raise ValueError("continuation needs a 1-D grid: mode='grid' and one varied parameter")
    batch = _sweep.batch_params(params, values)
    n_points = shape[0] if len(shape) == 1 else int(np.prod(shape))
    y0s = _sweep.initial_states(batch, y0, n_points)
    if not continuation:
        # A sweep of fewer points than a chunk is one chunk of the next power of two of
        # points, not of `chunk_size` (padding repeats a point, and each point is `n_ic`
        # lanes: 3 points of 32 initial conditions ran 8,192 lanes for 96): a few sizes
        # to compile, and a small sweep does not pay for a full chunk.
        chunk_size = min(chunk_size, 1 << max(n_points - 1, 0).bit_length())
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
    if shard is not None:  # (checked by Execution)
        if continuation:
            raise ValueError("a continuation sweep is one chain: it cannot be sharded")
        i_shard, n_shard = shard
        skip = tuple(c for c in range(n_chunks) if c % n_shard != i_shard)
    # decided once, before any file is written, so that the file records the step that runs
    # (with the measures, the recorded periods run the observing kernel: both must pass)
    settings = settings.replace(kernel=resolve_kernel(settings, batch, settings.jnp_dtype, observe=bool(measures)))
    single = not continuation and (y0 is None or np.ndim(y0) == 1)
    spec = SweepSpec(
        params=params, vary=vary, n_transient=n_transient, n_record=n_record, grid_shape=shape, mode=mode, seed=seed,
        n_ic=y0s.shape[1], single=single, continuation=continuation, components=comps, settings=settings,
        labels=check_labels(labels, n_points), max_transient=None if max_transient is None else int(max_transient),
        settle_extend=None if max_transient is None else int(max(extend, 1)), measures=bool(measures),
    )  # fmt: skip
    client, own_client = connect(scheduler)
    try:
        if path is None:
            return _execute(spec, batch, y0s, values, chunk_size, n_dev, None, progress, skip=skip,
                            keep=keep_in_memory, scheduler=client)  # fmt: skip
        with _io.WriterLock(path, command_line):
            _io.check_new_output(path, overwrite=overwrite)
            _io.create_sweep_file(
                path, spec=spec, values=values, y0s=y0s, n_record=n_record, components=comps,
                n_chunks=n_chunks, chunk_size=n_points if continuation else chunk_size,
                second_axis=spec.second_axis, n_second=spec.n_second, base_params=params, settings=settings,
                point_chunk=_point_chunks(batch, settings, chunk_size, n_points, continuation),
                devices=n_dev, shard=shard, command_line=command_line, transient=spec.settles,
                mesh=spec.measures,
            )  # fmt: skip
            with _io.SweepWriter(path) as writer:
                return _execute(spec, batch, y0s, values, chunk_size, n_dev, writer, progress, skip=skip,
                                keep=keep_in_memory, scheduler=client)  # fmt: skip
    finally:
        if own_client:
            client.close()


def _point_chunks(batch, settings, chunk_size, n_points, continuation) -> np.ndarray:
    """The chunk of each point, as `_sweep.chunk_indices` forms them."""
    out = np.zeros(n_points, dtype=np.int32)
    if not continuation:
        for k, idx in enumerate(_sweep.chunk_indices(np.asarray(batch.omega), settings, chunk_size)):
            out[idx] = k
    return out


def _execute(spec: SweepSpec, batch, y0s, values, chunk_size, n_dev, writer, progress, skip, keep=True,
             scheduler=None, prior=None) -> SweepResult:
    """Run the chunks of `spec` not in `skip` (here, or on Dask workers), committing
    each to `writer`; `prior` holds the results of a file being resumed."""
    n_points, n_second = y0s.shape[0], spec.n_second
    n_record, comps, settings, settling = spec.n_record, spec.components, spec.settings, spec.settles
    observe = spec.measures
    n_comp = len(spec.recorded)
    poincare = np.full((n_points, n_second, n_record, n_comp), np.nan) if keep else None
    final = np.full((n_points, n_second, 34), np.nan) if keep else None
    status = np.full((n_points, n_second), STATUS_NOT_RUN, dtype=np.int8)
    transient = np.full((n_points, n_second), -1, np.int32) if settling else None
    if prior is not None:
        status = np.array(prior.status)
        if keep:
            poincare, final = np.array(prior.poincare), np.array(prior.final_state)
        if settling and prior.transient is not None:
            transient = np.array(prior.transient)
    mesh = None
    if observe:
        mesh = empty_columns((n_points, n_second))
        if prior is not None and prior.mesh is not None:
            mesh = {k: np.array(v) for k, v in prior.mesh.items()}
    n_chunks = -(-n_points // chunk_size)
    bar = progress_bar(n_points if not skip else (n_chunks - len(skip)) * chunk_size, progress, "sweep")
    host = jax.tree.map(np.asarray, batch) if (settling or observe) else None
    lanes = -(-chunk_size * n_second // n_dev) * n_dev

    def on_chunk(index, idx, s, fs, st, acc=None):
        tr = None
        k = len(idx)
        if settling:  # extend the transient of the chunk's points still settling, then commit them
            rows = np.repeat(np.asarray(idx), n_second)
            out = _sweep.settle_rows(
                jax.tree.map(lambda a: a[rows], host), s.reshape(k * n_second, *s.shape[2:]),
                fs.reshape(k * n_second, 34), st.reshape(-1), n_transient=spec.n_transient, n_record=n_record,
                components=comps, settings=settings, n_devices=n_dev, max_transient=spec.max_transient,
                extend=spec.settle_extend, lanes=lanes, acc=None if acc is None else acc.reshape(k * n_second, -1),
            )  # fmt: skip
            s, fs, st, tr = out[:4]
            s, fs = s.reshape(k, n_second, *s.shape[1:]), fs.reshape(k, n_second, 34)
            st, tr = st.reshape(k, n_second), tr.reshape(k, n_second)
            if acc is not None:
                acc = out[4].reshape(k, n_second, -1)
            transient[idx] = tr
        columns = None
        if observe:
            omega = np.broadcast_to(np.asarray(host.omega)[idx, None], (k, n_second))
            f_m = np.broadcast_to(np.asarray(host.F_M)[idx, None], (k, n_second))
            columns = sweep_columns(acc, st, omega, f_m, n_record, settings)
            for name, v in columns.items():
                mesh[name][idx] = v
        status[idx] = st
        if keep:
            poincare[idx], final[idx] = s, fs
        if writer is not None:
            writer.commit(index, idx, s, fs, st, tr, mesh=columns)
        if bar is not None:
            bar.update(len(idx))

    try:
        if spec.continuation:
            if not skip:
                out = _sweep.run_continuation(
                    batch, y0s, n_transient=spec.n_transient, n_record=n_record,
                    components=comps, settings=settings, observe=observe,
                )  # fmt: skip
                on_chunk(0, np.arange(n_points), *out)
        elif scheduler is not None:
            from ._distributed import run_chunks_dask

            run_chunks_dask(
                batch, y0s, client=scheduler, n_transient=spec.n_transient, n_record=n_record,
                components=comps, settings=settings, chunk_size=chunk_size, n_devices=n_dev, skip=skip,
                on_chunk=on_chunk, observe=observe,
            )  # fmt: skip
        else:
            _sweep.run_chunks(
                batch, y0s, n_transient=spec.n_transient, n_record=n_record, components=comps,
                settings=settings, chunk_size=chunk_size, n_devices=n_dev, skip=skip, on_chunk=on_chunk,
                observe=observe,
            )  # fmt: skip
    finally:
        if bar is not None:
            bar.close()
    if spec.single:
        poincare = None if poincare is None else poincare[:, 0]
        final = None if final is None else final[:, 0]
        status = status[:, 0]
        transient = None if transient is None else transient[:, 0]
        mesh = None if mesh is None else {k: v[:, 0] for k, v in mesh.items()}
    return SweepResult(
        poincare=poincare, values=values, status=status, final_state=final, grid_shape=spec.grid_shape,
        components=spec.recorded, path=None if writer is None else str(writer.path), transient=transient, spec=spec,
        mesh=mesh,
    )  # fmt: skip


@renamed("resume", **{k: _MOVED[k] for k in ("keep_in_memory", "command_line", "devices", "scheduler", "progress")})
def resume(path, *, output: Output = Output(), execution: Execution = Execution()) -> SweepResult:
    """Finish an interrupted sweep file: run the chunks not committed.

    Everything needed is read from the file (its [`SweepSpec`][] among it). Each
    chunk marked done is first checked against its checksum, and one that does not
    match is redone; a shard file (`sweep(..., shard=...)`) runs its own chunks only.
    The chunks run on as many devices as the original run used (unless
    `execution.devices` says otherwise), so the result equals that of an uninterrupted
    run. Refused while another run writes the file.

    `output` takes `keep_in_memory` and `command_line` (what was recorded is the
    file's); `execution` takes `devices`, `scheduler` and `progress` (the chunks are
    the file's).

    **Returns:** a [`SweepResult`][].
    """
    check_option(output, Output, "output")
    check_option(execution, Execution, "execution")
    for name in ("components", "measures", "labels", "overwrite"):
        if getattr(output, name) != getattr(Output(), name):
            raise ValueError(f"resume records what the file's sweep recorded: output.{name} cannot be changed")
    for name in ("chunk_size", "shard"):
        if getattr(execution, name) is not None:
            raise ValueError(f"resume runs the file's chunks: execution.{name} cannot be changed")
    keep_in_memory, command_line = output.keep_in_memory, output.command_line
    devices, scheduler, progress = execution.devices, execution.scheduler, execution.progress
    path = Path(path)
    client, own_client = connect(scheduler)
    try:
        with _io.WriterLock(path, command_line):
            done, bad = _io.verify_chunks(path)
            data = _io.read_sweep(path, damaged="mask") if keep_in_memory else \
                _io.read_sweep(path, components=(), damaged="mask")
            with _io.SweepWriter(path, redo=bad) as writer:
                attrs = data["attrs"]
                prior = read_result(path, data)
                spec = prior.spec
                batch = _sweep.batch_params(spec.params, prior.values)
                chunk_size = int(attrs["chunk_size"])
                planned = _point_chunks(batch, spec.settings, chunk_size, spec.n_points, spec.continuation)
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
                return _execute(spec, batch, data["initial_state"], prior.values, chunk_size, n_dev, writer,
                                progress, skip=skip, keep=keep_in_memory, scheduler=client,
                                prior=prior.with_second_axis())  # fmt: skip
    finally:
        if own_client:
            client.close()

