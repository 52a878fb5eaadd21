"""The one shooting solver for periodic orbits: a root of $P^n(y) - y$."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

if TYPE_CHECKING:
    import optimistix as optx


class ShootingSolution(eqx.Module):
    """What [`Shooting.solve`][] returns.

    - `value`: the state on the orbit (the last iterate where `ok` is False);
      differentiable in the map's `args` by the implicit function theorem.
    - `monodromy`: $\\partial P^n/\\partial y$ at `value`, or None when not asked for.
    - `ok`: the root finder succeeded, the residual is within the acceptance test and
      (with the monodromy) the matrix is finite.
    - `residual`: $\\max|P^n(y) - y|$ at `value`.
    - `num_steps`: the root finder's iterations.
    """

    value: Float[Array, " n"]
    monodromy: Float[Array, "n n"] | None
    ok: Bool[Array, ""]
    residual: Float[Array, ""]
    num_steps: Int[Array, ""]


def _as_float(v):
    """NumPy scalars as Python floats (static fields must not hold arrays); others as given,
    for `__check_init__` to judge."""
    return float(v) if isinstance(v, np.integer | np.floating) else v


def _as_int(v):
    return int(v) if isinstance(v, np.integer) else v


@functools.cache
def _lu_one_at_a_time():
    """A `lineax` LU solver whose factorisations and solves, under `jax.vmap`, run one
    matrix at a time ([`one_at_a_time`][]). Made when first asked for: lineax is
    imported only where a solve is traced."""
    import jax.scipy.linalg as jsl
    import lineax as lx
    from jax.flatten_util import ravel_pytree

    from ._batched_map import one_at_a_time

    factor = one_at_a_time(lambda m: (m, *jsl.lu_factor(m)))
    solve = one_at_a_time(lambda lu, piv, b: jsl.lu_solve((lu, piv), b))

    class LUOneAtATime(lx.AbstractLinearSolver):
        """LU (`jax.scipy.linalg.lu_factor`) for square nonsingular matrices; the state
        keeps the matrix, for the transpose."""

        def init(self, operator, options):
            if operator.in_size() != operator.out_size():
                raise ValueError("LUOneAtATime may only be used for linear solves with square matrices")
            return factor(operator.as_matrix())

        def compute(self, state, vector, options):
            _, lu, piv = state
            b, unravel = ravel_pytree(vector)
            return unravel(solve(lu, piv, b)), lx.RESULTS.successful, {}

        def transpose(self, state, options):
            return factor(state[0].T), {}

        def conj(self, state, options):
            return factor(state[0].conj()), {}

        def assume_full_rank(self):
            return True

    return LUOneAtATime()


def _moved_into_shooting() -> dict:
    """The loose Newton keywords of 0.1 (`rtol`, `atol`, `max_steps`), now fields of
    `shooting=Shooting(...)`: for `gearjax._compat.renamed`."""
    from .._compat import Into

    return {k: Into("shooting", k, Shooting) for k in ("rtol", "atol", "max_steps")}


def check_shooting(shooting) -> Shooting:
    """`shooting`, or the default [`Shooting`][] for None; a `TypeError` for anything else."""
    if shooting is None:
        return Shooting()
    if not isinstance(shooting, Shooting):
        raise TypeError(f"shooting must be a gearjax.Shooting (Newton's options), got {type(shooting).__name__}")
    return shooting


class Shooting(eqx.Module):
    """Shooting for a periodic orbit: the root of $P^n(y) - y$ by `optimistix`.

    Newton's method (the Jacobian of the map at every iterate by forward mode, the
    linear solve by `lineax`'s LU), or with `chord` the chord method (the Jacobian at
    the start only: cheap iterations from a start close to the orbit). The solution
    is differentiated by the implicit function theorem (`optimistix.ImplicitAdjoint`,
    LU), so the iterations are never unrolled. It is accepted where the root finder
    succeeded and $\\max|P^n(y) - y| \\le 10^3\\,\\mathrm{atol}\\,(1 + \\max|y|)$.

    **Arguments:**

    - `rtol`, `atol`: the root finder's termination, on the step and the residual.
    - `max_steps`: the most iterations.
    - `chord`: the chord method instead of Newton's.
    - `one_at_a_time`: under `jax.vmap`, factor each lane's Jacobian on its own
      (`gearjax._orbits.one_at_a_time`) rather than the batch in one LAPACK call:
      for programs that run on several CPU devices at once (the analysis of sweeps).
    """

    rtol: float = eqx.field(static=True, default=1e-10, converter=_as_float)
    atol: float = eqx.field(static=True, default=1e-11, converter=_as_float)
    max_steps: int = eqx.field(static=True, default=40, converter=_as_int)
    chord: bool = eqx.field(static=True, default=False)
    one_at_a_time: bool = eqx.field(static=True, default=False)

    def __check_init__(self):
        for name in ("rtol", "atol"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not v > 0:
                raise ValueError(f"Shooting.{name} must be a positive number, got {v!r}")
        n = self.max_steps
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"Shooting.max_steps must be an integer >= 1, got {n!r}")

    @property
    def root_finder(self) -> optx.AbstractRootFinder:
        """The `optimistix` root finder: `Newton` or `Chord`, with `lineax.LU`."""
        import lineax as lx
        import optimistix as optx

        solver = _lu_one_at_a_time() if self.one_at_a_time else lx.LU()
        return (optx.Chord if self.chord else optx.Newton)(rtol=self.rtol, atol=self.atol, linear_solver=solver)

    def solve(self, fn: Callable[[Array, Any], Array], y0: Float[Array, " n"], args: Any = None, *,
              monodromy: bool = True) -> ShootingSolution:  # fmt: skip
        """Solve $P^n(y) = y$ from `y0`, `fn(y, args)` being $P^n(y)$.

        **Arguments:**

        - `fn`: the period map, a pure JAX function of the state and `args`.
        - `y0`: the start (not differentiated).
        - `args`: what the map depends on (e.g. the parameters): the solution is
          differentiable in it.
        - `monodromy`: also the matrix $\\partial P^n/\\partial y$ at the solution.

        **Returns:** a [`ShootingSolution`][].
        """

        # optimistix and lineax are imported when a solve is traced: a process that
        # runs only exported programs (`cacheable`) does not load them.
        import lineax as lx
        import optimistix as optx

        def residual(y, args):
            return fn(y, args) - y

        sol = optx.root_find(residual, self.root_finder, jax.lax.stop_gradient(y0), args=args,
                             max_steps=self.max_steps, throw=False,
                             adjoint=optx.ImplicitAdjoint(linear_solver=lx.LU()))  # fmt: skip
        y = sol.value
        m = None
        if monodromy:
            # The map's value comes with its Jacobian (one forward pass, one copy of the
            # integration in the compiled program).
            def with_value(y):
                fy = fn(y, args)
                return fy, fy

            m, fy = jax.jacfwd(with_value, has_aux=True)(y)
        else:
            fy = fn(jax.lax.stop_gradient(y), jax.lax.stop_gradient(args))
        r = jnp.max(jnp.abs(jax.lax.stop_gradient(fy) - jax.lax.stop_gradient(y)))
        ok = (sol.result == optx.RESULTS.successful) & (r <= 1e3 * self.atol * (1.0 + jnp.max(jnp.abs(y))))
        if monodromy:
            ok = ok & jnp.all(jnp.isfinite(m))
        return ShootingSolution(value=y, monodromy=m, ok=ok, residual=r, num_steps=sol.stats["num_steps"])


MOVED_INTO_SHOOTING = _moved_into_shooting()
"""`rtol`, `atol`, `max_steps` -> `shooting`'s fields (the shims of the entry points that shoot)."""
