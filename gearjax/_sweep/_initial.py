"""Initial conditions of a sweep's points: the default state, and extra starts spread
across the backlash to find coexisting attractors."""

from __future__ import annotations

import numpy as np

from .._model import default_state


def initial_conditions(params, n_ic: int, seed: int = 0) -> np.ndarray | None:
    """`n_ic` initial states for every point of a sweep around `params`.

    **Arguments:**

    - `params`: the base `GearParams` (its default state is the first start).
    - `n_ic`: starts per point; the others displace the relative mesh displacement $X$
      uniformly within $\\pm 2$ (across the backlash) and its rate $X'$ within $\\pm 1$.
    - `seed`: the seed of the displacements.

    **Returns:** `None` when `n_ic == 1` (the sweep's default start), else an array of
    shape `(n_ic, 34)` whose first row is the default state.
    """
    if n_ic == 1:
        return None
    y0 = np.asarray(default_state(params))
    rng = np.random.default_rng(seed)
    ics = np.repeat(y0[None], n_ic, axis=0)
    ics[1:, 0] += rng.uniform(-2.0, 2.0, n_ic - 1)  # X across the backlash
    ics[1:, 17] += rng.uniform(-1.0, 1.0, n_ic - 1)  # X'
    return ics
