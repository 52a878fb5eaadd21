"""Per-point outcomes of a solve: [`RESULTS`][] and the integer status codes that arrays
and files hold (one table: [`STATUS_CODES`][], [`STATUS_NAMES`][])."""

from __future__ import annotations

import diffrax
import jax.numpy as jnp
from jaxtyping import Array, Int


class RESULTS(diffrax.RESULTS):
    """The outcome of integrating one parameter point: diffrax's `RESULTS`
    (`successful`, `max_steps_reached`, `nonfinite`, ...) and gearjax's own.

    - `diverged`: some state entry grew past `SolverSettings.divergence`.
    - `solver_failed`: the adaptive solver stopped for another of diffrax's reasons.

    Batched results (sweeps, files) store these as the int8 codes of
    [`STATUS_CODES`][]; [`status_result`][] turns codes back into items.
    """

    diverged = "A state entry grew past the divergence bound (SolverSettings.divergence)."
    solver_failed = "The adaptive solver failed (a diffrax result other than success or the step limit)."


STATUS_CODES: tuple = (RESULTS.successful, RESULTS.nonfinite, RESULTS.diverged, RESULTS.max_steps_reached,
                       RESULTS.solver_failed)  # fmt: skip
"""The [`RESULTS`][] item of each status code stored in arrays and files (code = index)."""

STATUS_OK, STATUS_NONFINITE, STATUS_DIVERGED, STATUS_MAX_STEPS, STATUS_SOLVER_FAILED = range(len(STATUS_CODES))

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


def status_result(code) -> RESULTS:
    """The [`RESULTS`][] item of status code(s) `code` (an int or an integer array)."""
    index = jnp.asarray([int(item._value) for item in STATUS_CODES], jnp.int32)[jnp.asarray(code)]
    return type(RESULTS.successful)(index, RESULTS)


def status_code(result) -> Int[Array, "..."]:
    """The status code of a [`RESULTS`][] (or `diffrax.RESULTS`) item; diffrax failures
    other than the step limit are `solver_failed`."""
    if result._enumeration is not RESULTS:
        result = RESULTS.promote(result)
    code = jnp.asarray(STATUS_SOLVER_FAILED, jnp.int32)
    for k, item in enumerate(STATUS_CODES):
        code = jnp.where(result == item, k, code)
    return code


def update_status(status, y, divergence):
    finite = jnp.all(jnp.isfinite(y), axis=0)
    big = jnp.max(jnp.abs(jnp.where(jnp.isfinite(y), y, 0.0)), axis=0) > divergence
    code = jnp.where(~finite, STATUS_NONFINITE, jnp.where(big, STATUS_DIVERGED, STATUS_OK))
    return jnp.where(status == STATUS_OK, code, status)
