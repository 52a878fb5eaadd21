"""Coexisting attractors of one parameter point, the fraction of initial conditions that
reach each, and basins of attraction on a slice of the state space
([`attractors`][], [`basins`][])."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Mapping

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._cache import cache_root, caches_off
from .._compat import renamed
from .._integrate import MeshMeasures, SolverSettings, poincare_batch, resolve_kernel
from .._model import CHART_COMPONENTS, N_STATE, STATE_LABELS, GearParams, default_state
from .._options import Execution, check_option
from .._orbits import check_count, check_params, check_settings, flat
from .._orbits._twoway import two_ways
from .._results import Result, SavedByMethods
from ._classify import MOTION_NAMES, NOT_SETTLED, PERIODIC, ClassifyOptions, _classify, motion_label
from ._points import EXECUTION_MOVED, analyse_points

#: The attractor label of initial conditions whose integration diverged or failed.
FAILED_LABEL = -1


class Attractors(SavedByMethods, Result):
    """The attractors that a set of initial conditions of one parameter point reaches.

    **Fields** (`k` attractors, in a canonical order: periodic ones by period, then by
    the largest X of their Poincare set; then the non-periodic ones):

    - `motion`, `period`: each attractor's class (an index into `gearjax.MOTION_NAMES`)
      and period in mesh periods (0 when not periodic), from the analysis of its
      representative trajectory ([`analyse_points`][]: Floquet multipliers of its orbit,
      or its largest Lyapunov exponent); `lyapunov`, `max_multiplier` the same analysis'.
    - `regime`: each attractor's contact regime (`gearjax.CONTACT_REGIMES`), from the
      representative's recorded periods; `dynamic_factor` its $K_v$.
    - `states`: `(k, 34)`, a state on each attractor (the representative's final state);
      `poincare`: `(k, n_record, n_comp)`, its Poincare set (the entries `components`).
    - `labels`: `(n,)`, the attractor of every initial condition (`-1`: its integration
      diverged or failed).
    - `fractions`, `errors`: `(k,)`, the fraction of the initial conditions on each and its
      binomial standard error $\\sqrt{f(1-f)/n}$; `failed_fraction` those labelled -1.
    - `ics`: `(n, 34)`, the initial conditions; `params`; `n_transient`, `n_record`;
      `components`; `tol`, `set_tol`: the matching tolerances.

    Two trajectories are on the same attractor when their Poincare sets match: for
    periodic ones (period `n` by the analysis' rule, [`sample_period`][]) the last `n`
    samples, in any cyclic order, agree within `tol` of each component's range over all
    trajectories (at least $10^{-3}(1 + |x|)$) (a trajectory still settling onto a period-`n` orbit within `10 tol`);
    for the others the *median Hausdorff distance* of their sets in the normalised
    `(X, dX)` plane, $\\max(\\mathrm{med}_a \\min_b |a-b|, \\mathrm{med}_b \\min_a |a-b|)$, is
    below `set_tol` times the larger of the sets' own spacings (the median distance from
    a point of a set to its nearest neighbour in it): samples of one attractor are as
    far from another trajectory's samples of it as from each other. Trajectories are
    compared in a canonical order (not the order given), so the labels do not depend on
    the order of the initial conditions or on how they are batched.
    """

    motion: np.ndarray
    period: np.ndarray
    regime: np.ndarray
    dynamic_factor: np.ndarray
    lyapunov: np.ndarray
    max_multiplier: np.ndarray
    states: np.ndarray
    poincare: np.ndarray
    labels: np.ndarray
    fractions: np.ndarray
    errors: np.ndarray
    failed_fraction: float
    ics: np.ndarray
    params: GearParams
    n_transient: int = eqx.field(static=True)
    n_record: int = eqx.field(static=True)
    components: tuple[int, ...] = eqx.field(static=True)
    tol: float = eqx.field(static=True, default=1e-3)
    set_tol: float = eqx.field(static=True, default=3.0)
    settings: SolverSettings | None = eqx.field(static=True, default=None)

    def __len__(self) -> int:
        return len(self.motion)

    def names(self) -> list[str]:
        """Each attractor's class as a label: `"period-2"`, `"chaotic"`, ..."""
        return [motion_label(int(m), int(n)) for m, n in zip(self.motion, self.period)]

    def describe(self) -> str:
        """A summary: each attractor's motion, contact regime and K_v, and the fraction
        of the initial conditions on it (with its standard error)."""
        from .._integrate import CONTACT_REGIMES

        n = len(self.labels)
        lines = [f"{len(self)} attractor(s) from {n} initial conditions:"]
        for i, name in enumerate(self.names()):
            reg = CONTACT_REGIMES[int(self.regime[i])] if self.regime[i] >= 0 else "?"
            lines.append(f"  {i}: {name}, {reg}, K_v {self.dynamic_factor[i]:.3f}: "
                         f"{self.fractions[i]:.4f} +- {self.errors[i]:.4f}")  # fmt: skip
        if self.failed_fraction:
            lines.append(f"  diverged or failed: {self.failed_fraction:.4f}")
        return "\n".join(lines)


def sample_ics(params: GearParams, n: int, bounds: Mapping[str, tuple[float, float]] | None, seed: int = 0):
    """`n` initial conditions (Sobol, scrambled with `seed`) within `bounds`, a mapping of
    state labels to intervals; the other entries at the default state."""
    base, bounds = _ics_bounds(params, bounds)
    names = list(bounds)
    idx = [STATE_LABELS.index(k) for k in names]
    m = max(0, (n - 1).bit_length())  # Sobol points come in powers of two: the first n of 2^m
    u = _sobol(len(names), m, seed)[:n]
    ics = np.tile(base, (n, 1))
    for j, (k, i) in enumerate(zip(names, idx)):
        lo, hi = (float(v) for v in bounds[k])
        ics[:, i] = lo + (hi - lo) * u[:, j]
    return ics


def _ics_bounds(params: GearParams, bounds):
    """The default state and the checked `bounds` of [`sample_ics`][] (by default X
    within 2 of its default and dX within 2 of 0)."""
    base = np.asarray(default_state(params), float)
    if not bounds:
        bounds = {"X": (float(base[0]) - 2.0, float(base[0]) + 2.0), "dX": (-2.0, 2.0)}
    for k in bounds:
        if k not in STATE_LABELS:
            raise ValueError(f"unknown state label {k!r} in bounds; known: {', '.join(STATE_LABELS)}")
        lo, hi = (float(v) for v in bounds[k])
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ValueError(f"bounds[{k!r}] must be finite (low, high) with low < high, got {bounds[k]!r}")
    return base, bounds


def _sobol(d: int, m: int, seed: int) -> np.ndarray:
    """The first $2^m$ points of scipy's scrambled Sobol sequence in $[0, 1)^d$
    (`scipy.stats.qmc.Sobol(d, scramble=True, seed=seed).random_base2(m)`), kept in
    `$GEARJAX_CACHE_DIR/sobol` (small files): importing `scipy.stats` takes a second,
    more than the first call of `attractors` on a warm cache does otherwise. Keyed by
    scipy's version; off with the other caches (`GEARJAX_NO_CACHE=1`)."""
    path = None
    if not caches_off() and isinstance(seed, int | np.integer):
        from importlib.metadata import version

        path = cache_root() / "sobol" / f"d{d}_m{m}_seed{int(seed)}_scipy{version('scipy')}.npy"
    if path is not None:
        try:
            u = np.load(path)
            if u.shape == (2**m, d):
                return u
        except (OSError, ValueError):
            pass
    from scipy.stats import qmc

    u = qmc.Sobol(d=d, scramble=True, seed=seed).random_base2(m)
    if path is not None:
        with contextlib.suppress(OSError):  # a folder we cannot write: computed again next time
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".{os.getpid()}.tmp.npy")
            np.save(tmp, u)
            os.replace(tmp, path)
    return u


def _canonical(orbit: np.ndarray) -> np.ndarray:
    """A periodic orbit's `n` Poincare points, rotated so that the one of largest X comes
    first: the same vector whatever the phase of its period."""
    k = int(np.argmax(orbit[:, 0]))
    return np.roll(orbit, -k, axis=0).ravel()


def _spacing(a: np.ndarray) -> float:
    """The median distance from each point of the set `a` to its nearest other point."""
    d = np.linalg.norm(a[:, None, :] - a[None, :, :], axis=-1)
    np.fill_diagonal(d, np.inf)
    return float(np.median(d.min(axis=1)))


def _set_distance(a: np.ndarray, b: np.ndarray) -> float:
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1)
    return float(max(np.median(d.min(axis=1)), np.median(d.min(axis=0))))


def canonical_order(motion, period, x_samples) -> list[int]:
    """The canonical order of attractors from their classes, periods and samples of X:
    periodic ones by period, then by their largest X; then the others by largest X."""
    keys = [(0 if motion[j] == PERIODIC else 1, int(period[j]) if motion[j] == PERIODIC else 0,
             -float(np.max(x_samples[j]))) for j in range(len(motion))]  # fmt: skip
    return sorted(range(len(motion)), key=lambda j: keys[j])


def point_attractors(samples, status, motion, period, regime, *, tol: float = 1e-3, set_tol: float = 3.0,
                     components=None, grouping=None) -> dict[str, np.ndarray]:
    """The attractors of one point of a sweep with several initial conditions, from its
    samples `(n_ic, n_record, n_comp)`, statuses, and the analysis' `motion`, `period`
    and the mesh measures' `regime` per initial condition `(n_ic,)`: `count`, and per
    attractor (padded to `n_ic` with NaN / -1) `fraction`, `motion`, `period`, `regime`,
    and per initial condition its `label` (as [`Attractors`][], canonical order).
    `grouping`: `(labels, representatives)` of [`label_trajectories`][], when already
    made (the analysis groups the starts before it analyses them)."""
    n = len(samples)
    if grouping is None:
        labels, reps, _, _ = label_trajectories(samples, status, tol=tol, set_tol=set_tol, components=components)
    else:
        labels, reps = grouping
    k = len(reps)
    reps = np.asarray(reps, int)
    out = {"count": np.int64(k), "fraction": np.full(n, np.nan), "motion": np.full(n, -1, np.int64),
           "period": np.full(n, -1, np.int64), "regime": np.full(n, -1, np.int64), "label": labels}  # fmt: skip
    if not k:
        return out
    x0 = [np.asarray(samples)[r, :, 0] for r in reps]
    order = canonical_order(np.asarray(motion)[reps], np.asarray(period)[reps], x0)
    new = np.empty(k, int)
    new[order] = np.arange(k)
    out["label"] = np.where(labels >= 0, new[np.maximum(labels, 0)], FAILED_LABEL)
    r = reps[order]
    out["fraction"][:k] = [np.mean(out["label"] == j) for j in range(k)]
    out["motion"][:k], out["period"][:k] = np.asarray(motion)[r], np.asarray(period)[r]
    out["regime"][:k] = -1 if regime is None else np.asarray(regime)[r]
    return out


def label_trajectories(samples, status, *, tol: float = 1e-3, set_tol: float = 3.0, components=None, periods=None):
    """The attractor of every trajectory from its Poincare samples `(n, n_record, n_comp)`
    (see [`Attractors`][] for the rule): `(labels, representatives, motion, period)`,
    labels `-1` for trajectories that failed, representatives one index per attractor.
    `periods`: their [`sample_period`][]s `(n, 2)`, when known."""
    x = np.asarray(samples, float)
    st = np.asarray(status)
    n = len(x)
    ok = (st == 0) & np.all(np.isfinite(x), axis=(1, 2))
    motion, period = _classify(x, None, st, ClassifyOptions(), periods)
    labels = np.full(n, FAILED_LABEL, np.int64)
    if not ok.any():
        return labels, [], motion, period
    # Each entry's range over all trajectories, at least 1e-3 of its size: one attractor
    # alone (a range at rounding level) must not split into copies.
    flat_x = x[ok].reshape(-1, x.shape[-1])
    scale = np.maximum(np.ptp(flat_x, axis=0), 1e-3 * (1.0 + np.median(np.abs(flat_x), axis=0)))
    z = x / scale
    comps = list(components) if components is not None else list(range(x.shape[-1]))
    planar = [comps.index(c) for c in (0, 17) if c in comps] or [0]
    clusters: list[tuple[str, int, int, np.ndarray]] = []  # (kind, period, representative, key)
    periodic = [i for i in range(n) if ok[i] and motion[i] == PERIODIC and period[i] > 0]
    settling = [i for i in range(n) if ok[i] and motion[i] == NOT_SETTLED and period[i] > 0]
    rest = [i for i in range(n) if ok[i] and i not in set(periodic) | set(settling)]
    keys = {i: _canonical(z[i, -int(period[i]):]) for i in periodic + settling}

    def canon_order(idx):
        return sorted(idx, key=lambda i: (int(period[i]), tuple(np.round(keys[i], 6))))

    for i in canon_order(periodic):
        for c, (kind, per, rep, key) in enumerate(clusters):
            if per == period[i] and np.max(np.abs(key - keys[i])) < tol:
                labels[i] = c
                break
        else:
            clusters.append(("periodic", int(period[i]), i, keys[i]))
            labels[i] = len(clusters) - 1
    # A trajectory still settling onto a period-n orbit that others reached is on it;
    # the others are compared as sets.
    for i in canon_order(settling):
        for c, (kind, per, rep, key) in enumerate(clusters):
            if per == period[i] and np.max(np.abs(key - keys[i])) < 10 * tol:
                labels[i] = c
                break
        else:
            rest.append(i)
    sets = {i: z[i][:, planar] for i in rest}
    spacing = {i: _spacing(sets[i]) for i in rest}
    for i in sorted(rest, key=lambda i: (float(np.mean(sets[i][:, 0])), float(np.mean(sets[i][:, -1])))):
        for c, (kind, per, rep, key) in enumerate(clusters):
            if kind == "set" and _set_distance(sets[i], key) < set_tol * max(spacing[i], spacing[rep]):
                labels[i] = c
                break
        else:
            clusters.append(("set", 0, i, sets[i]))
            labels[i] = len(clusters) - 1
    reps = [rep for _, _, rep, _ in clusters]
    return labels, reps, motion, period


def _few_points(settings: SolverSettings, k: int) -> dict:
    """`analyse_points`'s settings and batch size for the `k` representatives: padded to
    a power of two only, and, with `kernel="auto"`, fewer than one block of the fused
    kernel's lanes on the JAX step (the rule of `resolve_kernel` for tangents of a few
    points: the sweep's analysis pads its batches to 32 lanes, which for a few
    attractors would run 32 orbits and compile the fused tangent kernel)."""
    from .. import _kernel

    lanes = 1 << max(k - 1, 0).bit_length()
    if settings.kernel == "auto" and lanes < _kernel.W:
        settings = settings.replace(kernel="jax")
    return dict(settings=settings, execution=Execution(chunk_size=lanes))


@renamed("attractors", n_ics="n_starts", ics="y0", **EXECUTION_MOVED)
def attractors(
    params: GearParams,
    *,
    n_starts: int = 1000,
    y0=None,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    n_transient: int = 300,
    n_record: int = 64,
    settings: SolverSettings | None = None,
    seed: int = 0,
    tol: float = 1e-3,
    set_tol: float = 3.0,
    execution: Execution = Execution(),
) -> Attractors:
    """The distinct attractors that initial conditions of one parameter point reach, and
    the fraction of them on each.

    The initial conditions (given as `y0`, or `n_starts` Sobol points in `bounds`) run as
    one batch per `chunk_size` in the fused kernel ([`poincare_batch`][], `n_transient`
    periods, then `n_record` recorded with the mesh measures); each trajectory is
    labelled by matching Poincare sets ([`Attractors`][]), and one representative per
    attractor is analysed ([`analyse_points`][]) for its class and period.

    **Arguments:**

    - `params`: one parameter point (scalar leaves).
    - `n_starts`, `y0`: how many initial conditions to sample, or the states themselves
      `(n, 34)`.
    - `bounds`: where to sample: a mapping of state labels (`gearjax.STATE_LABELS`) to
      intervals, e.g. `{"X": (-2, 3), "dX": (-2, 2)}`; the other entries at the default
      state (default `X` within 2 of its default, `dX` in (-2, 2)).
    - `n_transient`, `n_record`: mesh periods discarded, then recorded.
    - `settings`: a [`SolverSettings`][] (`method="rk4"`); `seed`: the Sobol scrambling.
    - `tol`, `set_tol`: the matching tolerances ([`Attractors`][]).
    - `execution`: an [`Execution`][]: `chunk_size`, the initial conditions per batch
      (default 8,192), and `devices`, how many devices (host cores) the batches are
      dealt to (default all); the result depends on neither.

    **Returns:** [`Attractors`][].
    """
    chunk_size, devices = check_option(execution, Execution, "execution", "attractors")._chunk(8192), execution.devices
    check_params(params)
    if params.batch_shape != ():
        raise ValueError(f"attractors takes one parameter point (scalar leaves); params has batch shape "
                         f"{params.batch_shape}")  # fmt: skip
    n_transient = check_count("n_transient", n_transient, 0)
    n_record = check_count("n_record", n_record, 2)
    settings = check_settings(settings)
    for name, v in (("tol", tol), ("set_tol", set_tol)):
        if not (isinstance(v, int | float) and np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a positive number, got {v!r}")
    dtype = settings.jnp_dtype
    ics = y0
    if ics is None:
        n_ics = check_count("n_starts", n_starts, 1)
        _ics_bounds(params, bounds)  # bad bounds raise here, before any work
        # The points are drawn (a first run imports scipy's Sobol sequence) while the
        # observing kernel is made ready (a first run compiles it), on two threads.
        one, _ = flat(params.broadcast((1,)), dtype)
        _, ics = two_ways(lambda: resolve_kernel(settings, one, dtype, observe=True),
                          lambda: sample_ics(params, n_ics, bounds, seed))  # fmt: skip
    else:
        if bounds is not None:
            raise ValueError("give y0 or bounds, not both")
        ics = np.asarray(ics, float)
        if ics.ndim != 2 or ics.shape[1] != N_STATE or len(ics) == 0:
            raise ValueError(f"y0 must be an array of states (n, {N_STATE}), got shape {ics.shape}")
        if not np.all(np.isfinite(ics)):
            raise ValueError("y0 must be finite")
    chunk_size = check_count("chunk_size", chunk_size, 1)
    n = len(ics)
    all_devices = jax.devices()
    n_dev = len(all_devices) if devices is None else check_count("devices", devices, 1)
    if n_dev > len(all_devices):
        raise ValueError(f"devices must be at most {len(all_devices)}, got {devices!r}")
    comps = tuple(STATE_LABELS.index(c) for c in CHART_COMPONENTS)
    # Chunks dealt round-robin to the devices (host cores): each call is dispatched
    # asynchronously, so the devices work at once; every trajectory is independent of
    # the chunk and device it runs in.
    n_chunks = n_dev * -(-n // (n_dev * chunk_size))  # a multiple of the devices: each gets as many
    size = -(-n // n_chunks)
    pending = []
    for c, i in enumerate(range(0, n, size)):
        y = ics[i : i + size]
        m = len(y)
        pad = max(16, 1 << (m - 1).bit_length()) - m if m < size else 0  # few shapes to compile
        yy = np.concatenate([y, np.repeat(y[-1:], pad, axis=0)]) if pad else y
        p, _ = flat(params.broadcast((len(yy),)), dtype)
        dev = all_devices[c % n_dev]
        p, yy = jax.device_put((p, jnp.asarray(yy, dtype)), dev)
        pending.append((m, poincare_batch(p, yy, n_transient, n_record, settings, comps, observe=True)))
    parts = [[np.asarray(a)[:m] for a in out] for m, out in pending]
    samples, final, status, acc = (np.concatenate([q[j] for q in parts]) for j in range(4))
    labels, reps, _, _ = label_trajectories(samples, status, tol=tol, set_tol=set_tol, components=comps)
    k = len(reps)
    reps = np.asarray(reps, int)
    if k:
        rp, _ = flat(params.broadcast((k,)), dtype)
        ana = analyse_points(rp, samples[reps], final[reps], status[reps], **_few_points(settings, k))
        mesh = MeshMeasures.of_run(acc[reps], status[reps], n_record, np.full(k, float(params.omega)),
                                   np.full(k, float(params.F_M)), settings)  # fmt: skip
        motion, period = np.asarray(ana["motion"]), np.asarray(ana["motion_period"])
        lyap, mult = np.asarray(ana["lyapunov"]), np.asarray(ana["max_multiplier"])
        regime, kv = np.asarray(mesh.regime), np.asarray(mesh.dynamic_factor)
    else:
        motion = period = regime = np.zeros(0, int)
        lyap = mult = kv = np.zeros(0)
    order = canonical_order(motion, period, [samples[r, :, 0] for r in reps])
    new = np.empty(k, int)
    new[order] = np.arange(k)
    labels = np.where(labels >= 0, new[np.maximum(labels, 0)], FAILED_LABEL)
    reps = reps[order] if k else reps
    counts = np.array([np.sum(labels == j) for j in range(k)], float)
    frac = counts / n
    return Attractors(
        motion=motion[order], period=period[order], regime=regime[order].astype(np.int8), dynamic_factor=kv[order],
        lyapunov=lyap[order], max_multiplier=mult[order], states=final[reps] if k else np.zeros((0, N_STATE)),
        poincare=samples[reps] if k else np.zeros((0, n_record, len(comps))), labels=labels, fractions=frac,
        errors=np.sqrt(frac * (1 - frac) / n), failed_fraction=float(np.mean(labels == FAILED_LABEL)), ics=ics,
        params=params, n_transient=n_transient, n_record=n_record, components=comps, tol=float(tol),
        set_tol=float(set_tol), settings=settings,
    )  # fmt: skip


class Basins(SavedByMethods, Result):
    """The basins of attraction on a 2-D slice of the state space ([`basins`][]).

    - `image`: `(ny, nx)`, the attractor label of each initial condition (rows: the
      second axis); -1 where it diverged or failed.
    - `axes`: the two state labels; `x`, `y`: the grid's values along them;
      `state`: the other coordinates.
    - `attractors`: the [`Attractors`][] of all the grid's initial conditions.
    """

    image: np.ndarray
    axes: tuple[str, str] = eqx.field(static=True)
    x: np.ndarray
    y: np.ndarray
    state: np.ndarray
    attractors: Attractors



@renamed("basins", state="y0", **EXECUTION_MOVED)
def basins(
    params: GearParams,
    *,
    axes: tuple[str, str] = ("X", "dX"),
    bounds: tuple[tuple[float, float], tuple[float, float]],
    resolution: tuple[int, int] = (200, 200),
    y0=None,
    n_transient: int = 300,
    n_record: int = 64,
    settings: SolverSettings | None = None,
    tol: float = 1e-3,
    set_tol: float = 3.0,
    execution: Execution = Execution(),
) -> Basins:
    """The basin of attraction of each attractor on the slice of the state space spanned
    by `axes` (two state labels), over `bounds` at `resolution` `(nx, ny)` initial
    conditions, the other coordinates from `y0` (default the default state). The
    grid's initial conditions run as one batch ([`attractors`][], with its `execution`).

    **Returns:** [`Basins`][].
    """
    if len(axes) != 2 or axes[0] == axes[1] or any(a not in STATE_LABELS for a in axes):
        raise ValueError(f"axes must be two different state labels ({', '.join(STATE_LABELS[:3])}, ...), got {axes!r}")
    try:
        (x0, x1), (ya, yb) = ((float(a), float(b)) for a, b in bounds)
    except (TypeError, ValueError):
        raise ValueError(f"bounds must be ((x_lo, x_hi), (y_lo, y_hi)), got {bounds!r}") from None
    if not (x0 < x1 and ya < yb and np.all(np.isfinite([x0, x1, ya, yb]))):
        raise ValueError(f"bounds must be finite with low < high on both axes, got {bounds!r}")
    try:
        nx, ny = (int(r) for r in resolution)
    except (TypeError, ValueError):
        raise ValueError(f"resolution must be two integers (nx, ny), got {resolution!r}") from None
    if nx < 2 or ny < 2:
        raise ValueError(f"resolution must be at least (2, 2), got {resolution!r}")
    check_params(params)
    base = np.asarray(default_state(params), float) if y0 is None else np.asarray(y0, float)
    if base.shape != (N_STATE,) or not np.all(np.isfinite(base)):
        raise ValueError(f"y0 must be a finite state of shape ({N_STATE},), got shape {base.shape}")
    xs, ys = np.linspace(x0, x1, nx), np.linspace(ya, yb, ny)
    X, Y = np.meshgrid(xs, ys)
    ics = np.tile(base, (nx * ny, 1))
    ics[:, STATE_LABELS.index(axes[0])] = X.ravel()
    ics[:, STATE_LABELS.index(axes[1])] = Y.ravel()
    att = attractors(params, y0=ics, n_transient=n_transient, n_record=n_record, settings=settings, tol=tol,
                     set_tol=set_tol, execution=execution)  # fmt: skip
    return Basins(image=att.labels.reshape(ny, nx), axes=tuple(axes), x=xs, y=ys, state=base, attractors=att)


__all__ = ["Attractors", "Basins", "attractors", "basins", "canonical_order", "label_trajectories", "point_attractors",
           "sample_ics", "MOTION_NAMES"]
