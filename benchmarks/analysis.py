"""The cost of the analysis against the sweep it analyses.

Runs, each in a fresh process with a warm compile cache and nothing else on the
machine: the reference bifurcation diagram (`gearjax sweep`, 2,000 points, 300 + 100
periods, both cores), then `gearjax analyse` on its file. Reports both wall times,
their ratio (the target is <= 3), the per-class counts and the time split between
Newton shooting and tangent integration. Results go to
``benchmarks/results/analysis.json``.

    python -m benchmarks.analysis [--points 2000] [--repeat 2]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"


def timed(args: list[str]) -> float:
    t = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "gearjax.cli", *args], capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr[-3000:])
    return time.perf_counter() - t, proc.stdout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=2, help="runs of each; the last (warm cache) is reported")
    a = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as d:
        path = str(Path(d) / "ref.h5")
        for rep in range(a.repeat):
            Path(path).unlink(missing_ok=True)
            ts, _ = timed(["sweep", "--vary", f"omega=0.1:3.0:{a.points}", "--transient", "300", "--record", "100",
                           "--no-png", "-q", "-o", path])
            ta, out = timed(["analyse", path, "--no-png"])
            rows.append({"sweep_s": ts, "analyse_s": ta, "ratio": ta / ts, "summary": out.strip()})
            print(f"run {rep}: sweep {ts:.1f} s, analyse {ta:.1f} s, ratio {ta / ts:.2f}; {out.strip()}", flush=True)
        import gearjax

        an = gearjax.read_analysis(path)
        import numpy as np

        labels = [gearjax.motion_label(m, n) for m, n in zip(an["motion"], an["motion_period"])]
        counts = {k: int(v) for k, v in zip(*np.unique(labels, return_counts=True))}
    result = {"points": a.points, "runs": rows, "counts": counts}
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "analysis.json").write_text(json.dumps(result, indent=2))
    print(json.dumps(result["counts"], indent=1))


if __name__ == "__main__":
    main()
