import jax.numpy as jnp
import numpy as np
import pytest
from numpy.testing import assert_allclose

import gearjax
from gearjax import GearParams, SolverSettings, simulate

ADAPTIVE = SolverSettings(method="adaptive", rtol=1e-12, atol=1e-12)

CONSERVATIVE = dict(xi=0.0, Cb=0.0, Cbxy=0.0, F_M=0.0, F_e=0.0, K1=0.0, dynamic_phi=0.0)


def energetic_state():
    y0 = np.zeros(34)
    y0[0] = 2.5  # well past the backlash: the pair separates and re-engages every cycle
    y0[3], y0[12] = 0.2, -0.1
    y0[17 + 1] = 0.3
    return y0


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
@pytest.mark.parametrize("eps", [0.05, 0.01])
def test_energy_conserved_smooth_backlash(eps):
    params = GearParams(eps=eps, **CONSERVATIVE)
    orbit = simulate(params, n_periods=50, y0=energetic_state(), samples_per_period=16, settings=ADAPTIVE)
    E = np.asarray(gearjax.energy(orbit.ys, params))
    lam = np.asarray(orbit.ys[:, 0])  # dominated by X; contact is lost when |lam| < B
    assert lam.min() < -1.0 and np.sum(np.abs(np.diff(np.sign(np.abs(lam) - 1))) > 0) > 20
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-8


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_energy_conserved_exact_backlash():
    """Exact backlash: the kinks cost the adaptive solver order; 1e-7 relative is what it keeps."""
    params = GearParams(eps=0.0, **CONSERVATIVE)
    settings = SolverSettings(method="adaptive", rtol=1e-11, atol=1e-11)
    orbit = simulate(params, n_periods=50, y0=energetic_state(), samples_per_period=16, settings=settings)
    E = np.asarray(gearjax.energy(orbit.ys, params))
    assert int(orbit.status) == 0
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-7


def linear_periodic_solution(p, omega, B, F_M, F_e, xi):
    """The periodic solution of the engaged linear system, from its matrices.

    Built from the potential and dissipation of MODEL.md's deviation 1 (not from
    gearjax), then solved in the frequency domain.
    """
    keep = [i for i in range(17) if i not in (7, 8, 15, 16)]
    n = 17
    s = np.sqrt(1 - (p["rho"] / p["l0"]) ** 2)
    c = p["rho"] / p["l0"]
    g = np.zeros(n)
    g[[0, 1, 2, 9, 10]] = [1, s, c, -s, -c]
    shafts = []
    for gear, (bx, by), (ax, ay), da, db in (
        ((1, 2), (5, 6), (3, 4), p["delta1"], p["delta2"]),
        ((9, 10), (13, 14), (11, 12), p["delta3"], p["delta4"]),
    ):
        for axis in range(2):
            d = np.zeros(n)
            d[gear[axis]] = 1
            d[(bx, by)[axis]] = -da
            d[(ax, ay)[axis]] = -db
            shafts.append(d)
    bearings = [3, 4, 5, 6, 11, 12, 13, 14]
    K = np.outer(g, g) + p["Kb"] * sum(np.outer(d, d) for d in shafts)
    C = xi * np.outer(g, g) + xi * p["Cb"] * sum(np.outer(d, d) for d in shafts)
    for i in bearings:
        K[i, i] += p["Kbxy"]
        C[i, i] += xi * p["Cbxy"]
    minv = np.zeros(n)
    minv[[0]] = 1
    minv[[1, 2]] = p["M1"]
    minv[[9, 10]] = p["M2"]
    for i, name in zip(bearings, ["Mb1", "Mb1", "Mb2", "Mb2", "Mb3", "Mb3", "Mb4", "Mb4"]):
        minv[i] = p[name]
    b0 = B * g
    b0[0] += F_M
    b1 = np.zeros(n)
    b1[0] = F_e * omega**2
    Mi = np.diag(minv[keep])
    Kk, Ck = K[np.ix_(keep, keep)], C[np.ix_(keep, keep)]
    m = len(keep)
    A = np.block([[np.zeros((m, m)), np.eye(m)], [-Mi @ Kk, -Mi @ Ck]])
    f0 = np.concatenate([np.zeros(m), Mi @ b0[keep]])
    f1 = np.concatenate([np.zeros(m), Mi @ b1[keep]])
    y_static = -np.linalg.solve(A, f0)
    y_dyn = np.linalg.solve(1j * omega * np.eye(2 * m) - A, f1).imag  # at sin(omega tau) = 0, phase 0
    slowest = -np.max(np.linalg.eigvals(A).real)
    idx = keep + [17 + i for i in keep]
    return idx, y_static + y_dyn, slowest


def test_linear_engaged_regime_matches_frequency_response():
    omega, F_M = 0.8, 3.0
    params = GearParams(K1=0.0, eps=0.0, dynamic_phi=0.0, F_M=F_M, omega=omega)
    p = {k: float(getattr(params, k)) for k in gearjax.REFERENCE}
    idx, expected, decay = linear_periodic_solution(p, omega, 1.0, F_M, 0.6, 0.12)
    n_periods = int(np.ceil(25 / decay / (2 * np.pi / omega)))  # transient below e^-25
    orbit = simulate(params, n_periods=n_periods, samples_per_period=8)
    lam, *_ = gearjax.mesh_force(orbit.ts[-200:], orbit.ys[-200:].T, params)
    assert np.min(lam) > 1.0  # engaged throughout: the system is linear
    assert_allclose(orbit.poincare[-1, np.asarray(idx)], expected, atol=1e-8)


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_eps_to_zero_converges_to_exact_backlash():
    """One mesh period from the default state, through contact loss and impacts.

    The smoothing changes f by O(eps^2 / |u|) away from the kinks, so the state error
    goes as eps^2 log(1/eps): the observed order climbs towards 2 (1.68, 1.80, 1.85
    between successive halvings here).
    """
    base = GearParams(omega=1.0)
    ref = simulate(base.replace(eps=0.0), n_periods=1, samples_per_period=1, settings=ADAPTIVE).ys[-1]
    epss = np.array([0.02, 0.01, 0.005, 0.0025])
    errs = []
    for e in epss:
        y = simulate(base.replace(eps=e), n_periods=1, samples_per_period=1, settings=ADAPTIVE).ys[-1]
        errs.append(float(jnp.max(jnp.abs(y - ref))))
    errs = np.array(errs)
    order = np.polyfit(np.log(epss), np.log(errs), 1)[0]
    print(f"eps -> 0: errors {errs}, observed order {order:.2f}")
    assert np.all(np.diff(errs) < 0)
    assert 1.6 < order < 2.1
    assert errs[-1] < 1e-4


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
@pytest.mark.parametrize("omega", [0.1, 2.0, 2.4])
def test_default_settings_accuracy_at_period_one_points(omega):
    params = GearParams(omega=omega)
    fast = simulate(params, n_periods=300, samples_per_period=1)
    ref = simulate(params, n_periods=300, samples_per_period=1, settings=ADAPTIVE)
    last = np.asarray(ref.poincare[-20:])
    assert np.max(np.abs(last[-1] - last[-2])) < 1e-5  # a period-1 point
    assert np.max(np.abs(np.asarray(fast.poincare[-50:]) - np.asarray(ref.poincare[-50:]))) < 1e-6


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_rk4_converges_at_fourth_order():
    params = GearParams(omega=1.0, eps=0.3)  # smooth on the step scale: the asymptotic regime
    ref = simulate(params, n_periods=2, samples_per_period=1, settings=ADAPTIVE).ys[-1]
    errs = [
        float(jnp.max(jnp.abs(simulate(params, n_periods=2, samples_per_period=1,
                                       settings=SolverSettings(min_steps_per_period=n, max_step=10.0)).ys[-1] - ref)))
        for n in (32, 64, 128)
    ]  # fmt: skip
    order = np.log2(errs[0] / errs[1]), np.log2(errs[1] / errs[2])
    assert min(order) > 3.5


def test_orbit_layout_and_float32():
    params = GearParams(omega=2.0)
    orbit = simulate(params, n_periods=4, samples_per_period=8)
    assert orbit.ys.shape == (33, 34) and orbit.poincare.shape == (4, 34)
    assert_allclose(orbit.ts[8], 2 * np.pi / 2.0)
    assert_allclose(orbit.poincare, orbit.ys[8::8])
    o32 = simulate(params, n_periods=4, samples_per_period=8, settings=SolverSettings(dtype="float32"))
    assert o32.ys.dtype == jnp.float32
    assert_allclose(o32.poincare, orbit.poincare, atol=1e-4)


def test_status_reports_divergence():
    # Negative effective stiffness (K1 > 1 with no damping) blows up; the status says so.
    params = GearParams(K1=3.0, xi=0.0, Cb=0.0, Cbxy=0.0, omega=0.5)
    orbit = simulate(params, n_periods=200, samples_per_period=1, settings=SolverSettings(divergence=1e3))
    assert int(orbit.status) in (1, 2)


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"n_periods": 0}, "n_periods must be an integer >= 1, got 0"),
        ({"n_periods": 2.5}, "n_periods must be an integer >= 1"),
        ({"n_periods": 3, "y0": np.zeros(33)}, "y0 must have a last axis of length 34, got shape (33,)"),
        ({"n_periods": 3, "y0": np.full(34, np.nan)}, "y0 must be finite"),
        ({"n_periods": 3, "samples_per_period": 0}, "samples_per_period must be an integer >= 1"),
    ],
)
def test_simulate_bad_input(kwargs, fragment):
    with pytest.raises(ValueError) as err:
        simulate(GearParams(), **kwargs)
    assert fragment in str(err.value)


def test_simulate_rejects_batches_and_bad_settings():
    with pytest.raises(ValueError, match="one parameter point"):
        simulate(GearParams(omega=np.array([1.0, 2.0])), n_periods=2)
    with pytest.raises(ValueError, match="method must be 'rk4' or 'adaptive'"):
        SolverSettings(method="euler")
    with pytest.raises(ValueError, match="max_step must be a positive finite number"):
        SolverSettings(max_step=-1.0)
