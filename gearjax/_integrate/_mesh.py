"""[`MeshMeasures`][]: what a gear engineer reads off a run (contact regime, dynamic
factor, dynamic transmission error, mesh-order spectrum), from the accumulators that
`gearjax._observe` updates after every step of the recorded periods."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from .. import _observe
from .._model import GearParams
from .._results import Result

CONTACT_REGIMES = ("no impact", "single-sided impact", "double-sided impact")
"""The contact regimes of Kahraman and Singh (J. Sound Vib. 142, 1990), by index:
the teeth stay in contact; they separate ($|\\lambda| < B$) in some recorded period but
never strike the back flank; they strike it ($\\lambda \\le -B$)."""

MESH_ORDERS = tuple(float(q) for q in _observe.ORDERS)
"""The mesh orders $k/m$ ($k = 1..8$, $m = 1..4$: the harmonics of the mesh frequency and
the sub-harmonics of period-$m$ motion) at which [`MeshMeasures`][]`.orders` is given,
increasing: 1/4, 1/3, 1/2, 2/3, 3/4, 1, 5/4, ..., 8."""


class MeshMeasures(Result):
    """Measures of the mesh over the recorded periods of a run, batched like its
    parameters (dimensionless, as the model page (``docs/model.md``): lengths in $b_c$, forces in $k_0 b_c$;
    [`MeshMeasures.to_si`][] converts them through a [`GearDesign`][]).

    **Fields:**

    - `regime`: the contact regime, an index into [`CONTACT_REGIMES`][] (`-1` where the
      run failed).
    - `separated_fraction`, `back_contact_fraction`: the fractions of the recorded time
      with the teeth apart ($|\\lambda| < B$) and in back-side contact ($\\lambda \\le -B$).
    - `dynamic_factor`: the largest dynamic mesh force over the static one,
      $K_v = \\max P / F_M$ (ISO 6336-1's and AGMA's $K_v$).
    - `mesh_force_max`, `mesh_force_mean`, `mesh_force_rms`: of $P$ (the RMS about the mean).
    - `dte_mean`, `dte_rms`, `dte_pp`: of the mesh deflection $\\lambda$, the dynamic
      transmission error along the line of action (RMS about the mean, peak to peak).
    - `lam_min`, `lam_max`: the extremes of $\\lambda$.
    - `orders`, `force_orders`: the amplitudes of $\\lambda$ and of $P$ at
      [`MESH_ORDERS`][] (last axis); an order $k/m$ is taken over the first
      $\\lfloor N/m \\rfloor m$ of the $N$ recorded periods (NaN when $N < m$).
    - `n_periods`: the recorded periods.
    """

    regime: Int[Array, "*batch"]
    separated_fraction: Float[Array, "*batch"]
    back_contact_fraction: Float[Array, "*batch"]
    dynamic_factor: Float[Array, "*batch"]
    mesh_force_max: Float[Array, "*batch"]
    mesh_force_mean: Float[Array, "*batch"]
    mesh_force_rms: Float[Array, "*batch"]
    dte_mean: Float[Array, "*batch"]
    dte_rms: Float[Array, "*batch"]
    dte_pp: Float[Array, "*batch"]
    lam_min: Float[Array, "*batch"]
    lam_max: Float[Array, "*batch"]
    orders: Float[Array, "*batch orders"]
    force_orders: Float[Array, "*batch orders"]
    n_periods: int = eqx.field(static=True)
    settings: object = eqx.field(static=True, default=None)

    @classmethod
    def from_accumulators(cls, acc, n_periods: int, n_steps, F_M, settings=None) -> MeshMeasures:
        """The measures of `gearjax._observe` accumulators `acc` (`(*batch, N_ROWS)`)
        after `n_periods` periods of `n_steps` steps each (`(*batch,)`)."""
        acc = np.asarray(acc, dtype=float)
        rows = np.moveaxis(acc, -1, 0)
        out = _observe.finish(rows, n_periods, np.asarray(n_steps, float), np.asarray(F_M, float))
        failed = ~np.all(np.isfinite(acc[..., : _observe.FOURIER]), axis=-1)
        out["regime"] = np.where(failed, -1, out["regime"]).astype(np.int8)
        return cls(**{k: out[k] for k in _FIELDS}, n_periods=int(n_periods), settings=settings)

    @classmethod
    def of_run(cls, acc, status, n_periods: int, omega, F_M, settings) -> MeshMeasures:
        """The measures of a run's accumulators `acc` (`(*batch, N_ROWS)`) whose points
        (`omega`, `F_M`, `status`, `(*batch,)`) took `settings.steps(omega)` steps per
        period for `n_periods` periods; a point that failed (status not 0) has NaN
        measures and regime -1."""
        acc = np.where((np.asarray(status) == 0)[..., None], np.asarray(acc, float), np.nan)
        n_steps = np.asarray(settings.steps(np.asarray(omega, float)))
        return cls.from_accumulators(acc, n_periods, n_steps, F_M, settings)

    @property
    def regime_names(self):
        """The contact regime of each point by name (`"failed"` where the run failed)."""
        names = np.array(CONTACT_REGIMES + ("failed",), dtype=object)
        return names[np.asarray(self.regime)]

    def to_si(self, design) -> dict[str, np.ndarray]:
        """The measures in SI units through a [`GearDesign`][] (the one whose `params()`
        the run used): transmission errors and the order amplitudes of $\\lambda$ in
        micrometres, forces in newtons; fractions, the dynamic factor and the regime as
        they are. **Returns** a dict keyed by name and unit (`"dte_rms_um"`,
        `"mesh_force_max_N"`, ...)."""

        def um(x):
            return np.asarray(design.to_mm(np.asarray(x))) * 1e3

        def newton(x):
            return np.asarray(design.to_newton(np.asarray(x)))

        return {
            "regime": np.asarray(self.regime),
            "separated_fraction": np.asarray(self.separated_fraction),
            "back_contact_fraction": np.asarray(self.back_contact_fraction),
            "dynamic_factor": np.asarray(self.dynamic_factor),
            "dte_mean_um": um(self.dte_mean),
            "dte_rms_um": um(self.dte_rms),
            "dte_pp_um": um(self.dte_pp),
            "orders_um": um(self.orders),
            "mesh_force_max_N": newton(self.mesh_force_max),
            "mesh_force_mean_N": newton(self.mesh_force_mean),
            "mesh_force_rms_N": newton(self.mesh_force_rms),
            "force_orders_N": newton(self.force_orders),
        }

    def describe(self, index=()) -> str:
        """One line on the point `index` of the batch."""
        r = int(np.asarray(self.regime)[index])
        name = "failed" if r < 0 else CONTACT_REGIMES[r]
        kv = float(np.asarray(self.dynamic_factor)[index])
        sep = float(np.asarray(self.separated_fraction)[index])
        back = float(np.asarray(self.back_contact_fraction)[index])
        rms = float(np.asarray(self.dte_rms)[index])
        return (f"{name}, K_v {kv:.3f}, DTE RMS {rms:.4g}, teeth apart {100 * sep:.1f} %, "
                f"back contact {100 * back:.1f} %")


_FIELDS = ("regime", "separated_fraction", "back_contact_fraction", "dynamic_factor", "mesh_force_max",
           "mesh_force_mean", "mesh_force_rms", "dte_mean", "dte_rms", "dte_pp", "lam_min", "lam_max", "orders",
           "force_orders")  # fmt: skip

#: The datasets a sweep writes, one per measure (`orders`: point x order).
SWEEP_DATASETS = ("contact_regime", "dynamic_factor", "separated_fraction", "back_contact_fraction",
                  "mesh_force_max", "mesh_force_rms", "dte_rms", "dte_pp", "orders")  # fmt: skip


def orbit_measures_of_samples(ys, ts, params: GearParams, samples_per_period: int, n_periods: int, settings):
    """[`MeshMeasures`][] of a dense trajectory (`ys` `(samples, 34)` at times `ts`, the
    last `n_periods` whole periods of `samples_per_period` samples): the same
    accumulators as a run's, updated at every sample instead of every step."""
    ys = jnp.asarray(ys)
    ts = jnp.asarray(ts)
    k = n_periods * samples_per_period
    ys, ts = ys[-(k + 1) :], ts[-(k + 1) :]
    p = jax.tree.map(lambda a: jnp.asarray(a, ys.dtype), params)
    theta = p.omega * ts
    sin, cos = jnp.sin(theta), jnp.cos(theta)
    dt = (ts[-1] - ts[0]) / k
    model = settings.model
    acc = _observe.observe_start(ys[0], sin[0], cos[0], p, dt, None, model)

    def period(acc, j):
        acc = _observe.set_period(acc, j, n_periods)
        idx = j * samples_per_period + 1 + jnp.arange(samples_per_period)

        def sample(acc, i):
            return _observe.observe(ys[i], sin[i], cos[i], acc, p, None, model), None

        return jax.lax.scan(sample, acc, idx)[0], None

    acc = jax.lax.scan(period, acc, jnp.arange(n_periods))[0]
    return MeshMeasures.from_accumulators(np.asarray(acc), n_periods, samples_per_period, np.asarray(p.F_M),
                                         settings)


#: What each sweep dataset holds: its `MeshMeasures` field and description.
SWEEP_FIELDS = {
    "contact_regime": ("regime", "contact regime: 0 no impact, 1 single-sided impact, 2 double-sided impact, "
                                 "-1 failed or not run"),
    "dynamic_factor": ("dynamic_factor", "dynamic factor K_v: largest dynamic mesh force P over F_M"),
    "separated_fraction": ("separated_fraction", "fraction of the recorded time with the teeth apart (|lam| < B)"),
    "back_contact_fraction": ("back_contact_fraction", "fraction of the recorded time in back-side contact "
                                                       "(lam <= -B)"),
    "mesh_force_max": ("mesh_force_max", "largest dynamic mesh force P = K f(lam) + xi lam' (units of k0 b_c)"),
    "mesh_force_rms": ("mesh_force_rms", "RMS of P about its mean (units of k0 b_c)"),
    "dte_rms": ("dte_rms", "RMS of the mesh deflection lam about its mean: the dynamic transmission error "
                           "(units of b_c)"),
    "dte_pp": ("dte_pp", "peak-to-peak mesh deflection lam (units of b_c)"),
    "orders": ("orders", "amplitude of lam at the mesh orders of the order scale (units of b_c)"),
}


def sweep_columns(acc, status, omega, F_M, n_record: int, settings) -> dict[str, np.ndarray]:
    """The sweep datasets of [`SWEEP_DATASETS`][] from accumulators `(*shape, N_ROWS)`
    of points with these `status`, `omega` and `F_M` (`shape`), `n_record` periods each
    ([`MeshMeasures.of_run`][])."""
    m = MeshMeasures.of_run(acc, status, n_record, omega, F_M, settings)
    out = {name: np.asarray(getattr(m, field)) for name, (field, _) in SWEEP_FIELDS.items()}
    out["contact_regime"] = out["contact_regime"].astype(np.int8)
    return out


def empty_columns(shape) -> dict[str, np.ndarray]:
    """The sweep datasets of points not run: NaN, and regime -1."""
    out = {name: np.full(tuple(shape) + ((len(MESH_ORDERS),) if name == "orders" else ()), np.nan)
           for name in SWEEP_DATASETS}  # fmt: skip
    out["contact_regime"] = np.full(tuple(shape), -1, np.int8)
    return out
