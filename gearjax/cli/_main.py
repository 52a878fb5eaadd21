"""The `gearjax` command line: a thin shell over the library."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .._model import DESCRIPTIONS, PARAM_NAMES, REFERENCE, STATE_LABELS


class CLIError(Exception):
    """A user error: printed as one line, exit status 2."""


def parse_assignment(text: str) -> tuple[str, float]:
    """`NAME=VALUE` to `(name, value)`, checking the name."""
    if "=" not in text:
        raise CLIError(f"--set expects NAME=VALUE, got {text!r}")
    name, value = (s.strip() for s in text.split("=", 1))
    if name not in PARAM_NAMES:
        raise CLIError(f"unknown parameter {name!r} in --set {text!r}; see `gearjax params`")
    try:
        v = float(value)
    except ValueError:
        raise CLIError(f"--set {name}: {value!r} is not a number") from None
    return name, v


def _params_from_sets(sets: list[str], base: dict | None = None):
    from .._model import GearParams

    values = dict(base or {})
    for s in sets or []:
        k, v = parse_assignment(s)
        values[k] = v
    try:
        return GearParams(**values)
    except ValueError as e:
        raise CLIError(_one_line(e)) from None


def _settings(args, model=None):
    from .._integrate._solve import SolverSettings

    kw = {}
    if model is not None or getattr(args, "model", None):
        kw["model"] = getattr(args, "model", None) or model
    if getattr(args, "method", None):
        kw["method"] = args.method
    if getattr(args, "steps_per_period", None) is not None:
        kw["min_steps_per_period"] = args.steps_per_period
    if getattr(args, "max_step", None) is not None:
        kw["max_step"] = args.max_step
    if getattr(args, "float32", False):
        kw["dtype"] = "float32"
    if getattr(args, "kernel", None):
        kw["kernel"] = args.kernel
    try:
        return SolverSettings(**kw)
    except ValueError as e:
        raise CLIError(_one_line(e)) from None


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


def _nonnegative_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {v}")
    return v


def _add_solver_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("solver")
    g.add_argument("--method", choices=("rk4", "adaptive"), help="integrator (default rk4: fixed steps per period)")
    g.add_argument("--steps-per-period", type=_positive_int, help="least RK4 steps per mesh period (default 256)")
    g.add_argument("--max-step", type=float, help="largest RK4 step in dimensionless time (default 0.05)")
    g.add_argument("--float32", action="store_true", help="integrate in float32 (faster, less accurate)")
    g.add_argument("--kernel", choices=("auto", "fused", "jax"),
                   help="how batches are stepped: fused (one compiled CPU loop), jax, or auto (default: "
                   "fused on a CPU)")  # fmt: skip


def motion_text(ys, poincare) -> str:
    """A one-line description of an orbit's motion from its Poincare samples of (X, X'):
    its period at the resolution of the figure (samples repeat within 1e-3 of the
    orbit's range), or the number of distinct points when it has none within 32 mesh
    periods. (The analysis' stricter rule, `gearjax.sample_period` at 1e-6, calls a
    slowly converging orbit "not settled", or sees a spurious long period in it.)"""
    import numpy as np

    from .._analysis._core import distinct_points, period

    pts = np.asarray(poincare)[:, [0, 17]]
    if not np.all(np.isfinite(pts)):
        return "failed (non-finite state)"
    scale = np.maximum(np.ptp(np.asarray(ys)[:, [0, 17]], axis=0), 1e-12)
    k = int(period(pts[None], scale=scale)[0])
    if k:
        return f"period-{k}"
    n = int(distinct_points(pts[None], scale=scale)[0])
    return f"not periodic within 32 periods: {n} distinct Poincaré points of {len(pts)} (quasi-periodic or chaotic)"


def floquet_text(params, y_end, period: int, settings) -> str:
    """The largest Floquet multiplier of the period-`period` orbit near `y_end`."""
    from .._orbits._stability import periodic_orbit

    orbit = periodic_orbit(params, period=period, y0=y_end, settings=settings)
    if not bool(orbit.converged):
        return "Floquet: orbit not found by Newton"
    mu = abs(complex(orbit.critical_multiplier))
    return f"largest Floquet multiplier |mu| = {mu:.4f} ({'stable' if mu < 1 else 'unstable'})"


def cmd_orbit(args) -> int:
    import numpy as np

    from .. import plot
    from .._integrate._solve import STATUS_NAMES, simulate
    from .._io import _core as _io

    pr = _preset(args.preset, "orbit") if args.preset else None
    design = None
    if args.from_sweep:
        if pr is not None:
            raise CLIError("give one of --preset and --from-sweep")
        params = _params_from_sets(args.set, _point_from_sweep(args.from_sweep, args.point))
    else:
        params, design, _ = _base_params(args, {}, pr)
    transient = args.transient if args.transient is not None else (pr.n_transient if pr else 300)
    periods = args.periods if args.periods is not None else (pr.n_record if pr else 100)
    shown = args.shown_periods if args.shown_periods is not None else (pr.shown_periods if pr else 6)
    settings = _settings(args, pr.model if pr else None)
    out = _h5_path(args.output)
    png = _png_path(args.png) if args.png else out.with_suffix(".png")
    t = time.perf_counter()
    if transient:
        warm = simulate(params, n_periods=transient, samples_per_period=1, settings=settings)
        y0 = np.asarray(warm.ys[-1])
    else:
        y0 = None
    orbit = simulate(
        params, n_periods=periods, y0=y0, samples_per_period=args.samples_per_period, settings=settings
    )
    orbit.ys.block_until_ready()
    elapsed = time.perf_counter() - t
    _io.write_orbit(out, orbit, n_transient=transient, command_line=args.command_line)
    motion = motion_text(orbit.ys, orbit.poincare)
    if args.floquet and motion.startswith("period-"):
        motion += "; " + floquet_text(params, np.asarray(orbit.ys[-1]), int(motion.split("-")[1]), settings)
    if pr is not None:
        what = f"{pr.figure} (preset {pr.name}): {pr.varied} = {pr.value:g}"
        if pr.axis is not None:
            what += f" ({pr.axis[0]} = {pr.axis[2] * pr.value:g} {pr.axis[1]})"
    else:
        what = f"ω = {float(params.omega):g}"
    title = f"{what}; {motion}\nlast {periods} of {transient + periods} mesh periods"
    scale, unit = 1.0, ""
    if args.mm:
        from .._design import GearDesign

        scale, unit = (design or GearDesign()).length_scale * 1e3, "mm"
    fig = plot.orbit_figure(orbit.ts, orbit.ys, orbit.poincare, omega=float(params.omega), title=title,
                            shown_periods=shown, scale=scale, unit=unit)
    plot.save(fig, png)
    status = int(orbit.status)
    if not args.quiet:
        print(f"orbit: {transient + periods} periods in {elapsed:.1f} s, status {STATUS_NAMES[status]}; {motion}")
        print(f"wrote {out} and {png}")
    return 0 if status == 0 else 1


def _point_from_sweep(path, index):
    from .._io import _core as _io

    try:
        return _io.sweep_point_params(path, index)
    except (FileNotFoundError, _io.NotAGearjaxFile, IndexError, KeyError) as e:
        raise CLIError(_one_line(e)) from None


def cmd_stable_range(args) -> int:
    from .._search._optimize import stable_range

    try:
        lo, hi = (float(v) for v in args.bounds.split(":"))
    except ValueError:
        raise CLIError(f"--bounds expects LOW:HIGH, got {args.bounds!r}") from None
    from .._model import SCALAR_NAMES

    if args.vary not in SCALAR_NAMES or args.vary == "dynamic_phi":
        raise CLIError(f"--vary {args.vary}: not a continuous scalar parameter; see `gearjax params`")
    params = _params_from_sets((args.set or []) + [f"{args.vary}={args.around}"])
    t0 = time.perf_counter()
    r = stable_range(params, args.vary, bounds=(lo, hi), period=args.period, settings=_settings(args), tol=args.tol)
    print(r.describe())
    print(f"  {args.vary}: low end {r.lo:.7f} ({r.lo_kind}), high end {r.hi:.7f} ({r.hi_kind}); "
          f"{r.evaluations} orbit solves, {r.integrations} period integrations, {time.perf_counter() - t0:.1f} s")
    return 0


def _bounds_arg(text: str) -> tuple[str, float, float]:
    name, sep, rng = text.partition("=")
    try:
        if not sep:
            raise ValueError
        lo, hi = (float(v) for v in rng.split(":"))
    except ValueError:
        raise CLIError(f"--bounds expects NAME=LOW:HIGH, got {text!r}") from None
    if not (lo < hi):
        raise CLIError(f"--bounds {text}: LOW must be below HIGH")
    return name.strip(), lo, hi


def _load_boundary(path):
    from .._io import _core as _io
    from .._search._optimize import Boundary

    try:
        return Boundary.load(path)
    except (OSError, _io.NotAGearjaxFile) as e:
        raise CLIError(_one_line(e)) from None


def _read_analysed_map(path):
    from .._io import _core as _io

    try:
        data = _io.read_sweep(path, states=False)
        analysis = _io.read_analysis(path)
    except (OSError, _io.NotAGearjaxFile) as e:
        raise CLIError(_one_line(e)) from None
    return data, analysis


def _add_result_outputs(p: argparse.ArgumentParser, output_help: str) -> None:
    """`-o`, `--png`, `--no-png`, `--overwrite` of the commands that write one result file."""
    p.add_argument("-o", "--output", help=output_help)
    p.add_argument("--png", help="PNG output (default: the output's name with .png)")
    p.add_argument("--no-png", action="store_true", help="do not plot")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output file")


def _result_paths(args, output, png):
    """The checked HDF5 output (refused when it exists, unless --overwrite) and PNG
    (None with --no-png), before any work."""
    from .._io import _core as _io

    out = _h5_path(output)
    try:
        _io.check_new_output(out, overwrite=args.overwrite)
    except (ValueError, OSError) as e:
        raise CLIError(_one_line(e)) from None
    return out, (None if args.no_png else _png_path(png or out.with_suffix(".png")))


def cmd_boundary(args) -> int:
    from .. import plot
    from .._model import SCALAR_NAMES
    from .._search._optimize import boundary

    box = [_bounds_arg(t) for t in args.bounds or []]
    if len(box) != 2 or box[0][0] == box[1][0]:
        raise CLIError("give --bounds twice, for two different parameters (e.g. --bounds omega=1.5:1.7 "
                       "--bounds F_e=0.5:0.7)")  # fmt: skip
    for name, _, _ in box:
        if name not in SCALAR_NAMES or name == "dynamic_phi":
            raise CLIError(f"--bounds {name}: not a continuous scalar parameter; see `gearjax params`")
    out, png = _result_paths(args, args.output, args.png)
    over = _read_analysed_map(args.over) if args.over else None
    params = _params_from_sets(args.set or [])
    names = (box[0][0], box[1][0])
    for name, lo, hi in box:
        v = float(getattr(params, name))
        if not lo <= v <= hi:
            raise CLIError(f"the start {name} = {v:g} is outside --bounds {name}={lo:g}:{hi:g} (set it with --set)")
    b = boundary(params, names, bounds=((box[0][1], box[0][2]), (box[1][1], box[1][2])), period=args.period,
                 max_points=args.max_points, step=args.step, settings=_settings(args))  # fmt: skip
    b.save(out, overwrite=args.overwrite, command_line=args.command_line)
    kinds = ", ".join(f"{k} ({b.kinds.count(k)})" for k in dict.fromkeys(b.kinds))
    print(f"traced {len(b.points)} points of margin = 0 in ({names[0]}, {names[1]}): {kinds}; stopped: {b.stop}")
    print(f"  {b.evaluations} orbit solves, {b.integrations} period integrations, {b.seconds:.1f} s")
    if png is not None:
        try:
            fig = plot.boundary_figure(b, over=over)
        except ValueError as e:
            raise CLIError(str(e)) from None
        plot.save(fig, png)
        print(f"wrote {out} and {png}")
    else:
        print(f"wrote {out}")
    return 0


_OPT_KEYS = {
    "preset": str, "design": dict, "set": dict, "harmonics": int, "vary": dict, "objective": str,
    "min_margin": float, "starts": int, "steps": int, "learning_rate": float, "penalty": float, "period": int,
    "seed": int, "verify": int, "output": str, "png": str, "steps_per_period": int, "max_step": float,
}  # fmt: skip


def _optimize_config(path) -> dict:
    p, cfg = Path(path), _read_toml(path)
    unknown = sorted(set(cfg) - set(_OPT_KEYS))
    if unknown:
        raise CLIError(f"config file {p}: unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(_OPT_KEYS))}")
    for k, kind in _OPT_KEYS.items():
        if k not in cfg:
            continue
        v = cfg[k]
        ok = (isinstance(v, int) and not isinstance(v, bool)) if kind is int else (
            _is_number(v) if kind is float else isinstance(v, kind))  # fmt: skip
        if not ok:
            what = {int: "an integer", float: "a number", str: "a string", dict: "a table"}[kind]
            raise CLIError(f"config file {p}: {k!r} must be {what}, got {v!r}")
    if not cfg.get("vary"):
        raise CLIError(f"config file {p}: 'vary' must name the parameters optimised, e.g. vary.xi = [0.05, 0.3]")
    for n, r in cfg["vary"].items():
        if not (isinstance(r, list) and len(r) == 2 and all(_is_number(x) for x in r) and r[0] < r[1]):
            raise CLIError(f"config file {p}: vary.{n} must be [low, high] with low < high, got {r!r}")
    return cfg


def cmd_optimize(args) -> int:
    from .. import plot
    from .._design import DESIGN_UNITS, GearDesign
    from .._model import SCALAR_NAMES
    from .._presets import preset
    from .._search._optimize import OBJECTIVES, optimize

    cfg = _optimize_config(args.config)
    pr = None
    if "preset" in cfg:
        try:
            pr = preset(cfg["preset"])
        except ValueError as e:
            raise CLIError(str(e)) from None
    out, png = _result_paths(args, args.output or cfg.get("output", "optimize.h5"), args.png or cfg.get("png"))
    params, design, _ = _base_params(args, cfg, pr)
    names = tuple(cfg["vary"])
    for k in names:
        if k not in SCALAR_NAMES and k not in DESIGN_UNITS:
            raise CLIError(f"vary.{k}: not a model parameter (`gearjax params`) nor a design field "
                           f"({', '.join(DESIGN_UNITS)})")  # fmt: skip
        if k not in SCALAR_NAMES and design is None:
            design = GearDesign()
    objective = cfg.get("objective", "mesh_force_rms")
    if objective not in OBJECTIVES:
        raise CLIError(f"objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
    if args.steps_per_period is None and "steps_per_period" in cfg:
        args.steps_per_period = cfg["steps_per_period"]
    if args.max_step is None and "max_step" in cfg:
        args.max_step = float(cfg["max_step"])
    kw = {k: cfg[k] for k in ("min_margin", "starts", "steps", "learning_rate", "penalty", "period", "seed", "verify")
          if k in cfg}  # fmt: skip
    if args.starts is not None:
        kw["starts"] = args.starts
    if args.steps is not None:
        kw["steps"] = args.steps
    try:
        r = optimize(params, names, bounds=tuple(tuple(cfg["vary"][k]) for k in names), design=design,
                     objective=objective, settings=_settings(args), **kw)  # fmt: skip
    except (TypeError, ValueError) as e:
        raise CLIError(_one_line(e)) from None
    r.save(out, overwrite=args.overwrite, command_line=args.command_line)
    ok = int(r.feasible.sum())
    print(f"optimize {objective} over {', '.join(names)}: {ok} of {len(r.x)} starts feasible (margin >= "
          f"{r.min_margin:g}); {r.evaluations} orbit solves, {r.seconds:.1f} s")
    print(f"best design: {objective} {r.objective[0]:.6g}, margin {r.margin[0]:.4f}, at eps = 0: "
          f"{r.verified[0] if r.verified else 'not verified'}")
    print(r.describe(0))
    if r.before is not None and r.after is not None:
        b, a = r.before, r.after
        print(f"before: {b['motion']} (lambda_1 {b['lyapunov']:.3g}), mesh-force RMS {b['mesh_force_rms']:.5g}; "
              f"after: {a['motion']} (lambda_1 {a['lyapunov']:.3g}), mesh-force RMS {a['mesh_force_rms']:.5g}")
    if png is not None:
        plot.save(plot.optimize_figure(r), png)
        print(f"wrote {out} and {png}")
    else:
        print(f"wrote {out}")
    return 0


def cmd_params(args) -> int:
    print(f"{'name':<12} {'reference':>12}  meaning")
    for name in REFERENCE:
        print(f"{name:<12} {REFERENCE[name]:>12g}  {DESCRIPTIONS[name]}")
    return 0

def _preset_names() -> str:
    from .._presets import ALIASES, PRESETS

    return ", ".join(PRESETS + tuple(ALIASES) + ("map",))


_MAP_PRESET = dict(doc="2-D stability map: omega in [0.1, 3.0] by F_e in [0, 2] (not a figure of the paper)",
                   vary={"omega": "0.1:3.0:120", "F_e": "0:2:60"}, transient=200, record=64)


def _preset(name: str, kind: str):
    """The library's preset `name`, checked to be of `kind` ("bifurcation" or "orbit")."""
    from .._presets import preset

    try:
        pr = preset(name)
    except ValueError as e:
        raise CLIError(str(e) + ", map") from None
    if pr.kind != kind:
        cmd = "gearjax sweep" if pr.kind == "bifurcation" else "gearjax orbit"
        raise CLIError(f"preset {name!r} is a{'n' if pr.kind == 'orbit' else ''} {pr.kind} preset; "
                       f"run it with `{cmd} --preset {name}`")
    return pr


def parse_design(text: str) -> tuple[str, object]:
    """`FIELD=VALUE` of a `GearDesign` field (SI units) to `(field, value)`."""
    import dataclasses

    from .._design import GearDesign

    if "=" not in text:
        raise CLIError(f"--design expects FIELD=VALUE, got {text!r}")
    name, value = (t.strip() for t in text.split("=", 1))
    fields = {f.name: f for f in dataclasses.fields(GearDesign)}
    if name not in fields:
        raise CLIError(f"unknown design field {name!r} in --design {text!r}; known: {', '.join(fields)}")
    return name, _design_value(name, value)


def _design_value(name: str, value):
    if not isinstance(value, str):
        return tuple(float(v) for v in value) if isinstance(value, list | tuple) else value
    low = value.lower()
    if name in ("multi_harmonic", "dynamic_phi"):
        if low not in ("true", "false", "1", "0", "yes", "no"):
            raise CLIError(f"--design {name}: expected true or false, got {value!r}")
        return low in ("true", "1", "yes")
    if low in ("none", "involute") and name in ("contact_ratio", "shaft_damping", "bearing_damping", "eps",
                                                "speed_rpm", "omega"):
        return None
    try:
        if name in ("z1", "z2", "n_harmonics"):
            return int(value)
        if name in ("bearing_masses", "bearing_positions", "shaft_lengths"):
            return tuple(float(v) for v in value.split(","))
        return float(value)
    except ValueError:
        raise CLIError(f"--design {name}: {value!r} is not a number") from None


def _design_changes(cfg_design, items) -> dict:
    changes = {}
    for k, v in (cfg_design or {}).items():
        changes.update([parse_design(f"{k}={v}")] if isinstance(v, str) else [(k, _design_value(k, v))])
    for item in items or []:
        k, v = parse_design(item)
        changes[k] = v
    return changes


def _make_design(base, changes):
    from .._design import GearDesign, design_replace

    try:
        return design_replace(base if base is not None else GearDesign(), **changes)
    except (ValueError, TypeError) as e:
        raise CLIError(str(e)) from None


def _harmonic_waveform(design, n: int) -> dict:
    """`harmonics`, `harmonic_phases` of the parabolic stiffness's first `n` harmonics (Eq. 23)."""
    from .._design import GearDesign, mesh_stiffness_harmonics

    d = design if design is not None else GearDesign()
    _, amps, phases = mesh_stiffness_harmonics(d.effective_contact_ratio, n)
    return {"harmonics": amps, "harmonic_phases": phases}


def _overrides(pr) -> dict:
    """The fields of a preset's params that its design does not give (an orbit's point)."""
    import numpy as np

    base = pr.design.params().to_dict()
    return {k: v for k, v in pr.params.to_dict().items() if not np.array_equal(np.asarray(v), np.asarray(base[k]))}


def _range_count(name: str, text: str, mode: str) -> int:
    """How many values `parse_values` will make of one --vary, without making them."""
    text = str(text).strip()
    if ":" in text and mode not in ("sobol", "lhs"):
        parts = text.split(":")
        if len(parts) == 3:
            try:
                return max(0, int(parts[2].strip()))
            except ValueError:
                return 0
        return 0
    return len([v for v in text.split(",") if v.strip()])


def parse_values(name: str, text: str, mode: str):
    """The values of one --vary: `lo:hi:n` (a grid), `v1,v2,...`, or `lo:hi` (bounds)."""
    import numpy as np

    text = str(text).strip()
    try:
        if ":" in text:
            parts = [p.strip() for p in text.split(":")]
            if mode in ("sobol", "lhs"):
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
    if mode in ("sobol", "lhs"):
        if len(vals) != 2 or not vals[0] < vals[1]:
            raise CLIError(f"--vary {name}={text}: sampled modes take bounds LOW:HIGH")
        return tuple(vals)
    return np.asarray(vals)


_CONFIG_INTS = {"transient": 0, "record": 1, "samples": 1, "seed": 0, "chunk_size": 1, "ics": 1, "max_transient": 0,
                "extend": 1}


def _is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _check_config(p: Path, cfg: dict) -> None:
    """The type of each key of a config file, named when wrong."""
    where = f"config file {p}"
    for k, v in cfg.items():
        if k in _CONFIG_INTS:
            lo = _CONFIG_INTS[k]
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= lo):
                raise CLIError(f"{where}: {k!r} must be an integer >= {lo}, got {v!r}")
        elif k in ("mode", "output", "preset"):
            if not isinstance(v, str):
                raise CLIError(f"{where}: {k!r} must be a string, got {v!r}")
        elif k == "continuation":
            if not isinstance(v, bool):
                raise CLIError(f"{where}: 'continuation' must be true or false, got {v!r}")
        elif k == "components":
            if not (isinstance(v, str) or (isinstance(v, list) and all(isinstance(c, str | int) for c in v))):
                raise CLIError(f"{where}: 'components' must be a string such as \"X,dX\" or a list, got {v!r}")
        elif k == "vary":
            if not isinstance(v, dict):
                raise CLIError(f"{where}: 'vary' must be a table")
            for n, r in v.items():
                if not (isinstance(r, str) or (isinstance(r, list) and r and all(_is_number(x) for x in r))):
                    raise CLIError(f"{where}: vary.{n} must be a range string such as \"0.1:3:100\" or a list of "
                                   f"numbers, got {r!r}")
        elif k == "set":
            if not isinstance(v, dict):
                raise CLIError(f"{where}: 'set' must be a table")
            for n, x in v.items():
                if not _is_number(x):
                    raise CLIError(f"{where}: set.{n} must be a number, got {x!r}")
    if "mode" in cfg and cfg["mode"] not in ("grid", "paired", "sobol", "lhs"):
        raise CLIError(f"{where}: 'mode' must be grid, paired, sobol or lhs, got {cfg['mode']!r}")


def _read_toml(path) -> dict:
    import tomllib

    p = Path(path)
    if not p.is_file():
        raise CLIError(f"config file {p} does not exist")
    try:
        with open(p, "rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise CLIError(f"config file {p} is not valid TOML: {e}") from None
    except (OSError, UnicodeDecodeError) as e:
        raise CLIError(f"config file {p} cannot be read: {e}") from None


def _load_config(path) -> dict:
    p, cfg = Path(path), _read_toml(path)
    known = {"vary", "set", "design", "transient", "record", "mode", "samples", "seed", "components", "chunk_size",
             "output", "continuation", "ics", "preset", "model", "harmonics", "max_transient", "extend"}
    unknown = sorted(set(cfg) - known)
    if unknown:
        raise CLIError(f"config file {p}: unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
    for k in ("vary", "set", "design"):
        if k in cfg and not isinstance(cfg[k], dict):
            raise CLIError(f"config key {k!r} must be a table")
    _check_config(p, cfg)
    return cfg


def _h5_path(text) -> Path:
    from .._io import _core as _io

    try:
        return _io.check_output_path(text)
    except (ValueError, OSError) as e:
        raise CLIError(f"-o {text}: {e}") from None


def _png_path(text) -> Path:
    png = Path(text)
    if png.suffix != ".png":
        raise CLIError(f"--png {text}: the figure must be a .png file")
    if png.is_dir():
        raise CLIError(f"--png {text}: is a directory")
    if not png.parent.is_dir():
        raise CLIError(f"directory {png.parent} does not exist")
    return png


def _base_params(args, cfg: dict, pr=None):
    """The base point of a run: preset, then `[design]`/`--design` (SI units), then the
    stiffness waveform (`--harmonics`), then `[set]`/`--set` (dimensionless).

    **Returns:** `(params, design, sets)`; `design` is None when no SI input was given.
    """
    from .._model import GearParams

    design = None if pr is None else pr.design
    changes = _design_changes(cfg.get("design"), getattr(args, "design", None))
    if changes:
        design = _make_design(design, changes)
    values = {} if design is None else design.params().to_dict()
    if pr is not None:
        values.update(_overrides(pr))
    harmonics = getattr(args, "harmonics", None) or cfg.get("harmonics")
    if harmonics:
        if isinstance(harmonics, bool) or not isinstance(harmonics, int) or harmonics < 1:
            raise CLIError(f"harmonics must be a positive integer, got {harmonics!r}")
        values.update(_harmonic_waveform(design, int(harmonics)))
    sets = dict(cfg.get("set", {}))
    for item in getattr(args, "set", None) or []:
        k, v = parse_assignment(item)
        sets[k] = v
    for name in sets:
        if name not in PARAM_NAMES:
            raise CLIError(f"unknown parameter {name!r} in set; see `gearjax params`")
    values.update(sets)
    try:
        return GearParams(**values), design, sets
    except ValueError as e:
        raise CLIError(str(e)) from None


def _sweep_request(args) -> dict:
    """Merge preset, config file and flags (flags win) into one checked request."""
    import numpy as np

    from .._design import DESIGN_UNITS, GearDesign, design_sweep

    req = {"vary": {}, "transient": 300, "record": 100, "mode": "grid", "samples": None,
           "seed": 0, "components": None, "chunk_size": 256, "output": "bifurcation.h5",
           "continuation": False, "ics": 1, "labels": {}, "model": None, "max_transient": None, "extend": None}
    cfg = _load_config(args.config) if args.config else {}
    name = args.preset or cfg.get("preset")
    if name is None and not args.vary and "vary" not in cfg:
        name = "reference"
    pr = None
    if name == "map":
        req.update(vary=dict(_MAP_PRESET["vary"]), transient=_MAP_PRESET["transient"], record=_MAP_PRESET["record"])
    elif name is not None:
        pr = _preset(name, "bifurcation")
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
    params, design, _ = _base_params(args, cfg, pr)
    if design is not None:
        req["labels"]["length_mm"] = design.length_scale * 1e3
        req["labels"]["rpm_per_omega"] = float(design.omega_to_rpm(1.0))
    for k, v in cfg.items():
        if k == "vary":
            req[k] = dict(v)
        elif k not in ("preset", "set", "design", "harmonics"):
            req[k] = v
    if args.vary:
        req["vary"] = {}
        for item in args.vary:
            if "=" not in item:
                raise CLIError(f"--vary expects NAME=RANGE, got {item!r}")
            vname, text = (t.strip() for t in item.split("=", 1))
            if vname in req["vary"]:
                raise CLIError(f"--vary {vname} is given twice")
            req["vary"][vname] = text
    for flag, key in (("transient", "transient"), ("record", "record"), ("mode", "mode"), ("samples", "samples"),
                      ("seed", "seed"), ("chunk_size", "chunk_size"), ("output", "output"), ("ics", "ics"),
                      ("model", "model"), ("max_transient", "max_transient"), ("extend", "extend")):
        v = getattr(args, flag, None)
        if v is not None:
            req[key] = v
    if args.continuation:
        req["continuation"] = True
    if args.components:
        req["components"] = [c.strip() for c in args.components.split(",") if c.strip()]
    elif isinstance(req["components"], str):
        req["components"] = [c.strip() for c in req["components"].split(",") if c.strip()]
    for vname in req["vary"]:
        if vname in user_set:
            raise CLIError(f"{vname} is both varied (--vary) and fixed (--set); give one of them")
    if req["mode"] not in ("grid", "paired", "sobol", "lhs"):
        raise CLIError(f"mode must be grid, paired, sobol or lhs, got {req['mode']!r}")
    req["output"] = _h5_path(req["output"])
    # Refuse a grid too large for this machine before making its values.
    counts = [len(t) if not isinstance(t, str) else _range_count(n, t, req["mode"]) for n, t in req["vary"].items()]
    if req["mode"] in ("sobol", "lhs"):
        n_points = int(req["samples"] or 0)
    elif req["mode"] == "paired":
        n_points = max(counts, default=0)
    else:
        n_points = 1
        for c in counts:
            n_points *= c
    from .._sweep._run import check_size

    n_ic = int(req["ics"])
    try:
        check_size(n_points, n_ic=n_ic, n_second=2 if req["continuation"] else n_ic, n_record=int(req["record"]),
                   n_comp=len(req["components"]) if req["components"] else 34, n_varied=len(req["vary"]),
                   chunk_size=int(req["chunk_size"]), path=req["output"], keep_in_memory=False)
    except (ValueError, OSError) as e:
        raise CLIError(_one_line(e)) from None
    if pr is not None and set(req["vary"]) != set(pr.vary):  # another parameter: the preset's marks do not apply
        req["labels"].pop("axis", None)
        req["labels"].pop("marks", None)
    vary = {}
    for vname, t in req["vary"].items():
        if vname in PARAM_NAMES:
            vary[vname] = parse_values(vname, t, req["mode"]) if isinstance(t, str) else np.asarray(t)
            continue
        if vname not in DESIGN_UNITS:
            raise CLIError(f"unknown parameter {vname!r} in --vary; see `gearjax params` (dimensionless) or "
                           f"the design fields {', '.join(DESIGN_UNITS)} (SI units)")
        if req["mode"] != "grid":
            raise CLIError(f"--vary {vname}: a design field is varied on a grid (--mode grid)")
        values = parse_values(vname, t, "grid") if isinstance(t, str) else np.asarray(t, float)
        try:
            path = design_sweep(design if design is not None else GearDesign(), vname, values)
        except ValueError as e:
            raise CLIError(str(e)) from None
        for k in path:
            if k in req["vary"] or k in vary:
                raise CLIError(f"--vary {vname} moves {k}, which is varied too")
        if len(path) > 1 and len(req["vary"]) > 1:
            raise CLIError(f"--vary {vname} moves several model parameters ({', '.join(path)}): "
                           "it can only be varied alone")
        vary.update(path)
        if len(path) > 1:
            req["mode"] = "paired"
        if len(req["vary"]) == 1:
            req["labels"]["axis"] = {"name": vname, "unit": DESIGN_UNITS[vname], "values": values.tolist()}
            req["labels"].pop("marks", None)
    if pr is not None and pr.axis is not None and set(vary) == set(pr.vary) and req["mode"] == "grid":
        (values,) = vary.values()
        req["labels"]["axis"] = {"name": pr.axis[0], "unit": pr.axis[1],
                                 "values": (pr.axis[2] * np.asarray(values, float)).tolist()}
    req["vary"] = vary
    req["params"] = params
    return req


def _initial_conditions(params, n_ic: int, seed: int):
    import numpy as np

    from .._model import default_state

    y0 = np.asarray(default_state(params))
    if n_ic == 1:
        return None
    rng = np.random.default_rng(seed)
    ics = np.repeat(y0[None], n_ic, axis=0)
    ics[1:, 0] += rng.uniform(-2.0, 2.0, n_ic - 1)  # X across the backlash
    ics[1:, 17] += rng.uniform(-1.0, 1.0, n_ic - 1)  # X'
    return ics


# Flags that define a run: --resume takes them from the file instead.
_RUN_FLAGS = (("vary", "--vary"), ("set", "--set"), ("mode", "--mode"), ("samples", "--samples"),
              ("seed", "--seed"), ("transient", "--transient"), ("record", "--record"),
              ("components", "--components"), ("ics", "--ics"), ("continuation", "--continuation"),
              ("chunk_size", "--chunk-size"), ("config", "--config"), ("preset", "--preset"), ("shard", "--shard"),
              ("method", "--method"), ("steps_per_period", "--steps-per-period"), ("max_step", "--max-step"),
              ("float32", "--float32"), ("kernel", "--kernel"), ("overwrite", "--overwrite"),
              ("design", "--design"), ("harmonics", "--harmonics"), ("model", "--model"),
              ("max_transient", "--max-transient"), ("extend", "--extend"))

_SHORT_STATUS = {-1: "not run", 0: "ok", 1: "non-finite", 2: "diverged", 3: "step limit", 4: "solver failed"}


def _status_counts(status) -> str:
    import numpy as np

    values, counts = np.unique(np.asarray(status), return_counts=True)
    return ", ".join(f"{int(c)} {_SHORT_STATUS.get(int(v), f'status {int(v)}')}" for v, c in zip(values, counts))


def cmd_sweep(args) -> int:
    import numpy as np

    from .. import plot
    from .._io import _core as _io
    from .._sweep._run import resume, sweep

    if args.resume:
        given = [flag for dest, flag in _RUN_FLAGS if getattr(args, dest, None) not in (None, False, [])]
        if given:
            raise CLIError(f"--resume takes the run from the file: {', '.join(given)} would change it "
                           "(start a new run with --overwrite instead)")
        out = _h5_path(args.output or "bifurcation.h5")
        png = _png_path(args.png) if args.png else None
        try:
            done, bad = _io.verify_chunks(out)
        except (OSError, _io.NotAGearjaxFile) as e:
            raise CLIError(_one_line(e)) from None
        if bad and not args.quiet:
            print(f"gearjax sweep: note: chunk(s) {', '.join(map(str, bad))} of {out} do not match their "
                  "checksums: they are redone", file=sys.stderr)
        t = time.perf_counter()
        try:
            result = resume(out, progress=None if not args.quiet else False, devices=args.devices,
                            keep_in_memory=False, scheduler=args.scheduler, command_line=args.command_line)
        except (ValueError, TypeError) as e:
            raise CLIError(_one_line(e)) from None
        partial = bool(np.any(np.asarray(result.status) == _io.STATUS_NOT_RUN))
    else:
        req = _sweep_request(args)
        params = req["params"]
        settings = _settings(args, req["model"])
        out = req["output"]
        png = _png_path(args.png) if args.png else None
        shard = _parse_shard(args.shard)
        y0 = _initial_conditions(params, int(req["ics"]), int(req["seed"]))
        t = time.perf_counter()
        try:
            result = sweep(
                params, req["vary"], n_transient=int(req["transient"]), n_record=int(req["record"]),
                mode=req["mode"], n_samples=req["samples"], seed=int(req["seed"]),
                components=req["components"], y0=y0, continuation=bool(req["continuation"]),
                chunk_size=int(req["chunk_size"]), settings=settings, devices=args.devices, path=out,
                overwrite=args.overwrite, keep_in_memory=False, progress=None if not args.quiet else False,
                scheduler=args.scheduler, shard=shard, command_line=args.command_line, labels=req["labels"] or None,
                max_transient=req["max_transient"], extend=req["extend"],
            )  # fmt: skip
        except (ValueError, TypeError) as e:
            raise CLIError(_one_line(e)) from None
        partial = shard is not None
    elapsed = time.perf_counter() - t
    status = np.asarray(result.status)
    n_points = status.shape[0]
    if png is None and not args.no_png and not partial:
        png = out.with_suffix(".png")
    analysis = None
    if getattr(args, "analyse", False) and not partial:
        from .._analysis._core import AnalysisOptions

        analysis = _run_analysis(out, args, AnalysisOptions(), args.quiet)
    if png:
        try:
            data = _io.read_sweep(out, states=False)
            quantities = None
            if not all(q == "lam" or STATE_LABELS.index(q) in data["components"]
                       for q in (data["spec"].get("labels") or {}).get("quantities", ["X"])):
                quantities = [STATE_LABELS[data["components"][0]]]
            fig = plot.sweep_figure(data, quantities=quantities, mm=args.mm, analysis=analysis)
            plot.save(fig, png)
        except OSError as e:
            print(f"gearjax sweep: error: could not write {png} ({e.strerror or e}); {out} is complete",
                  file=sys.stderr)
            return 1
    if not args.quiet:
        per = "" if status.ndim == 1 else f" x {status.shape[1]} {'directions' if status.shape[1] == 2 else 'runs'}"
        extended = ""
        if result.transient is not None:
            tr = np.asarray(result.transient)
            longer = tr > tr[tr >= 0].min(initial=0)
            extended = (f"; {int(longer.sum())} transient(s) extended (up to {int(tr.max())} periods)"
                        if longer.any() else "; no transient needed extending")  # fmt: skip
        print(f"sweep: {n_points} points{per} in {elapsed:.1f} s ({n_points / max(elapsed, 1e-9):.1f} points/s): "
              f"{_status_counts(status)}{extended}")
        print(f"wrote {out}" + (f" and {png}" if png else ""))
    if args.strict and np.any((status != 0) & (status != _io.STATUS_NOT_RUN)):
        return 1
    return 0


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (v > 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return v


def _analysis_options(args):
    from .._analysis._core import AnalysisOptions, ClassifyOptions

    return AnalysisOptions(
        classify=ClassifyOptions(max_period=args.max_period, rtol=args.rtol, lyapunov_tol=args.lyapunov_tol),
        n_lyapunov=args.lyapunov_periods,
    )


def _run_analysis(path, args, options, quiet) -> dict:
    import numpy as np

    from .._analysis._core import motion_label
    from .._sweep._run import analyse

    t = time.perf_counter()
    try:
        res = analyse(path, options=options, devices=args.devices, redo=getattr(args, "redo", False),
                      chunk_size=getattr(args, "batch_size", None), progress=None if not quiet else False)
    except (ValueError, TypeError) as e:
        raise CLIError(str(e)) from None
    if not quiet:
        labels = [motion_label(m, n) for m, n in zip(res["motion"].ravel(), res["motion_period"].ravel())]
        counts = dict(zip(*np.unique(labels, return_counts=True)))
        def key(k):
            return (not k.startswith("period-"), int(k[7:]) if k.startswith("period-") else 0, k)

        order = sorted(counts, key=key)
        print(f"analyse: {len(labels)} points in {time.perf_counter() - t:.1f} s: "
              + ", ".join(f"{counts[k]} {k}" for k in order))
    return res


def cmd_analyse(args) -> int:
    from .. import plot
    from .._io import _core as _io

    path = Path(args.file)
    try:
        with _io.open_gearjax(path, kind="sweep"):
            pass
    except (FileNotFoundError, _io.NotAGearjaxFile) as e:
        raise CLIError(str(e)) from None
    _run_analysis(path, args, _analysis_options(args), args.quiet)
    png = None if args.no_png else (args.png or str(path.with_suffix(".png")))
    if png:
        plot.save(plot.sweep_figure(_io.read_sweep(path, components=[0, 17], states=False),
                                    analysis=_io.read_analysis(path)), png)  # fmt: skip
        if not args.quiet:
            print(f"wrote {path} and {png}")
    return 0


def cmd_ranges(args) -> int:
    import json

    from .._io import _core as _io
    from .._sweep._run import ranges

    path = Path(args.file)
    try:
        table = ranges(path, motion_class=args.motion_class, tol=args.tol, refine=not args.no_refine)
    except (FileNotFoundError, _io.NotAGearjaxFile, ValueError) as e:
        raise CLIError(str(e)) from None
    name = table["name"]
    print(f"{path}: {name} from {table['values'][0]:g} to {table['values'][-1]:g}, {len(table['values'])} points")
    print(f"ranges of {args.motion_class}" + (" (stable orbit)" if args.motion_class.startswith("period-") else "")
          + ":")
    if not table["ranges"]:
        print("  none")
    for r in table["ranges"]:
        def end(e, v):
            return "sweep end" if e is None else f"{e['kind']}" + (f" (|mu| = 1, mu = {e['multiplier']})"
                                                                   if e["kind"] in _CROSSINGS else "")

        print(f"  {name} in ({r['lo']:.7g}, {r['hi']:.7g})  [{r['n_points']} points; "
              f"low end: {end(r['lo_end'], r['lo'])}; high end: {end(r['hi_end'], r['hi'])}]")
    print("transitions:")
    for t in table["transitions"]:
        print(f"  {name} = {t['value']:.7g} +- {t['resolution']:.1g}: {t['left']} -> {t['right']} ({t['kind']})")
    if args.json:
        text = json.dumps(table, indent=2)
        if args.json == "-":
            print(text)
        else:
            Path(args.json).write_text(text)
    return 0


_CROSSINGS = ("fold", "period-doubling", "Neimark-Sacker")


def _parse_shard(text):
    if text is None:
        return None
    try:
        i, n = (int(v) for v in text.split("/"))
    except ValueError:
        raise CLIError(f"--shard expects I/N (such as 0/4), got {text!r}") from None
    if not (n >= 1 and 0 <= i < n):
        raise CLIError(f"--shard {text}: need 0 <= I < N")
    return i, n


def cmd_merge(args) -> int:
    import numpy as np

    from .._io import _core as _io
    from .._sweep._run import merge

    out = _h5_path(args.output)
    try:
        result = merge(args.files, out, overwrite=args.overwrite, command_line=args.command_line)
    except (OSError, _io.NotAGearjaxFile, ValueError) as e:
        raise CLIError(_one_line(e)) from None
    st = np.asarray(result.status).reshape(len(result.status), -1)
    missing = int(np.sum(np.any(st == _io.STATUS_NOT_RUN, axis=1)))
    print(f"merged {len(args.files)} files into {out}" + (f"; {missing} points not run" if missing else ""))
    return 0


def cmd_plot(args) -> int:
    from .. import plot
    from .._io import _core as _io

    try:
        kind = _io.file_kind(args.file)
    except (OSError, _io.NotAGearjaxFile) as e:
        raise CLIError(_one_line(e)) from None
    out = _png_path(args.output) if args.output else Path(args.file).with_suffix(".png")
    quantities = [q.strip() for q in (args.quantity or args.component or "").split(",") if q.strip()] or None
    for q in quantities or ():
        if q != "lam" and q not in STATE_LABELS:
            raise CLIError(f"unknown quantity {q!r}; known: lam, {', '.join(STATE_LABELS)}")
    if kind == "sweep":
        data = _io.read_sweep(args.file, states=False)
        data["label"] = args.label or Path(args.file).stem
        overlay = []
        for other in args.overlay or []:
            try:
                o = _io.read_sweep(other, states=False)
            except (OSError, _io.NotAGearjaxFile) as e:
                raise CLIError(_one_line(e)) from None
            o["label"] = Path(other).stem
            overlay.append(o)
        analysis = _io.read_analysis(args.file)
        if analysis is not None and not analysis["done"].all():
            analysis = None  # a partial analysis: plot the samples alone
        try:
            fig = plot.sweep_figure(data, quantities=quantities, overlay=overlay, mm=args.mm, analysis=analysis)
        except ValueError as e:
            raise CLIError(str(e)) from None
    elif kind == "boundary":
        over = _read_analysed_map(args.over) if args.over else None
        try:
            fig = plot.boundary_figure(_load_boundary(args.file), over=over)
        except ValueError as e:
            raise CLIError(str(e)) from None
    elif kind == "optimize":
        from .._search._optimize import OptimizeResult

        fig = plot.optimize_figure(OptimizeResult.load(args.file))
    else:
        data = _io.read_orbit(args.file)
        comp = STATE_LABELS.index(quantities[0]) if quantities else 0
        if comp >= 17 or (quantities and quantities[0] == "lam"):
            raise CLIError("orbit plots take a displacement component (the velocity is drawn against it)")
        fig = plot.orbit_figure(data["ts"], data["ys"], data["poincare"], omega=float(data["params"].omega),
                                component=comp, shown_periods=args.shown_periods)
    plot.save(fig, out)
    print(f"wrote {out}")
    return 0


def cmd_info(args) -> int:
    import json

    import numpy as np

    from .._io import _core as _io

    try:
        s = _io.summary(args.file)
    except (OSError, _io.NotAGearjaxFile) as e:
        raise CLIError(_one_line(e)) from None
    a, kind = s["attrs"], s["kind"]

    def attr(key, default="?"):
        return a.get(key, default)

    print(f"{args.file}: gearjax {kind} (format {attr('format_version')})")
    print(f"  created {attr('created')} by gearjax {attr('version_gearjax')}, jax {attr('version_jax')}, "
          f"diffrax {attr('version_diffrax')}, numpy {attr('version_numpy')}"
          + (f", commit {a['git_commit'][:10]}" if a.get("git_commit") else ""))
    print(f"  command: {attr('command_line')}")
    changed = []
    for k, ref in REFERENCE.items():
        key = f"param_{k}"
        if key in a and not np.isclose(float(a[key]), ref, rtol=1e-12, atol=0):
            changed.append(f"{k}={float(a[key]):g}")
    print("  fixed parameters: reference" + (" except " + ", ".join(changed) if changed else ""))
    n_min = a.get("solver_min_steps_per_period", a.get("solver_steps_per_period", "?"))
    print(f"  solver: {attr('solver_method')}, >= {n_min} steps/period, "
          f"max step {attr('solver_max_step')}, {attr('solver_dtype')}; model {attr('solver_model', 'full')}")
    if kind == "sweep":
        print(f"  {attr('n_points')} points, mode {json.loads(attr('mode', 'null'))}, "
              f"grid {json.loads(attr('grid_shape', 'null'))}, {json.loads(attr('n_transient', 'null'))} transient "
              f"+ {json.loads(attr('n_record', 'null'))} recorded periods")
        for n, (lo, hi) in s["ranges"].items():
            print(f"  varied {n} ({DESCRIPTIONS.get(n, '')}): {lo:g} .. {hi:g}")
        dims = ", ".join(d for d in ("point", attr("second_axis", ""), "sample", "state") if d)
        print(f"  poincare {s['poincare_shape']} ({dims}); components {', '.join(s['state_names'])}")
        w = s["writer"]
        more = ""
        if w is not None:
            more = f" (being written now by pid {w.get('pid')} on {w.get('host')}, since {w.get('started')})"
        elif s["chunks_done"] < s["n_chunks"]:
            more = " (finish it with --resume)"
        print(f"  chunks done: {s['chunks_done']} of {s['n_chunks']}{more}")
        if s["bad_chunks"]:
            print(f"  damaged: chunk(s) {', '.join(map(str, s['bad_chunks']))} do not match their checksums "
                  "(--resume redoes them)")
        print("  status: " + ", ".join(f"{c} {_SHORT_STATUS.get(k, f'status {k}')}"
                                       for k, c in s["status_counts"].items()))
    elif kind == "boundary":
        print(f"  boundary in ({', '.join(json.loads(attr('names', '[]')))}), period {attr('period')}: "
              f"{s['datasets'].get('points', ('?',))[0]} points, stopped: {attr('stop')}; "
              f"{attr('evaluations')} orbit solves, {attr('integrations')} period integrations")
    elif kind == "optimize":
        print(f"  optimisation of {attr('objective')} over {', '.join(json.loads(attr('names', '[]')))} "
              f"({attr('space')}): {s['datasets'].get('x', ('?',))[0]} starts, {attr('steps')} steps, "
              f"margin >= {attr('min_margin')}")
    else:
        print(f"  omega {float(attr('param_omega', float('nan'))):g}: {s['n_samples']} samples, "
              f"{s['n_periods']} periods after {attr('n_transient')} transient; "
              f"status {_SHORT_STATUS.get(int(attr('status', -1)), '?')}")
    return 0


def _add_physics_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("the gear pair and its operating point")
    g.add_argument("--design", action="append", metavar="FIELD=VALUE",
                   help="a GearDesign field in SI units (repeatable): torque=5.4 (N m), speed_rpm=1500 (input "
                        "shaft), bearing_stiffness=4e9 (N/m), te_amplitude=3e-5 (m), xi=0.12, ...; the "
                        "dimensionless parameters follow from the design")
    g.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="a dimensionless parameter (repeatable; applied after --design)")
    g.add_argument("--harmonics", type=_positive_int, metavar="N",
                   help="mesh stiffness waveform: the first N harmonics of the parabolic stiffness (paper Eq. 23; "
                        "8 is the paper's series; default: the single cosine of MODEL.md)")
    g.add_argument("--model", choices=("full", "bending-torsion", "torsional"),
                   help="the 18-DOF model (full, default) or a reduction the paper compares with")
    g.add_argument("--mm", action="store_true", help="plot displacements in mm")


def cmd_presets(args) -> int:
    from .._presets import PRESETS, preset

    for name in PRESETS:
        pr = preset(name)
        print(f"{name:<7} {pr.kind:<12} {pr.doc}")
        for r in pr.stated if args.verbose else ():
            where = f"{r.lo:g}" if r.lo == r.hi else f"({r.lo:g}, {r.hi:g})"
            print(f"{'':20} {pr.varied} {where}: {r.motion:<8} {r.text}")
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (the usage is one `--help` away)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="gearjax",
        description=(
            "Nonlinear dynamics of a spur-gear pair: the 18-DOF bending-torsion-swing model "
            "of Jin et al. (2022). Parameters are the dimensionless names of MODEL.md "
            "(`gearjax params` lists them)."
        ),
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser(
        "orbit",
        help="integrate one parameter point; write HDF5 and a PNG of its orbit",
        description=(
            "Integrate one parameter point (the reference point unless --set or --from-sweep "
            "says otherwise), discard a transient, and write the time history to HDF5 and a PNG "
            "with the phase portrait, Poincaré map, time history and spectrum."
        ),
    )
    p.add_argument("--preset", help="an orbit figure of the paper: fig10 ... fig13, fig16 ... fig20, fig22 ... "
                   "fig25, fig28 ... fig30, fig32 ... fig34, fig36 ... fig39")
    _add_physics_args(p)
    p.add_argument("--from-sweep", metavar="FILE", help="take the parameters of a point of a sweep file")
    p.add_argument("--point", type=_nonnegative_int, default=0, help="the point index in --from-sweep (default 0)")
    p.add_argument("--transient", type=_nonnegative_int, help="mesh periods discarded (default 300)")
    p.add_argument("--periods", type=_positive_int, help="mesh periods recorded (default 100)")
    p.add_argument("--shown-periods", type=_positive_int,
                   help="mesh periods drawn in the time history (default 6, as the paper's figures)")
    p.add_argument("--floquet", action="store_true",
                   help="for a periodic orbit, find it by Newton shooting and put its largest Floquet multiplier "
                        "in the title (a minute on a CPU)")
    p.add_argument("--samples-per-period", type=_positive_int, default=64, help="samples per period (default 64)")
    p.add_argument("-o", "--output", default="orbit.h5", help="HDF5 output (default orbit.h5)")
    p.add_argument("--png", help="PNG output (default: the HDF5 name with .png)")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing")
    _add_solver_args(p)
    p.set_defaults(func=cmd_orbit)

    p = sub.add_parser(
        "sweep",
        help="a parameter sweep (bifurcation diagram or stability map) streamed to HDF5",
        description=(
            "Integrate many parameter points at once and record their Poincaré sections, chunk by "
            "chunk, to HDF5 (and a PNG). With no --vary, --config or --preset it runs the reference "
            "bifurcation diagram (paper Fig. 9: omega in [0.1, 3.0], 2000 points, 300 + 100 periods). "
            "Presets (the paper's bifurcation diagrams, in its SI units): fig9 (alias reference), fig14, fig15, "
            "fig21, fig26, fig27, fig31, fig35, fig40, and map (a 2-D stability map); `gearjax presets` lists "
            "them with the values the paper states. --vary takes a dimensionless parameter (`gearjax params`) "
            "or a GearDesign field in SI units (torque, speed_rpm, te_amplitude, bearing_stiffness, ...)."
        ),
    )
    p.add_argument("--vary", action="append", metavar="NAME=RANGE",
                   help="a varied parameter: LOW:HIGH:COUNT (grid), V1,V2,... (list) or LOW:HIGH (sampled "
                        "modes); give two for a 2-D map. NAME is a dimensionless parameter or a design field in "
                        "SI units (torque=5:40:200), each point converted through GearDesign")
    _add_physics_args(p)
    p.add_argument("--mode", choices=("grid", "paired", "sobol", "lhs"),
                   help="grid: all combinations (default); paired: lists of equal length; sobol/lhs: samples")
    p.add_argument("--samples", type=_positive_int, help="number of samples for --mode sobol/lhs")
    p.add_argument("--seed", type=_nonnegative_int, help="seed of the sampler and of extra initial conditions")
    p.add_argument("--transient", type=_nonnegative_int, help="mesh periods discarded (default 300)")
    p.add_argument("--record", type=_positive_int, help="mesh periods recorded (default 100)")
    p.add_argument("--max-transient", type=_nonnegative_int, metavar="N",
                   help="extend the transient of points still settling (no period yet, differences shrinking), "
                        "chunk by chunk, --extend periods at a time, until they settle or their transient would "
                        "pass N mesh periods; the periods each point ran go to the dataset `transient`")
    p.add_argument("--extend", type=_positive_int, metavar="N",
                   help="mesh periods added per extension with --max-transient (default: --transient)")
    p.add_argument("--components", help="record only these state entries, e.g. X,dX (default all 34)")
    p.add_argument("--ics", type=_positive_int, help="initial conditions per point (default 1)")
    p.add_argument("--continuation", action="store_true",
                   help="sweep upward and downward, each point starting from its neighbour")
    p.add_argument("--chunk-size", type=_positive_int, help="points per compiled chunk (default 256)")
    p.add_argument("--devices", type=_positive_int, help="devices to split each chunk over (default all)")
    p.add_argument("--config", metavar="FILE", help="a TOML file with the same keys (flags override it)")
    p.add_argument("--preset", help="a bifurcation diagram of the paper (fig9, fig14, fig15, fig21, fig26, fig27, "
                   "fig31, fig35, fig40; reference = fig9) or map")
    p.add_argument("-o", "--output", help="HDF5 output (default bifurcation.h5)")
    p.add_argument("--png", help="PNG output (default: the HDF5 name with .png)")
    p.add_argument("--no-png", action="store_true", help="do not plot")
    p.add_argument("--resume", action="store_true",
                   help="finish an interrupted sweep file (-o): its settings come from the file")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    p.add_argument("--strict", action="store_true", help="exit with status 1 when any point failed")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the chunks on Dask distributed workers (e.g. tcp://host:8786)")
    p.add_argument("--shard", metavar="I/N", help="run only shard I of N (join the files with `gearjax merge`)")
    p.add_argument("--analyse", action="store_true",
                   help="also classify every point (motion, period, Lyapunov exponent, Floquet multiplier), "
                        "as `gearjax analyse` does")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no summary")
    _add_solver_args(p)
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("merge", help="join the shard files of one sweep",
                       description="Join the files of a sweep run as shards (`gearjax sweep --shard I/N`) "
                                   "into one file, equal to a single run's.")
    p.add_argument("files", nargs="+", help="the shard files")
    p.add_argument("-o", "--output", required=True, help="the merged HDF5 file")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    p.set_defaults(func=cmd_merge)

    p = sub.add_parser("plot", help="plot a sweep or orbit file",
                       description="Plot a gearjax file: a 1-D sweep as a bifurcation diagram, a 2-D sweep as a "
                                   "map of the number of distinct Poincaré points, an orbit as phase portrait, "
                                   "Poincaré map, time history and spectrum.")
    p.add_argument("file", help="a gearjax HDF5 file")
    p.add_argument("-o", "--output", help="PNG output (default: the file name with .png)")
    p.add_argument("--component", help="state component to plot (default X; same as --quantity)")
    p.add_argument("--quantity", metavar="Q[,Q...]",
                   help="vertical quantities of a bifurcation diagram, one panel each: state names (X, Xb1, Yb1, "
                        "...) or lam, the mesh deflection along the line of action (default X)")
    p.add_argument("--overlay", action="append", metavar="FILE",
                   help="another sweep over the same parameter, drawn in the same axes (repeatable)")
    p.add_argument("--label", help="legend label of FILE when overlaying (default its name)")
    p.add_argument("--mm", action="store_true", help="displacements in mm (when the file knows its length scale)")
    p.add_argument("--shown-periods", type=_positive_int, help="orbit: periods drawn in the time history")
    p.add_argument("--over", metavar="SWEEP",
                   help="boundary: draw it over the class map of this analysed 2-D sweep file")
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser("info", help="what a gearjax file holds",
                       description="Print what a gearjax HDF5 file holds: provenance, parameters, solver, "
                                   "varied ranges, progress and per-point status.")
    p.add_argument("file", help="a gearjax HDF5 file")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("presets", help="list the paper's studies (gearjax sweep/orbit --preset NAME)")
    p.add_argument("-v", "--verbose", action="store_true", help="also list the regimes the paper states")
    p.set_defaults(func=cmd_presets)

    p = sub.add_parser(
        "analyse", help="classify every point of a sweep file: motion, period, Lyapunov exponent, Floquet multiplier",
        description=(
            "Add to a finished sweep file each point's motion class (period-n, quasi-periodic, chaotic, not "
            "settled, diverged, failed), its period, its largest Lyapunov exponent and the largest Floquet "
            "multiplier of its periodic orbit (datasets motion, motion_period, lyapunov, max_multiplier; "
            "docs/analysis.md gives the rule). Resumable: an interrupted analysis continues where it stopped."
        ),
    )  # fmt: skip
    p.add_argument("file", help="a sweep file (gearjax sweep -o FILE)")
    p.add_argument("--lyapunov-periods", type=_positive_int, default=100,
                   help="mesh periods of tangent integration for points without a periodic orbit (default 100)")
    p.add_argument("--max-period", type=_positive_int, default=32, help="longest period looked for (default 32)")
    p.add_argument("--rtol", type=_positive_float, default=1e-6,
                   help="samples repeat within RTOL of the attractor's size (default 1e-6)")
    p.add_argument("--lyapunov-tol", type=_positive_float, default=2e-3,
                   help="|lambda_1| below this counts as zero: quasi-periodic (default 2e-3)")
    p.add_argument("--batch-size", type=_positive_int,
                   help="points analysed together in one compiled batch (default 256)")
    p.add_argument("--devices", type=_positive_int, help="devices to split each batch over (default all)")
    p.add_argument("--redo", action="store_true", help="replace an analysis made with other options")
    p.add_argument("--png", help="PNG output (default: the file name with .png)")
    p.add_argument("--no-png", action="store_true", help="do not plot")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no summary")
    p.set_defaults(func=cmd_analyse)

    p = sub.add_parser(
        "ranges", help="stable parameter ranges and located bifurcations of an analysed 1-D sweep",
        description=(
            "Print the intervals of a 1-D sweep where the motion is of one class (default: stable period-1 "
            "motion), like the paper's 'reasonable parameter ranges', and every change of motion along the "
            "sweep. Where a periodic orbit loses stability, the point is refined by multisection on "
            "max|multiplier| = 1, continuing the orbit from the neighbouring grid point, and the "
            "bifurcation is named (fold, period-doubling, Neimark-Sacker)."
        ),
    )  # fmt: skip
    p.add_argument("file", help="an analysed 1-D sweep file (gearjax analyse FILE)")
    p.add_argument("--class", dest="motion_class", default="period-1",
                   help="the motion class of the ranges: period-N, quasi-periodic, chaotic, ... (default period-1)")
    p.add_argument("--tol", type=_positive_float, default=1e-6, help="refinement tolerance in the parameter")
    p.add_argument("--no-refine", action="store_true", help="grid resolution only (no refinement)")
    p.add_argument("--json", metavar="FILE", help="also write the ranges and transitions as JSON ('-': stdout)")
    p.set_defaults(func=cmd_ranges)

    p = sub.add_parser("stable-range", help="the stable interval of one parameter around a point, by gradient",
                       description="The largest interval of one parameter around the given point on which its "
                                   "periodic orbit stays stable: the orbit is continued from the point and each end "
                                   "located by Newton iteration on the stability margin (1 - max |Floquet "
                                   "multiplier|), with the bifurcation type at each end.")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help="a fixed parameter (repeatable)")
    p.add_argument("--vary", required=True, metavar="NAME", help="the parameter varied, e.g. omega")
    p.add_argument("--around", required=True, type=float, help="its value at the starting point")
    p.add_argument("--bounds", required=True, metavar="LOW:HIGH", help="the interval searched")
    p.add_argument("--period", type=_positive_int, default=1, help="the orbit's period in mesh periods (default 1)")
    p.add_argument("--tol", type=float, default=1e-6, help="resolution of each end (default 1e-6)")
    _add_solver_args(p)
    p.set_defaults(func=cmd_stable_range)

    p = sub.add_parser("boundary", help="trace the edge of a stable region in a plane of two parameters",
                       description="Follow the curve where the periodic orbit's stability margin (1 - max |Floquet "
                                   "multiplier|) is zero through a plane of two parameters, by pseudo-arclength "
                                   "continuation with autodiff derivatives, starting from the nearer end of the "
                                   "first parameter's stable range around the --set point. Writes the polyline "
                                   "to HDF5 and a PNG, over the class map of an analysed 2-D sweep with --over.")
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="a parameter of the starting point, a stable orbit (repeatable)")
    p.add_argument("--bounds", action="append", metavar="NAME=LOW:HIGH",
                   help="one of the two parameters and its range (give it twice)")
    p.add_argument("--period", type=_positive_int, default=1, help="the orbit's period in mesh periods (default 1)")
    p.add_argument("--max-points", type=_positive_int, default=200, help="most points traced (default 200)")
    p.add_argument("--step", type=_positive_float,
                   help="first arclength step, in units of the box's sides (default 1/40 of its diagonal)")
    p.add_argument("--over", metavar="SWEEP", help="an analysed 2-D grid sweep of the same two parameters: the "
                                                   "figure draws the boundary over its class map")
    _add_result_outputs(p, "HDF5 output (default boundary.h5)")
    p.set_defaults(output="boundary.h5")
    _add_solver_args(p)
    p.set_defaults(func=cmd_boundary)

    p = sub.add_parser("optimize", help="search for a stable, quiet design by gradient (config in TOML)",
                       description="Minimise a vibration measure of the settled periodic orbit (mesh-force RMS, "
                                   "transmission-error RMS or the separated fraction) over chosen parameters "
                                   "within bounds, subject to a stability margin, by projected Adam from many "
                                   "starts at once; the best designs are verified with the exact backlash. "
                                   "The parameters may be dimensionless (xi, Kbxy, K1, ...) or GearDesign fields "
                                   "in SI units (bearing_stiffness in N/m, torque in N m, ...). Writes HDF5 and a "
                                   "PNG (objective history, before/after orbits). docs/optimization.md has an "
                                   "example config.")
    p.add_argument("--config", required=True, metavar="FILE.toml",
                   help="the search: preset, design, set, vary (name = [low, high]), objective, min_margin, starts, "
                        "steps, learning_rate, penalty, period, seed, verify, output, png, steps_per_period, "
                        "max_step")
    p.add_argument("--design", action="append", metavar="FIELD=VALUE", help="an SI design input (repeatable)")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help="a dimensionless parameter (repeatable)")
    p.add_argument("--starts", type=_positive_int, help="starting points (overrides the config)")
    p.add_argument("--steps", type=_nonnegative_int, help="iterations (overrides the config)")
    _add_result_outputs(p, "HDF5 output (default the config's output, else optimize.h5)")
    _add_solver_args(p)
    p.set_defaults(func=cmd_optimize)

    p = sub.add_parser("params", help="list the model's parameters with reference values")
    p.set_defaults(func=cmd_params)
    return parser


def _join_negative_values(argv: list[str]) -> list[str]:
    """`--shard -1/4` as `--shard=-1/4`, so that the value is checked (argparse would
    take `-1/4` for an option and say only "expected one argument")."""
    out, i = [], 0
    while i < len(argv):
        if argv[i] == "--shard" and i + 1 < len(argv) and argv[i + 1].startswith("-") and argv[i + 1][1:2].isdigit():
            out.append(f"--shard={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def _one_line(e: BaseException) -> str:
    """An error as one line, without Python's `[Errno N]` prefix."""
    if isinstance(e, OSError) and e.strerror:
        return e.strerror + (f": {e.filename}" if e.filename else "")
    return str(e).splitlines()[0] if str(e) else type(e).__name__


def main(argv: list[str] | None = None) -> int:
    import shlex

    from .._io import _core as _io

    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(_join_negative_values(argv))
    args.command_line = "gearjax " + shlex.join(argv)
    try:
        return args.func(args)
    except CLIError as e:
        print(f"gearjax {args.command}: error: {e}", file=sys.stderr)
        return 2
    except _io.WriteFailed as e:
        print(f"gearjax {args.command}: error: {e}", file=sys.stderr)
        return 1
    except (OSError, ValueError, _io.WriterRunning) as e:
        print(f"gearjax {args.command}: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        out = getattr(args, "output", None) or "bifurcation.h5"
        tail = ""
        if args.command == "sweep":
            tail = f": the chunks committed to {out} are safe; `gearjax sweep --resume -o {out}` finishes the run"
        print(f"gearjax {args.command}: interrupted{tail}", file=sys.stderr)
        return 130

