"""One kind of result (issue 33, point 4): every result is a `Result` (an `eqx.Module`
that says which model made it and describes itself), and `gearjax.save` /
`gearjax.load` round-trip every kind. The kinds that other tests make for real
(boundary, branch, optimisation, attractors, basins) are round-tripped there; here the
kinds the file layer writes field by field, from results made by hand, and the
cheap real ones."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import gearjax
from gearjax import GearParams, SolverSettings

TORSIONAL = SolverSettings(model="torsional", kernel="jax")


def _equal(a, b):
    assert type(a) is type(b)
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if hasattr(x, "shape") and hasattr(x, "dtype"):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=f.name)
        elif isinstance(x, GearParams):
            for k, v in x.to_dict().items():
                np.testing.assert_array_equal(np.asarray(v), np.asarray(getattr(y, k)), err_msg=f"params.{k}")
        else:
            assert x == y, f.name


def _made_by_hand(rng):
    p = GearParams(omega=np.array([1.5, 2.0]), eps=0.05)
    z = rng.normal(size=(2, 34)) + 1j * rng.normal(size=(2, 34))
    return [
        gearjax.PeriodicOrbit(y0=rng.normal(size=(2, 34)), multipliers=z, monodromy=rng.normal(size=(2, 34, 34)),
                              converged=np.array([True, False]), residual=np.array([1e-12, 3.0]), params=p, period=2,
                              settings=TORSIONAL),  # fmt: skip
        gearjax.MeshMeasures(**{f.name: rng.normal(size=(3,)) for f in dataclasses.fields(gearjax.MeshMeasures)
                                if f.name not in ("n_periods", "settings", "regime", "orders", "force_orders")},
                             regime=np.array([0, 1, 2], np.int8), orders=rng.normal(size=(3, 5)),
                             force_orders=rng.normal(size=(3, 5)), n_periods=7, settings=TORSIONAL),  # fmt: skip
        gearjax.OrbitMeasures(margin=np.asarray(0.1), mesh_force_rms=np.asarray(0.2),
                              dte_rms=np.asarray(0.3), separated_fraction=np.asarray(0.0),
                              settings=TORSIONAL),  # fmt: skip
        gearjax.StableRange(name="omega", value=2.0, period=1, lo=1.7, hi=2.3, lo_kind="period-doubling",
                               hi_kind="bound", lo_multiplier=complex(-1.0, 1e-9), hi_multiplier=complex(0.3, 0.9),
                               tol=1e-6, evaluations=12, integrations=80, lo_state=rng.normal(size=34),
                               hi_state=None, settings=TORSIONAL),  # fmt: skip
        gearjax.AnalysisResult(motion=np.array([1, 0]), motion_period=np.array([1, 2], np.int16),
                               max_multiplier=np.array([0.9, np.nan]), bifurcation=np.array([1, -1], np.int8),
                               lyapunov=np.array([-0.1, 0.2]), done=np.array([True, True]),
                               names=("not settled", "periodic"), options={"rtol": 1e-6, "batch_size": 256},
                               status=None),  # fmt: skip
    ]


def test_every_kind_made_by_hand_round_trips(tmp_path, rng):
    for i, r in enumerate(_made_by_hand(rng)):
        path = tmp_path / f"{i}.h5"
        gearjax.save(r, path)
        back = gearjax.load(path)
        _equal(r, back)
        assert back.model == r.model
        assert isinstance(back, gearjax._results.Result) and callable(back.describe)
        with pytest.raises(FileExistsError):
            gearjax.save(r, path)
        gearjax.save(r, path, overwrite=True)


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_an_orbit_and_a_sweep_round_trip(tmp_path):
    p = GearParams(omega=2.0)
    orbit = gearjax.simulate(p, n_periods=2, samples_per_period=4, settings=TORSIONAL)
    gearjax.save(orbit, tmp_path / "orbit.h5")
    back = gearjax.load(tmp_path / "orbit.h5")
    assert isinstance(back, gearjax.Orbit) and back.model == "torsional"
    np.testing.assert_array_equal(np.asarray(back.ys), np.asarray(orbit.ys))

    r = gearjax.sweep(p, {"omega": [1.5, 2.0]}, n_transient=1, n_record=2, settings=TORSIONAL,
                      path=tmp_path / "s.h5", execution=gearjax.Execution(progress=False))  # fmt: skip
    gearjax.save(r, tmp_path / "copy.h5")
    back = gearjax.load(tmp_path / "copy.h5")
    assert back.model == "torsional" and back.spec.model == "torsional"
    np.testing.assert_array_equal(np.asarray(back.poincare), np.asarray(r.poincare))
    with pytest.raises(ValueError, match="in memory"):
        gearjax.save(dataclasses.replace(r, path=None), tmp_path / "mem.h5")


def test_what_is_not_a_result_is_refused(tmp_path):
    with pytest.raises(TypeError, match="not a gearjax result"):
        gearjax.save({"a": 1}, tmp_path / "x.h5")
    gearjax.save(_made_by_hand(np.random.default_rng(0))[2], tmp_path / "m.h5")
    with pytest.raises(ValueError, match="options of sweep files"):
        gearjax.load(tmp_path / "m.h5", states=False)


def test_the_old_methods_still_work_and_warn(tmp_path, rng):
    r = _made_by_hand(rng)[0]
    gearjax.save(r, tmp_path / "o.h5")
    with pytest.warns(DeprecationWarning, match=r"Boundary.load\(path\) is now gearjax.load\(path\)"):
        with pytest.raises(TypeError, match="holds a PeriodicOrbit"):
            gearjax.Boundary.load(tmp_path / "o.h5")
    b = gearjax.Boundary(names=("omega", "F_e"), points=np.zeros((2, 2)), multipliers=np.zeros(2, complex),
                         kinds=("fold", "fold"), margins=np.zeros(2), evaluations=1, integrations=2, stop="bounds",
                         bounds=np.array([[0.0, 1.0], [0.0, 1.0]]), period=1, params=GearParams(),
                         settings=TORSIONAL, seconds=0.5)  # fmt: skip
    with pytest.warns(DeprecationWarning, match=r"Boundary.save\(path\) is now gearjax.save\(result, path\)"):
        b.save(tmp_path / "b.h5")
    with pytest.warns(DeprecationWarning):
        back = gearjax.Boundary.load(tmp_path / "b.h5")
    assert back.model == "torsional" and back.kinds == ("fold", "fold")


def test_every_result_class_is_in_the_one_family():
    from gearjax._results import Result

    for name in ("PeriodicOrbit", "Orbit", "MeshMeasures", "OrbitMeasures", "StableRange", "Boundary", "Branch",
                 "OptimizeResult", "Attractors", "Basins", "SweepResult", "AnalysisResult",
                 "RangesResult"):  # fmt: skip
        cls = getattr(gearjax, name)
        assert issubclass(cls, Result), name
        assert "save" not in vars(cls) and "load" not in vars(cls), f"{name} carries its own file code"
