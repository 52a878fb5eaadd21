"""Where stable periodic orbits, continued across brackets of one parameter, stop
being stable: multisection on the batch function the analysis compiles."""

from __future__ import annotations

import numpy as np

from .._integrate import SolverSettings
from .._model import GearParams
from ._batch import orbits_of_batch
from ._multipliers import bifurcation_name
from ._shooting import Shooting


def continued_orbits(params: GearParams, name: str, values, y0, period, *, settings: SolverSettings,
                     shooting: Shooting, batch_size: int = 256, n_devices: int = 1):
    """Newton for the period-`period[i]` orbit at `name = values[i]` (the other fields
    `params`'), from `y0[i]`, in batches of `batch_size` lanes ([`orbits_of_batch`][]):
    **returns** `(y, converged, critical multiplier)`, one row per value."""
    values = np.asarray(values, float)
    base = {k: np.asarray(v) for k, v in params.to_dict().items()}
    fields = {k: np.broadcast_to(v, values.shape + v.shape) for k, v in base.items()}
    fields[name] = values
    batch = GearParams(**fields)
    which = np.arange(len(values))
    out = []
    for i in range(0, len(values), batch_size):
        w = which[i : i + batch_size]
        out.append(orbits_of_batch(batch, y0, period, w, settings, n_devices, shooting=shooting, pad=batch_size))
    y, ok, mu, _ = (np.concatenate(a) for a in zip(*out))
    return y, ok, mu


def locate_crossings(params: GearParams, name: str, brackets, *, settings: SolverSettings, tol: float = 1e-6,
                     batch_size: int = 256, n_devices: int = 1, newton_steps: int = 8):
    """Where each of several stable periodic orbits, continued across a bracket, stops
    being stable: $\\max|\\mu| = 1$, or the orbit is no longer found.

    `brackets` is a list of `(start, far, y0, period)`: a stable period-`period` orbit
    through (or near) `y0` at parameter value `start`, continued towards `far`. All are
    refined together by multisection: each round solves, in one batch of `batch_size`
    lanes, the Newton problem at equally spaced values inside every bracket (each
    started from the orbit at its stable end) and keeps the cell where the margin
    $1 - \\max|\\mu|$ changes sign, until the cells are below `tol`. A round shrinks each
    bracket by a factor of about `batch_size / len(brackets)`, so a grid cell of 1e-3
    reaches 1e-6 in two or three rounds, on the function the analysis has compiled.

    **Returns:** a list of `(value, resolution, kind, multiplier)`: `kind` names the
    crossing (`gearjax.BIFURCATION_NAMES`), or is `"orbit lost"` when the continued
    orbit is not found beyond a stable one, or `"attractor change"` when it stays
    stable up to `far` (the sweep jumped to a coexisting attractor).
    """
    if not brackets:
        return []
    n = len(brackets)
    shooting = Shooting(max_steps=newton_steps)

    def solve(values, owners):
        """Newton at `values`; lane i continues the orbit of bracket `owners[i]`."""
        y0 = np.stack([brackets[o][2] for o in owners])
        per = np.array([brackets[o][3] for o in owners])
        _, ok, mu = continued_orbits(params, name, values, y0, per, settings=settings, shooting=shooting,
                                     batch_size=batch_size, n_devices=n_devices)  # fmt: skip
        return ok, mu

    # The far ends first: a continued orbit still stable there is no crossing.
    ok, mu = solve([b[1] for b in brackets], range(n))
    lo = np.array([b[0] for b in brackets], float)  # the stable side
    hi = np.array([b[1] for b in brackets], float)  # the unstable (or lost) side
    stable_far = ok & (np.abs(mu) < 1)
    mu_in = np.full(n, np.nan, complex)
    mu_out = np.where(ok, mu, np.nan)
    lost = ~ok
    active = ~stable_far
    while np.any(active & (np.abs(hi - lo) > tol)):
        act = np.flatnonzero(active & (np.abs(hi - lo) > tol))
        k = max(batch_size // len(act), 1)
        frac = np.arange(1, k + 1) / (k + 1)
        values = (lo[act, None] + (hi - lo)[act, None] * frac[None]).ravel()
        owners = np.repeat(act, k)
        ok, mu = solve(values, owners)
        good = (ok & (np.abs(mu) < 1)).reshape(len(act), k)
        ok, mu, values = ok.reshape(len(act), k), mu.reshape(len(act), k), values.reshape(len(act), k)
        for j, b in enumerate(act):
            # The last stable value seen from the stable side, the first one beyond it.
            first_bad = int(np.argmax(~good[j])) if (~good[j]).any() else k
            if first_bad > 0:
                lo[b], mu_in[b] = values[j, first_bad - 1], mu[j, first_bad - 1]
            if first_bad < k:
                hi[b] = values[j, first_bad]
                mu_out[b] = mu[j, first_bad] if ok[j, first_bad] else np.nan
                lost[b] = not ok[j, first_bad]
    results = []
    for b in range(n):
        start, far = brackets[b][0], brackets[b][1]
        if stable_far[b]:
            results.append((0.5 * (start + far), 0.5 * abs(far - start), "attractor change", complex("nan")))
            continue
        value, res = 0.5 * (lo[b] + hi[b]), 0.5 * abs(hi[b] - lo[b])
        if lost[b] and not (np.isfinite(mu_in[b]) and abs(abs(mu_in[b]) - 1) < 1e-2):
            results.append((value, res, "orbit lost", complex(mu_in[b])))
            continue
        mu_c = mu_out[b] if np.isfinite(mu_out[b]) else mu_in[b]
        results.append((value, res, bifurcation_name(mu_c), complex(mu_c)))
    return results
