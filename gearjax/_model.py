"""The dimensionless 18-DOF bending-torsion-swing gear model of the model page (``docs/model.md``).

This module holds [`GearParams`][] and [`vector_field`][] and nothing else: it is the
contract with the model page (``docs/model.md``), which re-derives the equations of Jin, Bian, Liu & Gao,
*Appl. Sci.* 2022, 12, 12270, from its dimensional Eq. (28).
"""

from __future__ import annotations

import functools
import math
from types import MappingProxyType
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._cache import enable_compilation_cache

# gearjax's numerical modules all import this one: JAX's persistent compilation cache
# is on from the first program any of them compiles (see `gearjax._cache`).
enable_compilation_cache()

STATE_NAMES: tuple[str, ...] = (
    "X", "X1", "Y1", "Xb1", "Yb1", "Xb2", "Yb2", "thx1", "thy1",
    "X2", "Y2", "Xb3", "Yb3", "Xb4", "Yb4", "thx2", "thy2",
)  # fmt: skip
"""Names of the 17 positions; the velocities follow in the same order."""

N_DOF = 17
N_STATE = 34
SWING_DOFS = (7, 8, 15, 16)

STATE_LABELS: tuple[str, ...] = STATE_NAMES + tuple(f"d{n}" for n in STATE_NAMES)
"""Names of all 34 state entries: positions, then ``d<name>`` for velocities."""

CHART_COMPONENTS: tuple[str, ...] = ("X", "X1", "Y1", "X2", "Y2", "dX", "dX1", "dY1", "dX2", "dY2")
"""The state entries a sweep records by default (`sweep(components="chart")`): the
relative displacement along the line of action and the gear centres' displacements,
with their velocities, which give the mesh deflection $\\lambda$ and $\\dot\\lambda$
(`plot` `"lam"`), the phase portraits and Poincare maps of the figures, and the
classification of the analysis; 10 of the 34 (`components="all"` keeps every one)."""

MODELS: dict[str, tuple[int, ...]] = {
    "full": tuple(range(N_DOF)),
    "bending-torsion": (0, 1, 2, 9, 10),
    "torsional": (0,),
}
"""The model and its reductions (the model page (``docs/model.md``), "Reductions"; the paper's Table 2): the
positions that move. The others are held at zero, in the same 34-entry state.

- `"full"`: the 18-DOF bending-torsion-swing model (17 relative DOF).
- `"bending-torsion"`: `X` and the gear centres `X1, Y1, X2, Y2`; rigid bearings, no swing.
- `"torsional"`: `X` alone, the 1-DOF Kahraman-Singh form
  $X'' + \\xi X' + K(\\tau) f(X) = F_M + F_e\\omega^2\\sin\\omega\\tau$.
"""


PAPER_VARIANTS: tuple[str, ...] = ("paper-sign", "paper-damping", "paper-harmonics")
"""The paper's equations as printed where the model page (``docs/model.md``) corrects them, each a switch on
the model, named after the correction it undoes (``docs/reproduction.md``):

- `"paper-sign"`: the mesh deflection of the paper's Eqs. (12)/(29),
  $\\lambda = (X_1 - X_2)s - (Y_1 - Y_2)c + X$, with the forces of its Eq. (26)
  unchanged (the model page (``docs/model.md``) deviation 1: this pair injects or removes energy).
- `"paper-damping"`: the mesh damping of the paper's Eqs. (14) and (16),
  $P = K(\\tau)\\,[f(\\lambda) + \\xi f'(\\lambda)\\dot\\lambda]$: a damping proportional to the
  time-varying stiffness (Eq. 14's $c(t) \\propto k(t)$, scaled so that its mean is the
  constant `xi` of Eq. 36), acting on $\\dot f(\\lambda) = f'(\\lambda)\\dot\\lambda$ (Eq. 16), so
  that it vanishes while the teeth are apart (the model page (``docs/model.md``) deviation 2).
- `"paper-harmonics"`: the stiffness of the paper's Eq. (23), 8 harmonics of the
  parabolic mesh stiffness (Eqs. 17-22) at the paper's contact ratio
  ([`PAPER_CONTACT_RATIO`][]): $K = 1 + K_1 \\sum_{i=1}^{8} a_i \\cos(i\\omega\\tau + \\phi_i)$
  with $a_1 = 1$, $\\phi_1 = 0$, that is $k_i / k_0 = K_1 a_i$ (`K1` keeps its meaning, the
  first harmonic's amplitude over the mean; the others keep the parabolic stiffness's
  ratios to it). The parameters' own `harmonics` and `harmonic_phases` are not used.

A model is a reduction ([`MODELS`][]) with any of these: `"full+paper-sign"`,
`"torsional+paper-damping"`, or `"paper"` for the full model with all three (see
[`PaperVariant`][] for the typed form)."""

PAPER_CONTACT_RATIO = 1.672
"""The contact ratio of the paper's gear pair (its Table 1 data, the parabolic model):
the 8 harmonics of `"paper-harmonics"` are this ratio's."""


class PaperVariant(eqx.Module):
    """The paper's equations as printed, each switch undoing one of ``docs/model.md``'s
    corrections (see [`PAPER_VARIANTS`][]): the typed form of a `model` string.

    `PaperVariant()` is all three (`model="paper"`); `PaperVariant(sign=True, damping=False,
    harmonics=False)` the sign alone (`"full+paper-sign"`). Pass it (or its `model`) as
    the `model` of any entry point: `gearjax.sweep(..., model=PaperVariant(damping=False))`.

    **Fields:** `sign`, `damping`, `harmonics` (bools, default all True); `reduction`,
    the model they apply to (default `"full"`).
    """

    sign: bool = eqx.field(static=True, default=True)
    damping: bool = eqx.field(static=True, default=True)
    harmonics: bool = eqx.field(static=True, default=True)
    reduction: str = eqx.field(static=True, default="full")

    @property
    def model(self) -> str:
        """The canonical model string."""
        on = [v for v, flag in zip(PAPER_VARIANTS, (self.sign, self.damping, self.harmonics)) if flag]
        return _canonical(self.reduction, on)

    @classmethod
    def of(cls, model) -> PaperVariant:
        """The switches of a model string."""
        base, on = parse_model(model)
        return cls(*(v in on for v in PAPER_VARIANTS), reduction=base)


def _canonical(base: str, on) -> str:
    on = [v for v in PAPER_VARIANTS if v in set(on)]
    if base == "full" and len(on) == len(PAPER_VARIANTS):
        return "paper"
    return "+".join([base, *on])


def parse_model(model) -> tuple[str, frozenset[str]]:
    """`(reduction, variants)` of a model: a string (`"full"`, `"torsional+paper-sign"`,
    `"paper"`, `"paper-damping"` for `"full+paper-damping"`) or a [`PaperVariant`][].
    Raises a one-line `ValueError` naming what it does not know."""
    if isinstance(model, PaperVariant):
        model = model.model
    if not isinstance(model, str) or not model:
        raise ValueError(f"model must be a string such as 'full' or 'paper', or a PaperVariant, got {model!r}")
    base, on = "full", set()
    for k, part in enumerate(model.split("+")):
        if part == "paper":
            on.update(PAPER_VARIANTS)
        elif part in PAPER_VARIANTS:
            on.add(part)
        elif part in MODELS and k == 0:
            base = part
        else:
            known = ", ".join(map(repr, (*MODELS, "paper", *PAPER_VARIANTS)))
            raise ValueError(f"unknown model {model!r}: {part!r} is not one of {known} "
                             "(a reduction first, then variants joined by '+')")  # fmt: skip
    return base, frozenset(on)


def check_model(model) -> str:
    """The canonical string of `model` (a reduction of [`MODELS`][], optionally with
    [`PAPER_VARIANTS`][], or a [`PaperVariant`][]); a one-line `ValueError` otherwise."""
    return _canonical(*parse_model(model))


def model_reduction(model) -> str:
    """The reduction of `model` (its [`MODELS`][] entry), variants aside."""
    return parse_model(model)[0]


def held_dofs(model: str) -> tuple[int, ...]:
    """The positions that `model` holds at zero (their velocities are held too)."""
    moving = MODELS[model_reduction(model)]
    return tuple(i for i in range(N_DOF) if i not in moving)


def state_indices(components) -> tuple[int, ...]:
    """State entries given by name (`STATE_LABELS`) or index, as indices, checked."""
    out = []
    for c in components:
        if isinstance(c, str):
            if c not in STATE_LABELS:
                raise ValueError(f"unknown state component {c!r}; known: {', '.join(STATE_LABELS)}")
            c = STATE_LABELS.index(c)
        if isinstance(c, bool) or not isinstance(c, int | np.integer) or not 0 <= c < N_STATE:
            raise ValueError(f"state component must be a name or an index in [0, 34), got {c!r}")
        out.append(int(c))
    return tuple(out)


def hold_state(y, model: str, axis: int = 0):
    """`y` with the DOFs that `model` removes (positions and velocities) set to zero.

    `y` is laid out with the 34 entries along `axis` (0: `(34, *batch)`, the layout of
    [`vector_field`][]; -1: `(*batch, 34)`, that of results), or is a tuple of 34 arrays.
    """
    held = held_dofs(model)
    if not held:
        return y
    idx = held + tuple(i + N_DOF for i in held)
    if isinstance(y, tuple):
        return tuple(jnp.zeros_like(a) if i in idx else a for i, a in enumerate(y))
    if axis == 0:
        return y.at[jnp.asarray(idx)].set(0.0)
    return y.at[..., jnp.asarray(idx)].set(0.0)

# Reference values of docs/model.md (paper Table 1, Section 3.1 and docs/model.md's assumptions).
REFERENCE: MappingProxyType[str, float] = MappingProxyType({
    "omega": 1.0,
    "xi": 0.12,
    "K1": 0.2817,
    "F_M": 0.0133579,
    "F_e": 0.6,
    "B": 1.0,
    "eps": 0.01,
    "Kb": 1.0,
    "Cb": 1.0,
    "Kbxy": 16.7364,
    "Cbxy": 1.0,
    "M1": 0.325143,
    "M2": 0.229513,
    "Mb1": 1.95086,
    "Mb2": 1.95086,
    "Mb3": 1.95086,
    "Mb4": 1.95086,
    "delta1": 0.5,
    "delta2": 0.5,
    "delta3": 0.5,
    "delta4": 0.5,
    "l0": 1980.0,
    "rho": 1860.59,
    "P_full": 0.451883,
    "S1": 3.90172e-4,
    "S2": 1.95086e-4,
    "Kt1": 54.4173,
    "Kt2": 27.2086,
    "Ct1": 0.390172,
    "Ct2": 0.195086,
    "dynamic_phi": 1.0,
})
"""The reference values of the model page (``docs/model.md``), read-only (copy with `dict(REFERENCE)`)."""

DESCRIPTIONS: MappingProxyType[str, str] = MappingProxyType({
    "omega": "mesh frequency / natural frequency",
    "xi": "mesh damping coefficient",
    "K1": "stiffness fluctuation amplitude",
    "F_M": "mean load",
    "F_e": "transmission-error amplitude",
    "B": "half backlash",
    "eps": "backlash smoothing width",
    "Kb": "shaft bending stiffness",
    "Cb": "shaft bending damping",
    "Kbxy": "bearing stiffness",
    "Cbxy": "bearing damping",
    "M1": "driving-gear mass ratio",
    "M2": "driven-gear mass ratio",
    "Mb1": "bearing 1 mass ratio",
    "Mb2": "bearing 2 mass ratio",
    "Mb3": "bearing 3 mass ratio",
    "Mb4": "bearing 4 mass ratio",
    "delta1": "lever ratio 1",
    "delta2": "lever ratio 2",
    "delta3": "lever ratio 3",
    "delta4": "lever ratio 4",
    "l0": "centre distance",
    "rho": "sum of base radii",
    "P_full": "load at which contact spans the whole face",
    "S1": "driving-gear swing coupling",
    "S2": "driven-gear swing coupling",
    "Kt1": "driving-gear tilt stiffness",
    "Kt2": "driven-gear tilt stiffness",
    "Ct1": "driving-gear tilt damping",
    "Ct2": "driven-gear tilt damping",
    "dynamic_phi": "dynamic line-of-action angle (1 on, 0 fixed)",
    "harmonics": "relative amplitudes a_i of the stiffness waveform (a_1 = 1)",
    "harmonic_phases": "phases phi_i of the stiffness waveform, radians",
})
"""What each parameter is, read-only."""

SCALAR_NAMES: tuple[str, ...] = tuple(REFERENCE)
WAVEFORM_NAMES: tuple[str, ...] = ("harmonics", "harmonic_phases")
PARAM_NAMES: tuple[str, ...] = SCALAR_NAMES + WAVEFORM_NAMES
"""Every [`GearParams`][] field: the 31 scalar names of [`REFERENCE`][], in its order, then
the stiffness waveform's `"harmonics"` and `"harmonic_phases"`."""


def is_continuous(name: str) -> bool:
    """Whether `name` is a continuous parameter: a scalar field that a gradient or a
    continuation can move (every scalar field but the 0/1 switch `dynamic_phi`)."""
    return name in SCALAR_NAMES and name != "dynamic_phi"


CONTINUOUS_NAMES: tuple[str, ...] = tuple(n for n in SCALAR_NAMES if is_continuous(n))


def check_continuous(name: str, what: str = "name") -> str:
    """`name`, or a `ValueError` (naming the argument `what`) when it is not
    [`is_continuous`][]."""
    if not is_continuous(name):
        raise ValueError(f"{what} must be a scalar, continuous parameter ({', '.join(CONTINUOUS_NAMES)}), "
                         f"got {name!r}")  # fmt: skip
    return name

_NONNEGATIVE = (
    "K1", "Kb", "Kbxy", "Kt1", "Kt2",  # stiffness
    "xi", "Cb", "Cbxy", "Ct1", "Ct2",  # damping
    "M1", "M2", "Mb1", "Mb2", "Mb3", "Mb4",  # mass ratios
    "S1", "S2",
)  # fmt: skip
_POSITIVE = ("omega", "B", "l0", "rho", "P_full")
_UNIT_INTERVAL = ("delta1", "delta2", "delta3", "delta4")


def _is_traced(x: Any) -> bool:
    return isinstance(x, jax.core.Tracer)


def _describe(values: np.ndarray) -> str:
    return repr(values.item()) if values.size == 1 else f"array of shape {values.shape}"


def _check_values(name: str, value: Any) -> None:
    """Validate one concrete parameter value; raise `ValueError` naming it."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"parameter {name!r}: not a number ({value!r})") from e
    if arr.size == 0:
        raise ValueError(f"parameter {name!r}: empty array")
    if not np.all(np.isfinite(arr)):
        bad = arr[~np.isfinite(arr)].ravel()[0]
        raise ValueError(f"parameter {name!r} must be finite, got {float(bad)!r}")

    def fail(rule: str, bad: np.ndarray) -> None:
        raise ValueError(f"parameter {name!r} must be {rule}, got {float(bad.ravel()[0])!r}")

    if name in _POSITIVE and np.any(arr <= 0):
        fail("> 0", arr[arr <= 0])
    if name == "eps" and np.any(arr < 0):
        fail(">= 0", arr[arr < 0])
    if name in _NONNEGATIVE and np.any(arr < 0):
        fail(">= 0 (a negative stiffness, damping or mass ratio)", arr[arr < 0])
    if name in _UNIT_INTERVAL and np.any((arr < 0) | (arr > 1)):
        fail("in [0, 1]", arr[(arr < 0) | (arr > 1)])
    if name == "dynamic_phi" and np.any((arr != 0) & (arr != 1)):
        fail("0 or 1", arr[(arr != 0) & (arr != 1)])


class GearParams(eqx.Module):
    """The dimensionless parameters of the gear model, ``docs/model.md``'s table.

    Every field defaults to its reference value. Leaves may be arrays of a common
    batch shape, so that a batch of parameter points is one `GearParams`; the two
    waveform fields carry one trailing axis (the harmonic order).

    Values are checked when the object is built, before any work: unknown names,
    NaN or infinite values, `omega <= 0`, `B <= 0`, `eps < 0`, negative stiffness,
    damping or mass ratios, lever ratios outside [0, 1] and `rho >= l0` raise
    `ValueError` with the field and the offending value. Traced values (inside
    `jit`) are not checked.

    **Arguments:** any of the names of the model page (``docs/model.md``) (see `gearjax.PARAM_NAMES`), and

    - `harmonics`: relative amplitudes $a_i$ of the stiffness waveform
      $w(\\theta) = \\sum_i a_i \\cos(i\\theta + \\phi_i)$, $a_1 = 1$. Default `(1.0,)`,
      the single cosine of the reference model.
    - `harmonic_phases`: the phases $\\phi_i$, same length. Default `(0.0,)`.
    """

    omega: Array
    xi: Array
    K1: Array
    F_M: Array
    F_e: Array
    B: Array
    eps: Array
    Kb: Array
    Cb: Array
    Kbxy: Array
    Cbxy: Array
    M1: Array
    M2: Array
    Mb1: Array
    Mb2: Array
    Mb3: Array
    Mb4: Array
    delta1: Array
    delta2: Array
    delta3: Array
    delta4: Array
    l0: Array
    rho: Array
    P_full: Array
    S1: Array
    S2: Array
    Kt1: Array
    Kt2: Array
    Ct1: Array
    Ct2: Array
    dynamic_phi: Array
    harmonics: Array
    harmonic_phases: Array

    def __init__(self, **values: ArrayLike):
        unknown = sorted(set(values) - set(PARAM_NAMES))
        if unknown:
            raise ValueError(
                f"unknown parameter name(s) {', '.join(map(repr, unknown))}; "
                f"known names are: {', '.join(PARAM_NAMES)}"
            )
        merged = {**REFERENCE, "harmonics": (1.0,), "harmonic_phases": (0.0,)}
        merged.update(values)
        concrete = {k: v for k, v in merged.items() if not _is_traced(v)}
        for name, value in concrete.items():
            _check_values(name, value)
        _check_batch_shapes(concrete)
        if "rho" in concrete and "l0" in concrete:
            rho, l0 = np.broadcast_arrays(
                np.asarray(concrete["rho"], float), np.asarray(concrete["l0"], float)
            )
            if np.any(rho >= l0):
                i = np.argmax(rho >= l0)
                raise ValueError(
                    f"parameter 'rho' (sum of base radii, {float(rho.ravel()[i])!r}) must be "
                    f"< 'l0' (centre distance, {float(l0.ravel()[i])!r})"
                )
        for name in WAVEFORM_NAMES:
            v = merged[name]
            if not _is_traced(v) and np.ndim(v) == 0:
                raise ValueError(f"parameter {name!r} must have a harmonic axis")
        if not any(_is_traced(merged[n]) for n in WAVEFORM_NAMES):
            ha, hp = (np.shape(merged[n])[-1] for n in WAVEFORM_NAMES)
            if ha != hp:
                raise ValueError(
                    f"'harmonics' has {ha} entries but 'harmonic_phases' has {hp}"
                )
        for name, value in merged.items():
            setattr(self, name, value if _is_traced(value) else jnp.asarray(value))

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """The broadcast shape of the scalar fields (``()`` for one point)."""
        shapes = [jnp.shape(getattr(self, n)) for n in SCALAR_NAMES]
        shapes += [jnp.shape(getattr(self, n))[:-1] for n in WAVEFORM_NAMES]
        return tuple(np.broadcast_shapes(*shapes))

    def replace(self, **changes: ArrayLike) -> GearParams:
        """A copy with some fields changed (checked like the constructor)."""
        return GearParams(**{**self.to_dict(), **changes})

    def to_dict(self) -> dict[str, Array]:
        """All fields by name."""
        return {n: getattr(self, n) for n in PARAM_NAMES}

    def broadcast(self, batch_shape: tuple[int, ...]) -> GearParams:
        """Every field broadcast to `batch_shape` (waveform fields keep their axis)."""
        out = {}
        for n in SCALAR_NAMES:
            out[n] = jnp.broadcast_to(getattr(self, n), batch_shape)
        for n in WAVEFORM_NAMES:
            v = getattr(self, n)
            out[n] = jnp.broadcast_to(v, batch_shape + v.shape[-1:])
        return _unchecked(out)

    def __getitem__(self, index) -> GearParams:
        """One point (or a sub-batch) of a batched `GearParams`."""
        b = self.broadcast(self.batch_shape)
        return _unchecked({n: getattr(b, n)[index] for n in PARAM_NAMES})


def _check_batch_shapes(fields: dict[str, Any]) -> None:
    """Raise `ValueError` naming the fields whose batch shapes do not broadcast."""
    seen: list[tuple[str, tuple[int, ...]]] = []
    shape: tuple[int, ...] = ()
    for name, value in fields.items():
        s = np.shape(value)
        s = s[:-1] if name in WAVEFORM_NAMES else s
        if not s:
            continue
        try:
            shape = tuple(np.broadcast_shapes(shape, s))
        except ValueError:
            others = ", ".join(f"{n!r} {t}" for n, t in seen)
            raise ValueError(
                f"parameter {name!r} has batch shape {s}, which does not broadcast with {others}"
            ) from None
        seen.append((name, s))


def _unchecked(fields: dict[str, Any]) -> GearParams:
    """Build a `GearParams` from trusted fields without re-validating them."""
    obj = object.__new__(GearParams)
    for n in PARAM_NAMES:
        object.__setattr__(obj, n, fields[n])
    return obj


def default_state(params: GearParams, dtype=None) -> Float[Array, "*batch 34"]:
    """``docs/model.md``'s initial state: engaged at rest, every entry zero but X = B + F_M."""
    if _is_traced(params.B) or _is_traced(params.F_M):
        x0 = jnp.broadcast_to(jnp.asarray(params.B + params.F_M, dtype=dtype), params.batch_shape)
        y0 = jnp.zeros(x0.shape + (N_STATE,), dtype=x0.dtype)
        return y0.at[..., 0].set(x0)
    # Concrete values: in NumPy, as eager jnp operations would each compile a program.
    dtype = jnp.dtype(dtype) if dtype is not None else jnp.result_type(float)
    y0 = np.zeros(params.batch_shape + (N_STATE,), dtype=dtype)
    y0[..., 0] = np.asarray(params.B, dtype) + np.asarray(params.F_M, dtype)
    return jnp.asarray(y0)


def _abs_e(u, eps):
    """$\\sqrt{u^2 + \\epsilon^2}$, exactly $|u|$ (with a finite gradient) at eps = 0."""
    smooth = eps > 0
    return jnp.where(smooth, jnp.sqrt(jnp.where(smooth, u * u + eps * eps, 1.0)), jnp.abs(u))


def _max0_e(u, eps):
    return 0.5 * (u + _abs_e(u, eps))


def _min0_e(u, eps):
    return 0.5 * (u - _abs_e(u, eps))


def backlash(lam, B, eps):
    """The (smoothed) backlash function $f(\\lambda)$ of paper Eq. (15)."""
    return _max0_e(lam - B, eps) + _min0_e(lam + B, eps)


def backlash_potential(lam, B, eps):
    """$V(\\lambda) = \\int_0^\\lambda f$, the mesh potential of the model page (``docs/model.md``) deviation 1."""

    def A(u):  # antiderivative of sqrt(u^2 + eps^2)
        r = _abs_e(u, eps)
        tail = jnp.where(eps > 0, eps * eps * jnp.arcsinh(u / jnp.where(eps > 0, eps, 1.0)), 0.0)
        return 0.5 * (u * r + tail)

    return 0.5 * lam * lam + 0.5 * (A(lam - B) - A(lam + B) + 2.0 * A(B))


def _safe_sqrt(a):
    pos = a > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, a, 1.0)), 0.0)


def loa_angle(q, params: GearParams):
    """Sine and cosine of the line-of-action angle $\\varphi$ (paper Eqs. 9-11).

    With `dynamic_phi = 1`, $\\varphi = \\arccos(\\rho/\\ell) - \\mathrm{atan2}(dY, l_0 + dX)$,
    computed without inverse trigonometry: the sine and cosine of both angles follow
    algebraically from the centre-line vector. With `dynamic_phi = 0`,
    $\\varphi = \\arccos(\\rho / l_0)$.
    """
    dX = q[9] - q[1]
    dY = q[10] - q[2]
    lx = params.l0 + dX
    ell2 = lx * lx + dY * dY
    # cos, sin of arccos(rho / ell) are rho / ell and r / ell, r = sqrt(ell^2 - rho^2);
    # cos, sin of atan2(dY, l0 + dX) are lx / ell and dY / ell.
    r = _safe_sqrt(ell2 - params.rho * params.rho)
    inv = 1.0 / ell2
    s_dyn = (r * lx - params.rho * dY) * inv
    c_dyn = (params.rho * lx + r * dY) * inv
    c_fix = params.rho / params.l0
    s_fix = _safe_sqrt(1.0 - c_fix * c_fix)
    dyn = params.dynamic_phi != 0
    return jnp.where(dyn, s_dyn, s_fix), jnp.where(dyn, c_dyn, c_fix)


def stiffness_waveform(theta, params: GearParams):
    """$w(\\theta) = \\sum_i a_i \\cos(i\\theta + \\phi_i)$; the single cosine by default."""
    return _waveform(jnp.sin(theta), jnp.cos(theta), params)


def waveform_coefficients(params: GearParams):
    """$(a_i\\cos\\phi_i, a_i\\sin\\phi_i)$: the stiffness waveform in the form that the
    integrators evaluate (computed once per solve, not at every stage)."""
    a, ph = params.harmonics, params.harmonic_phases
    return a * jnp.cos(ph), a * jnp.sin(ph)


def _waveform(sin_t, cos_t, params: GearParams, wave=None):
    """The stiffness waveform from $\\sin\\theta$, $\\cos\\theta$: the harmonics follow by
    complex multiplication, so no trigonometric function is evaluated."""
    wc, ws = waveform_coefficients(params) if wave is None else wave
    w = wc[..., 0] * cos_t - ws[..., 0] * sin_t
    ck, sk = cos_t, sin_t
    for k in range(1, wc.shape[-1]):
        ck, sk = ck * cos_t - sk * sin_t, sk * cos_t + ck * sin_t
        w = w + wc[..., k] * ck - ws[..., k] * sk
    return w


def mesh_force(tau, y, params: GearParams, model: str = "full"):
    """Mesh deflection $\\lambda$, its rate and the mesh force $P$ (the model page (``docs/model.md``); a
    `model` with [`PAPER_VARIANTS`][] gives the paper's printed forms).

    **Returns:** `(lam, dlam, P, s, c)`, with `s, c` the sine and cosine of the LOA angle.
    """
    theta = params.omega * tau
    return _mesh_force(y, params, jnp.sin(theta), jnp.cos(theta), None, model)


def mesh_deflection(
    y: Float[ArrayLike, "*batch 34"], params: GearParams, model: str = "full"
) -> Float[Array, "*batch"]:
    """The mesh deflection $\\lambda$ along the line of action, of states laid out as
    `(*batch, 34)` (results, such as Poincare samples): Eq. (12) of Jin et al. 2022 with
    the sign of the model page (``docs/model.md``) deviation 1, at the dynamic LOA angle,
    or, with a `model` of the `"paper-sign"` variant, the paper's printed sign (the
    $\\lambda$ that model integrates). Only the geometry of `params` enters (`l0`, `rho`,
    `dynamic_phi`); it broadcasts against the batch."""
    _, on = parse_model(model)
    y = jnp.moveaxis(jnp.asarray(y), -1, 0)
    q = y[:N_DOF]
    s, c = loa_angle(q, params)
    cy = -c if "paper-sign" in on else c
    return (q[1] - q[9]) * s + (q[2] - q[10]) * cy + q[0]


def backlash_slope(lam, B, eps):
    """$f'(\\lambda)$, the slope of the (smoothed) backlash function: 1 in contact, 0
    with the teeth apart (the `"paper-damping"` variant's $\\dot f = f'\\dot\\lambda$)."""

    def step(u):  # d/du max0_e(u) = (1 + u / abs_e(u)) / 2, with 0 / 0 read as 1/2
        r = _abs_e(u, eps)
        return 0.5 * (1.0 + jnp.where(r > 0, u / jnp.where(r > 0, r, 1.0), 0.0))

    return step(lam - B) + 1.0 - step(lam + B)


#: $a_i$, $\\phi_i$ of the parabolic stiffness's first 8 harmonics at [`PAPER_CONTACT_RATIO`][]:
#: `gearjax.mesh_stiffness_harmonics(1.672, 8)` (the model sits below the design module,
#: so the numbers are written out here; `tests/test_paper_variants.py` compares them).
PAPER_HARMONICS = (
    (1.0, 0.4285061531974588, 0.004369499103351106, 0.21767447485731414, 0.18041314091579747,
     0.011638868001642879, 0.11851202062319485, 0.11613316872814858),
    (0.0, 3.1415926535897913, 3.141592653589718, -2.9094646189298464e-15, 3.1415926535897873,
     2.970820755014532e-14, 4.83921179854181e-15, -3.141592653589785),
)  # fmt: skip


@functools.cache
def _paper_wave(dtype):
    a, ph = (np.asarray(x) for x in PAPER_HARMONICS)
    return np.asarray(a * np.cos(ph), dtype), np.asarray(a * np.sin(ph), dtype)


def _mesh_force(y, params: GearParams, sin_t, cos_t, wave, model: str):
    base, on = parse_model(model)
    q, v = y[:N_DOF], y[N_DOF:]
    s, c = loa_angle(q, params)
    # docs/model.md deviation 1: + (Y1 - Y2) c; the paper's Eq. (12) has - (Y1 - Y2) c
    cy = -c if "paper-sign" in on else c
    lam = (q[1] - q[9]) * s + (q[2] - q[10]) * cy + q[0]
    dlam = (v[1] - v[9]) * s + (v[2] - v[10]) * cy + v[0]
    if "paper-harmonics" in on:
        wc, ws = _paper_wave(jnp.result_type(sin_t).name)
        w = _waveform(sin_t, cos_t, None, (jnp.asarray(wc), jnp.asarray(ws)))
    else:
        w = _waveform(sin_t, cos_t, params, wave)
    K = 1.0 + params.K1 * w
    if "paper-damping" in on:  # Eqs. (14) and (16): c(t) = xi K(tau) on d f(lam) / dt
        P = K * (backlash(lam, params.B, params.eps) + params.xi * backlash_slope(lam, params.B, params.eps) * dlam)
    else:
        P = K * backlash(lam, params.B, params.eps) + params.xi * dlam
    return lam, dlam, P, s, c


def _cast(params: GearParams, dtype) -> GearParams:
    return jax.tree.map(lambda a: jnp.asarray(a, dtype=dtype), params)


def vector_field(
    tau: Float[ArrayLike, ""], y: Float[Array, "34"], params: GearParams, model: str = "full"
) -> Float[Array, "34"]:
    """The right-hand side $y' = F(\\tau, y)$ of the 34-entry state of the model page (``docs/model.md``).

    Pure JAX: works under `jit`, `vmap` and `grad`, in float64 and float32 (the
    parameters are cast to the dtype of `y`). Eq. (36) of Jin et al. 2022 for the
    torsion, Eq. (28) for the rest, with the sign of the y-term of Eq. (12) corrected
    (the model page (``docs/model.md``) deviation 1). It also takes a batch laid out as `(34, *batch)` with
    parameters of shape `batch`, without `vmap`.

    **Arguments:**

    - `tau`: dimensionless time $\\omega_n t$.
    - `y`: the state, positions then velocities in ``docs/model.md``'s order.
    - `params`: one parameter point (scalar leaves).
    - `model`: `"full"` (default), `"bending-torsion"` or `"torsional"` (see
      `gearjax.MODELS`): a reduction holds DOFs at zero. Their entries of `y` are read
      as zero and their derivatives are zero, so the state keeps its 34 entries. A
      model may add the paper's printed equations where the model page (``docs/model.md``) corrects them
      ([`PAPER_VARIANTS`][]: `"paper"`, `"full+paper-sign"`, ..., or a [`PaperVariant`][]).

    **Returns:** the 34 derivatives: velocities, then accelerations.
    """
    p = _cast(params, y.dtype)
    theta = p.omega * jnp.asarray(tau, dtype=y.dtype)
    return phase_vector_field(y, p, jnp.sin(theta), jnp.cos(theta), None, model)


def phase_vector_field(y, p: GearParams, sin_t, cos_t, wave, model: str):
    """[`vector_field`][] with the forcing phase given as $\\sin(\\omega\\tau)$ and
    $\\cos(\\omega\\tau)$ (the integrators advance it by rotation). `p` must already
    have the dtype of `y`; `wave` is `waveform_coefficients(p)`, computed once; `model`
    is static (a Python string): a reduction is a mask applied here, so that every
    integrator built on this function integrates the same reduced equations."""
    held = held_dofs(model)
    y = hold_state(y, model)
    q, v = y[:N_DOF], y[N_DOF:]
    _, _, P, s, c = _mesh_force(y, p, sin_t, cos_t, wave, model)
    xi = p.xi

    # Torsion, paper Eq. (36).
    aX = p.F_M + p.F_e * p.omega**2 * sin_t - P

    # Shaft deflection at the gears (paper Eq. 8) and shaft forces.
    D1x = q[1] - p.delta1 * q[5] - p.delta2 * q[3]
    D1y = q[2] - p.delta1 * q[6] - p.delta2 * q[4]
    D2x = q[9] - p.delta3 * q[13] - p.delta4 * q[11]
    D2y = q[10] - p.delta3 * q[14] - p.delta4 * q[12]
    dD1x = v[1] - p.delta1 * v[5] - p.delta2 * v[3]
    dD1y = v[2] - p.delta1 * v[6] - p.delta2 * v[4]
    dD2x = v[9] - p.delta3 * v[13] - p.delta4 * v[11]
    dD2y = v[10] - p.delta3 * v[14] - p.delta4 * v[12]
    xCb = xi * p.Cb
    G1x = p.Kb * D1x + xCb * dD1x
    G1y = p.Kb * D1y + xCb * dD1y
    G2x = p.Kb * D2x + xCb * dD2x
    G2y = p.Kb * D2y + xCb * dD2y

    aX1 = p.M1 * (-P * s - G1x)
    aY1 = p.M1 * (-P * c - G1y)
    aX2 = p.M2 * (P * s - G2x)
    aY2 = p.M2 * (P * c - G2y)

    xCbxy = xi * p.Cbxy

    def bearing(Mb, delta, G, i):
        return Mb * (delta * G - p.Kbxy * q[i] - xCbxy * v[i])

    aXb1 = bearing(p.Mb1, p.delta2, G1x, 3)
    aYb1 = bearing(p.Mb1, p.delta2, G1y, 4)
    aXb2 = bearing(p.Mb2, p.delta1, G1x, 5)
    aYb2 = bearing(p.Mb2, p.delta1, G1y, 6)
    aXb3 = bearing(p.Mb3, p.delta4, G2x, 11)
    aYb3 = bearing(p.Mb3, p.delta4, G2y, 12)
    aXb4 = bearing(p.Mb4, p.delta3, G2x, 13)
    aYb4 = bearing(p.Mb4, p.delta3, G2y, 14)

    # Swing from the nonuniformly distributed load (paper Eqs. 1-5, docs/model.md dev. 5).
    eps = p.eps
    u = _safe_sqrt(_abs_e(P, eps) / p.P_full)
    m1u = u - _max0_e(u - 1.0, eps)
    Md = P * (0.5 - 0.4 * m1u)
    athx1 = -p.Kt1 * q[7] - p.Ct1 * v[7] - p.S1 * Md * c
    athy1 = -p.Kt1 * q[8] - p.Ct1 * v[8] - p.S1 * Md * s
    athx2 = -p.Kt2 * q[15] - p.Ct2 * v[15] + p.S2 * Md * c
    athy2 = -p.Kt2 * q[16] - p.Ct2 * v[16] + p.S2 * Md * s

    acc = (aX, aX1, aY1, aXb1, aYb1, aXb2, aYb2, athx1, athy1,
           aX2, aY2, aXb3, aYb3, aXb4, aYb4, athx2, athy2)  # fmt: skip
    if held:  # the reduction: the held DOFs neither move nor accelerate
        acc = tuple(jnp.zeros_like(aX) if i in held else a for i, a in enumerate(acc))
    if isinstance(y, tuple):  # the state as 34 separate arrays (the fast batched layout)
        return tuple(v) + acc
    return jnp.concatenate([v, jnp.stack(jnp.broadcast_arrays(*acc))])


def energy(y: Float[Array, "*batch 34"], params: GearParams) -> Float[Array, "*batch"]:
    """The conserved energy of the model page (``docs/model.md``) deviation 1 (no swing terms).

    It is conserved when `xi = Cb = Cbxy = 0`, `F_M = F_e = K1 = 0` and
    `dynamic_phi = 0`; otherwise it is just a diagnostic.
    """
    p = params
    q, v = y[..., :N_DOF], y[..., N_DOF:]
    s, c = math.sqrt(1.0 - (float(p.rho) / float(p.l0)) ** 2), float(p.rho) / float(p.l0)
    lam = (q[..., 1] - q[..., 9]) * s + (q[..., 2] - q[..., 10]) * c + q[..., 0]
    kin = 0.5 * v[..., 0] ** 2
    kin += (v[..., 1] ** 2 + v[..., 2] ** 2) / (2 * p.M1)
    kin += (v[..., 9] ** 2 + v[..., 10] ** 2) / (2 * p.M2)
    for Mb, (i, j) in zip((p.Mb1, p.Mb2, p.Mb3, p.Mb4), ((3, 4), (5, 6), (11, 12), (13, 14))):
        kin += (v[..., i] ** 2 + v[..., j] ** 2) / (2 * Mb)
    D1x = q[..., 1] - p.delta1 * q[..., 5] - p.delta2 * q[..., 3]
    D1y = q[..., 2] - p.delta1 * q[..., 6] - p.delta2 * q[..., 4]
    D2x = q[..., 9] - p.delta3 * q[..., 13] - p.delta4 * q[..., 11]
    D2y = q[..., 10] - p.delta3 * q[..., 14] - p.delta4 * q[..., 12]
    pot = backlash_potential(lam, p.B, p.eps)
    pot += 0.5 * p.Kb * (D1x**2 + D1y**2 + D2x**2 + D2y**2)
    bear = sum(q[..., i] ** 2 for i in (3, 4, 5, 6, 11, 12, 13, 14))
    pot += 0.5 * p.Kbxy * bear
    return kin + pot


# What this module defined, as it ends its import: the fused kernels keep their traced step
# on disk only while every name here is what it defined (`gearjax._kernel._source`).
_AS_DEFINED = dict(globals())
