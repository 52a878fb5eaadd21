"""The file kinds, as a registry: each kind's result class, writer, reader and further
per-kind functions (`describe` for `gearjax info`, `plot` for `gearjax plot`).

The file layer fills it when it loads (`gearjax._io._kinds`); [`gearjax.save`][] and
[`gearjax.load`][], `gearjax info` and `gearjax plot` dispatch on it. The result
classes know nothing of it: the numerical core never imports the file layer.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

_WRITERS: dict[str, Callable[..., None]] = {}
_READERS: dict[str, Callable[[Any], Any]] = {}
_KINDS: dict[type, str] = {}
_HOOKS: dict[str, dict[str, Callable[..., Any]]] = {}


def register(kind: str, cls: type | None, write: Callable[..., None] | None, read: Callable[[Any], Any],
             **hooks: Callable[..., Any]) -> None:  # fmt: skip
    """Register file kind `kind`: the class of its results (`None` for kinds with no result
    class), the function that writes one (`write(result, path, **options)`, `None` for
    kinds written otherwise), the one that reads one back (`read(path)`), and further
    per-kind functions by name (`describe=...`, `plot=...`; see [`hook`][])."""
    if cls is not None:
        _KINDS[cls] = kind
    if write is not None:
        _WRITERS[kind] = write
    _READERS[kind] = read
    _HOOKS.setdefault(kind, {}).update(hooks)


def add_hook(kind: str, name: str, fn: Callable[..., Any]) -> None:
    """Add the per-kind function `name` (e.g. `"plot"`) to the kind `kind` (registered
    now or later: the command line adds its hooks as it loads)."""
    _HOOKS.setdefault(kind, {})[name] = fn


def hook(kind: str, name: str) -> Callable[..., Any] | None:
    """The per-kind function `name` of file kind `kind`, or `None` when it has none."""
    return _HOOKS.get(kind, {}).get(name)


def kind_of(result) -> str:
    """The file kind of a result object."""
    try:
        return _KINDS[type(result)]
    except KeyError:
        raise TypeError(f"{type(result).__name__} is not a gearjax result that can be saved; kinds: "
                        f"{', '.join(sorted(_READERS))}") from None  # fmt: skip


def save(result, path, **options) -> None:
    """Write `result` to the HDF5 file `path`, as its registered kind."""
    kind = kind_of(result)
    try:
        writer = _WRITERS[kind]
    except KeyError:
        raise TypeError(f"results of file kind {kind!r} are not written with save()") from None
    writer(result, path, **options)


def load(kind: str, path):
    """Read the result of file kind `kind` from `path`."""
    try:
        reader = _READERS[kind]
    except KeyError:
        raise ValueError(f"unknown file kind {kind!r}; known: {', '.join(sorted(_READERS))}") from None
    return reader(path)


def kinds() -> tuple[str, ...]:
    """The registered file kinds."""
    return tuple(sorted(_READERS))
