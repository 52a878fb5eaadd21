"""Floquet multipliers: one ordering, the critical multiplier and its derivative, and
what its crossing of the unit circle means."""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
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


REAL_RTOL = 1e-7
"""The one real/complex threshold of multipliers: `mu` is real where
$|\\operatorname{Im}\\mu| \\le$ `REAL_RTOL` $|\\mu|$ (eigenvalues of a real matrix come
out of LAPACK with imaginary parts of rounding size where they are real)."""


def _xp(a):
    """NumPy for concrete NumPy/Python values (the host-side code of continuation and
    the searches), `jax.numpy` otherwise (traced or JAX arrays): one rule, two hosts."""
    return np if isinstance(a, np.ndarray | np.generic | complex | float | int) else jnp


def is_real(mu):
    """Where the multiplier(s) `mu` are real ([`REAL_RTOL`][])."""
    xp = _xp(mu)
    return xp.abs(xp.imag(mu)) <= REAL_RTOL * xp.abs(mu)


def bifurcation_type(mu: Complex[Array, "*batch"]) -> Int[Array, "*batch"]:
    """0 (fold) for a real positive multiplier, 1 (period doubling) for a real negative
    one, 2 (Neimark-Sacker) for a complex one ([`is_real`][])."""
    xp = _xp(mu)
    return xp.where(is_real(mu), xp.where(xp.real(mu) >= 0, 0, 1), 2).astype(xp.int32)


def bifurcation_name(mu: complex) -> str:
    """The entry of [`BIFURCATION_NAMES`][] for the multiplier `mu` (one, concrete)."""
    return BIFURCATION_NAMES[int(bifurcation_type(np.asarray(complex(mu))))]


def order(ev):
    """The one ordering of multipliers, in JAX or NumPy alike: largest modulus first
    (moduli equal to 12 significant digits, 5 in single precision, count as equal); of
    a complex pair, positive imaginary part first. **Returns** the indices."""
    xp = _xp(ev)
    mod = xp.abs(ev)
    digits = 12 if mod.dtype.itemsize >= 8 else 5
    scale = xp.maximum(xp.max(mod), xp.finfo(mod.dtype).tiny) if mod.size else 1.0
    return xp.lexsort((-xp.imag(ev), -xp.round(mod / scale, digits)))


def sort_multipliers(ev):
    """`ev` in the order of [`order`][] (JAX or NumPy arrays alike)."""
    return ev[order(ev)]


def sorted_eigenvalues(m: Float[Array, "n n"]) -> Complex[Array, " n"]:
    """Eigenvalues of a real square matrix, in the order of [`order`][]."""
    return sort_multipliers(jnp.linalg.eigvals(m))


def critical_eig(m: Float[Array, "n n"]):
    """The critical (first in order) eigenvalue `mu` of `m`, its right eigenvector `v`
    and the left one `z` ($m^T z = \\mu z$)."""
    ev, vr = jnp.linalg.eig(m)
    i = order(ev)[0]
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
