"""The integer status codes of a solve's per-point outcome, as arrays and files hold them
([`STATUS_NAMES`][]); the [`RESULTS`][] enumeration they stand for is in `_outcomes`
(diffrax's, loaded with diffrax when first asked for)."""

from __future__ import annotations

import jax.numpy as jnp

STATUS_OK, STATUS_NONFINITE, STATUS_DIVERGED, STATUS_MAX_STEPS, STATUS_SOLVER_FAILED = range(5)
"""The codes, in the order of [`STATUS_CODES`][]."""

STATUS_NAMES = {
    STATUS_OK: "ok",
    STATUS_NONFINITE: "non-finite state",
    STATUS_DIVERGED: "diverged (|state| above the divergence bound)",
    STATUS_MAX_STEPS: "step limit reached",
    STATUS_SOLVER_FAILED: "solver failed",
}
"""A name of each status code, for printing (``gearjax info``)."""

STATUS_NOT_RUN = -1
"""The status code of a point not run yet (sweep files); never the outcome of a solve."""

STATUS_SHORT_NAMES = {
    STATUS_NOT_RUN: "not run",
    STATUS_OK: "ok",
    STATUS_NONFINITE: "non-finite",
    STATUS_DIVERGED: "diverged",
    STATUS_MAX_STEPS: "step limit",
    STATUS_SOLVER_FAILED: "solver failed",
}
"""A one- or two-word name of each status code, `STATUS_NOT_RUN` included (reports, file descriptions)."""


def update_status(status, y, divergence):
    finite = jnp.all(jnp.isfinite(y), axis=0)
    big = jnp.max(jnp.abs(jnp.where(jnp.isfinite(y), y, 0.0)), axis=0) > divergence
    code = jnp.where(~finite, STATUS_NONFINITE, jnp.where(big, STATUS_DIVERGED, STATUS_OK))
    return jnp.where(status == STATUS_OK, code, status)
