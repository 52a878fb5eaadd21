"""Parameter sweeps: grids and samples of points, chunking, vmap, devices.

Pure JAX and NumPy; storage and progress reach it as callbacks (see `gearjax._sweep._run`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, PartitionSpec

from .._compat import Into, renamed
from .._integrate import SolverSettings, check_state, poincare_batch, poincare_point
from .._model import N_STATE, PARAM_NAMES, SCALAR_NAMES, GearParams, default_state
from .._options import Points, check_option
from .._orbits._cacheable import exported
from .._results import Unpacks


class SweepPoints(Unpacks):
    """The points of a sweep, as [`make_points`][] makes them (unpacks as
    `values, shape = make_points(...)`).

    - `values`: one 1-D array per varied name, one value per point.
    - `shape`: the grid's shape (`(n_points,)` when not a grid).
    """

    values: dict
    shape: tuple = eqx.field(static=True)

    def _parts(self) -> tuple:
        return self.values, self.shape

    def describe(self) -> str:
        n = int(np.prod(self.shape))
        return f"{n} point(s) of {', '.join(self.values)}, shape {self.shape}"


@renamed("make_points", **{k: Into("points", k, Points) for k in ("mode", "n_samples", "seed")})
def make_points(vary: Mapping[str, object], points: Points = Points()) -> SweepPoints:
    """The parameter values of each point of a sweep.

    **Arguments:**

    - `vary`: parameter name to values. For `"grid"` and `"paired"`, a 1-D sequence of
      values; for `"sobol"` and `"lhs"`, a `(low, high)` pair.
    - `points`: a [`Points`][]: `mode` `"grid"` (all combinations, in C order; one name
      gives a 1-D sweep, two a 2-D map), `"paired"` (points given explicitly, equal
      lengths), `"sobol"` or `"lhs"` (space-filling samples from `scipy.stats.qmc`);
      `n_samples` and `seed` for the sampled modes.

    **Returns:** a [`SweepPoints`][] (unpacks as `values, shape`): one 1-D array per
    name, and the grid shape (`(n_points,)` when not a grid).
    """
    check_option(points, Points, "points")
    return SweepPoints(*_make_points(vary, points.mode, points.n_samples, points.seed))


def _make_points(vary: Mapping[str, object], mode: str = "grid", n_samples: int | None = None,
                 seed: int = 0) -> tuple[dict[str, np.ndarray], tuple[int, ...]]:
    """[`make_points`][] as a plain `(values, shape)` pair (`mode` and `n_samples` as a
    [`Points`][] has checked them)."""
    if not isinstance(vary, Mapping) or not vary:
        raise ValueError("vary must map at least one parameter name to values")
    for name in vary:
        if name not in SCALAR_NAMES:
            raise ValueError(f"unknown parameter name {name!r} in vary; known names are: {', '.join(SCALAR_NAMES)}")
    if mode in ("sobol", "lhs"):
        from scipy.stats import qmc

        bounds = {}
        for name, b in vary.items():
            b = np.asarray(b, dtype=float)
            if b.shape != (2,) or not np.all(np.isfinite(b)) or not b[0] < b[1]:
                raise ValueError(f"vary[{name!r}] must be finite bounds (low, high) with low < high, got {b.tolist()}")
            bounds[name] = b
        d = len(bounds)
        sampler = qmc.Sobol(d, scramble=True, seed=seed) if mode == "sobol" else qmc.LatinHypercube(d, seed=seed)
        u = sampler.random(int(n_samples))
        lo = np.array([b[0] for b in bounds.values()])
        hi = np.array([b[1] for b in bounds.values()])
        x = qmc.scale(u, lo, hi)
        return {n: x[:, i] for i, n in enumerate(bounds)}, (int(n_samples),)
    arrays = {}
    for name, v in vary.items():
        a = np.asarray(v, dtype=float)
        if a.ndim != 1 or a.size == 0:
            raise ValueError(f"vary[{name!r}] must be a non-empty 1-D sequence of values, got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"vary[{name!r}] holds NaN or infinite values")
        arrays[name] = a
    if mode == "paired":
        lengths = {n: len(a) for n, a in arrays.items()}
        if len(set(lengths.values())) != 1:
            raise ValueError(f"paired values must have equal lengths, got {lengths}")
        n = next(iter(lengths.values()))
        return arrays, (n,)
    shape = tuple(len(a) for a in arrays.values())
    mesh = np.meshgrid(*arrays.values(), indexing="ij")
    return {n: m.ravel() for n, m in zip(arrays, mesh)}, shape


def batch_params(base: GearParams, values: Mapping[str, np.ndarray]) -> GearParams:
    """`base` with the varied fields replaced by per-point values (checked)."""
    n = len(next(iter(values.values())))
    fields = {k: np.asarray(v) for k, v in base.to_dict().items()}
    for name in SCALAR_NAMES:
        if fields[name].ndim != 0:
            raise ValueError(f"the base parameters must be one point; {name!r} has shape {fields[name].shape}")
    fields.update({k: np.asarray(v, float) for k, v in values.items()})
    checked = GearParams(**fields)  # validates every point before any work
    return checked.broadcast((n,))


def initial_states(params: GearParams, y0, n_points: int) -> np.ndarray:
    """Initial states `(points, n_ic, 34)` from `y0`: None (docs/model.md's default),
    `(34,)`, `(n_ic, 34)` (the same for every point) or `(points, n_ic, 34)`."""
    if y0 is None:
        return np.asarray(default_state(params))[:, None, :]
    arr = check_state(y0)
    if arr.ndim == 1:
        arr = arr[None]
    if arr.ndim == 2:
        arr = np.broadcast_to(arr, (n_points,) + arr.shape)
    if arr.ndim != 3 or arr.shape[0] != n_points:
        raise ValueError(
            f"y0 must have shape (34,), (n_ic, 34) or ({n_points}, n_ic, 34), got {np.shape(y0)}"
        )
    return np.ascontiguousarray(arr)


def host_devices() -> list:
    """The devices a sweep spreads over: all of the default backend's."""
    return jax.devices()


@functools.lru_cache(maxsize=32)
def _chunk_function(n_transient, n_record, components, settings, n_devices, observe=False):
    def f(p, y0):
        return poincare_batch(p, y0, n_transient, n_record, settings, components, observe=observe)

    if n_devices > 1:
        mesh = Mesh(np.array(jax.devices()[:n_devices]), ("d",))
        f = jax.shard_map(f, mesh=mesh, in_specs=PartitionSpec("d"), out_specs=PartitionSpec("d"), check_vma=False)
        return jax.jit(f)
    # One device (a notebook, a worker): the program is exported, so that a new process
    # calls it without tracing the chunk's integration again (gearjax._orbits._cacheable).
    name = f"{__name__}.chunk:{n_transient}:{n_record}:{components}:{settings!r}:{observe}"
    return exported(jax.jit(f), name)


def chunk_indices(omega, settings: SolverSettings, chunk_size: int) -> list[np.ndarray]:
    """The points of each chunk: sorted by their step count, so that the points of one
    chunk take about the same number of steps (a chunk runs as long as its slowest
    point). Each chunk's indices are increasing. Deterministic, so `resume` finds the
    same chunks."""
    n_steps = np.asarray(settings.steps(np.asarray(omega, dtype=float)))
    order = np.argsort(-n_steps, kind="stable")
    return [np.sort(order[i : i + chunk_size]) for i in range(0, len(order), chunk_size)]


class ChunkTask(eqx.Module):
    """Everything one chunk needs, as NumPy arrays and static settings: what a remote
    worker (Dask) receives. `compute` runs it where it is called."""

    params: GearParams
    y0: np.ndarray
    n_transient: int = eqx.field(static=True)
    n_record: int = eqx.field(static=True)
    components: tuple | None = eqx.field(static=True)
    settings: SolverSettings = eqx.field(static=True)
    n_devices: int = eqx.field(static=True)
    observe: bool = eqx.field(static=True, default=False)

    def compute(self):
        """`(samples, final, status)`, and the mesh measures' accumulators `(rows,
        gearjax._observe.N_ROWS)` fourth when `observe`."""
        dtype = self.settings.jnp_dtype
        f = _chunk_function(self.n_transient, self.n_record, self.components, self.settings, self.n_devices,
                            self.observe)  # fmt: skip
        order = balanced_order(np.asarray(self.settings.steps(np.asarray(self.params.omega))), self.n_devices)
        p = jax.tree.map(lambda a: jnp.asarray(np.asarray(a)[order], dtype), self.params)
        out = f(p, jnp.asarray(self.y0[order], dtype))
        back = np.argsort(order)
        return tuple(np.asarray(a)[back] for a in out)


def balanced_order(n_steps: np.ndarray, n_devices: int) -> np.ndarray:
    """A permutation of a chunk's lanes: sorted by step count (most first) and dealt
    round-robin to the devices, so that each device's share takes about the same time
    and neighbouring lanes (one vector block of the fused kernel) take about the same
    number of steps. Each lane's result does not depend on its position."""
    ranked = np.argsort(-n_steps, kind="stable")
    return np.concatenate([ranked[d::n_devices] for d in range(n_devices)])


def chunk_tasks(params, y0s, *, n_transient, n_record, components, settings, chunk_size, n_devices, skip=(),
                observe=False):
    """`(index, points, task)` for every chunk not in `skip` (see [`chunk_indices`][]).

    Each chunk holds `chunk_size` points (the last is padded by repeating a point, so
    one compiled function serves all), flattened with the initial conditions into one
    batch that splits evenly over `n_devices`.
    """
    n_points, n_ic = y0s.shape[:2]
    per_chunk = chunk_size * n_ic
    pad_to = -(-per_chunk // n_devices) * n_devices
    host = jax.tree.map(np.asarray, params)
    for index, idx in enumerate(chunk_indices(host.omega, settings, chunk_size)):
        if index in skip:
            continue
        padded = np.concatenate([idx, np.full(chunk_size - len(idx), idx[-1])])
        flat_points = np.repeat(padded, n_ic)
        flat_ics = np.tile(np.arange(n_ic), chunk_size)
        extra = pad_to - per_chunk
        if extra:
            flat_points = np.concatenate([flat_points, np.full(extra, flat_points[-1])])
            flat_ics = np.concatenate([flat_ics, np.full(extra, flat_ics[-1])])
        task = ChunkTask(
            params=jax.tree.map(lambda a: a[flat_points], host), y0=y0s[flat_points, flat_ics],
            n_transient=n_transient, n_record=n_record, components=components, settings=settings,
            n_devices=n_devices, observe=observe,
        )  # fmt: skip
        yield index, idx, task


def unpack_chunk(out, k: int, n_ic: int, n_record: int):
    """The first `k` points of a chunk's output, shaped `(k, n_ic, ...)` (the
    accumulators too, when the chunk observed)."""
    samples, final, status = out[:3]
    res = (
        samples[: k * n_ic].reshape(k, n_ic, n_record, -1),
        final[: k * n_ic].reshape(k, n_ic, N_STATE),
        status[: k * n_ic].reshape(k, n_ic),
    )
    return res + tuple(a[: k * n_ic].reshape(k, n_ic, -1) for a in out[3:])


def run_chunks(params, y0s, *, n_transient, n_record, components, settings, chunk_size, n_devices,
               skip: Sequence[int] = (), on_chunk: Callable | None = None, observe: bool = False):
    """Integrate every chunk of points not in `skip` here; call `on_chunk` as each finishes.

    `params` is a batch of `points`, `y0s` has shape `(points, n_ic, 34)`.
    `on_chunk(index, points, samples, final, status)` gets the chunk's point indices and
    arrays of shape `(k, n_ic, n_record, n_comp)`, `(k, n_ic, 34)`, `(k, n_ic)`; with
    `observe`, also the accumulators of the mesh measures `(k, n_ic, rows)`.
    """
    n_ic = y0s.shape[1]
    for index, idx, task in chunk_tasks(params, y0s, n_transient=n_transient, n_record=n_record,
                                        components=components, settings=settings, chunk_size=chunk_size,
                                        n_devices=n_devices, skip=skip, observe=observe):  # fmt: skip
        result = unpack_chunk(task.compute(), len(idx), n_ic, n_record)
        if on_chunk is not None:
            on_chunk(index, idx, *result)


@functools.lru_cache(maxsize=8)
def _continuation_function(n_transient, n_record, components, settings, observe=False):
    def one_direction(ps, y0):
        def body(y, p):
            out = poincare_point(p, y, n_transient, n_record, settings, components, observe=observe)
            y_end, status = out[1], out[2]
            # A failed point restarts its neighbour from the default state.
            y_next = jnp.where(status == 0, y_end, default_state(p, y.dtype))
            return y_next, out

        return jax.lax.scan(body, y0, ps)[1]

    return eqx.filter_jit(jax.vmap(one_direction))


def run_continuation(params, y0, *, n_transient, n_record, components, settings, observe=False):
    """Sweep a 1-D grid upward and downward, each point starting from its neighbour's
    final state. **Returns** `(samples, final, status)` with a direction axis of
    length 2 (0: upward, 1: downward) after the point axis (and the accumulators of the
    mesh measures fourth, with `observe`)."""
    n = params.batch_shape[0]
    dtype = settings.jnp_dtype
    order = np.stack([np.arange(n), np.arange(n)[::-1]])
    p = jax.tree.map(lambda a: jnp.asarray(np.asarray(a)[order], dtype), params)
    y = jnp.asarray(np.stack([y0[0, 0], y0[-1, 0]]), dtype)
    f = _continuation_function(n_transient, n_record, components, settings, observe)
    back = np.argsort(order[1])
    return tuple(np.stack([a[0], a[1][back]], axis=1) for a in (np.asarray(x) for x in f(p, y)))


def check_components(components, extra=()) -> tuple[int, ...] | None:
    """The state indices to record (None: all 34): `"all"` or None, `"chart"` (the
    default, [`gearjax.CHART_COMPONENTS`][], with the state entries of `extra` that
    it lacks, e.g. the quantities a figure draws), or names and indices."""
    from .._model import CHART_COMPONENTS, STATE_LABELS, state_indices

    if components is None or (isinstance(components, str) and components == "all"):
        return None
    if isinstance(components, str) and components == "chart":
        components = list(CHART_COMPONENTS) + [q for q in extra if q in STATE_LABELS and q not in CHART_COMPONENTS]
    elif isinstance(components, str):
        raise ValueError(f"components must be 'chart', 'all' or a list of state names or indices, got {components!r}")
    out = state_indices(components)
    if not out:
        raise ValueError("components must not be empty")
    return tuple(out)


__all__ = ["make_points", "SweepPoints", "batch_params", "run_chunks", "run_continuation", "PARAM_NAMES"]


def still_settling(samples: np.ndarray, status: np.ndarray, rtol: float) -> np.ndarray:
    """Which rows of a chunk `(rows, n_record, n_comp)` are still settling: finished
    well, with no period in their samples, yet lag-n differences that shrink steadily
    ([`gearjax.sample_period`][]'s `settling`, the classes' "not settled")."""
    from .._analysis import ClassifyOptions, sample_period

    options = ClassifyOptions(rtol=rtol)
    out = np.zeros(len(samples), bool)
    for i, x in enumerate(samples):
        if status[i] == 0:
            n, settling = sample_period(x, options)
            out[i] = n == 0 and settling > 0
    return out


def settle_rows(params, samples, final, status, *, n_transient, n_record, components, settings, n_devices,
                max_transient: int, extend: int, lanes: int, acc=None):
    """Extend the transient of the rows of a chunk that are still settling.

    Rows `(rows,)` of a chunk (flattened points and initial conditions, `params` with
    `(rows,)` leaves): while some row is still settling ([`still_settling`][]) and can
    run `extend + n_record` more periods without its transient passing
    `max_transient`, those rows are integrated on from their final state, `extend`
    periods then `n_record` recorded ones, in batches of `lanes` (the chunk's compiled
    size). **Returns** `(samples, final, status, transient)`, the last the periods each
    row ran before its recorded ones (and the rows' accumulators of the mesh measures
    fifth, observed again with the new recorded periods, when `acc` is given).
    """
    samples, final, status = np.array(samples), np.array(final), np.array(status)
    acc = None if acc is None else np.array(acc)
    transient = np.full(len(status), n_transient, np.int32)
    rtol = 1e-6 if settings.dtype == "float64" else 1e-4
    host = jax.tree.map(np.asarray, params)
    while True:
        todo = np.flatnonzero(still_settling(samples, status, rtol) & (transient + n_record + extend <= max_transient))
        if not len(todo):
            break
        for i in range(0, len(todo), lanes):
            rows = todo[i : i + lanes]
            padded = np.concatenate([rows, np.full(lanes - len(rows), rows[-1])])
            task = ChunkTask(params=jax.tree.map(lambda a: a[padded], host), y0=final[padded], n_transient=extend,
                             n_record=n_record, components=components, settings=settings,
                             n_devices=n_devices, observe=acc is not None)  # fmt: skip
            out = task.compute()
            k = len(rows)
            samples[rows], final[rows], status[rows] = out[0][:k], out[1][:k], out[2][:k]
            if acc is not None:
                acc[rows] = out[3][:k]
            transient[rows] += n_record + extend
    if acc is not None:
        return samples, final, status, transient, acc
    return samples, final, status, transient
