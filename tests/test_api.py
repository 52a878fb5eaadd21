"""The public API's conventions: results as an enumeration, read-only tables, what
importing gearjax does to JAX, names, exports, version."""

import os
import re
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import diffrax
import numpy as np
import pytest
from numpy.testing import assert_array_equal

import gearjax
from gearjax import RESULTS, STATUS_CODES, STATUS_NAMES, GearParams, SolverSettings

ROOT = Path(__file__).resolve().parents[1]


def test_results_extend_diffrax_and_codes_round_trip():
    assert RESULTS.promote(diffrax.RESULTS.max_steps_reached) == RESULTS.max_steps_reached
    assert RESULTS[RESULTS.diverged].startswith("A state entry grew past")
    codes = np.arange(len(STATUS_CODES))
    back = gearjax.status_code(gearjax.status_result(codes))
    assert_array_equal(np.asarray(back), codes)
    # the int8 codes that files hold, and their printed names, are unchanged
    assert [STATUS_NAMES[k] for k in range(5)] == ["ok", "non-finite state",
                                                   "diverged (|state| above the divergence bound)",
                                                   "step limit reached", "solver failed"]  # fmt: skip
    assert int(gearjax.status_code(diffrax.RESULTS.internal_error)) == 4


def test_orbit_result_and_mesh_period():
    orbit = gearjax.simulate(GearParams(omega=2.0), n_periods=2, samples_per_period=4)
    assert orbit.result == RESULTS.successful
    np.testing.assert_allclose(float(orbit.mesh_period), np.pi, rtol=1e-15)
    with pytest.warns(DeprecationWarning):
        assert float(orbit.period) == float(orbit.mesh_period)


def test_reference_tables_are_read_only():
    with pytest.raises(TypeError):
        gearjax.REFERENCE["omega"] = 2.0
    with pytest.raises(TypeError):
        gearjax.DESCRIPTIONS["omega"] = "x"
    assert dict(gearjax.REFERENCE)["omega"] == 1.0


def test_min_steps_per_period_and_its_old_name():
    st = SolverSettings(min_steps_per_period=300)
    assert int(st.steps(10.0)) == 300
    with pytest.warns(DeprecationWarning):
        old = SolverSettings(steps_per_period=300)
    assert old == st
    with pytest.raises(ValueError, match="min_steps_per_period must be a positive integer"):
        SolverSettings(min_steps_per_period=0)


def test_solvers_named_in_the_readme_are_exported():
    text = (ROOT / "README.md").read_text()
    names = set(re.findall(r"`(\w*RK4)`", text))
    assert {"GearRK4", "FusedGearRK4"} <= names
    for name in names | {"SolverSettings", "RK4"}:
        assert hasattr(gearjax, name), name


def test_version_from_the_package_metadata():
    assert gearjax.__version__ == metadata.version("gearjax")


def _devices(env):
    code = "import os, gearjax, jax; print(len(jax.devices()), os.environ.get('XLA_FLAGS'))"
    env = {**{k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "GEARJAX_HOST_DEVICES")}, **env}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    n, flags = out.stdout.split(maxsplit=1)
    return int(n), flags.strip()


def test_import_respects_the_users_xla_flags():
    n, flags = _devices({"XLA_FLAGS": "--xla_force_host_platform_device_count=1 --xla_cpu_use_thunk_runtime=true"})
    assert n == 1 and flags == "--xla_force_host_platform_device_count=1 --xla_cpu_use_thunk_runtime=true"
    n, flags = _devices({"GEARJAX_HOST_DEVICES": "0"})
    assert n == 1 and flags == "None"
    n, flags = _devices({"XLA_FLAGS": "--xla_cpu_use_thunk_runtime=true"})
    assert flags.startswith("--xla_cpu_use_thunk_runtime=true --xla_force_host_platform_device_count=")
    assert n == min(os.cpu_count(), 64)


def _run(code, **env):
    env = {**{k: v for k, v in os.environ.items() if k not in ("JAX_ENABLE_X64", "JAX_COMPILATION_CACHE_DIR")}, **env}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return out.stdout.split()


def test_import_is_lazy_and_still_sets_float64_and_the_cache(tmp_path):
    # `import gearjax` loads neither JAX nor the numerics; the first name does, with
    # float64 and the compilation cache in place
    code = ("import sys, gearjax; print('jax' in sys.modules, 'gearjax._model' in sys.modules); "
            "p = gearjax.GearParams(); import jax, jax.numpy as jnp; "
            "print(jnp.asarray(1.0).dtype, jax.config.jax_compilation_cache_dir)")  # fmt: skip
    out = _run(code, GEARJAX_CACHE_DIR=str(tmp_path), GEARJAX_NO_CACHE="")
    assert out == ["False", "False", "float64", str(tmp_path / "jax")]
    # JAX imported before gearjax: float64 is switched on at import, as before
    out = _run("import jax, jax.numpy as jnp, gearjax; print(jnp.asarray(1.0).dtype)")
    assert out == ["float64"]


def test_every_public_name_resolves_and_is_listed():
    for name in gearjax.__all__:
        assert getattr(gearjax, name) is not None, name
    assert set(gearjax.__all__) <= set(dir(gearjax))
    assert {"plot", "errors", "cli"} <= set(dir(gearjax))
    assert gearjax.errors.DamagedFile is gearjax.DamagedFile
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        gearjax.no_such_name  # noqa: B018


def test_periodic_orbit_reports_its_outcome_in_the_one_enumeration():
    found = gearjax.periodic_orbit(GearParams(omega=2.4, eps=0.05))
    assert found.result == RESULTS.successful and int(gearjax.status_code(found.result)) == 0
    lost = gearjax.periodic_orbit(GearParams(omega=2.4, eps=0.05), shooting=gearjax.Shooting(max_steps=1),
                                  y0=np.full(34, 5.0))
    assert not bool(lost.converged) and lost.result == RESULTS.solver_failed
