"""Exported programs (gearjax/_orbits/_cacheable.py): a new process runs the program that
an earlier one exported, without tracing it, and gets the same numbers; anything a
trace depends on changes the key; a damaged file is exported again."""

import json
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gearjax
from gearjax._kernel._compile import _kernel_dir
from gearjax._orbits import _cacheable

# Each run: one orbit and its multipliers (the JAX step), the margin's derivative (the
# searches' derivative program), the orbit's measures (a module as output), and the
# analysis of 16 points (the fused kernels).
RUN = """
import json, sys
import numpy as np
import jax
jax.config.update("jax_enable_x64", True)
import gearjax as gj
from gearjax._orbits import _cacheable
exported = []
if sys.argv[1] == "load":  # no trace may happen: every program must come from the files
    class Traced(BaseException):  # not an Exception: the store's fallbacks do not catch it
        pass
    def _no_export(*a, **k):
        raise Traced("traced again")
    _cacheable._export = _no_export
S = gj.SolverSettings(min_steps_per_period=32, max_step=0.5)
P = gj.GearParams(omega=2.4, eps=0.05)
orb = gj.periodic_orbit(P, settings=S)
g = jax.grad(gj.stability_margin)(P, settings=S)
m = gj.orbit_measures(P, settings=S)  # an equinox module out of an exported program
pts = P.replace(omega=np.linspace(2.0, 2.6, 16))
s, y, st = gj.poincare_batch(pts, np.zeros((16, 34)), 40, 8, S)
an = gj.analyse_points(pts, np.asarray(s), np.asarray(y), np.asarray(st), settings=S,
                       options=gj.AnalysisOptions(n_lyapunov=8, max_newton_period=2))
out = dict(mu=np.abs(np.asarray(orb.multipliers)).tolist(), g=float(g.omega), rms=float(m.mesh_force_rms),
           mult=np.nan_to_num(an["max_multiplier"]).tolist(), motion=np.asarray(an["motion"]).tolist(),
           programs=len(_cacheable._PROGRAMS))
print("RESULT " + json.dumps(out))
"""


def _run(mode, cache, extra_env=None):
    env = {**os.environ, "GEARJAX_CACHE_DIR": str(cache), "GEARJAX_KERNEL_DIR": str(_kernel_dir())}
    env.update(extra_env or {})
    env.pop("GEARJAX_NO_CACHE", None)
    if jax.config.jax_compilation_cache_dir is not None:
        env["JAX_COMPILATION_CACHE_DIR"] = str(jax.config.jax_compilation_cache_dir)
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(RUN), mode], capture_output=True, text=True,
                         env=env, timeout=900)  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    line = [x for x in out.stdout.splitlines() if x.startswith("RESULT ")][-1]
    return json.loads(line[len("RESULT "):])


class Traced(BaseException):
    """Raised by a patched exporter: not an `Exception`, so that the store's fallbacks
    (which trace as usual when exporting fails) do not swallow it."""


def test_programs_load_from_their_files_untraced(tmp_path, monkeypatch):
    """In this process: the programs exported by a first call, forgotten, are loaded
    from their files by the second (exporting again would raise) with the same numbers."""
    import gearjax._cache as cache

    monkeypatch.setattr(cache, "cache_root", lambda: tmp_path)
    S = gearjax.SolverSettings(min_steps_per_period=32, max_step=0.5)
    P = gearjax.GearParams(omega=2.4, eps=0.05)

    def run():  # the orbit and its settling (the derivative programs: the slow test below)
        return np.asarray(gearjax.periodic_orbit(P, settings=S).multipliers)

    saved = dict(_cacheable._PROGRAMS)  # other tests' programs, in memory: put back after
    _cacheable._PROGRAMS.clear()
    try:
        first = run()
        assert len(list((tmp_path / "programs").glob("*.jaxexport"))) >= 2
        _cacheable._PROGRAMS.clear()

        def no_export(*args, **kwargs):
            raise Traced("traced again")

        monkeypatch.setattr(_cacheable, "_export", no_export)
        second = run()
    finally:
        _cacheable._PROGRAMS.clear()
        _cacheable._PROGRAMS.update(saved)
    np.testing.assert_allclose(second, first, rtol=1e-12)


@pytest.mark.slow  # three new processes, each tracing or loading every program (40 s)
def test_a_new_process_runs_the_exported_programs_untraced(tmp_path):
    first = _run("export", tmp_path)
    files = sorted((tmp_path / "programs").glob("*.jaxexport"))
    assert len(files) >= 4, files  # settle, the orbit, the margin's derivative, the analysis' batches
    targets = [_cacheable._load(f)[2] for f in files]
    assert any(t and all(n.startswith("gearjax_") for n in t) for t in targets)  # the analysis' fused kernels
    second = _run("load", tmp_path)  # tracing any of them raises there
    assert second["programs"] == first["programs"]
    np.testing.assert_allclose(second["mu"], first["mu"], rtol=1e-12)
    np.testing.assert_allclose(second["g"], first["g"], rtol=1e-10)
    np.testing.assert_allclose(second["rms"], first["rms"], rtol=1e-12)
    np.testing.assert_allclose(second["mult"], first["mult"], rtol=1e-10)
    assert second["motion"] == first["motion"]
    # A damaged file is exported again, not trusted.
    for f in files:
        f.write_bytes(b"not a program")
    third = _run("export", tmp_path)
    np.testing.assert_allclose(third["mu"], first["mu"], rtol=1e-12)
    assert all(f.stat().st_size > 1000 for f in files)


def test_the_key_names_what_a_trace_depends_on(monkeypatch):
    t = jax.tree.structure((0, 0))
    a, b = np.zeros(3), np.zeros(4)
    base = _cacheable._key("f", t, [1.0], [a])
    assert base == _cacheable._key("f", t, [1.0], [np.ones(3)])  # values do not count
    assert base != _cacheable._key("f", t, [1.0], [b])  # shapes do
    assert base != _cacheable._key("f", t, [1.0], [a.astype(np.float32)])  # dtypes do
    assert base != _cacheable._key("f", t, [2.0], [a])  # static leaves do
    assert base != _cacheable._key("g", t, [1.0], [a])  # and the function
    assert _cacheable._key("f", t, [lambda x: x], [a]) is None  # a closure has no stable name

    # A replaced model function (a test's monkeypatch, a user's experiment) is another program.
    from gearjax import _model

    monkeypatch.setattr(_model, "phase_vector_field", lambda *args: _model.phase_vector_field(*args))
    assert base != _cacheable._key("f", t, [1.0], [a])


def test_no_store_under_a_transformation_or_with_the_caches_off(monkeypatch):
    P = gearjax.GearParams(omega=2.4, eps=0.05)
    S = gearjax.SolverSettings(min_steps_per_period=32, max_step=0.5)
    eager = gearjax.settle(P, n_periods=3, settings=S)
    jitted = jax.jit(lambda p: gearjax.settle(p, n_periods=3, settings=S))(P)  # traced: the plain path
    np.testing.assert_allclose(jitted, eager, rtol=1e-12)
    monkeypatch.setenv("GEARJAX_NO_CACHE", "1")
    assert _cacheable.program_dir() is None


@pytest.mark.parametrize("name", ["gearjax_nope_0123456789abcdef", "not a kernel"])
def test_a_missing_kernel_is_not_registered(name):
    from gearjax import _kernel

    assert not _kernel.register_checked(name)


@pytest.mark.parametrize(("value", "off"), [("", False), ("0", False), ("false", False), ("1", True), ("yes", True)])
def test_no_cache_values(monkeypatch, value, off):
    from gearjax._cache import caches_off

    monkeypatch.setenv("GEARJAX_NO_CACHE", value)
    assert caches_off() is off


def test_a_prefetched_program_is_ready_for_its_call(tmp_path, monkeypatch):
    """`prefetch` gets a call's program ready on another thread (here: traced, exported
    and compiled); the call then neither traces nor compiles, and gives what the call
    alone gives. `GEARJAX_PREFETCH=0` starts nothing."""
    from test_latency import COMPILE, TRACE, Events

    import gearjax._cache as cache

    monkeypatch.setattr(cache, "cache_root", lambda: tmp_path)

    @jax.jit
    def f(x, y):
        return jnp.sin(x) @ y + 1.0

    name = f"tests.test_programs.prefetched_{tmp_path.name}"  # a program no other test has
    g = _cacheable.exported(f, name)
    x, y = np.linspace(0.0, 1.0, 7), np.linspace(1.0, 2.0, 7)
    monkeypatch.setenv("GEARJAX_PREFETCH", "0")
    g.prefetch(np.zeros(7), np.zeros(7))
    assert name not in _cacheable._INFLIGHT
    monkeypatch.delenv("GEARJAX_PREFETCH")
    g.prefetch(np.zeros(7), np.zeros(7))  # values do not matter: structure and shapes do
    thread = _cacheable._INFLIGHT[name]
    thread.join()
    assert len(list(tmp_path.glob("programs/*.jaxexport"))) == 1
    events = Events()
    events.on = True
    try:
        out = jax.block_until_ready(g(x, y))
    finally:
        events.on = False
    seen = {k: v for k, v in events.count.items() if k in (TRACE, COMPILE)}
    assert seen == {}, seen
    assert name not in _cacheable._INFLIGHT  # the call took the finished thread off
    np.testing.assert_allclose(out, np.sin(x) @ y + 1.0, rtol=1e-14)
    g.prefetch(np.zeros(7), np.zeros(7))  # ready: nothing to start
    assert name not in _cacheable._INFLIGHT
    if len(jax.devices()) > 1:  # arguments on another device than the prefetch's: JAX's own dispatch
        x1, y1 = jax.device_put((x, y), jax.devices()[1])
        out1 = g(x1, y1)
        np.testing.assert_allclose(out1, out, rtol=1e-14)
        assert out1.devices() == {jax.devices()[1]}
