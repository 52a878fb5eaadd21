"""The mesh measures in sweeps and files: recorded by default, equal to
`gearjax.mesh_measures`, resumed and merged like the samples, drawn by `gearjax plot`."""

import h5py
import numpy as np
import pytest
from helpers import run_cli

import gearjax
from gearjax._integrate import SWEEP_DATASETS

P = gearjax.GearParams(eps=0.05)
OMEGA = np.linspace(1.2, 2.6, 12)
EX = dict(chunk_size=4, devices=1, progress=False)
KW = dict(n_transient=20, n_record=6, execution=gearjax.Execution(**EX))


def test_a_sweep_records_the_measures_of_mesh_measures(tmp_path):
    path = tmp_path / "s.h5"
    r = gearjax.sweep(P, {"omega": OMEGA}, path=path, **KW)
    assert set(r.mesh) == set(SWEEP_DATASETS) and r.spec.measures
    assert r.mesh["orders"].shape == (len(OMEGA), len(gearjax.MESH_ORDERS))
    m = gearjax.mesh_measures(P.replace(omega=OMEGA), n_transient=20, n_record=6)
    np.testing.assert_allclose(r.mesh["dynamic_factor"], m.dynamic_factor, rtol=1e-12)
    np.testing.assert_allclose(r.mesh["orders"], m.orders, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(r.mesh["contact_regime"], m.regime)
    back = gearjax.load(path)
    for name in SWEEP_DATASETS:
        np.testing.assert_array_equal(back.mesh[name], r.mesh[name], err_msg=name)
    with h5py.File(path, "r") as f:
        assert f["contact_regime"].dtype == np.int8
        np.testing.assert_allclose(f["order"][...], gearjax.MESH_ORDERS)


def test_without_measures_the_file_is_as_before(tmp_path):
    r = gearjax.sweep(P, {"omega": OMEGA[:4]}, path=tmp_path / "n.h5", **KW, output=gearjax.Output(measures=False))
    assert r.mesh is None and not r.spec.measures
    with h5py.File(tmp_path / "n.h5", "r") as f:
        assert not any(n in f for n in SWEEP_DATASETS) and "measures" not in f.attrs
    assert gearjax.load(tmp_path / "n.h5").mesh is None


def test_shards_merge_to_the_whole_run_and_a_continuation_has_both_directions(tmp_path):
    whole = gearjax.sweep(P, {"omega": OMEGA}, path=tmp_path / "w.h5", **KW)
    for i in range(2):
        gearjax.sweep(P, {"omega": OMEGA}, path=tmp_path / f"s{i}.h5",
                      **{**KW, "execution": gearjax.Execution(**EX, shard=(i, 2))})
    gearjax.merge([tmp_path / "s0.h5", tmp_path / "s1.h5"], tmp_path / "m.h5")
    merged = gearjax.load(tmp_path / "m.h5")
    for name in SWEEP_DATASETS:
        np.testing.assert_array_equal(merged.mesh[name], whole.mesh[name], err_msg=name)
    c = gearjax.sweep(P, {"omega": OMEGA[:5]}, n_transient=20, n_record=6, points=gearjax.Points(continuation=True),
                      execution=gearjax.Execution(progress=False))
    assert c.mesh["dynamic_factor"].shape == (5, 2) and np.all(np.isfinite(c.mesh["dynamic_factor"]))


def test_a_resumed_sweep_has_the_measures_of_an_uninterrupted_one(tmp_path):
    args = ["sweep", "--vary", "omega=1.2:2.6:8", "--set", "eps=0.05", "--transient", "10", "--record", "4",
            "--chunk-size", "2", "--devices", "1", "--no-png", "-q"]
    assert run_cli(*args, "-o", tmp_path / "a.h5").returncode == 0
    env = {**__import__("os").environ, "GEARJAX_FAULT_FAIL_AT_WRITE": "40"}
    r = run_cli(*args, "-o", tmp_path / "b.h5", env=env)
    assert r.returncode == 1, r.stderr
    assert run_cli("sweep", "--resume", "-o", tmp_path / "b.h5", "-q", "--no-png").returncode == 0
    a, b = gearjax.load(tmp_path / "a.h5"), gearjax.load(tmp_path / "b.h5")
    for name in SWEEP_DATASETS:
        np.testing.assert_array_equal(a.mesh[name], b.mesh[name], err_msg=name)


@pytest.fixture(scope="module")
def preset_sweep(tmp_path_factory):
    d = tmp_path_factory.mktemp("mesh")
    r = run_cli("sweep", "--preset", "reference", "--vary", "omega=0.5:2.5:12", "--transient", "10", "--record",
                "4", "-q", "--no-png", "-o", d / "ref.h5")  # fmt: skip
    assert r.returncode == 0, r.stderr
    return d / "ref.h5"


@pytest.mark.parametrize("flags", [("--quantity", "dynamic_factor,dte_rms", "--rpm"), ("--orders", "--rpm"),
                                   ("--regimes",), ("--quantity", "separated_fraction")])
def test_plot_draws_the_gear_figures(preset_sweep, tmp_path, flags):
    out = tmp_path / "f.png"
    r = run_cli("plot", preset_sweep, *flags, "-o", out)
    assert r.returncode == 0, r.stderr
    assert out.stat().st_size > 20_000


def test_plot_refuses_what_it_cannot_draw(preset_sweep, tmp_path):
    r = gearjax.sweep(P, {"omega": OMEGA[:4]}, path=tmp_path / "plain.h5", **KW)
    assert r.spec.label("rpm_per_omega") is None
    out = run_cli("plot", tmp_path / "plain.h5", "--rpm", "-o", tmp_path / "x.png")
    assert out.returncode == 2 and "rpm needs" in out.stderr
    gearjax.sweep(P, {"omega": OMEGA[:4]}, path=tmp_path / "none.h5", **KW, output=gearjax.Output(measures=False))
    out = run_cli("plot", tmp_path / "none.h5", "--orders", "-o", tmp_path / "y.png")
    assert out.returncode == 2 and "no mesh measures" in out.stderr
    out = run_cli("plot", preset_sweep, "--quantity", "dynamic_factor,X", "-o", tmp_path / "z.png")
    assert out.returncode == 2 and "mixes" in out.stderr


def test_the_orbit_command_names_the_regime_and_kv(tmp_path):
    r = run_cli("orbit", "--set", "omega=1.5", "--set", "eps=0.05", "--transient", "20", "--record", "6",
                "-o", tmp_path / "o.h5")  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "mesh: " in r.stdout and "K_v" in r.stdout
    assert any(name in r.stdout for name in gearjax.CONTACT_REGIMES)


def test_a_sweep_over_speed_in_rpm_draws_against_rpm(tmp_path):
    r = run_cli("sweep", "--design", "torque=8.1", "--vary", "speed_rpm=2000:20000:6", "--transient", "5",
                "--record", "2", "-q", "--no-png", "-o", tmp_path / "rpm.h5")  # fmt: skip
    assert r.returncode == 0, r.stderr
    result = gearjax.load(tmp_path / "rpm.h5")
    assert result.spec.label("axis")["name"] == "speed_rpm" and result.mesh is not None
    out = run_cli("plot", tmp_path / "rpm.h5", "--quantity", "dynamic_factor", "--rpm", "-o", tmp_path / "k.png")
    assert out.returncode == 0, out.stderr
