"""Benchmark tables in the docs: the text between a pair of markers, rewritten in place."""

from __future__ import annotations

import re
from pathlib import Path

PERFORMANCE = Path(__file__).resolve().parent.parent / "docs" / "performance.md"


def _pattern(name: str) -> str:
    """The ``<!-- name -->`` ... ``<!-- /name -->`` block, its text the first group."""
    return rf"<!-- {re.escape(name)} -->\n?(.*?)\n?<!-- /{re.escape(name)} -->"


def block(name: str, doc: Path = PERFORMANCE) -> str | None:
    """The text between the ``<!-- name -->`` and ``<!-- /name -->`` markers of `doc`
    (None where they are missing)."""
    m = re.search(_pattern(name), doc.read_text(), flags=re.S)
    return m.group(1) if m else None


def write_block(name: str, text: str, heading: str, doc: Path = PERFORMANCE) -> None:
    """Put `text` between the ``<!-- name -->`` and ``<!-- /name -->`` markers of `doc`;
    where the markers are missing, append them under the section `heading`."""
    body = doc.read_text() if doc.exists() else ""
    block = f"<!-- {name} -->\n{text}\n<!-- /{name} -->"
    pattern = _pattern(name)
    if re.search(pattern, body, flags=re.S):
        body = re.sub(pattern, lambda _: block, body, flags=re.S)
    else:
        body += f"\n## {heading}\n\n{block}\n"
    doc.write_text(body)
