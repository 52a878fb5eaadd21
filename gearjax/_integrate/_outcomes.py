"""Per-point outcomes of a solve as diffrax's enumeration: [`RESULTS`][], and the table
between its items and the integer codes of `_status` ([`STATUS_CODES`][])."""

from __future__ import annotations

import diffrax
import jax.numpy as jnp
from jaxtyping import Array, Int

from ._status import STATUS_SOLVER_FAILED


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

STATUS_CODES: tuple = (RESULTS.successful, RESULTS.nonfinite, RESULTS.diverged, RESULTS.max_steps_reached,
                       RESULTS.solver_failed)  # fmt: skip
"""The [`RESULTS`][] item of each status code stored in arrays and files (code = index)."""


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
