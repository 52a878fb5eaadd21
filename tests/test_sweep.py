import h5py
import jax
import numpy as np
import pytest
from numpy.testing import assert_allclose

import gearjax
from gearjax import GearParams, SolverSettings, simulate, sweep

OMEGAS = np.linspace(0.3, 2.8, 12)
N_TR, N_REC = 6, 4


# Every sweep test runs with both steps of a batch: the fused CPU kernel and the JAX step.
# On a CPU the JAX step's sweeps are compile-heavy: they run with the slow checks (the fused
# kernel's, the default on a CPU, in the default run; the JAX step's own tests stay there too).
KERNELS = ["fused", pytest.param("jax", marks=pytest.mark.slow)] if jax.default_backend() == "cpu" else ["jax"]


@pytest.fixture(scope="module", params=KERNELS)
def kernel(request):
    return request.param


@pytest.fixture(scope="module")
def base_run(tmp_path_factory, kernel):
    path = tmp_path_factory.mktemp("sweep") / "run.h5"
    result = sweep(GearParams(), {"omega": OMEGAS}, n_transient=N_TR, n_record=N_REC, path=path,
                   settings=SolverSettings(kernel=kernel), output=gearjax.Output(components="all"),
                   execution=gearjax.Execution(chunk_size=4))  # fmt: skip
    return result, path


def test_sweep_equals_simulate_point_by_point(base_run):
    result, _ = base_run
    assert result.poincare.shape == (12, N_REC, 34)
    assert np.all(result.status == 0)
    for i in (0, 5, 11):
        orbit = simulate(GearParams(omega=OMEGAS[i]), n_periods=N_TR + N_REC, samples_per_period=1)
        assert_allclose(result.poincare[i], orbit.poincare[N_TR:], rtol=1e-12, atol=1e-12)


def test_sweep_matches_simulate_at_period_one_points_with_defaults(kernel):
    # simulate rounds its steps up to a multiple of samples_per_period: a different
    # step count, so this compares two discretisations at the default accuracy.
    omegas = np.array([2.0, 2.4])
    result = sweep(GearParams(), {"omega": omegas}, n_transient=250, n_record=3, settings=SolverSettings(kernel=kernel),
                   output=gearjax.Output(components=["X", "dX"]))
    for i, om in enumerate(omegas):
        orbit = simulate(GearParams(omega=om), n_periods=253, samples_per_period=10)
        assert_allclose(result.poincare[i], np.asarray(orbit.poincare[250:])[:, [0, 17]], atol=1e-6)


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_chunk_size_and_devices_do_not_change_results(base_run, kernel):
    result, _ = base_run
    assert len(jax.devices()) >= 2, "gearjax should expose both CPU cores as devices"
    st = SolverSettings(kernel=kernel)
    one = sweep(GearParams(), {"omega": OMEGAS}, n_transient=N_TR, n_record=N_REC, settings=st,
                output=gearjax.Output(components="all"), execution=gearjax.Execution(chunk_size=12, devices=1))
    assert_allclose(one.poincare, result.poincare, rtol=1e-13, atol=1e-13)
    two = sweep(GearParams(), {"omega": OMEGAS}, n_transient=N_TR, n_record=N_REC, settings=st,
                output=gearjax.Output(components="all"), execution=gearjax.Execution(chunk_size=5, devices=2))
    assert_allclose(two.poincare, result.poincare, rtol=1e-13, atol=1e-13)


def test_a_sweep_smaller_than_a_chunk_runs_a_chunk_of_its_size(tmp_path, kernel):
    """3 points of 5 initial conditions run as one chunk of 4 points (20 lanes), not of
    `chunk_size` (1,280): the file says so, and the results are those of 1-point chunks."""
    st = SolverSettings(kernel=kernel)
    ics = np.asarray(gearjax.default_state(GearParams()))[None] + np.linspace(0.0, 0.4, 5)[:, None]
    kw = dict(n_transient=N_TR, n_record=N_REC, settings=st, y0=ics, output=gearjax.Output(components="all"))
    small = sweep(GearParams(), {"omega": OMEGAS[:3]}, path=tmp_path / "s.h5", **kw,
                  execution=gearjax.Execution(chunk_size=256))
    with h5py.File(tmp_path / "s.h5", "r") as f:
        assert int(f.attrs["chunk_size"]) == 4
    ones = sweep(GearParams(), {"omega": OMEGAS[:3]}, **kw, execution=gearjax.Execution(chunk_size=1))
    assert small.poincare.shape == (3, 5, N_REC, 34)
    assert_allclose(small.poincare, ones.poincare, rtol=1e-13, atol=1e-13)


def test_hdf5_round_trip_and_attributes(base_run, kernel):
    result, path = base_run
    loaded = gearjax.load(path)
    assert_allclose(loaded.poincare, result.poincare)
    assert_allclose(loaded.values["omega"], OMEGAS)
    np.testing.assert_array_equal(loaded.status, result.status)
    with h5py.File(path, "r") as f:
        # Fixed structure (docs/hdf5.md): contiguous, uncompressed, allocated at creation.
        assert f["poincare"].compression is None and f["poincare"].chunks is None
        assert f["omega"].shape == (12,)
        a = f.attrs
        for key in ("version_gearjax", "version_jax", "version_diffrax", "version_numpy", "created",
                    "command_line", "git_commit", "solver_method", "solver_min_steps_per_period", "param_xi"):
            assert key in a, key
        assert "param_omega" not in a  # varied: stored as a dataset instead
        assert a["param_F_M"] == 0.0133579
        assert a["solver_kernel"] == kernel  # the step that ran
        assert f["chunk_done"][...].all()


def test_xarray_opens_with_named_dimensions(base_run):
    xr = pytest.importorskip("xarray")
    _, path = base_run
    ds = xr.open_dataset(path, engine="h5netcdf")
    assert ds["poincare"].dims == ("point", "sample", "state")
    assert ds["omega"].dims == ("point",)
    assert_allclose(ds["omega"].values, OMEGAS)
    ds.close()


def test_failures_stay_local(kernel):
    # K1 = 5 makes the mesh stiffness negative for part of each period: it blows up.
    result = sweep(GearParams(xi=0.0, Cb=0.0, Cbxy=0.0, omega=0.5), {"K1": [0.2, 5.0, 0.3]},
                   n_transient=60, n_record=2, settings=SolverSettings(divergence=1e3, kernel=kernel))
    assert list(result.status != 0) == [False, True, False]
    assert np.all(np.isnan(result.poincare[1])) and np.all(np.isfinite(result.poincare[[0, 2]]))


def test_grid_2d_paired_and_samples():
    vals, shape = gearjax.make_points({"omega": [1.0, 2.0, 3.0], "F_e": [0.1, 0.2]})
    assert shape == (3, 2)
    assert_allclose(vals["omega"], [1, 1, 2, 2, 3, 3])
    assert_allclose(vals["F_e"], [0.1, 0.2] * 3)
    vals, shape = gearjax.make_points({"omega": [1.0, 2.0], "xi": [0.1, 0.2]}, points=gearjax.Points(mode="paired"))
    assert shape == (2,) and list(vals["xi"]) == [0.1, 0.2]
    a, _ = gearjax.make_points({"omega": (0.5, 2.0), "K1": (0.0, 0.4)},
                               points=gearjax.Points(mode="sobol", n_samples=16, seed=3))
    b, _ = gearjax.make_points({"omega": (0.5, 2.0), "K1": (0.0, 0.4)},
                               points=gearjax.Points(mode="sobol", n_samples=16, seed=3))
    assert_allclose(a["omega"], b["omega"])
    assert a["omega"].min() >= 0.5 and a["omega"].max() <= 2.0
    lhs, _ = gearjax.make_points({"omega": (0.5, 2.0)}, points=gearjax.Points(mode="lhs", n_samples=10, seed=1))
    # Latin hypercube: one sample in each of the 10 strata.
    assert sorted(np.floor((lhs["omega"] - 0.5) / 0.15).astype(int)) == list(range(10))


def test_several_initial_conditions_and_components(kernel):
    y0 = np.asarray(gearjax.default_state(GearParams()))
    ics = np.stack([y0, y0 + np.eye(34)[0] * 1.5])
    result = sweep(GearParams(), {"omega": [1.2, 2.5]}, n_transient=N_TR, n_record=N_REC, y0=ics,
                   settings=SolverSettings(kernel=kernel), output=gearjax.Output(components=["X", "dX"]))
    assert result.poincare.shape == (2, 2, N_REC, 2)
    orbit = simulate(GearParams(omega=2.5), n_periods=N_TR + N_REC, y0=ics[1], samples_per_period=1)
    assert_allclose(result.poincare[1, 1], np.asarray(orbit.poincare[N_TR:])[:, [0, 17]], atol=1e-12)


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_continuation_runs_both_ways(kernel):
    om = np.linspace(1.8, 2.6, 5)
    result = sweep(GearParams(), {"omega": om}, n_transient=N_TR, n_record=N_REC,
                   settings=SolverSettings(kernel=kernel), points=gearjax.Points(continuation=True),
                   output=gearjax.Output(components="all"))
    assert result.poincare.shape == (5, 2, N_REC, 34)
    # Upward: point 0 starts from the default state, point 1 from point 0's final state.
    first = simulate(GearParams(omega=om[0]), n_periods=N_TR + N_REC, samples_per_period=1)
    assert_allclose(result.poincare[0, 0], first.poincare[N_TR:], atol=1e-12)
    second = simulate(GearParams(omega=om[1]), n_periods=N_TR + N_REC, y0=result.final_state[0, 0],
                      samples_per_period=1)
    assert_allclose(result.poincare[1, 0], second.poincare[N_TR:], atol=1e-12)
    # Downward: the last point starts from the default state.
    last = simulate(GearParams(omega=om[-1]), n_periods=N_TR + N_REC, samples_per_period=1)
    assert_allclose(result.poincare[-1, 1], last.poincare[N_TR:], atol=1e-12)


def _grouped(kwargs: dict) -> dict:
    """The keywords of a case with the points' and the output's fields on their objects
    (made inside the test: an object checks its fields when it is made)."""
    kwargs = dict(kwargs)
    points = {k: kwargs.pop(k) for k in ("mode", "n_samples", "seed", "continuation") if k in kwargs}
    output = {k: kwargs.pop(k) for k in ("components",) if k in kwargs}
    return {**kwargs, **({"points": gearjax.Points(**points)} if points else {}),
            **({"output": gearjax.Output(**output)} if output else {})}


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        (dict(vary={"omegaa": [1.0]}), "unknown parameter name 'omegaa'"),
        (dict(vary={"omega": []}), "vary['omega'] must be a non-empty 1-D sequence"),
        (dict(vary={"omega": [1.0, np.nan]}), "vary['omega'] holds NaN"),
        (dict(vary={"omega": [1.0, -1.0]}), "'omega' must be > 0, got -1.0"),
        (dict(vary={}), "vary must map at least one parameter"),
        (dict(vary={"omega": [1.0, 2.0], "xi": [0.1]}, mode="paired"), "paired values must have equal lengths"),
        (dict(vary={"omega": (2.0, 1.0)}, mode="sobol", n_samples=4), "low < high"),
        (dict(vary={"omega": (1.0, 2.0)}, mode="sobol"), "needs n_samples >= 1"),
        (dict(vary={"omega": [1.0]}, mode="random"), "mode must be one of"),
        (dict(vary={"omega": [1.0], "xi": [0.1]}, continuation=True), "continuation needs a 1-D grid"),
        (dict(vary={"omega": [1.0]}, n_record=0), "n_record must be an integer >= 1"),
        (dict(vary={"omega": [1.0]}, y0=np.zeros((2, 3))), "last axis of length 34"),
        (dict(vary={"omega": [1.0]}, components=["Q"]), "unknown state component 'Q'"),
        (dict(vary={"omega": [1.0]}, settings=SolverSettings(method="adaptive")), "method must be 'rk4'"),
    ],
)
def test_sweep_bad_input(kwargs, fragment, tmp_path):
    kwargs = {"n_transient": 1, "n_record": 1, **kwargs}
    vary = kwargs.pop("vary")
    out = tmp_path / "bad.h5"
    with pytest.raises(ValueError) as err:
        sweep(GearParams(), vary, path=out, **_grouped(kwargs))
    assert fragment in str(err.value)
    assert not out.exists()


def test_period_classification():
    from gearjax._analysis import distinct_points, period

    t = np.arange(12)
    p1 = np.stack([np.full(12, 0.3), np.full(12, -0.1)], axis=-1)
    p2 = np.stack([np.where(t % 2, 0.5, -0.5), np.zeros(12)], axis=-1)
    chaos = np.random.default_rng(0).normal(size=(12, 2))
    s = np.stack([p1, p2, chaos])
    assert list(distinct_points(s)) == [1, 2, 12]
    assert list(period(s)) == [1, 2, 0]


# Extending the transient of points still settling ---------------------------------

SETTLE_OMEGAS = [1.2, 1.6, 2.0, 2.8]
SETTLE = dict(n_transient=100, n_record=32, execution=gearjax.Execution(chunk_size=2, devices=1, progress=False))


def test_max_transient_extends_the_points_still_settling(tmp_path):
    """Points whose samples still converge after 100 periods run on, chunk by chunk,
    until they repeat; each point's samples equal a plain sweep with that point's
    transient (an independent, uninterrupted integration), and the file keeps it."""
    from gearjax._analysis import ClassifyOptions, sample_period

    path = tmp_path / "settle.h5"
    plain = sweep(GearParams(), {"omega": SETTLE_OMEGAS}, **SETTLE)
    before = [sample_period(x, ClassifyOptions()) for x in np.asarray(plain.poincare)]
    res = sweep(GearParams(), {"omega": SETTLE_OMEGAS}, max_transient=2000, path=path, **SETTLE)
    after = [sample_period(x, ClassifyOptions()) for x in np.asarray(res.poincare)]
    tr = np.asarray(res.transient)
    assert plain.transient is None
    settling = [n == 0 and s > 0 for n, s in before]
    assert any(settling) and not all(settling)
    for i, (was, now) in enumerate(zip(before, after)):
        if settling[i]:
            assert tr[i] > 100 and now[0] > 0  # extended, and periodic now
        else:
            assert tr[i] == 100 and now == was
    for t in np.unique(tr):  # against uninterrupted runs of each transient
        again = sweep(GearParams(), {"omega": SETTLE_OMEGAS}, **{**SETTLE, "n_transient": int(t)})
        sel = tr == t
        assert_allclose(np.asarray(res.poincare)[sel], np.asarray(again.poincare)[sel], rtol=1e-12, atol=1e-12)
        assert_allclose(np.asarray(res.final_state)[sel], np.asarray(again.final_state)[sel], rtol=1e-12,
                        atol=1e-12)  # fmt: skip
    loaded = gearjax.load(path)
    np.testing.assert_array_equal(loaded.transient, tr)
    np.testing.assert_array_equal(loaded.poincare, res.poincare)
    with h5py.File(path) as f:
        assert f["transient"].attrs["description"].startswith("mesh periods")
        assert f.attrs["max_transient"] == "2000"


def test_max_transient_stops_at_its_limit():
    res = sweep(GearParams(), {"omega": SETTLE_OMEGAS}, max_transient=150, extend=10, **SETTLE)
    tr = np.asarray(res.transient)
    assert tr.max() <= 150 and tr.max() > 100  # 100 + 32 + 10 = 142 ran; one more would pass 150
    assert set(np.unique(tr)) <= {100, 142}


@pytest.mark.parametrize(
    "kw, match",
    [(dict(max_transient=50), "at least n_transient"), (dict(extend=10), "give max_transient too"),
     (dict(max_transient=500, extend=0), "extend"),
     (dict(max_transient=500, points=gearjax.Points(continuation=True)), "continuation")],
)  # fmt: skip
def test_max_transient_bad_input(kw, match):
    with pytest.raises(ValueError, match=match):
        sweep(GearParams(), {"omega": SETTLE_OMEGAS}, **{**SETTLE, **kw})


@pytest.mark.slow  # a CLI kill and resume (22 s); tests/test_files.py has the fast ones
def test_max_transient_killed_run_resumes_identical(tmp_path):
    """The transient is committed with its chunk: a run killed after its first chunk
    and resumed gives the uninterrupted run's file, bit for bit in every dataset."""
    import os
    import subprocess
    import sys

    args = ["sweep", "--vary", "omega=" + ",".join(map(str, SETTLE_OMEGAS)), "--transient", "100", "--record", "32",
            "--chunk-size", "2", "--devices", "1", "--max-transient", "2000", "--no-png", "-q"]  # fmt: skip

    def cli(*extra, env=None):
        return subprocess.run([sys.executable, "-m", "gearjax.cli", *args, *extra], capture_output=True, text=True,
                              env={**os.environ, **(env or {})})  # fmt: skip

    whole, cut = tmp_path / "whole.h5", tmp_path / "cut.h5"
    assert cli("-o", str(whole)).returncode == 0
    r = cli("-o", str(cut), env={"GEARJAX_FAULT_KILL_AFTER_CHUNKS": "1"})
    assert r.returncode == -9
    assert gearjax._io.read_sweep(cut)["chunk_done"].tolist() == [True, False]
    r = subprocess.run([sys.executable, "-m", "gearjax.cli", "sweep", "--resume", "-o", str(cut), "--no-png", "-q"],
                       capture_output=True, text=True)  # fmt: skip
    assert r.returncode == 0, r.stderr
    with h5py.File(whole) as a, h5py.File(cut) as b:
        for name in ("poincare", "final_state", "status", "transient", "chunk_done", "chunk_checksum"):
            np.testing.assert_array_equal(a[name][...], b[name][...], err_msg=name)


OLD_FILES = __import__("pathlib").Path(__file__).parent / "data"
"""Sweep files written by gearjax at commit 444f39a (before SweepSpec): 6 points of
`omega` in [0.5, 2.5], 5 + 4 periods, components X and dX, chunks of 2; the partial one
was killed after its first chunk."""


def test_spec_writes_the_attributes_files_hold(base_run):
    result, path = base_run
    spec = result.spec
    assert isinstance(spec, gearjax.SweepSpec) and spec.grid_shape == (12,) and spec.names == ("omega",)
    with h5py.File(path, "r", locking=False) as f:
        attrs = dict(f.attrs)
    for k, v in spec.to_attrs().items():
        assert attrs[k] == v, k
    back = gearjax.load(path).spec
    assert back.to_attrs() == spec.to_attrs()
    assert back.settings == spec.settings and back.recorded == spec.recorded
    assert float(back.params.F_M) == float(spec.params.F_M)


@pytest.mark.parametrize("kw, match", [
    (dict(grid_shape=(3,)), "does not fit vary"),
    (dict(mode="spiral"), "mode must be one of"),
    (dict(vary={"omega": [1.0, 2.0], "F_e": [0.1, 0.2]}, grid_shape=(2, 2), continuation=True, single=False),
     "continuation needs a 1-D grid"),
    (dict(n_ic=2), "single means one initial condition"),
    (dict(max_transient=10), "go together"),
    (dict(labels={"colour": "red"}), "unknown labels key"),
])  # fmt: skip
def test_spec_is_checked(kw, match):
    args = dict(params=GearParams(), vary={"omega": [1.0, 2.0]}, n_transient=1, n_record=1, grid_shape=(2,))
    with pytest.raises(ValueError, match=match):
        gearjax.SweepSpec(**{**args, **kw})


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_old_file_loads_resumes_analyses_and_plots(tmp_path):
    import shutil

    import gearjax.plot as gplot

    old = gearjax.load(OLD_FILES / "old_sweep_444f39a.h5")
    assert old.spec.mode == "grid" and old.spec.single and old.spec.components == (0, 17)
    assert old.spec.n_transient == 5 and old.spec.n_record == 4 and old.poincare.shape == (6, 4, 2)
    assert_allclose(old.values["omega"], np.linspace(0.5, 2.5, 6))
    assert np.all(old.status == 0)
    part = tmp_path / "partial.h5"
    shutil.copy(OLD_FILES / "old_partial_444f39a.h5", part)
    assert gearjax.load(part).status.tolist() == [0, 0, -1, -1, -1, -1]
    done = gearjax.resume(part, execution=gearjax.Execution(progress=False))
    # the same chunks through the same step: the resumed points equal the uninterrupted run's
    assert_allclose(done.poincare, old.poincare, rtol=1e-12, atol=1e-12)
    assert np.all(done.status == 0) and done.spec.to_attrs() == old.spec.to_attrs()
    analysis = gearjax.analyse(part, execution=gearjax.Execution(progress=False))
    assert isinstance(analysis, gearjax.AnalysisResult)
    np.testing.assert_array_equal(analysis["motion"], analysis.motion)
    assert analysis.done.all() and np.all(analysis.status == 0)
    assert gearjax.read_analysis(part).options == analysis.options
    table = gearjax.ranges(part)
    assert isinstance(table, gearjax.RangesResult) and table["name"] == "omega"
    assert table.to_json()["values"] == sorted(old.values["omega"].tolist())
    # Read-only mappings with the old dicts' keys, as the code written against them expects.
    assert "ranges" in table and "nope" not in table and table.get("nope", 1) == 1
    assert dict(table.items()) == table.to_json() and sorted(table) == sorted(table.keys())
    assert "motion" in analysis and len(analysis) == len(list(analysis.keys()))
    # One family of results (issue 33): the ranges are StableRange results, no NamedTuples.
    assert all(isinstance(r, gearjax.StableRange) and r.name == "omega" for r in table.ranges)
    assert all(isinstance(t, gearjax.Transition) and not isinstance(t, tuple) for t in table.transitions)
    for data in (gearjax.load(part), gearjax._io.read_sweep(part)):
        gplot.save(gplot.sweep_figure(data, analysis=analysis), tmp_path / "a.png")
        gplot.save(gplot.sweep_figure(data, overlay=[old]), tmp_path / "b.png")
    assert (tmp_path / "a.png").stat().st_size > 0


def test_one_status_table():
    from gearjax._integrate import STATUS_SHORT_NAMES
    from gearjax._integrate._outcomes import STATUS_CODES
    from gearjax.cli._text import SHORT_STATUS

    assert SHORT_STATUS is STATUS_SHORT_NAMES and gearjax._io.STATUS_NOT_RUN == gearjax.STATUS_NOT_RUN == -1
    assert sorted(STATUS_SHORT_NAMES) == [-1, *range(len(STATUS_CODES))]


def test_default_records_the_chart_components(base_run, tmp_path):
    # by default a sweep keeps the 10 state entries the figures and the analysis use
    # (the samples of all 34 are the same numbers, column for column)
    full, _ = base_run
    chart = [gearjax.STATE_LABELS.index(c) for c in gearjax.CHART_COMPONENTS]
    r = sweep(GearParams(), {"omega": OMEGAS[:4]}, n_transient=N_TR, n_record=N_REC, path=tmp_path / "c.h5",
              execution=gearjax.Execution(chunk_size=4))
    assert r.components == tuple(chart) and r.poincare.shape == (4, N_REC, 10)
    assert_allclose(r.poincare, full.poincare[:4][..., chart], rtol=0, atol=1e-12)
    assert gearjax.load(tmp_path / "c.h5").components == tuple(chart)
    # a figure's quantities are kept too; "all" keeps all 34; a bad word is refused
    r = sweep(GearParams(), {"omega": OMEGAS[:2]}, n_transient=2, n_record=2,
              output=gearjax.Output(labels={"quantities": ["Xb1", "lam"]}))
    assert r.components == tuple(chart) + (gearjax.STATE_LABELS.index("Xb1"),)
    assert sweep(GearParams(), {"omega": OMEGAS[:2]}, n_transient=2, n_record=2,
                 output=gearjax.Output(components="all")).components == \
        tuple(range(34))
    with pytest.raises(ValueError, match="components must be 'chart', 'all'"):
        sweep(GearParams(), {"omega": OMEGAS[:2]}, n_transient=2, n_record=2, output=gearjax.Output(components="some"))
