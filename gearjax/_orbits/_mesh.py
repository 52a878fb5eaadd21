"""[`mesh_measures`][]: a run's contact regime, dynamic factor, transmission error and
mesh-order spectrum, observed at every step of its recorded periods."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Float

from .._compat import renamed
from .._integrate import MeshMeasures, SolverSettings, StaticMap, poincare_batch, step_size
from .._model import GearParams, _mesh_force, _unchecked, default_state, waveform_coefficients
from ._cacheable import cacheable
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


def hermite_least(x, dx, h):
    """The least value of periodic samples `x` (spacing `h`, slopes `dx`) refined between
    them: the minimum of the cubic Hermite interpolant on the two steps beside the least
    sample (each step's interior extreme a root of its quadratic derivative). Its error
    is $O(h^4)$ with a constant about $1/384$ of the fourth derivative, where the
    parabola through three samples ([`gearjax._observe`][]'s extremes) has $O(h^2)$ at
    the sample spacing of a period's steps."""
    n = x.shape[0]
    k = jnp.argmin(x)

    def step(i, j):
        p0, p1, m0, m1 = x[i], x[j], h * dx[i], h * dx[j]

        def H(s):
            s2, s3 = s * s, s * s * s
            return (2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * m0 + (3 * s2 - 2 * s3) * p1 + (s3 - s2) * m1

        a = 6 * p0 + 3 * m0 - 6 * p1 + 3 * m1  # H'(s) = a s^2 + b s + c
        b = -6 * p0 - 4 * m0 + 6 * p1 - 2 * m1
        c = m0
        sq = jnp.sqrt(jnp.maximum(b * b - 4 * a * c, 0.0))
        q = -0.5 * (b + jnp.where(b >= 0, sq, -sq))  # the roots q / a and c / q, without cancellation
        r1 = jnp.where(a != 0, q / jnp.where(a != 0, a, 1.0), 0.0)
        r2 = jnp.where(q != 0, c / jnp.where(q != 0, q, 1.0), 0.0)
        vals = [H(jnp.clip(r, 0.0, 1.0)) for r in (r1, r2)]
        return jnp.minimum(jnp.minimum(vals[0], vals[1]), jnp.minimum(p0, p1))

    return jnp.minimum(step((k - 1) % n, k), step(k, (k + 1) % n))


@cacheable
@eqx.filter_jit
def least_deflections(p: GearParams, name: str, values, states, fn: StaticMap):
    """The least mesh deflection $\\min_\\tau \\lambda$ of each periodic orbit (the
    parameter `name` at `values` `(k,)`, the orbit's states at $\\tau = 0$ `(k, 34)`),
    over every RK4 step of `fn`'s period, refined between the steps ([`hermite_least`][],
    with $\\lambda'$ from the states): the test function of a grazing, which is where it
    reaches $B$ (contact lost on the drive flank) or $-B$ (the back flank touched)."""

    def one(value, y):
        q = _unchecked({**p.to_dict(), name: value})
        ys, s, c, lam, _ = fn.samples(q, y)
        wave = waveform_coefficients(q)
        dlam = jax.vmap(lambda y, s, c: _mesh_force(y, q, s, c, wave, fn.model)[1])(ys, s, c)
        return hermite_least(lam, dlam, step_size(q, fn.n))

    return jax.vmap(one)(values, states)
