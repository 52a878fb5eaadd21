"""Periodic orbits, Floquet multipliers and Lyapunov exponents against independent results."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
from numpy.testing import assert_allclose

import gearjax
from gearjax._orbits import bifurcation_type

FINE = gearjax.SolverSettings(min_steps_per_period=2048, kernel="jax")


def _match(a, b):
    """Largest distance from each of `a` to the nearest of `b` (eigenvalue sets)."""
    return max(np.min(np.abs(np.asarray(b) - x)) for x in np.asarray(a))


@pytest.fixture(scope="module")
def linear_orbit():
    # K1 = 0, F_e = 0: an autonomous system; with exact backlash in permanent contact it is
    # linear, its period-1 orbit is the equilibrium and the monodromy matrix is exp(A T).
    p = gearjax.GearParams(K1=0.0, F_e=0.0, eps=0.0, omega=2.0, dynamic_phi=0.0)
    return p, gearjax.periodic_orbit(p, settings=FINE, y0=gearjax.default_state(p))


def test_linear_engaged_multipliers_equal_matrix_exponential(linear_orbit):
    p, orb = linear_orbit
    assert bool(orb.converged) and float(orb.residual) < 1e-12
    y = np.asarray(orb.y0)
    assert_allclose(np.asarray(gearjax.vector_field(0.0, orb.y0, p)), 0.0, atol=1e-12)  # an equilibrium
    lam = y[0] - 1.0  # in contact: lam - B > 0
    assert lam > 0
    A = np.asarray(jax.jacfwd(lambda y: gearjax.vector_field(0.0, y, p))(orb.y0))
    T = 2 * np.pi / 2.0
    ev = np.linalg.eigvals(scipy.linalg.expm(A * T))
    assert _match(orb.multipliers, ev) < 1e-8 and _match(ev, orb.multipliers) < 1e-8
    assert_allclose(np.asarray(orb.monodromy), scipy.linalg.expm(A * T), atol=1e-8)
    # Sorted by modulus, a conjugate pair's positive imaginary part first.
    mod = np.abs(np.asarray(orb.multipliers))
    assert np.all(np.diff(mod) <= 1e-12)
    assert float(orb.max_multiplier) < 1 and bool(orb.stable)


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_linear_engaged_lyapunov_is_largest_real_eigenvalue():
    # Stiffer shaft and bearing damping separate the least-damped pair from the next
    # (-0.043 against -0.065), so the frame aligns within the n_align periods.
    p = gearjax.GearParams(K1=0.0, F_e=0.0, eps=0.0, omega=2.0, dynamic_phi=0.0, Cb=5.0, Cbxy=5.0)
    y0 = gearjax.default_state(p)
    A = np.asarray(jax.jacfwd(lambda y: gearjax.vector_field(0.0, y, p))(y0))
    re = np.sort(np.linalg.eigvals(A).real)[::-1]
    assert re[0] == pytest.approx(re[1])  # a complex pair: the first two exponents are equal
    lam = np.asarray(gearjax.lyapunov(p, n_transient=0, n_record=200, n_align=100, k=2, y0=y0,
                                      settings=gearjax.SolverSettings(kernel="jax")))
    # A complex pair's finite-time exponents share its growth unevenly; their mean
    # converges fast, each one slowly.
    assert_allclose(lam.mean(), re[0], rtol=2e-3)
    assert_allclose(lam, re[:2], rtol=0.05)


def _lorenz_step(y, h=0.01, n=100):
    def f(y):
        x, u, z = y
        return jnp.stack([10.0 * (u - x), x * (28.0 - z) - u, x * u - 8.0 / 3.0 * z])

    def rk(_, y):
        k1 = f(y)
        k2 = f(y + 0.5 * h * k1)
        k3 = f(y + 0.5 * h * k2)
        k4 = f(y + h * k3)
        return y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    return jax.lax.fori_loop(0, n, rk, y)


def test_lorenz_largest_exponent():
    le = jax.jit(lambda y: gearjax.lyapunov_exponents(_lorenz_step, y, n_transient=20, n_record=2000, k=3, dt=1.0))(
        jnp.array([1.0, 1.0, 1.0]))
    assert_allclose(float(le[0]), 0.9056, rtol=0.02)
    assert abs(float(le[1])) < 0.02  # the flow direction
    assert_allclose(float(jnp.sum(le)), -(10 + 1 + 8 / 3), rtol=1e-3)  # the divergence of the flow


def _mathieu_monodromy_numpy(omega, K1, p):
    """The monodromy matrix of the linearised full model in permanent contact, with the
    system matrix A(tau) by finite differences of the independent NumPy transcription of
    MODEL.md (tests/reference_impl.py), integrated with SciPy's DOP853."""
    from reference_impl import rhs as ref_vf

    pars = {k: (np.asarray(v).tolist() if k in gearjax._model.WAVEFORM_NAMES else float(v))
            for k, v in p.replace(omega=omega, K1=K1).to_dict().items()}
    y_eq = np.zeros(34)
    y_eq[0] = 1.0 + pars["F_M"]

    def A(t):
        h = 1e-6
        cols = [(ref_vf(t, y_eq + h * e, pars) - ref_vf(t, y_eq - h * e, pars)) / (2 * h) for e in np.eye(34)]
        return np.stack(cols, axis=1)

    T = 2 * np.pi / omega
    sol = scipy.integrate.solve_ivp(lambda t, m: (A(t) @ m.reshape(34, 34)).ravel(), (0, T), np.eye(34).ravel(),
                                    method="DOP853", rtol=1e-10, atol=1e-12)
    return sol.y[:, -1].reshape(34, 34)


@pytest.mark.parametrize("omega, K1", [(2.0, 0.05), (2.0, 0.6), (1.6, 0.6)])
def test_mathieu_tongue_matches_numpy_monodromy(omega, K1):
    # Permanent contact, exact backlash, fixed LOA angle and no swing coupling: the
    # model is linear with a periodic stiffness, the torsional mode a damped Mathieu
    # equation whose principal tongue sits at omega = 2 x its natural frequency.
    p = gearjax.GearParams(F_e=0.0, eps=0.0, dynamic_phi=0.0, S1=0.0, S2=0.0, F_M=0.2)
    q = p.replace(omega=omega, K1=K1)
    orb = gearjax.periodic_orbit(q, settings=FINE, y0=gearjax.default_state(q))
    assert bool(orb.converged)
    ys = gearjax.simulate(q, n_periods=1, y0=orb.y0, settings=FINE).ys
    lam = jax.vmap(lambda t, y: gearjax.mesh_force(t, y, q)[0])(jnp.linspace(0, 2 * np.pi / omega, len(ys)), ys)
    assert float(jnp.min(lam)) > 1.0  # permanent contact: lam > B all along the orbit
    m = _mathieu_monodromy_numpy(omega, K1, p)
    ev = np.linalg.eigvals(m)
    assert_allclose(float(orb.max_multiplier), np.max(np.abs(ev)), rtol=1e-6)
    assert bool(orb.stable) == (np.max(np.abs(ev)) < 1)


@pytest.fixture(scope="module")
def period_one():
    p = gearjax.GearParams(omega=2.4)
    return p, gearjax.periodic_orbit(p)


def test_period_one_orbit_is_a_fixed_point_of_the_sweep_map(period_one):
    p, orb = period_one
    assert bool(orb.converged) and bool(orb.stable)
    # The sweep's own integrator, started on the orbit, comes back to it after one period.
    s, y_end, st = gearjax.poincare_point(p, orb.y0, 0, 3, gearjax.SolverSettings())
    assert int(st) == 0
    assert_allclose(np.asarray(s), np.broadcast_to(np.asarray(orb.y0), (3, 34)), atol=1e-9)
    # The sweep from MODEL.md's initial state settles onto it.
    samples = np.asarray(gearjax.poincare_point(p, gearjax.default_state(p), 600, 1, gearjax.SolverSettings())[0])
    assert_allclose(samples[0], np.asarray(orb.y0), atol=1e-6)


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_period_one_lyapunov_equals_log_multiplier_over_period(period_one):
    p, orb = period_one
    T = 2 * np.pi / 2.4
    expected = np.log(float(orb.max_multiplier)) / T
    lam = np.asarray(gearjax.lyapunov(p, n_transient=0, n_record=300, n_align=300, k=2, y0=orb.y0))
    # The leading multipliers are a complex pair: both exponents equal log|mu_1| / T.
    assert_allclose(lam, [expected, expected], rtol=2e-2)


@pytest.mark.slow  # three compiles of the shooting solver (48 s)
def test_orbit_vmap_equals_loop_and_jit_equals_eager():
    p = gearjax.GearParams(omega=np.array([2.2, 2.6]))
    y0 = gearjax.settle(p, n_periods=200)
    batched = gearjax.periodic_orbit(p, y0=y0)
    for i in range(2):
        one = gearjax.periodic_orbit(p[i], y0=y0[i])
        assert_allclose(np.asarray(batched.y0[i]), np.asarray(one.y0), atol=1e-12)
        # As sets: the swing modes give repeated pairs, whose order among ties is arbitrary.
        assert _match(batched.multipliers[i], one.multipliers) < 1e-10
    f = jax.jit(jax.vmap(lambda w, y: gearjax.periodic_orbit(gearjax.GearParams(omega=w), y0=y).max_multiplier))
    assert_allclose(np.asarray(f(jnp.array([2.2, 2.6]), y0)), np.asarray(batched.max_multiplier), rtol=1e-10)


def test_bifurcation_types_and_description(period_one):
    mu = jnp.array([1.01 + 0j, -1.01 + 0j, 0.6 + 0.8j])
    assert np.asarray(bifurcation_type(mu)).tolist() == [0, 1, 2]
    assert [gearjax.BIFURCATION_NAMES[k] for k in (0, 1, 2)] == ["fold", "period-doubling", "Neimark-Sacker"]
    text = period_one[1].describe()
    assert "stable period-1 orbit" in text and "Neimark-Sacker" in text  # its critical pair is complex


@pytest.mark.parametrize(
    "call, fragment",
    [
        (lambda: gearjax.periodic_orbit(gearjax.GearParams(), period=0), "period must be an integer >= 1"),
        (lambda: gearjax.periodic_orbit(gearjax.GearParams(), period=1.5), "period must be an integer >= 1"),
        (lambda: gearjax.periodic_orbit(gearjax.GearParams(), y0=np.zeros(5)), "last axis of length 34"),
        (lambda: gearjax.lyapunov(gearjax.GearParams(), n_transient=0, n_record=1, k=0), "k (the number"),
        (lambda: gearjax.lyapunov(gearjax.GearParams(), n_transient=0, n_record=1, k=35), "in 1..34"),
        (lambda: gearjax.lyapunov(gearjax.GearParams(), n_transient=-1, n_record=1), "n_transient must be"),
        (lambda: gearjax.periodic_orbit(gearjax.GearParams(), settings=gearjax.SolverSettings(method="adaptive")),
         "method must be 'rk4'"),
    ],
)
def test_bad_input(call, fragment):
    with pytest.raises(ValueError, match=None) as e:
        call()
    assert fragment in str(e.value)


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_chaotic_point_exponent_agrees_with_separation_of_two_trajectories():
    # omega = 0.956 is in the broad chaotic band of the reference diagram (Fig. 9).
    p = gearjax.GearParams(omega=0.956)
    y = gearjax.settle(p, n_periods=300)
    lam = float(np.asarray(gearjax.lyapunov(p, n_transient=0, n_record=300, n_align=20, y0=y))[0])
    assert lam > 0.02
    # Independently: two trajectories 1e-10 apart, each integrated on its own by
    # `simulate` (not through the tangent dynamics); the log of their distance at the
    # Poincare samples grows at the largest exponent until it saturates.
    T = 2 * np.pi / 0.956
    rates = []
    for seed in range(4):
        v = np.random.default_rng(seed).standard_normal(34)
        v *= 1e-10 / np.linalg.norm(v)
        a = np.asarray(gearjax.simulate(p, n_periods=40, y0=y, samples_per_period=1).poincare)
        b = np.asarray(gearjax.simulate(p, n_periods=40, y0=np.asarray(y) + v, samples_per_period=1).poincare)
        d = np.linalg.norm(a - b, axis=1)
        k = np.flatnonzero((d > 1e-8) & (d < 1e-3))
        rates.append(np.polyfit(T * (k + 1), np.log(d[k]), 1)[0])
    assert_allclose(np.median(rates), lam, rtol=0.35)


def test_shooting_options_are_checked_and_take_numpy_scalars():
    from gearjax._orbits import Shooting

    s = Shooting(rtol=np.float32(1e-8), atol=np.float64(1e-9), max_steps=np.int64(12))
    assert (type(s.rtol), type(s.atol), type(s.max_steps)) == (float, float, int) and s.max_steps == 12
    for bad, fragment in [(dict(rtol=0.0), "rtol must be a positive"), (dict(atol="1e-9"), "atol must be"),
                          (dict(max_steps=True), "max_steps must be an integer"), (dict(max_steps=0), ">= 1")]:
        with pytest.raises(ValueError, match=fragment):
            Shooting(**bad)


def test_one_at_a_time_is_the_batched_call_run_matrix_by_matrix():
    from gearjax._orbits import one_at_a_time

    rng = np.random.default_rng(0)
    A = rng.standard_normal((3, 5, 6, 6))
    b = rng.standard_normal(6)
    solve = one_at_a_time(jnp.linalg.solve)
    # Nested vmaps; one argument unbatched (broadcast by the rule); eigenvalues (complex out).
    got = jax.vmap(jax.vmap(solve, (0, None)), (0, None))(A, b)
    assert_allclose(np.asarray(got), np.linalg.solve(A, b), rtol=1e-12, atol=1e-12)
    ev = jax.jit(jax.vmap(one_at_a_time(jnp.linalg.eigvals)))(A[0])
    assert_allclose(np.sort_complex(np.asarray(ev)), np.sort_complex(np.linalg.eigvals(A[0])), rtol=1e-10)
    # The batch really runs as a loop of unbatched calls (no batched LAPACK call left).
    hlo = jax.jit(jax.vmap(one_at_a_time(jnp.linalg.eigvals))).lower(A[0]).as_text()
    assert "while" in hlo


def test_shooting_with_lu_one_matrix_at_a_time_is_newtons_with_lineax_lu():
    import lineax as lx

    from gearjax._orbits import Shooting
    from gearjax._orbits._shooting import _lu_one_at_a_time

    rng = np.random.default_rng(1)
    A = jnp.asarray(rng.standard_normal((4, 7, 7)) + 7 * np.eye(7))
    c = jnp.asarray(rng.standard_normal((4, 7)))
    solver = _lu_one_at_a_time()

    def solve(a, v, transpose=False):
        op = lx.MatrixLinearOperator(a)
        return lx.linear_solve(op.T if transpose else op, v, solver).value

    for t in (False, True):
        got = jax.vmap(lambda a, v: solve(a, v, t))(A, c)
        want = np.linalg.solve(np.swapaxes(A, 1, 2) if t else A, c[..., None])[..., 0]
        assert_allclose(np.asarray(got), want, rtol=1e-12, atol=1e-12)
    # A fixed point of a nonlinear map, batched: the same iterates as with lineax's LU.
    fn = lambda y, a: 0.5 * jnp.tanh(a @ y) + 0.1  # noqa: E731
    y0 = jnp.zeros((4, 7))
    ours = jax.vmap(lambda y, a: Shooting(one_at_a_time=True).solve(fn, y, a / 7))(y0, A)
    theirs = jax.vmap(lambda y, a: Shooting().solve(fn, y, a / 7))(y0, A)
    assert bool(np.all(ours.ok)) and np.all(np.asarray(ours.num_steps) == np.asarray(theirs.num_steps))
    assert_allclose(np.asarray(ours.value), np.asarray(theirs.value), rtol=1e-13, atol=1e-14)
    assert_allclose(np.asarray(fn(ours.value[0], A[0] / 7)), np.asarray(ours.value[0]), atol=1e-10)
