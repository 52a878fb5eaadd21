"""The fused CPU step (`gearjax._kernel`, `FusedGearRK4`) against the JAX step."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from reference_impl import random_state

import gearjax
from gearjax import GearParams, SolverSettings, _io, _kernel
from gearjax._model import default_state, waveform_coefficients
from gearjax._solve import phase_state, poincare_batch


def _batch(lanes, dtype="float64", seed=0, **fixed):
    rng = np.random.default_rng(seed)
    omega = rng.uniform(0.2, 3.0, lanes)
    p = GearParams(omega=omega, **fixed).broadcast((lanes,))
    p = jax.tree.map(lambda a: jnp.asarray(a, dtype), p)
    y = np.stack([random_state(rng, 0.5) for _ in range(lanes)])
    y[:, 0] += 1.0  # mostly engaged
    h = (2 * jnp.pi / p.omega) / 256
    c, s, ch, sh = phase_state(p, jnp.asarray(rng.uniform(0, 5), dtype), h)
    n = jnp.asarray(rng.integers(0, 4, lanes), jnp.int32)
    consts = _kernel.constants(p, waveform_coefficients(p), ch, sh, h, n)
    state = _kernel.pack(jnp.concatenate([jnp.asarray(y.T, dtype), c[None], s[None]]))
    return state, consts, n


@pytest.mark.parametrize(
    "fixed",
    [
        {},
        {"eps": 0.0},
        {"eps": 0.3, "dynamic_phi": 0.0},
        {"harmonics": [1.0, 0.3, 0.1], "harmonic_phases": [0.0, 0.5, -1.0]},
    ],
    ids=["reference", "exact-backlash", "fixed-phi", "three-harmonics"],
)
def test_fused_step_equals_jax_step(fixed):
    y, consts, n = _batch(48, **fixed)
    for it in (0, 1, 2):
        out = _kernel.fused_step(y, consts, it)
        ref = _kernel.reference_step(y, consts, it)
        scale = float(jnp.max(jnp.abs(ref)))
        assert float(jnp.max(jnp.abs(out - ref))) <= 1e-14 * scale
        # lanes whose step count is reached are held still, bit for bit
        held = np.asarray(it >= n)
        unpacked, before = np.asarray(_kernel.unpack(out)), np.asarray(_kernel.unpack(y))
        assert held.any() and (~held).any()
        assert np.array_equal(unpacked[:, held], before[:, held])
        assert not np.allclose(unpacked[:34, ~held], before[:34, ~held])


def test_fused_step_float32_stays_float32():
    y, consts, _ = _batch(32, dtype="float32")
    out = _kernel.fused_step(y, consts, 0)
    assert out.dtype == jnp.float32
    ref = _kernel.reference_step(y, consts, 0)
    assert float(jnp.max(jnp.abs(out - ref))) <= 2e-6 * float(jnp.max(jnp.abs(ref)))
    # the generated float32 source has no float64 literal in the step
    src = _kernel.module_source(1, "float32").split("_HANDLER")[0].split("@intrinsic")[0]
    body = src.split("def step")[1]
    assert "0.5" not in body and "F_0_5" in body


def test_fused_step_jvp_matches_jax():
    y, consts, _ = _batch(16)
    dy = jnp.ones_like(y) * 1e-3
    dc = jnp.zeros_like(consts).at[:, 0].set(1.0)  # d/d omega
    _, t_fused = jax.jvp(lambda a, b: _kernel.fused_step(a, b, 0), (y, consts), (dy, dc))
    _, t_ref = jax.jvp(lambda a, b: _kernel.reference_step(a, b, 0), (y, consts), (dy, dc))
    assert jnp.allclose(t_fused, t_ref, rtol=1e-12, atol=1e-14)


def test_poincare_batch_fused_equals_jax():
    """The whole period loop, both kernels: equal to rounding at every lane, padding and
    statuses included (37 lanes: not a whole number of blocks; one lane diverges)."""
    omega = np.linspace(0.3, 2.6, 37)
    F_M = np.full(37, 0.0133579)
    F_M[5] = 1e12  # drives lane 5 past the divergence bound at once
    p = jax.tree.map(jnp.asarray, GearParams(omega=omega, F_M=F_M).broadcast((37,)))
    y0 = default_state(p)
    out = {}
    for kernel in ("jax", "fused"):
        st = SolverSettings(kernel=kernel)
        out[kernel] = jax.jit(lambda p, y: poincare_batch(p, y, 6, 3, st, (0, 17, 30)))(p, y0)
    (sj, yj, stj), (sf, yf, stf) = out["jax"], out["fused"]
    assert sf.shape == sj.shape == (37, 3, 3) and yf.shape == (37, 34)
    assert np.array_equal(np.asarray(stj), np.asarray(stf))
    assert int(stf[5]) != 0 and int(np.sum(np.asarray(stf) != 0)) == 1
    ok = np.asarray(stf) == 0
    assert np.all(np.isnan(np.asarray(sf)[~ok][:, -1]))
    assert np.allclose(np.asarray(sf)[ok], np.asarray(sj)[ok], rtol=0, atol=1e-11)
    assert np.allclose(np.asarray(yf)[ok], np.asarray(yj)[ok], rtol=0, atol=1e-11)


def test_forward_derivative_through_fused_poincare():
    """d(X at the section)/d(omega) through the fused kernel, against central differences."""
    settings = SolverSettings(kernel="fused")

    def x_end(om):
        p = GearParams(omega=1.3).replace(omega=om)
        s, _, _ = gearjax.poincare_point(p, default_state(GearParams()), 3, 1, settings, (0,))
        return s[0, 0]

    d = jax.jacfwd(x_end)(1.3)
    fd = (x_end(1.3 + 1e-5) - x_end(1.3 - 1e-5)) / 2e-5
    assert abs(float(d) - float(fd)) <= 1e-6 * max(1.0, abs(float(fd)))


def test_kernel_setting_is_checked():
    with pytest.raises(ValueError, match="kernel must be"):
        SolverSettings(kernel="numba")
    assert SolverSettings().fused == (jax.default_backend() == "cpu")
    assert not SolverSettings(kernel="jax").fused


def test_sweep_with_either_kernel(tmp_path):
    """A sweep gives the same result with the fused and the JAX step, and its file
    records which was asked for."""
    omegas = np.linspace(0.4, 2.8, 21)
    results = {}
    for kernel in ("fused", "jax"):
        results[kernel] = gearjax.sweep(
            GearParams(), {"omega": omegas}, n_transient=8, n_record=3, components=["X", "dX"],
            settings=SolverSettings(kernel=kernel), path=tmp_path / f"{kernel}.h5", progress=False,
        )  # fmt: skip
    a, b = results["fused"].poincare, results["jax"].poincare
    assert a.shape == (21, 3, 2)
    assert np.allclose(a, b, rtol=0, atol=1e-10)
    assert _io.read_sweep(tmp_path / "jax.h5")["settings"].kernel == "jax"
