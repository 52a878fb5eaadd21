"""Motion classes on constructed sample sets and on known points; the analysis of a
sweep file; stable ranges and located bifurcations."""

import json
import signal

import h5py
import numpy as np
import pytest
from helpers import ENV
from helpers import run_cli as run
from numpy.testing import assert_allclose

import gearjax
from gearjax._analysis import (
    CHAOTIC,
    DIVERGED,
    FAILED,
    NOT_ANALYSED,
    NOT_SETTLED,
    PERIODIC,
    QUASI_PERIODIC,
    ClassifyOptions,
    classify,
    sample_period,
)


def _orbit_samples(period, n=100, comps=4, seed=0):
    pts = np.random.default_rng(seed).standard_normal((period, comps))
    return np.stack([pts[j % period] for j in range(n)])


@pytest.mark.parametrize("n", [1, 2, 3, 7, 32])
def test_period_n_is_found(n):
    x = _orbit_samples(n)
    assert sample_period(x) == (n, 0)
    # Rounding-level noise does not hide it; noise above rtol of the attractor's size does.
    noisy = x + 1e-9 * np.random.default_rng(1).standard_normal(x.shape)
    assert sample_period(noisy)[0] == n
    assert sample_period(x + 1e-3 * np.random.default_rng(2).standard_normal(x.shape))[0] == 0


def test_tolerance_is_relative_to_the_attractor_size():
    x = _orbit_samples(3)
    for scale in (1e-6, 1.0, 1e4):
        noisy = scale * (x + 1e-8 * np.random.default_rng(3).standard_normal(x.shape))
        assert sample_period(noisy)[0] == 3


def test_a_decaying_transient_is_not_settled():
    j = np.arange(100)[:, None]
    orbit = _orbit_samples(2)
    # A transient decaying like the reference's least damped lateral mode (exp(-0.013 tau)
    # at omega = 2, period pi): a drift of about 1e-3 over the record.
    x = orbit + 1e-3 * np.exp(-0.013 * np.pi * j) * np.cos(0.4 * j)
    assert sample_period(x) == (0, 2)
    motion, period = classify(x[None], np.array([-0.013]))
    assert motion[0] == NOT_SETTLED and period[0] == 2
    # ... and once it has decayed below rtol it is periodic.
    x = orbit + 1e-3 * np.exp(-0.013 * np.pi * (j + 1500)) * np.cos(0.4 * j)
    assert sample_period(x) == (2, 0)


def test_transient_turning_one_fifth_per_period_settles_onto_period_one():
    # A decaying oscillation that turns by 2 pi / 5 per period nearly repeats at lag 5:
    # that is a period-1 orbit being approached, not a period-5 one.
    j = np.arange(100)[:, None]
    x = np.ones((100, 3)) + 2e-6 * 0.999**j * np.cos(2 * np.pi * j / 5 + np.arange(3))
    assert sample_period(x) == (0, 1)


def test_classes_from_samples_and_exponent():
    rng = np.random.default_rng(4)
    periodic = _orbit_samples(4)
    theta = 2 * np.pi * 0.5**0.5 * np.arange(100)
    torus = np.stack([np.cos(theta), np.sin(theta), 0.3 * np.cos(2 * theta)], axis=1)  # an invariant circle
    cloud = rng.standard_normal((100, 3))
    samples = np.stack([periodic[:, :3], torus, cloud, cloud, torus])
    lyap = np.array([-0.01, 1e-4, 0.05, np.nan, np.nan])
    status = np.array([0, 0, 0, 0, 2])
    motion, period = classify(samples, lyap, status)
    assert motion.tolist() == [PERIODIC, QUASI_PERIODIC, CHAOTIC, NOT_ANALYSED, DIVERGED]
    assert period.tolist() == [4, 0, 0, 0, 0]
    m, _ = classify(samples[:1], None, np.array([4]))
    assert m[0] == FAILED
    m, _ = classify(samples[:1], None, np.array([-1]))
    assert m[0] == NOT_ANALYSED
    tight = ClassifyOptions(lyapunov_tol=1e-5)
    assert classify(torus[None], np.array([1e-4]), options=tight)[0][0] == CHAOTIC
    assert gearjax.motion_label(PERIODIC, 3) == "period-3" and gearjax.motion_label(CHAOTIC) == "chaotic"


@pytest.fixture(scope="module")
def analysed(tmp_path_factory):
    """A small omega sweep through the period-1 range and its loss of stability."""
    d = tmp_path_factory.mktemp("analyse")
    out = d / "a.h5"
    r = run("sweep", "--vary", "omega=1.45:2.5:12", "--transient", "300", "--record", "60", "--chunk-size", "4",
            "--analyse", "-o", str(out))
    assert r.returncode == 0, r.stderr
    return out, r.stdout


def test_analyse_writes_the_datasets(analysed):
    out, stdout = analysed
    assert "analyse: 12 points" in stdout and "period-1" in stdout
    a = gearjax.read_analysis(out)
    assert a["done"].all()
    with h5py.File(out, "r") as f:
        names = json.loads(f["motion"].attrs["names"])
        assert names == list(gearjax.MOTION_NAMES)
        for name in ("motion", "motion_period", "lyapunov", "max_multiplier"):
            assert f[name].shape == (12,) and f[name].dims[0][0].name == "/point"
    ok = a["motion"] == PERIODIC
    assert ok.sum() >= 6
    # Each periodic point's exponent is log|mu| / (n T) of its orbit.
    omega = gearjax.load(out).values["omega"]
    expected = np.log(a["max_multiplier"][ok]) * omega[ok] / (2 * np.pi * a["motion_period"][ok])
    assert_allclose(a["lyapunov"][ok], expected)
    # The orbit an independent call finds at one periodic point has that multiplier.
    i = int(np.flatnonzero(ok & (a["motion_period"] == 1))[0])
    data = gearjax.load(out)
    orb = gearjax.periodic_orbit(gearjax.GearParams(omega=omega[i]), y0=data.final_state[i])
    assert_allclose(float(orb.max_multiplier), a["max_multiplier"][i], rtol=1e-9)


def test_analysis_reads_with_xarray(analysed):
    xr = pytest.importorskip("xarray")
    ds = xr.open_dataset(analysed[0], engine="h5netcdf", phony_dims="access")
    assert ds["motion"].dims == ("point",) and ds["lyapunov"].sizes["point"] == 12


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_ranges_locates_the_stability_loss(analysed, tmp_path):
    out, _ = analysed
    js = tmp_path / "r.json"
    r = run("ranges", str(out), "--json", str(js))
    assert r.returncode == 0, r.stderr
    assert "ranges of period-1" in r.stdout and "transitions:" in r.stdout
    table = json.loads(js.read_text())
    assert table["name"] == "omega" and table["ranges"]
    refined = [t for t in table["transitions"] if t["kind"] in ("fold", "period-doubling", "Neimark-Sacker")]
    for t in refined:
        assert t["resolution"] <= 1e-6
        # Independently: just inside the stable orbit's side |mu| < 1, just outside > 1 (or no orbit).
        side = [e for e in table["ranges"] if e["lo_end"] == t or e["hi_end"] == t]
        if not side:
            continue
        inside = t["value"] + (1e-5 if side[0]["lo_end"] == t else -1e-5)
        outside = t["value"] - (1e-5 if side[0]["lo_end"] == t else -1e-5)
        data = gearjax.load(out)
        j = int(np.argmin(np.abs(data.values["omega"] - inside)))
        mi = gearjax.periodic_orbit(gearjax.GearParams(omega=inside), y0=data.final_state[j])
        mo = gearjax.periodic_orbit(gearjax.GearParams(omega=outside), y0=mi.y0)
        assert bool(mi.stable)
        assert not bool(mo.stable)


def test_ranges_json_to_stdout_alone(analysed):
    """`--json -`: standard output is the JSON alone (it can be piped); the report goes to stderr."""
    out, _ = analysed
    r = run("ranges", str(out), "--json", "-", "--no-refine")
    assert r.returncode == 0, r.stderr
    table = json.loads(r.stdout)
    assert table["name"] == "omega" and "transitions" in table
    assert "ranges of period-1" in r.stderr


@pytest.mark.slow
def test_analyse_resumes_after_a_kill(tmp_path):
    out = tmp_path / "k.h5"
    r = run("sweep", "--vary", "omega=0.4:2.6:10", "--transient", "30", "--record", "40", "--no-png", "-q",
            "-o", str(out))
    assert r.returncode == 0, r.stderr
    ref = tmp_path / "ref.h5"
    ref.write_bytes(out.read_bytes())
    env = {**ENV, "GEARJAX_FAULT_KILL_AFTER_ANALYSIS_CHUNKS": "1"}
    r = run("analyse", str(out), "--no-png", "-q", "--chunk-size", "4", env=env)
    assert r.returncode == -signal.SIGKILL
    part = gearjax._io.read_analysis_arrays(out)
    assert gearjax.read_analysis(out)["done"].all() == False  # noqa: E712
    assert np.isfinite(part["lyapunov"]).sum() >= 1
    r = run("analyse", str(out), "--no-png", "-q", "--chunk-size", "4", subprocess=True)
    assert r.returncode == 0, r.stderr
    r = run("analyse", str(ref), "--no-png", "-q", "--chunk-size", "4", subprocess=True)
    assert r.returncode == 0, r.stderr
    a, b = gearjax.read_analysis(out), gearjax.read_analysis(ref)
    for k in ("motion", "motion_period", "lyapunov", "max_multiplier", "bifurcation"):
        np.testing.assert_array_equal(a[k], b[k])


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_analyse_bad_input(tmp_path, analysed):
    txt = tmp_path / "x.h5"
    txt.write_text("hello")
    r = run("analyse", str(txt))
    assert r.returncode != 0 and "not an HDF5 file" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    orbit = tmp_path / "o.h5"
    r = run("orbit", "--set", "omega=2", "--transient", "1", "--record", "1", "-o", str(orbit), "-q")
    assert r.returncode == 0, r.stderr
    r = run("analyse", str(orbit))
    assert r.returncode != 0 and "not a 'sweep'" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = run("ranges", str(orbit))
    assert r.returncode != 0 and len(r.stderr.strip().splitlines()) == 1
    before = analysed[0].read_bytes()
    r = run("analyse", str(analysed[0]), "--max-period", "0")
    assert r.returncode != 0 and "max-period" in r.stderr
    assert analysed[0].read_bytes() == before


def test_points_still_settling_onto_a_stable_orbit_join_its_range():
    """A point classed "not settled" whose approached period-1 orbit was found stable
    belongs to the period-1 range (the orbit exists and attracts); one whose orbit is
    unstable, or that approaches nothing found, splits it."""
    P, N, C = gearjax._analysis.PERIODIC, gearjax._analysis.NOT_SETTLED, gearjax._analysis.CHAOTIC
    values = np.arange(7.0)
    motion = np.array([P, N, P, P, N, C, P])
    period = np.array([1, 1, 1, 1, 1, 0, 1])
    mu = np.array([0.5, 0.6, 0.7, 0.8, 1.2, np.nan, 0.5])
    kw = dict(settings=gearjax.SolverSettings(), refine=False)
    analysis = dict(motion=motion, motion_period=period, max_multiplier=mu)
    ranges = gearjax.stable_ranges(gearjax.GearParams(), "omega", values, analysis, np.zeros((7, 34)), **kw)
    assert [(r.lo, r.hi, r.n_points) for r in ranges] == [(0.0, 3.5, 4), (5.5, 6.0, 1)]
    with pytest.warns(DeprecationWarning, match=r"stable_ranges\(params, name, values, motion, period"):
        old = gearjax.stable_ranges(gearjax.GearParams(), "omega", values, motion, period, mu, np.zeros((7, 34)),
                                    **kw)  # fmt: skip
    assert [(r.lo, r.hi) for r in old] == [(r.lo, r.hi) for r in ranges]
    assert ranges[0].hi_end.left == "period-1" and ranges[0].hi_end.right == "not settled"


def test_analyse_streams_the_samples_in_blocks(analysed, tmp_path, monkeypatch):
    # `analyse` reads the samples a block of points at a time (memory flat in the number
    # of points): blocks of 5 points (three blocks, the last short) give the same analysis
    # as one block, and a damaged chunk is still found before any work
    import shutil

    from gearjax._sweep import _analyse

    out, _ = analysed
    whole, blocks = tmp_path / "whole.h5", tmp_path / "blocks.h5"
    shutil.copy(out, whole)
    shutil.copy(out, blocks)
    opts = gearjax.AnalysisOptions(n_lyapunov=101)  # other options than the file's: analysed anew
    one = gearjax.analyse(whole, overwrite=True, options=opts)
    n_record, n_comp = 60, len(gearjax.load(out).components)
    monkeypatch.setattr(_analyse, "_BLOCK_BYTES", 5 * 8 * n_record * n_comp)
    three = gearjax.analyse(blocks, overwrite=True, options=opts)
    for k in ("motion", "motion_period", "lyapunov", "max_multiplier", "bifurcation"):
        np.testing.assert_array_equal(three[k], one[k])
    with h5py.File(blocks, "r+") as f:
        f["poincare"][7, 3, 0] += 1.0  # point 7 is in chunk 1 (chunks of 4)
    with pytest.raises(gearjax.DamagedFile, match=r"chunk\(s\) 1 do not match"):
        gearjax.analyse(blocks, overwrite=True)



TWO_DEVICES = """
import json
import numpy as np
import gearjax as gj
import jax
assert len(jax.devices()) == 2
S = gj.SolverSettings(min_steps_per_period=32, max_step=0.5)
pts = gj.GearParams(eps=0.05).replace(omega=np.linspace(1.4, 2.6, 40), F_e=np.linspace(0.9, 0.2, 40))
s, y, st = gj.poincare_batch(pts, np.zeros((40, 34)), 60, 16, S)
opts = gj.AnalysisOptions(n_lyapunov=16, max_newton_period=4)
out = {}
for nd in (2, 1):
    a = gj.analyse_points(pts, np.asarray(s), np.asarray(y), np.asarray(st), settings=S, options=opts,
                          execution=gj.Execution(devices=nd))
    out[nd] = {k: np.nan_to_num(np.asarray(a[k], float), nan=-9.0).tolist()
               for k in ("motion", "motion_period", "lyapunov", "max_multiplier", "bifurcation")}
print("RESULT " + json.dumps(out))
"""


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_the_analysis_on_two_devices_at_once_is_the_analysis_on_one():
    """Two CPU devices run the orbit and exponent batches at once (each device's half
    of the lanes): to the bit the analysis on one device (in a separate process with two
    devices and a time limit, since a hang is how this goes wrong: see below)."""
    import subprocess
    import sys

    env = {**ENV, "XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
    out = subprocess.run([sys.executable, "-c", TWO_DEVICES], capture_output=True, text=True, env=env, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    res = json.loads([x for x in out.stdout.splitlines() if x.startswith("RESULT ")][-1][len("RESULT "):])
    two, one = res["2"], res["1"]
    assert two == one
    # Both kinds of batch ran: orbits found (multipliers) and exponents by tangent integration.
    assert sum(m >= 0 for m in one["max_multiplier"]) >= 5
    assert sum(m == -9.0 for m in one["max_multiplier"]) >= 5


def test_the_orbit_batch_program_has_no_batched_lapack_call():
    """jaxlib's CPU LAPACK kernels spread a batch of matrices over the one intra-op
    thread pool and wait for the parts; two devices' programs at once in such calls
    wait for each other's threads and the process hangs (it did, on the 10^5-point
    chart's analysis). So every LAPACK call of the orbit batch program (Newton's LU,
    the multipliers' eigenvalues) takes one matrix: the batch loops over them."""
    import re

    import jax
    import jax.numpy as jnp

    from gearjax._orbits import Shooting
    from gearjax._orbits._batch import orbit_batch_program

    S = gearjax.SolverSettings(min_steps_per_period=32, max_step=0.5)
    p = gearjax.GearParams(eps=0.05).broadcast((16,))
    p = jax.tree.map(lambda a: jnp.asarray(a, float), p)
    f = orbit_batch_program(S, Shooting(one_at_a_time=True))

    def lapack_calls(f):  # (target, shape of the first operand) of each LAPACK call
        hlo = jax.jit(f).lower(p, jnp.zeros((16, 34)), jnp.ones(16, jnp.int32)).as_text()
        return re.findall(r"custom_call @(lapack_\w+)\(.*?\).*?: \(tensor<((?:\d+x)*\d+)xf64>", hlo)

    calls = lapack_calls(f)
    assert {name for name, _ in calls} >= {"lapack_dgetrf_ffi", "lapack_dgeev_ffi"}
    assert all(shape == "34x34" for _, shape in calls), calls
    # Without it (lineax's LU under vmap), the same program has a batched LU.
    assert ("lapack_dgetrf_ffi", "16x34x34") in lapack_calls(orbit_batch_program(S, Shooting()))


# Not-settled points resolved ---------------------------------------------------------


def _orbit_and_approach(n=3, mu=0.9, scale=0.05, n_record=100, seed=0):
    """A period-`n` orbit (its `(n, 34)` points P^1..P^n) and samples of its first ten
    entries that approach it geometrically (the distance times `mu` each period)."""
    rng = np.random.default_rng(seed)
    orbit = rng.normal(size=(n, 34))
    k = np.arange(n_record)
    offset = rng.normal(size=10) * scale
    samples = orbit[k % n][:, :10] + (mu ** k)[:, None] * offset
    return orbit, samples


def test_an_approach_is_checked_by_its_distance_order_and_least_period():
    from gearjax._analysis import ClassifyOptions, approach_check
    from gearjax._analysis._approach import least_period

    opts = ClassifyOptions()
    orbit, samples = _orbit_and_approach(3, 0.95)
    ok, d, dist = approach_check(samples, orbit, 3, range(10), opts)
    size = gearjax._analysis.attractor_size(samples)
    assert ok and d == 3
    assert dist == pytest.approx(np.max(np.abs(samples[-1] - orbit[99 % 3, :10])) / size)
    # moving away from the orbit (though still close): refused
    assert not approach_check(_orbit_and_approach(3, 1.02, 1e-5)[1], orbit, 3, range(10), opts)[0]
    # visiting the orbit's points in another order: refused
    assert not approach_check(samples, orbit[[1, 0, 2]], 3, range(10), opts)[0]
    # approaching, but still far from it (a few % of the attractor's size): refused
    far = _orbit_and_approach(3, 0.99, 1.0)[1]
    assert not approach_check(far, orbit, 3, range(10), opts)[0]
    assert approach_check(far, orbit, 3, range(10), opts._replace(settling=0.9))[2] > 1e-2
    # a "period-6" orbit whose points repeat after 3 has least period 3
    six = np.concatenate([orbit, orbit])
    assert least_period(six, 6, 1e-9) == 3 and least_period(orbit, 3, 1e-9) == 3
    assert approach_check(samples, six, 6, range(10), opts)[:2] == (True, 3)


def test_the_periods_of_many_points_at_once_are_those_of_each():
    from gearjax._analysis._classify import _sample_period, _sample_periods

    rng = np.random.default_rng(1)
    rows = []
    for n in (1, 2, 3, 4, 5, 6, 8):
        base = np.tile(rng.normal(size=(n, 10)), (100 // n + 1, 1))[:100]
        rows += [base, base + (0.9 ** np.arange(100))[:, None] * rng.normal(size=10) * 1e-3,
                 base + (0.999 ** np.arange(100))[:, None] * rng.normal(size=10) * 1e-2]  # fmt: skip
    rows.append(rng.normal(size=(100, 10)))  # no period
    turning = np.cos(2 * np.pi * np.arange(100) / 5)[:, None] * 1e-7 * 0.8 ** np.arange(100)[:, None] + 1.0
    rows.append(np.repeat(turning, 10, axis=1))  # settling onto period 1 through a turning transient
    x = np.array(rows)
    x[3, 7, 2] = np.nan
    for opts in (gearjax.ClassifyOptions(), gearjax.ClassifyOptions(rtol=1e-4, max_period=12)):
        want = np.array([_sample_period(r, opts) for r in x])
        np.testing.assert_array_equal(_sample_periods(x, opts, block=7), want)
    assert {tuple(v) for v in want} >= {(1, 0), (0, 1), (0, 0)}


@pytest.mark.slow  # compile-heavy: a sweep, its analysis, the shooting and the longer integrations
def test_points_that_contract_are_labelled_with_the_orbit_they_approach(tmp_path):
    """omega 2.3-2.6, F_e 0.6-0.9: a box of the chart where most points contract onto a
    period-3 orbit without settling in 300 + 100 periods. Resolved, at most 2 % stay
    not settled; each relabelled point's orbit is converged and stable; and 4,000
    periods more from its final state, its samples repeat with the labelled period."""
    import jax.numpy as jnp

    out = tmp_path / "box.h5"
    vary = {"omega": np.linspace(2.3, 2.6, 8), "F_e": np.linspace(0.6, 0.9, 8)}
    base = gearjax.GearParams(eps=0.05)
    gearjax.sweep(base, vary, n_transient=300, n_record=100, path=out, output=gearjax.Output(keep_in_memory=False))
    before = gearjax.analyse(out, options=gearjax.AnalysisOptions(resolve=False))
    after = gearjax.analyse(out, overwrite=True)
    m0, m1 = before.first("motion"), after.first("motion")
    assert np.mean(m0 == NOT_SETTLED) > 0.3
    assert np.mean(m1 == NOT_SETTLED) <= 0.02
    moved = m0 != m1
    assert np.all(m0[moved] == NOT_SETTLED) and np.all(m1[moved] == PERIODIC)
    ap = after.first("approached")
    assert np.all(ap[moved] > 0) and np.all(ap[~moved] == 0)
    np.testing.assert_array_equal(after.first("motion_period")[~moved], before.first("motion_period")[~moved])
    by_shooting = ap == gearjax.APPROACH_NAMES.index("shooting")
    assert by_shooting.sum() > 0.3 * len(ap)
    mu = after.first("max_multiplier")[by_shooting]
    dist = after.first("approach_distance")[by_shooting]
    assert np.all(mu < 1) and np.all((dist > 0) & (dist <= 1e-2))
    assert np.all(np.isnan(after.first("approach_distance")[~by_shooting]))
    # An independent, much longer integration from the sweep's final state.
    data = gearjax.load(out)
    rows = np.flatnonzero(moved)
    params = base.replace(**{k: jnp.asarray(v[rows]) for k, v in data.values.items()})
    sec = gearjax.poincare_batch(params, jnp.asarray(data.final_state[rows]), 4000, 100, gearjax.SolverSettings(),
                                 components=tuple(data.spec.recorded))  # fmt: skip
    periods = [gearjax.sample_period(x).period for x in np.asarray(sec.samples)]
    np.testing.assert_array_equal(periods, after.first("motion_period")[rows])
    # The in-memory analysis labels the points alike.
    from gearjax._sweep._chunks import batch_params

    pts = gearjax.analyse_points(batch_params(base, data.values), data.poincare, data.final_state, data.status,
                                 settings=data.spec.settings)  # fmt: skip
    np.testing.assert_array_equal(pts.motion, m1)
    np.testing.assert_array_equal(pts.approached, ap)
