"""The boundary with XLA's FFI: the structs of ``xla/ffi/api/c_api.h`` by field name,
and the generated handler that checks every call before it reads a buffer.

Each struct the handler reads is mirrored here as a `ctypes.Structure` with the
header's field names in the header's order. The handler's byte offsets are taken from
these mirrors (`Mirror.field.offset`), never written as literals; the size each
mirror needs (the header's ``XLA_FFI_STRUCT_SIZE``: up to the end of the struct's
last field) is checked against the `struct_size` that XLA writes into every struct,
at every call. At registration [`check_header`][] compares the mirrors' field names
and the API version with the header that ships with the installed jaxlib.

At run time the handler checks, before it touches a buffer: the call frame's and the
API's sizes and the API's major version (if these fail nothing can be trusted, and it
returns without writing anything, which the first-use self-check of `gearjax._kernel`
catches); then the stage, the number and kinds of arguments and results, and every
buffer's dtype, rank and dimensions. A failed check fills the result with NaN when the
result buffer itself checked out, and fails the call with an error message from
XLA's `XLA_FFI_Error_Create`.
"""

from __future__ import annotations

import ctypes as C
import re
from pathlib import Path

API_MAJOR = 0
API_MINOR = 3

size_t = C.c_size_t
ptr = C.c_void_p
enum = C.c_int


class XLA_FFI_Extension_Base(C.Structure):
    _fields_ = [("struct_size", size_t), ("type", enum), ("next", ptr)]
    last = "next"


class XLA_FFI_Api_Version(C.Structure):
    _fields_ = [("struct_size", size_t), ("extension_start", ptr), ("major_version", C.c_int),
                ("minor_version", C.c_int)]  # fmt: skip
    last = "minor_version"


class XLA_FFI_Error_Create_Args(C.Structure):
    _fields_ = [("struct_size", size_t), ("extension_start", ptr), ("message", ptr), ("errc", enum)]
    last = "errc"


class XLA_FFI_Buffer(C.Structure):
    _fields_ = [("struct_size", size_t), ("extension_start", ptr), ("dtype", enum), ("data", ptr),
                ("rank", C.c_int64), ("dims", ptr)]  # fmt: skip
    last = "dims"


class XLA_FFI_Args(C.Structure):
    _fields_ = [("struct_size", size_t), ("extension_start", ptr), ("size", C.c_int64), ("types", ptr),
                ("args", ptr)]  # fmt: skip
    last = "args"


class XLA_FFI_Rets(C.Structure):
    _fields_ = [("struct_size", size_t), ("extension_start", ptr), ("size", C.c_int64), ("types", ptr),
                ("rets", ptr)]  # fmt: skip
    last = "rets"


class XLA_FFI_Attrs(C.Structure):
    _fields_ = [("struct_size", size_t), ("extension_start", ptr), ("size", C.c_int64), ("types", ptr),
                ("names", ptr), ("attrs", ptr)]  # fmt: skip
    last = "attrs"


class XLA_FFI_CallFrame(C.Structure):
    _fields_ = [("struct_size", size_t), ("extension_start", ptr), ("api", ptr), ("ctx", ptr),
                ("stage", enum), ("args", XLA_FFI_Args), ("rets", XLA_FFI_Rets), ("attrs", XLA_FFI_Attrs),
                ("future", ptr)]  # fmt: skip
    last = "attrs"  # the header's XLA_FFI_DEFINE_STRUCT_TRAITS(XLA_FFI_CallFrame, attrs)


class XLA_FFI_Api(C.Structure):
    """The head of the API table: the handler needs only `XLA_FFI_Error_Create`."""

    _fields_ = [("struct_size", size_t), ("extension_start", ptr), ("api_version", XLA_FFI_Api_Version),
                ("internal_api", ptr), ("XLA_FFI_Error_Create", ptr)]  # fmt: skip
    last = "XLA_FFI_Error_Create"


class XLA_FFI_Metadata(C.Structure):
    _fields_ = [("struct_size", size_t), ("api_version", XLA_FFI_Api_Version), ("traits", C.c_uint32),
                ("state_type_id", C.c_int64)]  # fmt: skip
    last = "traits"


class XLA_FFI_Metadata_Extension(C.Structure):
    _fields_ = [("extension_base", XLA_FFI_Extension_Base), ("metadata", ptr)]
    last = "metadata"


MIRRORS = (XLA_FFI_Extension_Base, XLA_FFI_Api_Version, XLA_FFI_Error_Create_Args, XLA_FFI_Buffer,
           XLA_FFI_Args, XLA_FFI_Rets, XLA_FFI_Attrs, XLA_FFI_CallFrame, XLA_FFI_Api, XLA_FFI_Metadata,
           XLA_FFI_Metadata_Extension)  # fmt: skip

# Enumerations of the header used by the handler.
EXTENSION_METADATA = 1
STAGE_EXECUTE = 3
ARG_BUFFER = 1
RET_BUFFER = 1
ERROR_INVALID_ARGUMENT = 3
ERROR_FAILED_PRECONDITION = 9
DTYPE_CODES = {"float32": 11, "float64": 12, "int32": 4}


def struct_size(mirror) -> int:
    """The header's ``XLA_FFI_STRUCT_SIZE`` of a struct: the end of its last field."""
    f = getattr(mirror, mirror.last)
    return f.offset + f.size


def offset(mirror, *path: str) -> int:
    """The byte offset of a (nested) field, e.g. `offset(XLA_FFI_CallFrame, "args", "size")`."""
    total, m = 0, mirror
    for name in path:
        f = getattr(m, name)
        total += f.offset
        m = dict(m._fields_)[name]
    return total


class HeaderMismatch(Exception):
    """The installed jaxlib's FFI header does not match the mirrors of this module."""


def header_path() -> Path | None:
    try:
        import jax.ffi

        path = Path(jax.ffi.include_dir()) / "xla" / "ffi" / "api" / "c_api.h"
    except Exception:  # noqa: BLE001 - no header shipped: nothing to compare
        return None
    return path if path.exists() else None


def _struct_fields(text: str, name: str) -> list[str] | None:
    m = re.search(r"struct\s+" + name + r"\s*\{(.*?)\};", text, flags=re.S)
    if m is None:
        return None
    body = re.sub(r"//[^\n]*", "", m.group(1))
    body = re.sub(r"/\*.*?\*/", "", body, flags=re.S)
    fields = []
    for stmt in body.split(";"):
        stmt = stmt.strip()
        if not stmt:
            continue
        call = re.fullmatch(r"_XLA_FFI_API_STRUCT_FIELD\((\w+)\)", stmt)
        if call:
            fields.append(call.group(1))
            continue
        fn = re.search(r"\(\s*\*\s*(\w+)\s*\)", stmt)  # a function pointer field
        fields.append(fn.group(1) if fn else re.findall(r"\w+", stmt)[-1])
    return fields


def check_header(text: str | None = None) -> None:
    """Compare the mirrors with ``c_api.h``: the API version, and every mirrored
    struct's field names in order (a mirror may stop before the header's struct ends).
    Raises [`HeaderMismatch`][] naming the first difference. Without a header (a jaxlib
    that ships none) only the run-time checks of the handler remain."""
    if text is None:
        path = header_path()
        if path is None:
            return
        text = path.read_text()
    major = re.search(r"#define\s+XLA_FFI_API_MAJOR\s+(\d+)", text)
    minor = re.search(r"#define\s+XLA_FFI_API_MINOR\s+(\d+)", text)
    if major is None or minor is None:
        raise HeaderMismatch("c_api.h defines no XLA_FFI_API_MAJOR/MINOR")
    version = (int(major.group(1)), int(minor.group(1)))
    if version[0] != API_MAJOR or version[1] < API_MINOR:
        raise HeaderMismatch(f"XLA FFI API version {version[0]}.{version[1]}, the kernel supports "
                             f"{API_MAJOR}.{API_MINOR} and later minor versions")  # fmt: skip
    for mirror in MIRRORS:
        fields = _struct_fields(text, mirror.__name__)
        ours = [f[0] for f in mirror._fields_]
        if fields is None:
            raise HeaderMismatch(f"c_api.h has no struct {mirror.__name__}")
        if fields[: len(ours)] != ours:
            raise HeaderMismatch(f"struct {mirror.__name__}: c_api.h has fields {fields}, the mirror {ours}")


def _constants() -> dict[str, int]:
    """Every offset and size the handler uses, by name."""
    CF, B, A, R, AV, API = (XLA_FFI_CallFrame, XLA_FFI_Buffer, XLA_FFI_Args, XLA_FFI_Rets,
                            XLA_FFI_Api_Version, XLA_FFI_Api)  # fmt: skip
    MD, MDX, EB, EC = XLA_FFI_Metadata, XLA_FFI_Metadata_Extension, XLA_FFI_Extension_Base, XLA_FFI_Error_Create_Args
    return {
        "CF_SIZE": struct_size(CF),
        "CF_STRUCT_SIZE": offset(CF, "struct_size"),
        "CF_EXT": offset(CF, "extension_start"),
        "CF_API": offset(CF, "api"),
        "CF_STAGE": offset(CF, "stage"),
        "CF_ARGS_SIZE_FIELD": offset(CF, "args", "struct_size"),
        "CF_NARGS": offset(CF, "args", "size"),
        "CF_ARG_TYPES": offset(CF, "args", "types"),
        "CF_ARGS": offset(CF, "args", "args"),
        "CF_RETS_SIZE_FIELD": offset(CF, "rets", "struct_size"),
        "CF_NRETS": offset(CF, "rets", "size"),
        "CF_RET_TYPES": offset(CF, "rets", "types"),
        "CF_RETS": offset(CF, "rets", "rets"),
        "ARGS_SIZE": struct_size(A),
        "RETS_SIZE": struct_size(R),
        "B_SIZE": struct_size(B),
        "B_STRUCT_SIZE": offset(B, "struct_size"),
        "B_DTYPE": offset(B, "dtype"),
        "B_DATA": offset(B, "data"),
        "B_RANK": offset(B, "rank"),
        "B_DIMS": offset(B, "dims"),
        "API_SIZE": struct_size(API),
        "API_MAJOR_FIELD": offset(API, "api_version", "major_version"),
        "API_MINOR_FIELD": offset(API, "api_version", "minor_version"),
        "API_ERROR_CREATE": offset(API, "XLA_FFI_Error_Create"),
        "EB_SIZE": struct_size(EB),
        "EB_TYPE": offset(EB, "type"),
        "MDX_SIZE": struct_size(MDX),
        "MDX_METADATA": offset(MDX, "metadata"),
        "MD_SIZE": struct_size(MD),
        "MD_AV_SIZE": offset(MD, "api_version", "struct_size"),
        "MD_AV_EXT": offset(MD, "api_version", "extension_start"),
        "MD_AV_MAJOR": offset(MD, "api_version", "major_version"),
        "MD_AV_MINOR": offset(MD, "api_version", "minor_version"),
        "MD_TRAITS": offset(MD, "traits"),
        "MD_STATE_TYPE": offset(MD, "state_type_id"),
        "MD_STATE_TYPE_END": offset(MD, "state_type_id") + 8,
        "AV_SIZE": struct_size(AV),
        "EC_SIZE": struct_size(EC),
        "EC_STRUCT_SIZE": offset(EC, "struct_size"),
        "EC_MESSAGE": offset(EC, "message"),
        "EC_ERRC": offset(EC, "errc"),
        "API_MAJOR": API_MAJOR,
        "API_MINOR": API_MINOR,
        "EXTENSION_METADATA": EXTENSION_METADATA,
        "STAGE_EXECUTE": STAGE_EXECUTE,
        "ARG_BUFFER": ARG_BUFFER,
        "RET_BUFFER": RET_BUFFER,
        "ERRC": ERROR_INVALID_ARGUMENT,
    }


_MESSAGES = (
    "wrong number of arguments or results",
    "an argument or result is not a buffer",
    "an XLA_FFI_Buffer is smaller than the kernel's mirror of it",
    "a buffer has the wrong dtype",
    "a buffer has the wrong rank",
    "a buffer has the wrong dimensions",
    "XLA_FFI_Args or XLA_FFI_Rets is smaller than the kernel's mirror of it",
)

_RUNTIME = '''

@intrinsic
def _ptr(typingctx, addr):
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], cgutils.voidptr_t)
    return types.voidptr(types.int64), codegen


@intrinsic
def _addr(typingctx, p):
    def codegen(context, builder, signature, args):
        return builder.ptrtoint(args[0], ir.IntType(64))
    return types.int64(types.voidptr), codegen


@intrinsic
def _call_ptr(typingctx, fn, arg):
    """Call the C function `void* fn(void*)` at address `fn`."""
    def codegen(context, builder, signature, args):
        vp = ir.IntType(8).as_pointer()
        f = builder.inttoptr(args[0], ir.FunctionType(vp, [vp]).as_pointer())
        return builder.ptrtoint(builder.call(f, [builder.inttoptr(args[1], vp)]), ir.IntType(64))
    return types.int64(types.int64, types.int64), codegen


# Loads and stores at an address, as intrinsics (inlined njit functions cost numba a
# pipeline of passes at every call site: seconds for the handler's 60 of them).
def _load(width):
    def impl(typingctx, addr):
        def codegen(context, builder, signature, args):
            return builder.load(builder.inttoptr(args[0], ir.IntType(width).as_pointer()))
        return getattr(types, f"int{width}")(types.int64), codegen
    return intrinsic(impl)


def _store(width):
    def impl(typingctx, addr, v):
        def codegen(context, builder, signature, args):
            value = context.cast(builder, args[1], signature.args[1], getattr(types, f"int{width}"))
            builder.store(value, builder.inttoptr(args[0], ir.IntType(width).as_pointer()))
            return context.get_dummy_value()
        return types.none(types.int64, v), codegen
    return intrinsic(impl)


_i64, _i32, _set64, _set32 = _load(64), _load(32), _store(64), _store(32)


@njit
def _error(api, code):
    """An XLA_FFI_Error made by XLA's own XLA_FFI_Error_Create (it copies the message)."""
    buf = np.zeros(EC_SIZE // 8 + 1, np.int64)
    a = buf.ctypes.data
    _set64(a + EC_STRUCT_SIZE, EC_SIZE)
    _set64(a + EC_MESSAGE, MESSAGES.ctypes.data + MESSAGE_STARTS[code])
    _set32(a + EC_ERRC, ERRC)
    return _call_ptr(_i64(api + API_ERROR_CREATE), a)


@njit
def _buffer_ok(b, dtype, rank):
    """0 when buffer `b` has the struct size, dtype and rank asked for, else an error code."""
    if _i64(b + B_STRUCT_SIZE) < B_SIZE:
        return 3
    if _i32(b + B_DTYPE) != dtype:
        return 4
    if _i64(b + B_RANK) != rank:
        return 5
    return 0


@njit
def _dim(b, k):
    return _i64(_i64(b + B_DIMS) + 8 * k)


@njit
def _metadata(ext):
    """Answer XLA's metadata query (the API version the handler was built for)."""
    if _i64(ext) < MDX_SIZE or _i32(ext + EB_TYPE) != EXTENSION_METADATA:
        return
    md = _i64(ext + MDX_METADATA)
    if md == 0 or _i64(md) < MD_SIZE:
        return
    _set64(md + MD_AV_SIZE, AV_SIZE)
    _set64(md + MD_AV_EXT, 0)
    _set32(md + MD_AV_MAJOR, API_MAJOR)
    _set32(md + MD_AV_MINOR, API_MINOR)
    _set32(md + MD_TRAITS, 0)
    if _i64(md) >= MD_STATE_TYPE_END:
        _set64(md + MD_STATE_TYPE, 0)


@njit
def _handle(f):
    if _i64(f + CF_STRUCT_SIZE) < CF_SIZE:  # an unknown call frame: touch nothing
        return 0
    ext = _i64(f + CF_EXT)
    if ext != 0:
        _metadata(ext)
        return 0
    api = _i64(f + CF_API)
    if api == 0 or _i64(api) < API_SIZE:
        return 0
    if _i32(api + API_MAJOR_FIELD) != API_MAJOR or _i32(api + API_MINOR_FIELD) < API_MINOR:
        return 0
    if _i32(f + CF_STAGE) != STAGE_EXECUTE:
        return 0
    if _i64(f + CF_ARGS_SIZE_FIELD) < ARGS_SIZE or _i64(f + CF_RETS_SIZE_FIELD) < RETS_SIZE:
        return _error(api, 6)
    if _i64(f + CF_NARGS) != NARGS or _i64(f + CF_NRETS) != 1:
        return _error(api, 0)
    at, av = _i64(f + CF_ARG_TYPES), _i64(f + CF_ARGS)
    rt, rv = _i64(f + CF_RET_TYPES), _i64(f + CF_RETS)
    for k in range(NARGS):
        if _i32(at + 4 * k) != ARG_BUFFER:
            return _error(api, 1)
    if _i32(rt) != RET_BUFFER:
        return _error(api, 1)
    out = _i64(rv)
    code = _buffer_ok(out, DTYPE_CODE, 3)
    if code != 0:
        return _error(api, code)
    nblk = _dim(out, 0)
    if nblk < 0 or _dim(out, 1) != ROWS[0] or _dim(out, 2) != W:
        return _error(api, 5)
    Yo = carray(_ptr(_i64(out + B_DATA)), (nblk * ROWS[0] * W,), DTYPE)
    for k in range(NARGS):
        b = _i64(av + 8 * k)
        code = _buffer_ok(b, DTYPE_CODE if k < NARGS - 1 else INT32_CODE, 3 if k < NARGS - 1 else 1)
        if code == 0 and k < NARGS - 1:
            if _dim(b, 0) != nblk or _dim(b, 1) != ROWS[k] or _dim(b, 2) != W:
                code = 5
        elif code == 0 and _dim(b, 0) != 2:  # (first step, number of steps)
            code = 5
        if code != 0:
            for j in range(Yo.size):
                Yo[j] = np.nan
            return _error(api, code)
    CALL_STEP
    return 0


@cfunc(types.voidptr(types.voidptr), cache=True, error_model="numpy")
def handler(frame):
    """An XLA FFI handler (xla/ffi/api/c_api.h): checks the call, then runs `step`."""
    return _ptr(_handle(_addr(frame)))
'''


def handler_source(rows: tuple[int, ...], dtype: str, W: int) -> str:
    """The handler of a kernel `step(*buffers, it, K, out, nblk)` whose array arguments
    have `rows[k]` rows (the result has `rows[0]`), followed by an int32 pair: the first
    step index and the number of steps."""
    n_arrays = len(rows)
    consts = _constants()
    head = [f"{k} = {v}" for k, v in consts.items()]
    head += [f"NARGS = {n_arrays + 1}", f"ROWS = {tuple(rows)!r}", f"DTYPE_CODE = {DTYPE_CODES[dtype]}",
             f"INT32_CODE = {DTYPE_CODES['int32']}"]  # fmt: skip
    texts = [("gearjax kernel: " + m).encode() + b"\0" for m in _MESSAGES]
    starts = [sum(len(t) for t in texts[:k]) for k in range(len(texts))]
    head.append(f"MESSAGES = np.frombuffer({b''.join(texts)!r}, np.uint8)")
    head.append(f"MESSAGE_STARTS = np.array({starts!r}, np.int64)")
    bufs = [f"carray(_ptr(_i64(_i64(av + {8 * k}) + B_DATA)), (nblk * {r} * W,), DTYPE)" for k, r in enumerate(rows)]
    it = f"carray(_ptr(_i64(_i64(av + {8 * n_arrays}) + B_DATA)), (2,), np.int32)"
    call = f"steps = {it}\n    step({', '.join(bufs)}, steps[0], steps[1], Yo, nblk)"
    return "\n".join(head) + "\n" + _RUNTIME.replace("CALL_STEP", call)
