"""The old spellings of renamed arguments, kept for one release.

A public function whose argument was renamed (``docs/vocabulary.md``) is wrapped by
[`renamed`][]: the old keyword still works, with a `DeprecationWarning` that names the
new word, and does not appear in the signature (`inspect.signature` follows the
wrapper to the function as written, with the new names only). [`RENAMES`][] collects
every rename, for the changelog and the tests.
"""

from __future__ import annotations

import dataclasses
import functools
import warnings
from collections.abc import Callable
from typing import Any

RENAMES: dict[str, dict[str, str]] = {}
"""Every renamed argument: `"function" -> {old: new}` (for a moved argument, `new`
is the option object's field, e.g. `"shooting.rtol"`)."""


@dataclasses.dataclass(frozen=True)
class Into:
    """An old keyword that is now a field of an options object: `Into("shooting",
    "rtol", Shooting)` moves `rtol=v` to `shooting=Shooting(rtol=v)` (or onto the
    given `shooting`, if the caller gave both)."""

    argument: str
    field: str
    default: Callable[[], Any]

    def __str__(self) -> str:
        return f"{self.argument}.{self.field}"

    def apply(self, kwargs: dict, value) -> None:
        _apply(kwargs, self.argument, self.default, {self.field: value})


def _apply(kwargs: dict, argument: str, default: Callable[[], Any], fields: dict) -> None:
    """Move `fields` onto the options object `kwargs[argument]` at once (an object
    may check its fields together: a sampled `mode` needs its `n_samples`)."""
    obj = kwargs.get(argument)
    obj = default() if obj is None else obj
    kwargs[argument] = dataclasses.replace(obj, **fields)


def renamed(name: str | None = None, **renames: str | Into):
    """Accept the old keywords `renames` (old -> new name, or an [`Into`][]) of the
    decorated function, with a `DeprecationWarning` naming the new word."""

    def decorate(fn):
        qualname = name or fn.__name__
        RENAMES.setdefault(qualname, {}).update({old: str(new) for old, new in renames.items()})

        @functools.wraps(fn)
        def wrapper(*args, **kwargs):
            moves: dict[str, tuple[Callable[[], Any], dict]] = {}
            for old, new in renames.items():
                if old not in kwargs:
                    continue
                value = kwargs.pop(old)
                if isinstance(new, Into):
                    hint = f"{new.argument}=...({new.field}=...)"
                    moves.setdefault(new.argument, (new.default, {}))[1][new.field] = value
                else:
                    if new in kwargs:
                        raise TypeError(f"{qualname}() got both {old!r} (the old name) and {new!r}: give {new!r}")
                    hint = f"{new}=..."
                    kwargs[new] = value
                warnings.warn(f"{qualname}({old}=...) is now {qualname}({hint}); the old name will be removed "
                              "in the next release (docs/vocabulary.md)", DeprecationWarning, stacklevel=2)  # fmt: skip
            for argument, (default, fields) in moves.items():
                _apply(kwargs, argument, default, fields)
            return wrapper.__wrapped__(*args, **kwargs)  # (a test may stand in for it)

        wrapper.__renamed__ = dict(renames)
        return wrapper

    return decorate
