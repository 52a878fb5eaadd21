"""A small jaxpr-to-numba emitter: a jaxpr of scalar and small-array operations, written
out as straight-line scalar Python source for one lane of a batch.

Every array variable of the jaxpr is held as a NumPy object array of scalar names (one
per element). Elementwise primitives become one line of source per element (through the
table [`ELEMENTWISE`][]); structural primitives (slices, reshapes, concatenations,
gathers with constant indices, ...) move names around and emit nothing: they are
evaluated by binding the primitive itself to an integer array of element ids. Calls
(`jit`/`pjit`, `closed_call`, `custom_jvp_call`, `custom_vjp_call`, `remat`) are inlined.
Identical operations on identical operands are emitted once (common subexpressions
across the RK4 stages, and the primal part that each tangent's JVP repeats), and lines
whose result is not used are dropped. A primitive outside the tables raises
[`Unsupported`][]: gearjax then uses the JAX step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import jax
import jax.extend as jex
import jax.numpy as jnp
import numpy as np


class Unsupported(Exception):
    """The jaxpr holds a primitive (or a use of one) that the emitter does not translate."""


def _f(template):
    return lambda *a: template.format(*a)


#: Elementwise primitives: name -> function of the operand names giving the expression.
#: Floating-point semantics follow XLA's (NaN propagates through max/min).
ELEMENTWISE = {
    "add": _f("{0} + {1}"),
    "add_any": _f("{0} + {1}"),
    "sub": _f("{0} - {1}"),
    "mul": _f("{0} * {1}"),
    "div": _f("{0} / {1}"),
    "neg": _f("-{0}"),
    "max": _f("_fmax({0}, {1})"),
    "min": _f("_fmin({0}, {1})"),
    "abs": _f("abs({0})"),
    "sign": _f("np.sign({0})"),
    "sqrt": _f("np.sqrt({0})"),
    "rsqrt": _f("ONE / np.sqrt({0})"),
    "exp": _f("np.exp({0})"),
    "log": _f("np.log({0})"),
    "log1p": _f("np.log1p({0})"),
    "expm1": _f("np.expm1({0})"),
    "sin": _f("np.sin({0})"),
    "cos": _f("np.cos({0})"),
    "tan": _f("np.tan({0})"),
    "tanh": _f("np.tanh({0})"),
    "sinh": _f("np.sinh({0})"),
    "cosh": _f("np.cosh({0})"),
    "asin": _f("np.arcsin({0})"),
    "acos": _f("np.arccos({0})"),
    "atan": _f("np.arctan({0})"),
    "asinh": _f("np.arcsinh({0})"),
    "acosh": _f("np.arccosh({0})"),
    "atanh": _f("np.arctanh({0})"),
    "atan2": _f("np.arctan2({0}, {1})"),
    "pow": _f("{0} ** {1}"),
    "floor": _f("np.floor({0})"),
    "ceil": _f("np.ceil({0})"),
    "gt": _f("{0} > {1}"),
    "lt": _f("{0} < {1}"),
    "ge": _f("{0} >= {1}"),
    "le": _f("{0} <= {1}"),
    "eq": _f("{0} == {1}"),
    "ne": _f("{0} != {1}"),
    "and": _f("{0} & {1}"),
    "or": _f("{0} | {1}"),
    "xor": _f("{0} ^ {1}"),
}

#: Primitives that only move elements: the operands at these positions carry data (the
#: others, such as gather indices, must be known constants). `None`: all operands.
STRUCTURAL = {
    "slice": None,
    "squeeze": None,
    "expand_dims": None,
    "broadcast_in_dim": None,
    "reshape": None,
    "concatenate": None,
    "stack": None,
    "split": None,
    "transpose": None,
    "rev": None,
    "pad": None,
    "gather": (0,),
    "dynamic_slice": (0,),
    "dynamic_update_slice": (0, 1),
    "scatter": (0, 2),
}

#: Primitives that call a sub-jaxpr, and the parameter that holds it.
CALLS = {
    "jit": "jaxpr",
    "pjit": "jaxpr",
    "closed_call": "call_jaxpr",
    "core_call": "call_jaxpr",
    "custom_jvp_call": "call_jaxpr",
    "custom_vjp_call": "call_jaxpr",
    "custom_vjp_call_jaxpr": "fun_jaxpr",
    "remat": "jaxpr",
    "checkpoint": "jaxpr",
}

_REDUCE = {"reduce_sum": "add", "reduce_max": "max", "reduce_min": "min", "reduce_prod": "mul",
           "reduce_and": "and", "reduce_or": "or"}  # fmt: skip

_FLOATS = ("float32", "float64")


def _literal_source(value, dtype: np.dtype) -> str:
    dtype = np.dtype(dtype)
    if dtype == np.bool_:
        return "True" if bool(value) else "False"
    if dtype.kind in "iu":
        return f"np.{dtype.name}({int(value)})"
    if dtype.name not in _FLOATS:
        raise Unsupported(f"a literal of dtype {dtype}")
    v = float(value)
    if math.isnan(v):
        text = "np.nan"
    elif math.isinf(v):
        text = "np.inf" if v > 0 else "-np.inf"
    else:
        text = repr(v)
    return f"np.{dtype.name}({text})"


class Emitter:
    """Translate jaxprs into lines `name = expression` of scalar numba source.

    **Arguments:**

    - `prefix`: the prefix of the generated variable names.
    """

    def __init__(self, prefix: str = "v"):
        self.prefix = prefix
        self.lines: list[tuple[str, str, tuple[str, ...]]] = []  # (target, expr, operands)
        self.constants: dict[str, str] = {}  # name -> source, module level
        self._const_names: dict[tuple[str, str], str] = {}
        self._cse: dict[tuple, str] = {}
        self._n = 0

    # -- names ------------------------------------------------------------------------
    def constant(self, value, dtype) -> str:
        """The module-level name of a scalar literal (hoisted, so the step has none)."""
        src = _literal_source(value, dtype)
        if src in ("True", "False"):
            return src
        key = (src, np.dtype(dtype).name)
        if key not in self._const_names:
            name = f"K{len(self._const_names)}"
            self._const_names[key] = name
            self.constants[name] = src
        return self._const_names[key]

    def _new(self, expr: str, operands: tuple[str, ...]) -> str:
        key = (expr,)
        if key in self._cse:
            return self._cse[key]
        name = f"{self.prefix}{self._n}"
        self._n += 1
        self.lines.append((name, expr, operands))
        self._cse[key] = name
        return name

    # -- the walk -----------------------------------------------------------------------
    def run(self, closed_jaxpr, inputs: Sequence[np.ndarray]) -> list[np.ndarray]:
        """Emit `closed_jaxpr` applied to `inputs` (object arrays of names, one per invar,
        of the invars' shapes). **Returns** the outputs as object arrays of names."""
        jaxpr = closed_jaxpr.jaxpr if hasattr(closed_jaxpr, "jaxpr") else closed_jaxpr
        consts = closed_jaxpr.consts if hasattr(closed_jaxpr, "consts") else ()
        env: dict = {}  # var -> ("names", object array) or ("value", numpy array)
        for v, c in zip(jaxpr.constvars, consts):
            env[v] = ("value", np.asarray(c))
        for v, x in zip(jaxpr.invars, inputs, strict=True):
            x = np.asarray(x, dtype=object)
            if x.shape != tuple(v.aval.shape):
                raise ValueError(f"emitter input of shape {x.shape} for an invar of shape {v.aval.shape}")
            env[v] = ("names", x)
        for eqn in jaxpr.eqns:
            outs = self._eqn(eqn, [self._read(env, v) for v in eqn.invars])
            for v, o in zip(eqn.outvars, outs, strict=True):
                env[v] = o
        return [self._names(self._read(env, v), v.aval.dtype) for v in jaxpr.outvars]

    @staticmethod
    def _read(env, v):
        if isinstance(v, jex.core.Literal):
            return ("value", np.asarray(v.val, dtype=v.aval.dtype))
        return env[v]

    def _names(self, entry, dtype) -> np.ndarray:
        kind, x = entry
        if kind == "names":
            return x
        x = np.asarray(x, dtype=dtype)
        out = np.empty(x.shape, dtype=object)
        for i, val in np.ndenumerate(x):
            out[i] = self.constant(val, x.dtype)
        return out

    def _eqn(self, eqn, ins):
        name = eqn.primitive.name
        if all(k == "value" for k, _ in ins) and name not in CALLS:
            # constant folding: evaluate with JAX itself
            with jax.ensure_compile_time_eval():
                out = eqn.primitive.bind(*[jnp.asarray(x) for _, x in ins], **eqn.params)
            out = out if eqn.primitive.multiple_results else [out]
            return [("value", np.asarray(o)) for o in out]
        if name in CALLS:
            sub = eqn.params.get(CALLS[name])
            if sub is None:
                raise Unsupported(f"primitive {name!r} without a {CALLS[name]!r} parameter")
            if not hasattr(sub, "consts") and hasattr(sub, "eqns") and sub.constvars:
                raise Unsupported(f"primitive {name!r} with an open jaxpr holding constants")
            outs = self.run(sub, [self._names(x, v.aval.dtype) for x, v in zip(ins, eqn.invars)])
            return [("names", o) for o in outs]
        if name in STRUCTURAL:
            return self._structural(eqn, ins)
        if name == "scatter-add":
            return [("names", self._scatter_add(eqn, ins))]
        if name == "convert_element_type":
            return [("names", self._convert(eqn, ins[0]))]
        if name in ("copy", "copy_p", "optimization_barrier"):
            return [("names", self._names(x, v.aval.dtype)) for x, v in zip(ins, eqn.invars)]
        if name == "integer_pow":
            return [("names", self._integer_pow(self._names(ins[0], eqn.invars[0].aval.dtype), eqn.params["y"]))]
        if name == "square":
            x = self._names(ins[0], eqn.invars[0].aval.dtype)
            return [("names", self._map("mul", [x, x]))]
        if name == "not":
            dt = np.dtype(eqn.invars[0].aval.dtype)
            x = self._names(ins[0], dt)
            tmpl = "not {0}" if dt == np.bool_ else "~{0}"
            return [("names", self._map_expr(lambda a: tmpl.format(a), [x]))]
        if name == "select_n":
            return [("names", self._select(eqn, ins))]
        if name in _REDUCE:
            return [("names", self._reduce(eqn, ins[0], _REDUCE[name]))]
        if name in ELEMENTWISE:
            dts = [np.dtype(v.aval.dtype) for v in eqn.invars]
            if name in ("div", "pow") and any(d.kind in "iu" for d in dts):
                raise Unsupported(f"integer {name!r}")
            if name in ("and", "or", "xor") and any(d.kind == "f" for d in dts):
                raise Unsupported(f"floating-point {name!r}")
            xs = [self._names(x, v.aval.dtype) for x, v in zip(ins, eqn.invars)]
            return [("names", self._map(name, xs))]
        raise Unsupported(f"primitive {name!r}")

    # -- elementwise --------------------------------------------------------------------
    def _map_expr(self, make, xs):
        xs = np.broadcast_arrays(*[np.asarray(x, dtype=object) for x in xs])
        out = np.empty(xs[0].shape, dtype=object)
        for i in np.ndindex(out.shape):
            ops = tuple(x[i] for x in xs)
            out[i] = self._new(make(*ops), ops)
        return out

    def _map(self, name, xs):
        return self._map_expr(ELEMENTWISE[name], xs)

    def _integer_pow(self, x, y: int):
        # the same multiplications as JAX's lowering of integer_pow (lax._integer_pow)
        if y == 0:
            raise Unsupported("integer_pow with exponent 0")
        recip, y = y < 0, abs(y)
        acc = None
        while y > 0:
            if y & 1:
                acc = x if acc is None else self._map("mul", [acc, x])
            y >>= 1
            if y > 0:
                x = self._map("mul", [x, x])
        if recip:
            acc = self._map_expr(lambda a: f"ONE / {a}", [acc])
        return acc

    def _convert(self, eqn, entry):
        src = np.dtype(eqn.invars[0].aval.dtype)
        dst = np.dtype(eqn.params["new_dtype"])
        x = self._names(entry, src)
        if src == dst:
            return x
        if dst.kind == "f" and dst.name not in _FLOATS:
            raise Unsupported(f"conversion to {dst}")
        if dst == np.bool_:
            return self._map_expr(lambda a: f"{a} != 0", [x])
        if dst.kind in "iu" and src.kind == "f":
            raise Unsupported(f"conversion from {src} to {dst}")
        return self._map_expr(lambda a: f"np.{dst.name}({a})", [x])

    def _select(self, eqn, ins):
        pdt = np.dtype(eqn.invars[0].aval.dtype)
        pred = self._names(ins[0], pdt)
        cases = [self._names(x, v.aval.dtype) for x, v in zip(ins[1:], eqn.invars[1:])]
        if len(cases) == 2 and pdt == np.bool_:
            return self._map_expr(lambda p, a, b: f"_sel({p}, {b}, {a})", [pred, *cases])

        def nested(p, *cs):
            expr = cs[-1]
            for k in range(len(cs) - 2, -1, -1):
                expr = f"_sel({p} == {k}, {cs[k]}, {expr})"
            return expr

        return self._map_expr(nested, [pred, *cases])

    def _reduce(self, eqn, entry, op):
        x = self._names(entry, eqn.invars[0].aval.dtype)
        axes = tuple(eqn.params["axes"])
        keep = [a for a in range(x.ndim) if a not in axes]
        x = np.transpose(x, keep + list(axes))
        x = x.reshape(x.shape[: len(keep)] + (-1,))
        out = np.empty(x.shape[:-1], dtype=object)
        for i in np.ndindex(out.shape):
            acc = x[i][0]
            for b in x[i][1:]:
                acc = self._map(op, [np.asarray(acc, dtype=object), np.asarray(b, dtype=object)])[()]
            out[i] = acc
        return out

    # -- structural -----------------------------------------------------------------------
    def _structural(self, eqn, ins):
        data = STRUCTURAL[eqn.primitive.name]
        data = range(len(ins)) if data is None else data
        pool: list[str] = []
        args = []
        for k, ((kind, x), v) in enumerate(zip(ins, eqn.invars)):
            if k in data:
                names = self._names((kind, x), v.aval.dtype)
                ids = np.arange(len(pool), len(pool) + names.size, dtype=np.int64).reshape(names.shape)
                pool.extend(names.ravel().tolist())
                args.append(jnp.asarray(ids))
            elif kind == "value":
                args.append(jnp.asarray(x))
            else:
                raise Unsupported(f"{eqn.primitive.name!r} with indices computed at run time")
        params = dict(eqn.params)
        for key in ("fill_value",):
            if params.get(key) is not None:
                raise Unsupported(f"{eqn.primitive.name!r} with a fill value")
        with jax.ensure_compile_time_eval():
            out = eqn.primitive.bind(*args, **params)
        out = out if eqn.primitive.multiple_results else [out]
        results = []
        for o in out:
            ids = np.asarray(o)
            if ids.size and (ids.min() < 0 or ids.max() >= len(pool)):
                raise Unsupported(f"{eqn.primitive.name!r} that reads out of bounds")
            names = np.empty(ids.shape, dtype=object)
            for i, j in np.ndenumerate(ids):
                names[i] = pool[j]
            results.append(("names", names))
        return results

    def _scatter_add(self, eqn, ins):
        """`x.at[idx].add(u)` with constant indices: find where each update lands by
        scattering a one-hot update, then emit the additions."""
        (ko, xo), (ki, idx), (ku, xu) = ins
        if ki != "value":
            raise Unsupported("'scatter-add' with indices computed at run time")
        o = self._names((ko, xo), eqn.invars[0].aval.dtype)
        u = self._names((ku, xu), eqn.invars[2].aval.dtype)
        out = o.copy()
        zeros = jnp.zeros(o.shape, jnp.float64)
        for k in np.ndindex(u.shape):
            onehot = jnp.zeros(u.shape, jnp.float64).at[k].set(1.0)
            with jax.ensure_compile_time_eval():
                hit = np.asarray(eqn.primitive.bind(zeros, jnp.asarray(idx), onehot, **eqn.params))
            for i in zip(*np.nonzero(hit)):
                if hit[i] != 1.0:
                    raise Unsupported("'scatter-add' that adds one update twice")
                out[i] = self._map("add", [np.asarray(out[i], dtype=object), np.asarray(u[k], dtype=object)])[()]
        return out

    # -- output -----------------------------------------------------------------------------
    def live_lines(self, outputs: Sequence[str]) -> list[str]:
        """The lines needed for `outputs`, in order, as `name = expression` source."""
        live = set(outputs)
        keep = []
        for target, expr, ops in reversed(self.lines):
            if target in live:
                keep.append(f"{target} = {expr}")
                live.update(ops)
        return keep[::-1]

    def inputs_used(self, names: Sequence[str], outputs: Sequence[str]) -> set[str]:
        """Which of the input `names` the live lines (or the outputs directly) read."""
        live = set(outputs)
        for target, _, ops in reversed(self.lines):
            if target in live:
                live.update(ops)
        return live & set(names)
