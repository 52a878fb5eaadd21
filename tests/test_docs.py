"""The documentation stays in step with the code.

Cheap checks (nothing integrated): every public name is on a reference page, the
command-line reference covers every command and option, every link of the README and
the pages points to a page (and heading) that exists, every code block is run or says
why not, and what the prose says of functions, keywords, defaults and flags matches the
code. Slow checks: every code block runs (`tests/docs_blocks.py`), the site builds with
`mkdocs build --strict`, and a browser renders it (`docs/screenshots.py`)."""

from __future__ import annotations

import argparse
import ast
import importlib.util
import inspect
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import gearjax
import gearjax.plot as gplot

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs"))
import hooks  # noqa: E402  (docs/hooks.py: the generated parts of the site)

from tests import docs_blocks  # noqa: E402

PAGES = docs_blocks.pages()
HAND_WRITTEN = [p for p in PAGES if "reference" not in p.relative_to(ROOT).parts]


def rel(p: Path) -> str:
    return str(p.relative_to(ROOT))


# --- the reference covers the code -------------------------------------------------------


def api_markers() -> dict[Path, list[str]]:
    return {p: hooks.API_MARKER.findall(p.read_text()) for p in (ROOT / "docs" / "reference").glob("*.md")}


def test_every_public_name_is_on_one_reference_page():
    documented: dict[str, str] = {}
    for page, modules in api_markers().items():
        for module in modules:
            for name in hooks.api_names(module):
                key = f"plot.{name}" if module == "plot" else name
                assert key not in documented, f"{key} is on {documented[key]} and {page.name}"
                documented[key] = page.name
    missing = [n for n in gearjax.__all__ if n not in documented]
    assert not missing, f"public names on no reference page: {missing}"
    plot_names = [n for n in vars(gplot) if not n.startswith("_") and not inspect.ismodule(getattr(gplot, n))]
    assert not [n for n in plot_names if f"plot.{n}" not in documented]
    assert len(documented) > 100


def test_every_public_name_has_a_docstring():
    bare = [n for n in gearjax.__all__
            if callable(getattr(gearjax, n)) and not inspect.getdoc(getattr(gearjax, n))]  # fmt: skip
    assert not bare, f"public callables without a docstring: {bare}"


def test_every_public_name_has_its_own_docstring_on_the_site():
    """As mkdocstrings reads them (griffe, from the source): constants need an attribute
    docstring, or the reference page shows a bare value."""
    griffe = pytest.importorskip("griffe")
    pkg = griffe.load("gearjax", search_paths=[str(ROOT)], resolve_aliases=False)
    bare = []
    for name, module in gearjax._EXPORTS.items():
        obj = pkg[f"{module.lstrip('.')}.{name}"]
        obj = obj.target if obj.is_alias else obj
        if not obj.docstring:
            bare.append(name)
    assert not bare, f"public names without a docstring on the site: {bare}"


def test_the_cli_reference_covers_every_command_and_option():
    text = hooks.cli_block()
    for name, parser in hooks.subcommands().items():
        assert f"## `gearjax {name}`" in text
        for action in parser._actions:
            for flag in action.option_strings:
                if flag not in ("-h", "--help"):
                    assert f"`{flag}`" in text, f"gearjax {name} {flag} is not in the CLI reference"
    assert hooks.CLI_MARKER in (ROOT / "docs" / "reference" / "cli.md").read_text()


def test_the_nav_lists_every_page():
    nav = (ROOT / "mkdocs.yml").read_text()
    docs = ROOT / "docs"
    pages = [p.relative_to(docs).as_posix() for p in docs.rglob("*.md")]
    pages += [p.relative_to(docs).as_posix() for p in (docs / "notebooks").glob("*.ipynb")]
    missing = [p for p in pages if p not in nav]
    assert not missing, f"pages not in mkdocs.yml's nav: {missing}"


# --- links ---------------------------------------------------------------------------------


def without_code(text: str) -> str:
    text = re.sub(r"^\s*```.*?^\s*```", "", text, flags=re.S | re.M)
    return re.sub(r"`[^`\n]*`", "", text)


def slug(heading: str) -> str:
    """The anchor of a heading (Python-Markdown's toc, as mkdocs makes it)."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading.strip().lower())
    text = text.replace("`", "")
    text = re.sub(r"[^\w\- ]", "", text)
    return re.sub(r"[\s]+", "-", text.strip())


def anchors(path: Path) -> set[str]:
    text = re.sub(r"^\s*```.*?^\s*```", "", path.read_text(), flags=re.S | re.M)
    seen: dict[str, int] = {}
    out = set()
    for heading in re.findall(r"^#{1,6}\s+(.*?)\s*#*\s*$", text, flags=re.M):
        s = slug(heading)
        n = seen.get(s, 0)
        seen[s] = n + 1
        out.add(s if n == 0 else f"{s}_{n}")
        out.add(s if n == 0 else f"{s}-{n}")
    out |= set(re.findall(r"\{#([\w.\-]+)\}", text))
    for module in hooks.API_MARKER.findall(text):
        prefix = "gearjax.plot." if module == "plot" else "gearjax."
        for name in hooks.api_names(module):
            out.add(prefix + name)
            obj = getattr(gplot if module == "plot" else gearjax, name)
            out |= {f"{prefix}{name}.{m}" for m in dir(obj) if not m.startswith("_")}
    if path.name == "cli.md":
        out |= {slug(f"gearjax {c}") for c in hooks.subcommands()}
    return out


def links(path: Path) -> list[str]:
    return re.findall(r"\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)", without_code(path.read_text()))


@pytest.mark.parametrize("path", PAGES, ids=rel)
def test_relative_links_point_to_existing_pages(path):
    broken = []
    for target in links(path):
        if re.match(r"[a-zA-Z][a-zA-Z0-9+.-]*:", target):  # http:, https:, mailto:, ...
            continue
        file, _, anchor = target.partition("#")
        dest = path if not file else (path.parent / file).resolve()
        if not dest.exists():
            broken.append(f"{target} (no file {dest})")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            broken.append(f"{target} (no heading #{anchor} in {dest.name})")
    assert not broken, f"{rel(path)}: broken links: {'; '.join(broken)}"


def test_the_readme_links_to_the_site():
    head = (ROOT / "README.md").read_text().split("\n## ", 1)[0]
    assert "(docs/index.md)" in head and "mkdocs" in head


def test_the_continuation_page_states_the_benchmark_results():
    """The numbers docs/continuation.md gives of the reference tree and the torsional
    pair's folds are the last `python -m benchmarks.continuation` run's (the benchmark
    writes both): the page cannot go stale when the corrector changes."""
    import json

    from benchmarks._docs import block
    from benchmarks.continuation import CONTINUATION, continuation_blocks

    out = json.loads((ROOT / "benchmarks" / "results" / "continuation.json").read_text())
    for name, text in continuation_blocks(out, "DAY").items():
        shown = block(name, CONTINUATION)
        assert shown is not None, f"docs/continuation.md has no <!-- {name} --> block"
        assert re.sub(r"\d{4}-\d{2}-\d{2}", "DAY", shown) == text, f"docs/continuation.md's {name} block is stale"


# --- code blocks ----------------------------------------------------------------------------


def test_every_code_block_runs_or_says_why_not():
    n_run = 0
    for page in PAGES:
        for b in docs_blocks.blocks(page):
            assert b.lang, f"{b.where()}: a code fence without a language (```python, ```bash, ```text, ...)"
            if b.lang in docs_blocks.RUN and not b.runs and b.file is None:
                assert b.not_run and len(b.not_run) > 10, f"{b.where()}: a block marked not run needs a reason"
            n_run += b.runs
    assert n_run > 50


def test_blocks_shrink():
    code = "np.linspace(0.1, 3.0, 2000), n_transient=300, n_record=100\ngearjax sweep --vary omega=0.1:3:2000"
    small = docs_blocks.shrink(code)
    assert "np.linspace(0.1, 3.0, 24)" in small and "n_transient=40" in small and "n_record=16" in small
    assert "omega=0.1:3:24" in small
    assert docs_blocks.shrink("np.linspace(0, 1, 5)") == "np.linspace(0, 1, 5)"


# --- what the prose says of the code --------------------------------------------------------


def inline_code(path: Path) -> list[tuple[str, str]]:
    """(code span, the 60 characters after it) of the prose of `path`."""
    text = re.sub(r"^\s*```.*?^\s*```", "", path.read_text(), flags=re.S | re.M)
    return [(m.group(1), text[m.end():m.end() + 60]) for m in re.finditer(r"`([^`\n]+)`", text)]


def resolve(func: ast.expr):
    """The gearjax object a call's function names, or None."""
    parts = []
    while isinstance(func, ast.Attribute):
        parts.append(func.attr)
        func = func.value
    if not isinstance(func, ast.Name):
        return None
    parts.append(func.id)
    parts.reverse()
    if parts[0] in ("gearjax", "gj"):
        parts = parts[1:]
    elif parts[0] in ("gplot",):
        parts = ["plot"] + parts[1:]
    if not parts:
        return None
    obj = gearjax
    if parts[0] == "plot":
        obj, parts = gplot, parts[1:]
    elif parts[0] not in gearjax.__all__:
        return None
    for p in parts:
        obj = getattr(obj, p, None)
        if obj is None:
            return None
    return obj


def parameters(obj) -> dict[str, inspect.Parameter] | None:
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return None
    if any(p.kind == p.VAR_KEYWORD for p in sig.parameters.values()):
        return None  # takes any keyword (GearParams(**values) checks its own)
    return dict(sig.parameters)


def documented_calls():
    for page in HAND_WRITTEN:
        for span, _ in inline_code(page):
            try:
                tree = ast.parse(span.strip(), mode="eval")
            except SyntaxError:
                continue
            if isinstance(tree.body, ast.Call):
                yield page, span, tree.body
    for page in PAGES:
        for b in docs_blocks.blocks(page):
            if b.lang != "python" or not b.runs:
                continue
            for node in ast.walk(ast.parse(b.code)):
                if isinstance(node, ast.Call):
                    yield page, ast.unparse(node), node


def test_documented_calls_use_real_keywords():
    checked = 0
    bad = []
    for page, span, call in documented_calls():
        obj = resolve(call.func)
        if obj is None:
            continue
        params = parameters(obj)
        if params is None:
            continue
        checked += 1
        for kw in call.keywords:
            if kw.arg is not None and kw.arg not in params:
                bad.append(f"{rel(page)}: `{span}`: {kw.arg!r} is not a parameter")
    assert not bad, "\n".join(bad)
    assert checked > 50


def all_defaults() -> dict[str, set]:
    """Every keyword of a public callable (methods included) and its defaults."""
    out: dict[str, set] = {}
    objs = [getattr(gearjax, n) for n in gearjax.__all__] + [getattr(gplot, n) for n in vars(gplot)
                                                             if not n.startswith("_")]  # fmt: skip
    for obj in list(objs):
        if inspect.isclass(obj):
            objs += [v for k, v in vars(obj).items() if not k.startswith("_") and callable(v)]
    for obj in objs:
        try:
            sig = inspect.signature(obj)
        except (TypeError, ValueError):
            continue
        for p in sig.parameters.values():
            if p.default is not p.empty:
                out.setdefault(p.name, set()).add(repr(p.default))
    for name, value in gearjax.REFERENCE.items():  # GearParams(**values): its defaults are REFERENCE
        out.setdefault(name, set()).add(repr(value))
    return out


def test_documented_defaults_match_the_code():
    """A span `name=value` said to be a default ("`name=value` by default", "(default
    `name=value`)") gives the default of that keyword in some public signature."""
    defaults = all_defaults()
    bad, checked = [], 0
    for page in HAND_WRITTEN:
        text = re.sub(r"^\s*```.*?^\s*```", "", page.read_text(), flags=re.S | re.M)
        for m in re.finditer(r"`(\w+)\s*=\s*([^`\s,()]+)`", text):
            before, after = text[max(0, m.start() - 12):m.start()], text[m.end():m.end() + 14]
            if "default" not in before + after:
                continue
            name, value = m.group(1), m.group(2)
            if name not in defaults:
                continue
            try:
                value = repr(ast.literal_eval(value))
            except (ValueError, SyntaxError):
                continue
            checked += 1
            known = defaults[name]
            if value not in known and not any(_same_number(value, k) for k in known):
                bad.append(f"{rel(page)}: `{m.group(0)}` said to be a default; the code's: {sorted(known)}")
    assert not bad, "\n".join(bad)
    assert checked >= 3


def _same_number(a: str, b: str) -> bool:
    try:
        return float(a) == float(b)
    except ValueError:
        return False


def cli_flags() -> dict[str, dict[str, argparse.Action]]:
    return {name: {f: a for a in p._actions for f in a.option_strings} for name, p in hooks.subcommands().items()}


def test_documented_flags_exist():
    """Every `gearjax CMD ... --flag` of the README and the pages (code blocks and prose)
    names a flag of that command."""
    flags = cli_flags()
    bad, checked = [], 0
    for page in PAGES:
        texts = [b.code for b in docs_blocks.blocks(page) if b.lang == "bash"]
        texts += [span for span, _ in inline_code(page)]
        for text in texts:
            for line in text.splitlines():
                m = re.search(r"\bgearjax\s+([a-z][\w-]*)(.*)", line)
                if not m or m.group(1) not in flags:
                    continue
                rest = m.group(2).split("#")[0]
                rest = re.split(r"&&|\||;", rest)[0]
                for flag in re.findall(r"(?<![\w-])(--?[a-zA-Z][\w-]*)", rest):
                    checked += 1
                    if flag not in flags[m.group(1)]:
                        bad.append(f"{rel(page)}: `gearjax {m.group(1)}` has no {flag}")
    assert not bad, "\n".join(bad)
    assert checked > 40


def test_documented_flag_defaults_match_the_parser():
    """"`--flag` ... (default V)" in the prose gives the parser's default of that flag."""
    flags = {f: a for per in cli_flags().values() for f, a in per.items()}
    bad, checked = [], 0
    for page in HAND_WRITTEN:
        for span, after in inline_code(page):
            m = re.fullmatch(r"(--[\w-]+)(?:\s+\S+)?", span.strip())
            d = re.match(r"\s*\(default:?\s*`?([^`),;]+)`?\)", after)
            if not (m and d) or m.group(1) not in flags:
                continue
            action = flags[m.group(1)]
            if action.default in (None, argparse.SUPPRESS):
                continue
            checked += 1
            if str(action.default) != d.group(1).strip():
                bad.append(f"{rel(page)}: `{span}` (default {d.group(1)}); the parser's: {action.default!r}")
    assert not bad, "\n".join(bad)


# --- slow: the blocks run, the site builds, a browser shows it --------------------------------


RUNNABLE = [p for p in PAGES if any(b.runs for b in docs_blocks.blocks(p))]


@pytest.mark.slow
@pytest.mark.parametrize("page", RUNNABLE, ids=rel)
def test_code_blocks_run(page, tmp_path):
    rc, out = docs_blocks.run_page(page, tmp_path)
    assert rc == 0, f"{rel(page)}: its code blocks failed:\n{out[-6000:]}"


def _mkdocs() -> list[str]:
    if importlib.util.find_spec("mkdocs") is None:
        pytest.skip("the docs extra is not installed (pip install -e '.[docs]')")
    return [sys.executable, "-m", "mkdocs"]


@pytest.mark.slow
def test_the_site_builds_strictly(tmp_path):
    r = subprocess.run([*_mkdocs(), "build", "--strict", "-d", str(tmp_path / "site")], cwd=ROOT,
                       capture_output=True, text=True, timeout=900)  # fmt: skip
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-4000:]
    index = (tmp_path / "site" / "search" / "search_index.json").read_text()
    assert "periodic_orbit" in index
    assert (tmp_path / "site" / "reference" / "orbits" / "index.html").read_text().count("gearjax.periodic_orbit")


@pytest.mark.slow
def test_a_browser_renders_the_site(tmp_path):
    if not (shutil.which("chromium") or shutil.which("chromium-browser")):
        pytest.skip("no chromium (apt-get install chromium)")
    _mkdocs()
    r = subprocess.run([sys.executable, str(ROOT / "docs" / "screenshots.py"), "--out", str(tmp_path)], cwd=ROOT,
                       capture_output=True, text=True, timeout=900)  # fmt: skip
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-4000:]
    for name in ("home", "tutorial", "api"):
        png = tmp_path / f"{name}.png"
        assert png.stat().st_size > 20_000, f"{name}.png is too small to be a rendered page"
    assert "periodic_orbit" in (tmp_path / "search.txt").read_text()


@pytest.mark.slow
def test_the_figures_script_makes_every_figure(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "docs" / "figures.py"), "--quick", "--out", str(tmp_path)],
                       cwd=ROOT, capture_output=True, text=True, timeout=1800)  # fmt: skip
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-4000:]
    made = {p.name for p in tmp_path.glob("*.png")}
    shown = set()
    for page in HAND_WRITTEN:
        shown |= {Path(t).name for t in re.findall(r"!\[[^\]]*\]\(([^)\s]+\.png)", page.read_text())}
    missing = shown - made  # with --quick, every figure: the benchmarks' too
    assert not missing, f"figures shown on the site that docs/figures.py does not make: {sorted(missing)}"


def documented_datasets() -> dict[str, set[str]]:
    """The dataset names of each file kind's tables in docs/hdf5.md (first column; the
    attributes' rows and the `<name>` patterns left out)."""
    text = (ROOT / "docs" / "hdf5.md").read_text()
    out: dict[str, set[str]] = {}
    for section in re.split(r"^## ", text, flags=re.M)[1:]:
        m = re.match(r"(\w+) files \(`kind = \"(\w+)\"", section)
        if not m:
            continue
        names = out.setdefault(m.group(2), set())
        body = section.split("\n### ")[0]  # the kind's own table, not its subsections'
        for row in re.findall(r"^\| (.+?) \|", body, flags=re.M):
            if row.startswith(("dataset", "---", "attr")) or "dimension scales" in body.split(row)[1][:30]:
                continue
            for span in re.findall(r"`([^`]+)`", row.split("(")[0]):
                if "<" not in span and not span.startswith("attr"):
                    names.add(span.split("/")[-1] if span.startswith(("before/", "after/")) else span)
    return out


@pytest.mark.slow
def test_documented_datasets_are_in_the_files(tmp_path):
    """What docs/hdf5.md lists for sweep, orbit and attractor files is what gearjax writes."""
    import h5py
    import numpy as np

    documented = documented_datasets()
    assert {"sweep", "orbit", "attractors"} <= set(documented)
    p = gearjax.GearParams(eps=0.05)
    sweep_file = tmp_path / "s.h5"
    gearjax.sweep(p, {"omega": np.linspace(1.5, 2.5, 4)}, n_transient=20, n_record=4, max_transient=40,
                  path=sweep_file, execution=gearjax.Execution(progress=False))  # fmt: skip
    orbit_file = tmp_path / "o.h5"
    subprocess.run(["gearjax", "orbit", "--set", "omega=2", "--transient", "10", "--record", "4", "-o",
                    str(orbit_file), "--png", str(tmp_path / "o.png")], check=True, capture_output=True)  # fmt: skip
    att_file = tmp_path / "a.h5"
    gearjax.save(gearjax.attractors(p.replace(omega=2.0), n_starts=8, n_transient=20, n_record=8), att_file)
    for kind, path in (("sweep", sweep_file), ("orbit", orbit_file), ("attractors", att_file)):
        with h5py.File(path, "r") as f:
            assert f.attrs["kind"] == kind
            present = set()
            f.visit(lambda name: present.add(name.split("/")[-1]))
        expected = documented[kind] - {"image", "x", "y", "state"} if kind == "attractors" else documented[kind]
        missing = expected - present
        assert not missing, f"docs/hdf5.md lists for {kind} files what is not in one: {sorted(missing)}"
