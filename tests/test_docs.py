"""The documentation stays in step with the code: the user guide names every public name
and every command of the command line, and every relative link of the Markdown files
points to a file (and a heading) that exists. Cheap: nothing is integrated."""

import argparse
import inspect
import re
from pathlib import Path

import pytest

import gearjax
from gearjax.cli._main import build_parser

ROOT = Path(__file__).resolve().parents[1]
GUIDE = ROOT / "docs" / "guide.md"
MARKDOWN = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"]


def public_names() -> list[str]:
    """`gearjax.__all__`, or, while the package has none, the names it re-exports."""
    names = getattr(gearjax, "__all__", None)
    if names is None:
        names = [n for n in dir(gearjax) if not n.startswith("_") and not inspect.ismodule(getattr(gearjax, n))]
    return sorted(names)


def subcommands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(sub.choices)


def without_code(text: str) -> str:
    """Markdown text without fenced code blocks and inline code (no links live there)."""
    text = re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)
    return re.sub(r"`[^`]*`", "", text)


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading.strip().lower())  # a link's text
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    text = re.sub(r"^```.*?^```", "", path.read_text(), flags=re.S | re.M)
    seen: dict[str, int] = {}
    out = set()
    for heading in re.findall(r"^#{1,6}\s+(.*?)\s*#*\s*$", text, flags=re.M):
        s = slug(heading)
        n = seen.get(s, 0)
        seen[s] = n + 1
        out.add(s if n == 0 else f"{s}-{n}")
    return out


def links(path: Path) -> list[str]:
    """The targets of the Markdown links and images of `path`."""
    return re.findall(r"\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)", without_code(path.read_text()))


def test_public_names_are_found():
    names = public_names()
    assert len(names) > 80
    assert {"sweep", "simulate", "GearParams", "GearDesign", "periodic_orbit", "optimize"} <= set(names)


@pytest.mark.parametrize("name", public_names())
def test_guide_names_every_public_name(name):
    assert f"`{name}`" in GUIDE.read_text(), f"docs/guide.md does not mention `{name}` (gearjax.{name})"


def test_subcommands_are_found():
    assert {"sweep", "orbit", "analyse", "ranges", "params"} <= set(subcommands())


@pytest.mark.parametrize("command", sorted(subcommands()))
def test_guide_describes_every_subcommand(command):
    text = GUIDE.read_text()
    assert f"gearjax {command}" in text, f"docs/guide.md does not describe `gearjax {command}`"


@pytest.mark.parametrize("command", sorted(subcommands()))
def test_guide_names_every_option(command):
    text = GUIDE.read_text()
    parser = subcommands()[command]
    actions = [a.option_strings for a in parser._actions if a.option_strings and a.dest != "help"]
    missing = [" / ".join(names) for names in actions if not any(f"`{s}" in text for s in names)]
    assert not missing, f"docs/guide.md does not mention {', '.join(missing)} of `gearjax {command}`"


@pytest.mark.parametrize("path", MARKDOWN, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_point_to_existing_files(path):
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
    assert not broken, f"{path.relative_to(ROOT)}: broken links: {'; '.join(broken)}"


def test_the_readme_links_to_the_guide():
    head = (ROOT / "README.md").read_text().split("\n## ", 1)[0]
    assert "(docs/guide.md)" in head
