import os
import signal
import subprocess
import sys

import h5py
import numpy as np
import pytest
from numpy.testing import assert_allclose

import gearjax

ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "gearjax.cli", *args], capture_output=True, text=True,
                          cwd=cwd, env=ENV, timeout=600)


@pytest.fixture(scope="module")
def sweep_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    out = d / "run.h5"
    r = run("sweep", "--vary", "omega=0.5:2.5:6", "--set", "F_M=0.0134", "--transient", "5", "--record", "4",
            "-o", str(out), "-q")
    assert r.returncode == 0, r.stderr
    return out


def test_sweep_writes_hdf5_and_png(sweep_file):
    assert sweep_file.exists() and sweep_file.with_suffix(".png").stat().st_size > 10_000
    data = gearjax.load(sweep_file)
    assert data.poincare.shape == (6, 4, 34)
    assert_allclose(data.values["omega"], np.linspace(0.5, 2.5, 6))
    with h5py.File(sweep_file) as f:
        assert f.attrs["param_F_M"] == 0.0134
        assert "gearjax sweep --vary omega=0.5:2.5:6" in f.attrs["command_line"]


def test_info_and_plot(sweep_file, tmp_path):
    r = run("info", str(sweep_file))
    assert r.returncode == 0, r.stderr
    assert "6 points" in r.stdout and "varied omega" in r.stdout and "F_M=0.0134" in r.stdout
    png = tmp_path / "p.png"
    r = run("plot", str(sweep_file), "-o", str(png))
    assert r.returncode == 0, r.stderr
    assert png.stat().st_size > 10_000


def test_orbit_from_sweep_point(sweep_file, tmp_path):
    out = tmp_path / "o.h5"
    r = run("orbit", "--from-sweep", str(sweep_file), "--point", "3", "--transient", "2", "--periods", "3",
            "-o", str(out), "-q")
    assert r.returncode == 0, r.stderr
    orbit = gearjax._io.read_orbit(out)
    assert_allclose(float(orbit["params"].omega), np.linspace(0.5, 2.5, 6)[3])
    assert float(orbit["params"].F_M) == 0.0134
    assert orbit["ys"].shape == (3 * 64 + 1, 34)
    assert out.with_suffix(".png").exists()
    r = run("info", str(out))
    assert r.returncode == 0 and "orbit" in r.stdout


def test_two_d_map(tmp_path):
    out = tmp_path / "map.h5"
    r = run("sweep", "--vary", "omega=1:2:3", "--vary", "F_e=0.2:0.6:2", "--transient", "2", "--record", "4",
            "--components", "X,dX", "-o", str(out), "-q")
    assert r.returncode == 0, r.stderr
    data = gearjax._io.read_sweep(out)
    assert data["spec"]["grid_shape"] == [3, 2] and data["poincare"].shape == (6, 1, 4, 2)
    assert out.with_suffix(".png").exists()


def test_config_file(tmp_path):
    cfg = tmp_path / "run.toml"
    cfg.write_text('transient = 2\nrecord = 3\noutput = "c.h5"\n[vary]\nxi = "0.05,0.1"\n[set]\nomega = 2.0\n')
    r = run("sweep", "--config", str(cfg), "-q", "--no-png", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    data = gearjax.load(tmp_path / "c.h5")
    assert_allclose(data.values["xi"], [0.05, 0.1])


def test_help_is_complete():
    r = run("--help")
    assert r.returncode == 0
    for cmd in ("orbit", "sweep", "plot", "info"):
        assert cmd in r.stdout
        sub = run(cmd, "--help")
        assert sub.returncode == 0 and "usage" in sub.stdout


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["sweep", "--vary", "omgea=0.1:3:10"], "unknown parameter 'omgea'"),
        (["sweep", "--vary", "omega=0.1:3"], "a range is LOW:HIGH:COUNT"),
        (["sweep", "--vary", "omega=abc"], "malformed range"),
        (["sweep", "--vary", "omega=3:1:10"], "LOW must be < HIGH"),
        (["sweep", "--vary", "omega=0.1:3:10", "--set", "xi=-1"], "'xi' must be >= 0"),
        (["sweep", "--vary", "omega=0.1:3:10", "--set", "nope=1"], "unknown parameter 'nope'"),
        (["sweep", "--vary", "omega=-1:3:10"], "'omega' must be > 0"),
        (["sweep", "--preset", "nonsense"], "unknown preset 'nonsense'"),
        (["sweep", "--config", "missing.toml"], "config file missing.toml does not exist"),
        (["orbit", "--set", "omega=0"], "'omega' must be > 0"),
    ],
)
def test_bad_input_one_line_and_no_file(args, fragment, tmp_path):
    r = run(*args, "-o", "out.h5", cwd=tmp_path)
    assert r.returncode != 0
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], r.stderr
    assert list(tmp_path.iterdir()) == []


def test_missing_and_foreign_files(tmp_path):
    r = run("info", str(tmp_path / "none.h5"))
    assert r.returncode != 0 and "no such file" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    txt = tmp_path / "x.h5"
    txt.write_text("hello")
    r = run("plot", str(txt))
    assert r.returncode != 0 and "not an HDF5 file" in r.stderr
    other = tmp_path / "y.h5"
    with h5py.File(other, "w") as f:
        f["a"] = 1
    r = run("info", str(other))
    assert r.returncode != 0 and "not a gearjax file" in r.stderr
    assert not (tmp_path / "x.png").exists()
    r = run("sweep", "--resume", "-o", str(other))
    assert r.returncode != 0 and "not a gearjax file" in r.stderr


def test_sigkill_then_resume_equals_uninterrupted(tmp_path):
    """SIGKILL after the 3rd of 12 chunks (a fault injected at a fixed point, no timing),
    then --resume: bit-identical to an uninterrupted run."""
    out = tmp_path / "killed.h5"
    args = ["--vary", "omega=0.4:2.8:24", "--transient", "40", "--record", "5", "--chunk-size", "2",
            "--devices", "1", "--no-png", "-q"]
    env = {**ENV, "GEARJAX_FAULT_KILL_AFTER_CHUNKS": "3"}
    proc = subprocess.run([sys.executable, "-m", "gearjax.cli", "sweep", *args, "-o", str(out)], env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    # The killed file opens, holds the three finished chunks and marks the rest not run.
    with h5py.File(out, "r") as f:
        d = f["chunk_done"][...]
        assert d.sum() == 3 and len(d) == 12
        status = f["status"][...]
        assert np.sum(status == -1) == 18 and np.sum(status == 0) == 6
    r = run("sweep", "--resume", "-o", str(out), "--no-png", "-q")
    assert r.returncode == 0, r.stderr
    ref = tmp_path / "ref.h5"
    r = run("sweep", *args, "-o", str(ref))
    assert r.returncode == 0, r.stderr
    a, b = gearjax.load(out), gearjax.load(ref)
    assert np.all(a.status == 0)
    assert_allclose(a.poincare, b.poincare, rtol=0, atol=0)
