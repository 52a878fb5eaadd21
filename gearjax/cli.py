"""The `gearjax` command line: a thin shell over the library."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ._model import DESCRIPTIONS, PARAM_NAMES, REFERENCE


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
    from ._model import GearParams

    values = dict(base or {})
    for s in sets or []:
        k, v = parse_assignment(s)
        values[k] = v
    try:
        return GearParams(**values)
    except ValueError as e:
        raise CLIError(str(e)) from None


def _settings(args):
    from ._solve import SolverSettings

    kw = {}
    if getattr(args, "method", None):
        kw["method"] = args.method
    if getattr(args, "steps_per_period", None):
        kw["steps_per_period"] = args.steps_per_period
    if getattr(args, "max_step", None):
        kw["max_step"] = args.max_step
    if getattr(args, "float32", False):
        kw["dtype"] = "float32"
    if getattr(args, "kernel", None):
        kw["kernel"] = args.kernel
    try:
        return SolverSettings(**kw)
    except ValueError as e:
        raise CLIError(str(e)) from None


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


def cmd_orbit(args) -> int:
    import numpy as np

    from . import _io, plot
    from ._solve import STATUS_NAMES, simulate

    base = {}
    if args.from_sweep:
        base = _point_from_sweep(args.from_sweep, args.point)
    params = _params_from_sets(args.set, base)
    settings = _settings(args)
    out = Path(args.output)
    png = Path(args.png) if args.png else out.with_suffix(".png")
    t = time.perf_counter()
    if args.transient:
        warm = simulate(params, n_periods=args.transient, samples_per_period=1, settings=settings)
        y0 = np.asarray(warm.ys[-1])
    else:
        y0 = None
    orbit = simulate(
        params, n_periods=args.periods, y0=y0, samples_per_period=args.samples_per_period, settings=settings
    )
    orbit.ys.block_until_ready()
    elapsed = time.perf_counter() - t
    _io.write_orbit(out, orbit, n_transient=args.transient)
    title = f"ω = {float(params.omega):g}, last {args.periods} of {args.transient + args.periods} periods"
    fig = plot.orbit_figure(orbit.ts, orbit.ys, orbit.poincare, omega=float(params.omega), title=title)
    plot.save(fig, png)
    status = int(orbit.status)
    if not args.quiet:
        print(f"orbit: {args.transient + args.periods} periods in {elapsed:.1f} s, status {STATUS_NAMES[status]}")
        print(f"wrote {out} and {png}")
    return 0 if status == 0 else 1


def _point_from_sweep(path, index):
    from . import _io

    try:
        return _io.sweep_point_params(path, index)
    except (FileNotFoundError, _io.NotAGearjaxFile, IndexError, KeyError) as e:
        raise CLIError(str(e)) from None


def cmd_stable_range(args) -> int:
    from ._optimize import stable_range

    try:
        lo, hi = (float(v) for v in args.bounds.split(":"))
    except ValueError:
        raise CLIError(f"--bounds expects LOW:HIGH, got {args.bounds!r}") from None
    from ._model import SCALAR_NAMES

    if args.vary not in SCALAR_NAMES or args.vary == "dynamic_phi":
        raise CLIError(f"--vary {args.vary}: not a continuous scalar parameter; see `gearjax params`")
    params = _params_from_sets((args.set or []) + [f"{args.vary}={args.around}"])
    t0 = time.perf_counter()
    r = stable_range(params, args.vary, bounds=(lo, hi), period=args.period, settings=_settings(args), tol=args.tol)
    print(r.describe())
    print(f"  {args.vary}: low end {r.lo:.7f} ({r.lo_kind}), high end {r.hi:.7f} ({r.hi_kind}); "
          f"{r.evaluations} orbit solves, {r.integrations} period integrations, {time.perf_counter() - t0:.1f} s")
    return 0


def cmd_params(args) -> int:
    print(f"{'name':<12} {'reference':>12}  meaning")
    for name in REFERENCE:
        print(f"{name:<12} {REFERENCE[name]:>12g}  {DESCRIPTIONS[name]}")
    return 0

PRESETS: dict[str, dict] = {
    "reference": dict(
        doc="paper Fig. 9: omega in [0.1, 3.0], reference parameters (Tc = 8.1 N m)",
        vary={"omega": "0.1:3.0:2000"}, set={}, transient=300, record=100,
    ),
    "fig14": dict(
        doc="paper Fig. 14: omega in [0.1, 3.0] at Tc = 27 N m",
        vary={"omega": "0.1:3.0:2000"}, set={"F_M": 0.0445263}, transient=300, record=100,
    ),
    "stiffness": dict(
        doc="paper Fig. 15: K1 in [0, 0.45]",
        vary={"K1": "0:0.45:1000"}, set={}, transient=300, record=100,
    ),
    "damping": dict(
        doc="paper Fig. 27: xi in [0, 0.2] at Tc = 40 N m",
        vary={"xi": "0:0.2:1000"}, set={"F_M": 0.0659649}, transient=300, record=100,
    ),
    "error": dict(
        doc="paper Fig. 35: F_e in [-4, 4] (e in [-0.2, 0.2] mm) at Tc = 5.4 N m",
        vary={"F_e": "-4:4:1000"}, set={"F_M": 0.00890527}, transient=300, record=100,
    ),
    "map": dict(
        doc="2-D stability map: omega in [0.1, 3.0] by F_e in [0, 2]",
        vary={"omega": "0.1:3.0:120", "F_e": "0:2:60"}, set={}, transient=200, record=64,
    ),
}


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


def _load_config(path) -> dict:
    import tomllib

    p = Path(path)
    if not p.exists():
        raise CLIError(f"config file {p} does not exist")
    try:
        with open(p, "rb") as f:
            cfg = tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise CLIError(f"config file {p} is not valid TOML: {e}") from None
    known = {"vary", "set", "transient", "record", "mode", "samples", "seed", "components", "chunk_size",
             "output", "continuation", "ics", "preset"}
    unknown = sorted(set(cfg) - known)
    if unknown:
        raise CLIError(f"config file {p}: unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
    return cfg


def _sweep_request(args) -> dict:
    """Merge preset, config file and flags (flags win) into one checked request."""
    req = {"vary": {}, "set": {}, "transient": 300, "record": 100, "mode": "grid", "samples": None,
           "seed": 0, "components": None, "chunk_size": 256, "output": "bifurcation.h5",
           "continuation": False, "ics": 1}
    cfg = _load_config(args.config) if args.config else {}
    preset = args.preset or cfg.get("preset")
    if preset is None and not args.vary and "vary" not in cfg:
        preset = "reference"
    if preset is not None:
        if preset not in PRESETS:
            raise CLIError(f"unknown preset {preset!r}; presets: {', '.join(PRESETS)}")
        pr = PRESETS[preset]
        req.update(vary=dict(pr["vary"]), set=dict(pr["set"]), transient=pr["transient"], record=pr["record"])
    for k, v in cfg.items():
        if k in ("vary", "set"):
            if not isinstance(v, dict):
                raise CLIError(f"config key {k!r} must be a table")
            req[k] = dict(v) if k == "vary" else {**req[k], **v}
        elif k != "preset":
            req[k] = v
    if args.vary:
        req["vary"] = {}
        for item in args.vary:
            if "=" not in item:
                raise CLIError(f"--vary expects NAME=RANGE, got {item!r}")
            name, text = (t.strip() for t in item.split("=", 1))
            req["vary"][name] = text
    for s in args.set or []:
        k, v = parse_assignment(s)
        req["set"][k] = v
    for flag, key in (("transient", "transient"), ("record", "record"), ("mode", "mode"), ("samples", "samples"),
                      ("seed", "seed"), ("chunk_size", "chunk_size"), ("output", "output"), ("ics", "ics")):
        v = getattr(args, flag)
        if v is not None:
            req[key] = v
    if args.continuation:
        req["continuation"] = True
    if args.components:
        req["components"] = [c.strip() for c in args.components.split(",") if c.strip()]
    for name in req["vary"]:
        if name not in PARAM_NAMES:
            raise CLIError(f"unknown parameter {name!r} in --vary; see `gearjax params`")
    for name in req["set"]:
        if name not in PARAM_NAMES:
            raise CLIError(f"unknown parameter {name!r} in set; see `gearjax params`")
    req["vary"] = {n: parse_values(n, t, req["mode"]) if isinstance(t, str) else t for n, t in req["vary"].items()}
    return req


def _initial_conditions(params, n_ic: int, seed: int):
    import numpy as np

    from ._model import default_state

    y0 = np.asarray(default_state(params))
    if n_ic == 1:
        return None
    rng = np.random.default_rng(seed)
    ics = np.repeat(y0[None], n_ic, axis=0)
    ics[1:, 0] += rng.uniform(-2.0, 2.0, n_ic - 1)  # X across the backlash
    ics[1:, 17] += rng.uniform(-1.0, 1.0, n_ic - 1)  # X'
    return ics


def cmd_sweep(args) -> int:
    from . import _io, plot
    from ._run import resume, sweep

    if args.resume:
        out = Path(args.output or "bifurcation.h5")
        try:
            with _io.open_gearjax(out, kind="sweep"):
                pass
        except (FileNotFoundError, _io.NotAGearjaxFile) as e:
            raise CLIError(str(e)) from None
        t = time.perf_counter()
        result = resume(out, progress=None if not args.quiet else False, devices=args.devices, keep_in_memory=False,
                        scheduler=args.scheduler)
    else:
        req = _sweep_request(args)
        params = _params_from_sets([f"{k}={v}" for k, v in req["set"].items()])
        settings = _settings(args)
        out = Path(req["output"])
        if not out.parent.exists():
            raise CLIError(f"directory {out.parent} does not exist")
        y0 = _initial_conditions(params, int(req["ics"]), int(req["seed"]))
        t = time.perf_counter()
        try:
            result = sweep(
                params, req["vary"], n_transient=int(req["transient"]), n_record=int(req["record"]),
                mode=req["mode"], n_samples=req["samples"], seed=int(req["seed"]),
                components=req["components"], y0=y0, continuation=bool(req["continuation"]),
                chunk_size=int(req["chunk_size"]), settings=settings, devices=args.devices, path=out,
                keep_in_memory=False, progress=None if not args.quiet else False,
                scheduler=args.scheduler, shard=_parse_shard(args.shard),
            )  # fmt: skip
        except (ValueError, TypeError) as e:
            raise CLIError(str(e)) from None
    elapsed = time.perf_counter() - t
    import numpy as np

    n_points = result.status.shape[0]
    bad = int(np.sum(result.status != 0))
    partial = getattr(args, "shard", None) is not None
    png = args.png or (None if args.no_png or partial else str(out.with_suffix(".png")))
    analysis = None
    if getattr(args, "analyse", False) and not partial:
        from ._analysis import AnalysisOptions

        analysis = _run_analysis(out, args, AnalysisOptions(), args.quiet)
    if png:
        fig = plot.sweep_figure(_io.read_sweep(out, components=[0, 17], states=False), analysis=analysis)
        plot.save(fig, png)
    if not args.quiet:
        print(f"sweep: {n_points} points in {elapsed:.1f} s ({n_points / elapsed:.1f} points/s), "
              f"{bad} point(s) failed")
        print(f"wrote {out}" + (f" and {png}" if png else ""))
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
    from ._analysis import AnalysisOptions, ClassifyOptions

    return AnalysisOptions(
        classify=ClassifyOptions(max_period=args.max_period, rtol=args.rtol, lyapunov_tol=args.lyapunov_tol),
        n_lyapunov=args.lyapunov_periods,
    )


def _run_analysis(path, args, options, quiet) -> dict:
    import numpy as np

    from ._analysis import motion_label
    from ._run import analyse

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
    from . import _io, plot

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

    from . import _io
    from ._run import ranges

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
    from . import _io
    from ._run import merge

    try:
        result = merge(args.files, args.output)
    except (FileNotFoundError, _io.NotAGearjaxFile, ValueError) as e:
        raise CLIError(str(e)) from None
    import numpy as np

    st = np.asarray(result.status).reshape(len(result.status), -1)
    missing = int(np.sum(np.any(st == _io.STATUS_NOT_RUN, axis=1)))
    print(f"merged {len(args.files)} files into {args.output}" + (f"; {missing} points not run" if missing else ""))
    return 0


def cmd_plot(args) -> int:
    from . import _io, plot

    try:
        with _io.open_gearjax(args.file) as f:
            kind = f.attrs["kind"]
    except (FileNotFoundError, _io.NotAGearjaxFile) as e:
        raise CLIError(str(e)) from None
    out = Path(args.output) if args.output else Path(args.file).with_suffix(".png")
    from ._model import STATE_LABELS

    if args.component not in STATE_LABELS:
        raise CLIError(f"unknown state component {args.component!r}; known: {', '.join(STATE_LABELS)}")
    comp = STATE_LABELS.index(args.component)
    if kind == "sweep":
        data = _io.read_sweep(args.file, components=[comp, 0, 17], states=False)
        if comp not in data["components"]:
            raise CLIError(f"component {args.component!r} was not recorded in {args.file}")
        analysis = _io.read_analysis(args.file)
        if analysis is not None and not analysis["done"].all():
            analysis = None  # a partial analysis: plot the samples alone
        fig = plot.sweep_figure(data, component=comp, analysis=analysis)
    else:
        data = _io.read_orbit(args.file)
        if comp >= 17:
            raise CLIError("orbit plots take a displacement component (the velocity is drawn against it)")
        fig = plot.orbit_figure(data["ts"], data["ys"], data["poincare"], omega=float(data["params"].omega),
                                component=comp)
    plot.save(fig, out)
    print(f"wrote {out}")
    return 0


def cmd_info(args) -> int:
    import json

    import numpy as np

    from . import _io
    from ._solve import STATUS_NAMES

    try:
        f = _io.open_gearjax(args.file)
    except (FileNotFoundError, _io.NotAGearjaxFile) as e:
        raise CLIError(str(e)) from None
    with f:
        a = dict(f.attrs)
        kind = a["kind"]
        print(f"{args.file}: gearjax {kind} (format {a['format_version']})")
        print(f"  created {a['created']} by gearjax {a['version_gearjax']}, jax {a['version_jax']}, "
              f"diffrax {a['version_diffrax']}, numpy {a['version_numpy']}"
              + (f", commit {a['git_commit'][:10]}" if a.get("git_commit") else ""))
        print(f"  command: {a['command_line']}")
        changed = []
        for k, ref in REFERENCE.items():
            key = f"param_{k}"
            if key in a and not np.isclose(float(a[key]), ref, rtol=1e-12, atol=0):
                changed.append(f"{k}={float(a[key]):g}")
        print("  fixed parameters: reference" + (" except " + ", ".join(changed) if changed else ""))
        print(f"  solver: {a['solver_method']}, >= {a['solver_steps_per_period']} steps/period, "
              f"max step {a['solver_max_step']}, {a['solver_dtype']}")
        if kind == "sweep":
            varied = json.loads(a["varied"])
            print(f"  {a['n_points']} points, mode {json.loads(a['mode'])}, grid {json.loads(a['grid_shape'])}, "
                  f"{json.loads(a['n_transient'])} transient + {json.loads(a['n_record'])} recorded periods")
            for n in varied:
                v = f[n][...]
                print(f"  varied {n} ({DESCRIPTIONS.get(n, '')}): {v.min():g} .. {v.max():g}")
            pc = f["poincare"]
            names = json.loads(f["state"].attrs["names"])
            dims = ", ".join(d for d in ("point", a["second_axis"], "sample", "state") if d)
            print(f"  poincare {pc.shape} ({dims}); components {', '.join(names)}")
            done = f["chunk_done"][...]
            more = "" if done.all() else " (finish it with --resume)"
            print(f"  chunks done: {int(done.sum())} of {len(done)}{more}")
            st = f["status"][...]
            counts = {int(k): int(c) for k, c in zip(*np.unique(st, return_counts=True))}
            desc = ", ".join(f"{c} {STATUS_NAMES.get(k, 'not run')}" for k, c in counts.items())
            print(f"  status: {desc}")
        else:
            print(f"  omega {float(a['param_omega']):g}: {f['ys'].shape[0]} samples, "
                  f"{f['poincare'].shape[0]} periods after {a['n_transient']} transient; "
                  f"status {STATUS_NAMES[int(a['status'])]}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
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
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help="set a parameter (repeatable)")
    p.add_argument("--from-sweep", metavar="FILE", help="take the parameters of a point of a sweep file")
    p.add_argument("--point", type=_nonnegative_int, default=0, help="the point index in --from-sweep (default 0)")
    p.add_argument("--transient", type=_nonnegative_int, default=300, help="mesh periods discarded (default 300)")
    p.add_argument("--periods", type=_positive_int, default=100, help="mesh periods recorded (default 100)")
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
            "Presets: " + "; ".join(f"{k}: {v['doc']}" for k, v in PRESETS.items()) + "."
        ),
    )
    p.add_argument("--vary", action="append", metavar="NAME=RANGE",
                   help="a varied parameter: LOW:HIGH:COUNT (grid), V1,V2,... (list) or LOW:HIGH (sampled "
                        "modes); give two for a 2-D map")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help="a fixed parameter (repeatable)")
    p.add_argument("--mode", choices=("grid", "paired", "sobol", "lhs"),
                   help="grid: all combinations (default); paired: lists of equal length; sobol/lhs: samples")
    p.add_argument("--samples", type=_positive_int, help="number of samples for --mode sobol/lhs")
    p.add_argument("--seed", type=_nonnegative_int, help="seed of the sampler and of extra initial conditions")
    p.add_argument("--transient", type=_nonnegative_int, help="mesh periods discarded (default 300)")
    p.add_argument("--record", type=_positive_int, help="mesh periods recorded (default 100)")
    p.add_argument("--components", help="record only these state entries, e.g. X,dX (default all 34)")
    p.add_argument("--ics", type=_positive_int, help="initial conditions per point (default 1)")
    p.add_argument("--continuation", action="store_true",
                   help="sweep upward and downward, each point starting from its neighbour")
    p.add_argument("--chunk-size", type=_positive_int, help="points per compiled chunk (default 256)")
    p.add_argument("--devices", type=_positive_int, help="devices to split each chunk over (default all)")
    p.add_argument("--config", metavar="FILE", help="a TOML file with the same keys (flags override it)")
    p.add_argument("--preset", help=f"a named sweep: {', '.join(PRESETS)}")
    p.add_argument("-o", "--output", help="HDF5 output (default bifurcation.h5)")
    p.add_argument("--png", help="PNG output (default: the HDF5 name with .png)")
    p.add_argument("--no-png", action="store_true", help="do not plot")
    p.add_argument("--resume", action="store_true", help="finish an interrupted sweep file (-o)")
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
    p.set_defaults(func=cmd_merge)

    p = sub.add_parser("plot", help="plot a sweep or orbit file",
                       description="Plot a gearjax file: a 1-D sweep as a bifurcation diagram, a 2-D sweep as a "
                                   "map of the number of distinct Poincaré points, an orbit as phase portrait, "
                                   "Poincaré map, time history and spectrum.")
    p.add_argument("file", help="a gearjax HDF5 file")
    p.add_argument("-o", "--output", help="PNG output (default: the file name with .png)")
    p.add_argument("--component", default="X", help="state component to plot (default X)")
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser("info", help="what a gearjax file holds",
                       description="Print what a gearjax HDF5 file holds: provenance, parameters, solver, "
                                   "varied ranges, progress and per-point status.")
    p.add_argument("file", help="a gearjax HDF5 file")
    p.set_defaults(func=cmd_info)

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
            "sweep. Where a periodic orbit loses stability, the point is refined by bisection on "
            "max|multiplier| = 1, continuing the orbit from the neighbouring grid point, and the "
            "bifurcation is named (fold, period-doubling, Neimark-Sacker)."
        ),
    )  # fmt: skip
    p.add_argument("file", help="an analysed 1-D sweep file (gearjax analyse FILE)")
    p.add_argument("--class", dest="motion_class", default="period-1",
                   help="the motion class of the ranges: period-N, quasi-periodic, chaotic, ... (default period-1)")
    p.add_argument("--tol", type=_positive_float, default=1e-6, help="refinement tolerance in the parameter")
    p.add_argument("--no-refine", action="store_true", help="grid resolution only (no bisection)")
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

    p = sub.add_parser("params", help="list the model's parameters with reference values")
    p.set_defaults(func=cmd_params)
    return parser


def main(argv: list[str] | None = None) -> int:
    import shlex

    parser = build_parser()
    args = parser.parse_args(argv)
    from . import _io

    _io.COMMAND_LINE = "gearjax " + shlex.join(sys.argv[1:] if argv is None else argv)
    try:
        return args.func(args)
    except CLIError as e:
        print(f"gearjax {args.command}: error: {e}", file=sys.stderr)
        return 2
    except (FileNotFoundError, ValueError) as e:
        print(f"gearjax {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
