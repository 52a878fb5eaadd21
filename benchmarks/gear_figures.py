"""The figures of the gear engineer's measures (docs/tutorials/gear-measures.md), from real runs
of the reference design (`GearDesign()`, the paper's Table 1 pair) at a reduced size:

    python -m benchmarks.gear_figures      # about a minute on 2 cores

- `docs/img/kv_rpm.png`: the dynamic factor and the DTE RMS (in µm) against input speed,
  the contact regime shaded, the mesh resonance marked (300 speeds, 300 + 100 periods);
- `docs/img/regimes.png`: the contact regimes over speed x torque (60 x 40);
- `docs/img/orders.png`: the order map of the DTE against speed;
- `docs/img/campbell.png`: the Campbell diagram (the natural frequencies at the mean mesh
  stiffness against the mesh orders' lines).

Prints what they show (where the teeth separate and strike the back flank, the largest
K_v and where) and writes it to `benchmarks/results/gear_figures.json`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    import gearjax as gj

    img = ROOT / "docs" / "img"
    img.mkdir(parents=True, exist_ok=True)
    design = gj.GearDesign()
    params = design.params()
    per = float(design.omega_to_rpm(1.0))
    rpm = np.linspace(1000, 30000, 300)
    run = gj.sweep(params, {"omega": np.asarray(design.rpm_to_omega(rpm))}, n_transient=300, n_record=100,
                   output=gj.Output(labels={"rpm_per_omega": per, "title": "Reference design (GearDesign())"}),
                   execution=gj.Execution(progress=False))
    gj.plot.save(gj.plot.dynamic_factor_figure(run, rpm=True, design=design, iso=True), img / "kv_rpm.png")
    gj.plot.save(gj.plot.order_map_figure(run, rpm=True), img / "orders.png")
    torques = np.linspace(2.0, 40.0, 40)
    f_m = np.array([gj.GearDesign(torque=float(t)).params().F_M for t in torques])
    grid = gj.sweep(params, {"omega": np.asarray(design.rpm_to_omega(np.linspace(1000, 30000, 60))), "F_M": f_m},
                    n_transient=300, n_record=100, execution=gj.Execution(progress=False))
    gj.plot.save(gj.plot.regime_map_figure(grid, design=design), img / "regimes.png")  # rpm and N m
    modes = gj.natural_frequencies(params)
    gj.plot.save(gj.plot.campbell_figure(design, modes=modes, speed_rpm=(0, 30000), max_hz=8000),
                 img / "campbell.png")  # fmt: skip

    reg, kv = run.mesh["contact_regime"], run.mesh["dynamic_factor"]
    i = int(np.nanargmax(kv))

    def spans(mask):
        out, start = [], None
        for k, m in enumerate(list(mask) + [False]):
            if m and start is None:
                start = k
            if not m and start is not None:
                out.append([float(rpm[start]), float(rpm[k - 1])])
                start = None
        return out

    g = grid.mesh["contact_regime"].reshape(grid.spec.grid_shape)
    res = dict(
        kv_max=float(kv[i]), kv_max_rpm=float(rpm[i]), resonance_rpm=per,
        no_impact_rpm=spans(reg == 0), single_sided_rpm=spans(reg == 1), double_sided_rpm=spans(reg == 2),
        dte_rms_um_max=float(np.nanmax(np.asarray(design.to_mm(run.mesh["dte_rms"])) * 1e3)),
        map_counts={n: int(np.sum(g == k)) for k, n in enumerate(gj.CONTACT_REGIMES)},
        map_no_impact_torque_min=float(torques[np.flatnonzero((g == 0).any(axis=0))[0]]) if (g == 0).any() else None,
        modes_hz=[round(float(f), 1) for f in modes.hz(design)], modes_damping=[float(z) for z in modes.damping],
        order1_crossings_rpm=[round(r) for _, k, r, _ in modes.crossings(design, (1,)) if r <= 30000],
    )
    (ROOT / "benchmarks" / "results" / "gear_figures.json").write_text(json.dumps(res, indent=1) + "\n")
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
