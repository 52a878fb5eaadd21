"""Derivatives of a search's function of one point from its forward-mode Jacobian."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_derivatives import SymbolicZero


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
    of `jax.jvp` computes the Jacobian of `f` in the fields of `p` that carry a tangent
    (every field under `jax.grad` of `p`; only the moved ones where the others are
    constants) by forward mode, one pass vectorised over those fields, and applies it
    to the tangent: a linear map that JAX transposes for free, so `jax.grad` costs that
    forward pass, and `jax.jvp` and `jax.jacfwd` give the same derivatives as before.
    `y0` is a start: its tangent is ignored (the solution does not depend on it).
    Outputs that are not floating point get no tangent.
    """

    @jax.custom_jvp
    def g(p, y0):
        return f(p, y0)

    def g_jvp(primals, tangents):
        p, y0 = primals
        dp, _ = tangents
        leaves, tree = jax.tree.flatten(p)
        d_leaves = jax.tree.leaves(dp, is_leaf=lambda x: isinstance(x, SymbolicZero))
        active = [i for i, t in enumerate(d_leaves) if not isinstance(t, SymbolicZero)]

        def of_active(xs):
            full = list(leaves)
            for i, x in zip(active, xs):
                full[i] = x
            out = f(jax.tree.unflatten(tree, full), y0)
            return jax.tree.map(lambda a: a if _inexact(a) else jnp.zeros((), jnp.float32), out), out

        if not active:
            out = f(p, y0)
            return out, jax.tree.map(lambda a: np.zeros(np.shape(a), jax.dtypes.float0) if not _inexact(a)
                                     else jnp.zeros_like(a), out)  # fmt: skip
        jac, out = jax.jacfwd(of_active, has_aux=True)([leaves[i] for i in active])

        def apply(j, a):
            if not _inexact(a):
                return np.zeros(np.shape(a), jax.dtypes.float0)
            terms = [jnp.tensordot(jj, jnp.asarray(d_leaves[i], jj.dtype), axes=jnp.ndim(d_leaves[i]))
                     for jj, i in zip(j, active)]  # fmt: skip
            return sum(terms[1:], terms[0]).astype(a.dtype)

        # `jac` has the outputs' structure, each leaf a list (one entry per active field).
        jac_leaves = jax.tree.leaves(jac, is_leaf=lambda x: isinstance(x, list))
        out_leaves, out_tree = jax.tree.flatten(out)
        return out, jax.tree.unflatten(out_tree, [apply(j, a) for j, a in zip(jac_leaves, out_leaves)])

    g.defjvp(g_jvp, symbolic_zeros=True)
    return g
