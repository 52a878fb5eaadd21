"""The layout of a packed batch: blocks of `W` lanes, the state rows and the constants."""

from __future__ import annotations

import dataclasses
import math
import os
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .. import _model, _observe, _rk4
from .._model import N_STATE

#: Lanes per block: LLVM vectorises the inner loop over a block (16 lanes, that is
#: four AVX2 vectors of float64, or two of float32).
W = int(os.environ.get("GEARJAX_KERNEL_WIDTH", "16"))
N_ROWS_STATE = N_STATE + 2


def model_step(y, args, model: str = "full"):
    """One RK4 step of the gear model, phase included: `y` is `(36, ...)` (the state,
    then $\\cos\\theta$, $\\sin\\theta$), `args = (params, wave, ch, sh, h)` with leaves of
    the trailing shape. The one-lane case (`y` of shape `(36,)`) is what the kernel is
    generated from; the batched case is [`reference_step`][]."""
    p, wave, ch, sh, h = args

    def f(y, s, c):
        return _model.phase_vector_field(y, p, s, c, wave, model)

    y1, c1, s1 = _rk4.phase_step(f, y[:N_STATE], h, y[N_STATE], y[N_STATE + 1], ch, sh)
    return jnp.concatenate([y1, jnp.stack([c1, s1])])


def observed_model_step(y, args, model: str = "full"):
    """[`model_step`][], then `gearjax._observe.observe` of the new state on the rows
    after the 36 (the accumulators): `y` is `(36 + _observe.N_ROWS, ...)`."""
    p, wave, _, _, _ = args
    y1 = model_step(y[:N_ROWS_STATE], args, model)
    acc = _observe.observe(y1[:N_STATE], y1[N_STATE + 1], y1[N_STATE], y[N_ROWS_STATE:], p, wave, model)
    return jnp.concatenate([y1, acc])


@dataclasses.dataclass(frozen=True)
class Layout:
    """Where each argument of [`model_step`][] lives in the packed constants.

    **Fields:**

    - `treedef`: the pytree structure of `(params, wave, ch, sh, h)`.
    - `shapes`: each leaf's per-lane shape, in `jax.tree.flatten` order.
    - `dtype`: the dtype of the state and of every leaf.
    - `model`: the model the kernel steps (`"full"`, or the full model with the
      paper's printed equations, `gearjax.PAPER_VARIANTS`).
    """

    treedef: Any
    shapes: tuple[tuple[int, ...], ...]
    dtype: str
    model: str = "full"

    @staticmethod
    def of(args, model: str = "full") -> Layout:
        """The layout of a batch of step arguments (leaves with a leading lane axis)."""
        leaves, treedef = jax.tree.flatten(args)
        dtypes = {jnp.dtype(leaf.dtype).name for leaf in leaves}
        if len(dtypes) != 1:
            raise ValueError(f"the step's arguments must share one dtype, got {sorted(dtypes)}")
        return Layout(treedef, tuple(tuple(leaf.shape[1:]) for leaf in leaves), dtypes.pop(), model)

    @property
    def offsets(self) -> tuple[int, ...]:
        out, r = [], 0
        for s in self.shapes:
            out.append(r)
            r += math.prod(s)
        return tuple(out)

    @property
    def rows(self) -> int:
        """Rows of the packed constants: every leaf element, then the step count."""
        return sum(math.prod(s) for s in self.shapes) + 1

    def constants(self, args, n):
        """Pack step arguments (leaves `(lanes, ...)`, `lanes` a multiple of `W`) and
        the per-lane step count `n` into `(lanes // W, rows, W)`."""
        leaves = jax.tree.leaves(args)
        lanes = n.shape[0]
        dt = jnp.dtype(self.dtype)
        rows = [jnp.broadcast_to(leaf, (lanes,) + s).reshape(lanes, -1).T.astype(dt)
                for leaf, s in zip(leaves, self.shapes)]  # fmt: skip
        rows.append(n.astype(dt)[None])
        return pack(jnp.concatenate(rows))

    def arguments(self, C):
        """The inverse of [`constants`][] on unpacked rows `(rows, lanes)`: `(args, n)`."""
        lanes = C.shape[1]
        leaves = [C[o : o + math.prod(s)].T.reshape((lanes,) + s) for o, s in zip(self.offsets, self.shapes)]
        return jax.tree.unflatten(self.treedef, leaves), C[-1]


def layout_for(params, wave, dtype, model: str = "full") -> Layout:
    """The layout of the fused step for a batch of `params` (`(lanes,)` leaves)."""
    dt = jnp.dtype(dtype)
    z = np.zeros((1,), dt)
    one = jax.tree.map(lambda a: np.zeros((1,) + np.shape(a)[1:], dt), (params, wave))
    return Layout.of((*one, z, z, z), model)


def pack(rows):
    """`(rows, lanes)` -> `(lanes // W, rows, W)`; `lanes` must be a multiple of `W`."""
    r, n = rows.shape
    return rows.reshape(r, n // W, W).transpose(1, 0, 2)


def unpack(packed):
    """The inverse of [`pack`][]: `(blocks, rows, W)` -> `(rows, blocks * W)`."""
    nb, r, _ = packed.shape
    return packed.transpose(1, 0, 2).reshape(r, nb * W)


def constants(p, wave, ch, sh, h, n):
    """The packed constants of a batch whose lanes are a multiple of `W`: `p` a
    GearParams with `(lanes,)` leaves (of the state's dtype), `wave` its waveform
    coefficients, the rotation `ch, sh`, step `h` and step count `n` per lane."""
    lay = layout_for(p, wave, h.dtype)
    return lay.constants((p, wave, ch, sh, h), n)
