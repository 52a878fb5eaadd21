"""The linearised system's natural frequencies at the mean mesh stiffness
([`natural_frequencies`][]): the modes of the Campbell diagram."""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._integrate import SolverSettings
from .._model import N_DOF, N_STATE, GearParams, default_state, held_dofs, hold_state, mesh_deflection, vector_field
from .._results import Result


@functools.partial(jax.jit, static_argnums=1)
def _linearise(p: GearParams, model: str):
    """The static equilibrium of `p` (Newton), whether it was found, the Jacobian of
    the vector field there and the mesh deflection, in one compiled program."""
    import optimistix as optx

    def field(y):
        return vector_field(0.0, y, p, model)

    def residual(y, _):  # the held DOFs pinned at zero, so that Newton's matrix is regular
        held = hold_state(y, model, axis=0)
        return hold_state(field(held), model, axis=0) + (y - held)

    y0 = jnp.asarray(default_state(p), jnp.float64)
    sol = optx.root_find(residual, optx.Newton(rtol=1e-13, atol=1e-13), y0, max_steps=64, throw=False)
    y = sol.value
    return y, sol.result == optx.RESULTS.successful, jax.jacfwd(field)(y), mesh_deflection(y, p, model)


class Modes(Result):
    """The natural frequencies of the gear pair linearised about its static equilibrium
    at the mean mesh stiffness ([`natural_frequencies`][]).

    - `omega`: each mode's natural frequency $|\\lambda|$, in units of $\\omega_n$ (the
      model's time scale: `omega = 1` is the mesh resonance of the torsional mode),
      ascending; `damping`: its damping ratio $-\\mathrm{Re}\\,\\lambda / |\\lambda|$;
      `eigenvalues`: $\\lambda$ (the one of each complex pair with $\\mathrm{Im} > 0$).
    - `overdamped`: the real eigenvalues (modes damped past oscillation), not in `omega`.
    - `state`: the static equilibrium they are taken about, `(34,)`.
    - `settings`: the model.
    """

    omega: np.ndarray
    damping: np.ndarray
    eigenvalues: np.ndarray
    overdamped: np.ndarray
    state: np.ndarray
    settings: SolverSettings | None = eqx.field(static=True, default=None)

    def hz(self, design) -> np.ndarray:
        """The natural frequencies in Hz through a [`GearDesign`][] (its $\\omega_n$)."""
        return np.asarray(self.omega) * design.natural_frequency / (2 * np.pi)

    def crossings(self, design, orders=(1, 2, 3)) -> list[tuple[int, float, float, float]]:
        """Where the mesh orders meet the modes on a Campbell diagram: `(mode, order,
        input rpm, Hz)` for each mode and each order $k$, the speed at which $k$ times the
        mesh frequency ($z_1 n / 60$) equals the mode's frequency: $n = 60 f / (k z_1)$.
        Order 1 of the mode at `omega` is the design's `omega_to_rpm(omega)`."""
        out = []
        for i, f in enumerate(self.hz(design)):
            for k in orders:
                out.append((i, float(k), float(60 * f / (float(k) * design.z1)), float(f)))
        return out

    def describe(self) -> str:
        w = ", ".join(f"{x:.4g}" for x in np.asarray(self.omega))
        zeta = np.asarray(self.damping)
        return (f"{len(self.omega)} modes (model {self.model}) at omega = {w} (x omega_n); damping ratios "
                f"{zeta.min():.3g}-{zeta.max():.3g}; {len(self.overdamped)} overdamped")  # fmt: skip


def natural_frequencies(params: GearParams, settings: SolverSettings = SolverSettings()) -> Modes:
    """The natural frequencies of the pair linearised about its static equilibrium, at
    the mean mesh stiffness: the eigenvalues of $\\partial F / \\partial y$ with the
    stiffness variation and the transmission error off (`K1 = 0`, no harmonics,
    `F_e = 0`) and the backlash unsmoothed (`eps = 0`: in contact its slope is 1), at the
    equilibrium $F(y^*) = 0$ of the mean load `F_M` (Newton by `optimistix`, from the
    engaged state at rest). The DOFs `settings.model` removes are left out.

    These do not depend on the speed: a Campbell diagram
    ([`gearjax.plot.campbell_figure`][]) draws them against the mesh orders' lines.

    **Returns:** [`Modes`][]. Raises `ValueError` where the equilibrium is not engaged
    (`F_M <= 0`: no load holds the teeth in contact) or Newton does not find it.
    """
    if not isinstance(params, GearParams):
        raise TypeError(f"params must be a GearParams, got {type(params).__name__}")
    if params.batch_shape != ():
        raise ValueError(f"natural_frequencies takes one parameter point, got a batch of shape {params.batch_shape}")
    if not float(params.F_M) > 0:
        raise ValueError(f"natural_frequencies needs a mean load F_M > 0 to hold the teeth in contact, "
                         f"got F_M = {float(params.F_M)!r}")  # fmt: skip
    model = settings.model
    p = params.replace(K1=0.0, F_e=0.0, eps=0.0, harmonics=np.zeros_like(np.asarray(params.harmonics)))
    p = jax.tree.map(lambda a: jnp.asarray(a, jnp.float64), p)
    y, ok, A, lam = (np.asarray(a) for a in _linearise(p, model))
    if not bool(ok) or not np.all(np.isfinite(y)):
        raise ValueError("natural_frequencies: Newton did not find the static equilibrium")
    if not float(lam) > float(p.B):
        raise ValueError(f"natural_frequencies: the equilibrium is not engaged (lambda = {float(lam):.4g} <= B)")
    held = held_dofs(model)
    free = [i for i in range(N_STATE) if i % N_DOF not in held]
    ev = np.linalg.eigvals(A[np.ix_(free, free)])
    scale = max(np.max(np.abs(ev)), 1.0)
    osc = ev[ev.imag > 1e-9 * scale]
    real = np.sort(ev[np.abs(ev.imag) <= 1e-9 * scale].real)
    order = np.argsort(np.abs(osc))
    osc = osc[order]
    return Modes(omega=np.abs(osc), damping=-osc.real / np.abs(osc), eigenvalues=osc, overdamped=real, state=y,
                 settings=settings)  # fmt: skip
