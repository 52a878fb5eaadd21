"""`gearjax ranges`: stable parameter ranges and located bifurcations of an analysed 1-D sweep.

Print the intervals of a 1-D sweep where the motion is of one class (default: stable
period-1 motion), like the paper's 'reasonable parameter ranges', and every change of
motion along the sweep. Where a periodic orbit loses stability, the point is refined by
multisection on max|multiplier| = 1, continuing the orbit from the neighbouring grid
point, and the bifurcation is named (fold, period-doubling, Neimark-Sacker).
"""

from __future__ import annotations

import sys
from pathlib import Path

from ._args import add_command, positive_float
from ._errors import CLIError

_CROSSINGS = ("fold", "period-doubling", "Neimark-Sacker")


def configure_parser(sub) -> None:
    p = add_command(sub, "ranges", help="stable parameter ranges and located bifurcations of an analysed 1-D sweep",
                    doc=__doc__)
    p.add_argument("file", help="an analysed 1-D sweep file (gearjax analyse FILE)")
    p.add_argument("--class", dest="motion_class", default="period-1",
                   help="the motion class of the ranges: period-N, quasi-periodic, chaotic, ... (default period-1)")
    p.add_argument("--tol", type=positive_float, default=1e-6, help="refinement tolerance in the parameter")
    p.add_argument("--no-refine", action="store_true", help="grid resolution only (no refinement)")
    p.add_argument("--json", metavar="FILE", help="also write the ranges and transitions as JSON ('-': stdout)")
    p.set_defaults(func=execute)


def _end(e) -> str:
    if e is None:
        return "sweep end"
    return e["kind"] + (f" (|mu| = 1, mu = {e['multiplier']})" if e["kind"] in _CROSSINGS else "")


def report(path, table: dict, motion_class: str, file=None) -> None:
    """The text report of a ranges table."""
    name = table["name"]
    lines = [f"{path}: {name} from {table['values'][0]:g} to {table['values'][-1]:g}, {len(table['values'])} points",
             f"ranges of {motion_class}" + (" (stable orbit)" if motion_class.startswith("period-") else "") + ":"]
    if not table["ranges"]:
        lines.append("  none")
    for r in table["ranges"]:
        lines.append(f"  {name} in ({r['lo']:.7g}, {r['hi']:.7g})  [{r['n_points']} points; "
                     f"low end: {_end(r['lo_end'])}; high end: {_end(r['hi_end'])}]")
    lines.append("transitions:")
    for t in table["transitions"]:
        lines.append(f"  {name} = {t['value']:.7g} +- {t['resolution']:.1g}: {t['left']} -> {t['right']} "
                     f"({t['kind']})")
    if table.get("grazings"):
        lines.append("contact-regime boundaries (grazings, the orbit's least mesh deflection at +-B):")
        for t in table["grazings"]:
            lines.append(f"  {name} = {t['value']:.8g} +- {t['resolution']:.1g}: {t['left']} -> {t['right']} "
                         f"({t['flank']} flank)")
    print("\n".join(lines), file=file)


def execute(args) -> int:
    import json

    from .. import _io
    from .._sweep import ranges

    path = Path(args.file)
    if args.json and args.json != "-" and not Path(args.json).parent.is_dir():
        raise CLIError(f"--json {args.json}: directory {Path(args.json).parent} does not exist")
    try:
        table = ranges(path, motion_class=args.motion_class, tol=args.tol, refine=not args.no_refine).to_json()
    except (FileNotFoundError, _io.NotAGearjaxFile, ValueError) as e:
        raise CLIError(str(e)) from None
    # With `--json -` standard output is the JSON alone (it can be piped); the report goes to stderr.
    report(path, table, args.motion_class, file=sys.stderr if args.json == "-" else None)
    if args.json:
        text = json.dumps(table, indent=2)
        if args.json == "-":
            print(text)
        else:
            Path(args.json).write_text(text)
    return 0
