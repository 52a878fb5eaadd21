"""Design inputs given as text or config values: `GearDesign` fields (SI units) parsed,
applied to a base design, and expanded into the dimensionless parameters a sweep varies.

The command line and config files give design fields as `FIELD=VALUE` text or TOML
values; these functions check and convert them, and turn a varied design field into
the `GearParams` fields that move with it (through [`design_sweep`][]).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping

import numpy as np

from ._design import GearDesign, design_replace, design_sweep, mesh_stiffness_harmonics

_FLAGS = ("multi_harmonic", "dynamic_phi")
_OPTIONAL = ("contact_ratio", "shaft_damping", "bearing_damping", "eps", "speed_rpm", "omega")
_INTS = ("z1", "z2", "n_harmonics")
_TUPLES = ("bearing_masses", "bearing_positions", "shaft_lengths")


def design_value(name: str, value):
    """The value of design field `name` from text (`"true"`, `"none"`, `"1e9"`,
    `"0.1,0.2"`) or from a config value (a number or a list). Raises `ValueError`."""
    if not isinstance(value, str):
        return tuple(float(v) for v in value) if isinstance(value, list | tuple) else value
    low = value.lower()
    if name in _FLAGS:
        if low not in ("true", "false", "1", "0", "yes", "no"):
            raise ValueError(f"--design {name}: expected true or false, got {value!r}")
        return low in ("true", "1", "yes")
    if low in ("none", "involute") and name in _OPTIONAL:
        return None
    try:
        if name in _INTS:
            return int(value)
        if name in _TUPLES:
            return tuple(float(v) for v in value.split(","))
        return float(value)
    except ValueError:
        raise ValueError(f"--design {name}: {value!r} is not a number") from None


def parse_design(text: str) -> tuple[str, object]:
    """`FIELD=VALUE` of a `GearDesign` field (SI units) to `(field, value)`."""
    if "=" not in text:
        raise ValueError(f"--design expects FIELD=VALUE, got {text!r}")
    name, value = (t.strip() for t in text.split("=", 1))
    fields = [f.name for f in dataclasses.fields(GearDesign)]
    if name not in fields:
        raise ValueError(f"unknown design field {name!r} in --design {text!r}; known: {', '.join(fields)}")
    return name, design_value(name, value)


def design_changes(table: Mapping[str, object] | None, items: Iterable[str] | None) -> dict:
    """The design fields changed by a config `[design]` table, then by `FIELD=VALUE` items."""
    changes = {}
    for k, v in (table or {}).items():
        changes.update([parse_design(f"{k}={v}")] if isinstance(v, str) else [(k, design_value(k, v))])
    for item in items or []:
        k, v = parse_design(item)
        changes[k] = v
    return changes


def make_design(base: GearDesign | None, changes: Mapping[str, object]) -> GearDesign:
    """`base` (default the reference `GearDesign()`) with `changes`, checked; raises `ValueError`."""
    try:
        return design_replace(base if base is not None else GearDesign(), **changes)
    except TypeError as e:
        raise ValueError(str(e)) from None


def harmonic_waveform(design: GearDesign | None, n: int) -> dict:
    """`harmonics`, `harmonic_phases` of the parabolic stiffness's first `n` harmonics
    (Eq. 23 of Jin et al. 2022) for `design`'s contact ratio (default the reference design)."""
    d = design if design is not None else GearDesign()
    _, amps, phases = mesh_stiffness_harmonics(d.effective_contact_ratio, n)
    return {"harmonics": amps, "harmonic_phases": phases}


def expand_design_vary(design: GearDesign | None, name: str, values, varied: Iterable[str]) -> dict[str, np.ndarray]:
    """The model parameters moved by sweeping design field `name` over `values`, from
    `design` (default the reference), checked against the other `varied` names: a field
    may not move a parameter that is varied too, and one that moves several parameters
    is varied alone. Raises `ValueError`."""
    path = design_sweep(design if design is not None else GearDesign(), name, values)
    varied = set(varied) - {name}
    for k in path:
        if k in varied:
            raise ValueError(f"--vary {name} moves {k}, which is varied too")
    if len(path) > 1 and varied:
        raise ValueError(f"--vary {name} moves several model parameters ({', '.join(path)}): "
                         "it can only be varied alone")
    return path

