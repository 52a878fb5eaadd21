"""Run-ups and run-downs (`gearjax.run_up`): against the sweep's integration at a
constant speed, the linear pair's closed form, and continuation's folds for the jumps."""

import math

import numpy as np
import pytest

import gearjax
from tests.helpers import run_cli

TORSIONAL = gearjax.SolverSettings(model="torsional")
XI, F_M, B = 0.12, 0.1, 1.0


def _linear(omega, F_e):
    return F_e * omega**2 / np.sqrt((1 - omega**2) ** 2 + (XI * omega) ** 2)


@pytest.mark.parametrize("model", ["torsional", pytest.param("full", marks=pytest.mark.slow)])
def test_a_run_at_a_constant_speed_is_the_sweeps_integration(model):
    """The ramp's RK4 in the phase, at (to 1e-13) one speed, takes the sweep's steps."""
    settings = gearjax.SolverSettings(model=model)
    p = gearjax.GearParams(omega=0.8)
    y0 = np.asarray(gearjax.settle(p, n_periods=30, settings=settings))
    run = gearjax.run_up(p, omega=(0.8, 0.8 * (1 + 1e-13)), n_periods=12, y0=y0, settings=settings)
    ref = np.asarray(gearjax.settle(p, n_periods=12, y0=y0, settings=settings))
    np.testing.assert_allclose(run.states[-1], ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.states[0], y0, atol=0)
    assert run.states.shape == (13, 34) and run.omega.shape == (12,) and run.orders.shape == (12, 22)
    assert run.n_steps == int(settings.steps(0.8)) and run.model == model


def test_a_slow_run_of_the_linear_pair_follows_its_closed_form_response():
    """K1 = 0, eps = 0, teeth in contact: lam = B + F_M + A(omega) sin(theta - phi), which
    a slow run follows away from the resonance (where it lags)."""
    F_e = 0.005
    p = gearjax.GearParams(omega=0.5, K1=0.0, eps=0.0, xi=XI, F_M=F_M, F_e=F_e, B=B)
    run = gearjax.run_up(p, omega=(0.5, 2.0), n_periods=1500, settings=TORSIONAL)  # 1e-3 per period
    A = _linear(run.omega, F_e)
    away = (run.omega < 0.75) | (run.omega > 1.6)
    np.testing.assert_allclose(run.dte_rms[away], A[away] / math.sqrt(2), rtol=5e-3)
    one = list(gearjax.MESH_ORDERS).index(1.0)
    ok = away & np.isfinite(run.orders[:, one])
    np.testing.assert_allclose(run.orders[ok, one], A[ok], rtol=2e-2)
    assert np.all(run.regime == 0) and len(run.jumps()) == 0
    # P = lam - B + xi lam': the largest F_M + A sqrt(1 + (xi omega)^2)
    kv = (F_M + A * np.sqrt(1 + (XI * run.omega) ** 2)) / F_M
    np.testing.assert_allclose(run.dynamic_factor[away], kv[away], rtol=5e-3)
    np.testing.assert_allclose(run.lam_min[away], (B + F_M - A)[away], atol=1e-3 * F_M)
    assert np.all(np.diff(run.omega) > 0) and run.direction == "up"


@pytest.fixture(scope="module")
def rated():
    """The rated preset's pair, torsional: a softening resonance with two folds."""
    p = gearjax.preset("rated").params.replace(omega=0.6)
    branch = gearjax.continuation(p, "omega", bounds=(0.6, 1.0), settings=TORSIONAL, switch=False)
    return p, sorted(f.value for f in branch.special_points("fold"))


def test_the_jumps_of_a_run_up_and_its_run_down_fall_at_the_folds(rated):
    p, folds = rated
    assert len(folds) == 2
    up = gearjax.run_up(p, omega=(0.6, 1.0), n_periods=1500, settings=TORSIONAL)
    down = gearjax.run_up(p, omega=(1.0, 0.6), n_periods=1500, settings=TORSIONAL, y0=up.states[-1])
    (j_up,), (j_down,) = up.jumps(), down.jumps()
    # Each a little past its fold in the run's direction (the slower the run, the less).
    assert folds[1] <= j_up <= folds[1] + 0.015, (j_up, folds)
    assert folds[0] - 0.02 <= j_down <= folds[0], (j_down, folds)
    # Hysteresis: between the folds the two runs are on different orbits.
    mid = 0.5 * (folds[0] + folds[1])
    i, k = np.argmin(np.abs(up.omega - mid)), np.argmin(np.abs(down.omega - mid))
    assert down.dte_rms[k] > 1.5 * up.dte_rms[i]


def test_run_up_refuses_bad_input_by_name():
    p = gearjax.GearParams()
    for omega, match in (((1.0, 1.0), "must differ"), ((0.0, 1.0), "positive"), ((1.0, np.nan), "positive"),
                         (1.0, "pair")):  # fmt: skip
        with pytest.raises(ValueError, match=match):
            gearjax.run_up(p, omega=omega, n_periods=10)
    with pytest.raises(ValueError, match="n_periods"):
        gearjax.run_up(p, omega=(0.5, 1.0), n_periods=1)
    with pytest.raises(ValueError, match="one parameter point"):
        gearjax.run_up(gearjax.GearParams(omega=np.array([0.5, 0.6])), omega=(0.5, 1.0), n_periods=10)
    with pytest.raises(ValueError, match="y0"):
        gearjax.run_up(p, omega=(0.5, 1.0), n_periods=10, y0=np.zeros(3))
    with pytest.raises(TypeError, match="GearParams"):
        gearjax.run_up({"omega": 1.0}, omega=(0.5, 1.0), n_periods=10)


def test_a_run_up_saves_plots_and_runs_from_the_command_line(tmp_path):
    out = tmp_path / "r.h5"
    r = run_cli("run-up", "--preset", "rated", "--model", "torsional", "--omega", "0.8", "0.9", "--record", "60",
                "--transient", "20", "--both", "-o", str(out))  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "run-up (model torsional)" in r.stdout and "run-down" in r.stdout
    up, down = gearjax.load(out), gearjax.load(tmp_path / "r_down.h5")
    assert isinstance(up, gearjax.RunUp) and up.direction == "up" and down.direction == "down"
    np.testing.assert_allclose(down.states[0], up.states[-1], atol=0)  # the run-down goes on from the run-up
    assert out.with_suffix(".png").stat().st_size > 20_000
    again = gearjax.load(out)
    for f in ("omega", "regime", "dynamic_factor", "dte_rms", "orders", "states"):
        np.testing.assert_array_equal(getattr(again, f), getattr(up, f))
    r = run_cli("plot", str(out), "-o", str(tmp_path / "w.png"))
    assert r.returncode == 0 and (tmp_path / "w.png").stat().st_size > 20_000, r.stderr
    r = run_cli("info", str(out))
    assert r.returncode == 0 and "RunUp" in r.stdout, r.stdout
    r = run_cli("run-up", "--omega", "1", "1", "-o", str(tmp_path / "x.h5"))
    assert r.returncode == 2 and "must differ" in r.stderr
    d = gearjax.preset("rated").design
    fig = gearjax.plot.waterfall_figure(up, down, design=d)
    assert "rpm" in fig.axes[1].get_xlabel() and "µm" in fig.axes[1].get_ylabel()
