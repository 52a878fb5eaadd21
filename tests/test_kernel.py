"""The fused CPU step (`gearjax._kernel`, generated from the model's jaxpr) against the
JAX step; its tangent kernel; the FFI boundary's checks; the fallback."""

import ctypes
import math
import os
import re
import subprocess
import sys
import textwrap
import warnings
from importlib import metadata
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from reference_impl import random_state

import gearjax
from gearjax import GearParams, SolverSettings, _io, _kernel, _model
from gearjax._integrate import kernel_layout, phase_state, poincare_batch, resolve_kernel, tangent_period
from gearjax._kernel import _ffi
from gearjax._model import default_state, waveform_coefficients

CPU = jax.default_backend() == "cpu"
pytestmark = pytest.mark.skipif(not (CPU and _kernel.available()), reason="the fused kernel needs numba on a CPU")


def _batch(lanes, dtype="float64", seed=0, m=0, **fixed):
    rng = np.random.default_rng(seed)
    omega = rng.uniform(0.2, 3.0, lanes)
    p = GearParams(omega=omega, **fixed).broadcast((lanes,))
    p = jax.tree.map(lambda a: jnp.asarray(a, dtype), p)
    y = np.stack([random_state(rng, 0.5) for _ in range(lanes)])
    y[:, 0] += 1.0  # mostly engaged
    h = (2 * jnp.pi / p.omega) / 256
    c, s, ch, sh = phase_state(p, jnp.asarray(rng.uniform(0, 5), dtype), h)
    n = jnp.asarray(rng.integers(0, 4, lanes), jnp.int32)
    args = (p, waveform_coefficients(p), ch, sh, h)
    layout = _kernel.Layout.of(args)
    consts = layout.constants(args, n)
    rows = [jnp.asarray(y.T, dtype), c[None], s[None]]
    rows += [jnp.asarray(rng.normal(0, 1, (36, lanes)), dtype) for _ in range(m)]
    return _kernel.pack(jnp.concatenate(rows)), consts, n, layout


CASES = [
    {},
    {"eps": 0.0},
    {"eps": 0.3, "dynamic_phi": 0.0},
    {"harmonics": [1.0, 0.3, 0.1], "harmonic_phases": [0.0, 0.5, -1.0]},
]
IDS = ["reference", "exact-backlash", "fixed-phi", "three-harmonics"]


@pytest.mark.parametrize("fixed", CASES, ids=IDS)
def test_fused_step_equals_jax_step(fixed):
    y, consts, n, layout = _batch(48, **fixed)
    for it in (0, 1, 2):
        out = np.asarray(_kernel.fused_step(y, consts, it, layout))
        ref = np.asarray(_kernel.reference_step(y, consts, it, layout))
        assert_allclose(out, ref, rtol=0, atol=1e-14 * np.max(np.abs(ref)))
        # lanes whose step count is reached are held still, bit for bit
        held = np.asarray(it >= n)
        unpacked, before = np.asarray(_kernel.unpack(out)), np.asarray(_kernel.unpack(y))
        assert held.any() and (~held).any()
        assert_array_equal(unpacked[:, held], before[:, held])
        assert not np.allclose(unpacked[:34, ~held], before[:34, ~held])


@pytest.mark.parametrize("m", [0, 1])  # the kernels the sweeps and the analysis use
def test_several_steps_in_one_call_equal_single_steps(m):
    """`fused_steps`/`tangent_steps` from step 1 for 4 steps (lanes whose own counts end
    inside, before or after) equal four calls of one step each, to the last bit."""
    y, consts, n, layout = _batch(48, m=m, seed=3)
    one = (lambda z, i: _kernel.tangent_step(z, consts, i, layout, m)) if m else (
        lambda z, i: _kernel.fused_step(z, consts, i, layout))  # fmt: skip
    ref = y
    for i in range(1, 5):
        ref = one(ref, i)
    many = _kernel.tangent_steps(y, consts, 1, 4, layout, m) if m else _kernel.fused_steps(y, consts, 1, 4, layout)
    assert_array_equal(np.asarray(many), np.asarray(ref))
    assert np.any(np.asarray(n) > 1) and np.any(np.asarray(n) <= 1)  # some lanes stop inside


@pytest.mark.parametrize("kind", ["observe", "tangent4"])
def test_lanes_that_end_inside_a_call_are_held_to_the_bit(kind):
    """A block whose lanes end at different steps: the lanes are stepped together and the
    finished ones put back from the block's copy (the lane loop writes no select), so a
    lane that has taken its steps keeps its rows to the bit, in the observing kernel
    (which steps in place) and the 4-tangent one; the others follow the JAX step."""
    from gearjax import _observe

    m = 4 if kind == "tangent4" else 0
    y, consts, n, layout = _batch(48, m=m, seed=5)
    if kind == "observe":
        acc = jnp.asarray(np.random.default_rng(2).normal(0, 1, (3, _observe.N_ROWS, 16)))  # packed: 3 blocks
        y = jnp.concatenate([y, acc], axis=1)
        out = _kernel.observed_steps(y, consts, 0, 4, layout)
        ref = y
        for i in range(4):
            ref = _kernel.reference_observed_step(ref, consts, i, layout)
    else:
        out = _kernel.tangent_steps(y, consts, 0, 4, layout, m)
        ref = y
        for i in range(4):
            ref = _kernel.reference_tangent_step(ref, consts, i, layout, m)
    out, ref, before = (np.asarray(_kernel.unpack(a)) for a in (out, ref, y))
    n = np.asarray(n)
    assert (n == 0).any() and ((n > 0) & (n < 4)).any() and (n > 0).any()
    assert_array_equal(out[:, n == 0], before[:, n == 0])  # never stepped
    assert_allclose(out, ref, rtol=1e-11, atol=1e-11 * np.max(np.abs(ref)))
    for k in range(1, 4):  # stopped after k steps: the rows of the k-th, unchanged since
        one = _kernel.observed_steps(y, consts, 0, k, layout) if m == 0 else _kernel.tangent_steps(
            y, consts, 0, k, layout, m)  # fmt: skip
        assert_array_equal(out[:, n == k], np.asarray(_kernel.unpack(one))[:, n == k])


def test_depth_first_order_keeps_every_statement_after_its_operands():
    """The observing kernel's statements in the order its stores need them
    (`_source.depth_first`): the same statements, each after the ones it reads, every
    load before the first store (the kernel steps in place), and not the emitted order."""
    import ast

    from gearjax._kernel import _source

    lines = ["a = x * K0", "b = a + y", "c = x - K1", "d = c * b", "e = a * a"]
    order = _source.depth_first(lines, ["Yo[0 + l] = d", "Yo[16 + l] = e"])
    assert order == ["a = x * K0", "b = a + y", "c = x - K1", "d = c * b", "Yo[0 + l] = d", "e = a * a",
                     "Yo[16 + l] = e"]  # fmt: skip
    src = _source.step_source(_source.Spec(kernel_layout(GearParams().broadcast((16,)), "float64"), observe=True))
    lane = [ast.literal_eval(s.strip().rstrip(",")) for s in src.split("_LANE = (\n", 1)[1].split("\n)\n", 1)[0]
            .splitlines()]  # fmt: skip
    defined, first_store = set(), None
    for i, line in enumerate(lane):
        target, value = line.split(" = ", 1)
        names = {n.id for n in ast.walk(ast.parse(value).body[0].value) if isinstance(n, ast.Name)}
        assert not (names & {t.split(" = ", 1)[0] for t in lane[i:]} - defined), line  # operands written before
        if "[" in target:
            first_store = i if first_store is None else first_store
        else:
            defined.add(target)
            if "[" in value:
                assert first_store is None, f"a load after a store: {line}"
    assert len(set(lane)) == len(lane) and first_store < len(lane) - 100  # stores amid the arithmetic


def test_constants_layout_follows_the_pytree():
    """Every leaf of the step's arguments has its rows, in flatten order: the packed
    constants unpack to the very arguments."""
    y, consts, n, layout = _batch(32, harmonics=[1.0, 0.2], harmonic_phases=[0.0, 0.3])
    assert layout.rows == sum(math.prod(s) for s in layout.shapes) + 1
    assert len(layout.shapes) == len(jax.tree.leaves(GearParams())) + 2 + 3
    args, n_back = layout.arguments(_kernel.unpack(consts))
    assert_array_equal(np.asarray(n_back), np.asarray(n, float))
    assert_array_equal(np.asarray(args[0].harmonics[:, 1]), np.full(32, 0.2))
    assert_array_equal(np.asarray(args[1][1][:, 1]), np.full(32, 0.2 * np.sin(0.3)))


def test_no_physics_is_written_in_the_kernel_package():
    """The generated step comes from the jaxpr: the kernel package names no parameter."""
    root = Path(_kernel.__file__).parent
    text = "\n".join(p.read_text() for p in root.glob("*.py"))
    for name in ("Kbxy", "delta1", "P_full", "Kt1", "M1 *"):
        assert name not in text, name


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_fused_step_float32_stays_float32():
    y, consts, _, layout = _batch(32, dtype="float32")
    out = _kernel.fused_step(y, consts, 0, layout)
    assert out.dtype == jnp.float32
    ref = _kernel.reference_step(y, consts, 0, layout)
    assert_allclose(np.asarray(out), np.asarray(ref), rtol=0, atol=2e-6 * float(jnp.max(jnp.abs(ref))))
    body = _kernel.step_source(_kernel.Spec(layout)).split("def step")[1]
    assert "float64" not in body and not re.search(r"(?<![\w.])\d+\.\d+", body)


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_fused_step_jvp_runs_the_tangent_kernel_and_matches_jax():
    y, consts, _, layout = _batch(16)
    dy = jnp.ones_like(y) * 1e-3
    dc = jnp.zeros_like(consts).at[:, 0].set(1.0)  # d/d omega
    _, t_fused = jax.jvp(lambda a, b: _kernel.fused_step(a, b, 0, layout), (y, consts), (dy, dc))
    _, t_ref = jax.jvp(lambda a, b: _kernel.reference_step(a, b, 0, layout), (y, consts), (dy, dc))
    assert_allclose(np.asarray(t_fused), np.asarray(t_ref), rtol=1e-11, atol=1e-13)
    jaxpr = str(jax.make_jaxpr(lambda a, b: jax.jvp(lambda a, b: _kernel.fused_step(a, b, 0, layout),
                                                     (a, b), (dy, dc)))(y, consts))  # fmt: skip
    assert "tangent1c" in jaxpr


@pytest.mark.parametrize("m", [1, 4])  # the two groups tangent_period runs (tangent_group)
def test_tangent_step_equals_jvp_of_the_jax_step(m):
    y, consts, _, layout = _batch(32, m=m, seed=3)
    out = np.asarray(_kernel.tangent_step(y, consts, 1, layout, m))
    ref = np.asarray(_kernel.reference_tangent_step(y, consts, 1, layout, m))
    assert_allclose(out, ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref)))


def _tangent_problem():
    omega = np.array([0.4, 1.1, 1.93, 2.5, 2.9])  # 5 points: not a whole block
    p = GearParams(omega=omega).broadcast((5,))
    rng = np.random.default_rng(1)
    y = jnp.asarray(np.stack([random_state(rng, 0.3) for _ in range(5)]) + np.eye(34)[0])
    V = jnp.asarray(rng.normal(0, 1, (5, 34, 3)))
    return p, y, V


def _tangent_period(kernel):
    p, y, V = _tangent_problem()
    return jax.jit(lambda y, V: tangent_period(p, y, V, SolverSettings(kernel=kernel)))(y, V)


def test_tangent_period_fused_equals_jax():
    """One mesh period of 3 tangent vectors: the fused tangent kernel against `jax.jvp`
    of the JAX step."""
    (yf, Vf), (yj, Vj) = _tangent_period("fused"), _tangent_period("jax")
    assert_allclose(np.asarray(yf), np.asarray(yj), rtol=0, atol=1e-11)
    assert_allclose(np.asarray(Vf), np.asarray(Vj), rtol=1e-10, atol=1e-10 * float(np.max(np.abs(np.asarray(Vj)))))


def test_tangents_in_groups_equal_tangents_one_at_a_time():
    """The tangent kernel of 4 tangents (a monodromy matrix's 34 run as 9 groups, the last
    padded with zeros) gives each tangent as the kernel of one tangent does, to rounding:
    the same arithmetic per tangent, the state stepped once for the group."""
    from gearjax._integrate import tangent_group

    assert (tangent_group(1), tangent_group(2), tangent_group(3), tangent_group(34)) == (1, 1, 4, 4)
    p, y, V = _tangent_problem()
    V = jnp.concatenate([V, V[:, :, :2] * 0.5], axis=2)  # 5 tangents: a group of 4 and one padded
    settings = SolverSettings(kernel="fused")
    y5, V5 = tangent_period(p, y, V, settings)
    ones = [tangent_period(p, y, V[:, :, j : j + 1], settings) for j in range(5)]
    for j, (yj, Vj) in enumerate(ones):
        assert_allclose(np.asarray(yj), np.asarray(y5), rtol=0, atol=1e-14)
        assert_allclose(np.asarray(Vj[:, :, 0]), np.asarray(V5[:, :, j]), rtol=1e-13,
                        atol=1e-13 * float(np.max(np.abs(np.asarray(V5)))))  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("kernel", ["fused", "jax"])
def test_tangent_period_equals_jacfwd_of_the_jax_period(kernel):
    """`V1` is the Jacobian of the period map (`jax.jacfwd` of the JAX step) times `V`."""
    p, y, V = _tangent_problem()
    y1, V1 = _tangent_period(kernel)

    def period_map(y):  # (5, 34) -> (5, 34), the JAX step
        return poincare_batch(p, y, 0, 1, SolverSettings(kernel="jax"))[0][:, 0]

    J = np.asarray(jax.jit(jax.jacfwd(period_map))(y))  # (5, 34, 5, 34), block diagonal
    for i in range(5):
        Ji = J[i, :, i, :]
        assert_allclose(np.asarray(V1[i]), Ji @ np.asarray(V[i]), rtol=1e-10, atol=1e-10 * np.max(np.abs(Ji)))
    assert_allclose(np.asarray(y1), np.asarray(jax.jit(period_map)(y)), rtol=0, atol=1e-11)


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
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
    assert_array_equal(np.asarray(stj), np.asarray(stf))
    assert gearjax.STATUS_NAMES[int(stf[5])].startswith("diverged")
    assert int(np.sum(np.asarray(stf) != 0)) == 1
    ok = np.asarray(stf) == 0
    assert np.all(np.isnan(np.asarray(sf)[~ok][:, -1]))
    assert_allclose(np.asarray(sf)[ok], np.asarray(sj)[ok], rtol=0, atol=1e-11)
    assert_allclose(np.asarray(yf)[ok], np.asarray(yj)[ok], rtol=0, atol=1e-11)


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_a_change_to_the_model_reaches_both_steps(monkeypatch):
    """Patch `_model` (an extra restoring force on X): the JAX step and the generated
    kernel both follow it, and both differ from the unpatched model."""
    omega = np.linspace(0.5, 2.5, 20)
    p = jax.tree.map(jnp.asarray, GearParams(omega=omega).broadcast((20,)))
    y0 = default_state(p)

    def run(kernel):
        st = SolverSettings(kernel=kernel)
        assert resolve_kernel(st, p) == kernel
        return np.asarray(jax.jit(lambda p, y: poincare_batch(p, y, 3, 1, st, (0, 17)))(p, y0)[0])

    before = run("fused")
    original = _model.phase_vector_field

    def patched(y, p, sin_t, cos_t, wave=None, model="full"):
        out = original(y, p, sin_t, cos_t, wave, model)
        return out.at[17].add(-0.3 * y[0])

    monkeypatch.setattr(_model, "phase_vector_field", patched)
    fused, plain = run("fused"), run("jax")
    assert_allclose(fused, plain, rtol=0, atol=1e-11)
    assert np.max(np.abs(fused - before)) > 1e-3


def test_unknown_primitive_falls_back_to_the_jax_step(monkeypatch):
    original = _model.phase_vector_field

    def patched(y, p, sin_t, cos_t, wave=None, model="full"):
        out = original(y, p, sin_t, cos_t, wave, model)
        return out.at[17].add(1e-3 * jax.lax.erf(y[0]))  # erf: not in the emitter's table

    monkeypatch.setattr(_model, "phase_vector_field", patched)
    p = GearParams(omega=np.array([1.0, 2.0])).broadcast((2,))
    with pytest.warns(RuntimeWarning, match="primitive 'erf'.*using the JAX step"):
        assert resolve_kernel(SolverSettings(kernel="fused"), p) == "jax"
    with pytest.warns(RuntimeWarning):
        s, _, st = poincare_batch(p, default_state(p), 2, 1, SolverSettings())
    ref, _, _ = poincare_batch(p, default_state(p), 2, 1, SolverSettings(kernel="jax"))
    assert_array_equal(np.asarray(s), np.asarray(ref))


def test_traced_text_keeps_its_keys_ids_alive(monkeypatch):
    # CI once failed the test above: its patch was given the id of an earlier test's
    # patch, collected by then, and the trace cache (keyed by the model's ids) returned
    # the earlier jaxpr. An entry must keep the objects of its key alive, so that no
    # new object can take one of its ids.
    import gc
    import weakref

    spec = _kernel.Spec(kernel_layout(GearParams(), jnp.float64), 0)
    original = _model.phase_vector_field

    def patched(y, p, sin_t, cos_t, wave=None, model="full"):
        return original(y, p, sin_t, cos_t, wave, model).at[17].add(0.7 * jnp.sin(y[0]))

    monkeypatch.setattr(_model, "phase_vector_field", patched)
    assert "0.7" in _kernel.traced_text(spec)
    monkeypatch.undo()  # restores the model and forgets the patch
    alive = weakref.ref(patched)
    del patched
    gc.collect()
    assert alive() is not None
    assert "0.7" not in _kernel.traced_text(spec)


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_self_check_mismatch_falls_back(monkeypatch, tmp_path):
    """A kernel that disagrees with the JAX step on first use is not used, and the
    sweep file records the step that ran."""
    _kernel._self_check.cache_clear()
    # the comparison is remembered per source and machine: make it run here
    monkeypatch.setenv("GEARJAX_KERNEL_CHECK", "always")
    real = _kernel.reference_step
    monkeypatch.setattr(_kernel._reference, "reference_step", lambda y, c, it, lay: real(y, c, it, lay) * (1 + 1e-6))
    try:
        with pytest.warns(RuntimeWarning, match="differs from the JAX step"):
            r = gearjax.sweep(GearParams(), {"omega": [1.0, 2.0]}, n_transient=1, n_record=1,
                              path=tmp_path / "a.h5", execution=gearjax.Execution(progress=False))  # fmt: skip
        assert _io.read_sweep(tmp_path / "a.h5")["settings"].kernel == "jax"
        assert np.all(r.status == 0)
    finally:
        monkeypatch.undo()
        _kernel._self_check.cache_clear()


@pytest.mark.slow
def test_float32_observing_kernel_passes_its_check(monkeypatch, tmp_path):
    """The observing kernel's accumulator rows start at zero: its check compares in
    float64, so a float32 sweep with the mesh measures keeps the fused kernel (the check
    once divided 0 by 1e-300, which is 0 in float32)."""
    _kernel._self_check.cache_clear()
    monkeypatch.setenv("GEARJAX_KERNEL_CHECK", "always")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            settings = SolverSettings(dtype="float32")
            assert resolve_kernel(settings, GearParams(), jnp.float32, observe=True) == "fused"
            gearjax.sweep(GearParams(), {"omega": [1.0, 2.0]}, n_transient=2, n_record=2, settings=settings,
                          path=tmp_path / "f32.h5", execution=gearjax.Execution(progress=False))  # fmt: skip
        assert _io.read_sweep(tmp_path / "f32.h5")["settings"].kernel == "fused"
    finally:
        monkeypatch.undo()
        _kernel._self_check.cache_clear()


def _target(layout):
    name, _ = _kernel.load(_kernel.Spec(layout))
    return name


@pytest.mark.parametrize("bad", ["rows", "blocks", "dtype", "count", "result", "steps"])
def test_ffi_boundary_rejects_bad_calls(bad):
    """Wrong shapes, dtypes or argument counts fail the call with the handler's own
    error, before any buffer is read."""
    y, consts, _, layout = _batch(32)
    name = _target(layout)
    it = jnp.asarray([0, 1], jnp.int32)  # the first step and the number of steps
    out = jax.ShapeDtypeStruct(y.shape, y.dtype)
    args = (y, consts, it)
    if bad == "rows":
        args = (y, consts[:, :-1], it)
    elif bad == "blocks":
        args = (y, consts[:1], it)
    elif bad == "dtype":
        args = (y, consts.astype(jnp.float32), it)
    elif bad == "count":
        args = (y, it)
    elif bad == "result":
        out = jax.ShapeDtypeStruct((2, 35, _kernel.W), y.dtype)
    elif bad == "steps":  # a bare step index, as before the kernel took several steps
        args = (y, consts, jnp.asarray(0, jnp.int32))
    with pytest.raises(Exception, match="gearjax kernel: "):
        jax.block_until_ready(jax.ffi.ffi_call(name, out)(*args))


def test_ffi_mirrors_match_the_header():
    _ffi.check_header()
    text = _ffi.header_path().read_text()
    with pytest.raises(_ffi.HeaderMismatch, match="XLA_FFI_Buffer"):
        _ffi.check_header(text.replace("  int64_t rank;", "  int64_t ndim;"))
    with pytest.raises(_ffi.HeaderMismatch, match="version 1.0"):
        _ffi.check_header(re.sub(r"XLA_FFI_API_MAJOR \d+", "XLA_FFI_API_MAJOR 1", text).replace(
            f"XLA_FFI_API_MINOR {_ffi.API_MINOR}", "XLA_FFI_API_MINOR 0"))  # fmt: skip


def test_ffi_mirror_offsets_equal_the_c_compiler(tmp_path):
    """The ctypes mirrors' offsets and sizes, against a C compiler reading c_api.h."""
    cc = next((c for c in ("cc", "gcc", "clang") if subprocess.run(["which", c], capture_output=True).returncode == 0),
              None)  # fmt: skip
    if cc is None or _ffi.header_path() is None:
        pytest.skip("no C compiler or no FFI header")
    lines = ["#include <stdio.h>", "#include <stddef.h>", '#include "xla/ffi/api/c_api.h"', "int main(void) {"]
    expect = []
    for m in _ffi.MIRRORS:
        for f, _ in m._fields_:
            lines.append(f'printf("%zu\\n", offsetof({m.__name__}, {f}));')
            expect.append(getattr(m, f).offset)
        lines.append(f'printf("%zu\\n", {m.__name__}_STRUCT_SIZE + 0);' if m.__name__ != "XLA_FFI_Api"
                     else 'printf("%zu\\n", (size_t)0);')  # fmt: skip
        expect.append(_ffi.struct_size(m) if m.__name__ != "XLA_FFI_Api" else 0)
    lines.append("return 0; }")
    src = tmp_path / "offsets.c"
    src.write_text("\n".join(lines))
    exe = tmp_path / "offsets"
    include = str(Path(jax.ffi.include_dir()))
    subprocess.run([cc, "-I", include, str(src), "-o", str(exe)], check=True, capture_output=True)
    got = [int(v) for v in subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()]
    assert got == expect
    assert ctypes.sizeof(ctypes.c_void_p) == 8


def test_supported_versions_are_pinned_and_installed():
    """pyproject.toml pins jax, jaxlib and numba to the ranges the FFI mirrors were
    tested with, and the installed versions are inside them."""
    from packaging.requirements import Requirement
    from packaging.version import Version

    text = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text()
    deps = re.search(r"dependencies = \[(.*?)\]", text, flags=re.S).group(1)
    reqs = {r.name: r for r in (Requirement(d) for d in re.findall(r'"([^"]+)"', deps))}
    for name in ("jax", "jaxlib", "numba"):
        spec = reqs[name].specifier
        assert any(s.operator == "<" for s in spec), f"{name} has no upper bound"
        assert Version(metadata.version(name)) in spec, (name, metadata.version(name), str(spec))


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_forward_derivative_through_fused_poincare():
    """d(X at the section)/d(omega) through the fused kernel, against central differences."""
    settings = SolverSettings(kernel="fused")

    def x_end(om):
        p = GearParams(omega=1.3).replace(omega=om)
        s, _, _ = gearjax.poincare_point(p, default_state(GearParams()), 3, 1, settings, (0,))
        return s[0, 0]

    d = jax.jacfwd(x_end)(1.3)
    fd = (x_end(1.3 + 1e-5) - x_end(1.3 - 1e-5)) / 2e-5
    assert_allclose(float(d), float(fd), rtol=0, atol=1e-6 * max(1.0, abs(float(fd))))


def test_kernel_setting_is_checked():
    with pytest.raises(ValueError, match="kernel must be"):
        SolverSettings(kernel="numba")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert resolve_kernel(SolverSettings()) == "fused"
    assert resolve_kernel(SolverSettings(kernel="jax")) == "jax"
    assert not SolverSettings(kernel="jax").fused


def test_kernel_compilation_is_locked_across_processes(tmp_path):
    # while one process compiles a kernel it holds the kernel's lock file, which
    # another open of it (another process, or here another file description) cannot take
    fcntl = pytest.importorskip("fcntl")
    from gearjax._kernel._compile import _locked

    lock = tmp_path / "k.lock"
    with _locked(lock), open(lock, "a") as other:
        with pytest.raises(BlockingIOError):
            fcntl.flock(other, fcntl.LOCK_EX | fcntl.LOCK_NB)
    with open(lock, "a") as other:
        fcntl.flock(other, fcntl.LOCK_EX | fcntl.LOCK_NB)  # released afterwards


def test_a_passed_check_is_remembered_per_source_and_machine(monkeypatch):
    # the comparison with the JAX step runs once per kernel source and machine (a
    # marker beside the kernel's file); GEARJAX_KERNEL_CHECK=always runs it every time
    from gearjax._kernel import _check

    spec = _kernel.Spec(kernel_layout(GearParams(), "float64"))
    _check.check(spec)  # compiles if needed, leaves the marker
    _, module = _kernel.load(spec)
    marker = _check._checked_marker(module)
    assert marker.read_text() == _check._machine()
    calls = []
    monkeypatch.setattr(_check, "_self_check", lambda *a: calls.append(a))
    _check.check(spec)
    assert calls == []
    monkeypatch.setenv("GEARJAX_KERNEL_CHECK", "always")
    _check.check(spec)
    assert len(calls) == 1
    monkeypatch.delenv("GEARJAX_KERNEL_CHECK")
    marker.write_text("another machine")  # other versions or CPU: compared again
    _check.check(spec)
    assert len(calls) == 2 and marker.read_text() == _check._machine()


def test_lane_statements_are_written_as_llvm_ir():
    """The kernels' lane bodies go through `_lanecode` (not numba's front end), and the
    translator keeps numba's semantics: IEEE arithmetic, NaN-propagating max/min,
    ordered comparisons (`!=` unordered), selects, sqrt/abs, conversions, loads/stores."""
    from numba import njit

    from gearjax._kernel import _lanecode, _source

    lay = kernel_layout(GearParams(), "float64")
    for spec in (_kernel.Spec(lay), _kernel.Spec(lay, observe=True), _kernel.Spec(lay, 1)):
        src = _source._outside_traces(_source.module_source, spec)
        assert "_lane(C, " in src and "lane_intrinsic(_LANE" in src, spec.tag
    lines = [
        "a = X[l]",
        "b = X[l + 4]",
        "m = _fmax(a, b)",
        "n = _fmin(a, b)",
        "c = a != b",
        "g = a > b",
        "s = _sel(g, np.sqrt(abs(a)), -b)",
        "d = (a * b + K0) / b - a",
        "Y[l] = m",
        "Y[l + 4] = n",
        "Y[l + 8] = _sel(c & g, K1, s)",
        "Y[l + 12] = d",
    ]
    consts = {"K0": np.float64(0.5), "K1": np.float64(7.0)}
    assert _lanecode.translatable(lines, ("X", "Y"), ("l",), consts, "float64")
    assert not _lanecode.translatable(["a = np.exp(X[l])"], ("X",), ("l",), consts, "float64")
    assert not _lanecode.translatable(["a = b"], ("X",), ("l",), consts, "float64")
    lane = _lanecode.lane_intrinsic(tuple(lines), ("X", "Y"), ("l",), consts, "float64")

    @njit
    def run(X, Y):
        for l in range(4):
            lane(X, Y, l)

    X = np.array([1.0, np.nan, -4.0, 2.0, 3.0, 1.0, np.nan, -1.0])
    Y = np.full(16, -99.0)
    run(X, Y)
    a, b = X[:4], X[4:]
    with np.errstate(invalid="ignore"):
        g = a > b
        s = np.where(g, np.sqrt(np.abs(a)), -b)
        expect = np.concatenate([np.maximum(a, b), np.minimum(a, b), np.where((a != b) & g, 7.0, s),
                                 (a * b + 0.5) / b - a])  # fmt: skip
    assert_array_equal(Y, expect)


def test_a_lane_statement_without_translation_keeps_numba_statements(monkeypatch):
    """A model whose step holds an operation the translator does not write (here `exp`)
    gets its lane body as numba source, as before."""
    from gearjax._kernel import _source

    original = _model.phase_vector_field

    def patched(y, p, sin_t, cos_t, wave=None, model="full"):
        return original(y, p, sin_t, cos_t, wave, model).at[17].add(1e-3 * jnp.exp(y[0]))

    monkeypatch.setattr(_model, "phase_vector_field", patched)
    src = _source.step_source(_kernel.Spec(kernel_layout(GearParams(), "float64")))
    assert "_lane(" not in src and "np.exp(" in src


def test_prefetch_skips_compiled_kernels_and_can_be_switched_off(monkeypatch):
    from gearjax._kernel import _compile

    spec = _kernel.Spec(kernel_layout(GearParams(), "float64"))
    _kernel.load(spec)  # compiled (or loaded) here: nothing to prefetch
    before = dict(_compile._PREFETCHED)
    _kernel.prefetch(spec)
    assert _compile._PREFETCHED == before
    monkeypatch.setenv("GEARJAX_KERNEL_PREFETCH", "0")
    _kernel.prefetch(_kernel.Spec(kernel_layout(GearParams(), "float32")))
    assert _compile._PREFETCHED == before


@pytest.mark.slow
def test_prefetch_compiles_in_another_process(tmp_path):
    """A kernel prefetched in a fresh kernel folder is compiled by a build process into
    numba's cache, and the load that follows uses it (and waits for it). In a new
    process: in this one another test may have loaded the same kernel already (then
    there is rightly nothing to prefetch)."""
    code = textwrap.dedent("""
        import os
        from pathlib import Path
        from gearjax import GearParams, _kernel
        from gearjax._integrate import kernel_layout
        from gearjax._kernel import _compile
        spec = _kernel.Spec(kernel_layout(GearParams(), "float32"))
        _kernel.prefetch(spec)
        here = Path(os.environ["GEARJAX_KERNEL_DIR"])
        (path, proc), = [(p, q) for p, q in _compile._PREFETCHED.items() if p.parent == here]
        assert proc.wait(timeout=600) == 0 and _compile._in_numba_cache(path)
        name, module = _kernel.load(spec)
        assert path not in _compile._PREFETCHED and module.__file__ == str(path)
        print("PREFETCHED")
    """)
    env = {**os.environ, "GEARJAX_KERNEL_DIR": str(tmp_path)}
    env.pop("GEARJAX_KERNEL_PREFETCH", None)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=900)
    assert out.returncode == 0 and "PREFETCHED" in out.stdout, out.stderr[-3000:]


def test_the_traced_step_is_kept_on_disk_while_the_model_is_as_defined(tmp_path, monkeypatch):
    """A new process reads the kernel's traced step (its source's key) from the kernel
    folder instead of tracing it again, unless a name of the model's modules was
    patched: then it traces the patched model."""
    from gearjax._kernel import _source

    monkeypatch.setenv("GEARJAX_KERNEL_DIR", str(tmp_path))
    spec = _kernel.Spec(kernel_layout(GearParams(), jnp.float64), 0)
    text = _source._stored_text(spec)  # traced, and written
    (kept,) = (tmp_path / "traced").glob("*.txt")
    assert kept.read_text() == text == str(_source.traced(spec))

    def no_trace(spec):
        raise AssertionError("traced again")

    monkeypatch.setattr(_source, "traced", no_trace)
    assert _source._stored_text(spec) == text  # read, not traced
    f = _model.phase_vector_field
    monkeypatch.setattr(_model, "phase_vector_field", lambda *args: f(*args))
    assert _source._text_path(spec) is None
    with pytest.raises(AssertionError, match="traced again"):
        _source._stored_text(spec)  # a patched model is traced
    monkeypatch.undo()
    assert _source._text_path(spec) is not None  # put back: as defined again


def test_the_lane_width_is_part_of_every_key_of_what_is_kept(monkeypatch):
    """A kernel's stored source and an exported program are written for one lane width
    (GEARJAX_KERNEL_WIDTH): another width must not be served them (it was: a buffer of
    the wrong dimensions)."""
    from gearjax._kernel import _compile, _layout
    from gearjax._orbits import _cacheable

    before = (_compile._generator_version(), _cacheable._kernel_environment())
    _compile._generator_version.cache_clear()
    monkeypatch.setattr(_layout, "W", _layout.W // 2)
    try:
        after = (_compile._generator_version(), _cacheable._kernel_environment())
    finally:
        _compile._generator_version.cache_clear()
    assert before[0] != after[0] and before[1] != after[1]
