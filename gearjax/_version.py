"""The installed package's version, from its metadata."""

from __future__ import annotations


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("gearjax")
    except PackageNotFoundError:  # running from a source tree that is not installed
        return "0+unknown"


__version__: str = _version()
"""The installed package's version (from its metadata)."""
