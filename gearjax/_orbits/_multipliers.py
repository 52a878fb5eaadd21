"""Floquet multipliers: one ordering, the critical multiplier and its derivative, and
what its crossing of the unit circle means."""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
from jaxtyping import Array, Complex, Float, Int

BIFURCATION_NAMES: tuple[str, ...] = ("fold", "period-doubling", "Neimark-Sacker")
"""What the critical (largest-modulus) multiplier means when it crosses the unit
circle, by [`PeriodicOrbit.bifurcation`][] code: a real multiplier through +1 is a fold
(saddle-node, or a pitchfork where a symmetry holds), through -1 a period doubling
(flip), a complex pair a Neimark-Sacker (torus) bifurcation."""

BIFURCATION_MEANING: tuple[str, ...] = (
    "a real multiplier at +1: a fold (saddle-node) or pitchfork, the orbit turns back or splits",
    "a real multiplier at -1: a period doubling (flip), a period-2n orbit is born",
    "a complex pair on the unit circle: a Neimark-Sacker (torus) bifurcation, quasi-periodic motion is born",
)
"""A sentence on each of [`BIFURCATION_NAMES`][], for descriptions."""


def bifurcation_type(mu: Complex[Array, "*batch"], rtol: float = 1e-7) -> Int[Array, "*batch"]:
    """0 (fold) for a real positive multiplier, 1 (period doubling) for a real negative
    one, 2 (Neimark-Sacker) for a complex one (`|Im mu| > rtol |mu|`)."""
    real = jnp.abs(mu.imag) <= rtol * jnp.abs(mu)
    return jnp.where(real, jnp.where(mu.real >= 0, 0, 1), 2).astype(jnp.int32)


def bifurcation_name(mu: complex) -> str:
    """The entry of [`BIFURCATION_NAMES`][] for the multiplier `mu` (one, concrete)."""
    mu = complex(mu)  # as bifurcation_type, in Python: no program compiled for one number
    real = abs(mu.imag) <= 1e-7 * abs(mu)
    return BIFURCATION_NAMES[(0 if mu.real >= 0 else 1) if real else 2]


def _order(ev):
    """The one ordering of multipliers: largest modulus first; of a complex pair,
    positive imaginary part first."""
    return jnp.lexsort((-ev.imag, -jnp.abs(ev)))


def sorted_eigenvalues(m: Float[Array, "n n"]) -> Complex[Array, " n"]:
    """Eigenvalues of a real square matrix, in the order of `_order`."""
    ev = jnp.linalg.eigvals(m)
    return ev[_order(ev)]


def critical_eig(m: Float[Array, "n n"]):
    """The critical (first in order) eigenvalue `mu` of `m`, its right eigenvector `v`
    and the left one `z` ($m^T z = \\mu z$)."""
    ev, vr = jnp.linalg.eig(m)
    i = _order(ev)[0]
    mu = ev[i]
    evl, vl = jnp.linalg.eig(m.T)
    j = jnp.argmin(jnp.abs(evl - mu))
    return mu, vr[:, i], vl[:, j]


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def critical_multiplier(fn: Callable, y, args):
    """`(|mu|, Re mu, Im mu)` of the critical multiplier of the monodromy matrix
    $M = \\partial_y$ `fn(y, args)` at `y` (`fn` the period map $P^n$, in the form
    [`Shooting.solve`][] takes).

    Differentiable (forward and reverse mode) in `y` and `args` by first-order eigenvalue
    perturbation, $d\\mu = z^T (dM)\\, v / z^T v$ with $M v = \\mu v$, $M^T z = \\mu z$,
    $dM$ the directional derivative of $M$ (nested forward mode of `fn`).
    """
    m = jax.jacfwd(lambda y: fn(y, args))(y)
    mu, _, _ = critical_eig(m)
    return jnp.abs(mu), mu.real, mu.imag


@critical_multiplier.defjvp
def _critical_multiplier_jvp(fn, primals, tangents):
    y, p = primals
    dy, dp = tangents
    m = jax.jacfwd(lambda y: fn(y, p))(y)
    mu, v, z = jax.lax.stop_gradient(critical_eig(m))

    def jac_times(p, y, u):  # (dP/dy) u
        return jax.jvp(lambda y: fn(y, p), (y,), (u,))[1]

    def dm_times(u):  # (dM) u: M u differentiated along (dp, dy)
        return jax.jvp(lambda p, y: jac_times(p, y, u), (p, y), (dp, dy))[1]

    dmv = jax.vmap(dm_times)(jnp.stack([v.real, v.imag]))
    dmu = jnp.sum(z * jax.lax.complex(dmv[0], dmv[1])) / jnp.sum(z * v)
    mod = jnp.abs(mu)
    dmod = jnp.real(jnp.conj(mu) * dmu) / mod
    return (mod, mu.real, mu.imag), (dmod, dmu.real, dmu.imag)
