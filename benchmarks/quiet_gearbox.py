"""The figures of the tutorial "Is my gearbox quiet?" (docs/tutorials/quiet-gearbox.md),
from real runs of the `rated` preset (the paper's pair at 150 N m with 5 um errors):

    python -m benchmarks.quiet_gearbox      # about three minutes on 2 cores

- `docs/img/quiet_kv.png`: the simulated dynamic factor and DTE RMS (µm) against input
  rpm with ISO 6336-1 Method B's K_v beside it (400 speeds, 300 + 100 periods);
- `docs/img/quiet_regimes.png`: the contact regimes over speed (rpm) x torque (N m);
- `docs/img/quiet_waterfall.png`: the run-up and the run-down through the mesh resonance
  (3000 periods each), the DTE's mesh orders against rpm, the jumps marked;
- `docs/img/quiet_branch.png`: the period-1 branch through the resonance with its folds
  and grazings, against rpm (DTE RMS in µm);
- `docs/img/quiet_campbell.png`: the Campbell diagram.

Prints what they show (and writes it to `benchmarks/results/quiet_gearbox.json`): the
largest K_v beside ISO's, the regimes' speed ranges, the run's jumps beside the folds.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

#: (full, quick) sizes: speeds of the K_v sweep, the regime map's speeds x torques, run periods.
SIZES = {"speeds": (400, 16), "map": ((60, 30), (6, 4)), "run": (3000, 300), "transient": (300, 40),
         "record": (100, 16)}  # fmt: skip


def make(img: Path, quick: bool = False) -> dict:
    """Run the studies and write the figures to `img`; **returns** what they show."""
    import gearjax as gj
    import gearjax.plot as gplot

    k = 1 if quick else 0
    n_t, n_r = SIZES["transient"][k], SIZES["record"][k]
    ex = gj.Execution(progress=False)
    design = gj.preset("rated").design
    params = design.params()
    out: dict = {"design": design.describe()}
    t0 = time.perf_counter()
    rpm = np.linspace(3000, 20000, SIZES["speeds"][k])
    run = gj.sweep(params, {"omega": design.rpm_to_omega(rpm)}, n_transient=n_t, n_record=n_r,
                   output=gj.Output(labels={"rpm_per_omega": float(design.omega_to_rpm(1.0)),
                                            "title": "Rated design (preset rated): 150 N m, 5 um"}),
                   execution=ex)  # fmt: skip
    gplot.save(gplot.dynamic_factor_figure(run, rpm=True, design=design, iso=True), img / "quiet_kv.png")
    kv = np.asarray(run.mesh["dynamic_factor"]).reshape(len(rpm))
    iso = gj.iso_dynamic_factor(design, speed_rpm=rpm)
    i = int(np.nanargmax(kv))
    out["kv"] = {"max": float(kv[i]), "at_rpm": float(rpm[i]), "iso_max": float(np.max(iso.kv)),
                 "away_from_resonance_max": float(np.nanmax(kv[(rpm < 9000) | (rpm > 15000)]))}  # fmt: skip
    nx, ny = SIZES["map"][k]
    torques = np.linspace(30.0, 300.0, ny)
    f_m = [float(gj.GearDesign(**{**design.to_dict(), "torque": t}).params().F_M) for t in torques]
    grid = gj.sweep(params, {"omega": design.rpm_to_omega(np.linspace(3000, 20000, nx)), "F_M": f_m},
                    n_transient=n_t, n_record=n_r, output=gj.Output(labels={"design": design.to_dict()}),
                    execution=ex)  # fmt: skip
    gplot.save(gplot.regime_map_figure(grid, design=design), img / "quiet_regimes.png")
    reg = np.asarray(grid.mesh["contact_regime"]).reshape(nx, ny)
    out["regimes"] = {n: int(np.sum(reg == j)) for j, n in enumerate(gj.CONTACT_REGIMES)}
    w = tuple(float(design.rpm_to_omega(v)) for v in (8000, 16000))
    up = gj.run_up(params, omega=w, n_periods=SIZES["run"][k])
    down = gj.run_up(params, omega=w[::-1], n_periods=SIZES["run"][k], y0=up.states[-1])
    gplot.save(gplot.waterfall_figure(up, down, design=design), img / "quiet_waterfall.png")
    branch = gj.continuation(params.replace(omega=w[0]), "omega", bounds=w, switch=False)
    gplot.save(gplot.branch_figure(branch, quantity="dte_rms", rpm=True, design=design), img / "quiet_branch.png")
    rpm_of = design.omega_to_rpm
    out["run"] = {"jumps_up_rpm": [float(rpm_of(x)) for x in up.jumps()],
                  "jumps_down_rpm": [float(rpm_of(x)) for x in down.jumps()],
                  "folds_rpm": sorted(float(rpm_of(s.value)) for s in branch.special_points("fold")),
                  "grazings_rpm": sorted(float(rpm_of(s.value)) for s in branch.special_points("grazing"))}
    gplot.save(gplot.campbell_figure(design, speed_rpm=(0, 30000), max_hz=12000), img / "quiet_campbell.png")
    out["seconds"] = time.perf_counter() - t0
    return out


def main() -> None:
    img = ROOT / "docs" / "img"
    img.mkdir(parents=True, exist_ok=True)
    out = make(img)
    print(json.dumps(out, indent=2))
    res = ROOT / "benchmarks" / "results"
    res.mkdir(exist_ok=True)
    (res / "quiet_gearbox.json").write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
