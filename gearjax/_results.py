"""The one family of results: [`Result`][], the base class of everything a public
function returns.

Every result is an `eqx.Module` that says which model made it ([`Result.model`][]),
describes itself in words (`describe()`), and is written and read by
[`gearjax.save`][] and [`gearjax.load`][], which dispatch on the file layer's registry
(`gearjax._io._registry`). The result classes know nothing of files: the numerical
core never imports the file layer.

Five classes had `save`/`load` methods of their own; those keep working for one
release ([`SavedByMethods`][]) and warn.
"""

from __future__ import annotations

import collections.abc
import dataclasses
import importlib
import warnings

import equinox as eqx
import numpy as np


class Result(eqx.Module):
    """The base of gearjax's results.

    - `model`: the model that made the result: the `model` of its `settings` (a
      result made before results carried their settings reads as `"full"`).
    - `describe()`: a few sentences on it.
    """

    @property
    def model(self) -> str:
        """The model that made it (`settings.model`)."""
        settings = getattr(self, "settings", None)
        if settings is None and getattr(self, "spec", None) is not None:
            settings = self.spec.settings
        return "full" if settings is None else settings.model

    def describe(self) -> str:
        """Its class, its model and the shapes of its arrays."""
        parts = []
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if hasattr(v, "shape") and hasattr(v, "dtype"):
                parts.append(f"{f.name} {tuple(np.shape(v))}")
        return f"{type(self).__name__} (model {self.model}): " + (", ".join(parts) or "no arrays")


class Unpacks(Result):
    """A result that unpacks, indexes and compares like the tuple earlier versions
    returned (`motion, period = classify(...)`, `sample_period(x) == (2, 0)`); its
    fields are the typed way in."""

    def _parts(self) -> tuple:
        return tuple(getattr(self, f.name) for f in dataclasses.fields(self) if not f.metadata.get("static"))

    def __iter__(self):
        return iter(self._parts())

    def __len__(self) -> int:
        return len(self._parts())

    def __getitem__(self, i):
        return self._parts()[i]

    def __eq__(self, other):
        if isinstance(other, tuple):
            return self._parts() == other
        return super().__eq__(other)

    __hash__ = None


class Keyed(Result):
    """A read-only mapping with the keys of the dicts these results replaced
    (`result["motion"]`, `"motion" in result`, `result.get(...)`, `dict(result.items())`;
    not `.values()`, a field of [`RangesResult`][]); the fields are the typed way in."""

    def __getitem__(self, key: str):
        items = self._items()
        if key not in items:
            raise KeyError(key)
        return items[key]

    def __iter__(self):
        return iter(self._items())

    def __len__(self) -> int:
        return len(self._items())

    def __contains__(self, key) -> bool:
        return key in self._items()

    def get(self, key, default=None):
        return self._items().get(key, default)

    def keys(self):
        return self._items().keys()

    def items(self):
        return self._items().items()

    def _items(self) -> dict:
        raise NotImplementedError


collections.abc.Mapping.register(Keyed)  # read-only mappings, like the dicts they replaced


def _package():
    """The `gearjax` package, whose `save` and `load` the old methods call (at call time:
    this module imports nothing of gearjax)."""
    return importlib.import_module(__package__)


class SavedByMethods:
    """`result.save(path)` and `Class.load(path)`, the old spellings of
    `gearjax.save(result, path)` and `gearjax.load(path)`: they still work, with a
    `DeprecationWarning`, for one release."""

    def save(self, path, **options) -> None:
        """Deprecated: `gearjax.save(result, path)`."""
        name = type(self).__name__
        warnings.warn(f"{name}.save(path) is now gearjax.save(result, path); the old name will be removed in the next "
                      "release (docs/vocabulary.md)", DeprecationWarning, stacklevel=2)  # fmt: skip
        _package().save(self, path, **options)

    @classmethod
    def load(cls, path):
        """Deprecated: `gearjax.load(path)`."""
        warnings.warn(f"{cls.__name__}.load(path) is now gearjax.load(path); the old name will be removed in the next "
                      "release (docs/vocabulary.md)", DeprecationWarning, stacklevel=2)  # fmt: skip
        out = _package().load(path)
        if not isinstance(out, cls):
            raise TypeError(f"{path} holds a {type(out).__name__}, not a {cls.__name__}")
        return out
