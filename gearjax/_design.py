"""A spur-gear pair in SI units, and the parabolic mesh stiffness (paper Eqs. 17-23).

[`GearDesign`][] turns the physical description of a gear pair and its operating
point into the dimensionless [`GearParams`][] of the model page (``docs/model.md``), and converts
dimensionless results back to engineering units.
"""

from __future__ import annotations

import math

import equinox as eqx
import numpy as np

from ._model import GearParams
from ._results import Unpacks

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(64)


def involute_contact_ratio(
    z1: int, z2: int, module: float, pressure_angle_deg: float, addendum: float = 1.0
) -> float:
    """Transverse contact ratio of a standard external spur pair from its involute geometry.

    $\\varepsilon = (\\sqrt{r_{a1}^2 - r_{b1}^2} + \\sqrt{r_{a2}^2 - r_{b2}^2} - a\\sin\\alpha)
    / (\\pi m \\cos\\alpha)$, with tip radii $r_a = r + h_a^* m$ and centre distance
    $a = r_1 + r_2$.
    """
    a = math.radians(pressure_angle_deg)
    r1, r2 = z1 * module / 2, z2 * module / 2
    rb1, rb2 = r1 * math.cos(a), r2 * math.cos(a)
    ra1, ra2 = r1 + addendum * module, r2 + addendum * module
    path = math.sqrt(ra1**2 - rb1**2) + math.sqrt(ra2**2 - rb2**2) - (r1 + r2) * math.sin(a)
    return path / (math.pi * module * math.cos(a))


def _check_contact_ratio(eps_c: float) -> None:
    if not (np.isfinite(eps_c) and 1.0 <= eps_c < 2.0):
        raise ValueError(
            f"contact ratio must be in [1, 2) for the parabolic stiffness model, got {eps_c!r}"
        )


def parabolic_mesh_stiffness(x, contact_ratio: float):
    """The parabolic mesh stiffness over one mesh period, relative to $K_0$ (Eqs. 19-20).

    `x` is the roll position in base pitches (period 1): two tooth pairs carry the load
    on $[0, \\varepsilon - 1)$, $K_2(x) = K_1(x) + K_1(x + 1)$, one on
    $[\\varepsilon - 1, 1)$, $K_1(x) = A x^2 + B x + C$ with $A = -2/\\varepsilon^2$,
    $B = 2/\\varepsilon$, $C = 1$ (so the pitch-point stiffness is $1.5 K_0$).
    """
    _check_contact_ratio(contact_ratio)
    e = contact_ratio
    x = np.mod(np.asarray(x, dtype=float), 1.0)

    def k1(u):
        return -2.0 / e**2 * u**2 + 2.0 / e * u + 1.0

    return np.where(x < e - 1.0, k1(x) + k1(x + 1.0), k1(x))


class StiffnessHarmonics(Unpacks):
    """The Fourier series of the parabolic mesh stiffness, as
    [`mesh_stiffness_harmonics`][] gives it (unpacks as `K1, amplitudes, phases`).

    - `K1`: the first harmonic's amplitude relative to the mean (the model's `K1`).
    - `amplitudes`, `phases`: $a_i$, $\\phi_i$ of
      $w(\\theta) = \\sum_{i=1}^n a_i \\cos(i\\theta + \\phi_i)$, $a_1 = 1$, $\\phi_1 = 0$
      (`amplitudes` is `GearParams.harmonics`).
    """

    K1: float
    amplitudes: np.ndarray
    phases: np.ndarray

    def describe(self) -> str:
        return f"{len(self.amplitudes)} harmonics of the parabolic mesh stiffness, K1 = {float(self.K1):.6g}"


def mesh_stiffness_harmonics(contact_ratio: float, n_harmonics: int = 8) -> StiffnessHarmonics:
    """Fourier series of the parabolic mesh stiffness (paper Eq. 23).

    Computed exactly (Gauss-Legendre on each polynomial piece), with the time origin
    shifted so that the first harmonic is a pure cosine.

    **Returns:** a [`StiffnessHarmonics`][] (unpacks as `K1, amplitudes, phases`): the
    first harmonic's amplitude relative to the mean (the model's `K1`), and $a_i$,
    $\\phi_i$ of $w(\\theta) = \\sum_{i=1}^n a_i \\cos(i\\theta + \\phi_i)$ with $a_1 = 1$,
    $\\phi_1 = 0$.
    """
    _check_contact_ratio(contact_ratio)
    if n_harmonics < 1:
        raise ValueError(f"n_harmonics must be >= 1, got {n_harmonics!r}")
    e = contact_ratio
    k = np.arange(n_harmonics + 1)
    coef = np.zeros(n_harmonics + 1, dtype=complex)
    for lo, hi in ((0.0, e - 1.0), (e - 1.0, 1.0)):
        if hi <= lo:
            continue
        x = 0.5 * (hi - lo) * _GL_NODES + 0.5 * (hi + lo)
        w = 0.5 * (hi - lo) * _GL_WEIGHTS
        kx = parabolic_mesh_stiffness(x, e)
        coef += (w * kx) @ np.exp(-2j * np.pi * np.outer(x, k))
    mean = coef[0].real
    amp = 2 * np.abs(coef[1:])
    arg = np.angle(coef[1:])
    phases = arg - k[1:] * arg[0]
    phases = np.angle(np.exp(1j * phases))
    return StiffnessHarmonics(float(amp[0] / mean), amp / amp[0], phases)


class GearDesign(eqx.Module):
    """A spur-gear pair and its operating point, in SI units.

    Defaults are the paper's Table 1 and operating point (Section 3.1) with
    ``docs/model.md``'s assumptions; `GearDesign().params()` gives the reference values
    (`REFERENCE`) to the digits that table prints (a relative 2e-6 or better), except
    `K1`: the design computes it from the parabolic stiffness at the contact ratio 1.672
    (0.2817224), where the table rounds it to 0.2817 (8e-5 relative).

    **Arguments** (SI units; angles in degrees):

    - `z1`, `z2`: teeth of the driving and driven gear (30, 36).
    - `module`: module, m (3e-3). `pressure_angle`: degrees (20).
    - `face_width`: m (12e-3). `addendum`: addendum coefficient (1.0).
    - `m1`, `m2`: gear masses, kg (0.6, 0.85). `I1`, `I2`: polar inertias, kg m^2
      (6e-4, 1.2e-3); the tilt inertia is half of it (thin disc).
    - `mesh_stiffness`: mean mesh stiffness $k_0$, N/m (2.39e8). See
      `parabolic_mean_stiffness` for the value of paper Eqs. (17)-(22).
    - `backlash`: total backlash $2b$, m (1e-4).
    - `xi`: the paper's mesh damping coefficient $c/(m\\omega_n)$ (0.12).
    - `bearing_masses`: four masses, kg (0.1 each).
    - `shaft_stiffness`: shaft bending stiffness $k_b$, N/m (2.39e8, so `Kb = 1`).
    - `shaft_damping`, `bearing_damping`: N s/m; `None` (default) means equal to the
      mesh damping $c$ (`Cb = Cbxy = 1`).
    - `bearing_stiffness`: $k_{bxy}$, N/m (4e9).
    - `bearing_positions`: $l_{b1} \\dots l_{b4}$, m, measured so that
      `delta_i = l_bi / L_j` (0.05 each). `shaft_lengths`: $L_1$, $L_2$, m (0.1 each).
    - `C_gamma`: mesh spring constant, N/m^2 (2e10, i.e. 20 N/(mm um)).
    - `e_m`: error on the plane of action, m (3e-5).
    - `te_amplitude`: transmission-error amplitude $e_1$, m (3e-5).
    - `torque`: load torque $T_c$ on the driven gear, N m (8.1).
    - `speed_rpm`: input speed, rpm; or `omega`, the dimensionless mesh frequency
      (default `omega = 1`). Give at most one.
    - `contact_ratio`: the contact ratio used for the stiffness waveform. Default
      1.672, the paper's value; `None` takes `involute_contact_ratio` of the geometry
      (1.67298 for the reference pair, which the paper truncates to 1.672).
    - `n_harmonics`: harmonics of the stiffness waveform (8); `multi_harmonic`: use
      them all (`True`) or only the first, as the paper's sweeps do (`False`, default).
    - `eps`: backlash smoothing width (the `GearParams` default).
    - `dynamic_phi`: dynamic line-of-action angle (True).
    - `youngs_modulus`, `poisson_ratio`: the gears' material, Pa and 1 (2.06e11 and
      0.3, steel): the elasticity factor $Z_E$ of the contact stress.
    - The accuracy inputs of ISO 6336-1's dynamic factor ([`gearjax.iso_dynamic_factor`][]):
      `pitch_deviation` (the transverse base pitch deviation $f_{pb}$, m; default: from
      `accuracy_grade` when given, else `te_amplitude`, the error the model is driven
      by), `profile_deviation` (the profile form deviation $f_{f\alpha}$, m; default:
      from `accuracy_grade`, else 0), `accuracy_grade` (an ISO 1328-1:2013 tolerance
      class, 1-11, or None), `tip_relief` ($C_a$, m; 0) and `application_factor`
      ($K_A$; 1).

    **The load, said plainly** (properties; `describe()` prints them): `tangential_load`
    $F_t = 2T/d_2$ (N), `line_load` $F_t/b$ (N/mm), `static_deflection` (m: the
    line-of-action force $T/r_{b2}$ over $k_0$), `error_to_deflection` (the
    transmission error over that deflection: above 1 the teeth separate under the error
    alone), `contact_stress` ($\\sigma_{H0}$ of ISO 6336-2, MPa) and `lightly_loaded`.
    The paper's point carries 12.5 N/mm with an error 45 times its 0.67 um deflection;
    an industrial spur pair of this size carries 100-400 N/mm (the `rated` preset).
    """

    z1: int = 30
    z2: int = 36
    module: float = 3e-3
    pressure_angle: float = 20.0
    face_width: float = 12e-3
    addendum: float = 1.0
    m1: float = 0.6
    m2: float = 0.85
    I1: float = 6e-4
    I2: float = 1.2e-3
    mesh_stiffness: float = 2.39e8
    backlash: float = 1e-4
    xi: float = 0.12
    bearing_masses: tuple[float, float, float, float] = (0.1, 0.1, 0.1, 0.1)
    shaft_stiffness: float = 2.39e8
    shaft_damping: float | None = None
    bearing_stiffness: float = 4e9
    bearing_damping: float | None = None
    bearing_positions: tuple[float, float, float, float] = (0.05, 0.05, 0.05, 0.05)
    shaft_lengths: tuple[float, float] = (0.1, 0.1)
    C_gamma: float = 2e10
    e_m: float = 3e-5
    te_amplitude: float = 3e-5
    torque: float = 8.1
    speed_rpm: float | None = None
    omega: float | None = None
    contact_ratio: float | None = 1.672
    n_harmonics: int = 8
    multi_harmonic: bool = False
    eps: float | None = None
    dynamic_phi: bool = True
    youngs_modulus: float = 2.06e11
    poisson_ratio: float = 0.3
    pitch_deviation: float | None = None
    profile_deviation: float | None = None
    accuracy_grade: int | None = None
    tip_relief: float = 0.0
    application_factor: float = 1.0

    def __check_init__(self):
        def num(name, v):
            if isinstance(v, bool) or not isinstance(v, int | float | np.number):
                raise ValueError(f"GearDesign.{name} must be a number, got {v!r}")
            if not np.isfinite(v):
                raise ValueError(f"GearDesign.{name} must be finite, got {v!r}")

        for name in ("z1", "z2"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                raise ValueError(f"GearDesign.{name} (number of teeth) must be a positive integer, got {v!r}")
        positive = (
            "module", "face_width", "m1", "m2", "I1", "I2", "mesh_stiffness", "backlash",
            "shaft_stiffness", "bearing_stiffness", "C_gamma", "e_m", "youngs_modulus",
        )  # fmt: skip
        num("tip_relief", self.tip_relief)
        if self.tip_relief < 0:
            raise ValueError(f"GearDesign.tip_relief must be >= 0 (m), got {self.tip_relief!r}")
        num("application_factor", self.application_factor)
        if self.application_factor < 1:
            raise ValueError(f"GearDesign.application_factor (K_A) must be >= 1, got {self.application_factor!r}")
        g = self.accuracy_grade
        if g is not None and (isinstance(g, bool) or not isinstance(g, int | np.integer) or not 1 <= g <= 11):
            raise ValueError(f"GearDesign.accuracy_grade must be an ISO 1328-1 tolerance class in 1..11, got {g!r}")
        num("poisson_ratio", self.poisson_ratio)
        if not 0 <= self.poisson_ratio < 0.5:
            raise ValueError(f"GearDesign.poisson_ratio must be in [0, 0.5), got {self.poisson_ratio!r}")
        for name in positive:
            v = getattr(self, name)
            num(name, v)
            if v <= 0:
                raise ValueError(f"GearDesign.{name} must be > 0, got {v!r}")
        for name in ("addendum", "xi", "te_amplitude", "torque"):
            num(name, getattr(self, name))
        if self.xi < 0:
            raise ValueError(f"GearDesign.xi must be >= 0, got {self.xi!r}")
        if self.addendum <= 0:
            raise ValueError(f"GearDesign.addendum must be > 0, got {self.addendum!r}")
        num("pressure_angle", self.pressure_angle)
        if not 0 < self.pressure_angle < 45:
            raise ValueError(
                f"GearDesign.pressure_angle must be in (0, 45) degrees, got {self.pressure_angle!r}"
            )
        for name in ("shaft_damping", "bearing_damping", "pitch_deviation", "profile_deviation"):
            v = getattr(self, name)
            if v is not None:
                num(name, v)
                if v < 0:
                    raise ValueError(f"GearDesign.{name} must be >= 0, got {v!r}")
        for name, n in (("bearing_masses", 4), ("bearing_positions", 4), ("shaft_lengths", 2)):
            v = getattr(self, name)
            if len(v) != n:
                raise ValueError(f"GearDesign.{name} must have {n} entries, got {len(v)}")
            for x in v:
                num(name, x)
        if any(m <= 0 for m in self.bearing_masses):
            raise ValueError(f"GearDesign.bearing_masses must be > 0, got {self.bearing_masses!r}")
        if any(L <= 0 for L in self.shaft_lengths):
            raise ValueError(f"GearDesign.shaft_lengths must be > 0, got {self.shaft_lengths!r}")
        for i, lb in enumerate(self.bearing_positions):
            L = self.shaft_lengths[i // 2]
            if not 0 <= lb <= L:
                raise ValueError(
                    f"GearDesign.bearing_positions[{i}] = {lb!r} must lie in [0, {L!r}] "
                    f"(shaft {i // 2 + 1}'s length)"
                )
        if self.speed_rpm is not None and self.omega is not None:
            raise ValueError("give at most one of GearDesign.speed_rpm and GearDesign.omega")
        for name in ("speed_rpm", "omega"):
            v = getattr(self, name)
            if v is not None:
                num(name, v)
                if v <= 0:
                    raise ValueError(f"GearDesign.{name} must be > 0, got {v!r}")
        if self.eps is not None:
            num("eps", self.eps)
            if self.eps < 0:
                raise ValueError(f"GearDesign.eps must be >= 0, got {self.eps!r}")
        if self.contact_ratio is not None:
            num("contact_ratio", self.contact_ratio)
            _check_contact_ratio(self.contact_ratio)
        if self.n_harmonics < 1:
            raise ValueError(f"GearDesign.n_harmonics must be >= 1, got {self.n_harmonics!r}")

    # Geometry -----------------------------------------------------------------
    @property
    def pitch_radii(self) -> tuple[float, float]:
        return self.z1 * self.module / 2, self.z2 * self.module / 2

    @property
    def base_radii(self) -> tuple[float, float]:
        c = math.cos(math.radians(self.pressure_angle))
        r1, r2 = self.pitch_radii
        return r1 * c, r2 * c

    @property
    def centre_distance(self) -> float:
        return sum(self.pitch_radii)

    @property
    def involute_contact_ratio(self) -> float:
        """The contact ratio from the involute geometry."""
        return involute_contact_ratio(self.z1, self.z2, self.module, self.pressure_angle, self.addendum)

    @property
    def effective_contact_ratio(self) -> float:
        """The contact ratio used for the stiffness waveform."""
        cr = self.involute_contact_ratio if self.contact_ratio is None else self.contact_ratio
        _check_contact_ratio(cr)
        return cr

    @property
    def parabolic_mean_stiffness(self) -> float:
        """$\\bar K = 8\\varepsilon K_c / 9$ of paper Eqs. (17)-(22), N/m.

        $K_c = 0.8 \\cdot 10^3\\, b / q$ N/mm with $b$ in mm and
        $q = 0.04732 + 0.15551/Z_{v1} + 0.25791/Z_{v2}$ (for spur gears $Z_v = z$).
        """
        q = 0.04732 + 0.15551 / self.z1 + 0.25791 / self.z2
        kc = 0.8e3 * (self.face_width * 1e3) / q * 1e3
        return 8 * self.effective_contact_ratio * kc / 9

    def to_dict(self) -> dict:
        """Every field, JSON-ready (tuples as lists), in SI units."""
        import dataclasses

        return {f.name: list(v) if isinstance(v := getattr(self, f.name), tuple) else v
                for f in dataclasses.fields(self)}  # fmt: skip

    @classmethod
    def from_dict(cls, fields: dict) -> GearDesign:
        """The design of `to_dict()`'s fields (lists as tuples; fields it lacks take
        their defaults)."""
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()})

    # The load ---------------------------------------------------------------------
    @property
    def reference_diameters(self) -> tuple[float, float]:
        """$d_1 = z_1 m$, $d_2 = z_2 m$, m."""
        return self.z1 * self.module, self.z2 * self.module

    @property
    def tangential_load(self) -> float:
        """$F_t = 2 T / d_2$, N: the nominal tangential load at the reference circle
        (`torque` is on the driven gear)."""
        return 2 * self.torque / self.reference_diameters[1]

    @property
    def line_load(self) -> float:
        """$F_t / b$, N/mm: the load per millimetre of face width."""
        return self.tangential_load / (self.face_width * 1e3)

    @property
    def static_deflection(self) -> float:
        """The static mesh deflection, m: the force on the line of action $T / r_{b2}$
        over the mean mesh stiffness $k_0$."""
        return self.torque / self.base_radii[1] / self.mesh_stiffness

    @property
    def error_to_deflection(self) -> float:
        """The transmission-error amplitude over the static deflection: above 1, the
        error alone opens the mesh once a period (the teeth separate and strike)."""
        return self.te_amplitude / self.static_deflection

    @property
    def gear_ratio(self) -> float:
        """$u = z_2 / z_1$."""
        return self.z2 / self.z1

    @property
    def contact_stress(self) -> float:
        """The nominal contact stress $\\sigma_{H0}$ of ISO 6336-2, MPa (N/mm^2):
        $Z_H Z_E Z_\\varepsilon Z_\\beta \\sqrt{F_t (u + 1) / (d_1 b u)}$ with $F_t$ in
        N, $d_1$ and $b$ in mm; for a spur pair without profile shift $Z_H =
        \\sqrt{2 / (\\cos\\alpha \\sin\\alpha)}$, $Z_E = \\sqrt{E / (2 \\pi (1 - \\nu^2))}$
        (both gears of one material, $E$ in N/mm^2), $Z_\\varepsilon =
        \\sqrt{(4 - \\varepsilon_\\alpha)/3}$ (the involute contact ratio) and $Z_\\beta = 1$.
        No load factors ($K_A K_v K_{H\\beta} K_{H\\alpha}$): $\\sigma_H = \\sigma_{H0}
        \\sqrt{K_A K_v K_{H\\beta} K_{H\\alpha}}$."""
        a = math.radians(self.pressure_angle)
        z_h = math.sqrt(2 / (math.cos(a) * math.sin(a)))
        e_mpa = self.youngs_modulus * 1e-6
        z_e = math.sqrt(e_mpa / (2 * math.pi * (1 - self.poisson_ratio**2)))
        z_eps = math.sqrt((4 - self.involute_contact_ratio) / 3)
        u = self.gear_ratio
        d1, b = self.reference_diameters[0] * 1e3, self.face_width * 1e3
        return z_h * z_e * z_eps * math.sqrt(self.tangential_load / (d1 * b) * (u + 1) / u)

    @property
    def lightly_loaded(self) -> bool:
        """Whether the point is lightly loaded: a line load below 100 N/mm (the least
        that ISO 6336-1's dynamic factor formulas take, $F_t K_A / b \\ge 100$ N/mm), or
        a transmission error larger than the static deflection."""
        return self.line_load < 100 or self.error_to_deflection > 1

    def describe(self) -> str:
        """The pair, its load and its speed in an engineer's words and units."""
        d1, d2 = (d * 1e3 for d in self.reference_diameters)
        lines = [
            f"spur pair {self.z1}/{self.z2} teeth, module {self.module * 1e3:g} mm, face {self.face_width * 1e3:g} mm, "
            f"reference diameters {d1:g}/{d2:g} mm",
            f"load: {self.torque:g} N m on the driven gear, F_t = {self.tangential_load:.4g} N, line load "
            f"{self.line_load:.3g} N/mm, contact stress sigma_H0 = {self.contact_stress:.0f} MPa (ISO 6336-2)",
            f"static deflection {self.static_deflection * 1e6:.3g} um; transmission error "
            f"{self.te_amplitude * 1e6:.3g} um = {self.error_to_deflection:.3g} x the deflection",
        ]
        if self.lightly_loaded:
            why = []
            if self.line_load < 100:
                why.append(f"{self.line_load:.3g} N/mm is below the 100-400 N/mm of an industrial spur pair "
                           "and ISO 6336-1's 100 N/mm")  # fmt: skip
            if self.error_to_deflection > 1:
                why.append("the error alone opens the mesh once a period: expect tooth separation and impacts, "
                           "and a dynamic factor far above an ISO value")  # fmt: skip
            lines.append("lightly loaded: " + "; ".join(why))
        else:
            lines.append("loaded like an industrial pair (line load >= 100 N/mm, error below the static deflection)")
        om = self.mesh_omega
        lines.append(f"speed: omega = {om:.4g} ({self.omega_to_rpm(om):.0f} rpm input, mesh frequency "
                     f"{self.omega_to_hz(om):.0f} Hz); mesh resonance at {self.omega_to_rpm(1.0):.0f} rpm")  # fmt: skip
        return "\n".join(lines)

    # Scales ---------------------------------------------------------------------
    @property
    def equivalent_mass(self) -> float:
        """$m = m_3 m_4 / (m_3 + m_4)$ with $m_i = I_i / r_{bi}^2$, kg."""
        rb1, rb2 = self.base_radii
        m3, m4 = self.I1 / rb1**2, self.I2 / rb2**2
        return m3 * m4 / (m3 + m4)

    @property
    def natural_frequency(self) -> float:
        """$\\omega_n = \\sqrt{k_0 / m}$, rad/s."""
        return math.sqrt(self.mesh_stiffness / self.equivalent_mass)

    @property
    def length_scale(self) -> float:
        """$b_c = b$, half the backlash, m."""
        return self.backlash / 2

    @property
    def mesh_damping(self) -> float:
        """$c = \\xi m \\omega_n$, N s/m."""
        return self.xi * self.equivalent_mass * self.natural_frequency

    @property
    def mesh_omega(self) -> float:
        """The dimensionless mesh frequency of the operating point."""
        if self.speed_rpm is not None:
            return self.rpm_to_omega(self.speed_rpm)
        return 1.0 if self.omega is None else float(self.omega)

    def rpm_to_omega(self, rpm):
        """Input speed in rpm to the dimensionless mesh frequency."""
        return self.z1 * np.asarray(rpm) / 60 * 2 * math.pi / self.natural_frequency

    # Conversions back ------------------------------------------------------------
    def omega_to_rpm(self, omega):
        """Dimensionless mesh frequency to input speed, rpm."""
        return np.asarray(omega) * self.natural_frequency * 60 / (2 * math.pi * self.z1)

    def omega_to_hz(self, omega):
        """Dimensionless mesh frequency to the mesh frequency, Hz."""
        return np.asarray(omega) * self.natural_frequency / (2 * math.pi)

    def to_mm(self, x):
        """Dimensionless displacement to mm."""
        return np.asarray(x) * self.length_scale * 1e3

    def to_m_per_s(self, v):
        """Dimensionless velocity (d/dtau) to m/s."""
        return np.asarray(v) * self.length_scale * self.natural_frequency

    def to_newton(self, force):
        """Dimensionless force (such as the mesh force P) to N."""
        return np.asarray(force) * self.mesh_stiffness * self.length_scale

    def to_seconds(self, tau):
        """Dimensionless time to s."""
        return np.asarray(tau) / self.natural_frequency

    # The dimensionless parameters -----------------------------------------------
    def params(self) -> GearParams:
        """The [`GearParams`][] of this design (``docs/model.md``'s definitions)."""
        m, wn, bc, k0 = self.equivalent_mass, self.natural_frequency, self.length_scale, self.mesh_stiffness
        c = self.mesh_damping
        cb = c if self.shaft_damping is None else self.shaft_damping
        cbxy = c if self.bearing_damping is None else self.bearing_damping
        rb1, rb2 = self.base_radii
        K1, amps, phases = mesh_stiffness_harmonics(self.effective_contact_ratio, self.n_harmonics)
        if not self.multi_harmonic:
            amps, phases = amps[:1], phases[:1]
        lb, L = self.bearing_positions, self.shaft_lengths
        Ix = (self.I1 / 2, self.I2 / 2)
        k_tilt = [self.bearing_stiffness * Lj**2 / 2 for Lj in L]
        c_tilt = [cbxy * Lj**2 / 2 for Lj in L]
        values = dict(
            omega=self.mesh_omega,
            xi=self.xi,
            K1=K1,
            F_M=self.torque / (rb2 * k0 * bc),
            F_e=self.te_amplitude / bc,
            B=1.0,
            Kb=self.shaft_stiffness / k0,
            Cb=cb / c if c > 0 else 1.0,
            Kbxy=self.bearing_stiffness / k0,
            Cbxy=cbxy / c if c > 0 else 1.0,
            M1=m / self.m1,
            M2=m / self.m2,
            **{f"Mb{i + 1}": m / mb for i, mb in enumerate(self.bearing_masses)},
            **{f"delta{i + 1}": lb[i] / L[i // 2] for i in range(4)},
            l0=self.centre_distance / bc,
            rho=(rb1 + rb2) / bc,
            P_full=3 * self.C_gamma * self.e_m * self.face_width / (4 * k0 * bc),
            S1=m * bc * self.face_width / Ix[0],
            S2=m * bc * self.face_width / Ix[1],
            Kt1=k_tilt[0] / (Ix[0] * wn**2),
            Kt2=k_tilt[1] / (Ix[1] * wn**2),
            Ct1=c_tilt[0] / (Ix[0] * wn),
            Ct2=c_tilt[1] / (Ix[1] * wn),
            dynamic_phi=1.0 if self.dynamic_phi else 0.0,
            harmonics=amps,
            harmonic_phases=phases,
        )
        if self.eps is not None:
            values["eps"] = self.eps
        return GearParams(**values)


DESIGN_UNITS: dict[str, str] = {
    "torque": "N m", "speed_rpm": "rpm", "omega": "", "xi": "", "te_amplitude": "m", "e_m": "m",
    "backlash": "m", "mesh_stiffness": "N/m", "shaft_stiffness": "N/m", "bearing_stiffness": "N/m",
    "shaft_damping": "N s/m", "bearing_damping": "N s/m", "C_gamma": "N/m^2", "face_width": "m", "module": "m",
    "m1": "kg", "m2": "kg", "I1": "kg m^2", "I2": "kg m^2", "pressure_angle": "deg", "contact_ratio": "",
}  # fmt: skip
"""SI units of the scalar `GearDesign` fields that a sweep can vary."""


def design_replace(design: GearDesign, **changes) -> GearDesign:
    """A copy of `design` with some fields changed (checked). Setting `speed_rpm` clears
    `omega` and the other way round, so that a preset's speed can be overridden."""
    import dataclasses

    unknown = sorted(set(changes) - {f.name for f in dataclasses.fields(GearDesign)})
    if unknown:
        raise ValueError(f"unknown design field(s) {', '.join(map(repr, unknown))}; "
                         f"known: {', '.join(f.name for f in dataclasses.fields(GearDesign))}")
    if "speed_rpm" in changes and "omega" not in changes:
        changes["omega"] = None
    if "omega" in changes and "speed_rpm" not in changes:
        changes["speed_rpm"] = None
    return dataclasses.replace(design, **changes)


def design_sweep(design: GearDesign, field: str, values) -> dict[str, np.ndarray]:
    """The dimensionless parameters along a sweep of one SI design field.

    Each value of `field` makes a `GearDesign` (the others as in `design`), converted
    by [`GearDesign.params`][]. **Returns** the `GearParams` fields that change along the
    path, name to one value per point (often one field: `torque` moves `F_M` alone;
    `bearing_stiffness` moves `Kbxy` and the tilt stiffnesses `Kt1`, `Kt2`).
    """
    if field not in DESIGN_UNITS:
        raise ValueError(f"cannot vary design field {field!r}; design fields that can be varied: "
                         f"{', '.join(DESIGN_UNITS)}")
    values = np.asarray(values, dtype=float).ravel()
    if values.size == 0 or not np.all(np.isfinite(values)):
        raise ValueError(f"design field {field!r}: the values must be finite and non-empty")
    points = [design_replace(design, **{field: float(v)}).params().to_dict() for v in values]
    base = design.params().to_dict()
    out = {}
    for name, v0 in base.items():
        if np.ndim(v0) != 0:
            continue
        col = np.array([float(p[name]) for p in points])
        if np.any(col != col[0]) or np.any(col != float(v0)):
            out[name] = col
    if not out:
        raise ValueError(f"varying design field {field!r} changes no model parameter")
    return out
