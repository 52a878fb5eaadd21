"""Derivatives of a search's function of one point from its forward-mode Jacobian."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def _inexact(a) -> bool:
    return jnp.issubdtype(jnp.result_type(a), jnp.inexact)


def jacobian_jvp(f):
    """`f(p, y0)` (one parameter point, a Newton start) whose derivatives in `p` are
    taken through its forward-mode Jacobian.

    The functions of the searches (a Newton solve, the orbit's critical multiplier, the
    measures of the orbit) differentiate cheaply in forward mode: the solve implicitly
    (optimistix's `ImplicitAdjoint`), the multiplier by eigenvalue perturbation, each a
    few `jvp`s of one mesh period. Reverse mode through them would transpose all of
    that, a program several times larger that takes minutes to compile. Here the rule
    of `jax.jvp` computes the Jacobian of `f` in every field of `p` by forward mode (one
    pass, vectorised over the fields) and applies it to the tangent: a linear map that
    JAX transposes for free, so `jax.grad` costs the same forward pass and `jax.jvp`
    and `jax.jacfwd` work as before. `y0` is a start (not differentiated); outputs that
    are not floating point get no tangent.
    """

    @jax.custom_jvp
    def g(p, y0):
        return f(p, y0)

    @g.defjvp
    def g_jvp(primals, tangents):
        p, y0 = primals
        dp, _ = tangents

        def differentiable(p):
            out = f(p, y0)
            return jax.tree.map(lambda a: a if _inexact(a) else jnp.zeros((), jnp.float32), out), out

        jac, out = jax.jacfwd(differentiable, has_aux=True)(p)
        dp_leaves = jax.tree.leaves(dp)

        def apply(j, a):
            if not _inexact(a):
                return np.zeros(np.shape(a), jax.dtypes.float0)
            terms = [jnp.tensordot(jj, jnp.asarray(t, jj.dtype), axes=jnp.ndim(t))
                     for jj, t in zip(jax.tree.leaves(j), dp_leaves)]  # fmt: skip
            return sum(terms[1:], terms[0]).astype(a.dtype)

        # `jac` has the outputs' structure, each leaf a GearParams of d(leaf)/d(field).
        jac_leaves = jax.tree.leaves(jac, is_leaf=lambda x: type(x) is type(p))
        out_leaves, tree = jax.tree.flatten(out)
        return out, jax.tree.unflatten(tree, [apply(j, a) for j, a in zip(jac_leaves, out_leaves)])

    return g
