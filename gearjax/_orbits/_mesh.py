"""[`mesh_measures`][]: a run's contact regime, dynamic factor, transmission error and
mesh-order spectrum, observed at every step of its recorded periods."""

from __future__ import annotations

import jax
import numpy as np
from jaxtyping import ArrayLike, Float

from .._compat import renamed
from .._integrate import MeshMeasures, SolverSettings, poincare_batch
from .._model import GearParams, default_state
from ._inputs import check_count, check_params, check_settings, check_y0, flat


@renamed("mesh_measures", n_periods="n_record")
def mesh_measures(
    params: GearParams,
    *,
    n_transient: int,
    n_record: int,
    y0: Float[ArrayLike, "*batch 34"] | None = None,
    settings: SolverSettings | None = None,
) -> MeshMeasures:
    """The measures of the mesh over `n_record` periods after `n_transient`, for every
    point of `params`: the contact regime, the dynamic factor $K_v$, the dynamic
    transmission error and the amplitudes at the mesh orders (a [`MeshMeasures`][]
    batched like `params`).

    The accumulators are updated after every RK4 step of the recorded periods, in the
    fused CPU kernel (generated from the model step followed by the observation, as the
    step itself is) or after each JAX step; nothing per step is stored. The steps are the
    sweep's (`settings.steps(omega)` per period), so the measures are those a sweep with
    these settings records.

    **Arguments:**

    - `params`: a [`GearParams`][], one point or a batch.
    - `n_transient`, `n_record`: mesh periods integrated before and while observing.
    - `y0`: the initial state(s), default ``docs/model.md``'s initial state.
    - `settings`: a [`SolverSettings`][] (`method="rk4"`).
    """
    check_params(params)
    n_transient = check_count("n_transient", n_transient, 0)
    n_record = check_count("n_record", n_record, 1)
    settings = check_settings(settings)
    dtype = settings.jnp_dtype
    p, shape = flat(params, dtype)
    y = default_state(p, dtype) if y0 is None else check_y0(y0, shape, dtype).reshape(-1, 34)
    _, _, status, acc = poincare_batch(p, y, n_transient, n_record, settings, (0,), observe=True)
    m = MeshMeasures.of_run(acc, status, n_record, np.asarray(p.omega), np.asarray(p.F_M), settings)
    return jax.tree.map(lambda a: a.reshape(shape + a.shape[1:]), m)
