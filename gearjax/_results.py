"""File kinds of the result objects, as a registry.

The numerical core (integration, orbits, analysis, search) never imports the file
layer. A result class that can be saved names its file kind here; the file layer
(`gearjax._io`) registers how each kind is written and read when it is imported, which
the functions below do on first use (so that a process that never touches a file
loads neither the file layer nor h5py). `Result.save(path)` and `Result.load(path)` go through
[`save`][] and [`load`][], and `gearjax info` / `gearjax plot` dispatch on the same table.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable
from typing import Any

_WRITERS: dict[str, Callable[..., None]] = {}
_READERS: dict[str, Callable[[Any], Any]] = {}
_KINDS: dict[type, str] = {}
_HOOKS: dict[str, dict[str, Callable[..., Any]]] = {}


def _file_layer() -> None:
    """Import the file layer, which registers the kinds (once; a dictionary lookup after)."""
    if "gearjax._io" not in sys.modules:
        importlib.import_module("gearjax._io")


def register(kind: str, cls: type | None, write: Callable[..., None] | None, read: Callable[[Any], Any],
             **hooks: Callable[..., Any]) -> None:
    """Register file kind `kind`: the class of its results (`None` for kinds with no result
    class), the function that writes one (`write(result, path, **options)`, `None` for
    kinds written otherwise), the one that reads one back (`read(path)`), and further
    per-kind functions by name (`describe=...` for `gearjax info`, `plot=...` for
    `gearjax plot`; see [`hook`][])."""
    if cls is not None:
        _KINDS[cls] = kind
    if write is not None:
        _WRITERS[kind] = write
    _READERS[kind] = read
    _HOOKS.setdefault(kind, {}).update(hooks)


def add_hook(kind: str, name: str, fn: Callable[..., Any]) -> None:
    """Add the per-kind function `name` (e.g. `"plot"`) to the kind `kind` (registered
    now or later: the command line adds its hooks before the file layer is loaded)."""
    _HOOKS.setdefault(kind, {})[name] = fn


def hook(kind: str, name: str) -> Callable[..., Any] | None:
    """The per-kind function `name` of file kind `kind` (`"describe"`, `"plot"`), or
    `None` when that kind has none."""
    _file_layer()
    return _HOOKS.get(kind, {}).get(name)


def kind_of(result) -> str:
    """The file kind of a result object."""
    _file_layer()
    try:
        return _KINDS[type(result)]
    except KeyError:
        raise TypeError(f"{type(result).__name__} has no file kind") from None


def save(result, path, **options) -> None:
    """Write `result` to the HDF5 file `path`, as its registered kind."""
    _file_layer()
    kind = kind_of(result)
    try:
        writer = _WRITERS[kind]
    except KeyError:
        raise TypeError(f"results of file kind {kind!r} are not written with save()") from None
    writer(result, path, **options)


def load(kind: str, path):
    """Read the result of file kind `kind` from `path`."""
    _file_layer()
    try:
        reader = _READERS[kind]
    except KeyError:
        raise ValueError(f"unknown file kind {kind!r}; known: {', '.join(sorted(_READERS))}") from None
    return reader(path)


def kinds() -> tuple[str, ...]:
    """The registered file kinds."""
    _file_layer()
    return tuple(sorted(_READERS))
