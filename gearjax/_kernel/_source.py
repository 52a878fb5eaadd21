"""The kernel's source: the one-lane step traced to a jaxpr and written out as numba code."""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import threading
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from .. import _model, _observe, _rk4
from .._cache import kernel_dir, source_fingerprint
from . import _ffi, _lanecode
from ._emit import Emitter
from ._layout import N_ROWS_STATE, Layout, W, model_step, observed_model_step

#: The translator's version: a change to it gives every kernel a new source, file and cache.
_LANECODE_HASH = hashlib.sha1(Path(_lanecode.__file__).read_bytes()).hexdigest()[:16]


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


@dataclasses.dataclass(frozen=True)
class Spec:
    """Which kernel: `m = 0` the step; `m >= 1` the step of the state and `m` tangent
    vectors of it; `const_tangents` adds the constants' tangent (one per tangent
    vector, `m = 1`) as a second input, for `fused_step`'s JVP rule; `observe` (with
    `m = 0`) the step followed by `gearjax._observe.observe` on the accumulator rows
    after the state ([`observed_model_step`][])."""

    layout: Layout
    m: int = 0
    const_tangents: bool = False
    observe: bool = False

    @property
    def base_rows(self) -> int:
        """Rows of the primal state: 36, and the accumulators when observing."""
        return N_ROWS_STATE + (_observe.N_ROWS if self.observe else 0)

    @property
    def state_rows(self) -> int:
        return self.base_rows + N_ROWS_STATE * self.m

    @property
    def buffer_rows(self) -> tuple[int, ...]:
        c = self.layout.rows
        return (self.state_rows, c, c) if self.const_tangents else (self.state_rows, c)

    @property
    def tag(self) -> str:
        if self.observe:
            return "observe"
        return "step" if self.m == 0 else f"tangent{self.m}" + ("c" if self.const_tangents else "")


def traced(spec: Spec):
    """The jaxpr the kernel of `spec` is generated from (one lane)."""
    lay = spec.layout
    dt = jnp.dtype(lay.dtype)
    y = jax.ShapeDtypeStruct((spec.base_rows,), dt)
    leaves = [jax.ShapeDtypeStruct(s, dt) for s in lay.shapes]
    if spec.observe:
        if spec.m or spec.const_tangents:
            raise ValueError("the observing kernel has no tangents")
        def observed(y, leaves):
            return observed_model_step(y, jax.tree.unflatten(lay.treedef, leaves), lay.model)

        return jax.make_jaxpr(observed)(y, leaves)

    def primal(y, leaves):
        return model_step(y, jax.tree.unflatten(lay.treedef, leaves), lay.model)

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
    return tuple((m.__name__, k, v) for m in (_model, _rk4, _observe) for k, v in vars(m).items()) + (model_step,)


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
        _TRACED[key] = (_stored_text(spec), objects)
    return _TRACED[key][0]


_MODEL_STEP = model_step  # as imported: a patch of this module's name is a changed model too


def _as_defined() -> bool:
    """Whether the model's modules hold just what they defined (`_AS_DEFINED`, taken as
    each ends its import): nothing patched or added since."""
    for m in (_model, _rk4, _observe):
        defined = getattr(m, "_AS_DEFINED", None)
        names = vars(m)
        if defined is None or names.keys() - {"_AS_DEFINED"} != defined.keys():
            return False
        if any(names[k] is not v for k, v in defined.items()):
            return False
    return model_step is _MODEL_STEP


def _text_path(spec: Spec) -> Path | None:
    """Where the traced step of `spec` is kept (in the kernel folder, by gearjax's source,
    the libraries' versions and the spec), or None while the model is patched."""
    if not _as_defined():
        return None
    digest = hashlib.sha1(f"{source_fingerprint()}\n{spec!r}\n{jax.config.jax_enable_x64}".encode()).hexdigest()
    return kernel_dir() / "traced" / f"{digest[:24]}.txt"


def _stored_text(spec: Spec) -> str:
    """`str(traced(spec))`, read from the kernel folder where an earlier process wrote it
    (tracing the step and printing its jaxpr take 0.2-0.5 s a kernel, in every new
    process), else traced and kept."""
    path = _text_path(spec)
    if path is not None:
        try:
            return path.read_text()
        except OSError:
            pass
    text = _outside_traces(lambda: str(traced(spec)))
    if path is not None:
        tmp = path.with_suffix(f".{os.getpid()}.{threading.get_ident()}.tmp")
        try:  # whole or absent, whoever writes at the same time; a folder we cannot write: trace next time
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp.write_text(text)
            os.replace(tmp, path)
        except OSError:
            tmp.unlink(missing_ok=True)
    return text


def depth_first(lines: list[str], stores: list[str]) -> list[str]:
    """`lines` (statements `name = expression`) and `stores` (`A[i] = name`) in the order
    the stores need them: each store, in turn, after the statements its value depends on
    that are not yet written, those in their own order (a depth-first walk from the
    outputs). The same statements, so the same values; each is written close to its first
    use, which shortens how long values stay live (the observing kernel's step: at most
    281 values live at once against 308 in the emitted order, 180 on average against 203).
    """
    import ast

    index = {ln.split(" = ", 1)[0]: i for i, ln in enumerate(lines)}

    def operands(line):
        return sorted({index[n.id] for n in ast.walk(ast.parse(line).body[0].value)
                       if isinstance(n, ast.Name) and n.id in index})  # fmt: skip

    deps = [operands(ln) for ln in lines]
    done, out = set(), []
    for store in stores:
        todo = [(i, False) for i in reversed(operands(store))]
        while todo:  # the walk without recursion (chains of thousands of statements)
            i, expanded = todo.pop()
            if i in done:
                continue
            if expanded:
                done.add(i)
                out.append(lines[i])
            else:
                todo.append((i, True))
                todo += [(j, False) for j in reversed(deps[i]) if j not in done]
        out.append(store)
    return out + [ln for i, ln in enumerate(lines) if i not in done]


def _names(prefix, shape):
    out = np.empty(shape, dtype=object)
    for k, i in enumerate(np.ndindex(shape)):
        out[i] = f"{prefix}{k}"
    return out


_HELPERS = """

# Selections are LLVM `select` instructions rather than Python conditionals: numba
# makes basic blocks of each `a if c else b`, and its SSA passes cost time that grows
# with the product of blocks and variables (a kernel of 250 conditionals took 25 s to
# compile, most of it there). LLVM made the same selects of the branches.
@intrinsic
def _sel(typingctx, c, a, b):
    t = typingctx.unify_types(types.unliteral(a), types.unliteral(b))

    def codegen(context, builder, signature, args):
        cond = context.cast(builder, args[0], signature.args[0], types.boolean)
        x = context.cast(builder, args[1], signature.args[1], t)
        y = context.cast(builder, args[2], signature.args[2], t)
        return builder.select(cond, x, y)

    return t(c, a, b), codegen


def _minmax(op):
    def impl(typingctx, a, b):
        t = typingctx.unify_types(types.unliteral(a), types.unliteral(b))

        def codegen(context, builder, signature, args):
            x = context.cast(builder, args[0], signature.args[0], t)
            y = context.cast(builder, args[1], signature.args[1], t)
            # XLA's max and min: a NaN in either operand gives NaN
            pick = builder.or_(builder.fcmp_ordered(op, x, y), builder.fcmp_unordered("!=", x, x))
            return builder.select(pick, x, y)

        return t(a, b), codegen

    return intrinsic(impl)


_fmax = _minmax(">")
_fmin = _minmax("<")

"""


def step_source(spec: Spec) -> str:
    """The numba source of the kernel `step(Y, C, [dC,] it, Yo, nblk)` of `spec`."""
    lay = spec.layout
    jaxpr = traced(spec)
    em = Emitter()
    ns = spec.state_rows
    y_names = _names("y", (spec.base_rows,))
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
    # The observing kernel reads each step's input from the output itself (each lane
    # reads all its rows before it writes any): its 146 rows would make the per-step
    # copy the larger part of its memory traffic (157 against 184 ns per point-step).
    inplace = spec.observe
    copy = [f"for j in range({ns * W}):", "    Z[j] = Yo[yb + j]"]
    copy = ["if mixed:", *("    " + line for line in copy)] if inplace else copy
    copy = ["            " + line for line in copy]
    L = [
        "@njit(cache=True, boundscheck=False, error_model='numpy', fastmath={'contract'})",
        f"def step({args}):",
        f"    Z = np.empty({ns * W}, DTYPE)",
        "    for blk in range(nblk):",
        f"        yb = blk * {ns * W}",
        f"        cb = blk * {nc * W}",
        # a block whose lanes have all taken their steps is copied, not computed
        f"        n_blk = C[cb + {nrow * W}]",
        "        n_min = n_blk",
        f"        for l in range(1, {W}):",
        f"            n_blk = max(n_blk, C[cb + {nrow * W} + l])",
        f"            n_min = min(n_min, C[cb + {nrow * W} + l])",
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
        # Some lane of the block has taken its steps: it is stepped with the others and
        # put back afterwards (below), from the copy of the block (the in-place kernel
        # makes one for such steps only). The lane loop then writes every row without a
        # select between the new and the old value, which would hold every old value
        # live across the whole step (one core, 16 lanes: the observing kernel's 146
        # rows 146 against 202 ns a point-step, 4 tangents' 180 rows 554-592 against 668,
        # one tangent's 191-197 against 205, the plain step's 98-101 against 100).
        "            mixed = _it >= n_min",
        *copy,
        # The lanes after the last one still stepping are not computed (a block of one
        # point, as a corrector's iterations or a simulation run, takes one lane's time,
        # not 16): they keep their rows, written by no step since their last.
        "            hi = 0",
        f"            for l in range({W}):",
        f"                if _it < C[cb + {nrow * W} + l]:",
        "                    hi = l + 1",
        "            for l in range(hi):",
    ]
    inner = []
    src = "Yo[yb + {} + l]" if inplace else "Z[{} + l]"
    inner += [f"{name} = {src.format(r * W)}" for r, name in enumerate(state_in)]
    for buf, prefix in (("C", "c"), ("dC", "d")) if spec.const_tangents else (("C", "c"),):
        for k, (o, s) in enumerate(zip(lay.offsets, lay.shapes)):
            for e in range(math.prod(s)):
                name = f"{prefix}{k}_{e}"
                if name in used:
                    inner.append(f"{name} = {buf}[cb + {(o + e) * W} + l]")
    stores = [f"Yo[yb + {r * W} + l] = {o}" for r, o in enumerate(out_names)]
    # The observing kernel's statements in the order its stores need them (every load
    # first, as it steps in place): measured on one core, 16 lanes, the old and new
    # kernels in one process, 139 -> 121 ns a point-step, the same results to the bit. The
    # other kernels keep the emitted order: there the same walk (with the loads in it)
    # was 8-13 % faster but LLVM then contracts some products into other FMAs, rounding
    # differently (a few 1e-19 after one step), and results would not be the same.
    if inplace:  # it reads its rows before it writes any: the body itself reads no buffer
        assert not any("[" in line for line in body)
    inner += depth_first(body, stores) if inplace else body + stores
    restore = [
        "            if mixed:",  # the lanes that had taken their steps: as they were
        "                for l in range(hi):",
        f"                    if _it >= C[cb + {nrow * W} + l]:",
        f"                        for r in range({ns}):",
        f"                            Yo[yb + r * {W} + l] = Z[r * {W} + l]",
    ]
    # The lane's statements as one intrinsic written as LLVM IR (gearjax._kernel._lanecode),
    # where every one of them translates; otherwise as numba statements.
    arrays = ["C", *(["dC"] if spec.const_tangents else []), "Yo", *([] if inplace else ["Z"])]
    ints = ["yb", "cb", "l", "_it"]
    constants = {k: eval(v, {"np": np}) for k, v in em.constants.items()} | {"ONE": np.dtype(lay.dtype).type(1.0)}
    lane = os.environ.get("GEARJAX_KERNEL_LANECODE", "1") != "0" and _lanecode.translatable(
        inner, arrays, ints, constants, lay.dtype
    )
    if lane:
        lane_def = [
            "",
            f"# The lane's statements, written as LLVM IR by gearjax._kernel._lanecode (version {_LANECODE_HASH}).",
            "_LANE = (",
            *[f"    {line!r}," for line in inner],
            ")",
            "_lane = lane_intrinsic(_LANE, "
            + repr(tuple(arrays))
            + ", "
            + repr(tuple(ints))
            + ", {"
            + ", ".join(f"{k!r}: {k}" for k in constants)
            + "}, DTYPE)",
            "",
        ]
        inner = [f"_lane({', '.join(arrays + ints)})"]
    else:
        lane_def = []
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
    if lane:
        head.append("from gearjax._kernel._lanecode import lane_intrinsic")
    step = L + ["                " + line for line in inner] + restore
    return "\n".join(head + lane_def) + _HELPERS + "\n".join(step) + "\n"


def module_source(spec: Spec) -> str:
    """The whole generated module: the step, then the checked FFI handler."""
    return step_source(spec) + "\n" + _ffi.handler_source(spec.buffer_rows, spec.layout.dtype, W)
