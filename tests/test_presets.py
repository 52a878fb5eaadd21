"""The paper's Section 3 as presets, and the SI-unit surface of the command line."""

import json
import math

import h5py
import numpy as np
import pytest
from helpers import run_cli as run
from numpy.testing import assert_allclose

import gearjax
from gearjax._design import design_sweep

# Table 1 and MODEL.md: base radius of the driven gear, k0, b_c.
RB2, K0, BC = 36 * 3e-3 / 2 * math.cos(math.radians(20)), 2.39e8, 5e-5


def fm(torque):
    return torque / (RB2 * K0 * BC)


def test_fig15_at_the_papers_operating_point():
    """The issue's hand conversion of Section 3.2.1: Tc = 5.4 N m, 1500 rpm, k_bxy = 1.5 k0
    give F_M = 0.0089053, omega = 0.13463, Kbxy = 1.5 (the old preset had 0.01336, 1, 16.74)."""
    p = gearjax.preset("fig15")
    assert_allclose(float(p.params.F_M), 0.0089053, rtol=2e-5)
    assert_allclose(float(p.params.omega), 0.13463, rtol=4e-5)
    assert_allclose(float(p.params.Kbxy), 1.5, rtol=1e-12)
    assert_allclose(p.vary["K1"][[0, -1]], [0.0, 0.45])
    assert p.marks == {"Fig. 16": 0.0, "Fig. 17": 0.16, "Fig. 18": 0.25, "Fig. 19": 0.33, "Fig. 20": 0.45}


def test_fig9_is_model_md_reference_and_reference_is_its_alias():
    p = gearjax.preset("reference")
    assert p.name == "fig9"
    for name, ref in gearjax.REFERENCE.items():
        if name != "eps":
            assert_allclose(float(getattr(p.params, name)), ref, rtol=2e-4, err_msg=name)
    assert_allclose(p.vary["omega"][[0, -1]], [0.1, 3.0]) and len(p.vary["omega"]) == 2000


@pytest.mark.parametrize("name, torque, checks", [
    ("fig14", 27.0, {}),
    ("fig21", 5.4, {"F_e": 1e-4 / BC, "xi": 0.1, "omega": 0.134634}),
    ("fig27", 40.0, {"omega": 1.0}),
    ("fig31", 10.8, {"omega": 0.134634 * 960 / 1500}),
    ("fig35", 5.4, {"omega": 1.0}),
    ("fig40", 21.6, {}),
])  # fmt: skip
def test_operating_points_from_si(name, torque, checks):
    p = gearjax.preset(name)
    assert_allclose(float(p.params.F_M), fm(torque), rtol=1e-12)
    for k, v in checks.items():
        assert_allclose(float(getattr(p.params, k)), v, rtol=2e-5, err_msg=k)
    assert "assumed" in p.doc or name in ("fig14", "fig40", "fig15")


def test_orbit_presets_are_points_of_their_diagrams():
    for name in gearjax._presets.ORBIT_PRESETS:
        o = gearjax.preset(name)
        d = next(gearjax.preset(b) for b in gearjax._presets.BIFURCATION_PRESETS
                 if o.figure in gearjax.preset(b).marks)
        lo, hi = d.vary[o.varied][[0, -1]]
        assert lo <= o.value <= hi, name
        expected = d.params.replace(**{o.varied: o.value})
        for k in gearjax.PARAM_NAMES:
            assert_allclose(np.asarray(getattr(o.params, k)), np.asarray(getattr(expected, k)), err_msg=k)
    # e0 = 0.119 mm is F_e = 2.38 (MODEL.md deviation 3: e0 read as the amplitude).
    assert_allclose(float(gearjax.preset("fig38").params.F_e), 0.119e-3 / BC)
    assert gearjax.preset("fig13").stated[0].motion == "P4"


def test_unknown_preset():
    with pytest.raises(ValueError, match="unknown preset 'fig99'"):
        gearjax.preset("fig99")


def test_design_sweep_converts_each_point():
    d = gearjax.GearDesign(speed_rpm=1500)
    path = design_sweep(d, "torque", [5.0, 10.0, 40.0])
    assert list(path) == ["F_M"]
    assert_allclose(path["F_M"], fm(np.array([5.0, 10.0, 40.0])), rtol=1e-12)
    # The bearing stiffness also sets the tilt stiffness of the swing (MODEL.md: k_tilt = k_bxy L^2 / 2).
    path = design_sweep(d, "bearing_stiffness", [1e9, 2e9])
    assert set(path) == {"Kbxy", "Kt1", "Kt2"}
    assert_allclose(path["Kbxy"], [1e9 / K0, 2e9 / K0])
    assert_allclose(path["Kt1"][1] / path["Kt1"][0], 2.0)
    with pytest.raises(ValueError, match="cannot vary design field 'z1'"):
        design_sweep(d, "z1", [30, 31])


@pytest.mark.slow
def test_cli_si_inputs_and_design_sweep(tmp_path):
    """--design and --vary over a design field: each point through GearDesign; the file
    keeps the SI axis for its plot."""
    out = tmp_path / "t.h5"
    r = run("sweep", "--design", "speed_rpm=1500", "--vary", "torque=5:40:3", "--transient", "2", "--record",
            "2", "--components", "X,dX", "-o", str(out), "-q")
    assert r.returncode == 0, r.stderr
    data = gearjax.load(out)
    assert_allclose(data.values["F_M"], fm(np.array([5.0, 22.5, 40.0])), rtol=1e-12)
    with h5py.File(out) as f:
        assert_allclose(f.attrs["param_omega"], 0.13463, rtol=4e-5)
        labels = json.loads(f.attrs["labels"])
    assert labels["axis"]["name"] == "torque" and labels["axis"]["unit"] == "N m"
    assert_allclose(labels["axis"]["values"], [5.0, 22.5, 40.0])
    assert_allclose(labels["length_mm"], 0.05)
    # Two design fields at once, one of them moving several parameters: refused up front.
    r = run("sweep", "--vary", "bearing_stiffness=1e9:2e9:2", "--vary", "torque=5:6:2", "-o", str(tmp_path / "x.h5"))
    assert r.returncode == 2 and "can only be varied alone" in r.stderr
    r = run("sweep", "--design", "torqe=5", "-o", str(tmp_path / "x.h5"))
    assert r.returncode == 2 and "unknown design field 'torqe'" in r.stderr


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_cli_toml_design_harmonics_and_model(tmp_path):
    """TOML [design] (SI), harmonics = 8 (the paper's Eq. 23 series) and the model are
    what the file records."""
    cfg = tmp_path / "run.toml"
    cfg.write_text('transient = 2\nrecord = 2\nharmonics = 8\nmodel = "torsional"\noutput = "c.h5"\n'
                   'components = "all"\n[vary]\nomega = "1.0,2.0"\n[design]\ntorque = 27.0\n')
    r = run("sweep", "--config", str(cfg), "-q", "--no-png", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    data = gearjax._io.read_sweep(tmp_path / "c.h5")
    assert data["settings"].model == "torsional"
    assert_allclose(float(data["base_params"]["F_M"]), fm(27.0), rtol=1e-12)
    _, amps, _ = gearjax.mesh_stiffness_harmonics(1.672, 8)
    assert_allclose(data["base_params"]["harmonics"], amps)
    assert np.all(data["poincare"][..., 1:17] == 0)


@pytest.mark.slow
def test_cli_presets_run(tmp_path):
    """A bifurcation preset at reduced size keeps its operating point and marks; an orbit
    preset runs and names its motion; the wrong command for a preset is a one-line error."""
    out = tmp_path / "f15.h5"
    r = run("sweep", "--preset", "fig15", "--vary", "K1=0:0.45:3", "--transient", "2", "--record", "2",
            "-o", str(out), "-q")
    assert r.returncode == 0, r.stderr
    with h5py.File(out) as f:
        assert_allclose(f.attrs["param_F_M"], 0.0089053, rtol=2e-5)
        assert json.loads(f.attrs["labels"])["marks"]["Fig. 19"] == 0.33
    r = run("orbit", "--preset", "fig16", "--transient", "3", "--record", "4", "-o", str(tmp_path / "o.h5"))
    assert r.returncode == 0, r.stderr
    assert "period-" in r.stdout or "not periodic" in r.stdout
    orbit = gearjax._io.read_orbit(tmp_path / "o.h5")
    assert float(orbit["params"].K1) == 0.0
    assert_allclose(float(orbit["params"].omega), 0.13463, rtol=4e-5)
    r = run("orbit", "--preset", "fig15")
    assert r.returncode == 2 and "bifurcation preset" in r.stderr
    # the default sweep records the chart's states (lam's among them), not the bearings
    r = run("plot", str(out), "--quantity", "lam,Xb1", "-o", str(tmp_path / "p.png"))
    assert r.returncode == 2 and "state entry 'Xb1' was not recorded" in r.stderr
    full = tmp_path / "f15all.h5"
    r = run("sweep", "--preset", "fig15", "--vary", "K1=0:0.45:3", "--transient", "2", "--record", "2",
            "--components", "all", "-o", str(full), "-q")
    assert r.returncode == 0, r.stderr
    r = run("plot", str(full), "--quantity", "lam,Xb1", "--overlay", str(full), "-o", str(tmp_path / "p.png"))
    assert r.returncode == 0, r.stderr


def test_poincare_groups_and_spread():
    """The orbit figure draws a settled Poincare map as its points: two points with
    rounding-level noise are two groups, whose spread is the noise."""
    from gearjax.plot import poincare_clusters

    rng = np.random.default_rng(0)
    centres = np.array([[0.4847, -1.16], [1.2, 0.3]])
    pts = centres[np.arange(40) % 2] + rng.uniform(-3e-9, 3e-9, (40, 2))
    got, spread = poincare_clusters(pts, 1e-6)
    assert_allclose(got, centres, atol=3e-9)
    assert 0 < spread <= 6e-9
    assert len(poincare_clusters(rng.uniform(size=(30, 2)), 1e-6)[0]) == 30


def test_mesh_deflection_matches_the_force_routine(rng):
    from reference_impl import random_state

    p = gearjax.GearParams()
    ys = np.stack([random_state(rng) for _ in range(5)])
    lam = gearjax.mesh_deflection(ys, p)
    direct = [float(gearjax.mesh_force(0.0, y, p)[0]) for y in ys]
    assert_allclose(lam, direct, rtol=1e-13)


def test_calibration_changes_only_the_unknowns():
    """A Calibration maps the rpm-stated speeds and fills in what the paper leaves out;
    every stated value (torque, stated errors, the varied parameter) is kept."""
    c = gearjax.Calibration(speed_factor=10.0, omega=1.5, te_ratio=0.5, bearing_mass=0.5)
    lit, cal = gearjax.preset("fig15"), gearjax.preset("fig15", calibration=c)
    assert cal.name == "calibrated/fig15"
    assert_allclose(float(cal.params.omega), 10 * float(lit.params.omega), rtol=1e-12)
    assert_allclose(float(cal.params.F_e), 0.5 * float(lit.params.F_e))  # e1 = r e0
    assert float(cal.params.F_M) == float(lit.params.F_M)
    assert_allclose(float(cal.params.Mb1), float(lit.params.Mb1) * 0.1 / 0.5)
    f27 = gearjax.preset("fig27", calibration=c)  # no speed, no error stated
    assert float(f27.params.omega) == 1.5
    assert_allclose(float(f27.params.F_e), 0.5 * 3e-5 / BC)
    assert float(gearjax.preset("fig36", calibration=c).params.F_e) == 1.0  # the swept e0 is kept
    f9 = gearjax.preset("fig9", calibration=c)
    assert_allclose(float(f9.params.omega), float(gearjax.preset("fig9").params.omega))  # swept, not mapped
    # The published calibration: the rpm figures' mesh frequency z1 n read as rad/s.
    cal = gearjax.preset("calibrated/fig15")
    assert cal.name == "calibrated/fig15"
    design = gearjax.GearDesign()
    assert_allclose(float(cal.params.omega), 30 * 1500 / design.natural_frequency, rtol=1e-12)
    assert_allclose(float(cal.params.F_M), float(lit.params.F_M), rtol=1e-12)
    assert gearjax.preset("paper-calibrated").figure == "Fig. 9"


def test_cli_lists_presets_with_the_stated_regimes():
    r = run("presets", "-v")
    assert r.returncode == 0, r.stderr
    assert "fig15" in r.stdout and "K1 (0, 0.131): P1" in r.stdout and "fig38" in r.stdout
