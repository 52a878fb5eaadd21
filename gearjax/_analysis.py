"""Classification of Poincare samples: how many distinct points, which period."""

from __future__ import annotations

import numpy as np


def _scale(s: np.ndarray) -> np.ndarray:
    """Per-component range over every finite sample of the whole sweep."""
    flat = s.reshape(-1, s.shape[-1])
    ok = np.all(np.isfinite(flat), axis=1)
    if not ok.any():
        return np.ones(s.shape[-1])
    return np.maximum(np.ptp(flat[ok], axis=0), 1e-12)


def _per_point(samples, rtol, atol, scale):
    """Zeroed output of the leading shape, the finite points' `(flat index, samples)`,
    and the per-component tolerance."""
    s = np.asarray(samples, dtype=float)
    flat = s.reshape((-1,) + s.shape[-2:])
    tol = atol + rtol * (_scale(s) if scale is None else np.asarray(scale))
    rows = ((i, x) for i, x in enumerate(flat) if np.all(np.isfinite(x)))
    return np.zeros(s.shape[:-2], dtype=int), rows, tol


def distinct_points(samples, *, rtol: float = 1e-3, atol: float = 1e-9, scale=None) -> np.ndarray:
    """The number of distinct points among Poincare samples, per sweep point.

    `samples` has shape `(..., n_record, n_components)`. Two samples are the same
    point when every component agrees within `atol + rtol * scale`, where `scale` is
    the component's range over the whole sweep (the resolution of a bifurcation
    diagram). A period-k orbit gives k; quasi-periodic or chaotic motion gives
    (nearly) `n_record`. Samples holding NaN give 0.

    **Returns:** an integer array of shape `samples.shape[:-2]`.
    """
    out, rows, tol = _per_point(samples, rtol, atol, scale)
    for i, x in rows:
        reps: list[np.ndarray] = []
        for row in x:
            if not any(np.all(np.abs(row - r) <= tol) for r in reps):
                reps.append(row)
        out.flat[i] = len(reps)
    return out


def period(samples, *, max_period: int = 32, rtol: float = 1e-3, atol: float = 1e-9, scale=None) -> np.ndarray:
    """The period (in mesh periods) of the stroboscopic sequence, per sweep point.

    The least `k <= max_period` with `samples[j + k] == samples[j]` for all recorded
    `j` (same tolerance as [`distinct_points`][]); 0 when there is none (quasi-periodic,
    chaotic, or a transient not yet settled) or when the samples hold NaN.
    """
    out, rows, tol = _per_point(samples, rtol, atol, scale)
    for i, x in rows:
        for k in range(1, min(max_period, len(x) - 1) + 1):
            if np.all(np.abs(x[k:] - x[:-k]) <= tol):
                out.flat[i] = k
                break
    return out
