"""The body of a kernel's loop over lanes as one numba intrinsic: the generated
statements written as LLVM IR directly.

numba spends about 2 ms of its front end (type inference and lowering) on each
statement, and a kernel's lane body holds 1,500-2,500 of them (loads, the model's
arithmetic, selects, stores): 7-12 s of a kernel's first compile, once per machine,
against well under a second for LLVM to optimise the same code. Inside an intrinsic
the statements cost numba nothing: the intrinsic's code generator writes their
instructions into the caller's function, where LLVM optimises and vectorises them
with the loop around them as before, and numba's cache keeps the machine code.

The statements are the generated source's own (`name = expression`, loads
`x = A[i]`, stores `A[i] = x`), parsed with `ast` and translated with the semantics
numba gives them: IEEE arithmetic with the kernel's `contract` flag (numba's
`fastmath={'contract'}`), ordered comparisons (`!=` unordered), `np.sqrt` and `abs`
as LLVM's intrinsics, the kernel's `_sel`, `_fmax` and `_fmin`. A statement of
another form raises [`NotTranslated`][] and the kernel keeps its statements as
numba source ([`translatable`][] asks first).
"""

from __future__ import annotations

import ast

import numpy as np
from llvmlite import ir


class NotTranslated(Exception):
    """A statement holds a form the translator does not write as LLVM IR."""


_FLOAT_OPS = {ast.Add: "fadd", ast.Sub: "fsub", ast.Mult: "fmul", ast.Div: "fdiv"}
_INT_OPS = {ast.Add: "add", ast.Sub: "sub", ast.Mult: "mul"}
_BOOL_OPS = {ast.BitAnd: "and_", ast.BitOr: "or_", ast.BitXor: "xor"}
_CMP = {ast.Gt: ">", ast.Lt: "<", ast.GtE: ">=", ast.LtE: "<=", ast.Eq: "==", ast.NotEq: "!="}
_FLAGS = ("contract",)
_I64 = ir.IntType(64)
_BOOL = ir.IntType(1)


def _float_type(dtype) -> ir.Type:
    name = np.dtype(dtype).name
    if name == "float64":
        return ir.DoubleType()
    if name == "float32":
        return ir.FloatType()
    raise NotTranslated(f"dtype {name}")


def _is_float(v) -> bool:
    return isinstance(v.type, ir.DoubleType | ir.FloatType)


def _is_bool(v) -> bool:
    return isinstance(v.type, ir.IntType) and v.type.width == 1


def _is_int(v) -> bool:
    return isinstance(v.type, ir.IntType) and v.type.width > 1


class _Writer:
    def __init__(self, builder: ir.IRBuilder, pointers: dict, ints: dict, constants: dict, dtype):
        self.b = builder
        self.pointers = pointers
        self.env = dict(ints)
        self.constants = constants
        self.ftype = _float_type(dtype)

    # -- values ---------------------------------------------------------------------------
    def _constant(self, value):
        if isinstance(value, bool | np.bool_):
            return ir.Constant(_BOOL, int(bool(value)))
        if isinstance(value, np.floating):
            return ir.Constant(_float_type(value.dtype), float(value))
        if isinstance(value, int | np.integer):
            return ir.Constant(_I64, int(value))
        if isinstance(value, float):
            return ir.Constant(self.ftype, value)
        raise NotTranslated(f"a constant {value!r}")

    def _to_float(self, v, ftype):
        if _is_float(v):
            if v.type == ftype:
                return v
            wider = isinstance(ftype, ir.DoubleType)
            return self.b.fpext(v, ftype) if wider else self.b.fptrunc(v, ftype)
        if _is_bool(v):
            return self.b.uitofp(v, ftype)
        return self.b.sitofp(v, ftype)

    def _unify(self, x, y):
        if x.type == y.type:
            return x, y
        floats = [v.type for v in (x, y) if _is_float(v)]
        if floats:
            ftype = ir.DoubleType() if any(isinstance(t, ir.DoubleType) for t in floats) else floats[0]
            return self._to_float(x, ftype), self._to_float(y, ftype)
        if _is_int(x) or _is_int(y):
            return (x if _is_int(x) else self.b.zext(x, _I64)), (y if _is_int(y) else self.b.zext(y, _I64))
        raise NotTranslated(f"operands of types {x.type} and {y.type}")

    def _intrinsic(self, name, x):
        fn = self.b.module.declare_intrinsic(name, [x.type])
        return self.b.call(fn, [x])

    def _minmax(self, op, x, y):
        x, y = self._unify(x, y)
        if not _is_float(x):
            raise NotTranslated("max/min of integers")
        # XLA's max and min, as the kernel's _fmax/_fmin: a NaN in x or y gives NaN
        pick = self.b.or_(self.b.fcmp_ordered(op, x, y), self.b.fcmp_unordered("!=", x, x))
        return self.b.select(pick, x, y)

    def expr(self, node):
        b = self.b
        if isinstance(node, ast.Name):
            if node.id in self.env:
                return self.env[node.id]
            if node.id in self.constants:
                return self._constant(self.constants[node.id])
            raise NotTranslated(f"the name {node.id!r}")
        if isinstance(node, ast.Constant):
            return self._constant(node.value)
        if isinstance(node, ast.Subscript):
            if not (isinstance(node.value, ast.Name) and node.value.id in self.pointers):
                raise NotTranslated("a subscript of something other than a kernel array")
            return b.load(self._address(node))
        if isinstance(node, ast.BinOp):
            x, y = self._unify(self.expr(node.left), self.expr(node.right))
            op = type(node.op)
            if _is_float(x) and op in _FLOAT_OPS:
                return getattr(b, _FLOAT_OPS[op])(x, y, flags=_FLAGS)
            if _is_int(x) and op in _INT_OPS:
                return getattr(b, _INT_OPS[op])(x, y)
            if _is_bool(x) and op in _BOOL_OPS:
                return getattr(b, _BOOL_OPS[op])(x, y)
            raise NotTranslated(f"{op.__name__} of {x.type}")
        if isinstance(node, ast.UnaryOp):
            x = self.expr(node.operand)
            if isinstance(node.op, ast.USub) and _is_float(x):
                return b.fneg(x)
            if isinstance(node.op, ast.USub) and _is_int(x):
                return b.neg(x)
            if isinstance(node.op, ast.Not) and _is_bool(x):
                return b.xor(x, ir.Constant(_BOOL, 1))
            if isinstance(node.op, ast.Invert) and _is_int(x):
                return b.not_(x)
            raise NotTranslated(f"{type(node.op).__name__} of {x.type}")
        if isinstance(node, ast.Compare):
            if len(node.ops) != 1 or type(node.ops[0]) not in _CMP:
                raise NotTranslated("a chained comparison")
            op = _CMP[type(node.ops[0])]
            x, y = self._unify(self.expr(node.left), self.expr(node.comparators[0]))
            if _is_float(x):
                return b.fcmp_unordered(op, x, y) if op == "!=" else b.fcmp_ordered(op, x, y)
            return b.icmp_signed(op, x, y) if _is_int(x) else b.icmp_unsigned(op, x, y)
        if isinstance(node, ast.Call):
            return self._call(node)
        raise NotTranslated(f"an expression {ast.unparse(node)!r}")

    def _call(self, node):
        b = self.b
        fname = ast.unparse(node.func)
        if node.keywords:
            raise NotTranslated(f"keywords in a call of {fname}")
        args = [self.expr(a) for a in node.args]
        if fname == "_sel" and len(args) == 3:
            c, x, y = args
            if not _is_bool(c):
                raise NotTranslated("a select on a non-boolean")
            x, y = self._unify(x, y)
            return b.select(c, x, y)
        if fname in ("_fmax", "_fmin") and len(args) == 2:
            return self._minmax(">" if fname == "_fmax" else "<", *args)
        if len(args) != 1:
            raise NotTranslated(f"a call of {fname} with {len(args)} arguments")
        (x,) = args
        if fname == "np.sqrt" and _is_float(x):
            return self._intrinsic("llvm.sqrt", x)
        if fname == "abs" and _is_float(x):
            return self._intrinsic("llvm.fabs", x)
        if fname in ("np.float64", "np.float32"):
            return self._to_float(x, _float_type(fname[3:]))
        raise NotTranslated(f"a call of {fname}")

    def _address(self, node: ast.Subscript):
        index = self.expr(node.slice)
        if not _is_int(index):
            raise NotTranslated("a non-integer index")
        if index.type != _I64:
            index = self.b.sext(index, _I64)
        return self.b.gep(self.pointers[node.value.id], [index])

    # -- statements -----------------------------------------------------------------------
    def statement(self, line: str):
        tree = ast.parse(line.strip())
        if len(tree.body) != 1 or not isinstance(tree.body[0], ast.Assign) or len(tree.body[0].targets) != 1:
            raise NotTranslated(f"the statement {line.strip()!r}")
        (target,), value = tree.body[0].targets, tree.body[0].value
        v = self.expr(value)
        if isinstance(target, ast.Name):
            self.env[target.id] = v
        elif isinstance(target, ast.Subscript) and isinstance(target.value, ast.Name) \
                and target.value.id in self.pointers:  # fmt: skip
            ptr = self._address(target)
            if v.type != ptr.type.pointee:
                raise NotTranslated(f"a store of {v.type} into {ptr.type.pointee}")
            self.b.store(v, ptr)
        else:
            raise NotTranslated(f"the target of {line.strip()!r}")


def write(builder, lines, pointers: dict, ints: dict, constants: dict, dtype) -> None:
    """Write the statements `lines` at `builder`: `pointers` maps the arrays' names to
    pointers to their first elements, `ints` the integer names to values, `constants`
    the module's constant names to their values (NumPy scalars)."""
    w = _Writer(builder, pointers, ints, constants, dtype)
    for line in lines:
        w.statement(line)


def translatable(lines, arrays, ints, constants, dtype) -> bool:
    """Whether [`write`][] translates every statement (tried on a scratch function)."""
    try:
        ftype = _float_type(dtype)
        module = ir.Module()
        signature = ir.FunctionType(ir.VoidType(), [ftype.as_pointer()] * len(arrays) + [_I64] * len(ints))
        fn = ir.Function(module, signature, "scratch")
        builder = ir.IRBuilder(fn.append_basic_block())
        pointers = dict(zip(arrays, fn.args[: len(arrays)]))
        write(builder, lines, pointers, dict(zip(ints, fn.args[len(arrays) :])), constants, dtype)
    except NotTranslated:
        return False
    return True


def lane_intrinsic(lines, arrays, ints, constants, dtype):
    """A numba intrinsic `f(*arrays, *ints)` that writes `lines` (see [`write`][]): the
    arrays are 1-D contiguous arrays of `dtype`, the ints integers."""
    from numba import types
    from numba.extending import intrinsic

    n_arrays = len(arrays)

    def typer(args):
        def codegen(context, builder, signature, values):
            pointers = {}
            for name, ty, v in zip(arrays, signature.args[:n_arrays], values[:n_arrays]):
                pointers[name] = context.make_array(ty)(context, builder, v).data
            ints_ = {name: context.cast(builder, v, ty, types.int64)
                     for name, ty, v in zip(ints, signature.args[n_arrays:], values[n_arrays:])}  # fmt: skip
            write(builder, lines, pointers, ints_, constants, dtype)
            return context.get_dummy_value()

        return types.none(*args), codegen

    # numba's intrinsics take named parameters (no *args): one function of this arity
    names = [f"a{k}" for k in range(n_arrays + len(ints))]
    scope = {"typer": typer}
    exec(f"def lane(typingctx, {', '.join(names)}):\n    return typer(({', '.join(names)},))", scope)  # noqa: S102
    return intrinsic(scope["lane"])
