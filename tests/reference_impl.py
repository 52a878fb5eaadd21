"""An independent NumPy transcription of MODEL.md, written from its text.

It uses arccos/atan2 for the line-of-action angle (the library does not), plain
Python scalars and no code from gearjax, so that the two can be compared.
"""

import math

import numpy as np


def rhs(tau, y, p):
    """MODEL.md's right-hand side; `p` is a dict of the scalar parameters."""
    eps = p["eps"]

    def abs_e(u):
        return math.sqrt(u * u + eps * eps) if eps > 0 else abs(u)

    def max0(u):
        return (u + abs_e(u)) / 2

    def min0(u):
        return (u - abs_e(u)) / 2

    (X, X1, Y1, Xb1, Yb1, Xb2, Yb2, thx1, thy1, X2, Y2, Xb3, Yb3, Xb4, Yb4, thx2, thy2) = y[:17]
    (dX_, dX1, dY1, dXb1, dYb1, dXb2, dYb2, dthx1, dthy1, dX2, dY2, dXb3, dYb3, dXb4, dYb4, dthx2, dthy2) = y[17:]
    if p["dynamic_phi"]:
        dX, dY = X2 - X1, Y2 - Y1
        ell = math.sqrt((p["l0"] + dX) ** 2 + dY**2)
        phi = math.acos(p["rho"] / ell) - math.atan2(dY, p["l0"] + dX)
    else:
        phi = math.acos(p["rho"] / p["l0"])
    s, c = math.sin(phi), math.cos(phi)
    lam = (X1 - X2) * s + (Y1 - Y2) * c + X
    dlam = (dX1 - dX2) * s + (dY1 - dY2) * c + dX_
    theta = p["omega"] * tau
    amps = p.get("harmonics", (1.0,))
    phases = p.get("harmonic_phases", (0.0,))
    w = sum(a * math.cos((i + 1) * theta + ph) for i, (a, ph) in enumerate(zip(amps, phases)))
    K = 1 + p["K1"] * w
    f = max0(lam - p["B"]) + min0(lam + p["B"])
    P = K * f + p["xi"] * dlam
    aX = p["F_M"] + p["F_e"] * p["omega"] ** 2 * math.sin(theta) - P

    D1x = X1 - p["delta1"] * Xb2 - p["delta2"] * Xb1
    D1y = Y1 - p["delta1"] * Yb2 - p["delta2"] * Yb1
    D2x = X2 - p["delta3"] * Xb4 - p["delta4"] * Xb3
    D2y = Y2 - p["delta3"] * Yb4 - p["delta4"] * Yb3
    dD1x = dX1 - p["delta1"] * dXb2 - p["delta2"] * dXb1
    dD1y = dY1 - p["delta1"] * dYb2 - p["delta2"] * dYb1
    dD2x = dX2 - p["delta3"] * dXb4 - p["delta4"] * dXb3
    dD2y = dY2 - p["delta3"] * dYb4 - p["delta4"] * dYb3
    G1x = p["Kb"] * D1x + p["xi"] * p["Cb"] * dD1x
    G1y = p["Kb"] * D1y + p["xi"] * p["Cb"] * dD1y
    G2x = p["Kb"] * D2x + p["xi"] * p["Cb"] * dD2x
    G2y = p["Kb"] * D2y + p["xi"] * p["Cb"] * dD2y
    aX1 = p["M1"] * (-P * s - G1x)
    aY1 = p["M1"] * (-P * c - G1y)
    aX2 = p["M2"] * (P * s - G2x)
    aY2 = p["M2"] * (P * c - G2y)
    kc = p["Kbxy"]
    cc = p["xi"] * p["Cbxy"]
    aXb1 = p["Mb1"] * (p["delta2"] * G1x - kc * Xb1 - cc * dXb1)
    aYb1 = p["Mb1"] * (p["delta2"] * G1y - kc * Yb1 - cc * dYb1)
    aXb2 = p["Mb2"] * (p["delta1"] * G1x - kc * Xb2 - cc * dXb2)
    aYb2 = p["Mb2"] * (p["delta1"] * G1y - kc * Yb2 - cc * dYb2)
    aXb3 = p["Mb3"] * (p["delta4"] * G2x - kc * Xb3 - cc * dXb3)
    aYb3 = p["Mb3"] * (p["delta4"] * G2y - kc * Yb3 - cc * dYb3)
    aXb4 = p["Mb4"] * (p["delta3"] * G2x - kc * Xb4 - cc * dXb4)
    aYb4 = p["Mb4"] * (p["delta3"] * G2y - kc * Yb4 - cc * dYb4)

    u = math.sqrt(abs_e(P) / p["P_full"])
    m1u = u - max0(u - 1)
    Md = P * (0.5 - 0.4 * m1u)
    athx1 = -p["Kt1"] * thx1 - p["Ct1"] * dthx1 - p["S1"] * Md * c
    athy1 = -p["Kt1"] * thy1 - p["Ct1"] * dthy1 - p["S1"] * Md * s
    athx2 = -p["Kt2"] * thx2 - p["Ct2"] * dthx2 + p["S2"] * Md * c
    athy2 = -p["Kt2"] * thy2 - p["Ct2"] * dthy2 + p["S2"] * Md * s
    acc = [aX, aX1, aY1, aXb1, aYb1, aXb2, aYb2, athx1, athy1,
           aX2, aY2, aXb3, aYb3, aXb4, aYb4, athx2, athy2]  # fmt: skip
    return np.concatenate([np.asarray(y[17:], float), np.asarray(acc, float)])


def random_state(rng, scale=1.0):
    y = rng.normal(size=34) * scale
    y[[7, 8, 15, 16, 24, 25, 32, 33]] *= 1e-3  # swing angles are small
    return y
