"""Continuation of periodic orbits (`gearjax.continuation`): against the torsional pair's
closed form, the hysteresis of a response curve with impacts (its folds against up and
down brute-force sweeps), the reference model's period doubling against `stable_range`
(and its period-2 child against the two-period map), and the same points both ways."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import run_cli as run

import gearjax

XI, F_M, B = 0.12, 0.1, 1.0
TORSIONAL = gearjax.SolverSettings(model="torsional")


def _torsional(omega, F_e, eps=0.0):
    return gearjax.GearParams(omega=omega, K1=0.0, eps=eps, xi=XI, F_M=F_M, F_e=F_e, B=B)


def _closed_form(omega, F_e):
    return F_e * omega**2 / np.sqrt((1 - omega**2) ** 2 + (XI * omega) ** 2)


def test_the_linear_torsional_branch_has_the_closed_form_amplitude():
    """K1 = 0, eps = 0, teeth in contact throughout: X = B + F_M + A sin(omega tau - phi)."""
    F_e = 0.005  # A <= F_e / xi = 0.042 < F_M: no separation at any speed
    br = gearjax.continuation(_torsional(0.5, F_e), "omega", bounds=(0.3, 3.0), settings=TORSIONAL)
    w = br.values
    assert br.stop == "bounds / bounds"
    assert math.isclose(w.min(), 0.3) and math.isclose(w.max(), 3.0)
    # from the state at tau = 0: X(0) - X0 = -A sin(phi), X'(0) = A omega cos(phi)
    A = np.hypot(br.states[:, 0] - (B + F_M), br.states[:, 17] / w)
    np.testing.assert_allclose(A, _closed_form(w, F_e), rtol=0, atol=1e-8)
    np.testing.assert_allclose((br.x_max - br.x_min) / 2, _closed_form(w, F_e), rtol=0, atol=1e-8)
    assert np.all(br.stable) and br.special == () and br.children == ()
    assert np.all(br.regime == 0)
    # P = lam - B + xi lam': its largest value F_M + A sqrt(1 + (xi omega)^2)
    A_p = _closed_form(w, F_e) * np.sqrt(1 + (XI * w) ** 2)
    np.testing.assert_allclose(br.dynamic_factor, (F_M + A_p) / F_M, rtol=1e-7)


# Impacts (single-sided) near resonance bend the response curve over: two folds.
HYST_F_E, HYST_EPS = 0.02, 0.02


@pytest.fixture(scope="module")
def hysteresis():
    return gearjax.continuation(_torsional(0.8, HYST_F_E, HYST_EPS), "omega", bounds=(0.8, 1.0), settings=TORSIONAL)


def test_a_response_curve_with_impacts_folds_twice_and_is_unstable_between(hysteresis):
    br = hysteresis
    folds = br.special_points("fold")
    assert len(folds) == 2, br.describe()
    lo, hi = sorted(f.value for f in folds)
    for f in folds:
        assert abs(f.multiplier - 1.0) < 1e-6 and f.residual < 1e-8
    i, j = sorted(f.index for f in folds)
    between = slice(i + 1, j + 1)
    assert not np.any(br.stable[between]) and np.all(br.stable[: i + 1]) and np.all(br.stable[j + 1 :])
    mu = br.multipliers[between]
    real_out = (np.abs(mu.imag) < 1e-9) & (mu.real > 1.0)
    assert np.all(real_out.sum(axis=1) == 1)  # one real multiplier above 1
    assert np.all((np.abs(mu) < 1.0) | real_out)  # the others inside the circle
    assert np.all(np.diff(br.values[: i + 1]) > 0) and np.all(np.diff(br.values[i + 1 : j + 1]) < 0)
    assert lo < hi and np.all(br.regime[between] == 1)  # the teeth separate: single-sided impacts


def test_the_corrector_steps_change_the_points_not_the_folds(hysteresis, monkeypatch):
    """A chord step that fails is halved and tried again before Newton's takes it, and the
    chord starts from the branch's curvature (issue 34): other points on the branch, the
    same folds as the corrector before (failed chord steps to Newton's at once, the chord
    from the predictor), to the corrector's tolerance."""
    from gearjax._search import _continuation

    monkeypatch.setattr(_continuation, "CHORD_RETRY", 0)
    monkeypatch.setattr(_continuation, "START", False)
    before = gearjax.continuation(_torsional(0.8, HYST_F_E, HYST_EPS), "omega", bounds=(0.8, 1.0), settings=TORSIONAL)
    now, then = ([f.value for f in br.special_points("fold")] for br in (hysteresis, before))
    assert len(now) == len(then) == 2
    np.testing.assert_allclose(sorted(now), sorted(then), rtol=0, atol=1e-9)


def test_up_and_down_sweeps_jump_at_the_folds(hysteresis):
    folds = sorted(f.value for f in hysteresis.special_points("fold"))
    step = 0.002
    grid = np.arange(0.86, 0.96 + step / 2, step)
    r = gearjax.sweep(_torsional(0.9, HYST_F_E, HYST_EPS), {"omega": grid}, n_transient=150, n_record=2,
                      settings=TORSIONAL, points=gearjax.Points(continuation=True),
                      output=gearjax.Output(measures=False), execution=gearjax.Execution(progress=False))  # fmt: skip
    X, dX = r.poincare[..., -1, 0], r.poincare[..., -1, list(r.components).index(17)]
    A = np.hypot(X - (B + F_M), dX / grid[:, None])  # (points, direction)
    up, down = A[:, 0], A[:, 1]
    jump_up_sweep = grid[np.argmax(np.abs(np.diff(up)))]  # upward: falls off the upper branch
    jump_down_sweep = grid[np.argmax(np.abs(np.diff(down))) + 1]  # downward: jumps up onto it
    assert abs(jump_up_sweep - folds[1]) <= step, (jump_up_sweep, folds)
    assert abs(jump_down_sweep - folds[0]) <= step, (jump_down_sweep, folds)


def test_forward_and_back_give_the_same_points(hysteresis):
    br = hysteresis
    back = gearjax.continuation(_torsional(1.0, HYST_F_E, HYST_EPS), "omega", bounds=(0.8, 1.0), y0=br.states[-1],
                                direction="down", settings=TORSIONAL)  # fmt: skip
    np.testing.assert_allclose(back.states[-1], br.states[0], atol=1e-9)
    np.testing.assert_allclose(back.states[0], br.states[-1], atol=1e-9)
    assert [s.kind for s in back.special] == [s.kind for s in br.special][::-1]
    np.testing.assert_allclose([s.value for s in back.special][::-1], [s.value for s in br.special], atol=1e-7)
    # every point of one run lies on the other: the orbit at its parameter, by Newton from the other's
    for k in (2, len(back) // 2, len(back) - 3):
        w = back.values[k]
        nearest = int(np.argmin(np.abs(br.values - w) + 10 * np.linalg.norm(br.states - back.states[k], axis=1)))
        o = gearjax.periodic_orbit(_torsional(w, HYST_F_E, HYST_EPS), y0=br.states[nearest], settings=TORSIONAL)
        np.testing.assert_allclose(np.asarray(o.y0), back.states[k], atol=1e-8)


@pytest.fixture(scope="module")
def reference():
    p = gearjax.GearParams(omega=2.4, eps=0.05)
    return gearjax.continuation(p, "omega", bounds=(1.4, 3.0), direction="down", max_period=2)


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_the_reference_period_doubling_agrees_with_stable_range(reference):
    pd = reference.special_points("period-doubling")
    assert len(pd) == 1, reference.describe()
    r = gearjax.stable_range(gearjax.GearParams(omega=2.0, eps=0.05), "omega", bounds=(1.4, 3.0), tol=1e-8)
    assert r.lo_kind == "period-doubling"
    assert abs(pd[0].value - r.lo) < 1e-6, (pd[0].value, r.lo)
    assert abs(pd[0].multiplier + 1.0) < 1e-6
    assert reference.stop == "start / bounds"
    assert np.all(reference.stable[reference.values > pd[0].value + 1e-6])
    assert not np.any(reference.stable[reference.values < pd[0].value - 1e-6])


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_the_period_two_child_is_a_fixed_point_of_the_two_period_map(reference):
    (child,) = reference.children
    assert child.period == 2 and child.birth == 0
    pd = reference.special[0]
    np.testing.assert_allclose(child.states[0], pd.state, atol=0)  # born at the period doubling
    assert child.values.max() <= pd.value + 1e-9
    mu0 = child.multipliers[0]
    assert np.min(np.abs(mu0 - 1.0)) < 1e-6  # a multiplier through +1 where it is born
    assert np.min(np.abs(child.multipliers[1] - 1.0)) < 0.1
    p0 = gearjax.GearParams(eps=0.05)
    for k in range(1, len(child), max(1, len(child) // 5)):
        ys = gearjax.poincare_samples(p0.replace(omega=child.values[k]), n_record=2, y0=child.states[k],
                                      n_steps=reference.n_steps)  # fmt: skip
        y = child.states[k]
        assert np.max(np.abs(np.asarray(ys[1]) - y)) < 1e-9 * (1 + np.max(np.abs(y)))
        assert np.max(np.abs(np.asarray(ys[0]) - y)) > 1e-4  # a true period 2, not the parent twice
        np.testing.assert_allclose(child.poincare[k, 1], np.asarray(ys[0]), atol=1e-9)
    # just below the period doubling the child is stable (supercritical)
    assert child.stable[1:4].all()


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_branch_files_round_trip_with_children(reference, tmp_path):
    path = tmp_path / "branch.h5"
    gearjax.save(reference, path)
    back = gearjax.load(path)
    assert [b.period for b in back.walk()] == [b.period for b in reference.walk()]
    for a, b in zip(reference.walk(), back.walk()):
        np.testing.assert_array_equal(a.states, b.states)
        np.testing.assert_array_equal(a.multipliers, b.multipliers)
        assert a.stop == b.stop and a.birth == b.birth and len(a.special) == len(b.special)
        for s, t in zip(a.special, b.special):
            assert s.kind == t.kind and s.value == t.value and s.multiplier == t.multiplier
    assert back.params == reference.params or back.params.omega == reference.params.omega
    with pytest.raises(FileExistsError, match="overwrite"):
        gearjax.save(reference, path)


@pytest.mark.slow
def test_a_branch_without_special_points_round_trips(tmp_path):
    # A stable stretch with no fold, period doubling or Neimark-Sacker point on it: the
    # file's special-point datasets are empty, of the same shapes as a full one's.
    br = gearjax.continuation(gearjax.GearParams(eps=0.05, omega=2.4), "omega", bounds=(2.35, 2.45), switch=False)
    assert br.special == () or len(br.special) == 0
    path = tmp_path / "plain.h5"
    gearjax.save(br, path)
    back = gearjax.load(path)
    assert len(back.special) == 0 and back.stable.all()
    np.testing.assert_array_equal(back.values, br.values)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(name="nope", bounds=(1, 3)), "nope"),
        (dict(name="omega", bounds=(2.5, 3)), "contain"),
        (dict(name="omega", bounds=(3, 1)), "low < high"),
        (dict(name="omega", bounds=(1, 3), direction="sideways"), "direction"),
        (dict(name="omega", bounds=(1, 3), max_period=0), "max_period"),
        (dict(name="omega", bounds=(1, 3), step=-1.0), "step"),
        (dict(name="omega", bounds=(1, 3), max_points=1), "max_points"),
        (dict(name="omega", bounds=(1, 3), y0=np.zeros(3)), "y0"),
    ],
)
def test_bad_input_is_refused_before_any_work(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gearjax.continuation(gearjax.GearParams(omega=2.4), **kwargs)


def test_a_batch_is_refused():
    with pytest.raises(ValueError, match="one parameter point"):
        gearjax.continuation(gearjax.GearParams(omega=np.array([2.0, 2.4])), "omega", bounds=(1, 3))


def test_the_command_line_writes_the_branch_and_its_figure(tmp_path):
    out = tmp_path / "b.h5"
    cmd = ["continue", "--model", "torsional", "--set", "K1=0", "--set", "eps=0.02",
           "--set", "F_e=0.02", "--set", "xi=0.12", "--set", "F_M=0.1", "--set", "B=1", "--vary", "omega",
           "--from", "0.85", "--bounds", "0.85:0.95", "-o", str(out)]  # fmt: skip
    r = run(*cmd)
    assert r.returncode == 0, r.stderr
    assert "fold at" in r.stdout and out.exists() and out.with_suffix(".png").stat().st_size > 10_000
    b = gearjax.load(out)
    assert len(b.special_points("fold")) == 2
    assert [s.flank for s in b.special_points("grazing")] == ["drive"]  # where the teeth first separate
    r = run("plot", str(out), "--quantity", "x_range", "-o", str(tmp_path / "q.png"))
    assert r.returncode == 0, r.stderr
    r = run("info", str(out))
    assert r.returncode == 0 and "branch 0: period 1" in r.stdout and "3 special points" in r.stdout, r.stdout
    r = run("continue", "--vary", "omega", "--bounds", "3:1", "-o", str(tmp_path / "c.h5"))
    assert r.returncode != 0 and "LOW must be below HIGH" in r.stderr


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_ranges_names_the_period_doubling_on_a_coarse_grid(reference, tmp_path):
    """16 points over [1.5, 3.0]: period-2 at 1.5, period-1 at 1.6. Both sides are stable
    periodic orbits; the period-1 orbit is continued into the cell, so the period
    doubling is located and named (not an "attractor change" at the cell's midpoint)."""
    path = tmp_path / "coarse.h5"
    gearjax.sweep(gearjax.GearParams(eps=0.05), {"omega": np.linspace(1.5, 3.0, 16)}, n_transient=300, n_record=64,
                  path=path, execution=gearjax.Execution(progress=False))  # fmt: skip
    gearjax.analyse(path, execution=gearjax.Execution(progress=False))
    table = gearjax.ranges(path)
    pd = reference.special_points("period-doubling")[0].value
    near = [t for t in table.transitions if 1.5 <= t.value <= 1.6]
    assert len(near) == 1 and near[0].kind == "period-doubling", near
    assert abs(near[0].value - pd) < 1e-6 and near[0].resolution <= 1e-6
    assert (near[0].left, near[0].right) == ("period-2", "period-1")
