"""Compiled programs that the persistent compilation cache can keep: no host callbacks."""

from __future__ import annotations

import contextlib
import functools
import os
import threading

_LOCK = threading.RLock()


@contextlib.contextmanager
def nan_on_error():
    """Trace with equinox's runtime errors as NaN (as `EQX_ON_ERROR=nan`) in the
    programs traced inside, unless the user set `EQX_ON_ERROR` themselves.

    A runtime check of equinox (`eqx.error_if`), such as the one lineax puts on every
    linear solve in a derivative (the tangent solve of optimistix's `ImplicitAdjoint`),
    is a host callback that raises; JAX does not write a program with host callbacks
    to its persistent compilation cache, so every new process compiled the searches'
    derivatives again (seconds each). gearjax reports a failed solve as NaN anyway
    (its Newton solves run with `throw=False`), so its own programs take the NaN form
    of the check and can be cached. Other code's programs are not affected: the
    setting holds only while gearjax's functions trace."""
    try:
        from equinox import _errors
    except ImportError:  # an equinox without this setting: nothing to change
        yield
        return
    if os.environ.get("EQX_ON_ERROR") or not hasattr(_errors, "EQX_ON_ERROR"):
        yield
        return
    with _LOCK:
        old = _errors.EQX_ON_ERROR
        _errors.EQX_ON_ERROR = "nan"
        try:
            yield
        finally:
            _errors.EQX_ON_ERROR = old


def cacheable(fn):
    """`fn` (a jitted function) called under [`nan_on_error`][], so that the program it
    traces can go to the persistent compilation cache."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with nan_on_error():
            return fn(*args, **kwargs)

    return wrapper
