"""The paper's equations as printed (`gearjax.PAPER_VARIANTS`): each switch against its
own formula, the energy balance they break or keep, and the kernel following them."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import gearjax
from gearjax import GearParams, PaperVariant, SolverSettings, simulate
from gearjax._design import mesh_stiffness_harmonics

CONSERVATIVE = dict(xi=0.0, Cb=0.0, Cbxy=0.0, F_M=0.0, F_e=0.0, K1=0.0, dynamic_phi=0.0)


def energetic_state():
    y0 = np.zeros(34)
    y0[0] = 2.5  # past the backlash: the pair separates and re-engages every cycle
    y0[2], y0[10] = 0.3, -0.2  # the gear centres off along y, where the sign matters
    y0[3], y0[12] = 0.2, -0.1
    y0[17 + 1] = 0.3
    return y0


def test_model_strings_and_the_typed_form():
    assert SolverSettings(model="paper").model == "paper"
    assert SolverSettings(model=PaperVariant()).model == "paper"
    assert SolverSettings(model="paper-sign").model == "full+paper-sign"
    assert SolverSettings(model="full+paper-harmonics+paper-sign").model == "full+paper-sign+paper-harmonics"
    assert PaperVariant(damping=False).model == "full+paper-sign+paper-harmonics"
    assert PaperVariant.of("torsional+paper-damping") == PaperVariant(False, True, False, reduction="torsional")
    for bad in ("paper-signs", "torsional+full", "", 3):
        with pytest.raises(ValueError, match="model"):
            SolverSettings(model=bad)


def _lam_P(y, p, tau, model):
    lam, dlam, P, s, c = gearjax._model.mesh_force(tau, jnp.asarray(y), p, model=model)
    return float(lam), float(dlam), float(P), float(s), float(c)


def test_each_switch_is_its_formula():
    rng = np.random.default_rng(3)
    y = rng.normal(0, 0.3, 34)
    y[0] = 1.4  # in contact
    p = GearParams(eps=0.02)
    tau = 0.7
    lam, dlam, P, s, c = _lam_P(y, p, tau, "full")
    # the sign: lam = (X1 - X2) s - (Y1 - Y2) c + X (Eq. 12), the rest unchanged
    lam_p, dlam_p, P_p, _, _ = _lam_P(y, p, tau, "paper-sign")
    assert_allclose(lam_p, (y[1] - y[9]) * s - (y[2] - y[10]) * c + y[0], rtol=1e-14)
    assert_allclose(dlam_p, (y[18] - y[26]) * s - (y[19] - y[27]) * c + y[17], rtol=1e-14)
    K = 1 + float(p.K1) * np.cos(float(p.omega) * tau)
    f = gearjax.backlash(lam_p, p.B, p.eps)
    assert_allclose(P_p, K * f + p.xi * dlam_p, rtol=1e-13)
    # the damping: P = K (f + xi f' lam'), f' by finite differences
    _, _, P_d, _, _ = _lam_P(y, p, tau, "paper-damping")
    h = 1e-6
    slope = (gearjax.backlash(lam + h, p.B, p.eps) - gearjax.backlash(lam - h, p.B, p.eps)) / (2 * h)
    assert_allclose(P_d, K * (gearjax.backlash(lam, p.B, p.eps) + p.xi * slope * dlam), rtol=1e-8)
    # ... which vanishes with the teeth apart (exact backlash)
    lam_apart = np.array([-0.5, 0.0, 0.9])
    assert_array_equal(np.asarray(gearjax.backlash_slope(lam_apart, 1.0, 0.0)), 0.0)
    assert_array_equal(np.asarray(gearjax.backlash_slope(np.array([-1.5, 1.2]), 1.0, 0.0)), 1.0)
    # the harmonics: K = 1 + K1 sum a_i cos(i theta + phi_i) of the parabolic stiffness at 1.672
    _, _, P_h, _, _ = _lam_P(y, p, tau, "paper-harmonics")
    _, a, ph = mesh_stiffness_harmonics(gearjax.PAPER_CONTACT_RATIO, 8)
    theta = float(p.omega) * tau
    K8 = 1 + float(p.K1) * np.sum(a * np.cos(np.arange(1.0, 9.0) * theta + ph))
    assert_allclose(P_h, K8 * gearjax.backlash(lam, p.B, p.eps) + p.xi * dlam, rtol=1e-13)


def test_the_written_out_harmonics_are_the_parabolic_stiffness():
    _, a, ph = mesh_stiffness_harmonics(gearjax.PAPER_CONTACT_RATIO, 8)
    assert_allclose(gearjax._model.PAPER_HARMONICS[0], a, rtol=0, atol=1e-15)
    assert_allclose(np.cos(gearjax._model.PAPER_HARMONICS[1]), np.cos(ph), rtol=0, atol=1e-14)


def test_harmonics_switch_equals_the_parameters_waveform():
    """Two paths to the same stiffness: the switch's constants against `GearParams`
    carrying the same 8 harmonics."""
    _, a, ph = mesh_stiffness_harmonics(gearjax.PAPER_CONTACT_RATIO, 8)
    p = GearParams(omega=1.7, eps=0.05)
    o1 = simulate(p, n_periods=20, model="paper-harmonics")
    o2 = simulate(p.replace(harmonics=a, harmonic_phases=ph), n_periods=20)
    assert_allclose(np.asarray(o1.poincare), np.asarray(o2.poincare), rtol=1e-10, atol=1e-12)


def test_switches_reduce_to_the_model_where_they_should():
    """Damping off: the damping switch is the model; K1 = 0: the harmonics switch is."""
    y0 = energetic_state()
    for model, changes in (("paper-damping", dict(xi=0.0)), ("paper-harmonics", dict(K1=0.0))):
        p = GearParams(eps=0.05, **changes)
        a = simulate(p, n_periods=5, y0=y0, model=model).ys
        b = simulate(p, n_periods=5, y0=y0).ys
        assert_array_equal(np.asarray(a), np.asarray(b))


def _energy_paper(ys, p):
    """MODEL.md's energy with the paper's mesh deflection in the potential."""
    ys = np.asarray(ys).copy()
    flipped = ys.copy()
    # V(lam_paper) = V(lam(X, X1, -(Y1 - Y2)...)): evaluate with the y-difference reversed
    flipped[:, 2], flipped[:, 10] = ys[:, 10], ys[:, 2]
    base = np.asarray(gearjax.energy(ys, p))
    lam = np.asarray(gearjax.mesh_deflection(ys, p))
    lam_p = np.asarray(gearjax.mesh_deflection(flipped, p))
    return base - np.asarray(gearjax.backlash_potential(lam, p.B, p.eps)) + np.asarray(
        gearjax.backlash_potential(lam_p, p.B, p.eps)
    )


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_the_printed_sign_breaks_the_energy_balance():
    """Damping, load and excitation off: MODEL.md's sign conserves the energy to the
    integrator's accuracy; the paper's multiplies it (by 4.4 over the first mesh period
    from this state, 270 over two: the circulatory mesh force of the printed pair feeds
    the lateral motion), whichever lam the potential takes."""
    p = GearParams(eps=0.05, **CONSERVATIVE)
    y0 = energetic_state()
    fine = SolverSettings(min_steps_per_period=1024)
    ours = simulate(p, n_periods=4, y0=y0, samples_per_period=16, settings=fine)
    E = np.asarray(gearjax.energy(ours.ys, p))
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-7
    theirs = simulate(p, n_periods=2, y0=y0, samples_per_period=16, settings=fine, model="paper-sign")
    for E in (np.asarray(gearjax.energy(theirs.ys, p)), _energy_paper(theirs.ys, p)):
        assert E[16] / E[0] > 2.0 and E[32] / E[16] > 2.0, E[::16] / E[0]
    # the other two switches keep the balance when what they change is off
    for model in ("paper-damping", "paper-harmonics"):
        o = simulate(p, n_periods=4, y0=y0, samples_per_period=16, settings=fine, model=model)
        E = np.asarray(gearjax.energy(o.ys, p))
        assert np.max(np.abs(E - E[0])) / E[0] < 1e-7


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_the_fused_kernel_and_derivatives_follow_the_switches():
    p = GearParams(omega=np.linspace(1.2, 2.8, 16), eps=0.05).broadcast((16,))
    y0 = gearjax.default_state(p)
    fused = SolverSettings(model="paper")
    assert gearjax.resolve_kernel(fused, p) == "fused"
    a = np.asarray(gearjax.poincare_batch(p, y0, 10, 2, fused)[0])
    b = np.asarray(gearjax.poincare_batch(p, y0, 10, 2, SolverSettings(model="paper", kernel="jax"))[0])
    ok = np.isfinite(b).all(axis=(1, 2))
    assert ok.sum() >= 8
    assert_allclose(a[ok], b[ok], rtol=1e-9, atol=1e-9 * np.abs(b[ok]).max())
    # forward derivative of the field under the switches, against central differences
    q = GearParams(eps=0.05)
    y = jnp.asarray(energetic_state()) * 0.5
    v = jnp.asarray(np.random.default_rng(0).normal(size=34))
    f = lambda y: gearjax.vector_field(0.3, y, q, model="paper")  # noqa: E731
    _, jv = jax.jvp(f, (y,), (v,))
    fd = (f(y + 1e-6 * v) - f(y - 1e-6 * v)) / 2e-6
    assert_allclose(np.asarray(jv), np.asarray(fd), rtol=1e-6, atol=1e-7)
