"""One vocabulary (issue 33, point 3): every public signature and every command-line flag
uses the words of docs/vocabulary.md, and every old spelling still works, with a warning
that names the new word, for one release."""

from __future__ import annotations

import argparse
import inspect
import re
import warnings
from pathlib import Path

import pytest

import gearjax
from gearjax._compat import RENAMES

DOC = Path(__file__).resolve().parents[1] / "docs" / "vocabulary.md"


def _section(title: str) -> str:
    text = DOC.read_text()
    start = text.index(f"## {title}")
    end = text.find("\n## ", start + 1)
    return text[start : end if end > 0 else None]


def _first_column(title: str) -> set[str]:
    """The backquoted names in the first column of a section's table (`--flag VALUE`
    cells count as the flag)."""
    words = set()
    for line in _section(title).splitlines():
        if not line.startswith("| `"):
            continue
        cell = line.split("|")[1]
        words |= {w.split()[0].split("=")[0] for w in re.findall(r"`([^`]+)`", cell)}
    return words


def _public_callables():
    """Every public function of gearjax, and the public methods of its exported classes
    that take arguments."""
    for name in gearjax.__all__:
        obj = getattr(gearjax, name)
        if inspect.isfunction(obj):
            yield name, obj
        elif inspect.isclass(obj) and name not in DIFFRAX_SOLVERS:
            for m, f in vars(obj).items():
                f = f.__func__ if isinstance(f, classmethod | staticmethod) else f
                if not m.startswith("_") and inspect.isfunction(f):
                    yield f"{name}.{m}", f


# diffrax's solver interface (its words, not ours).
DIFFRAX_SOLVERS = ("RK4", "GearRK4", "FusedGearRK4")

# A word whose meaning the table restricts to some functions.
RESTRICTED = {"n_periods": {"simulate", "settle", "run_up"}}

# Methods of result and options classes whose own arguments are not API vocabulary
# (the registry's and matplotlib's words).
SKIP_METHODS = ("save", "load", "to_si", "from_accumulators", "of_run", "from_data", "with_second_axis", "to_json",
                "replace", "broadcast", "params", "describe", "first", "quantity", "walk", "of", "steps",
                "to_dict", "special_points", "grid_integrations", "solve", "pad", "merge", "names",
                "from_attrs", "of_sweep")  # fmt: skip


def test_every_public_parameter_is_a_word_of_the_vocabulary():
    words = _first_column("Words")
    missing = {}
    for name, f in _public_callables():
        if "." in name and name.split(".")[1] in SKIP_METHODS:
            continue
        for p in inspect.signature(f).parameters:
            if p in ("self", "cls") or p in words:
                continue
            missing.setdefault(p, []).append(name)
    assert not missing, f"parameters not in docs/vocabulary.md: {missing}"


def test_restricted_words_keep_their_one_meaning():
    for name, f in _public_callables():
        if "." in name and name.split(".")[1] in SKIP_METHODS:
            continue
        for p in inspect.signature(f).parameters:
            if p in RESTRICTED:
                assert name in RESTRICTED[p], f"{name} uses {p!r}, which means something else (docs/vocabulary.md)"


def test_old_names_are_in_no_signature():
    words = _first_column("Words")
    old = {o for table in RENAMES.values() for o in table} - words
    for name, f in _public_callables():
        assert not (set(inspect.signature(f).parameters) & old), name


def _subcommands():
    from gearjax.cli._main import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


def test_every_flag_is_in_the_vocabulary():
    flags = _first_column("Flags")
    missing = {}
    for command, p in _subcommands().items():
        for a in p._actions:
            if a.help == argparse.SUPPRESS:
                continue  # an old spelling, hidden
            for o in a.option_strings:
                if o.startswith("--") and o not in flags:
                    missing.setdefault(o, []).append(command)
    assert not missing, f"flags not in docs/vocabulary.md: {missing}"


def test_old_flags_are_hidden_from_help():
    from gearjax.cli._args import RENAMED_FLAGS

    commands = _subcommands()  # builds the parser, which registers the renamed flags
    assert RENAMED_FLAGS
    for command, p in commands.items():
        text = p.format_help()
        for old in RENAMED_FLAGS:
            if old in p._option_string_actions and p._option_string_actions[old].help == argparse.SUPPRESS:
                assert re.search(re.escape(old) + r"\b(?!-)", text) is None, (command, old)


# -- every rename, one test each ---------------------------------------------------------

for _name in gearjax.__all__:  # every module loaded, so that every rename is registered
    getattr(gearjax, _name)
RENAME_CASES = [(f, old, new) for f, table in sorted(RENAMES.items()) for old, new in sorted(table.items())]


def _resolve(qualname: str):
    obj = gearjax
    for part in qualname.split("."):
        obj = getattr(obj, part) if hasattr(obj, part) else getattr(gearjax, part)
    return obj


# A value each options object accepts for the field (they check their fields).
VALUES = {"compare": False, "labels": {"title": "t"}, "measures": False, "overwrite": True, "keep_in_memory": False,
          "continuation": True, "progress": False, "command_line": "gearjax sweep", "mode": "paired",
          "components": "all", "scheduler": "tcp://localhost:8786", "shard": (1, 2), "model": "torsional"}


@pytest.mark.parametrize(("function", "old", "new"), RENAME_CASES, ids=[f"{f}-{o}" for f, o, _ in RENAME_CASES])
def test_old_keyword_still_works_and_warns(function, old, new, monkeypatch):
    wrapper = _resolve(function)
    seen = {}
    monkeypatch.setattr(wrapper, "__wrapped__", lambda *a, **kw: seen.update(kw) or "called")
    value = VALUES.get(new.split(".")[-1], 7)
    with pytest.warns(DeprecationWarning, match=rf"{re.escape(function)}\({old}=\.\.\.\) is now"):
        assert wrapper(object(), **{old: value}) == "called"
    if "." in new:  # moved onto an options object
        argument, field = new.split(".")
        assert getattr(seen[argument], field) == value and old not in seen
    else:
        assert seen == {new: value}


def test_old_and_new_keyword_together_is_refused():
    with pytest.raises(TypeError, match="both 'n_periods'"):
        gearjax.mesh_measures(gearjax.GearParams(), n_transient=1, n_periods=2, n_record=2)


def test_renames_table_lists_every_rename():
    from gearjax.cli._args import RENAMED_FLAGS

    _subcommands()  # builds the parser, which registers the renamed flags
    text = _section("Renamed in 0.2")
    for function, table in RENAMES.items():
        for old in table:
            row = next((line for line in text.splitlines() if f"`{function}`" in line
                        or f"`{function.split('.')[-1]}`" in line and f"`{old}`" in line), None)  # fmt: skip
            assert row is not None and f"`{old}`" in text, (function, old)
    for old, new in RENAMED_FLAGS.items():
        assert f"`{old}`" in text and f"`{new}`" in text, old
    for old, new in gearjax._RENAMED.items():
        assert f"`{old}`" in text and f"`{new}`" in text, old


def test_old_class_names_still_work_and_warn():
    for old, new in gearjax._RENAMED.items():
        with pytest.warns(DeprecationWarning, match=f"gearjax.{old} is now gearjax.{new}"):
            assert getattr(gearjax, old) is getattr(gearjax, new)


@pytest.mark.parametrize("command,old,new,extra", [
    ("orbit", "--periods", "--record", ["3"]),
    ("attractors", "--periods", "--record", ["3"]),
    ("attractors", "--ics", "--starts", ["5"]),
    ("sweep", "--ics", "--starts", ["2"]),
    ("attractors", "--bound", "--bounds", ["X=0:1"]),
    ("basins", "--periods", "--record", ["3"]),
    ("optimize", "--steps", "--iterations", ["4"]),
    ("analyse", "--redo", "--overwrite", []),
    ("analyse", "--batch-size", "--chunk-size", ["8"]),
    ("sweep", "--steps-per-period", "--min-steps-per-period", ["64"]),
])  # fmt: skip
def test_old_flag_still_works_and_says_so(command, old, new, extra, capsys):
    from gearjax.cli._args import RENAMED_FLAGS
    from gearjax.cli._main import build_parser

    parser = build_parser()  # registers the renamed flags
    assert RENAMED_FLAGS[old] == new
    head = {"analyse": ["x.h5"], "optimize": ["--config", "c.toml"], "basins": ["--axis", "X=0:1", "--axis", "dX=0:1"]}
    base = ["--output", "o.h5"] if command not in ("analyse",) else []
    new_ns = parser.parse_args([command, *head.get(command, []), *base, new, *extra])
    assert capsys.readouterr().err == ""
    old_ns = parser.parse_args([command, *head.get(command, []), *base, old, *extra])
    assert f"{old} is now {new}" in capsys.readouterr().err
    assert vars(old_ns) == vars(new_ns)


def test_no_old_spelling_left_in_the_project():
    """The filter in pyproject.toml makes an old keyword an error in the tests; here the
    docs' and benchmarks' code is held to it too, by name."""
    root = Path(__file__).resolve().parents[1]
    olds = {"n_ics=", "ics=", "n_iter=", "redo=", "batch_size=", "n_devices="}
    calls = re.compile(r"gearjax\.(attractors|basins|lyapunov_exponents|analyse|analyse_points|stable_ranges|"
                       r"locate_transitions)\((?P<args>[^)]*)\)")  # fmt: skip
    found = []
    for path in [*root.glob("docs/**/*.md"), *root.glob("benchmarks/*.py"), root / "README.md"]:
        for m in calls.finditer(path.read_text()):
            args = re.sub(r"\w+\(.*?\)", "", m.group("args"))
            found += [(path.name, o) for o in olds if re.search(rf"(?<![\w.]){re.escape(o)}", args)]
    assert not found
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert "n_record" in inspect.signature(gearjax.lyapunov).parameters


def test_orbit_measures_use_the_mesh_measures_names():
    """The same quantity has one name in MeshMeasures and OrbitMeasures; the old names of
    the orbit's warn."""
    shared = {"mesh_force_rms", "dte_rms", "separated_fraction"}
    orbit = {f.name for f in __import__("dataclasses").fields(gearjax.OrbitMeasures)}
    mesh = {f.name for f in __import__("dataclasses").fields(gearjax.MeshMeasures)}
    assert shared <= orbit & mesh
    assert set(gearjax.OBJECTIVES) == shared
    m = gearjax.OrbitMeasures(margin=0.1, mesh_force_rms=0.2, dte_rms=0.3, separated_fraction=0.4)
    with pytest.warns(DeprecationWarning, match="transmission_error_rms is now OrbitMeasures.dte_rms"):
        assert m.transmission_error_rms == 0.3
    with pytest.warns(DeprecationWarning, match="separation_fraction is now OrbitMeasures.separated_fraction"):
        assert m.separation_fraction == 0.4
    from gearjax._search._measures import check_objective

    with pytest.warns(DeprecationWarning, match="'transmission_error_rms' is now 'dte_rms'"):
        assert check_objective("transmission_error_rms") == "dte_rms"
    with pytest.raises(ValueError, match="objective must be one of"):
        check_objective("noise")
