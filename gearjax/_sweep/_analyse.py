"""The analysis of a finished sweep file: [`analyse`][] (every point's motion class,
period, multiplier and Lyapunov exponent, stored in the file), [`read_analysis`][],
and the stable [`ranges`][] of a 1-D sweep."""

from __future__ import annotations

import dataclasses
import json

import equinox as eqx
import jax
import numpy as np

from .. import _analysis, _io
from .._analysis import MOTION_NAMES, AnalysisOptions, locate_grazings, locate_transitions, stable_ranges
from .._compat import Into, renamed
from .._integrate import check_count
from .._options import Execution, check_option
from .._results import Keyed
from ..errors import NotAnalysed
from . import _chunks as _sweep
from ._files import load_sweep, read_result
from ._host import progress_bar
from ._result import AnalysisResult, RangesResult

#: Whether [`analyse`][] analyses one start per attractor of a point with several starts
#: (True), or every start (False: the tests compare the two).
GROUP_STARTS = True

#: Samples read at once by [`analyse`][] (a block of points): its memory does not grow
#: with the number of points.
_BLOCK_BYTES = 32 * 2**20


@renamed("analyse", redo="overwrite", **{k: Into("execution", k, Execution) for k in ("chunk_size", "devices",
                                                                                      "progress")})
def analyse(path, *, options: AnalysisOptions = AnalysisOptions(), execution: Execution = Execution(),
            overwrite: bool = False) -> AnalysisResult:
    """Add the analysis of every point to a finished sweep file, chunk by chunk.

    Each point's motion class, period, largest Lyapunov exponent and largest Floquet
    multiplier ([`gearjax.analyse_points`][]) go to the datasets `motion`,
    `motion_period`, `lyapunov`, `max_multiplier` and `bifurcation` (see
    ``docs/hdf5.md``). Resumable like a sweep: chunks already analysed (with the same
    options) are kept.

    **Arguments:**

    - `path`: a sweep file whose every chunk is done.
    - `options`: an [`AnalysisOptions`][].
    - `execution`: an [`Execution`][]: `chunk_size`, the points analysed together in
      one compiled batch (default 256); `devices`, how many devices to split each chunk
      over (default all); `progress`, a progress bar (default: when stderr is a
      terminal).
    - `overwrite`: replace an existing analysis made with other options.

    **Returns:** an [`AnalysisResult`][] (as [`read_analysis`][]), which indexes like
    the dict earlier versions returned (`result["motion"]`).
    """
    _analysis.check_analysis_options(options)
    check_option(execution, Execution, "execution", "analyse")
    chunk_size, devices, progress = execution.chunk_size, execution.devices, execution.progress
    # Everything but the samples, which are streamed a block of points at a time, so
    # that memory does not grow with the sweep (10^5 points hold gigabytes of samples).
    data = _io.read_sweep(path, components=())
    done = data["chunk_done"]
    if not done.all():
        shard = json.loads(str(data["attrs"].get("shard", "null")))
        if shard:
            raise ValueError(f"{path} is shard {shard[0]}/{shard[1]} of a sweep ({int(done.sum())} of {len(done)} "
                             "chunks): merge the shards first (gearjax merge PART ... -o FILE) and analyse the "
                             "merged file")  # fmt: skip
        raise ValueError(f"{path}: the sweep is not finished ({int(done.sum())} of {len(done)} chunks); "
                         f"finish it first with: gearjax sweep --resume -o {path}")  # fmt: skip
    _io.verify_sweep(path)
    result = read_result(path, data).with_second_axis()
    spec, settings = result.spec, result.spec.settings
    if result.final_state is None or result.final_state.shape[-1] != 34:
        raise ValueError(f"{path} has no final_state (34 entries per point), which the analysis starts from")
    batch = _sweep.batch_params(spec.params, result.values)
    status, final = result.status, result.final_state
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
    rows_final = final.reshape(-1, 34)
    rows_status = status.reshape(-1)
    n_comp = len(spec.recorded)
    block = max(1, _BLOCK_BYTES // (8 * n_second * spec.n_record * n_comp))
    blocks = [(b, min(b + block, n_points)) for b in range(0, n_points, block)]

    def block_rows(b0, b1):  # the samples of points b0:b1, one row per (point, initial condition)
        pc = _io.read_poincare(path, b0, b1)
        return slice(b0 * n_second, b1 * n_second), pc.reshape((-1,) + pc.shape[2:])

    plan = np.full(n_points * n_second, -1, np.int32)
    several = n_second > 1 and not spec.continuation  # initial conditions: their attractors per point
    # With several starts per point, the starts are grouped by attractor (their Poincare
    # sets, as `attractors` groups them) and one representative per attractor is analysed:
    # `rep[row]` is the row whose exponent and multiplier a row takes.
    rep = np.arange(n_points * n_second)
    groups = {}
    # Each row's sample period, found once: the plan, the grouping and the classes use it.
    periods = np.zeros((n_points * n_second, 2), np.int32)
    # (the grouping uses the default classification, as `attractors` does)
    same_rule = options.classify == _analysis.ClassifyOptions()
    for b0, b1 in blocks:
        rows, samples = block_rows(b0, b1)
        periods[rows] = _analysis.sample_periods(samples, rows_status[rows], options)
        plan[rows] = _analysis.analysis_plan(samples, rows_status[rows], options, periods[rows])
        if several and GROUP_STARTS:
            s = samples.reshape((b1 - b0, n_second) + samples.shape[1:])
            st = rows_status[rows].reshape(b1 - b0, n_second)
            pp = periods[rows].reshape(b1 - b0, n_second, 2) if same_rule else [None] * (b1 - b0)
            for i in range(b1 - b0):
                labels, reps, _, _ = _analysis.label_trajectories(s[i], st[i], components=spec.recorded,
                                                                  periods=pp[i])  # fmt: skip
                groups[b0 + i] = (labels, reps)
                base = (b0 + i) * n_second
                ok = labels >= 0
                rep[base + np.flatnonzero(ok)] = base + np.asarray(reps, int)[labels[ok]]
    point_plan = plan.reshape(n_points, n_second)[:, 0]
    point_tasks = _analysis.analysis_tasks(point_plan, np.asarray(batch.omega), settings, max(size // n_second, 1))
    opts = _analysis.options_dict(options, size)
    second_axis = spec.second_axis or "initial_condition"
    _io.prepare_analysis(path, options=opts, motion_names=MOTION_NAMES, n_second=n_second,
                         second_axis=second_axis, redo=overwrite)  # fmt: skip
    written = _io.read_analysis_arrays(path)["lyapunov_written"]
    kw = dict(settings=settings, options=options, batch_size=size, n_devices=n_dev)
    todo = [(k, pts) for k, pts in point_tasks if not written[pts].all()]
    bar = progress_bar(sum(len(t[1]) for t in todo), progress, "analyse")

    def rows_of(points):
        return (np.asarray(points)[:, None] * n_second + np.arange(n_second)).ravel()

    def to_points(values, n):
        v = np.asarray(values)
        return v.reshape((n,) + ((n_second,) if n_second > 1 else ()) + v.shape[1:])

    try:
        for _, pts in todo:
            rows = rows_of(pts)
            res = {"lyapunov": np.empty(len(rows)), "max_multiplier": np.empty(len(rows)),
                   "bifurcation": np.empty(len(rows), np.int8), "orbit_state": np.empty((len(rows), 34))}
            own = rep[rows] == rows  # the rows analysed; the others take their representative's
            for kind, sel in (("orbit", plan[rows] > 0), ("lyapunov", plan[rows] == 0), (None, plan[rows] < 0)):
                sel = sel & own
                if not sel.any():
                    continue
                if kind is None:  # not finished: nothing to compute
                    res["lyapunov"][sel], res["max_multiplier"][sel], res["bifurcation"][sel] = np.nan, np.nan, -1
                    res["orbit_state"][sel] = np.nan
                    continue
                out = _analysis.run_task(kind, rows[sel], host, rows_final, plan, **kw)
                for k in res:
                    res[k][sel] = out[k]
            if not own.all():
                where = np.searchsorted(rows, rep[rows[~own]])  # rows are sorted: a point's rows together
                for k in res:
                    res[k][~own] = res[k][where]
            _io.write_analysis(path, pts, {k: to_points(v, len(pts)) for k, v in res.items()}, commit=True)
            if bar is not None:
                bar.update(len(pts))
    finally:
        if bar is not None:
            bar.close()
    lyap = _io.read_analysis_arrays(path)["lyapunov"].reshape(-1).copy()
    rest = _analysis.fallback_points(plan, lyap)
    rest = rest[rep[rest] == rest]
    rest_points = np.unique(rest // n_second)
    for i in range(0, len(rest_points), max(size // n_second, 1)):
        pts = rest_points[i : i + max(size // n_second, 1)]
        rows = rows_of(pts)
        redo_rows = rows[np.isin(rows, rest)]
        lyap[redo_rows] = _analysis.run_task("lyapunov", redo_rows, host, rows_final, plan, **kw)["lyapunov"]
        lyap[rows] = lyap[rep[rows]]  # the starts of each representative share its exponent
        _io.write_analysis(path, pts, {"lyapunov": to_points(lyap[rows], len(pts))})
    if several:
        _io.add_point_datasets(path, _attractor_specs(n_second))
        regimes = None if result.mesh is None or "contact_regime" not in result.mesh else result.mesh["contact_regime"]
    arrays = _io.read_analysis_arrays(path)
    found = {k: arrays[k].reshape((n_points * n_second,) + arrays[k].shape[1 + (n_second > 1) :])
             for k in ("max_multiplier", "bifurcation", "orbit_state")}  # fmt: skip
    found["lyapunov"] = lyap
    for b0, b1 in blocks:
        rows, samples = block_rows(b0, b1)
        motion, period = _analysis.finish_classes(samples, rows_status[rows], plan[rows], lyap[rows], options,
                                                  periods[rows])  # fmt: skip
        # The points that contract but have not settled: the orbit each approaches, or a longer look.
        got = _analysis.resolve_approach(jax.tree.map(lambda a: a[rows], host), samples, rows_final[rows],
                                         rows_status[rows], motion, period, {k: v[rows] for k, v in found.items()},
                                         plan[rows], components=spec.recorded, settings=settings, options=options,
                                         batch_size=size, n_devices=n_dev)  # fmt: skip
        motion, period = got["motion"], got["motion_period"]
        changed = ("lyapunov", "max_multiplier", "bifurcation", "orbit_state", "approached", "approach_distance",
                   "extended_periods")  # fmt: skip
        _io.write_analysis(path, np.arange(b0, b1), {**{k: to_points(got[k], b1 - b0) for k in changed},
                                                     "motion": to_points(motion, b1 - b0),
                                                     "motion_period": to_points(period, b1 - b0)})  # fmt: skip
        if several:
            _write_attractors(path, b0, b1, samples, rows_status[rows], motion, period, regimes, n_second,
                              spec.recorded, groups)  # fmt: skip
    del arrays, found, samples, got, host  # before the whole analysis is read back: the peak stays low
    return AnalysisResult.from_data(_io.read_analysis(path), status=result.status)


#: The per-point attractor datasets of an analysed sweep with several initial conditions.
ATTRACTOR_DATASETS = ("attractor_count", "attractor_fraction", "attractor_motion", "attractor_period",
                      "attractor_regime", "attractor_label")  # fmt: skip


def _attractor_specs(n_ic: int) -> dict:
    per = {"shape": (n_ic,), "dims": ("attractor",)}
    return {"attractor_count": {"dtype": "i8", "fill": -1},
            "attractor_fraction": dict(per),
            "attractor_motion": {**per, "dtype": "i8", "fill": -1},
            "attractor_period": {**per, "dtype": "i8", "fill": -1},
            "attractor_regime": {**per, "dtype": "i8", "fill": -1},
            "attractor_label": {"shape": (n_ic,), "dims": ("initial_condition",), "dtype": "i8",
                                "fill": -1}}  # fmt: skip


def _write_attractors(path, b0, b1, samples, status, motion, period, regimes, n_ic, components, groups=None):
    """The attractors of points `b0:b1` ([`gearjax._analysis.point_attractors`][]) to their datasets."""
    shape = (b1 - b0, n_ic)
    s = samples.reshape(shape + samples.shape[1:])
    st, mo, pe = (np.asarray(a).reshape(shape) for a in (status, motion, period))
    out = {k: [] for k in ("count", "fraction", "motion", "period", "regime", "label")}
    for i in range(b1 - b0):
        reg = None if regimes is None else np.asarray(regimes)[b0 + i]
        got = _analysis.point_attractors(s[i], st[i], mo[i], pe[i], reg, components=components,
                                         grouping=(groups or {}).get(b0 + i))  # fmt: skip
        for k in out:
            out[k].append(got[k])
    idx = np.arange(b0, b1)
    for k, v in out.items():
        _io.write_point_dataset(path, f"attractor_{k}", idx, np.asarray(v))


class AttractorFractions(Keyed):
    """The attractors of every point of an analysed sweep with several initial
    conditions ([`attractor_fractions`][]); it indexes like the dict earlier versions
    returned (`result["count"]`).

    - `count` `(points,)`: the attractors found at each point;
    - `fraction`, `motion`, `period`, `regime` `(points, n_ic)`: per attractor (NaN /
      -1 past `count`);
    - `label` `(points, n_ic)`: the attractor of each initial condition;
    - `impact_fraction` `(points,)`: the fraction of initial conditions on an
      impacting attractor (single- or double-sided impacts); `back_impact_fraction`:
      on one that strikes the back flank.
    """

    count: np.ndarray
    fraction: np.ndarray
    motion: np.ndarray
    period: np.ndarray
    regime: np.ndarray
    label: np.ndarray
    impact_fraction: np.ndarray
    back_impact_fraction: np.ndarray
    settings: object = eqx.field(static=True, default=None)

    def _items(self) -> dict:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "settings"}


def attractor_fractions(path) -> AttractorFractions:
    """The attractors of every point of an analysed sweep with several initial conditions
    (`gearjax sweep --starts N`, then `analyse`), as [`AttractorFractions`][]; a sweep
    without raises [`gearjax.errors.NotAnalysed`][]."""
    try:
        out = {k[len("attractor_"):]: _io.read_point_dataset(path, k)[0] for k in ATTRACTOR_DATASETS}
    except KeyError:
        raise NotAnalysed(f"{path} holds no attractors: sweep with several initial conditions per point "
                          f"(gearjax sweep --starts N), then `gearjax analyse {path}`") from None  # fmt: skip
    frac = np.nan_to_num(out["fraction"])
    out["impact_fraction"] = np.sum(np.where(out["regime"] >= 1, frac, 0.0), axis=1)
    out["back_impact_fraction"] = np.sum(np.where(out["regime"] >= 2, frac, 0.0), axis=1)
    with _io.open_gearjax(path, kind="sweep") as f:  # the header alone: no samples read
        settings = _io.settings_from_attrs(dict(f.attrs))
    return AttractorFractions(**out, settings=settings)


def read_analysis(path) -> AnalysisResult:
    """The analysis of a sweep file (see [`analyse`][]) as an [`AnalysisResult`][]
    (which indexes like the dict earlier versions returned); a file without one raises
    [`gearjax.errors.NotAnalysed`][]."""
    out = AnalysisResult.from_data(_io.read_analysis(path), status=_io.read_status(path))
    if out is None:
        raise NotAnalysed(f"{path} is not analysed: run `gearjax analyse {path}` first")
    return out


def read_analysis_or_none(path) -> AnalysisResult | None:
    """[`read_analysis`][], or None for a file without an analysis (the command line's
    figures, which draw the samples alone then)."""
    try:
        return read_analysis(path)
    except NotAnalysed:
        return None


def ranges(path, *, motion_class: str = "period-1", tol: float = 1e-6, refine: bool = True) -> RangesResult:
    """The stable ranges and located transitions of an analysed 1-D sweep file.

    [`gearjax.stable_ranges`][] and [`gearjax.locate_transitions`][] on the file's
    data (the first initial condition, or the upward direction, when there are
    several), and, where the sweep recorded its mesh measures and `refine` is on, the
    contact-regime boundaries by [`gearjax.locate_grazings`][].

    **Returns:** a [`RangesResult`][]; its `to_json()` is the JSON-ready dict earlier
    versions returned (`name`, `values`, `ranges`, `transitions`), and it indexes like
    that dict (`result["ranges"]`).
    """
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be a positive number, got {tol!r}")
    result = load_sweep(path).with_second_axis()
    spec = result.spec
    analysis = read_analysis_or_none(path)
    if analysis is None or not analysis.done.all():
        raise ValueError(f"{path} is not analysed (or only partly): run `gearjax analyse {path}` first")
    names = list(spec.names)
    if len(names) != 1 or spec.mode != "grid":
        raise ValueError(f"{path} is not a 1-D grid sweep (it varies {', '.join(names)}): ranges need one parameter")
    name = names[0]
    values = result.values[name]
    order = np.argsort(values, kind="stable")
    points = {k: analysis.first(k)[order] for k in ("motion", "motion_period", "max_multiplier")}
    fs = result.final_state[:, 0][order]
    # The analysis's batch size: its compiled Newton batch serves the refinement too.
    kw = dict(settings=spec.settings, tol=tol, refine=refine,
              execution=Execution(chunk_size=int(analysis.options["batch_size"]), devices=len(jax.devices())))
    trans = locate_transitions(spec.params, name, values[order], points, fs, **kw)
    rng = stable_ranges(spec.params, name, values[order], points, fs, motion_class=motion_class, transitions=trans,
                        **kw)
    grazings = ()
    if refine and result.mesh is not None and "contact_regime" in result.mesh:
        regime = np.asarray(result.mesh["contact_regime"])
        regime = (regime[:, 0] if regime.ndim == 2 else regime)[order]
        grazings = tuple(locate_grazings(spec.params, name, values[order], regime, points, fs,
                                         **{k: v for k, v in kw.items() if k != "refine"}))
    return RangesResult(path=str(path), name=name, motion_class=motion_class, values=values[order],
                        status=result.status[:, 0][order], ranges=tuple(rng), transitions=tuple(trans),
                        grazings=grazings)
