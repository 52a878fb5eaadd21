"""The analysis of a multi-start sweep (issue 34, point 3): one start analysed per
attractor, against every start analysed (the code before), beside the sweep itself.

    python -m benchmarks.multistart [--points 20] [--starts 256]

The fraction sweep of ``benchmarks/attractors.py`` scaled down: `--points` values of
omega over [0.5, 3.0] of the reference parameters, `--starts` initial conditions each
(300 + 64 periods), swept once; the file analysed twice, grouped (the default) and
every start (`gearjax._sweep._analyse.GROUP_STARTS = False`), with the same results
checked. Writes ``benchmarks/results/multistart.json`` and the table between the
``<!-- multistart -->`` markers of ``docs/performance.md``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks._docs import write_block

ROOT = Path(__file__).resolve().parent.parent


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=20)
    ap.add_argument("--starts", type=int, default=256)
    ap.add_argument("--no-docs", action="store_true")
    args = ap.parse_args(argv)
    import gearjax as gj
    from gearjax._analysis import sample_ics
    from gearjax._sweep import _analyse

    base = gj.GearParams()
    omegas = np.linspace(0.5, 3.0, args.points)
    ics = sample_ics(base, args.starts, {"X": (0.0, 2.5), "dX": (-1.5, 1.5)})
    quiet = gj.Execution(progress=False)
    with tempfile.TemporaryDirectory() as tmp:
        path, every = Path(tmp) / "grouped.h5", Path(tmp) / "every.h5"
        t = time.perf_counter()
        gj.sweep(base, {"omega": omegas}, y0=ics, n_transient=300, n_record=64, path=path, execution=quiet)
        t_sweep = time.perf_counter() - t
        shutil.copy(path, every)
        _analyse.GROUP_STARTS = False
        t = time.perf_counter()
        b = gj.analyse(every, execution=quiet)
        t_every = time.perf_counter() - t
        _analyse.GROUP_STARTS = True
        t = time.perf_counter()
        a = gj.analyse(path, execution=quiet)
        t_grouped = time.perf_counter() - t
        differ = (np.asarray(a["motion"]) != np.asarray(b["motion"])) | \
            (np.asarray(a["motion_period"]) != np.asarray(b["motion_period"]))
        same = not differ.any()
        # where they differ: the starts of one attractor whose own exponents straddle a
        # class threshold (grouped, they take their attractor's)
        lyap = np.asarray(b["lyapunov"])[differ]
        fa, fb = gj.attractor_fractions(path), gj.attractor_fractions(every)
        same_fractions = all(np.array_equal(np.asarray(fa[k]), np.asarray(fb[k]), equal_nan=True)
                             for k in ("count", "fraction", "label"))  # fmt: skip
        mean_count = float(np.mean(fa["count"]))
    res = dict(points=args.points, starts=args.starts, trajectories=args.points * args.starts, sweep_s=t_sweep,
               analyse_every_start_s=t_every, analyse_grouped_s=t_grouped, grouped_over_sweep=t_grouped / t_sweep,
               every_over_sweep=t_every / t_sweep, same_classes=bool(same), same_fractions=bool(same_fractions),
               starts_with_another_class=int(differ.sum()), points_with_another_class=int(differ.any(axis=1).sum()),
               their_own_exponents=[float(np.min(lyap)), float(np.max(lyap))] if len(lyap) else [],
               mean_attractors_per_point=mean_count)  # fmt: skip
    out = ROOT / "benchmarks" / "results" / "multistart.json"
    out.write_text(json.dumps(res, indent=1) + "\n")
    print(json.dumps(res, indent=1))
    if not args.no_docs:
        rows = [f"| {args.points} points x {args.starts} starts, 300 + 64 periods | time | / the sweep |",
                "|---|---|---|",
                f"| the sweep | {t_sweep:.1f} s | 1 |",
                f"| its analysis, every start (before) | {t_every:.1f} s | {t_every / t_sweep:.2f}x |",
                f"| its analysis, one start per attractor ({mean_count:.1f} per point) | {t_grouped:.1f} s | "
                f"**{t_grouped / t_sweep:.2f}x** |",
                f"| the same attractors, fractions and labels per start | {same_fractions} | |",
                f"| starts whose class differs (their attractor's, not their own exponent's) | "
                f"{int(differ.sum())} of {args.points * args.starts}, at {int(differ.any(axis=1).sum())} point(s) | |"]
        write_block("multistart", "\n".join(rows), "Many starts, one analysis per attractor")


if __name__ == "__main__":
    main()
