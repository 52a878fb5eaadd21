"""The fused CPU step: one RK4 step of a whole batch as a single compiled loop, derived
from the model's jaxpr.

XLA's CPU backend splits the RK4 step into about 130 loop fusions, each of which
writes a vector the size of the batch to memory (``docs/performance.md``). This package
generates the same step as one loop over the lanes: it traces the one-lane step
([`model_step`][]: `gearjax._rk4.phase_step` over `gearjax._model.phase_vector_field`)
with `jax.make_jaxpr`, writes the jaxpr out as scalar numba source (`._emit`), compiles
it with numba (LLVM vectorises the loop across lanes) and hands it to XLA as an FFI
custom call (`._ffi`, the checked boundary). Nothing of the physics is written here: a
change to `_model.py` changes the generated source, whose hash names the kernel, so the
cache cannot serve a stale one. The same emitter generates the tangent step (the JVP of
the step applied to `m` tangent vectors at once), which is `fused_step`'s JVP rule and
what [`tangent_step`][] runs.

Layout. A batch is cut into blocks of `W` lanes ("array of structures of arrays"):

- the state is `(blocks, 36, W)`: the 34 state entries, then $\\cos\\theta$, $\\sin\\theta$
  of the forcing phase; with `m` tangents, `(blocks, 36 (1 + m), W)`, the tangent
  rows after the state, row `36 + 36 j + i` holding entry `i` of tangent `j`;
- the constants are `(blocks, rows, W)`: the leaves of the step's arguments
  `(params, waveform_coefficients(params), cos(omega h / 2), sin(omega h / 2), h)` in
  the order `jax.tree.flatten` gives them, each leaf's per-lane elements in C order
  (a [`Layout`][]), then the lane's step count $n$.

A lane whose step count is reached (`step index >= n`) is copied unchanged, so each
point takes exactly its own number of steps whatever batch it is in.

Generated modules go to ``$GEARJAX_KERNEL_DIR`` (default
``$XDG_CACHE_HOME/gearjax/kernels``), named by the hash of their source; numba caches
their machine code beside them.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib.util
import math
import os
import sys
import tempfile
import threading
import warnings
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .. import _model, _rk4
from .._model import N_STATE
from . import _ffi
from ._emit import Emitter, Unsupported

#: Lanes per block: LLVM vectorises the inner loop over a block (16 lanes, that is
#: four AVX2 vectors of float64, or two of float32).
W = int(os.environ.get("GEARJAX_KERNEL_WIDTH", "16"))
N_ROWS_STATE = N_STATE + 2


class KernelUnavailable(Exception):
    """The fused kernel cannot be used here (see the message); gearjax uses the JAX step."""


def available() -> bool:
    """Whether numba, which compiles the fused kernel, is importable (the backend is
    checked by `gearjax._integrate.resolve_kernel`)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


# ----------------------------------------------------------------------------------
# The step being fused, and the layout of its arguments.


def model_step(y, args):
    """One RK4 step of the gear model, phase included: `y` is `(36, ...)` (the state,
    then $\\cos\\theta$, $\\sin\\theta$), `args = (params, wave, ch, sh, h)` with leaves of
    the trailing shape. The one-lane case (`y` of shape `(36,)`) is what the kernel is
    generated from; the batched case is [`reference_step`][]."""
    p, wave, ch, sh, h = args

    def f(y, s, c):
        return _model.phase_vector_field(y, p, s, c, wave)

    y1, c1, s1 = _rk4.phase_step(f, y[:N_STATE], h, y[N_STATE], y[N_STATE + 1], ch, sh)
    return jnp.concatenate([y1, jnp.stack([c1, s1])])


@dataclasses.dataclass(frozen=True)
class Layout:
    """Where each argument of [`model_step`][] lives in the packed constants.

    **Fields:**

    - `treedef`: the pytree structure of `(params, wave, ch, sh, h)`.
    - `shapes`: each leaf's per-lane shape, in `jax.tree.flatten` order.
    - `dtype`: the dtype of the state and of every leaf.
    """

    treedef: Any
    shapes: tuple[tuple[int, ...], ...]
    dtype: str

    @staticmethod
    def of(args) -> Layout:
        """The layout of a batch of step arguments (leaves with a leading lane axis)."""
        leaves, treedef = jax.tree.flatten(args)
        dtypes = {jnp.dtype(leaf.dtype).name for leaf in leaves}
        if len(dtypes) != 1:
            raise ValueError(f"the step's arguments must share one dtype, got {sorted(dtypes)}")
        return Layout(treedef, tuple(tuple(leaf.shape[1:]) for leaf in leaves), dtypes.pop())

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


def layout_for(params, wave, dtype) -> Layout:
    """The layout of the fused step for a batch of `params` (`(lanes,)` leaves)."""
    dt = jnp.dtype(dtype)
    z = np.zeros((1,), dt)
    one = jax.tree.map(lambda a: np.zeros((1,) + np.shape(a)[1:], dt), (params, wave))
    return Layout.of((*one, z, z, z))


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


# ----------------------------------------------------------------------------------
# Kernels: a primal step, or a step of the state and m tangent vectors.


@dataclasses.dataclass(frozen=True)
class Spec:
    """Which kernel: `m = 0` the step; `m >= 1` the step of the state and `m` tangent
    vectors of it; `const_tangents` adds the constants' tangent (one per tangent
    vector, `m = 1`) as a second input, for `fused_step`'s JVP rule."""

    layout: Layout
    m: int = 0
    const_tangents: bool = False

    @property
    def state_rows(self) -> int:
        return N_ROWS_STATE * (1 + self.m)

    @property
    def buffer_rows(self) -> tuple[int, ...]:
        c = self.layout.rows
        return (self.state_rows, c, c) if self.const_tangents else (self.state_rows, c)

    @property
    def tag(self) -> str:
        return "step" if self.m == 0 else f"tangent{self.m}" + ("c" if self.const_tangents else "")


def traced(spec: Spec):
    """The jaxpr the kernel of `spec` is generated from (one lane)."""
    lay = spec.layout
    dt = jnp.dtype(lay.dtype)
    y = jax.ShapeDtypeStruct((N_ROWS_STATE,), dt)
    leaves = [jax.ShapeDtypeStruct(s, dt) for s in lay.shapes]

    def primal(y, leaves):
        return model_step(y, jax.tree.unflatten(lay.treedef, leaves))

    if spec.m == 0:
        return jax.make_jaxpr(primal)(y, leaves)
    V = jax.ShapeDtypeStruct((N_ROWS_STATE, spec.m), dt)
    if spec.const_tangents:
        if spec.m != 1:
            raise ValueError("constant tangents are generated for one tangent vector")

        def f(y, V, leaves, dleaves):
            out, dout = jax.jvp(primal, (y, leaves), (V[:, 0], dleaves))
            return out, dout[:, None]

        return jax.make_jaxpr(f)(y, V, leaves, leaves)

    def g(y, V, leaves):
        pairs = [jax.jvp(lambda y: primal(y, leaves), (y,), (V[:, j],)) for j in range(spec.m)]
        return pairs[0][0], jnp.stack([d for _, d in pairs], axis=1)

    return jax.make_jaxpr(g)(y, V, leaves)


_TRACED: dict = {}


def _model_objects() -> tuple:
    """What the traced step depends on: every object in the model's modules (a
    monkeypatched function changes it)."""
    return tuple((m.__name__, k, v) for m in (_model, _rk4) for k, v in vars(m).items()) + (model_step,)


def traced_text(spec: Spec) -> str:
    """`str(traced(spec))`, the key of the generated source, traced once per process
    for each spec and state of the model's modules (tracing the tangent step and
    printing its jaxpr take about half a second, and every call site asks).

    The cache is keyed by the objects' ids, and each entry holds the objects
    themselves, so that no id in a live key can be reused by a new object (a patched
    function made after an earlier patch was collected would otherwise hit the old
    entry)."""
    objects = _model_objects()
    key = (spec, tuple((name, k, id(v)) for name, k, v in objects[:-1]) + (id(objects[-1]),))
    if key not in _TRACED:
        _TRACED[key] = (_outside_traces(lambda: str(traced(spec))), objects)
    return _TRACED[key][0]


def _names(prefix, shape):
    out = np.empty(shape, dtype=object)
    for k, i in enumerate(np.ndindex(shape)):
        out[i] = f"{prefix}{k}"
    return out


_HELPERS = '''

@njit(inline="always")
def _fmax(a, b):
    return a if (a > b or a != a) else b


@njit(inline="always")
def _fmin(a, b):
    return a if (a < b or a != a) else b

'''


def step_source(spec: Spec) -> str:
    """The numba source of the kernel `step(Y, C, [dC,] it, Yo, nblk)` of `spec`."""
    lay = spec.layout
    jaxpr = traced(spec)
    em = Emitter()
    ns = spec.state_rows
    y_names = _names("y", (N_ROWS_STATE,))
    inputs = [y_names]
    state_in = list(y_names)
    if spec.m:
        v_names = _names("t", (N_ROWS_STATE, spec.m))
        inputs.append(v_names)
        state_in += list(v_names.ravel())  # row 36 + i * m + j
    const_inputs = [_names(f"c{k}_", s) for k, s in enumerate(lay.shapes)]
    if spec.const_tangents:
        const_inputs += [_names(f"d{k}_", s) for k, s in enumerate(lay.shapes)]
    inputs += const_inputs
    outs = em.run(jaxpr, inputs)
    out_names = list(outs[0].ravel()) + (list(outs[1].ravel()) if spec.m else [])
    assert len(out_names) == ns
    body = em.live_lines(out_names)
    used = em.inputs_used([n for x in const_inputs for n in x.ravel()], out_names)
    nc = lay.rows
    nrow = nc - 1
    args = "Y, C, dC, it, K, Yo, nblk" if spec.const_tangents else "Y, C, it, K, Yo, nblk"
    L = [
        "@njit(cache=True, boundscheck=False, error_model='numpy', fastmath={'contract'})",
        f"def step({args}):",
        f"    Z = np.empty({ns * W}, DTYPE)",
        "    for blk in range(nblk):",
        f"        yb = blk * {ns * W}",
        f"        cb = blk * {nc * W}",
        # a block whose lanes have all taken their steps is copied, not computed
        f"        n_blk = C[cb + {nrow * W}]",
        f"        for l in range(1, {W}):",
        f"            n_blk = max(n_blk, C[cb + {nrow * W} + l])",
        # The block takes its K steps before the next block: its state and constants stay
        # in the L1 cache between steps. Each step reads a copy of the block (Z) and
        # writes the output, so that the loop over the W lanes (contiguous rows) reads
        # and writes different arrays and vectorises.
        f"        for j in range({ns * W}):",
        "            Yo[yb + j] = Y[yb + j]",
        "        for _s in range(K):",
        "            _it = it + _s",
        "            if _it >= n_blk:",  # every lane of the block has taken its steps
        "                break",
        f"            for j in range({ns * W}):",
        "                Z[j] = Yo[yb + j]",
        f"            for l in range({W}):",
    ]
    inner = [f"active = _it < C[cb + {nrow * W} + l]"]
    inner += [f"{name} = Z[{r * W} + l]" for r, name in enumerate(state_in)]
    for buf, prefix in (("C", "c"), ("dC", "d")) if spec.const_tangents else (("C", "c"),):
        for k, (o, s) in enumerate(zip(lay.offsets, lay.shapes)):
            for e in range(math.prod(s)):
                name = f"{prefix}{k}_{e}"
                if name in used:
                    inner.append(f"{name} = {buf}[cb + {(o + e) * W} + l]")
    inner += body
    inner += [f"Yo[yb + {r * W} + l] = {o} if active else {i}" for r, (o, i) in enumerate(zip(out_names, state_in))]
    head = [
        f'"""Generated by gearjax._kernel from the jaxpr of the model step: {spec.tag}, {lay.dtype}. Do not edit."""',
        "import numpy as np",
        "from llvmlite import ir",
        "from numba import carray, cfunc, njit, types",
        "from numba.core import cgutils",
        "from numba.extending import intrinsic",
        "",
        f"W = {W}",
        f"DTYPE = np.{lay.dtype}",
        f"ONE = np.{lay.dtype}(1.0)",
        *[f"{k} = {v}" for k, v in em.constants.items()],
    ]
    return "\n".join(head) + _HELPERS + "\n".join(L + ["                " + line for line in inner]) + "\n"


def module_source(spec: Spec) -> str:
    """The whole generated module: the step, then the checked FFI handler."""
    return step_source(spec) + "\n" + _ffi.handler_source(spec.buffer_rows, spec.layout.dtype, W)


def _kernel_dir() -> Path:
    root = os.environ.get("GEARJAX_KERNEL_DIR")
    if root is None:
        root = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "gearjax" / "kernels"
    path = Path(root)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".write-test-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError:
        path = Path(tempfile.gettempdir()) / f"gearjax-kernels-{os.getuid()}"
        path.mkdir(parents=True, exist_ok=True)
    return path


@functools.cache
def _header_checked() -> None:
    _ffi.check_header()


@functools.cache
def _compile(src: str, tag: str):
    """Write, import (numba compiles or loads from its cache) and register one module."""
    digest = hashlib.sha1(src.encode()).hexdigest()[:16]
    name = f"gearjax_{tag}_{digest}"
    path = _kernel_dir() / f"{name}.py"
    if not path.exists() or path.read_text() != src:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(src)
        os.replace(tmp, path)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    jax.ffi.register_ffi_target(name, jax.ffi.pycapsule(module.handler.address), platform="cpu")
    return name, module


# The in-memory cache is keyed by the jaxpr's text, so that a model changed in this
# process (a patched `_model`) gets a new kernel.
_SOURCES: dict[tuple[Spec, str], str] = {}


def _outside_traces(fn, *args):
    """`fn(*args)` in a fresh thread: JAX's tracing state is per thread, so the kernel's
    generation and first-use check run eagerly even when the first use is inside `jit`."""
    box = {}

    def run():
        try:
            box["value"] = fn(*args)
        except BaseException as e:  # noqa: BLE001 - re-raised in the caller's thread
            box["error"] = e

    t = threading.Thread(target=run, name="gearjax-kernel")
    t.start()
    t.join()
    if "error" in box:
        raise box["error"]
    return box["value"]


def load(spec: Spec):
    """The registered kernel of `spec`: `(target name, module)`. Raises
    [`KernelUnavailable`][] when the header does not match the FFI mirrors or the
    jaxpr holds a primitive the emitter does not translate."""
    if not available():
        raise KernelUnavailable("numba is not installed")
    try:
        _header_checked()
    except _ffi.HeaderMismatch as e:
        raise KernelUnavailable(f"the installed jaxlib's FFI header differs from the kernel's mirrors: {e}") from e
    key = (spec, traced_text(spec))
    if key not in _SOURCES:
        try:
            _SOURCES[key] = _outside_traces(module_source, spec)
        except Unsupported as e:
            raise KernelUnavailable(f"the model step cannot be generated as a kernel: {e}") from e
    return _outside_traces(_compile, _SOURCES[key], f"{spec.tag}_{spec.layout.dtype}")


def _call(spec: Spec, *arrays, it, count=1):
    name, _ = load(spec)
    y = arrays[0]
    call = jax.ffi.ffi_call(name, jax.ShapeDtypeStruct(y.shape, y.dtype), vmap_method="sequential")
    return call(*arrays, jnp.stack([jnp.asarray(it, jnp.int32), jnp.asarray(count, jnp.int32)]))


@functools.partial(jax.custom_jvp, nondiff_argnums=(4,))
def fused_steps(y, consts, it, count, layout: Layout):
    """RK4 steps `it, ..., it + count - 1` of a packed batch, in one call: `y`
    `(blocks, 36, W)`, `consts` `(blocks, layout.rows, W)`; a lane stops at its own step
    count. Returns the new packed state. Forward-mode derivatives (`jax.jvp`,
    `jax.jacfwd`) run the fused tangent kernel."""
    return _call(Spec(layout), y, consts, it=it, count=count)


@fused_steps.defjvp
def _fused_steps_jvp(layout, primals, tangents):
    y, consts, it, count = primals
    dy, dconsts, _, _ = tangents
    spec = Spec(layout, 1, True)
    if not usable(spec):
        def f(y, consts):
            return jax.lax.fori_loop(it, it + count, lambda i, z: reference_step(z, consts, i, layout), y)

        return fused_steps(y, consts, it, count, layout), jax.jvp(f, (y, consts), (dy, dconsts))[1]
    out = _call(spec, jnp.concatenate([y, dy], axis=1), consts, dconsts, it=it, count=count)
    # The primal from its own call: under `jax.jacfwd` (a vmap over tangents) the
    # tangent call is batched, and the primal output must not be.
    return fused_steps(y, consts, it, count, layout), out[:, N_ROWS_STATE:]


def fused_step(y, consts, it, layout: Layout):
    """One RK4 step of a packed batch ([`fused_steps`][] with `count = 1`), `it` the
    step index."""
    return fused_steps(y, consts, it, 1, layout)


def tangent_steps(y, consts, it, count, layout: Layout, m: int):
    """RK4 steps `it, ..., it + count - 1` of a packed batch and of `m` tangent vectors
    of it (constants held fixed): `y` `(blocks, 36 (1 + m), W)` as in the module's
    layout. Returns the same."""
    return _call(Spec(layout, m), y, consts, it=it, count=count)


def tangent_step(y, consts, it, layout: Layout, m: int):
    """One step of [`tangent_steps`][]."""
    return tangent_steps(y, consts, it, 1, layout, m)


def reference_step(y, consts, it, layout: Layout):
    """[`fused_step`][] in JAX (the batched [`model_step`][]): the first-use check."""
    Y, C = unpack(y), unpack(consts)
    args, n = layout.arguments(C)
    new = model_step(Y, args)
    return pack(jnp.where(jnp.asarray(it, n.dtype) < n, new, Y))


def reference_tangent_step(y, consts, it, layout: Layout, m: int):
    """[`tangent_step`][] in JAX, through `jax.jvp` of [`reference_step`][]."""
    ys, V = y[:, :N_ROWS_STATE], y[:, N_ROWS_STATE:]
    blocks = y.shape[0]
    V = V.reshape(blocks, N_ROWS_STATE, m, W)
    f = functools.partial(reference_step, consts=consts, it=it, layout=layout)
    pairs = [jax.jvp(f, (ys,), (V[:, :, j],)) for j in range(m)]
    dV = jnp.stack([d for _, d in pairs], axis=2).reshape(blocks, N_ROWS_STATE * m, W)
    return jnp.concatenate([pairs[0][0], dV], axis=1)


# ----------------------------------------------------------------------------------
# First use in a process: compare with the JAX step.


def _check_batch(spec: Spec, seed: int = 0):
    """A small batch near the reference point (two blocks, the layout's dtype, random
    tangents): `(buffers, reference function)` for the first-use check."""
    layout, m = spec.layout, spec.m
    rng = np.random.default_rng(seed)
    lanes = 2 * W
    dt = jnp.dtype(layout.dtype)
    template = jax.tree.unflatten(layout.treedef, [np.zeros((lanes,) + s) for s in layout.shapes])
    nh = int(np.shape(template[0].harmonics)[-1])
    p = _model.GearParams(omega=rng.uniform(0.3, 3.0, lanes), harmonics=[1.0] + [0.2] * (nh - 1),
                          harmonic_phases=[0.1 * k for k in range(nh)]).broadcast((lanes,))  # fmt: skip
    p = jax.tree.map(lambda a: jnp.asarray(a, dt), p)
    h = (2 * jnp.pi / p.omega) / 256
    args = (p, _model.waveform_coefficients(p), jnp.cos(0.5 * p.omega * h), jnp.sin(0.5 * p.omega * h), h)
    leaves = jax.tree.leaves(args)
    if tuple(tuple(a.shape[1:]) for a in leaves) != layout.shapes:
        raise KernelUnavailable("the model's parameters have leaves the first-use check does not know")
    args = jax.tree.unflatten(layout.treedef, leaves)
    n = jnp.asarray(np.r_[np.full(lanes - 3, 5), 0, 0, 1], jnp.int32)
    consts = layout.constants(args, n)
    y = np.zeros((N_ROWS_STATE, lanes))
    y[:N_STATE] = rng.normal(0, 0.05, (N_STATE, lanes))
    y[0] += 1.0
    th = rng.uniform(0, 2 * np.pi, lanes)
    y[N_STATE], y[N_STATE + 1] = np.cos(th), np.sin(th)
    rows = [y] + [rng.normal(0, 1, (N_ROWS_STATE, lanes)) for _ in range(m)]
    y = pack(jnp.asarray(np.concatenate(rows), dt))
    if spec.const_tangents:
        dconsts = pack(jnp.asarray(rng.normal(0, 1, (layout.rows, lanes)), dt))

        def ref(it, z=y):
            f = functools.partial(reference_step, it=it, layout=layout)
            out, dout = jax.jvp(f, (z[:, :N_ROWS_STATE], consts), (z[:, N_ROWS_STATE:], dconsts))
            return jnp.concatenate([out, dout], axis=1)

        return (y, consts, dconsts), ref
    if m:
        return (y, consts), lambda it, z=y: reference_tangent_step(z, consts, it, layout, m)
    return (y, consts), lambda it, z=y: reference_step(z, consts, it, layout)


def _repeat(reference, it, count):
    """`count` steps of a first-use reference from step `it` (the state moves on)."""
    out = reference(it)
    for k in range(1, count):
        out = reference(it + k, out)
    return out


@functools.cache
def _self_check(spec: Spec, source_key: str) -> None:
    del source_key  # part of the cache key only: a changed model is checked again
    buffers, reference = _check_batch(spec)
    tol = 1e-12 if spec.layout.dtype == "float64" else 2e-5
    # one step at 0 and at 1, then three steps from 3 (the lanes' counts are 0, 1 and 5)
    for it, count in ((0, 1), (1, 1), (3, 3)):
        out = jax.jit(lambda *b, it=it, count=count: _call(spec, *b, it=it, count=count))(*buffers)
        ref = jax.jit(functools.partial(_repeat, reference, count=count), static_argnums=0)(it)
        out, ref = np.asarray(out), np.asarray(ref)
        scale = np.max(np.abs(ref), axis=(0, 2), keepdims=True) + 1e-300
        err = float(np.max(np.abs(out - ref) / scale))
        if not (np.isfinite(out).all() and err <= tol):
            raise KernelUnavailable(f"the fused {spec.tag} kernel differs from the JAX step by {err:.3g} "
                                    f"(relative; the check allows {tol:g})")  # fmt: skip


def check(spec: Spec) -> None:
    """Make sure the kernel of `spec` can be used in this process: generate, compile,
    register it and compare it with the JAX step on a small batch (once per process
    and model). Raises [`KernelUnavailable`][] with the reason."""
    try:
        load(spec)
        _outside_traces(_self_check, spec, traced_text(spec))
    except KernelUnavailable:
        raise
    except Exception as e:  # noqa: BLE001 - any failure of the fast path falls back
        raise KernelUnavailable(f"{type(e).__name__}: {e}") from e


def usable(spec: Spec, *, warn: bool = True) -> bool:
    """[`check`][] as a bool; when it fails, a warning says why and that gearjax uses
    the JAX step instead."""
    try:
        check(spec)
    except KernelUnavailable as e:
        if warn:
            warnings.warn(f"gearjax: the fused CPU kernel is not used ({e}); using the JAX step instead",
                          RuntimeWarning, stacklevel=3)  # fmt: skip
        return False
    return True
