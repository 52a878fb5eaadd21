"""Short texts shared by the commands' reports."""

from __future__ import annotations

from .._integrate import STATUS_SHORT_NAMES as SHORT_STATUS


def status_name(code: int) -> str:
    return SHORT_STATUS.get(int(code), f"status {int(code)}")


def status_counts(status) -> str:
    """`"5 ok, 1 diverged"`: the points of each status."""
    import numpy as np

    values, counts = np.unique(np.asarray(status), return_counts=True)
    return ", ".join(f"{int(c)} {status_name(v)}" for v, c in zip(values, counts))
