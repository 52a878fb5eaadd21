"""The gear engineer's measures (`gearjax.mesh_measures`, `gearjax._observe`) against
closed forms, a dense trajectory, and each other (the fused kernel and the JAX step)."""

import math

import jax
import numpy as np
import pytest

import gearjax
from gearjax import _observe

TORSIONAL = gearjax.SolverSettings(model="torsional")
XI, F_M, F_E, B = 0.12, 0.1, 0.02, 1.0


def _linear(omega):
    """The torsional pair's steady state while the teeth stay in contact (K1 = 0, eps = 0):
    lam = B + F_M + A sin(omega tau - phi)."""
    return F_E * omega**2 / math.sqrt((1 - omega**2) ** 2 + (XI * omega) ** 2)


def _band():
    """The speeds where A > F_M (the linear solution would separate): the roots in
    u = omega^2 of (F_e^2 - F_M^2) u^2 + F_M^2 (2 - xi^2) u - F_M^2 = 0."""
    a, b, c = F_E**2 - F_M**2, F_M**2 * (2 - XI**2), -(F_M**2)
    d = math.sqrt(b * b - 4 * a * c)
    u = sorted(((-b + d) / (2 * a), (-b - d) / (2 * a)))
    return math.sqrt(u[0]), math.sqrt(u[1])


def _torsional(omega):
    return gearjax.GearParams(omega=np.asarray(omega, float), K1=0.0, eps=0.0, xi=XI, F_M=F_M, F_e=F_E, B=B)


def test_the_linear_torsional_pair_has_its_closed_form_measures():
    lo, hi = _band()
    omegas = np.array([0.3, 0.5, 0.7, 1.6, 2.2, 3.0])
    assert np.all((omegas < lo) | (omegas > hi))
    m = gearjax.mesh_measures(_torsional(omegas), n_transient=400, n_record=8, settings=TORSIONAL)
    A = np.array([_linear(w) for w in omegas])
    assert np.all(A < F_M)
    np.testing.assert_array_equal(m.regime, 0)  # no impact
    np.testing.assert_array_equal(m.separated_fraction, 0.0)
    np.testing.assert_allclose(m.dte_rms, A / math.sqrt(2), rtol=1e-6)
    np.testing.assert_allclose(m.dte_pp, 2 * A, rtol=1e-6)
    np.testing.assert_allclose(m.dte_mean, B + F_M, rtol=1e-9)
    np.testing.assert_allclose(m.dynamic_factor, 1 + A * np.sqrt(1 + XI**2 * omegas**2) / F_M, rtol=1e-6)
    np.testing.assert_allclose(m.mesh_force_rms, A * np.sqrt(1 + XI**2 * omegas**2) / math.sqrt(2), rtol=1e-6)
    # The response is one sinusoid: order 1 carries A, every other order nothing.
    one = gearjax.MESH_ORDERS.index(1.0)
    np.testing.assert_allclose(m.orders[:, one], A, rtol=1e-6)
    others = np.delete(np.asarray(m.orders), one, axis=1)
    assert np.all(others < 1e-8 * A[:, None])


def test_inside_the_band_the_teeth_separate():
    lo, hi = _band()
    assert lo < 1.0 < hi
    omegas = np.linspace(lo, hi, 7)[1:-1]
    m = gearjax.mesh_measures(_torsional(omegas), n_transient=400, n_record=8, settings=TORSIONAL)
    assert np.all(np.asarray(m.regime) >= 1), (omegas, m.regime)
    assert np.all(np.asarray(m.separated_fraction) > 0)
    assert list(m.regime_names) == [gearjax.CONTACT_REGIMES[r] for r in m.regime]


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_a_period_one_orbit_has_no_subharmonics_and_a_period_two_orbit_has_order_one_half():
    half = gearjax.MESH_ORDERS.index(0.5)
    integer = [i for i, q in enumerate(gearjax.MESH_ORDERS) if q == int(q)]
    fractional = [i for i, q in enumerate(gearjax.MESH_ORDERS) if q != int(q)]
    p1 = gearjax.GearParams(omega=2.4, eps=0.05)
    orb = gearjax.periodic_orbit(p1)
    assert bool(orb.converged)
    m = gearjax.mesh_measures(p1, n_transient=0, n_record=12, y0=orb.y0)
    top = float(np.max(np.asarray(m.orders)[integer]))
    assert top > 0.01
    assert float(np.max(np.asarray(m.orders)[fractional])) < 1e-8 * top

    p2 = gearjax.GearParams(omega=1.5, eps=0.05)
    orb2 = gearjax.periodic_orbit(p2, period=2, y0=gearjax.settle(p2, n_periods=400))
    assert bool(orb2.converged)
    m2 = gearjax.mesh_measures(p2, n_transient=0, n_record=12, y0=orb2.y0)
    assert float(m2.orders[half]) > 1e-3 * float(np.max(np.asarray(m2.orders)[integer]))


def test_the_separated_fraction_agrees_with_a_dense_trajectory():
    p = gearjax.GearParams(omega=1.5, eps=0.05)  # impacting: the teeth separate
    n_tr, n_rec = 100, 10
    s = gearjax.SolverSettings()
    m = gearjax.mesh_measures(p, n_transient=n_tr, n_record=n_rec, settings=s)
    n = int(s.steps(1.5))
    orbit = gearjax.simulate(p, n_periods=n_tr + n_rec, samples_per_period=n, settings=s)
    lam = np.asarray(gearjax.mesh_deflection(orbit.ys[-n * n_rec :], p))
    apart = np.abs(lam) < float(p.B)
    crossings = int(np.sum(apart[1:] != apart[:-1])) + 1
    assert 0 < float(m.separated_fraction) < 1
    assert abs(float(m.separated_fraction) - apart.mean()) <= crossings / (n * n_rec)
    # The orbit's own measures, at every step of the same steps: the run's, to rounding.
    mo = orbit.mesh_measures(n_rec)
    for f in ("separated_fraction", "dynamic_factor", "dte_rms", "dte_pp", "mesh_force_rms"):
        np.testing.assert_allclose(getattr(mo, f), getattr(m, f), rtol=1e-7, err_msg=f)


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_fused_and_jax_paths_agree_to_rounding():
    p = gearjax.GearParams(omega=np.linspace(0.5, 2.6, 16), eps=0.05)
    if gearjax.resolve_kernel(gearjax.SolverSettings(), p) != "fused":
        pytest.skip("no fused kernel here")
    a = gearjax.mesh_measures(p, n_transient=0, n_record=5)
    b = gearjax.mesh_measures(p, n_transient=0, n_record=5, settings=gearjax.SolverSettings(kernel="jax"))
    for f in ("regime", "dynamic_factor", "dte_rms", "dte_pp", "separated_fraction", "back_contact_fraction",
              "mesh_force_max", "mesh_force_rms", "orders", "force_orders"):  # fmt: skip
        np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=1e-11, atol=1e-14, err_msg=f)


def test_si_units_through_a_design():
    design = gearjax.GearDesign()
    p = design.params()
    m = gearjax.mesh_measures(p, n_transient=20, n_record=4)
    si = m.to_si(design)
    np.testing.assert_allclose(si["dte_rms_um"], float(m.dte_rms) * design.length_scale * 1e6, rtol=1e-12)
    np.testing.assert_allclose(si["mesh_force_max_N"], float(design.to_newton(float(m.mesh_force_max))))
    assert si["orders_um"].shape == (len(gearjax.MESH_ORDERS),)


def test_bad_input_is_refused_before_any_work():
    p = gearjax.GearParams()
    with pytest.raises(ValueError, match="n_record"):
        gearjax.mesh_measures(p, n_transient=10, n_record=0)
    with pytest.raises(ValueError, match="n_transient"):
        gearjax.mesh_measures(p, n_transient=-1, n_record=3)
    with pytest.raises(ValueError, match="rk4"):
        gearjax.mesh_measures(p, n_transient=1, n_record=3, settings=gearjax.SolverSettings(method="adaptive"))
    with pytest.raises(TypeError, match="GearParams"):
        gearjax.mesh_measures({"omega": 1.0}, n_transient=1, n_record=3)


def test_the_orders_and_their_windows():
    assert len(_observe.ORDERS) == 22 and gearjax.MESH_ORDERS[0] == 0.25 and gearjax.MESH_ORDERS[-1] == 8.0
    # One period recorded: only the harmonics have a window; the sub-harmonics are NaN.
    m = gearjax.mesh_measures(gearjax.GearParams(omega=2.4), n_transient=10, n_record=1)
    q = np.array(gearjax.MESH_ORDERS)
    assert np.all(np.isnan(np.asarray(m.orders)[q != np.round(q)]))
    assert np.all(np.isfinite(np.asarray(m.orders)[q == np.round(q)]))
    assert jax.tree.structure(m) == jax.tree.structure(m)  # a pytree (equinox module)


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_an_adaptive_orbit_measures_its_samples():
    """With `"adaptive"` settings `Orbit.mesh_measures` takes the orbit's samples: started
    on the linear torsional steady state, the closed forms hold there too."""
    omega = 0.5
    A = _linear(omega)
    phi = math.atan2(XI * omega, 1 - omega**2)
    y0 = np.zeros(34)
    y0[0], y0[17] = B + F_M - A * math.sin(phi), A * omega * math.cos(phi)
    s = gearjax.SolverSettings(method="adaptive", model="torsional")
    orbit = gearjax.simulate(_torsional(omega), n_periods=4, y0=y0, samples_per_period=256, settings=s)
    m = orbit.mesh_measures()
    assert int(m.regime) == 0
    np.testing.assert_allclose(float(m.dte_rms), A / math.sqrt(2), rtol=1e-6)
    np.testing.assert_allclose(float(m.dte_pp), 2 * A, rtol=1e-6)
    with pytest.raises(ValueError, match="n_record"):
        orbit.mesh_measures(5)
