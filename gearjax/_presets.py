"""The studies of Section 3 of Jin et al. 2022, as presets built from physical inputs.

Each study's operating point is a [`GearDesign`][] in SI units (load torque in N m,
input speed in rpm on the driving shaft, stiffnesses in N/m, errors in m), taken
literally from the paper's text; the dimensionless [`GearParams`][] follow from it.
Bifurcation presets (`fig9`, `fig14`, `fig15`, `fig21`, `fig26`, `fig27`, `fig31`,
`fig35`, `fig40`) carry the varied parameter and its values; orbit presets (the phase
portraits, Poincare maps and time histories, `fig10` ... `fig39`) are one point of their
bifurcation preset. Where the paper leaves a value out (the speed of Figs. 27, 35 and
40, the ranges of most diagrams), `doc` says what was assumed.

Every preset also lists what the paper states about its figure (`stated`): the motion
it reports at each point or over each range, for the reproduction table
(``docs/reproduction.md``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np

from ._design import GearDesign
from ._model import GearParams

K0 = 2.39e8  # the paper's mean mesh stiffness, N/m (Table 1)
"""Mean mesh stiffness $k_0$ of Table 1, N/m: the unit of the dimensionless stiffnesses."""


@dataclasses.dataclass(frozen=True)
class Regime:
    """One statement of the paper about a figure: over `[lo, hi]` of the varied
    parameter (`lo == hi` for one point), the motion is `motion`.

    `motion` is one of `"P1"`, `"P2"`, `"P3"`, `"P4"`, `"P8"` (period-k),
    `"periodic"` (some period), `"QP"` (quasi-periodic), `"QP2"`, `"QP3"`
    (quasi-period-doubling, -tripling: a quasi-periodic cloud in 2 or 3 places),
    `"chaos"` (chaotic, including k-band chaos) or `"unstable"` (not periodic); or a
    statement about the diagram as a whole: `"jump"` (a jump of the amplitude near
    `lo`), `"decreasing"` (the bearing displacements fall as the parameter grows, x
    below y), `"wider"` (a larger periodic range than the compared preset's).
    `text` quotes or paraphrases the paper.
    """

    lo: float
    hi: float
    motion: str
    text: str


@dataclasses.dataclass(frozen=True)
class Preset:
    """One study of the paper: an operating point, and what to vary or integrate.

    **Fields:**

    - `name`: the preset's name (`"fig15"`).
    - `figure`: the paper's figure (`"Fig. 15"`); `doc`: which study, the values the
      paper states, and what was assumed.
    - `design`: the [`GearDesign`][] of the operating point, in SI units.
    - `params`: the [`GearParams`][] of the operating point (the base of a sweep; the
      point itself for an orbit).
    - `vary`: parameter name to values (bifurcation presets); `{}` for an orbit.
    - `n_transient`, `n_record`: mesh periods discarded, then recorded.
    - `kind`: `"bifurcation"` or `"orbit"`.
    - `quantities`: the state entries the paper plots (`("X",)`; Fig. 26 the bearings).
    - `marks`: for a bifurcation preset, its orbit figures: figure name to the value of
      the varied parameter.
    - `compare`: the preset the paper overlays or compares with (Fig. 14 with Fig. 9,
      Fig. 40 with Fig. 35), or `None`.
    - `axis`: for plots, the physical quantity behind the varied parameter, as
      `(name, unit, scale)` with `physical = scale * value` (Fig. 35: the error in mm).
    - `samples_per_period`, `shown_periods`: for an orbit, the dense samples per period
      and the periods drawn in the time history (the paper shows a few).
    - `varied`, `value`: for an orbit, the varied parameter of its diagram and its value.
    - `stated`: the paper's statements about the figure, as [`Regime`][]s.
    - `model`: `"full"` (the paper's 18-DOF model).
    """

    name: str
    figure: str
    doc: str
    design: GearDesign
    params: GearParams
    vary: Mapping[str, np.ndarray]
    n_transient: int
    n_record: int
    kind: str = "bifurcation"
    quantities: tuple[str, ...] = ("X",)
    marks: Mapping[str, float] = dataclasses.field(default_factory=dict)
    compare: str | None = None
    axis: tuple[str, str, float] | None = None
    samples_per_period: int = 64
    shown_periods: int = 6
    varied: str | None = None
    value: float | None = None
    stated: tuple[Regime, ...] = ()
    model: str = "full"

    def orbit_params(self) -> GearParams:
        """The parameter point of an orbit preset (its `params`)."""
        return self.params


@dataclasses.dataclass(frozen=True)
class Calibration:
    """Values for what the paper leaves out, and a mapping of its operating points.

    The literal presets take docs/model.md's assumptions for the unknowns and convert the
    stated speeds through Table 1 (1500 rpm is `omega = 0.135`, where the model is
    quasi-static). A calibration replaces them; `preset(name, calibration=...)` builds
    a study with it. Every field left `None` keeps the literal value.

    **Fields:**

    - `speed_factor`: multiplies the `omega` of the studies whose speed the paper states
      in rpm (Figs. 15, 21, 26, 31); `omega`: the speed of the studies that state none
      (Figs. 27, 35, 40), as a dimensionless mesh frequency.
    - `te_ratio`: the transmission-error amplitude as a multiple of the stated error,
      $e_1 = r e_0$ (docs/model.md takes $e_1 = e_0$; where no error is stated, $e_0$ is
      Section 3.1's 0.03 mm). Not applied where $e_0$ itself is swept (Figs. 35, 40).
    - `bearing_mass`: each bearing's mass, kg (docs/model.md: 0.1).
    - `shaft_stiffness`: the shafts' bending stiffness, N/m (docs/model.md: k0).
    - `shaft_length`: both shafts' length, m (docs/model.md: 0.1; it sets the tilt stiffness).
    - `name`, `note`: what the calibration is and how it was found.
    """

    name: str = "calibrated"
    note: str = ""
    speed_factor: float | None = None
    omega: float | None = None
    te_ratio: float | None = None
    bearing_mass: float | None = None
    shaft_stiffness: float | None = None
    shaft_length: float | None = None

    def design_changes(self, study: dict) -> dict:
        """The `GearDesign` fields that this calibration changes for one study."""
        d = study["design"]
        out = {}
        if self.speed_factor is not None and d.get("speed_rpm") is not None:
            omega = GearDesign(**d).mesh_omega * self.speed_factor
            out.update(speed_rpm=None, omega=omega)
        if self.omega is not None and d.get("speed_rpm") is None and study["varied"] != "omega":
            out["omega"] = self.omega
        if self.te_ratio is not None and study["varied"] != "F_e":
            out["te_amplitude"] = self.te_ratio * GearDesign(**d).te_amplitude
        if self.bearing_mass is not None:
            out["bearing_masses"] = (self.bearing_mass,) * 4
        if self.shaft_stiffness is not None:
            out["shaft_stiffness"] = self.shaft_stiffness
        if self.shaft_length is not None:
            out["shaft_lengths"] = (self.shaft_length,) * 2
            out["bearing_positions"] = (self.shaft_length / 2,) * 4
        return out


CALIBRATED: Calibration | None = Calibration(
    name="calibrated",
    note="benchmarks/calibrate.py searched speed_factor in [1, 16], omega in [0.4, 2.4] and te_ratio in "
         "[0.25, 2] for the most stated regimes; speed_factor = 60 / (2 pi) (between the best, 6 and 10: the paper's "
         "mesh frequency z1 n read as rad/s, n in rpm), omega = 1 and te_ratio = 0.25 (e1 = 7.5 um at "
         "e0 = 0.03 mm). See docs/reproduction.md.",
    speed_factor=60 / (2 * math.pi),
    omega=1.0,
    te_ratio=0.25,
)
"""The published calibration behind the `calibrated/<fig>` presets (``docs/reproduction.md``)."""


# The operating points of Section 3, as the paper states them -------------------------
_STUDIES = {
    "fig9": dict(
        figure="Fig. 9",
        design=dict(torque=8.1, bearing_stiffness=4e9, te_amplitude=3e-5, xi=0.12),
        varied="omega", values=(0.1, 3.0, 2000),
        doc="Section 3.1, bifurcation diagram over omega: Tc = 8.1 N m, k_bxy = 4e6 N/mm, e0 = 0.03 mm, "
            "xi = 0.12. The paper does not state the range; [0.1, 3.0] is assumed (its orbit figures "
            "lie in it).",
        marks={"Fig. 10": 0.6, "Fig. 11": 1.69, "Fig. 12": 1.93, "Fig. 13": 2.66},
        stated=(
            Regime(0.1, 0.5, "chaos", "omega < 0.5: chaotic"),
            Regime(0.6, 0.6, "P1", "Fig. 10, omega = 0.6: single closed curve, one Poincare point"),
            Regime(0.85, 0.85, "P2", "omega = 0.85: period-doubling bifurcation, then chaos"),
            Regime(1.69, 1.69, "chaos", "Fig. 11, omega = 1.69: chaotic"),
            Regime(1.93, 1.93, "QP3", "Fig. 12, omega = 1.93: quasi-periodic, points in three places"),
            Regime(2.66, 2.66, "P4", "Fig. 13, omega = 2.66: period-4 (4 isolated points)"),
        ),
    ),
    "fig14": dict(
        figure="Fig. 14",
        design=dict(torque=27.0, bearing_stiffness=4e9, te_amplitude=3e-5, xi=0.12),
        varied="omega", values=(0.1, 3.0, 2000), compare="fig9",
        doc="Section 3.1, bifurcation diagram over omega at a large load: Tc = 27 N m (the paper's "
            "'F_m = 27 Nm'), otherwise Fig. 9's values; range [0.1, 3.0] assumed.",
        stated=(
            Regime(0.5, 0.5, "jump", "resonance (a jump of the displacement) near omega = n/2: 1/2"),
            Regime(1.0, 1.0, "jump", "resonance near omega = 1"),
            Regime(1.5, 1.5, "jump", "resonance near omega = 3/2"),
        ),
    ),
    "fig15": dict(
        figure="Fig. 15",
        design=dict(torque=5.4, speed_rpm=1500.0, te_amplitude=3e-5, xi=0.12, bearing_stiffness=1.5 * K0),
        varied="K1", values=(0.0, 0.45, 1000),
        doc="Section 3.2.1, bifurcation diagram over K1: Tc = 5.4 N m, 1500 rpm (omega = 0.1346), "
            "e0 = 0.03 mm, xi = 0.12, k_bxy = 1.5 k0 (Kbxy = 1.5). K1 scales the single cosine of "
            "docs/model.md; the range [0, 0.45] is the paper's.",
        marks={"Fig. 16": 0.0, "Fig. 17": 0.16, "Fig. 18": 0.25, "Fig. 19": 0.33, "Fig. 20": 0.45},
        stated=(
            Regime(0.0, 0.131, "P1", "K1 in (0, 0.131): stable periodic motion"),
            Regime(0.0, 0.0, "P1", "Fig. 16, K1 = 0: one closed curve, one point"),
            Regime(0.16, 0.16, "QP2", "Fig. 17, K1 = 0.16: quasi-period-doubling (points in two places)"),
            Regime(0.25, 0.25, "P2", "Fig. 18, K1 = 0.25: period-doubling (period-2)"),
            Regime(0.3, 0.337, "P4", "K1 in (0.3, 0.337): period-4, then period-8, then chaos"),
            Regime(0.33, 0.33, "P4", "Fig. 19, K1 = 0.33: period-quadrupling"),
            Regime(0.34, 0.45, "chaos", "K1 in (0.34, 0.45): chaotic"),
            Regime(0.45, 0.45, "chaos", "Fig. 20, K1 = 0.45: chaotic"),
        ),
    ),
    "fig21": dict(
        figure="Fig. 21",
        design=dict(torque=5.4, speed_rpm=1500.0, te_amplitude=1e-4, xi=0.1),
        varied="Kbxy", values=(1.0, 15.0, 1000),
        doc="Section 3.2.2, bifurcation diagram over the bearing stiffness Kbxy = k_bxy / k0: "
            "Tc = 5.4 N m, 1500 rpm, e0 = 0.1 mm, xi = 0.1. The range is not stated; [1, 15] is "
            "assumed (the orbit figures are at 3.3 ... 14). The bearing displacements of Fig. 26 "
            "come from the same run (preset fig26).",
        marks={"Fig. 22": 3.3, "Fig. 23": 10.3, "Fig. 24": 11.0, "Fig. 25": 14.0},
        stated=(
            Regime(3.3, 3.3, "QP2", "Fig. 22, Kbxy = 3.3: quasi-period-doubling"),
            Regime(10.3, 10.3, "QP3", "Fig. 23, Kbxy = 10.3: quasi-period-tripling"),
            Regime(11.0, 11.0, "chaos", "Fig. 24, Kbxy = 11: chaotic (three-band)"),
            Regime(14.0, 14.0, "P3", "Fig. 25, Kbxy = 14: period-3"),
        ),
    ),
    "fig27": dict(
        figure="Fig. 27",
        design=dict(torque=40.0, bearing_stiffness=4e9, te_amplitude=3e-5),
        varied="xi", values=(0.0, 0.2, 1000),
        doc="Section 3.3.1, bifurcation diagram over the mesh damping xi in [0, 0.2]: Tc = 40 N m, "
            "k_bxy = 4e6 N/mm. The paper states no speed and no error: omega = 1 (docs/model.md's "
            "reference) and e0 = 0.03 mm (Section 3.1) are assumed. Cb = Cbxy = 1, so the shaft "
            "and bearing damping scale with xi (the paper's C_b = c_b / c).",
        marks={"Fig. 28": 0.015, "Fig. 29": 0.089, "Fig. 30": 0.2},
        stated=(
            Regime(0.0, 0.015, "chaos", "xi < 0.015: chaotic"),
            Regime(0.015, 0.015, "chaos", "Fig. 28, xi = 0.015: chaotic, X in (-5, 9)"),
            Regime(0.016, 0.02, "chaos", "xi in (0.016, 0.02): still chaotic, with a jump"),
            Regime(0.03, 0.053, "unstable", "xi > 0.03: quasi-multiperiodic"),
            Regime(0.053, 0.053, "QP2", "xi = 0.053: quasi-period-doubling over a wide range"),
            Regime(0.2, 0.2, "periodic", "Fig. 30, xi = 0.2: stable periodic motion"),
        ),
    ),
    "fig31": dict(
        figure="Fig. 31",
        design=dict(torque=10.8, speed_rpm=960.0, bearing_stiffness=4e9, te_amplitude=3e-5, xi=0.12),
        varied="Cbxy", values=(1.0, 25.0, 1000),
        doc="Section 3.3.2, bifurcation diagram over the bearing damping Cbxy = c_bxy / c: "
            "Tc = 10.8 N m, 960 rpm (omega = 0.0862), k_bxy = 4e6 N/mm, xi = 0.12. No error is "
            "stated: e0 = 0.03 mm (Section 3.1) assumed; range [1, 25] assumed.",
        marks={"Fig. 32": 2.0, "Fig. 33": 12.0, "Fig. 34": 20.0},
        stated=(
            Regime(1.0, 1.92, "chaos", "Cbxy in (1, 1.92): four-band chaos"),
            Regime(2.0, 2.0, "chaos", "Fig. 32, Cbxy = 2: chaos of lower complexity"),
            Regime(12.0, 12.0, "P8", "Fig. 33, Cbxy = 12: period-8 (eight isolated points)"),
            Regime(20.0, 20.0, "periodic", "Fig. 34, Cbxy = 20: after period-doubling bifurcations"),
        ),
    ),
    "fig35": dict(
        figure="Fig. 35",
        design=dict(torque=5.4, bearing_stiffness=4e9, xi=0.12),
        varied="F_e", values=(-4.0, 4.0, 1000), axis=("e0", "mm", 0.05),
        doc="Section 3.4, bifurcation diagram over the transmission error e0 in [-0.2, 0.2] mm: "
            "Tc = 5.4 N m, k_bxy = 4e6 N/mm, xi = 0.12. e0 is read as the amplitude F_e = e0 / b_c "
            "(docs/model.md deviation 3), so F_e in [-4, 4]. No speed is stated: omega = 1 assumed.",
        marks={"Fig. 36": 1.0, "Fig. 37": 2.34, "Fig. 38": 2.38, "Fig. 39": 3.2},
        stated=(
            Regime(-2.3, 2.34, "P1", "e0 in (-0.115, 0.117) mm: stable periodic motion"),
            Regime(1.0, 1.0, "P1", "Fig. 36, e0 = 0.05 mm: periodic"),
            Regime(2.34, 2.34, "P1", "Fig. 37, e0 = 0.117 mm: periodic"),
            Regime(2.38, 2.38, "chaos", "Fig. 38, e0 = 0.119 mm: chaotic, through period-doubling"),
            Regime(3.2, 3.2, "P1", "Fig. 39, e0 = 0.16 mm: stable periodic with impacts"),
        ),
    ),
    "fig40": dict(
        figure="Fig. 40",
        design=dict(torque=21.6, bearing_stiffness=4e9, xi=0.12),
        varied="F_e", values=(-4.0, 4.0, 1000), axis=("e0", "mm", 0.05), compare="fig35",
        doc="Section 3.4, Fig. 35 at a large load, Tc = 21.6 N m; omega = 1 assumed.",
        stated=(
            Regime(-4.0, 4.0, "wider", "the stable (periodic) range is larger than Fig. 35's"),
        ),
    ),
}
_STUDIES["fig26"] = dict(
    _STUDIES["fig21"], figure="Fig. 26", quantities=("Xb1", "Yb1"), marks={},
    doc="Section 3.2.2, Fig. 26: the bearing displacements (x and y of bearing 1) of Fig. 21's run. "
        + _STUDIES["fig21"]["doc"].split(": ", 1)[1],
    stated=(Regime(1.0, 15.0, "decreasing", "bearing displacements decrease with Kbxy; x much smaller than y"),),
)

# The orbit figures: which diagram, which value (in the diagram's varied parameter).
_ORBITS = {
    f"Fig. {n}": study
    for study, figs in (
        ("fig9", (10, 11, 12, 13)), ("fig15", (16, 17, 18, 19, 20)), ("fig21", (22, 23, 24, 25)),
        ("fig27", (28, 29, 30)), ("fig31", (32, 33, 34)), ("fig35", (36, 37, 38, 39)),
    )
    for n in figs
}  # fmt: skip

ALIASES = {"reference": "fig9", "stiffness": "fig15", "damping": "fig27", "error": "fig35"}
"""Older preset names, kept: `reference` is the default `gearjax sweep` (Fig. 9)."""


def _bifurcation(name: str, n_points: int | None = None, calibration: Calibration | None = None) -> Preset:
    s = _STUDIES[name]
    design = GearDesign(**s["design"])
    doc = s["doc"]
    if calibration is not None:
        changes = calibration.design_changes(s)
        design = dataclasses.replace(design, **changes)
        doc += f" Calibration {calibration.name!r}: " + ", ".join(f"{k} = {v}" for k, v in changes.items()) + "."
    lo, hi, n = s["values"]
    return Preset(
        name=name if calibration is None else f"{calibration.name}/{name}", figure=s["figure"], doc=doc,
        design=design, params=design.params(),
        vary={s["varied"]: np.linspace(lo, hi, n if n_points is None else n_points)},
        n_transient=300, n_record=100, quantities=s.get("quantities", ("X",)), marks=dict(s.get("marks", {})),
        compare=s.get("compare"), axis=s.get("axis"), stated=s["stated"], varied=s["varied"],
    )  # fmt: skip


def _orbit(name: str, calibration: Calibration | None = None) -> Preset:
    figure = f"Fig. {name[3:]}"
    diagram = _bifurcation(_ORBITS[figure], calibration=calibration)
    varied, value = diagram.varied, diagram.marks[figure]
    stated = tuple(r for r in diagram.stated if r.lo == r.hi == value)
    unit = ""
    if diagram.axis is not None:
        unit = f" ({diagram.axis[0]} = {diagram.axis[2] * value:g} {diagram.axis[1]})"
    return Preset(
        name=name if calibration is None else f"{calibration.name}/{name}", figure=figure, kind="orbit",
        design=diagram.design,
        params=diagram.params.replace(**{varied: value}), vary={}, n_transient=300, n_record=100,
        doc=f"{figure}: phase diagram, Poincare map and time history at {varied} = {value:g}{unit}, "
            f"one point of {diagram.figure} (preset {diagram.name}): " + diagram.doc,
        axis=diagram.axis, varied=varied, value=value, stated=stated,
    )  # fmt: skip


BIFURCATION_PRESETS: tuple[str, ...] = ("fig9", "fig14", "fig15", "fig21", "fig26", "fig27", "fig31", "fig35",
                                        "fig40")  # fmt: skip
ORBIT_PRESETS: tuple[str, ...] = tuple(f"fig{k.split()[1]}" for k in _ORBITS)
PRESETS: tuple[str, ...] = BIFURCATION_PRESETS + ORBIT_PRESETS
"""The names of the paper's presets (see [`preset`][]; `ALIASES` holds older names). Each
also exists as `calibrated/<name>`, under [`CALIBRATED`][]; `paper-calibrated` is
`calibrated/fig9`."""


def preset(name: str, *, n_points: int | None = None, calibration: Calibration | None = None) -> Preset:
    """One study of the paper's Section 3, as a [`Preset`][].

    **Arguments:**

    - `name`: a bifurcation preset (`"fig9"`, `"fig14"`, `"fig15"`, `"fig21"`, `"fig26"`,
      `"fig27"`, `"fig31"`, `"fig35"`, `"fig40"`), an orbit preset (`"fig10"` ... `"fig39"`,
      the figures with phase diagrams), an alias (`"reference"` is `"fig9"`), `"map"`
      (a 2-D stability map) or `"rated"` (the paper's pair at a rated load with
      ground-gear errors, over speed: 150 N m, 5 um).
    - `n_points`: for a bifurcation preset, the number of values of the varied
      parameter (default: the preset's, 2000 for Figs. 9/14 and 1000 otherwise).
    - `calibration`: a [`Calibration`][] of what the paper leaves out, applied to the
      study (default: the literal preset). `"calibrated/<name>"` uses `CALIBRATED`.

    **Returns:** a [`Preset`][]: `params`, `vary`, `n_transient`, `n_record`, `doc`, ...
    """
    key = ALIASES.get(name, name)
    if key.startswith("calibrated/") or key in ("paper-calibrated", "calibrated"):
        if CALIBRATED is None:
            raise ValueError(f"preset {name!r}: no calibration has been published yet; "
                             "pass calibration=gearjax.Calibration(...) to gearjax.preset")
        key, calibration = key.split("/", 1)[-1] if "/" in key else "fig9", CALIBRATED
        key = ALIASES.get(key, key)
    if calibration is not None and not isinstance(calibration, Calibration):
        raise TypeError(f"calibration must be a gearjax.Calibration, got {type(calibration).__name__}")
    if key in _STUDIES:
        if n_points is not None and (isinstance(n_points, bool) or int(n_points) < 1):
            raise ValueError(f"n_points must be a positive integer, got {n_points!r}")
        return _bifurcation(key, n_points, calibration)
    if key in ORBIT_PRESETS:
        return _orbit(key, calibration)
    if key == MAP:
        return _map()
    if key == RATED:
        if n_points is not None and (isinstance(n_points, bool) or int(n_points) < 1):
            raise ValueError(f"n_points must be a positive integer, got {n_points!r}")
        return _rated(n_points)
    raise ValueError(f"unknown preset {name!r}; presets: {', '.join(PRESETS)} (aliases: {', '.join(ALIASES)}), "
                     f"{MAP}, {RATED}")


MAP = "map"
"""The name of the 2-D stability map preset (`gearjax sweep --preset map`), not a figure of the paper."""


def _map() -> Preset:
    """A 2-D stability map over omega by F_e at the reference point (`GearParams()`)."""
    return Preset(
        name=MAP, figure="Stability map", design=GearDesign(), params=GearParams(),
        doc="2-D stability map: omega in [0.1, 3.0] by F_e in [0, 2] (not a figure of the paper)",
        vary={"omega": np.linspace(0.1, 3.0, 120), "F_e": np.linspace(0.0, 2.0, 60)}, n_transient=200, n_record=64,
    )  # fmt: skip


RATED = "rated"
"""The name of the rated-load preset (`gearjax sweep --preset rated`): the paper's pair
at an industrial load with ground-gear errors, not a figure of the paper."""

#: The rated point: the `GearDesign` fields that differ from the paper's (Section 3.1).
RATED_DESIGN = dict(torque=150.0, te_amplitude=5e-6, e_m=5e-6, accuracy_grade=5)


def _rated(n_points: int | None = None) -> Preset:
    """The paper's geometry at a rated load, over speed."""
    design = GearDesign(**RATED_DESIGN)
    doc = (
        "The paper's pair (Table 1: 30/36 teeth, module 3 mm, face 12 mm) at a rated load with ground-gear "
        "errors, over omega in [0.1, 3.0] (not a figure of the paper). Torque 150 N m on the driven gear: "
        f"F_t = {design.tangential_load:.0f} N, a line load of {design.line_load:.0f} N/mm (industrial spur pairs "
        f"carry 100-400) and a nominal contact stress sigma_H0 = {design.contact_stress:.0f} MPa (ISO 6336-2), "
        "which with load factors K_A K_v K_Hbeta K_Halpha of about 1.3 gives about 1,030 MPa: below the 1,500 MPa "
        "allowable of case-hardened steel (ISO 6336-5, sigma_Hlim of quality MQ) with a safety of 1.45. "
        "Transmission error and e_m 5 um: the single pitch deviation of ISO 1328-1 grade 5 at this size "
        "(f_pt = 0.001 d + 0.4 m + 5 = 6.3 um; ground gears are grades 4-6), the grade of its ISO 6336-1 "
        "dynamic factor (accuracy_grade = 5). The error is "
        f"{design.error_to_deflection:.2f} times the {design.static_deflection * 1e6:.1f} um static deflection, "
        "so the teeth stay in contact away from resonance. Everything else as the paper (docs/model.md)."
    )
    return Preset(
        name=RATED, figure="Rated load", design=design, params=design.params(), doc=doc,
        vary={"omega": np.linspace(0.1, 3.0, 1000 if n_points is None else n_points)}, n_transient=300, n_record=100,
        varied="omega",
    )  # fmt: skip
