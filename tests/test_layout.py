"""The package's layout, checked from its source: the data flows one way (no module imports
from a layer above its own, no import cycles between files), each folder's `__init__.py`
only re-exports, and no file is longer than 800 lines."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).parent.parent / "gearjax"

# The layers, lowest first: model -> integrate -> orbits -> analysis / search -> files ->
# sweeps -> plots -> command line. A module may import from its own layer and below.
LAYERS = [
    {"_model", "_rk4", "_observe", "errors", "_results", "_registry", "_version", "_cache", "_compat", "_options"},
    {"_design", "_kernel"},
    {"_integrate", "_presets", "_design_sweep", "_iso"},
    {"_orbits"},
    {"_analysis"},
    {"_search"},
    {"_io"},
    {"_sweep"},
    {"plot"},
    {"cli"},
]
LAYER = {name: i for i, names in enumerate(LAYERS) for name in names}


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        yield name, path


def _imports(name, path):
    """The gearjax modules that module `name` imports (at its top or inside functions)."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "gearjax":
                continue
            # `from . import _io` names a module; `from ._x import f` names a module too.
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                out.add(sub if (PACKAGE.parent / (sub.replace(".", "/") + ".py")).exists()
                        or (PACKAGE.parent / sub.replace(".", "/")).is_dir() else target)  # fmt: skip
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.split(".")[0] == "gearjax")
    out.discard(name)
    return out


def _top(module):
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


GRAPH = {name: _imports(name, path) for name, path in _modules()}


def test_no_module_imports_from_a_layer_above_its_own():
    upward = []
    for name, targets in GRAPH.items():
        src = _top(name)
        if src is None:
            continue  # gearjax/__init__.py: the public face, above everything
        assert src in LAYER, f"{name}: gearjax.{src} has no layer in tests/test_layout.py"
        for t in targets:
            dst = _top(t)
            if dst is None:
                upward.append(f"{name} -> gearjax (the package's face)")
            elif LAYER[dst] > LAYER[src]:
                upward.append(f"{name} -> {t}")
    assert not upward, "\n".join(upward)


def test_no_import_cycles_between_files():
    # A package is entered through its __init__, which imports its files: an edge to a
    # package stands for an edge to its __init__ only.
    state, cycles = {}, []

    def visit(node, stack):
        state[node] = 1
        for t in GRAPH.get(node, ()):
            if state.get(t) == 1:
                cycle = stack[stack.index(t):] + [t] if t in stack else [node, t]
                # A folder's __init__ importing its own files is not a cycle of files.
                if not all(c == cycle[0].rsplit(".", 1)[0] or c.startswith(cycle[0]) for c in cycle[1:]):
                    cycles.append(" -> ".join(cycle))
            elif state.get(t) is None:
                visit(t, stack + [t])
        state[node] = 2

    for name in GRAPH:
        if state.get(name) is None:
            visit(name, [name])
    assert not cycles, "\n".join(cycles)


@pytest.mark.parametrize("init", sorted(p for p in PACKAGE.rglob("__init__.py") if p.parent != PACKAGE),
                         ids=lambda p: str(p.relative_to(PACKAGE)))  # fmt: skip
def test_folder_faces_only_re_export(init):
    body = ast.parse(init.read_text()).body
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
        body = body[1:]  # the docstring
    # `from ._x import name as name` (or from elsewhere in gearjax, for an old import path).
    others = [ast.dump(n)[:60] for n in body
              if not (isinstance(n, ast.ImportFrom) and n.level >= 1 and all(a.asname == a.name for a in n.names))]
    assert not others, others


def test_no_file_over_800_lines():
    lengths = {str(p.relative_to(PACKAGE)): len(p.read_text().splitlines()) for p in PACKAGE.rglob("*.py")}
    long = {name: n for name, n in lengths.items() if n > 800}
    assert not long, long
