"""What the traces of branches and curves share: the zero of a test function between two
points, by Brent's method in the arclength, and the adaptive step rule."""

from __future__ import annotations

import numpy as np


def zero_along(h: float, fa: float, fb: float, point_at, phi):
    """The point at which `phi` (`fa` at arclength 0, `fb` at `h`, of opposite signs) is
    zero, by Brent's method to 1e-10 in the arclength; `point_at(s)` is the corrected,
    finished point at arclength `s` (None where the corrector is lost). **Returns**
    `(s, point)`, or None where the corrector is lost or Brent does not converge (the
    caller maps `s` at an end to its end point)."""
    found = {}

    def f(s):
        if s <= 0.0:
            return fa
        if s >= h:
            return fb
        pt = point_at(s)
        if pt is None:
            raise _Lost
        found[s] = pt
        return phi(pt)

    try:
        from scipy.optimize import brentq  # half a second to import: when first needed

        s = brentq(f, 0.0, h, xtol=1e-10, rtol=4 * np.finfo(float).eps, maxiter=40)
    except (_Lost, ValueError, RuntimeError):
        return None
    return s, found.get(s)


def next_step(h: float, steps: int, h_max: float) -> float:
    """The next arclength step after a corrector that took `steps` iterations: longer after
    a quick one, shorter after a slow one."""
    return min(1.5 * h, h_max) if steps <= 3 else (0.7 * h if steps > 6 else h)


class _Lost(Exception):
    """The corrector failed while a zero was being located."""
