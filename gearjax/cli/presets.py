"""`gearjax presets`: the paper's studies."""

from __future__ import annotations


def configure_parser(sub) -> None:
    p = sub.add_parser("presets", help="list the paper's studies (gearjax sweep/orbit --preset NAME)")
    p.add_argument("-v", "--verbose", action="store_true", help="also list the regimes the paper states")
    p.set_defaults(func=execute)


def execute(args) -> int:
    from .._presets import PRESETS, preset

    for name in PRESETS:
        pr = preset(name)
        print(f"{name:<7} {pr.kind:<12} {pr.doc}")
        for r in pr.stated if args.verbose else ():
            where = f"{r.lo:g}" if r.lo == r.hi else f"({r.lo:g}, {r.hi:g})"
            print(f"{'':20} {pr.varied} {where}: {r.motion:<8} {r.text}")
    return 0
