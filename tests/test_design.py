import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

import gearjax
from gearjax import GearDesign

# MODEL.md's reference table, as printed (6 significant digits; K1 to 4).
TABLE = {
    "omega": 1.0, "xi": 0.12, "F_M": 0.0133579, "F_e": 0.6, "B": 1.0, "Kb": 1.0, "Cb": 1.0,
    "Kbxy": 16.7364, "Cbxy": 1.0, "M1": 0.325143, "M2": 0.229513, "Mb1": 1.95086,
    "Mb2": 1.95086, "Mb3": 1.95086, "Mb4": 1.95086, "delta1": 0.5, "delta2": 0.5,
    "delta3": 0.5, "delta4": 0.5, "l0": 1980.0, "rho": 1860.59, "P_full": 0.451883,
    "S1": 3.90172e-4, "S2": 1.95086e-4, "Kt1": 54.4173, "Kt2": 27.2086, "Ct1": 0.390172,
    "Ct2": 0.195086, "dynamic_phi": 1.0,
}  # fmt: skip


def test_reference_table_to_six_digits():
    params = GearDesign().params()
    for name, value in TABLE.items():
        assert_allclose(float(getattr(params, name)), value, rtol=5e-6, err_msg=name)
    assert_allclose(float(params.K1), 0.2817, rtol=2e-4)


def test_scales_of_model_md():
    d = GearDesign()
    assert_allclose(d.equivalent_mass, 0.195086, rtol=5e-6)
    assert_allclose(d.natural_frequency, 35001.4, rtol=5e-6)
    assert_allclose(d.natural_frequency / (2 * math.pi), 5570.65, rtol=5e-6)
    assert_allclose(np.array(d.base_radii) * 1e3, [42.2862, 50.7434], rtol=5e-6)
    assert_allclose(d.rpm_to_omega(1500), 0.1346, atol=5e-5)


def test_contact_ratio_of_reference_pair():
    d = GearDesign()
    # Hand value: (sqrt(48^2 - 42.2862^2) + sqrt(57^2 - 50.7434^2) - 99 sin 20) / (3 pi cos 20).
    assert abs(d.involute_contact_ratio - 1.672) < 1e-3
    assert_allclose(d.involute_contact_ratio, 1.67298, atol=1e-5)
    assert d.effective_contact_ratio == 1.672
    assert GearDesign(contact_ratio=None).effective_contact_ratio == d.involute_contact_ratio


def test_parabolic_waveform_and_harmonics():
    e = 1.672
    x = (np.arange(400000) + 0.5) / 400000
    k = gearjax.parabolic_mesh_stiffness(x, e)
    # Eq. (21)-(22): the mean of the parabolic waveform is 4 eps / 3 (relative to K0).
    assert_allclose(k.mean(), 4 * e / 3, rtol=1e-9)
    # Pitch point of a single pair is 1.5 K0 (K_C = 1.5 K_0).
    assert_allclose(gearjax.parabolic_mesh_stiffness(e / 2, e), 1.5, rtol=1e-12)
    K1, amps, phases = gearjax.mesh_stiffness_harmonics(e, 8)
    assert_allclose(K1, 0.2817, atol=5e-5)
    assert amps[0] == 1.0 and phases[0] == 0.0
    # A second method: the FFT of the sampled waveform (time origin shifted by the first phase).
    c = np.fft.rfft(k) / len(k)
    assert_allclose(2 * abs(c[1]) / k.mean(), K1, rtol=1e-4)
    assert_allclose(np.abs(c[1:9]) / abs(c[1]), amps, atol=1e-4)
    # The multi-harmonic waveform rebuilds the signal's first 8 harmonics.
    theta = 2 * np.pi * x + np.angle(c[1])
    w = sum(a * np.cos((i + 1) * theta + p) for i, (a, p) in enumerate(zip(amps, phases)))
    trunc = np.fft.irfft(np.concatenate([c[:9], np.zeros(len(c) - 9)]) * len(k), n=len(k))
    assert_allclose(k.mean() * (1 + K1 * w), trunc, atol=1e-3)


def test_multi_harmonic_design():
    p = GearDesign(multi_harmonic=True).params()
    assert p.harmonics.shape == (8,)
    assert float(p.harmonics[0]) == 1.0


def test_conversions_round_trip():
    d = GearDesign(speed_rpm=1500.0)
    assert_allclose(float(d.params().omega), 0.1346, atol=5e-5)
    assert_allclose(d.omega_to_rpm(d.rpm_to_omega(2345.0)), 2345.0)
    assert_allclose(d.to_mm(1.0), 0.05)
    assert_allclose(d.to_newton(d.params().F_M), 8.1 / 0.0507434, rtol=5e-6)  # Tc / r_b2
    assert_allclose(d.omega_to_hz(1.0), 5570.65, rtol=5e-6)
    assert_allclose(d.to_m_per_s(1.0), 0.05e-3 * 35001.4, rtol=5e-6)
    assert_allclose(d.to_seconds(35001.437), 1.0, rtol=1e-6)


def test_dimensionless_params_follow_design_changes():
    p = GearDesign(torque=16.2, bearing_stiffness=8e9).params()
    assert_allclose(float(p.F_M), 2 * 0.0133579, rtol=5e-6)
    assert_allclose(float(p.Kbxy), 2 * 16.7364, rtol=5e-6)
    assert_allclose(float(p.Kt1), 2 * 54.4173, rtol=5e-6)


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"z1": 0}, "GearDesign.z1 (number of teeth) must be a positive integer, got 0"),
        ({"z2": -3}, "GearDesign.z2 (number of teeth) must be a positive integer"),
        ({"z1": 30.5}, "GearDesign.z1 (number of teeth) must be a positive integer"),
        ({"module": -3e-3}, "GearDesign.module must be > 0, got -0.003"),
        ({"module": 0.0}, "GearDesign.module must be > 0"),
        ({"pressure_angle": 0.0}, "GearDesign.pressure_angle must be in (0, 45) degrees, got 0.0"),
        ({"pressure_angle": 45.0}, "pressure_angle must be in (0, 45)"),
        ({"pressure_angle": 60.0}, "pressure_angle must be in (0, 45)"),
        ({"m1": -0.6}, "GearDesign.m1 must be > 0"),
        ({"I2": 0.0}, "GearDesign.I2 must be > 0"),
        ({"backlash": float("nan")}, "GearDesign.backlash must be finite"),
        ({"bearing_masses": (0.1, 0.1, -0.1, 0.1)}, "bearing_masses must be > 0"),
        ({"bearing_positions": (0.05, 0.2, 0.05, 0.05)}, "bearing_positions[1] = 0.2 must lie in [0, 0.1]"),
        ({"speed_rpm": 1500.0, "omega": 1.0}, "at most one of GearDesign.speed_rpm and GearDesign.omega"),
        ({"speed_rpm": -1.0}, "GearDesign.speed_rpm must be > 0"),
        ({"contact_ratio": 2.5}, "contact ratio must be in [1, 2)"),
        ({"xi": -0.1}, "GearDesign.xi must be >= 0"),
        ({"poisson_ratio": 0.5}, "GearDesign.poisson_ratio must be in [0, 0.5)"),
        ({"youngs_modulus": -2e11}, "GearDesign.youngs_modulus must be > 0"),
    ],
)
def test_bad_design(kwargs, fragment):
    with pytest.raises(ValueError) as err:
        GearDesign(**kwargs)
    assert fragment in str(err.value)


def test_the_load_said_plainly_against_a_hand_computation():
    d = GearDesign()  # the paper's point: 8.1 N m on the driven gear, d2 = 108 mm, b = 12 mm
    assert d.tangential_load == pytest.approx(2 * 8.1 / 0.108)
    assert d.line_load == pytest.approx(150.0 / 12.0)  # 12.5 N/mm
    rb2 = 0.054 * math.cos(math.radians(20))
    assert d.static_deflection == pytest.approx(8.1 / rb2 / 2.39e8)  # 0.668 um
    assert d.error_to_deflection == pytest.approx(3e-5 / (8.1 / rb2 / 2.39e8))  # about 45
    assert 44 < d.error_to_deflection < 46
    # sigma_H0 with ISO 6336-2's printed factors for steel on steel and 20 degrees without
    # profile shift: Z_E = 189.8 sqrt(N/mm^2), Z_H = 2.495; Z_eps from the contact ratio.
    z_eps = math.sqrt((4 - d.involute_contact_ratio) / 3)
    u = 36 / 30
    hand = 2.495 * 189.8 * z_eps * math.sqrt(150.0 / (90 * 12) * (u + 1) / u)
    assert d.contact_stress == pytest.approx(hand, rel=2e-4)
    assert d.lightly_loaded
    text = d.describe()
    assert "12.5 N/mm" in text and "lightly loaded" in text and "0.668 um" in text and "44.9 x" in text
    # the same geometry at the rated load of the `rated` preset
    r = gearjax.preset("rated")
    assert r.design.torque == 150.0 and r.design.te_amplitude == 5e-6
    assert 100 <= r.design.line_load <= 400 and r.design.error_to_deflection < 1
    assert r.design.contact_stress * math.sqrt(1.3) < 1500  # below case-hardened steel's sigma_Hlim
    assert not r.design.lightly_loaded and "loaded like an industrial pair" in r.design.describe()
    assert r.vary["omega"].shape == (1000,) and r.params.F_M == pytest.approx(r.design.params().F_M)
    assert gearjax.preset("rated", n_points=11).vary["omega"].shape == (11,)
