"""mkdocs hooks: the parts of the site generated from the code, so that they cannot drift.

- ``<!-- api: MODULE -->`` in a page becomes one mkdocstrings entry (``::: gearjax.NAME``)
  for every public name that ``gearjax`` loads from ``MODULE`` (``gearjax._EXPORTS``), in
  the order of that table; ``<!-- api: plot -->`` does the same for ``gearjax.plot``.
- The docstrings' references by short name (``[`GearParams`][]``) are given the full
  path the reference pages are anchored at (``gearjax.GearParams``); a reference to one
  of gearjax's internal helpers is shown as code. Any other unknown reference fails the
  strict build.
- ``<!-- cli -->`` becomes the command-line reference, written from the argument parser
  (``gearjax.cli._main.build_parser``): every command's usage, description and options
  with their defaults.

The same functions are used by ``tests/test_docs.py``, which checks that every public name
lands on exactly one page.
"""

from __future__ import annotations

import argparse
import functools
import re

API_MARKER = re.compile(r"^<!-- api: ([\w.]+) -->$", re.M)
CLI_MARKER = "<!-- cli -->"


def api_names(module: str) -> list[str]:
    """The public names of `gearjax` defined in `module` (``_orbits``, ``errors``, ...) or a
    module inside it, or of `gearjax.plot` for ``plot``."""
    import gearjax

    if module == "plot":
        import gearjax.plot as gplot

        return [n for n in vars(gplot) if not n.startswith("_") and not _is_module(getattr(gplot, n))]
    key = "." + module.lstrip(".")
    names = [n for n, m in gearjax._EXPORTS.items() if m == key or m.startswith(key + ".")]
    if not names:
        raise ValueError(f"no public name of gearjax comes from {module!r}")
    return names


def _is_module(obj) -> bool:
    import types

    return isinstance(obj, types.ModuleType)


def api_block(module: str) -> str:
    prefix = "gearjax.plot" if module == "plot" else "gearjax"
    out = []
    for name in api_names(module):
        out.append(f"::: {prefix}.{name}\n")
    return "\n".join(out)


def _default(action: argparse.Action) -> str:
    if isinstance(action, (argparse._StoreTrueAction, argparse._StoreFalseAction, argparse._HelpAction)):
        return ""
    if action.default is None or action.default == argparse.SUPPRESS:
        return ""
    if isinstance(action.default, list) and not action.default:
        return ""
    return f"`{action.default}`"


def _cell(text: str) -> str:
    return (text or "").replace("|", "\\|").replace("\n", " ").replace("<", "&lt;")


def subcommands() -> dict[str, argparse.ArgumentParser]:
    from gearjax.cli._main import build_parser

    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(sub.choices)


def cli_block() -> str:
    from gearjax.cli._main import build_parser

    parser = build_parser()
    out = [_cell(parser.description or ""), ""]
    for name, sp in subcommands().items():
        out += [f"## `gearjax {name}`", "", "```text", sp.format_usage().strip(), "```", ""]
        if sp.description:
            out += [_paragraph(sp.description), ""]
        rows = []
        for action in sp._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            flags = ", ".join(f"`{f}`" for f in action.option_strings) or f"`{action.dest}`"
            if action.metavar is not None and action.option_strings:
                meta = action.metavar if isinstance(action.metavar, str) else " ".join(action.metavar)
                flags += f" `{meta}`"
            elif action.option_strings and action.nargs != 0:
                flags += f" `{action.dest.upper()}`"
            help_text = (action.help or "") % {"default": action.default} if action.help else ""
            if action.choices and not isinstance(action.choices, dict):
                help_text += " (one of " + ", ".join(f"`{c}`" for c in action.choices) + ")"
            rows.append(f"| {flags} | {_cell(help_text)} | {_default(action)} |")
        if rows:
            out += ["| argument | what it does | default |", "|---|---|---|", *rows, ""]
        if sp.epilog:
            out += [_paragraph(sp.epilog), ""]
    return "\n".join(out)


def _paragraph(text: str) -> str:
    # argparse texts are plain: keep their line breaks where they start a list or a command.
    return _cell(text) if "\n\n" not in text else "\n\n".join(_cell(p) for p in text.split("\n\n"))


AUTOREF = re.compile(
    r'(<autoref (?P<attrs>[^>]*?)identifier="(?P<id>[^"]+)"(?P<rest>[^>]*)>)(?P<title>.*?)</autoref>', re.S
)


@functools.cache
def _public(identifier: str) -> str | None:
    """The full name under which the site documents `identifier`, or None."""
    import gearjax
    import gearjax.plot as gplot

    head, _, tail = identifier.partition(".")
    if identifier.startswith("gearjax._"):
        return None
    if identifier.startswith(("gearjax.", "optimistix.", "lineax.", "diffrax.", "jax.")):
        return identifier
    if head in gearjax._EXPORTS:
        return "gearjax." + identifier
    if head in vars(gplot) and not head.startswith("_"):
        return "gearjax.plot." + identifier
    return None


@functools.cache
def _internal(identifier: str) -> bool:
    """Whether `identifier` names something inside gearjax that the site does not document
    (a private helper a docstring mentions): such a reference is shown as code."""
    import importlib
    import pkgutil

    import gearjax

    name = identifier.removeprefix("gearjax.")
    parts = name.split(".")
    if parts[0].startswith("_") and len(parts) > 1:  # gearjax._io.read_sweep
        try:
            obj = importlib.import_module("gearjax." + parts[0])
            for p in parts[1:]:
                obj = getattr(obj, p)
            return True
        except (ImportError, AttributeError):
            return False
    head = parts[0]
    for mod in pkgutil.walk_packages(gearjax.__path__, "gearjax."):
        if mod.name.endswith("__main__"):
            continue
        try:
            m = importlib.import_module(mod.name)
        except Exception:
            continue
        if hasattr(m, head):
            obj = getattr(m, head)
            try:
                for p in parts[1:]:
                    obj = getattr(obj, p)
            except AttributeError:
                continue
            return True
    return False


def _fix_autorefs(html: str) -> str:
    def sub(m: re.Match) -> str:
        ident = m.group("id")
        full = _public(ident)
        if full is not None and full != ident:
            return m.group(0).replace(f'identifier="{ident}"', f'identifier="{full}"', 1)
        if full is None and _internal(ident):
            return m.group("title")
        return m.group(0)

    return AUTOREF.sub(sub, html)


def on_env(env, config, files):
    # Before autorefs resolves the references (its on_env runs late): the docstrings name
    # public objects by their short names (`[`GearParams`][]`), as a reader of gearjax
    # would; here they are given the full path the reference pages are anchored at.
    for file in files:
        if file.page is not None and file.page.content:
            file.page.content = _fix_autorefs(file.page.content)
    return env


def on_page_markdown(markdown: str, page, config, files) -> str:
    markdown = API_MARKER.sub(lambda m: api_block(m.group(1)), markdown)
    if CLI_MARKER in markdown:
        markdown = markdown.replace(CLI_MARKER, cli_block())
    return markdown
