"""The code blocks of the README and the docs, run as a reader would run them.

    python -m tests.docs_blocks [PAGE ...] [--keep DIR] [--full]

Conventions (every page follows them; `tests/test_docs.py` checks that it does):

- Every ```` ```python ```` block of a page runs, in page order, in one fresh Python
  process per page (state carries over from block to block), in an empty temporary
  directory with a copy of the repository's `examples/` folder.
- Every ```` ```bash ```` block runs line by line (a line ending in `\\` continues) in
  the same directory, interleaved in page order with the Python blocks.
- `<!-- file: NAME -->` on the line before a block writes the block's text to `NAME`
  in that directory (a configuration file a later command reads).
- `<!-- not run: REASON -->` on the line before a block leaves it out; the reason
  is required.
- ```` ```text ````, ```` ```json ```` and the other languages are output or
  illustrations and are not run; a fence without a language is not allowed.

Before running, sizes are reduced (`shrink`): the examples are written at the size a
user would run them, and the test runs the same code on fewer points and periods.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUN = ("python", "bash")
NOT_CODE = ("text", "json", "toml", "console", "csv", "yaml", "ini")


@dataclasses.dataclass
class Block:
    page: Path
    line: int  # 1-based line of the opening fence
    lang: str
    code: str
    not_run: str | None = None  # the reason, when marked not run
    file: str | None = None  # written to this name, when marked as a file

    @property
    def runs(self) -> bool:
        return self.lang in RUN and self.not_run is None and self.file is None

    def where(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


FENCE = re.compile(r"^(\s*)```(\S*)\s*$")
MARK = re.compile(r"^\s*<!--\s*(not run|file)\s*:\s*(.*?)\s*-->\s*$")


def pages() -> list[Path]:
    """The README and every Markdown page of the docs (the generated reference pages
    have no code blocks of their own)."""
    return [ROOT / "README.md"] + sorted(p for p in (ROOT / "docs").rglob("*.md"))


def blocks(page: Path) -> list[Block]:
    lines = page.read_text().splitlines()
    out: list[Block] = []
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, lang = m.group(1), m.group(2).lower()
        start = i
        body = []
        i += 1
        while i < len(lines) and not (lines[i].strip() == "```" and lines[i].startswith(indent)):
            body.append(lines[i][len(indent):] if lines[i].startswith(indent) else lines[i])
            i += 1
        i += 1
        block = Block(page, start + 1, lang, "\n".join(body) + "\n")
        j = start - 1
        while j >= 0 and not lines[j].strip():
            j -= 1
        mark = MARK.match(lines[j]) if j >= 0 else None
        if mark:
            if mark.group(1) == "not run":
                block.not_run = mark.group(2)
            else:
                block.file = mark.group(2)
        out.append(block)
    return out


# Size reductions: (pattern, replacement function). Each keeps the example's meaning and
# cuts its points and periods.
def _cap(limit: int):
    def sub(m: re.Match) -> str:
        return f"{m.group(1)}{min(int(m.group(2).replace('_', '')), limit)}"

    return sub


SHRINK = [
    (re.compile(r"(np\.linspace\([^,()]+,[^,()]+,\s*)([\d_]+)"), _cap(24)),
    (re.compile(r"(\bn_transient=)([\d_]+)"), _cap(40)),
    (re.compile(r"(\bn_record=)([\d_]+)"), _cap(16)),
    (re.compile(r"(\bn_periods=)([\d_]+)"), _cap(40)),
    (re.compile(r"(\bn_align=)([\d_]+)"), _cap(10)),
    (re.compile(r"(\bn_starts=)([\d_]+)"), _cap(8)),
    (re.compile(r"(\bstarts=)([\d_]+)"), _cap(2)),
    (re.compile(r"(\bsteps=)([\d_]+)"), _cap(3)),
    (re.compile(r"(\bn_iterations=)([\d_]+)"), _cap(3)),
    (re.compile(r"(\bsamples=)([\d_]+)"), _cap(16)),
    (re.compile(r"(\bresolution=\()([\d_]+)"), _cap(8)),
    (re.compile(r"(\bresolution=\(\d+,\s*)([\d_]+)"), _cap(8)),
    (re.compile(r"(--transient\s+)(\d+)"), _cap(40)),
    (re.compile(r"(--max-transient\s+)(\d+)"), _cap(80)),
    (re.compile(r"(--record\s+)(\d+)"), _cap(16)),
    (re.compile(r"(--samples\s+)(\d+)"), _cap(16)),
    (re.compile(r"(--starts\s+)(\d+)"), _cap(8)),
    (re.compile(r"(--starts\s+)(\d+)"), _cap(2)),
    (re.compile(r"(--steps\s+)(\d+)"), _cap(3)),
    (re.compile(r"(--iterations\s+)(\d+)"), _cap(3)),
    (re.compile(r"(--vary\s+[\w.]+=[-\d.e]+:[-\d.e]+:)(\d+)"), _cap(24)),
    (re.compile(r"(--resolution\s+)(\d+)"), _cap(8)),
    (re.compile(r"(--resolution\s+\d+,)(\d+)"), _cap(8)),
]


def shrink(code: str) -> str:
    for pattern, sub in SHRINK:
        code = pattern.sub(sub, code)
    return code


def bash_commands(code: str) -> list[str]:
    """The commands of a bash block: one a line, `\\` continuing a line, comments dropped."""
    out, cur = [], ""
    for line in code.splitlines():
        stripped = line.strip()
        if not cur and (not stripped or stripped.startswith("#")):
            continue
        if stripped.endswith("\\"):
            cur += stripped[:-1] + " "
            continue
        cur += stripped
        out.append(cur)
        cur = ""
    if cur:
        out.append(cur)
    return out


def script(page: Path) -> str:
    """One Python program that runs `page`'s blocks in order."""
    parts = [
        "import subprocess, sys, time",
        "_ns = {'__name__': '__main__'}",
        "def _bash(cmd, where):",
        "    print(f'$ {cmd}   # {where}', flush=True)",
        "    r = subprocess.run(cmd, shell=True, executable='/bin/bash')",
        "    if r.returncode:",
        "        sys.exit(f'{where}: `{cmd}` exited with {r.returncode}')",
        "def _py(code, where):",
        "    print(f'>>> python block {where}', flush=True)",
        "    exec(compile(code, where, 'exec'), _ns)",
        "def _file(name, text):",
        "    open(name, 'w').write(text)",
    ]
    for b in blocks(page):
        if b.file is not None:
            parts.append(f"_file({b.file!r}, {b.code!r})")
        elif not b.runs:
            continue
        elif b.lang == "python":
            parts.append(f"_py({shrink(b.code)!r}, {b.where()!r})")
        else:
            for cmd in bash_commands(shrink(b.code)):
                parts.append(f"_bash({cmd!r}, {b.where()!r})")
    return "\n".join(parts) + "\n"


def run_page(page: Path, workdir: Path | None = None, timeout: float = 1800) -> tuple[int, str]:
    """Run the blocks of `page` in `workdir` (a new temporary directory by default);
    returns the exit status and the output."""
    tmp = None
    if workdir is None:
        tmp = tempfile.TemporaryDirectory(prefix="gearjax-docs-")
        workdir = Path(tmp.name)
    workdir.mkdir(parents=True, exist_ok=True)
    if (ROOT / "examples").is_dir():
        shutil.copytree(ROOT / "examples", workdir / "examples", dirs_exist_ok=True)
    (workdir / "_page.py").write_text(script(page))
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    try:
        r = subprocess.run([sys.executable, "_page.py"], cwd=workdir, env=env, capture_output=True, text=True,
                           timeout=timeout)
        return r.returncode, r.stdout + r.stderr
    finally:
        if tmp is not None:
            tmp.cleanup()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="run the code blocks of the docs")
    ap.add_argument("pages", nargs="*", help="Markdown pages (default: the README and every page of docs/)")
    ap.add_argument("--keep", help="run in this directory and keep it")
    args = ap.parse_args(argv)
    todo = [Path(p).resolve() for p in args.pages] or [p for p in pages() if any(b.runs for b in blocks(p))]
    failed = 0
    for page in todo:
        n = sum(b.runs for b in blocks(page))
        t = time.perf_counter()
        rc, out = run_page(page, Path(args.keep) / page.stem if args.keep else None)
        status = "ok" if rc == 0 else "FAILED"
        print(f"{status:6s} {page.relative_to(ROOT)}: {n} blocks, {time.perf_counter() - t:.0f} s", flush=True)
        if rc:
            failed += 1
            print(out[-4000:])
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
