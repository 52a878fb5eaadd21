"""A `gearjax sweep` run request: preset, config file and flags (flags win) merged into
one checked description, before any work."""

from __future__ import annotations

from .._model import PARAM_NAMES
from ._args import base_params, cli_preset, h5_path, parse_assignment
from ._config import sweep_config
from ._errors import CLIError, one_line

_SAMPLED = ("sobol", "lhs")
_MODES = ("grid", "paired", "sobol", "lhs")
_FLAGS = ("transient", "record", "mode", "samples", "seed", "chunk_size", "output", "ics", "model", "max_transient",
          "extend")  # fmt: skip


def _range_count(text: str, mode: str) -> int:
    """How many values `parse_values` will make of one --vary, without making them."""
    text = str(text).strip()
    if ":" in text and mode not in _SAMPLED:
        parts = text.split(":")
        if len(parts) == 3:
            try:
                return max(0, int(parts[2].strip()))
            except ValueError:
                return 0
        return 0
    return len([v for v in text.split(",") if v.strip()])


def _bounds(name: str, text: str, vals) -> tuple[float, float]:
    if len(vals) != 2 or not vals[0] < vals[1]:
        raise CLIError(f"--vary {name}={text}: sampled modes take bounds LOW:HIGH")
    return tuple(vals)


def parse_values(name: str, text: str, mode: str):
    """The values of one --vary: `lo:hi:n` (a grid), `v1,v2,...`, or `lo:hi` (bounds)."""
    import numpy as np

    text = str(text).strip()
    try:
        if ":" in text:
            parts = [p.strip() for p in text.split(":")]
            if mode in _SAMPLED:
                if len(parts) != 2:
                    raise CLIError(f"--vary {name}={text}: sampled modes take bounds LOW:HIGH")
                lo, hi = float(parts[0]), float(parts[1])
                if not lo < hi:
                    raise CLIError(f"--vary {name}={text}: LOW must be < HIGH")
                return (lo, hi)
            if len(parts) != 3:
                raise CLIError(f"--vary {name}={text}: a range is LOW:HIGH:COUNT")
            lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
            if n < 1:
                raise CLIError(f"--vary {name}={text}: COUNT must be >= 1")
            if n > 1 and not lo < hi:
                raise CLIError(f"--vary {name}={text}: LOW must be < HIGH")
            return np.linspace(lo, hi, n)
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise CLIError(f"--vary {name}={text}: malformed range (use LOW:HIGH:COUNT or V1,V2,...)") from None
    if not vals:
        raise CLIError(f"--vary {name}: empty list of values")
    return _bounds(name, text, vals) if mode in _SAMPLED else np.asarray(vals)


def _flag_vary(items) -> dict:
    vary = {}
    for item in items:
        if "=" not in item:
            raise CLIError(f"--vary expects NAME=RANGE, got {item!r}")
        name, text = (t.strip() for t in item.split("=", 1))
        if name in vary:
            raise CLIError(f"--vary {name} is given twice")
        vary[name] = text
    return vary


def _check_size(req: dict) -> None:
    """Refuse a grid too large for this machine before making its values."""
    from .._sweep import check_size

    counts = [len(t) if not isinstance(t, str) else _range_count(t, req["mode"]) for t in req["vary"].values()]
    if req["mode"] in _SAMPLED:
        n_points = int(req["samples"] or 0)
    elif req["mode"] == "paired":
        n_points = max(counts, default=0)
    else:
        n_points = 1
        for c in counts:
            n_points *= c
    n_ic = int(req["ics"])
    try:
        check_size(n_points, n_ic=n_ic, n_second=2 if req["continuation"] else n_ic, n_record=int(req["record"]),
                   n_comp=_n_components(req), n_varied=len(req["vary"]),
                   chunk_size=int(req["chunk_size"]), path=req["output"], keep_in_memory=False)
    except (ValueError, OSError) as e:
        raise CLIError(one_line(e)) from None


def _expand(req: dict, design, pr) -> dict:
    """The values of each varied model parameter; a design field becomes the parameters it moves."""
    import numpy as np

    from .._design import DESIGN_UNITS
    from .._design_sweep import expand_design_vary

    vary = {}
    for name, t in req["vary"].items():
        if name in PARAM_NAMES:
            vary[name] = parse_values(name, t, req["mode"]) if isinstance(t, str) else np.asarray(t)
            continue
        if name not in DESIGN_UNITS:
            raise CLIError(f"unknown parameter {name!r} in --vary; see `gearjax params` (dimensionless) or "
                           f"the design fields {', '.join(DESIGN_UNITS)} (SI units)")
        if req["mode"] != "grid":
            raise CLIError(f"--vary {name}: a design field is varied on a grid (--mode grid)")
        values = parse_values(name, t, "grid") if isinstance(t, str) else np.asarray(t, float)
        try:
            path = expand_design_vary(design, name, values, set(req["vary"]) | set(vary))
        except ValueError as e:
            raise CLIError(str(e)) from None
        vary.update(path)
        if len(path) > 1:
            req["mode"] = "paired"
        if len(req["vary"]) == 1:
            req["labels"]["axis"] = {"name": name, "unit": DESIGN_UNITS[name], "values": values.tolist()}
            req["labels"].pop("marks", None)
    if pr is not None and pr.axis is not None and set(vary) == set(pr.vary) and req["mode"] == "grid":
        (values,) = vary.values()
        req["labels"]["axis"] = {"name": pr.axis[0], "unit": pr.axis[1],
                                 "values": (pr.axis[2] * np.asarray(values, float)).tolist()}
    return vary


def _split(text: str) -> list[str]:
    return [c.strip() for c in text.split(",") if c.strip()]


def _n_components(req) -> int:
    """How many state entries the request records (34 where it records them all)."""
    from .._sweep._chunks import check_components

    try:
        comps = check_components(req["components"], extra=req["labels"].get("quantities") or ())
    except ValueError as e:
        raise CLIError(one_line(e)) from None
    return 34 if comps is None else len(comps)


def sweep_request(args) -> dict:
    """Merge preset, config file and flags (flags win) into one checked request."""
    req = {"vary": {}, "transient": 300, "record": 100, "mode": "grid", "samples": None,
           "seed": 0, "components": "chart", "chunk_size": 256, "output": "bifurcation.h5",
           "continuation": False, "ics": 1, "labels": {}, "model": None, "max_transient": None, "extend": None}
    cfg = sweep_config(args.config) if args.config else {}
    name = args.preset or cfg.get("preset")
    if name is None and not args.vary and "vary" not in cfg:
        name = "reference"
    pr = None
    if name is not None:
        pr = cli_preset(name, "bifurcation")
        req.update(vary=dict(pr.vary), transient=pr.n_transient, record=pr.n_record, model=pr.model)
        req["labels"] = {"marks": dict(pr.marks), "quantities": list(pr.quantities),
                         "title": f"{pr.figure} (preset {pr.name})"}
    flag_set = set()
    for item in args.set or []:
        k, _ = parse_assignment(item)
        if k in flag_set:
            raise CLIError(f"--set {k} is given twice")
        flag_set.add(k)
    user_set = flag_set | set(cfg.get("set", {}))
    params, design, _ = base_params(args, cfg, pr)
    if design is not None:
        req["labels"]["length_mm"] = design.length_scale * 1e3
        req["labels"]["rpm_per_omega"] = float(design.omega_to_rpm(1.0))
        # the design itself, in SI units: `gearjax plot --iso` reads ISO 6336-1's K_v from it
        req["labels"]["design"] = design.to_dict()
    for k, v in cfg.items():
        if k == "vary":
            req[k] = dict(v)
        elif k not in ("preset", "set", "design", "harmonics"):
            req[k] = v
    if args.vary:
        req["vary"] = _flag_vary(args.vary)
    for flag in _FLAGS:
        v = getattr(args, flag, None)
        if v is not None:
            req[flag] = v
    if args.continuation:
        req["continuation"] = True
    if args.components:
        req["components"] = args.components
    if isinstance(req["components"], str) and req["components"] not in ("chart", "all"):
        req["components"] = _split(req["components"])
    for vname in req["vary"]:
        if vname in user_set:
            raise CLIError(f"{vname} is both varied (--vary) and fixed (--set); give one of them")
    if req["mode"] not in _MODES:
        raise CLIError(f"mode must be grid, paired, sobol or lhs, got {req['mode']!r}")
    req["output"] = h5_path(req["output"])
    _check_size(req)
    if pr is not None and set(req["vary"]) != set(pr.vary):  # another parameter: the preset's marks do not apply
        req["labels"].pop("axis", None)
        req["labels"].pop("marks", None)
    req["vary"] = _expand(req, design, pr)
    req["params"] = params
    return req
