"""TOML config files of `gearjax sweep --config` and `gearjax optimize --config`: read, and
each key's type checked and named when wrong."""

from __future__ import annotations

from pathlib import Path

from ._errors import CLIError

_INTS = {"transient": 0, "record": 1, "samples": 1, "seed": 0, "chunk_size": 1, "starts": 1, "ics": 1,
         "max_transient": 0, "extend": 1}
SWEEP_KEYS = frozenset({"vary", "set", "design", "transient", "record", "mode", "samples", "seed", "components",
                        "chunk_size", "output", "continuation", "starts", "ics", "preset", "model", "harmonics",
                        "max_transient", "extend"})  # fmt: skip
OPTIMIZE_KEYS = {
    "preset": str, "design": dict, "set": dict, "harmonics": int, "vary": dict, "objective": str,
    "min_margin": float, "starts": int, "steps": int, "n_iterations": int, "learning_rate": float, "penalty": float,
    "period": int,
    "seed": int, "verify": int, "output": str, "png": str, "steps_per_period": int, "max_step": float, "model": str,
}  # fmt: skip


def is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def read_toml(path) -> dict:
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


def _check_unknown(p: Path, cfg: dict, known) -> None:
    unknown = sorted(set(cfg) - set(known))
    if unknown:
        raise CLIError(f"config file {p}: unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")


def _check_sweep_keys(p: Path, cfg: dict) -> None:
    """The type of each key of a sweep config file, named when wrong."""
    where = f"config file {p}"
    for k, v in cfg.items():
        if k in _INTS:
            lo = _INTS[k]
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
            for n, r in v.items():
                if not (isinstance(r, str) or (isinstance(r, list) and r and all(is_number(x) for x in r))):
                    raise CLIError(f"{where}: vary.{n} must be a range string such as \"0.1:3:100\" or a list of "
                                   f"numbers, got {r!r}")
        elif k == "set":
            for n, x in v.items():
                if not is_number(x):
                    raise CLIError(f"{where}: set.{n} must be a number, got {x!r}")
    if "mode" in cfg and cfg["mode"] not in ("grid", "paired", "sobol", "lhs"):
        raise CLIError(f"{where}: 'mode' must be grid, paired, sobol or lhs, got {cfg['mode']!r}")


def sweep_config(path) -> dict:
    """The checked keys of a `gearjax sweep --config` file."""
    p, cfg = Path(path), read_toml(path)
    _check_unknown(p, cfg, SWEEP_KEYS)
    for k in ("vary", "set", "design"):
        if k in cfg and not isinstance(cfg[k], dict):
            raise CLIError(f"config key {k!r} must be a table")
    _check_sweep_keys(p, cfg)
    if "ics" in cfg:  # the old name of `starts`
        import sys

        print("gearjax sweep: note: the config key 'ics' is now 'starts'; the old name will be removed in the next "
              "release", file=sys.stderr)  # fmt: skip
        if "starts" in cfg:
            raise CLIError(f"config file {p}: give 'starts', not both 'starts' and its old name 'ics'")
        cfg["starts"] = cfg.pop("ics")
    if "starts" in cfg:
        cfg["ics"] = cfg.pop("starts")  # the request's key (the flag's dest)
    return cfg


def optimize_config(path) -> dict:
    """The checked keys of a `gearjax optimize --config` file."""
    p, cfg = Path(path), read_toml(path)
    _check_unknown(p, cfg, OPTIMIZE_KEYS)
    for k, kind in OPTIMIZE_KEYS.items():
        if k not in cfg:
            continue
        v = cfg[k]
        ok = (isinstance(v, int) and not isinstance(v, bool)) if kind is int else (
            is_number(v) if kind is float else isinstance(v, kind))  # fmt: skip
        if not ok:
            what = {int: "an integer", float: "a number", str: "a string", dict: "a table"}[kind]
            raise CLIError(f"config file {p}: {k!r} must be {what}, got {v!r}")
    if not cfg.get("vary"):
        raise CLIError(f"config file {p}: 'vary' must name the parameters optimised, e.g. vary.xi = [0.05, 0.3]")
    for n, r in cfg["vary"].items():
        if not (isinstance(r, list) and len(r) == 2 and all(is_number(x) for x in r) and r[0] < r[1]):
            raise CLIError(f"config file {p}: vary.{n} must be [low, high] with low < high, got {r!r}")
    return cfg
