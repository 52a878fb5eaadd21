"""Design optimisation: projected Adam on a measure of the settled orbit, with the
stability margin as a penalised constraint, over dimensionless or SI design fields."""

from __future__ import annotations

import functools
import math
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike

from .._compat import Into, renamed
from .._integrate import SolverSettings, StaticMap
from .._model import N_STATE, GearParams, _cast, _unchecked
from .._orbits import Shooting, cacheable, check_count, check_period, check_settings, settle
from .._results import Result, SavedByMethods
from ._design_space import _Space
from ._forward import jacobian_jvp
from ._margin import DEFAULT_SHOOTING, settled
from ._measures import _Measures, check_objective
from ._static import one_point, steps_per_period


def _record(q, y0, settings, *, n_transient=300, n_record=100, shown=12, samples=64) -> dict:
    """A simulated motion for the before/after comparison: its class (samples and the
    largest Lyapunov exponent, as the analysis), the RMS of the dynamic mesh force over
    the `n_record` recorded periods, and the last `shown` periods densely."""
    from .._analysis import analyse_points, point_labels
    from .._integrate import simulate
    from .._model import mesh_force

    orbit = simulate(q, n_periods=n_transient + n_record, y0=y0, samples_per_period=samples, settings=settings)
    ts, ys = np.asarray(orbit.ts), np.asarray(orbit.ys)
    tail = slice(len(ts) - n_record * samples, None)
    force = np.asarray(jax.vmap(lambda t, y: mesh_force(t, y, q)[2])(jnp.asarray(ts[tail]), jnp.asarray(ys[tail])))
    pc = np.asarray(orbit.poincare[-n_record:])
    # The analysis's class (gearjax analyse): a point still settling onto an orbit that
    # Newton finds stable counts as that orbit.
    a = analyse_points(q.broadcast((1,)), pc[None], ys[-1][None], np.array([int(orbit.status)]), settings=settings)
    keep = slice(len(ts) - shown * samples - 1, None)
    return {"ts": ts[keep], "ys": ys[keep], "poincare": pc,
            "motion": point_labels(a["motion"], a["motion_period"], a["max_multiplier"])[0],
            "lyapunov": float(a["lyapunov"][0]), "max_multiplier": float(a["max_multiplier"][0]),
            "mesh_force_rms": float(np.sqrt(np.mean((force - force.mean()) ** 2))),
            "X_range": float(np.ptp(ys[tail, 0]))}  # fmt: skip


class OptimizeResult(SavedByMethods, Result):
    """Designs found by [`optimize`][], best first.

    **Fields** (one row per start, sorted: feasible designs by objective, then the
    rest by constraint violation):

    - `names`: the parameters optimised; `units`: their units (`""`: dimensionless,
      e.g. `"N/m"` for a `GearDesign` field); `x`: `(starts, k)` their final values;
      `x0`: `(starts, k)` the starting values; `bounds`: `(k, 2)`.
    - `objective`, `margin`: `(starts,)` at `x` (smoothed model); `feasible`: margin at
      least `min_margin`.
    - `history`: `(steps + 1, starts, 2)`, the objective and the margin at every
      iteration.
    - `fields`, `values`: the `GearParams` fields the names move (the names themselves
      when dimensionless; `bearing_stiffness` moves `Kbxy`, `Kt1`, `Kt2`) and their
      values `(starts, len(fields))`.
    - `verified`: for the first `verify` designs, the motion class at `eps = 0` (the
      exact backlash) from an RK4 simulation of 300 + 100 mesh periods started on the
      smoothed orbit, e.g. `"period-1"` (`gearjax.motion_label`).
    - `before`, `after`: the base point's motion and the best design's, both at
      `eps = 0` (dicts: `motion`, `lyapunov`, `mesh_force_rms` and `X_range` of the
      100 recorded periods; `ts`, `ys` of the last 12 periods; `poincare`), or None.
    - `evaluations`: orbit solves (each with its gradient); `seconds`: wall time.
    - `base`: the base point; `design`: the base design when SI fields were optimised.
    """

    names: tuple[str, ...]
    objective_name: str
    x: np.ndarray
    x0: np.ndarray
    objective: np.ndarray
    margin: np.ndarray
    feasible: np.ndarray
    history: np.ndarray
    verified: tuple[str, ...]
    evaluations: int
    units: tuple[str, ...] = ()
    bounds: np.ndarray | None = None
    min_margin: float = 0.05
    fields: tuple[str, ...] = ()
    values: np.ndarray | None = None
    before: dict | None = None
    after: dict | None = None
    base: GearParams | None = None
    design: object = None
    settings: SolverSettings | None = None
    seconds: float = float("nan")

    def params(self, base: GearParams | None = None, i: int = 0) -> GearParams:
        """The `GearParams` of design `i` (default the best): `base` (default the
        optimisation's base point) with the fields the names move set to design `i`'s
        values."""
        base = self.base if base is None else base
        if self.values is None or not self.fields:
            return base.replace(**{k: float(v) for k, v in zip(self.names, self.x[i])})
        return base.replace(**{k: float(v) for k, v in zip(self.fields, self.values[i])})

    def describe(self, i: int = 0) -> str:
        """One line per optimised name of design `i`, with its start and units."""
        rows = [f"  {k} = {self.x[i, j]:.6g} {u}".rstrip() + f"  (start {self.x0[i, j]:.6g})"
                for j, (k, u) in enumerate(zip(self.names, self.units or [""] * len(self.names)))]  # fmt: skip
        return "\n".join(rows)

class _Loss(eqx.Module):
    fields: tuple[str, ...] = eqx.field(static=True)
    objective: str = eqx.field(static=True)
    min_margin: float = eqx.field(static=True)
    penalty: float = eqx.field(static=True)
    fn: StaticMap
    shooting: Shooting = DEFAULT_SHOOTING

    def __call__(self, v, p, y0):
        q = _unchecked({**p.to_dict(), **{k: v[i] for i, k in enumerate(self.fields)}})

        @jacobian_jvp  # the derivative in the moved fields, by forward mode
        def terms(q, y0):
            s = settled(q, y0, self.fn, self.shooting)
            m = _Measures(0.05)(q, s, self.fn)
            return getattr(m, self.objective), m.margin, s.y, s.converged

        obj, margin, y, ok = terms(q, y0)
        short = jax.nn.relu(self.min_margin - margin)
        return obj + self.penalty * short**2, (obj, margin, y, ok)


@cacheable
@eqx.filter_jit
def _loss_grad(loss, v, p, y0):
    """The loss's gradient in the moved fields `v` `(starts, fields)`, each start's in turn."""
    # One start after another (`lax.map`): `vmap` of the Newton loops would batch them to
    # a fixed point at trace time, for little gain on a CPU.
    vg = jax.value_and_grad(loss, has_aux=True)
    (_, (obj, margin, y, ok)), g = jax.lax.map(lambda a: vg(a[0], p, a[1]), (v, y0))
    ok = ok & jnp.all(jnp.isfinite(g), axis=-1)
    # A start whose Newton solve failed has no orbit: its measures are NaN (not the
    # values at the last Newton iterate) and it keeps its place and state.
    obj, margin = jnp.where(ok, obj, jnp.nan), jnp.where(ok, margin, jnp.nan)
    return jnp.where(ok[:, None], g, 0.0), obj, margin, jnp.where(ok[:, None], y, y0), ok


@functools.cache
def _adam():
    """Adam with its rate in its state: one optimiser object, so that its step compiles
    once whatever the rate."""
    import optax

    return optax.inject_hyperparams(optax.adam)(learning_rate=0.02)


@eqx.filter_jit
def _adam_step(opt, g, state, u, ok):
    updates, new_state = opt.update(g, state, u)
    u_new = jnp.clip(u + updates, 0.0, 1.0)
    return jnp.where(ok[:, None], u_new, u), new_state


class OptimizeOptions(eqx.Module):
    """How [`optimize`][] searches: the constraint, projected Adam's iterations, and
    what it checks at the end.

    - `min_margin`: the least stability margin accepted (default 0.05).
    - `n_iterations`: Adam's iterations (default 60); `learning_rate`: its step in
      units of the box (default 0.02); `penalty`: the weight of the margin's
      constraint (default 100).
    - `seed`: the random starts' seed.
    - `verify`: how many of the best designs to verify at `eps = 0` (default 3);
      `compare`: also simulate the base point and the best design at `eps = 0` for
      the before/after comparison (`OptimizeResult.before`, `.after`).
    """

    min_margin: float = 0.05
    n_iterations: int = 60
    learning_rate: float = 0.02
    penalty: float = 100.0
    seed: int = 0
    verify: int = 3
    compare: bool = True


_OPTIONS = {k: Into("options", k, OptimizeOptions)
            for k in ("min_margin", "learning_rate", "penalty", "seed", "verify", "compare")}


@renamed("optimize", steps=Into("options", "n_iterations", OptimizeOptions), **_OPTIONS)
def optimize(
    params: GearParams,
    names: tuple[str, ...],
    *,
    bounds: tuple[tuple[float, float], ...],
    design=None,
    objective: str = "mesh_force_rms",
    starts: int | ArrayLike = 8,
    period: int = 1,
    settings: SolverSettings | None = None,
    n_steps: int | None = None,
    options: OptimizeOptions | None = None,
) -> OptimizeResult:
    """Minimise a measure of the settled orbit over some parameters, keeping it stable.

    Projected Adam (`optax.adam`) on the box `bounds`, scaled to the unit cube, of
    `objective + penalty * max(0, min_margin - margin)^2`, the measures and their
    gradients from [`orbit_measures`][] (implicit orbit, eigenvector derivative of the
    margin); the starts advance in step, one after another within each iteration
    (`jax.lax.map`), each orbit continued from the previous iterate. A start whose
    orbit is lost keeps its last iterate. The best designs are then checked with the exact backlash (`eps = 0`).

    **Arguments:**

    - `params`: the base point (scalar leaves); `names`: the parameters varied, scalar
      fields of [`GearParams`][], or, with `design`, fields of [`GearDesign`][] in SI
      units (`"bearing_stiffness"` in N/m, `"torque"` in N m, `"xi"`, ...; the keys of
      `gearjax._design.DESIGN_UNITS`), or both; `bounds`: one `(low, high)` per name.
    - `design`: the `GearDesign` that `params` was made from (e.g. a preset's
      `design`). The `GearParams` fields that a design field moves (through
      [`GearDesign.params`][]) are taken from the design; every other field is
      `params`'s, so a preset's dimensionless overrides (its `omega`) stay.
    - `objective`: one of `gearjax.OBJECTIVES` (default `"mesh_force_rms"`).
    - `starts`: a number of starting points (the base point's values first, the rest
      uniformly random in the box, by `options.seed`) or an array `(starts, len(names))`.
    - `period`: the orbit's period.
    - `settings`, `n_steps`: the integration (one static step count, by default the
      sweep's rule at the lowest `omega` reached).
    - `options`: an [`OptimizeOptions`][]: the margin's constraint, Adam's iterations,
      learning rate and penalty, the seed, what is verified.

    **Returns:** an [`OptimizeResult`][].
    """

    from .._design import DESIGN_UNITS

    t_start = time.perf_counter()
    options = OptimizeOptions() if options is None else options
    if not isinstance(options, OptimizeOptions):
        raise TypeError(f"options must be an OptimizeOptions, got {type(options).__name__}")
    min_margin, steps, learning_rate = options.min_margin, options.n_iterations, options.learning_rate
    penalty, seed, verify, compare = options.penalty, options.seed, options.verify, options.compare
    one_point(params, "optimize")
    names = tuple(names)
    if not names or len(set(names)) != len(names):
        raise ValueError(f"names must be one or more different parameter names, got {names!r}")
    objective = check_objective(objective)
    try:
        box = np.array([[float(v) for v in b] for b in bounds], dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"bounds must be one (low, high) per name, got {bounds!r}") from None
    if box.shape != (len(names), 2) or not np.all(np.isfinite(box)) or not np.all(box[:, 0] < box[:, 1]):
        raise ValueError(f"bounds must be one (low, high) with low < high per name, got {bounds!r}")
    space = _Space(params, names, box, design)
    for i, (k, si) in enumerate(zip(names, space.si)):
        if not si:
            params.replace(**{k: box[i, 0]}), params.replace(**{k: box[i, 1]})
    for label, v in (("n_iterations", steps), ("verify", verify)):
        check_count(label, v, 0)
    if not (isinstance(min_margin, int | float) and math.isfinite(min_margin) and min_margin < 1):
        raise ValueError(f"min_margin must be a number below 1, got {min_margin!r}")
    settings = check_settings(settings)
    period = check_period(period)
    if isinstance(starts, int | np.integer) and not isinstance(starts, bool):
        if starts < 1:
            raise ValueError(f"starts must be at least 1, got {starts!r}")
        x0 = np.random.default_rng(seed).uniform(box[:, 0], box[:, 1], (int(starts), len(names)))
        here = []
        for k, si in zip(names, space.si):
            v = getattr(design, k) if si else getattr(params, k)
            here.append(float("nan") if v is None else float(v))
        x0[0] = np.where(np.isfinite(here), np.clip(here, box[:, 0], box[:, 1]), x0[0])
    else:
        x0 = np.asarray(starts, dtype=float)
        if x0.ndim != 2 or x0.shape[1] != len(names) or np.any(x0 < box[:, 0]) or np.any(x0 > box[:, 1]):
            raise ValueError(f"starts must be an array (starts, {len(names)}) inside the bounds")
    if n_steps is None and "omega" in space.fields:
        corners = np.array(np.meshgrid(*box, indexing="ij")).reshape(len(names), -1).T
        lowest = min(space.values(c)[space.fields.index("omega")] for c in corners)
        n_steps = int(settings.steps(lowest))
    n = steps_per_period(params, settings, n_steps)
    dtype = settings.jnp_dtype
    p = _cast(params, dtype)
    width = box[:, 1] - box[:, 0]
    u = jnp.asarray((x0 - box[:, 0]) / width, dtype)
    batch = params.replace(**{f: np.array([space.values(x)[j] for x in x0]) for j, f in enumerate(space.fields)})
    loss = _Loss(space.fields, objective, float(min_margin), float(penalty), StaticMap.of(settings, period, n))
    # The loss's program loads on the other core while the starts settle.
    _loss_grad.prefetch(loss, jnp.zeros((len(x0), len(space.fields)), dtype), p, jnp.zeros((len(x0), N_STATE), dtype))
    y = jnp.asarray(settle(batch, settings=settings), dtype)
    opt = _adam()
    state = opt.init(u)
    state.hyperparams["learning_rate"] = jnp.asarray(learning_rate, dtype)
    history = []
    evaluations = 0
    for it in range(steps + 1):
        xs = box[:, 0] + np.asarray(u) * width
        v = jnp.asarray(np.array([space.values(x) for x in xs]), dtype)
        g_v, obj, margin, y, ok = _loss_grad(loss, v, p, y)
        history.append(np.stack([np.asarray(obj), np.asarray(margin)], axis=-1))
        evaluations += len(x0)
        if it == steps:
            break
        jac = np.array([space.jacobian(x) for x in xs])  # (starts, fields, names)
        g_u = jnp.asarray(np.einsum("sf,sfk->sk", np.asarray(g_v), jac) * width, dtype)
        with jax.numpy_dtype_promotion("standard"):  # optax mixes its int32 step count with floats
            u, state = _adam_step(opt, g_u, state, u, ok)
    hist = np.array(history)
    x = box[:, 0] + np.asarray(u) * width
    obj, margin = hist[-1, :, 0], hist[-1, :, 1]
    feasible = np.isfinite(obj) & (margin >= min_margin)
    violation = np.where(np.isfinite(margin), np.maximum(min_margin - margin, 0.0), np.inf)
    order = np.lexsort((np.where(feasible, obj, violation), ~feasible))
    values = np.array([space.values(xi) for xi in x])
    verified, after = [], None
    for rank, i in enumerate(order[:max(verify, int(compare))]):
        rec = _record(space.point(x[i]).replace(eps=0.0), np.asarray(y[i]), settings)
        if rank < verify:
            verified.append(rec["motion"])
        if rank == 0 and compare:
            after = rec
    before = _record(params.replace(eps=0.0), None, settings) if compare else None
    units = tuple(DESIGN_UNITS[k] if si else "" for k, si in zip(names, space.si))
    return OptimizeResult(
        names=names, objective_name=objective, x=x[order], x0=x0[order], objective=obj[order], margin=margin[order],
        feasible=feasible[order], history=hist[:, order], verified=tuple(verified), evaluations=evaluations,
        units=units, bounds=box, min_margin=float(min_margin), fields=space.fields, values=values[order],
        before=before, after=after, base=params, design=design, settings=settings,
        seconds=time.perf_counter() - t_start,
    )  # fmt: skip
