"""Derivatives of a search's function of one point from its forward-mode Jacobian."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_derivatives import SymbolicZero


def _inexact(a) -> bool:
    return jnp.issubdtype(jnp.result_type(a), jnp.inexact)


def active_fields(d_leaves) -> tuple[bool, ...]:
    """Which tangent leaves carry a tangent (are not symbolic zeros)."""
    return tuple(not isinstance(t, SymbolicZero) for t in d_leaves)


def value_and_jacobian(f, active: tuple[bool, ...]):
    """`f(p, y0)` and its Jacobian in the leaves of `p` marked `active`, by forward mode
    (one pass, vectorised over those leaves' elements; one `jvp` where they are a single
    number): `g(p, y0) -> (out, jac)`, `jac`
    with the outputs' structure, each leaf a list (one entry per active field, of
    shape `out_leaf.shape + field.shape`). Outputs that are not floating point get a
    zero Jacobian."""

    def g(p, y0):
        leaves, tree = jax.tree.flatten(p)
        idx = [i for i, a in enumerate(active) if a]

        def of_active(xs):
            full = list(leaves)
            for i, x in zip(idx, xs):
                full[i] = x
            out = f(jax.tree.unflatten(tree, full), y0)
            return jax.tree.map(lambda a: a if _inexact(a) else jnp.zeros((), jnp.float32), out), out

        xs = [leaves[i] for i in idx]
        if sum(np.size(x) for x in xs) == 1:
            # One column: a plain `jvp`, without `jacfwd`'s `vmap` of one lane, whose
            # batching of every loop inside doubles the trace (and the program).
            x = xs[0]
            _, col, out = jax.jvp(of_active, (xs,), ([jnp.ones_like(x)],), has_aux=True)
            jac = jax.tree.map(lambda c: [jnp.reshape(c, jnp.shape(c) + jnp.shape(x))], col)
            return out, jac
        jac, out = jax.jacfwd(of_active, has_aux=True)(xs)
        return out, jac

    return g


def apply_jacobian(out, jac, d_leaves, active, batch_ndim: int = 0):
    """The tangent of `out` along the tangent leaves `d_leaves`, from `jac` (as
    [`value_and_jacobian`][] gives it); with `batch_ndim` leading batch axes shared by
    the outputs, the Jacobian and the tangents (one Jacobian per point)."""
    d_active = [d for d, a in zip(d_leaves, active) if a]

    def contract(j, d):
        return jnp.tensordot(j, d, axes=jnp.ndim(d)) if jnp.ndim(d) else j * d

    for _ in range(batch_ndim):
        contract = jax.vmap(contract)

    def apply(j, a):
        if not _inexact(a):
            return np.zeros(np.shape(a), jax.dtypes.float0)
        terms = [contract(jj, jnp.asarray(d, jj.dtype)) for jj, d in zip(j, d_active)]
        return sum(terms[1:], terms[0]).astype(a.dtype)

    jac_leaves = jax.tree.leaves(jac, is_leaf=lambda x: isinstance(x, list))
    out_leaves, out_tree = jax.tree.flatten(out)
    return jax.tree.unflatten(out_tree, [apply(j, a) for j, a in zip(jac_leaves, out_leaves)])


def zero_tangent(out):
    return jax.tree.map(lambda a: np.zeros(np.shape(a), jax.dtypes.float0) if not _inexact(a)
                        else jnp.zeros_like(a), out)  # fmt: skip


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
        d_leaves = jax.tree.leaves(tangents[0], is_leaf=lambda x: isinstance(x, SymbolicZero))
        active = active_fields(d_leaves)
        if not any(active):
            out = f(p, y0)
            return out, zero_tangent(out)
        out, jac = value_and_jacobian(f, active)(p, y0)
        return out, apply_jacobian(out, jac, d_leaves, active)

    g.defjvp(g_jvp, symbolic_zeros=True)
    return g
