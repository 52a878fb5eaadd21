import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numpy.testing import assert_allclose
from reference_impl import random_state, rhs

import gearjax
from gearjax import GearParams, vector_field


def as_dict(params):
    d = {k: float(getattr(params, k)) for k in gearjax.REFERENCE}
    d["harmonics"] = tuple(np.asarray(params.harmonics))
    d["harmonic_phases"] = tuple(np.asarray(params.harmonic_phases))
    return d


@pytest.mark.parametrize("eps", [0.0, 0.01, 0.3])
@pytest.mark.parametrize("dynamic_phi", [0.0, 1.0])
def test_matches_independent_transcription(rng, eps, dynamic_phi):
    params = GearParams(eps=eps, dynamic_phi=dynamic_phi, F_M=0.5, K1=0.25)
    f = jax.jit(vector_field)
    for _ in range(20):
        y = random_state(rng)
        tau = rng.uniform(0, 20)
        assert_allclose(f(tau, jnp.asarray(y), params), rhs(tau, y, as_dict(params)), rtol=1e-11, atol=1e-12)


def test_multi_harmonic_matches_transcription_and_reduces(rng):
    amps, phases = (1.0, 0.43, 0.2), (0.0, 3.1, -0.4)
    params = GearParams(harmonics=amps, harmonic_phases=phases)
    y = random_state(rng)
    assert_allclose(vector_field(1.3, jnp.asarray(y), params), rhs(1.3, y, as_dict(params)), rtol=1e-11, atol=1e-12)
    # Extra harmonics with zero amplitude give back the single cosine exactly.
    padded = GearParams(harmonics=(1.0, 0.0, 0.0), harmonic_phases=(0.0, 0.7, 1.1))
    assert_allclose(vector_field(1.3, jnp.asarray(y), padded), vector_field(1.3, jnp.asarray(y), GearParams()))


def test_exact_backlash_is_piecewise():
    lam = jnp.linspace(-3, 3, 101)
    f = gearjax.backlash(lam, 1.0, 0.0)
    expected = np.where(lam > 1, lam - 1, np.where(lam < -1, lam + 1, 0.0))
    assert_allclose(f, expected, atol=1e-15)
    # The smooth one is within eps/2 of it and the potential integrates it.
    fe = gearjax.backlash(lam, 1.0, 0.05)
    assert np.max(np.abs(fe - expected)) <= 0.025 + 1e-12
    dV = jax.vmap(jax.grad(lambda x: gearjax.backlash_potential(x, 1.0, 0.05)))(lam)
    assert_allclose(dV, fe, atol=1e-12)


def test_jit_equals_eager(rng):
    params = GearParams(F_M=0.3)
    y = jnp.asarray(random_state(rng))
    assert_allclose(jax.jit(vector_field)(0.7, y, params), vector_field(0.7, y, params), rtol=1e-14, atol=1e-15)


def test_vmap_equals_loop(rng):
    ys = jnp.asarray(np.stack([random_state(rng) for _ in range(8)]))
    omegas = jnp.linspace(0.2, 2.5, 8)
    batch = GearParams(omega=omegas)
    taus = jnp.linspace(0, 5, 8)
    out = jax.vmap(vector_field)(taus, ys, batch.broadcast((8,)))
    loop = np.stack([vector_field(taus[i], ys[i], batch[i]) for i in range(8)])
    assert_allclose(out, loop, rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize("eps", [0.0, 0.05])
def test_grad_equals_finite_differences(rng, eps):
    params = GearParams(eps=eps, F_M=0.2)
    y0 = jnp.asarray(random_state(rng, 0.5))
    wvec = jnp.asarray(rng.normal(size=34))

    def scalar(y, omega, K1):
        return jnp.dot(wvec, vector_field(0.9, y, params.replace(omega=omega, K1=K1)))

    scalar = jax.jit(scalar)
    gy, gw, gk = jax.grad(scalar, argnums=(0, 1, 2))(y0, 1.1, 0.28)
    h = 1e-6
    fd = np.array(
        [(scalar(y0.at[i].add(h), 1.1, 0.28) - scalar(y0.at[i].add(-h), 1.1, 0.28)) / (2 * h) for i in range(34)]
    )
    assert_allclose(gy, fd, rtol=1e-6, atol=1e-7)
    assert_allclose(gw, (scalar(y0, 1.1 + h, 0.28) - scalar(y0, 1.1 - h, 0.28)) / (2 * h), rtol=1e-6, atol=1e-8)
    assert_allclose(gk, (scalar(y0, 1.1, 0.28 + h) - scalar(y0, 1.1, 0.28 - h)) / (2 * h), rtol=1e-6, atol=1e-8)


def test_grad_is_finite_at_kinks():
    # eps = 0 at exactly lam = +-B, and P = 0: the safe forms keep gradients finite.
    params = GearParams(eps=0.0, xi=0.0)
    y = jnp.zeros(34).at[0].set(1.0)
    g = jax.jacfwd(vector_field, argnums=1)(0.0, y, params)
    assert np.all(np.isfinite(g))


def test_float32(rng):
    y = random_state(rng)
    params = GearParams()
    f32 = vector_field(0.3, jnp.asarray(y, jnp.float32), params)
    f64 = vector_field(0.3, jnp.asarray(y), params)
    assert f32.dtype == jnp.float32
    assert_allclose(f32, f64, rtol=2e-3, atol=2e-4)


def test_dynamic_angle_is_the_static_one_at_rest():
    params = GearParams()
    s, c = gearjax._model.loa_angle(jnp.zeros(17), params)
    phi = np.arccos(1860.59 / 1980.0)
    assert_allclose([s, c], [np.sin(phi), np.cos(phi)], rtol=1e-12)
    assert_allclose(np.degrees(phi), 20.0, atol=0.01)


def test_defaults_are_the_reference_table():
    params = GearParams()
    for name, value in gearjax.REFERENCE.items():
        assert float(getattr(params, name)) == value
    assert params.batch_shape == ()
    y0 = gearjax.default_state(params)
    assert y0[0] == 1.0 + 0.0133579 and np.all(y0[1:] == 0)


def test_batched_params():
    p = GearParams(omega=np.linspace(0.1, 3, 5), xi=np.full((5,), 0.1))
    assert p.batch_shape == (5,)
    assert p[2].batch_shape == ()
    assert_allclose(p[2].omega, np.linspace(0.1, 3, 5)[2])
    assert p.broadcast((5,)).harmonics.shape == (5, 1)


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"omgea": 1.0}, "unknown parameter name(s) 'omgea'"),
        ({"omega": float("nan")}, "'omega' must be finite"),
        ({"K1": float("inf")}, "'K1' must be finite"),
        ({"omega": 0.0}, "'omega' must be > 0, got 0.0"),
        ({"omega": -1.0}, "'omega' must be > 0, got -1.0"),
        ({"B": 0.0}, "'B' must be > 0"),
        ({"eps": -0.1}, "'eps' must be >= 0, got -0.1"),
        ({"Kbxy": -1.0}, "'Kbxy' must be >= 0 (a negative stiffness"),
        ({"Kb": -1.0}, "'Kb' must be >= 0"),
        ({"K1": -0.1}, "'K1' must be >= 0"),
        ({"xi": -0.01}, "'xi' must be >= 0"),
        ({"Cbxy": -1.0}, "'Cbxy' must be >= 0"),
        ({"Ct1": -1.0}, "'Ct1' must be >= 0"),
        ({"M1": -0.3}, "'M1' must be >= 0"),
        ({"Mb3": -2.0}, "'Mb3' must be >= 0"),
        ({"delta2": 1.5}, "'delta2' must be in [0, 1], got 1.5"),
        ({"delta4": -0.1}, "'delta4' must be in [0, 1]"),
        ({"rho": 1980.0}, "'rho' (sum of base radii, 1980.0) must be < 'l0'"),
        ({"l0": 1000.0}, "must be < 'l0' (centre distance, 1000.0)"),
        ({"omega": np.array([1.0, -2.0])}, "'omega' must be > 0, got -2.0"),
        ({"omega": "fast"}, "'omega': not a number"),
        ({"dynamic_phi": 0.5}, "'dynamic_phi' must be 0 or 1"),
        ({"harmonics": (1.0, 0.2)}, "'harmonics' has 2 entries but 'harmonic_phases' has 1"),
    ],
)
def test_bad_input(kwargs, fragment):
    with pytest.raises(ValueError) as err:
        GearParams(**kwargs)
    assert fragment in str(err.value)


def test_replace_checks():
    with pytest.raises(ValueError, match="'omega' must be > 0"):
        GearParams().replace(omega=-3.0)
    with pytest.raises(ValueError, match="unknown parameter"):
        GearParams().replace(nope=1.0)
