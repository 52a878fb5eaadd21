"""Contact lost and back flank struck, located: grazings as special points of
continuation and as the contact-regime boundaries of `ranges`, against the torsional
pair's closed form (K1 = 0, eps = 0: the no-impact orbit is linear up to its grazing)
and an independent adaptive integration."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

import gearjax
from gearjax._orbits import hermite_least, orbits_of_batch

TORSIONAL = gearjax.SolverSettings(model="torsional")
XI, F_M, F_E, B = 0.12, 0.1, 0.02, 1.0


def _band():
    """Where the linear response's amplitude A = F_e w^2 / sqrt((1 - w^2)^2 + (xi w)^2)
    equals F_M: its least lam, B + F_M - A, reaches B (the roots in u = w^2 of
    (F_e^2 - F_M^2) u^2 + F_M^2 (2 - xi^2) u - F_M^2 = 0)."""
    a, b, c = F_E**2 - F_M**2, F_M**2 * (2 - XI**2), -(F_M**2)
    d = math.sqrt(b * b - 4 * a * c)
    u = sorted(((-b + d) / (2 * a), (-b - d) / (2 * a)))
    return math.sqrt(u[0]), math.sqrt(u[1])


def _torsional(omega, F_e=F_E, B=B):
    return gearjax.GearParams(omega=omega, K1=0.0, eps=0.0, xi=XI, F_M=F_M, F_e=F_e, B=B)


def test_the_least_value_between_samples_is_refined_to_fourth_order():
    errors = []
    for n in (16, 32, 64):
        worst = 0.0
        for offset in np.linspace(0, 1, 9) * 2 * np.pi / n:  # wherever the minimum falls between samples
            t = np.arange(n) * 2 * np.pi / n + offset
            x, dx = 0.7 + 0.2 * np.cos(t), -0.2 * np.sin(t)
            err = float(hermite_least(jnp.asarray(x), jnp.asarray(dx), 2 * np.pi / n)) - 0.5
            assert -1e-15 <= err <= max((x.min() - 0.5) / 50, 1e-15)
            worst = max(worst, err)
        errors.append(worst)
    assert errors[0] / errors[1] > 12 and errors[1] / errors[2] > 12  # O(h^4)


def test_continuation_locates_the_grazings_of_the_linear_pair_at_the_closed_form(tmp_path):
    lo, hi = _band()
    br = gearjax.continuation(_torsional(0.5), "omega", bounds=(0.5, 1.5), settings=TORSIONAL, switch=False,
                              direction="up")  # fmt: skip
    g = br.special_points("grazing")
    assert [s.flank for s in g] == ["drive", "drive"], br.describe()
    np.testing.assert_allclose(sorted(s.value for s in g), [lo, hi], rtol=0, atol=1e-6)
    for s in g:
        assert s.residual < 1e-9 and "drive flank" in s.describe()
        k = s.index  # no impact on the outer side, single-sided impact inside
        assert {int(br.regime[k]), int(br.regime[k + 1])} == {0, 1}
    gearjax.save(br, tmp_path / "b.h5")
    back = gearjax.load(tmp_path / "b.h5")
    assert [(s.kind, s.flank) for s in back.special] == [(s.kind, s.flank) for s in br.special]


@pytest.mark.slow  # compile-heavy (an adaptive orbit): out of the default run, which stays within 5 min
def test_the_back_flank_grazing_is_where_an_adaptive_orbit_first_reaches_minus_b():
    Bs = 0.2  # a narrow backlash: the period-1 orbit strikes the back flank near resonance
    br = gearjax.continuation(_torsional(3.0, F_e=0.1, B=Bs), "omega", bounds=(0.5, 3.0), settings=TORSIONAL,
                              switch=False, direction="down")  # fmt: skip
    backs = br.special_points("grazing")
    backs = [s for s in backs if s.flank == "back"]
    assert len(backs) >= 1, br.describe()
    for s in backs:
        p = _torsional(s.value, F_e=0.1, B=Bs)
        orbit = gearjax.simulate(p, n_periods=1, y0=s.state, samples_per_period=4096,
                                 settings=TORSIONAL.replace(method="adaptive", rtol=1e-12, atol=1e-12))  # fmt: skip
        lam = np.asarray(gearjax.mesh_deflection(orbit.ys, p, "torsional"))
        # To the RK4 orbit's own error (the drive-flank impacts' kink at eps = 0 makes it
        # second order there); the test function itself is zero to the located residual.
        assert abs(lam.min() + Bs) < 2e-5, (s.value, lam.min())
        assert s.residual < 1e-9


@pytest.mark.slow  # a sweep, its analysis and the ranges' programs compiled: out of the default run
def test_ranges_locate_the_contact_regime_boundaries_of_a_sweep(tmp_path):
    lo, hi = _band()
    path = tmp_path / "s.h5"
    gearjax.sweep(_torsional(0.9), {"omega": np.linspace(0.85, 1.2, 36)}, n_transient=300, n_record=32,
                  settings=TORSIONAL, path=path, execution=gearjax.Execution(progress=False))  # fmt: skip
    gearjax.analyse(path)
    r = gearjax.ranges(path)
    assert [(t.left, t.right, t.flank, t.kind) for t in r.grazings] == [
        ("no impact", "single-sided impact", "drive", "grazing"), ("single-sided impact", "no impact", "drive",
                                                                   "grazing")]  # fmt: skip
    np.testing.assert_allclose([t.value for t in r.grazings], [lo, hi], rtol=0, atol=1e-6)
    assert all(t.resolution <= 1e-6 for t in r.grazings)
    assert r.to_json()["grazings"][0]["flank"] == "drive"


# Slow (the JAX step's Newton compiles for 20-25 s with empty caches): the default run
# checks the reduction's tangent kernel against the JAX step's in tests/test_reductions.py.
@pytest.mark.slow
@pytest.mark.parametrize("model", ["torsional", "bending-torsion"])
def test_the_fused_tangent_kernel_holds_a_reductions_dofs(model):
    """Newton on a reduction's map through the fused tangent kernel (a sweep's settings
    carry kernel='fused'): the held DOFs' rows of the derivative are zero, as on the JAX
    step, so that P - I is regular."""
    p = _torsional(np.array([0.9, 0.95]))
    y0 = np.asarray(gearjax.settle(p, settings=gearjax.SolverSettings(model=model)))
    out = [orbits_of_batch(p, y0, np.ones(2, int), np.arange(2), gearjax.SolverSettings(model=model, kernel=k))
           for k in ("fused", "jax")]  # fmt: skip
    assert out[0][1].all() and out[1][1].all()
    np.testing.assert_allclose(out[0][2], out[1][2], rtol=1e-10)
    np.testing.assert_allclose(out[0][0], out[1][0], atol=1e-12)


@pytest.mark.parametrize("bad", [np.nan, -1.0])
def test_locate_grazings_takes_the_sweeps_arrays(bad):
    with pytest.raises((TypeError, ValueError)):
        gearjax.locate_grazings(_torsional(0.9), "omega", [0.9, 1.0], [0, 1], {"motion": [0]}, np.zeros((2, 34)),
                                settings=TORSIONAL, tol=bad)  # fmt: skip
