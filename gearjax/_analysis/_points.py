"""The analysis of a batch of sweep points: per point, a periodic orbit shot for (Newton
or chord shooting, Floquet multipliers) or a Lyapunov exponent from tangent
integration, and the motion class from both ([`analyse_points`][])."""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

import equinox as eqx
import numpy as np

from .._compat import Into, renamed
from .._integrate import check_count
from .._options import Execution, check_option
from .._orbits import Shooting
from .._results import Keyed
from ._approach import _lanes, resolve_approach
from ._classify import MOTION_NAMES, NOT_SETTLED, ClassifyOptions, _classify, _sample_period, _sample_periods


class AnalysisOptions(NamedTuple):
    """How [`analyse_points`][] works (see ``docs/analysis.md``).

    - `classify`: the [`ClassifyOptions`][] thresholds.
    - `n_lyapunov`: mesh periods of tangent integration for the Lyapunov exponent of
      points without a periodic orbit (default 100), from the sweep's final state.
    - `solver`: how the periodic orbits are found from the sweep's final states:
      `"chord"` (default; the monodromy matrix at the start only, then cheap
      iterations: the start is already close to the orbit) or `"newton"` (the
      Jacobian at every iterate).
    - `newton_steps`: the most iterations of the solver (default 40 for the chord
      method; about 8 suit Newton's).
    - `max_newton_period`: the longest period shot for (default 8 mesh periods);
      points of longer period get their exponent from tangent integration.
    - `resolve`: resolve the points that contract but have not settled
      ([`gearjax._analysis.resolve_approach`][]): the orbit each approaches, found by
      shooting and checked, else a longer integration (default True).
    - `max_extension`: the most mesh periods a not-settled point is integrated beyond
      its sweep's, until its samples repeat (default 2000; 0: none).
    """

    classify: ClassifyOptions = ClassifyOptions()
    n_lyapunov: int = 100
    newton_steps: int = Shooting().max_steps
    max_newton_period: int = 8
    solver: str = "chord"
    resolve: bool = True
    max_extension: int = 2000


class AnalysisResult(Keyed):
    """The analysis of a sweep file's points ([`analyse`][], [`read_analysis`][]).

    Per point (and initial condition or direction, as the sweep's `status`):

    - `motion`: the motion class, an index into `names` (-1 not analysed);
      `motion_period`: its period in mesh periods.
    - `max_multiplier`: the largest Floquet multiplier modulus (NaN: no orbit);
      `bifurcation`: the type of the critical multiplier (0 fold, 1 period-doubling,
      2 Neimark-Sacker; -1 none); `lyapunov`: the largest Lyapunov exponent per unit
      of $\\tau$.
    - `approached`: how the class was reached, codes into
      [`gearjax.APPROACH_NAMES`][] (0 the samples alone; 1 the orbit the point
      approaches found by shooting; 2 its samples repeating after a longer
      integration); `approach_distance`: for 1, how far the last sample still was from
      the orbit, relative to the attractor's size (NaN otherwise);
      `extended_periods`: the mesh periods integrated beyond the sweep's;
      `orbit_state`: the state on the periodic orbit at the section, `(..., 34)` (NaN
      where none was found). None for analyses written before they existed.
    - `done`: whether the point's class is written (the analysis's last step).
    - `names`: the motion classes; `options`: the analysis options, as stored.
    - `status`: the sweep's per-point status (`gearjax.STATUS_CODES`), or None when
      not read; `settings`: the integration (and its model) of [`analyse_points`][]
      (of a sweep file's analysis: its sweep's, `SweepResult.spec.settings`).

    The result indexes like the dict it replaced: `result["motion"]`, `result["done"]`.
    """

    motion: np.ndarray
    motion_period: np.ndarray
    max_multiplier: np.ndarray
    bifurcation: np.ndarray
    lyapunov: np.ndarray
    done: np.ndarray
    names: tuple = eqx.field(static=True)
    options: dict = eqx.field(static=True)
    status: np.ndarray | None = None
    settings: object = eqx.field(static=True, default=None)
    approached: np.ndarray | None = None
    approach_distance: np.ndarray | None = None
    extended_periods: np.ndarray | None = None
    orbit_state: np.ndarray | None = None

    @classmethod
    def from_data(cls, data: Mapping | None, status=None) -> AnalysisResult | None:
        """From [`gearjax._io.read_analysis`][]'s dict (None stays None)."""
        if data is None:
            return None
        return cls(motion=data["motion"], motion_period=data["motion_period"], max_multiplier=data["max_multiplier"],
                   bifurcation=data["bifurcation"], lyapunov=data["lyapunov"], done=data["done"],
                   names=tuple(data["names"]), options=dict(data["options"]), status=status,
                   **{k: data.get(k) for k in APPROACH_FIELDS})  # fmt: skip

    def _items(self) -> dict:
        return {"motion": self.motion, "motion_period": self.motion_period, "max_multiplier": self.max_multiplier,
                "bifurcation": self.bifurcation, "lyapunov": self.lyapunov, "names": list(self.names),
                "options": self.options, "done": self.done,
                **{k: getattr(self, k) for k in APPROACH_FIELDS if getattr(self, k) is not None}}  # fmt: skip

    def first(self, key: str) -> np.ndarray:
        """Dataset `key` of the first initial condition (or the upward direction)."""
        a = np.asarray(getattr(self, key))
        return a[:, 0] if a.ndim == 2 else a


#: The fields of an [`AnalysisResult`][] that say how a point was resolved (absent from
#: analyses written before them).
APPROACH_FIELDS = ("approached", "approach_distance", "extended_periods", "orbit_state")


def check_analysis_options(options) -> None:
    """Refuse malformed [`AnalysisOptions`][] by name, before any work."""
    if not isinstance(options, AnalysisOptions):
        raise TypeError(f"options must be an AnalysisOptions, got {type(options).__name__}")
    check_count("n_lyapunov", options.n_lyapunov, 1)
    check_count("max_period", options.classify.max_period, 1)
    check_count("newton_steps", options.newton_steps, 1)
    check_count("max_newton_period", options.max_newton_period, 1)
    check_count("max_extension", options.max_extension, 0)
    if options.solver not in ("chord", "newton"):
        raise ValueError(f"options.solver must be 'chord' or 'newton', got {options.solver!r}")
    if not isinstance(options.resolve, bool | np.bool_):
        raise TypeError(f"options.resolve must be True or False, got {options.resolve!r}")


def options_dict(options: AnalysisOptions, batch_size: int) -> dict:
    """The analysis options as stored (in a sweep file and in an [`AnalysisResult`][])."""
    return {"classify": options.classify._asdict(), "n_lyapunov": options.n_lyapunov,
            "newton_steps": options.newton_steps, "max_newton_period": options.max_newton_period,
            "solver": options.solver, "resolve": bool(options.resolve), "max_extension": int(options.max_extension),
            "batch_size": int(batch_size)}  # fmt: skip


def sample_periods(samples, status, options: AnalysisOptions = AnalysisOptions()) -> np.ndarray:
    """[`sample_period`][] of each finished point, `(n_points, 2)` (0 for the others):
    found once, used by the plan, the grouping of starts and the classes."""
    s = np.asarray(samples, dtype=float)
    out = _sample_periods(s, options.classify)
    out[np.asarray(status) != 0] = 0
    return out


def analysis_plan(samples, status, options: AnalysisOptions = AnalysisOptions(), periods=None):
    """Per point, from the samples alone: the period to shoot for (`> 0`: Newton on a
    period-n orbit; `0`: no period seen, or one longer than `max_newton_period`, so
    tangent integration gives the exponent; `-1`: nothing to do, the point did not
    finish). Deterministic, so a resumed analysis forms the
    same chunks."""
    s = np.asarray(samples, dtype=float)
    st = np.asarray(status)
    plan = np.full(len(s), -1, dtype=np.int32)
    for i, x in enumerate(s):
        if st[i] != 0 or not np.all(np.isfinite(x)):
            continue
        n, settling = _sample_period(x, options.classify) if periods is None else periods[i]
        n = n or settling
        plan[i] = n if n <= options.max_newton_period else 0
    return plan


def analysis_tasks(plan, omega, settings, batch_size: int = 256) -> list[tuple[str, np.ndarray]]:
    """The batches of work of an analysis, deterministic (a resumed analysis forms the
    same ones): `("orbit", points)`, Newton shooting for points with a period to shoot
    for, and `("lyapunov", points)`, tangent integration for points without one.

    XLA on a CPU pays a fixed cost per operation, so batches are full: points of one
    period go together, sorted by step count; periods too rare to fill a batch share
    one (each lane integrates its own period; the batch runs as long as its longest).
    """
    plan = np.asarray(plan)
    steps = np.asarray(settings.steps(np.asarray(omega, dtype=float)))
    tasks = []
    # `plan` has already been capped at `max_newton_period` (see analysis_plan).

    def batches(kind, idx):
        idx = idx[np.argsort(-steps[idx], kind="stable")]
        for i in range(0, len(idx), batch_size):
            tasks.append((kind, np.sort(idx[i : i + batch_size])))

    periods, counts = np.unique(plan[plan > 0], return_counts=True)
    common = periods[counts >= batch_size // 4]
    for n in common:
        batches("orbit", np.flatnonzero(plan == n))
    rare = np.flatnonzero((plan > 0) & ~np.isin(plan, common))
    if len(rare):
        batches("orbit", rare[np.argsort(plan[rare], kind="stable")])
    batches("lyapunov", np.flatnonzero(plan == 0))
    return tasks


def run_task(kind: str, points, params, final_state, plan, *, settings, options: AnalysisOptions,
             batch_size: int, n_devices: int = 1) -> dict[str, np.ndarray]:
    """Run one batch of [`analysis_tasks`][] (padded to a power of two of lanes, so that
    batches share a few compilations). **Returns** `lyapunov`, `max_multiplier` and
    `bifurcation` for its points (NaN and -1 where the orbit was not found)."""
    from .._orbits import lyapunov_of_batch, orbits_of_batch

    points = np.asarray(points)
    lanes = _lanes(len(points), batch_size)
    omega = np.broadcast_to(np.asarray(params.omega, float), (len(final_state),))[points]
    if kind == "lyapunov":
        lyap = lyapunov_of_batch(params, final_state, points, options.n_lyapunov, settings, n_devices,
                                 pad=lanes)  # fmt: skip
        return dict(lyapunov=lyap, max_multiplier=np.full(len(points), np.nan),
                    bifurcation=np.full(len(points), -1, np.int8), orbit_state=np.full((len(points), 34), np.nan))
    shooting = Shooting(max_steps=options.newton_steps, chord=options.solver == "chord")
    y, ok, mu, kind_ = orbits_of_batch(params, final_state, plan, points, settings, n_devices, shooting=shooting,
                                       pad=lanes)
    n = np.asarray(plan)[points]
    with np.errstate(divide="ignore", invalid="ignore"):
        lyap = np.where(ok, np.log(np.abs(mu)) * omega / (2 * np.pi * n), np.nan)
    return dict(lyapunov=lyap, max_multiplier=np.where(ok, np.abs(mu), np.nan),
                bifurcation=np.where(ok, kind_, -1).astype(np.int8),
                orbit_state=np.where(np.asarray(ok)[:, None], y, np.nan))  # fmt: skip


def fallback_points(plan, lyapunov) -> np.ndarray:
    """Points whose orbit was not found (a period was seen, Newton failed): their
    Lyapunov exponent comes from tangent integration instead."""
    return np.flatnonzero((np.asarray(plan) > 0) & ~np.isfinite(np.asarray(lyapunov)))


def finish_classes(samples, status, plan, lyapunov, options: AnalysisOptions, periods=None):
    """`(motion, motion_period)` from the samples and the exponents ([`classify`][]);
    points that approach a period-n orbit keep that period (shown as not settled).
    `periods`: the points' [`sample_periods`][], when known."""
    motion, period = _classify(samples, lyapunov, status, options.classify, periods)
    approach = (motion == NOT_SETTLED) & (np.asarray(plan) > 0)
    return motion, np.where(approach, plan, period).astype(np.int16)


def sample_components(components, n_comp: int) -> tuple[int, ...]:
    """The state entries that samples of `n_comp` components hold: `components` (indices
    or names) checked against `n_comp`, or by default all 34 or the `"chart"` set."""
    from .._model import CHART_COMPONENTS, N_STATE, STATE_LABELS, state_indices

    if components is None:
        if n_comp == N_STATE:
            return tuple(range(N_STATE))
        if n_comp == len(CHART_COMPONENTS):
            return tuple(STATE_LABELS.index(c) for c in CHART_COMPONENTS)
        raise ValueError(f"samples of {n_comp} components: say which state entries they hold (components=...)")
    out = state_indices(components)
    if len(out) != n_comp:
        raise ValueError(f"components names {len(out)} state entries, but the samples hold {n_comp}")
    return tuple(out)


#: The batching keywords, now fields of `execution`.
EXECUTION_MOVED = {k: Into("execution", k, Execution) for k in ("chunk_size", "devices")}


@renamed("analyse_points", batch_size=Into("execution", "chunk_size", Execution),
         n_devices=Into("execution", "devices", Execution), **EXECUTION_MOVED)
def analyse_points(params, samples, final_state, status, *, settings, options: AnalysisOptions = AnalysisOptions(),
                   execution: Execution = Execution(), components=None) -> AnalysisResult:
    """Motion class, period, largest Lyapunov exponent and largest Floquet multiplier of
    a batch of sweep points.

    For each point whose samples show a period `n` (or approach one), the period-`n`
    orbit is found by Newton shooting from the point's final state
    ([`gearjax.periodic_orbit`][]); its largest multiplier gives `max_multiplier` and
    the exponent $\\log|\\mu_1| / (nT)$. The other points (and those whose orbit Newton
    does not find) get the exponent from `n_lyapunov` mesh periods of tangent
    integration ([`gearjax.lyapunov`][]). Then [`classify`][], and the points that
    contract but have not settled are resolved (`options.resolve`,
    [`gearjax._analysis.resolve_approach`][]): labelled with the periodic orbit they
    approach, found by shooting and checked, or integrated on until their samples
    repeat; `approached` says which.

    **Arguments:** `params` a batch `(B,)` of [`GearParams`][]; `samples` `(B, n_record,
    n_comp)`; `final_state` `(B, 34)`; `status` `(B,)`; `settings` the sweep's
    [`SolverSettings`][]; `execution` an [`Execution`][]: `chunk_size` lanes per
    compiled batch (default 256), `devices` the CPU devices to split each batch over
    (default 1); `components` the state entries (indices or names) the samples hold
    (default: all 34, or the sweep's default `"chart"` set when there are as many).

    **Returns:** an [`AnalysisResult`][] of `(B,)` arrays: `motion`, `motion_period`,
    `lyapunov`, `max_multiplier` (NaN where no orbit was found) and `bifurcation` (the
    critical multiplier's type, -1 where none), `approached`, `approach_distance`,
    `extended_periods` and `orbit_state`; it indexes like the dict earlier versions
    returned (`result["motion"]`).
    """
    check_option(execution, Execution, "execution", "analyse_points")
    check_analysis_options(options)
    batch_size, devices = execution._chunk(256), 1 if execution.devices is None else execution.devices
    samples = np.asarray(samples, dtype=float)
    final_state = np.asarray(final_state, dtype=float)
    status = np.asarray(status)
    if samples.ndim != 3:
        raise ValueError(f"samples must have shape (batch, n_record, n_comp), got {samples.shape}")
    components = sample_components(components, samples.shape[-1])
    periods = sample_periods(samples, status, options)
    plan = analysis_plan(samples, status, options, periods)
    B = len(samples)
    out = dict(lyapunov=np.full(B, np.nan), max_multiplier=np.full(B, np.nan), bifurcation=np.full(B, -1, np.int8),
               orbit_state=np.full((B, 34), np.nan))
    kw = dict(settings=settings, options=options, batch_size=batch_size, n_devices=devices)
    tasks = analysis_tasks(plan, params.omega, settings, batch_size)
    for kind, pts in tasks:
        for k, v in run_task(kind, pts, params, final_state, plan, **kw).items():
            out[k][pts] = v
    rest = fallback_points(plan, out["lyapunov"])
    for i in range(0, len(rest), batch_size):
        pts = rest[i : i + batch_size]
        out["lyapunov"][pts] = run_task("lyapunov", pts, params, final_state, plan, **kw)["lyapunov"]
    motion, period = finish_classes(samples, status, plan, out["lyapunov"], options, periods)
    out = resolve_approach(params, samples, final_state, status, motion, period, out, plan, components=components,
                           settings=settings, options=options, batch_size=batch_size, n_devices=devices)  # fmt: skip
    return AnalysisResult(**out, done=np.ones(B, bool), names=tuple(MOTION_NAMES),
                          options=options_dict(options, batch_size), status=status, settings=settings)
