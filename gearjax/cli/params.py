"""`gearjax params`: the model's parameters with their reference values."""

from __future__ import annotations

from .._model import DESCRIPTIONS, REFERENCE


def configure_parser(sub) -> None:
    p = sub.add_parser("params", help="list the model's parameters with reference values")
    p.set_defaults(func=execute)


def execute(args) -> int:
    print(f"{'name':<12} {'reference':>12}  meaning")
    for name in REFERENCE:
        print(f"{name:<12} {REFERENCE[name]:>12g}  {DESCRIPTIONS[name]}")
    return 0
