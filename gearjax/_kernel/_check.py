"""The first use of a kernel in a process: compared with the JAX step on a small batch."""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import re
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from .. import _model, _observe
from .._model import N_STATE
from . import _reference
from ._compile import KernelUnavailable, _call, load
from ._layout import N_ROWS_STATE, W, pack
from ._source import Spec, _outside_traces, traced_text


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
    if spec.observe:
        # Accumulators as a recording that has run a few steps: history, rotators, weights.
        acc = np.array(_observe.observe_start(jnp.asarray(y[:N_STATE], dt), jnp.asarray(y[N_STATE + 1], dt),
                                              jnp.asarray(y[N_STATE], dt), p, h, None, layout.model))  # fmt: skip
        acc[_observe.COUNT] = 3.0
        acc[_observe.LAM_1] += rng.normal(0, 0.01, lanes)
        acc[_observe.P_1] += rng.normal(0, 0.01, lanes)
        acc[_observe.FOURIER :] = rng.normal(0, 1, acc[_observe.FOURIER :].shape)
        y = pack(jnp.asarray(np.concatenate([y, acc]), dt))
        return (y, consts), lambda it, z=y: _reference.reference_observed_step(z, consts, it, layout)
    rows = [y] + [rng.normal(0, 1, (N_ROWS_STATE, lanes)) for _ in range(m)]
    y = pack(jnp.asarray(np.concatenate(rows), dt))
    if spec.const_tangents:
        dconsts = pack(jnp.asarray(rng.normal(0, 1, (layout.rows, lanes)), dt))

        def ref(it, z=y):
            f = functools.partial(_reference.reference_step, it=it, layout=layout)
            out, dout = jax.jvp(f, (z[:, :N_ROWS_STATE], consts), (z[:, N_ROWS_STATE:], dconsts))
            return jnp.concatenate([out, dout], axis=1)

        return (y, consts, dconsts), ref
    if m:
        return (y, consts), lambda it, z=y: _reference.reference_tangent_step(z, consts, it, layout, m)
    return (y, consts), lambda it, z=y: _reference.reference_step(z, consts, it, layout)


@functools.cache
def _self_check(spec: Spec, source_key: str) -> None:
    del source_key  # part of the cache key only: a changed model is checked again
    buffers, reference = _check_batch(spec)
    tol = 1e-12 if spec.layout.dtype == "float64" else 2e-5

    def compare(out, ref, what):
        # In float64 whatever the kernel's dtype: 1e-300 is 0 in float32, and the observing
        # kernel's accumulator rows start at zero (0 / 0 would fail every float32 check).
        out, ref = np.asarray(out, np.float64), np.asarray(ref, np.float64)
        scale = np.max(np.abs(ref), axis=(0, 2), keepdims=True) + 1e-300
        err = float(np.max(np.abs(out - ref) / scale))
        if not (np.isfinite(out).all() and err <= tol):
            raise KernelUnavailable(f"the fused {spec.tag} kernel differs from the JAX step by {err:.3g} "
                                    f"(relative, {what}; the check allows {tol:g})")  # fmt: skip

    # One program of the kernel's call (the step index and the count are arguments) and
    # one of the reference's step from the batch's state, which is a constant of that
    # program: XLA folds much of it (0.5 s to compile the observing step, against 4.7 s
    # with the state an argument and 7.5 s for three steps written out).
    call = jax.jit(lambda it, count, *b: _call(spec, *b, it=it, count=count))
    step = jax.jit(reference)
    # one step at 0, 1 and 3 (the lanes' counts are 0, 1 and 5): kernel against reference
    for it in (0, 1, 3):
        compare(call(jnp.int32(it), jnp.int32(1), *buffers), step(jnp.int32(it)), f"one step at {it}")
    # three steps in one call against three calls of one step (the kernel's loop)
    z = buffers[0]
    for k in range(3):
        z = call(jnp.int32(3 + k), jnp.int32(1), z, *buffers[1:])
    compare(call(jnp.int32(3), jnp.int32(3), *buffers), z, "three steps in one call")


@functools.cache
def _machine() -> str:
    """What a passed check depends on besides the kernel's source (which names its
    file): the versions of the libraries that compile and call it, and the CPU numba
    compiles for."""
    import platform

    import jaxlib
    import llvmlite
    import llvmlite.binding as llvm
    import numba

    return json.dumps(
        {
            "jax": jax.__version__,
            "jaxlib": jaxlib.__version__,
            "numba": numba.__version__,
            "llvmlite": llvmlite.__version__,
            "machine": platform.machine(),
            "cpu": llvm.get_host_cpu_name(),
            "features": llvm.get_host_cpu_features().flatten(),
        }
    )


def _checked_marker(module) -> Path:
    return Path(module.__file__).with_suffix(".checked")


def check(spec: Spec) -> None:
    """Make sure the kernel of `spec` can be used in this process: generate, compile,
    register it and compare it with the JAX step on a small batch. Raises
    [`KernelUnavailable`][] with the reason.

    The comparison runs once per kernel source and machine: a passed check leaves a
    marker beside the kernel's file (its source's hash names the file; the marker
    holds the versions of jax, jaxlib, numba and llvmlite and the CPU), and a later
    process that finds it does not compare again (it saves the seconds of tracing the
    JAX reference). `GEARJAX_KERNEL_CHECK=always` compares in every process."""
    try:
        _, module = load(spec)
        marker, machine = _checked_marker(module), _machine()
        always = os.environ.get("GEARJAX_KERNEL_CHECK", "") == "always"
        if always or not (marker.exists() and marker.read_text() == machine):
            _outside_traces(_self_check, spec, traced_text(spec))
            with contextlib.suppress(OSError):  # a folder we cannot write: check again next time
                tmp = marker.with_suffix(f".{os.getpid()}.tmp")
                tmp.write_text(machine)
                os.replace(tmp, marker)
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


def register_checked(name: str) -> bool:
    """Register the kernel `name` (an FFI target `gearjax_<tag>_<hash>`) from its file in
    the kernel folder, where its first-use check passed on this machine: what a program
    exported by another process needs before it runs (gearjax/_orbits/_cacheable.py).
    False where there is no such file or passed check, its source does not hash to its
    name, it does not compile, or `GEARJAX_KERNEL_CHECK=always` asks for the check."""
    from ._compile import _compile, _kernel_dir

    match = re.fullmatch(r"gearjax_(.+)_([0-9a-f]{16})", name)
    if match is None or os.environ.get("GEARJAX_KERNEL_CHECK", "") == "always":
        return False
    tag, digest = match.groups()
    path = _kernel_dir() / f"{name}.py"
    try:
        src = path.read_text()
        passed = path.with_suffix(".checked").read_text() == _machine()
    except OSError:
        return False
    if not passed or hashlib.sha1(src.encode()).hexdigest()[:16] != digest:
        return False
    try:
        _outside_traces(_compile, src, tag)
    except Exception:  # noqa: BLE001 - not usable here: the caller traces as usual
        return False
    return True
