"""The fused CPU step: one GearRK4 step of a whole batch as a single compiled loop.

XLA's CPU backend splits the RK4 step into about 130 loop fusions, each of which
writes a vector the size of the batch to memory (``docs/performance.md``). This module
writes the same step, the same arithmetic in the same order as
[`gearjax._solve.GearRK4`][], as one loop over the lanes, compiles it with numba (its
LLVM vectorises the loop across lanes) and hands it to XLA as an FFI custom call.
It is the integrator's step, called from inside the compiled sweep: the loop over
steps, the Poincare sampling and the status checks stay in JAX.

Layout. A batch is cut into blocks of `W` lanes ("array of structures of arrays"):

- the state is `(blocks, 36, W)`: the 34 state entries, then $\\cos\\theta$, $\\sin\\theta$
  of the forcing phase;
- the constants are `(blocks, 31 + 2 n_h + 4, W)`: the 31 scalar parameters in
  `SCALAR_NAMES` order, the waveform coefficients (`waveform_coefficients`, one
  cosine and one sine row per harmonic), then $\\cos(\\omega h/2)$, $\\sin(\\omega h/2)$,
  the step $h$ and the lane's step count $n$.

A lane whose step count is reached (`step index >= n`) is copied unchanged, so each
point takes exactly its own number of steps whatever batch it is in.

The kernel has a JVP rule (the same step in JAX), so forward-mode derivatives
(`jax.jvp`, `jax.jacfwd`) pass through it. The generated source is written to
``$XDG_CACHE_HOME/gearjax/kernels`` and numba caches its machine code there.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import re
import sys
import tempfile
from pathlib import Path

import jax
import jax.numpy as jnp

from ._model import N_STATE, SCALAR_NAMES, _unchecked

#: Lanes per block: LLVM vectorises the inner loop over a block (16 lanes, that is
#: four AVX2 vectors of float64, or two of float32).
W = 16
N_ROWS_STATE = N_STATE + 2
N_SCALAR = len(SCALAR_NAMES)


def n_const_rows(n_harmonics: int) -> int:
    return N_SCALAR + 2 * n_harmonics + 4


def available() -> bool:
    """Whether numba, which compiles the fused kernel, is importable (the backend is
    checked by `SolverSettings.fused`)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


# ----------------------------------------------------------------------------------
# Source generation. Every line mirrors `_model.phase_vector_field` and
# `_solve._gear_rk4_step`; `tests/test_kernel.py` holds them equal to 1e-14 relative.


def _rhs_lines(y: str, st: str, ct: str, nh: int, out: str) -> list[str]:
    q = [f"{y}{j}" for j in range(17)]
    v = [f"{y}{j}" for j in range(17, 34)]
    L = [
        # line-of-action angle, algebraically (`_model.loa_angle`)
        f"dX = {q[9]} - {q[1]}",
        f"dY = {q[10]} - {q[2]}",
        "lx = l0 + dX",
        "ell2 = lx * lx + dY * dY",
        "r = math.sqrt(max(ell2 - rho * rho, 0.0))",
        "inv = 1.0 / ell2",
        "s = (r * lx - rho * dY) * inv if dyn else s_fix",
        "c = (rho * lx + r * dY) * inv if dyn else c_fix",
        # mesh deflection and force (`_model._mesh_force`)
        f"lam = ({q[1]} - {q[9]}) * s + ({q[2]} - {q[10]}) * c + {q[0]}",
        f"dlam = ({v[1]} - {v[9]}) * s + ({v[2]} - {v[10]}) * c + {v[0]}",
        f"w = wc0 * {ct} - ws0 * {st}",
    ]
    if nh > 1:
        L += [f"ck = {ct}", f"sk = {st}"]
        for k in range(1, nh):
            L += [f"ck, sk = ck * {ct} - sk * {st}, sk * {ct} + ck * {st}", f"w = w + wc{k} * ck - ws{k} * sk"]
    L += [
        "K = 1.0 + K1 * w",
        "u1 = lam - B",
        "u2 = lam + B",
        "f = 0.5 * (u1 + math.sqrt(u1 * u1 + e2)) + 0.5 * (u2 - math.sqrt(u2 * u2 + e2))",
        "P = K * f + xi * dlam",
        f"D1x = {q[1]} - delta1 * {q[5]} - delta2 * {q[3]}",
        f"D1y = {q[2]} - delta1 * {q[6]} - delta2 * {q[4]}",
        f"D2x = {q[9]} - delta3 * {q[13]} - delta4 * {q[11]}",
        f"D2y = {q[10]} - delta3 * {q[14]} - delta4 * {q[12]}",
        f"G1x = Kb * D1x + xCb * ({v[1]} - delta1 * {v[5]} - delta2 * {v[3]})",
        f"G1y = Kb * D1y + xCb * ({v[2]} - delta1 * {v[6]} - delta2 * {v[4]})",
        f"G2x = Kb * D2x + xCb * ({v[9]} - delta3 * {v[13]} - delta4 * {v[11]})",
        f"G2y = Kb * D2y + xCb * ({v[10]} - delta3 * {v[14]} - delta4 * {v[12]})",
        # swing (`phase_vector_field`)
        "aP = math.sqrt(P * P + e2)",
        "u = math.sqrt(max(aP / P_full, 0.0))",
        "w1 = u - 1.0",
        "m1u = u - 0.5 * (w1 + math.sqrt(w1 * w1 + e2))",
        "Md = P * (0.5 - 0.4 * m1u)",
    ]
    acc = [None] * 34
    acc[:17] = v
    acc[17] = f"F_M + Fw * {st} - P"
    acc[18], acc[19] = "M1 * (-P * s - G1x)", "M1 * (-P * c - G1y)"
    acc[26], acc[27] = "M2 * (P * s - G2x)", "M2 * (P * c - G2y)"
    for j, Mb, d, G, i in (
        (20, "Mb1", "delta2", "G1x", 3), (21, "Mb1", "delta2", "G1y", 4),
        (22, "Mb2", "delta1", "G1x", 5), (23, "Mb2", "delta1", "G1y", 6),
        (28, "Mb3", "delta4", "G2x", 11), (29, "Mb3", "delta4", "G2y", 12),
        (30, "Mb4", "delta3", "G2x", 13), (31, "Mb4", "delta3", "G2y", 14),
    ):  # fmt: skip
        acc[j] = f"{Mb} * ({d} * {G} - Kbxy * {q[i]} - xCbxy * {v[i]})"
    acc[24] = f"-Kt1 * {q[7]} - Ct1 * {v[7]} - S1 * Md * c"
    acc[25] = f"-Kt1 * {q[8]} - Ct1 * {v[8]} - S1 * Md * s"
    acc[32] = f"-Kt2 * {q[15]} - Ct2 * {v[15]} + S2 * Md * c"
    acc[33] = f"-Kt2 * {q[16]} - Ct2 * {v[16]} + S2 * Md * s"
    return L + [f"{out}{j} = {a}" for j, a in enumerate(acc)]


def _step_source(nh: int) -> list[str]:
    """`step(Y, C, it, Yo, nblk)`: one RK4 step of every lane (flat buffers)."""
    ns, nc = N_ROWS_STATE, n_const_rows(nh)
    L = [
        "@njit(cache=True, boundscheck=False, error_model='numpy')",
        "def step(Y, C, it, Yo, nblk):",
        "    for blk in range(nblk):",
        f"        yb = blk * {ns * W}",
        f"        cb_ = blk * {nc * W}",
        # a block whose lanes have all taken their steps is copied, not computed
        f"        n_blk = C[cb_ + {(nc - 1) * W}]",
        f"        for l in range(1, {W}):",
        f"            n_blk = max(n_blk, C[cb_ + {(nc - 1) * W} + l])",
        "        if it >= n_blk:",
        f"            for j in range({ns * W}):",
        "                Yo[yb + j] = Y[yb + j]",
        "            continue",
        f"        for l in range({W}):",
    ]
    body: list[str] = []
    b = body.append
    for k, name in enumerate(SCALAR_NAMES):
        b(f"{name} = C[cb_ + {k * W} + l]")
    for k in range(nh):
        b(f"wc{k} = C[cb_ + {(N_SCALAR + 2 * k) * W} + l]")
        b(f"ws{k} = C[cb_ + {(N_SCALAR + 2 * k + 1) * W} + l]")
    r = N_SCALAR + 2 * nh
    b(f"ch = C[cb_ + {r * W} + l]")
    b(f"sh = C[cb_ + {(r + 1) * W} + l]")
    b(f"h = C[cb_ + {(r + 2) * W} + l]")
    b(f"active = it < C[cb_ + {(r + 3) * W} + l]")
    for j in range(ns):
        b(f"y{j} = Y[yb + {j * W} + l]")
    b("c0, s0 = y34, y35")
    b("dyn = dynamic_phi != 0.0")
    b("c_fix = rho / l0")
    b("s_fix = math.sqrt(max(1.0 - c_fix * c_fix, 0.0))")
    b("e2 = eps * eps")
    b("xCb = xi * Cb")
    b("xCbxy = xi * Cbxy")
    b("Fw = F_e * (omega * omega)")
    b("half = 0.5 * h")
    b("cm = c0 * ch - s0 * sh")
    b("sm = s0 * ch + c0 * sh")
    b("ce = cm * ch - sm * sh")
    b("se = sm * ch + cm * sh")
    body += _rhs_lines("y", "s0", "c0", nh, "k1_")
    body += [f"t{j} = y{j} + half * k1_{j}" for j in range(34)]
    body += _rhs_lines("t", "sm", "cm", nh, "k2_")
    body += [f"t{j} = y{j} + half * k2_{j}" for j in range(34)]
    body += _rhs_lines("t", "sm", "cm", nh, "k3_")
    body += [f"t{j} = y{j} + h * k3_{j}" for j in range(34)]
    body += _rhs_lines("t", "se", "ce", nh, "k4_")
    body += ["h6 = h / 6.0"]
    for j in range(34):
        b(f"Yo[yb + {j * W} + l] = y{j} + h6 * (k1_{j} + 2.0 * (k2_{j} + k3_{j}) + k4_{j}) if active else y{j}")
    b(f"Yo[yb + {34 * W} + l] = ce if active else c0")
    b(f"Yo[yb + {35 * W} + l] = se if active else s0")
    return L + ["            " + line for line in body]


_HANDLER = '''

@intrinsic
def _ptr(typingctx, addr):
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], cgutils.voidptr_t)
    return types.voidptr(types.int64), codegen


@cfunc(types.voidptr(types.voidptr), cache=True, error_model="numpy")
def handler(frame):
    """An XLA FFI handler (xla/ffi/api/c_api.h): args (state, constants, step index),
    one result (the new state)."""
    f = carray(frame, (15,), np.int64)
    if f[1] != 0:  # extension: XLA asks for the handler's metadata
        ext = f[1]
        if carray(_ptr(ext), (4,), np.int32)[2] == 1:
            md = carray(_ptr(ext), (4,), np.int64)[3]
            m64 = carray(_ptr(md), (6,), np.int64)
            m32 = carray(_ptr(md), (12,), np.int32)
            m64[1] = 24  # XLA_FFI_Api_Version struct size
            m64[2] = 0
            m32[6] = 0  # XLA_FFI_API_MAJOR
            m32[7] = 3  # XLA_FFI_API_MINOR
            m32[8] = 0  # traits
            m64[5] = 0  # no state type
            return _ptr(0)
    if carray(frame, (10,), np.int32)[8] != 3:  # only the EXECUTE stage does work
        return _ptr(0)
    args = carray(_ptr(f[9]), (3,), np.int64)
    rets = carray(_ptr(f[14]), (1,), np.int64)
    by = carray(_ptr(args[0]), (6,), np.int64)
    nblk = carray(_ptr(by[5]), (1,), np.int64)[0]
    bc = carray(_ptr(args[1]), (6,), np.int64)
    bi = carray(_ptr(args[2]), (6,), np.int64)
    bo = carray(_ptr(rets[0]), (6,), np.int64)
    Y = carray(_ptr(by[3]), (nblk * NS * W,), DTYPE)
    C = carray(_ptr(bc[3]), (nblk * NC * W,), DTYPE)
    it = carray(_ptr(bi[3]), (1,), np.int32)[0]
    Yo = carray(_ptr(bo[3]), (nblk * NS * W,), DTYPE)
    step(Y, C, it, Yo, nblk)
    return _ptr(0)
'''


def _typed_literals(lines: list[str]) -> tuple[list[str], list[str]]:
    """Float literals as named constants of the kernel's dtype (so float32 stays float32)."""
    found: dict[str, str] = {}

    def sub(m):
        name = "F_" + m.group(0).replace(".", "_")
        found[m.group(0)] = name
        return name

    out = [re.sub(r"(?<![\w.])\d+\.\d+", sub, line) for line in lines]
    return out, [f"{name} = DTYPE({lit})" for lit, name in sorted(found.items())]


def module_source(nh: int, dtype: str) -> str:
    body, literals = _typed_literals(_step_source(nh))
    head = [
        f'"""Generated by gearjax._kernel for {nh} harmonic(s), {dtype}. Do not edit."""',
        "import math",
        "import numpy as np",
        "from numba import carray, cfunc, njit, types",
        "from numba.core import cgutils",
        "from numba.extending import intrinsic",
        "",
        f"W = {W}",
        f"NS = {N_ROWS_STATE}",
        f"NC = {n_const_rows(nh)}",
        f"DTYPE = np.{dtype}",
        *literals,
        "",
        "",
    ]
    return "\n".join(head + body) + "\n" + _HANDLER


def _kernel_dir() -> Path:
    root = os.environ.get("GEARJAX_KERNEL_DIR")
    if root is None:
        root = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "gearjax" / "kernels"
    path = Path(root)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError:
        path = Path(tempfile.gettempdir()) / f"gearjax-kernels-{os.getuid()}"
        path.mkdir(parents=True, exist_ok=True)
    return path


@functools.cache
def _load(nh: int, dtype: str):
    """Compile (or load from numba's cache) the kernel, and register it with XLA."""
    src = module_source(nh, dtype)
    digest = hashlib.sha1(src.encode()).hexdigest()[:12]
    name = f"gearjax_step_h{nh}_{dtype}_{digest}"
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


def _ffi_step(y, consts, it):
    nh = (consts.shape[1] - N_SCALAR - 4) // 2
    name, _ = _load(nh, jnp.dtype(y.dtype).name)
    call = jax.ffi.ffi_call(name, jax.ShapeDtypeStruct(y.shape, y.dtype), vmap_method="sequential")
    return call(y, consts, jnp.asarray(it, jnp.int32))


@jax.custom_jvp
def fused_step(y, consts, it):
    """One RK4 step of a packed batch: `y` `(blocks, 36, W)`, `consts`
    `(blocks, n_const_rows, W)`, `it` the step index. Returns the new packed state."""
    return _ffi_step(y, consts, it)


@fused_step.defjvp
def _fused_step_jvp(primals, tangents):
    y, consts, it = primals
    dy, dconsts, _ = tangents
    out = fused_step(y, consts, it)
    _, dout = jax.jvp(lambda a, b: reference_step(a, b, it), (y, consts), (dy, dconsts))
    return out, dout


# ----------------------------------------------------------------------------------
# Packing, and the same step in plain JAX (for derivatives and for the tests).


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
    lanes = h.shape[0]
    wc, ws = wave
    rows = [jnp.broadcast_to(getattr(p, name), (lanes,)) for name in SCALAR_NAMES]
    for k in range(wc.shape[-1]):
        rows += [jnp.broadcast_to(wc[..., k], (lanes,)), jnp.broadcast_to(ws[..., k], (lanes,))]
    rows += [ch, sh, h, n.astype(h.dtype)]
    return pack(jnp.stack(rows))


def reference_step(y, consts, it):
    """[`fused_step`][] in JAX, through `_solve._gear_rk4_step` (used for its JVP)."""
    from ._solve import _gear_rk4_step

    Y, C = unpack(y), unpack(consts)
    nh = (C.shape[0] - N_SCALAR - 4) // 2
    wc = jnp.stack([C[N_SCALAR + 2 * k] for k in range(nh)], axis=-1)
    ws = jnp.stack([C[N_SCALAR + 2 * k + 1] for k in range(nh)], axis=-1)
    p = _unchecked({**{name: C[k] for k, name in enumerate(SCALAR_NAMES)}, "harmonics": wc, "harmonic_phases": ws})
    r = N_SCALAR + 2 * nh
    ch, sh, h, n = C[r], C[r + 1], C[r + 2], C[r + 3]
    y1, c1, s1 = _gear_rk4_step(p, (wc, ws), Y[:N_STATE], h, Y[N_STATE], Y[N_STATE + 1], ch, sh)
    new = jnp.concatenate([y1, c1[None], s1[None]])
    return pack(jnp.where(jnp.asarray(it, n.dtype) < n, new, Y))
