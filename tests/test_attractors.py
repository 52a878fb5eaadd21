"""Coexisting attractors (`gearjax.attractors`, `gearjax.basins`): the torsional pair's
no-impact and impacting orbits where both exist (against the closed form and the
response curve's folds), one attractor where only one exists, each periodic attractor
confirmed by Newton, and labels that do not depend on the order or the batching of the
initial conditions."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import run_cli as run

import gearjax

XI, F_M, F_E, B = 0.12, 0.1, 0.02, 1.0
TORSIONAL = gearjax.SolverSettings(model="torsional")
BOUNDS = {"X": (B + F_M - 0.4, B + F_M + 0.4), "dX": (-0.4, 0.4)}


def _torsional(omega):
    return gearjax.GearParams(omega=omega, K1=0.0, eps=0.0, xi=XI, F_M=F_M, F_e=F_E, B=B)


def _closed_form(omega):
    return F_E * omega**2 / np.sqrt((1 - omega**2) ** 2 + (XI * omega) ** 2)


def _amplitude(state, omega):
    return float(np.hypot(state[0] - (B + F_M), state[17] / omega))


@pytest.fixture(scope="module")
def coexisting():
    """A speed inside the hysteresis of the torsional pair with exact backlash (folds at
    about 0.920 and 0.934; tests/test_continuation.py finds them with eps > 0)."""
    omega = 0.927
    br = gearjax.continuation(_torsional(0.9), "omega", bounds=(0.9, 0.95), settings=TORSIONAL, switch=False)
    folds = sorted(f.value for f in br.special_points("fold"))
    assert len(folds) == 2 and folds[0] < omega < folds[1], folds
    return omega, gearjax.attractors(_torsional(omega), n_starts=256, bounds=BOUNDS, settings=TORSIONAL)


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_both_coexisting_orbits_are_found(coexisting):
    omega, att = coexisting
    assert len(att) == 2, att.describe()
    assert list(att.motion) == [gearjax.MOTION_NAMES.index("periodic")] * 2 and list(att.period) == [1, 1]
    assert att.failed_fraction == 0 and np.isclose(att.fractions.sum(), 1.0)
    assert np.all(att.fractions > 0.02)
    regimes = sorted(int(r) for r in att.regime)
    assert regimes == [0, 1]  # one without impacts, one with single-sided impacts
    calm = int(np.argmin(att.regime))
    np.testing.assert_allclose(_amplitude(att.states[calm], omega), _closed_form(omega), rtol=1e-6)
    assert _amplitude(att.states[1 - calm], omega) > 1.2 * _closed_form(omega)
    np.testing.assert_allclose(att.errors, np.sqrt(att.fractions * (1 - att.fractions) / 256))
    for i in range(2):
        o = gearjax.periodic_orbit(_torsional(omega), y0=att.states[i], settings=TORSIONAL)
        assert bool(o.converged) and bool(o.stable)
        np.testing.assert_allclose(np.asarray(o.y0), att.states[i], atol=1e-6)


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_labels_do_not_depend_on_order_or_batching(coexisting):
    omega, att = coexisting
    perm = np.random.default_rng(3).permutation(len(att.ics))
    shuffled = gearjax.attractors(_torsional(omega), y0=att.ics[perm], settings=TORSIONAL,
                                  execution=gearjax.Execution(chunk_size=48, devices=1))  # fmt: skip
    np.testing.assert_array_equal(shuffled.labels, att.labels[perm])
    np.testing.assert_array_equal(shuffled.fractions, att.fractions)
    np.testing.assert_allclose(shuffled.states, att.states, atol=1e-9)


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_one_attractor_takes_every_initial_condition():
    att = gearjax.attractors(_torsional(0.5), n_starts=64, bounds=BOUNDS, settings=TORSIONAL)
    assert len(att) == 1 and np.all(att.labels == 0) and att.fractions[0] == 1.0 and att.errors[0] == 0.0
    np.testing.assert_allclose(_amplitude(att.states[0], 0.5), _closed_form(0.5), rtol=1e-6)


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_basins_image_and_file(tmp_path, coexisting):
    omega, _ = coexisting
    b = gearjax.basins(_torsional(omega), axes=("X", "dX"), bounds=(BOUNDS["X"], BOUNDS["dX"]), resolution=(24, 16),
                       settings=TORSIONAL)  # fmt: skip
    assert b.image.shape == (16, 24) and set(np.unique(b.image)) == {0, 1}
    # the basin of the calm orbit holds its own state on the orbit (near the static deflection)
    calm = int(np.argmin(b.attractors.regime))
    i = int(np.argmin(np.abs(b.y - 0.0)))
    j = int(np.argmin(np.abs(b.x - (B + F_M))))
    assert b.image[i, j] == calm
    path = tmp_path / "b.h5"
    gearjax.save(b, path)
    back = gearjax.load(path)
    np.testing.assert_array_equal(back.image, b.image)
    np.testing.assert_array_equal(back.attractors.labels, b.attractors.labels)
    assert back.axes == ("X", "dX")
    r = run("plot", str(path), "-o", str(tmp_path / "b.png"))
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "b.png").stat().st_size > 10_000


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_the_commands_write_files_and_figures(tmp_path):
    sets = ["--model", "torsional", "--set", "K1=0", "--set", "eps=0", "--set", f"xi={XI}", "--set", f"F_M={F_M}",
            "--set", f"F_e={F_E}", "--set", f"B={B}", "--set", "omega=0.927", "--transient", "200", "--record", "16"]
    r = run("attractors", *sets, "--starts", "64", "--bounds", "X=0.7:1.5", "--bounds", "dX=-0.4:0.4", "-o",
            tmp_path / "a.h5")  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "2 attractor(s)" in r.stdout and (tmp_path / "a.png").exists()
    a = gearjax.load(tmp_path / "a.h5")
    assert len(a) == 2 and len(a.labels) == 64
    r = run("basins", *sets, "--axis", "X=0.7:1.5", "--axis", "dX=-0.4:0.4", "--resolution", "8,6", "-o",
            tmp_path / "b.h5")  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "b.png").exists()
    r = run("info", tmp_path / "b.h5")
    assert r.returncode == 0 and "attractor(s) from 48 initial conditions" in r.stdout, r.stdout
    r = run("attractors", *sets, "--bounds", "Q=0:1", "-o", tmp_path / "c.h5")
    assert r.returncode != 0 and "unknown state entry" in r.stderr


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(n_starts=0), "n_starts"),
        (dict(bounds={"nope": (0, 1)}), "unknown state label"),
        (dict(bounds={"X": (1, 0)}), "low < high"),
        (dict(y0=np.zeros((3, 5))), "y0"),
        (dict(y0=np.full((2, 34), np.nan)), "finite"),
        (dict(n_record=1), "n_record"),
        (dict(tol=-1.0), "tol"),
    ],
)
def test_bad_input_is_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gearjax.attractors(_torsional(0.5), **kwargs)


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_the_reference_model_shows_the_attractor_the_default_start_misses():
    """Fig. 9's operating point at omega = 1.86: `gearjax ranges` reports an attractor
    change there (the sweep from the default start leaves the period-1 orbit, which stays
    stable). Both attractors are found, the default start on the other one."""
    p = gearjax.preset("fig9").params.replace(omega=1.86)
    from gearjax._analysis import sample_ics

    ics = np.vstack([np.asarray(gearjax.default_state(p))[None], sample_ics(p, 127, {"X": (0.5, 1.7), "dX": (-1, 1)})])
    att = gearjax.attractors(p, y0=ics)
    names = att.names()
    assert "period-1" in names and len(att) >= 2, att.describe()
    one = names.index("period-1")
    assert att.labels[0] != one  # the default start settles elsewhere
    o = gearjax.periodic_orbit(p, y0=att.states[one])
    assert bool(o.converged) and bool(o.stable)
    np.testing.assert_allclose(np.asarray(o.y0), att.states[one], atol=1e-6)
    assert int(att.regime[one]) == 1 and int(att.regime[att.labels[0]]) == 2  # the other impacts both flanks
    assert np.isclose(att.fractions.sum() + att.failed_fraction, 1.0)


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_a_sweep_with_initial_conditions_gets_its_attractors_per_point(tmp_path):
    """`sweep` with several initial conditions, then `analyse`: at Fig. 9's point the
    period-1 orbit alone at omega = 1.7 and 2.0, and beside it the period-5 motion at
    1.86; the fractions of each point sum to one."""
    path = tmp_path / "ics.h5"
    from gearjax._analysis import sample_ics

    p = gearjax.preset("fig9").params
    ics = sample_ics(p, 32, {"X": (0.5, 1.7), "dX": (-1, 1)})
    omegas = np.array([1.7, 1.86, 2.0])
    gearjax.sweep(p, {"omega": omegas}, y0=ics, n_transient=300, n_record=64, path=path,
                  execution=gearjax.Execution(progress=False))
    gearjax.analyse(path, execution=gearjax.Execution(progress=False))
    fr = gearjax.attractor_fractions(path)
    assert list(fr["count"]) == [1, 2, 1], fr["count"]
    np.testing.assert_allclose(np.nansum(fr["fraction"], axis=1), 1.0)
    assert list(fr["period"][1, :2]) == [1, 5] and list(fr["regime"][1, :2]) == [1, 2]
    np.testing.assert_allclose(fr["back_impact_fraction"][1], fr["fraction"][1, 1])
    assert fr["label"].shape == (3, 32) and np.all(fr["label"] >= 0)
    r = run("plot", str(path), "--attractors", "-o", str(tmp_path / "f.png"))
    assert r.returncode == 0, r.stderr
    plain = tmp_path / "plain.h5"
    gearjax.sweep(p, {"omega": omegas}, n_transient=10, n_record=4, path=plain,
                  execution=gearjax.Execution(progress=False))
    with pytest.raises(gearjax.NotAnalysed, match="no attractors"):
        gearjax.attractor_fractions(plain)


def test_the_initial_conditions_are_scipys_sobol_points_and_kept(tmp_path, monkeypatch):
    from scipy.stats import qmc

    from gearjax._analysis import _attractors

    monkeypatch.setenv("GEARJAX_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("GEARJAX_NO_CACHE", raising=False)
    want = qmc.Sobol(d=2, scramble=True, seed=3).random_base2(5)
    first = _attractors._sobol(2, 5, 3)
    (kept,) = (tmp_path / "sobol").glob("d2_m5_seed3_scipy*.npy")
    np.testing.assert_array_equal(first, want)
    np.testing.assert_array_equal(np.load(kept), want)
    np.save(kept, want[::-1])  # the file is what a later call returns (not computed again)
    np.testing.assert_array_equal(_attractors._sobol(2, 5, 3), want[::-1])
    monkeypatch.setenv("GEARJAX_NO_CACHE", "1")  # off: computed, not read
    np.testing.assert_array_equal(_attractors._sobol(2, 5, 3), want)


@pytest.mark.slow  # compile-heavy (the analysis's Newton and tangent programs)
def test_a_multi_start_analysis_analyses_one_start_per_attractor(tmp_path, monkeypatch):
    """The analysis of a sweep with several starts per point analyses one representative
    per attractor (issue 34, point 3) and writes what analysing every start writes: the
    same per-start classes and periods, the same attractors, fractions and labels."""
    import shutil

    from gearjax._analysis import sample_ics
    from gearjax._sweep import _analyse

    p = gearjax.preset("fig9").params
    ics = sample_ics(p, 16, {"X": (0.5, 1.7), "dX": (-1, 1)})
    path = tmp_path / "grouped.h5"
    gearjax.sweep(p, {"omega": np.array([1.7, 1.86, 2.0, 2.3])}, y0=ics, n_transient=300, n_record=64, path=path,
                  execution=gearjax.Execution(progress=False))  # fmt: skip
    every = tmp_path / "every.h5"
    shutil.copy(path, every)
    calls = []
    real = gearjax._analysis.run_task
    monkeypatch.setattr(gearjax._analysis, "run_task", lambda kind, rows, *a, **k: calls.append(len(rows)) or
                        real(kind, rows, *a, **k))  # fmt: skip
    grouped = gearjax.analyse(path, execution=gearjax.Execution(progress=False))
    n_grouped, calls[:] = sum(calls), []
    monkeypatch.setattr(_analyse, "GROUP_STARTS", False)
    ungrouped = gearjax.analyse(every, execution=gearjax.Execution(progress=False))
    n_every = sum(calls)
    assert n_every == 4 * 16 and n_grouped <= 8, (n_grouped, n_every)
    for k in ("motion", "motion_period"):
        np.testing.assert_array_equal(grouped[k], ungrouped[k], err_msg=k)
    np.testing.assert_allclose(grouped["max_multiplier"], ungrouped["max_multiplier"], rtol=1e-7)
    a, b = gearjax.attractor_fractions(path), gearjax.attractor_fractions(every)
    for k in ("count", "fraction", "motion", "period", "regime", "label"):
        np.testing.assert_array_equal(np.asarray(a[k]), np.asarray(b[k]), err_msg=k)
