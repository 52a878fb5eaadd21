"""The model's reductions (MODEL.md, "Reductions"; the paper's Table 2), and the one-way
coupling of the swing."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from reference_impl import random_state, rhs
from scipy.integrate import solve_ivp
from test_model import as_dict

import gearjax
from gearjax import GearParams, SolverSettings, simulate, vector_field

BEND_TORSION = (0, 1, 2, 9, 10)
SWING = (7, 8, 15, 16)
NOT_SWING = tuple(i for i in range(17) if i not in SWING)


def _smooth_backlash(lam, B, eps):
    a = lambda u: np.sqrt(u * u + eps * eps)  # noqa: E731
    return 0.5 * (lam - B + a(lam - B)) + 0.5 * (lam + B - a(lam + B))


def test_torsional_is_the_single_equation():
    """`torsional` equals X'' + xi X' + K(tau) f(X) = F_M + F_e omega^2 sin(omega tau),
    integrated on its own by SciPy (DOP853, rtol 1e-12): within 1e-7 over 40 periods
    with 1024 RK4 steps a period, and the other 33 entries stay exactly zero."""
    p = GearParams(omega=2.0, K1=0.3, F_e=0.5, F_M=0.05, eps=0.01)
    w, xi, K1, FM, Fe, B, eps = 2.0, 0.12, 0.3, 0.05, 0.5, 1.0, 0.01

    def one_dof(t, z):
        x, v = z
        K = 1 + K1 * np.cos(w * t)
        return [v, FM + Fe * w**2 * np.sin(w * t) - K * _smooth_backlash(x, B, eps) - xi * v]

    n = 40
    fine = SolverSettings(min_steps_per_period=1024)
    orbit = simulate(p, n_periods=n, samples_per_period=8, settings=fine, model="torsional")
    ts = np.asarray(orbit.ts)
    ref = solve_ivp(one_dof, (0, ts[-1]), [B + FM, 0.0], method="DOP853", t_eval=ts, rtol=1e-12, atol=1e-12)
    ys = np.asarray(orbit.ys)
    assert np.ptp(ref.y[0]) > 1.0  # it moves across the backlash: a real test of f
    assert_allclose(ys[:, 0], ref.y[0], atol=1e-7)
    assert_allclose(ys[:, 17], ref.y[1], atol=1e-7)
    others = [i for i in range(34) if i not in (0, 17)]
    assert_array_equal(ys[:, others], 0.0)


def test_bending_torsion_matches_an_independent_five_dof_solve():
    """`bending-torsion`: X and the gear centres move, bearings and swing stay at zero;
    the moving entries agree with SciPy integrating the independent transcription of
    MODEL.md (`reference_impl.rhs`) restricted to those 5 DOF."""
    p = GearParams(omega=2.0, F_M=0.05)
    d = as_dict(p)
    moving = np.array(BEND_TORSION + tuple(i + 17 for i in BEND_TORSION))

    def five(t, z):
        y = np.zeros(34)
        y[moving] = z
        return rhs(t, y, d)[moving]

    fine = SolverSettings(min_steps_per_period=1024)
    orbit = simulate(p, n_periods=20, samples_per_period=8, settings=fine, model="bending-torsion")
    ts = np.asarray(orbit.ts)
    y0 = np.asarray(gearjax.default_state(p))[moving]
    ref = solve_ivp(five, (0, ts[-1]), y0, method="DOP853", t_eval=ts, rtol=1e-12, atol=1e-12)
    ys = np.asarray(orbit.ys)
    assert np.ptp(ys[:, 1]) > 1e-3  # the gear centres do move
    assert_allclose(ys[:, moving], ref.y.T, atol=1e-7)
    held = [i for i in range(34) if i not in moving]
    assert_array_equal(ys[:, held], 0.0)


def test_reductions_reach_the_sweep_and_its_file(tmp_path):
    """A sweep with `model=` runs the reduction (JAX step) and records it; it equals
    `simulate`'s Poincare samples, and `resume` reads the model back from the file."""
    omegas = np.array([0.9, 1.6])
    res = gearjax.sweep(GearParams(), {"omega": omegas}, n_transient=3, n_record=2, path=tmp_path / "t.h5",
                        settings=gearjax.SolverSettings(model="torsional"), output=gearjax.Output(components="all"),
                        execution=gearjax.Execution(progress=False))
    one = simulate(GearParams(omega=1.6), n_periods=5, samples_per_period=1, model="torsional")
    assert_allclose(res.poincare[1], np.asarray(one.poincare[3:]), rtol=1e-12, atol=1e-13)
    assert_array_equal(res.poincare[:, :, 1:17], 0.0)
    data = gearjax._io.read_sweep(tmp_path / "t.h5")
    assert data["settings"].model == "torsional"


def test_model_option_is_checked():
    with pytest.raises(ValueError, match="unknown model '6dof'.*'full', 'bending-torsion', 'torsional'"):
        SolverSettings(model="6dof")
    with pytest.raises(ValueError, match="kernel must be 'auto', 'fused' or 'jax'"):
        SolverSettings(kernel="numba", model="torsional")
    assert not SolverSettings(model="bending-torsion", kernel="jax").fused


@pytest.mark.parametrize("model", [
    "torsional",
    pytest.param("bending-torsion", marks=pytest.mark.slow),  # each model's kernels compile (10-25 s)
    pytest.param("torsional+paper-sign", marks=pytest.mark.slow),
])  # fmt: skip
def test_a_reduction_runs_its_own_fused_kernel_equal_to_the_jax_step(model):
    """Every model has a fused kernel (issue 34, point 4: reductions at kernel speed),
    generated from its own masked step: the same section as the JAX step to rounding,
    with the held DOFs exactly zero, and with the mesh measures observed alike."""
    pytest.importorskip("numba")
    p = GearParams(eps=0.05).replace(omega=jnp.linspace(1.2, 2.6, 8))
    y0 = jnp.tile(gearjax.default_state(GearParams()), (8, 1))
    fused = SolverSettings(model=model, kernel="fused")
    assert gearjax.resolve_kernel(fused, p, observe=True) == "fused" and fused.fused
    a = gearjax.poincare_batch(p, y0, 20, 4, fused, observe=True)
    b = gearjax.poincare_batch(p, y0, 20, 4, fused.replace(kernel="jax"), observe=True)
    assert_allclose(np.asarray(a.samples), np.asarray(b.samples), rtol=1e-10, atol=1e-12)
    assert_allclose(np.asarray(a.accumulators), np.asarray(b.accumulators), rtol=1e-9, atol=1e-12)
    held = [i for i in range(17) if i not in gearjax.MODELS[model.split("+")[0]]]
    assert_array_equal(np.asarray(a.samples)[..., held], 0.0)
    # The tangent kernel too (the analysis's monodromies): a kept and a held direction;
    # the held DOFs' rows are zero, the held direction maps to zero, as on the JAX step.
    y = jnp.asarray(a.final_state)
    V = jnp.tile(jnp.eye(34)[:, [0, held[0]]], (8, 1, 1))
    t = [gearjax.tangent_period(p, y, V, s) for s in (fused, fused.replace(kernel="jax"))]
    assert_allclose(np.asarray(t[0].V), np.asarray(t[1].V), rtol=1e-9, atol=1e-11)
    held_rows = held + [17 + i for i in held]
    assert_array_equal(np.asarray(t[0].V)[:, held_rows], 0.0)
    assert_array_equal(np.asarray(t[0].V)[..., 1], 0.0)
    assert np.all(np.abs(np.asarray(t[0].V)[:, 0, 0]) > 0)


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_swing_feeds_nothing_back(rng):
    """MODEL.md and the paper's Eq. (28): the swing angles receive the meshing moment but
    feed nothing back. X and the lateral and bearing DOFs do not depend on S1, S2, Kt1,
    Kt2, Ct1, Ct2, nor on the swing state: their accelerations have zero derivative with
    respect to both, and whole orbits with different swing parameters agree bit for bit.
    So a uniform-versus-nonuniform load comparison (S = 0 against S > 0) cannot change X."""
    swing_params = ("S1", "S2", "Kt1", "Kt2", "Ct1", "Ct2")
    y = jnp.asarray(random_state(rng))
    p = GearParams(S1=0.3, S2=0.2)
    rows = np.array(NOT_SWING) + 17
    jac_y = jax.jacfwd(vector_field, argnums=1)(0.4, y, p)
    cols = np.array(SWING + tuple(i + 17 for i in SWING))
    assert_array_equal(np.asarray(jac_y)[np.ix_(rows, cols)], 0.0)
    jac_p = jax.jacfwd(vector_field, argnums=2)(0.4, y, p)
    for name in swing_params:
        assert_array_equal(np.asarray(getattr(jac_p, name))[rows], 0.0)
        assert np.any(np.asarray(getattr(jac_p, name))[np.array(SWING) + 17] != 0)
    uniform = GearParams(omega=1.3, S1=0.0, S2=0.0, Kt1=0.0, Kt2=0.0, Ct1=0.0, Ct2=0.0)
    nonuniform = GearParams(omega=1.3, S1=0.05, S2=0.02, Kt1=3.0, Kt2=500.0, Ct1=2.0, Ct2=0.01)
    a = np.asarray(simulate(uniform, n_periods=30, samples_per_period=4).ys)
    b = np.asarray(simulate(nonuniform, n_periods=30, samples_per_period=4).ys)
    keep = np.array(NOT_SWING + tuple(i + 17 for i in NOT_SWING))
    assert_array_equal(a[:, keep], b[:, keep])
    assert np.ptp(b[:, 7]) > 0 and np.all(a[:, 7] == 0)


def test_reductions_reach_the_period_map():
    """The stability analysis integrates the reduction too: the torsional period map
    equals `simulate`'s, and its Jacobian has the removed DOFs' columns at zero (their
    Floquet multipliers are 0, not a spurious 1)."""
    from gearjax._integrate import period_map

    p = GearParams(omega=2.0)
    settings = SolverSettings(model="torsional")
    y0 = jnp.asarray(gearjax.default_state(p)).at[3].set(0.3)  # a removed DOF, not zero on input
    y1 = period_map(p, y0, 1, settings)
    ref = simulate(p, n_periods=1, samples_per_period=1, y0=np.asarray(y0), model="torsional").ys[-1]
    assert_allclose(y1, ref, rtol=1e-12, atol=1e-14)
    jac = np.asarray(jax.jacfwd(lambda y: period_map(p, y, 1, settings))(y0))
    held = [i for i in range(34) if i not in (0, 17)]
    assert_array_equal(jac[:, held], 0.0)
    assert_array_equal(jac[held, :], 0.0)
    assert np.all(np.abs(np.linalg.eigvals(jac[np.ix_([0, 17], [0, 17])])) > 0)
