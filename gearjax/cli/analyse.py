"""`gearjax analyse`: classify every point of a sweep file.

Add to a finished sweep file each point's motion class (period-n, quasi-periodic,
chaotic, not settled, diverged, failed), its period, its largest Lyapunov exponent and
the largest Floquet multiplier of its periodic orbit (datasets motion, motion_period,
lyapunov, max_multiplier; docs/analysis.md gives the rule). Resumable: an interrupted
analysis continues where it stopped.
"""

from __future__ import annotations

import time
from pathlib import Path

from . import _args
from ._args import add_command, nonnegative_int, png_path, positive_float, positive_int
from ._errors import CLIError


def configure_parser(sub) -> None:
    p = add_command(sub, "analyse", doc=__doc__,
                    help="classify every point of a sweep file: motion, period, Lyapunov exponent, Floquet multiplier")
    p.add_argument("file", help="a sweep file (gearjax sweep -o FILE)")
    p.add_argument("--lyapunov-periods", type=positive_int, default=100,
                   help="mesh periods of tangent integration for points without a periodic orbit (default 100)")
    p.add_argument("--max-period", type=positive_int, default=32, help="longest period looked for (default 32)")
    p.add_argument("--rtol", type=positive_float, default=1e-6,
                   help="samples repeat within RTOL of the attractor's size (default 1e-6)")
    p.add_argument("--lyapunov-tol", type=positive_float, default=2e-3,
                   help="|lambda_1| below this counts as zero: quasi-periodic (default 2e-3)")
    p.add_argument("--max-extension", type=nonnegative_int, default=2000,
                   help="mesh periods a point that contracts but has not settled is integrated beyond the sweep's, "
                        "when shooting does not find the orbit it approaches (default 2000; 0: none)")
    p.add_argument("--no-resolve", action="store_true",
                   help="leave contracting, not-settled points not settled (no shooting for the orbit they "
                        "approach, no longer integration)")
    _args.add_renamed(p, "--chunk-size", "--batch-size", type=positive_int, dest="batch_size", metavar="N",
                      help="points analysed together in one compiled batch (default 256)")
    p.add_argument("--devices", type=positive_int, help="devices to split each batch over (default all)")
    _args.add_renamed(p, "--overwrite", "--redo", action="store_true", dest="redo",
                      help="replace an analysis made with other options")
    p.add_argument("--png", help="PNG output (default: the file name with .png)")
    p.add_argument("--no-png", action="store_true", help="do not plot")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no summary")
    p.set_defaults(func=execute)


def _options(args):
    from .._analysis import AnalysisOptions, ClassifyOptions

    return AnalysisOptions(
        classify=ClassifyOptions(max_period=args.max_period, rtol=args.rtol, lyapunov_tol=args.lyapunov_tol),
        n_lyapunov=args.lyapunov_periods,
        resolve=not getattr(args, "no_resolve", False),
        max_extension=getattr(args, "max_extension", 2000),
    )


def run_analysis(path, args, options, quiet) -> dict:
    """Analyse the sweep file `path` and print the count of each motion class."""
    import numpy as np

    from .._analysis import motion_label
    from .._options import Execution
    from .._sweep import analyse

    t = time.perf_counter()
    try:
        res = analyse(path, options=options, overwrite=bool(getattr(args, "redo", False)),
                      execution=Execution(chunk_size=getattr(args, "batch_size", None), devices=args.devices,
                                          progress=None if not quiet else False))  # fmt: skip
    except (ValueError, TypeError) as e:
        raise CLIError(str(e)) from None
    if not quiet:
        labels = [motion_label(m, n) for m, n in zip(res["motion"].ravel(), res["motion_period"].ravel())]
        counts = dict(zip(*np.unique(labels, return_counts=True)))

        def key(k):
            return (not k.startswith("period-"), int(k[7:]) if k.startswith("period-") else 0, k)

        print(f"analyse: {len(labels)} points in {time.perf_counter() - t:.1f} s: "
              + ", ".join(f"{counts[k]} {k}" for k in sorted(counts, key=key)))
    return res


def execute(args) -> int:
    from .. import _io, plot
    from .._sweep import load_sweep as load
    from .._sweep import read_analysis_or_none

    path = Path(args.file)
    try:
        with _io.open_gearjax(path, kind="sweep"):
            pass
    except (FileNotFoundError, _io.NotAGearjaxFile) as e:
        raise CLIError(str(e)) from None
    png = None if args.no_png else png_path(args.png or path.with_suffix(".png"))
    run_analysis(path, args, _options(args), args.quiet)
    if png:
        plot.save(plot.sweep_figure(load(path, components=[0, 17], states=False),
                                    analysis=read_analysis_or_none(path)), png)  # fmt: skip
        if not args.quiet:
            print(f"wrote {path} and {png}")
    return 0
