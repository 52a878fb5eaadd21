"""Where gearjax keeps what it compiles, between processes.

Four caches live under one folder, `$GEARJAX_CACHE_DIR` (default
`$XDG_CACHE_HOME/gearjax`, i.e. `~/.cache/gearjax`):

- `jax/`: JAX's persistent compilation cache, switched on when gearjax is imported
  (unless the user has set `jax_compilation_cache_dir` already, e.g. with
  `JAX_COMPILATION_CACHE_DIR`), so that a second process loads every compiled program
  of gearjax's entry points instead of compiling it again;
- `programs/`: gearjax's large programs exported with `jax.export` on their first call
  (`gearjax/_orbits/_cacheable.py`), so that a second process does not trace them
  again (used while JAX's cache is on);
- `kernels/`: the generated fused CPU kernels, their traced steps (the key of their
  source, kept while the model's modules are unpatched) and numba's cache of their machine code
  (`$GEARJAX_KERNEL_DIR` moves this one alone);
- `sobol/`: the scrambled Sobol points of `attractors`' initial conditions (a new
  process reads them instead of importing `scipy.stats`, a second).

`GEARJAX_NO_CACHE=1` switches JAX's cache, the exported programs and the Sobol points off
(numba's is kept: it is keyed by the kernel's source). A folder that cannot be written
is skipped (a temporary folder is used for the kernels). `GEARJAX_PREFETCH=0` stops the
searches from loading their programs on a second thread while they settle their start.
"""

from __future__ import annotations

import functools
import hashlib
import os
import sys
import tempfile
from pathlib import Path


def caches_off() -> bool:
    """Whether `$GEARJAX_NO_CACHE` turns the caches off: set to anything but `""`, `0`,
    `false` or `no`."""
    return os.environ.get("GEARJAX_NO_CACHE", "").strip().lower() not in ("", "0", "false", "no")


def cache_root() -> Path:
    """`$GEARJAX_CACHE_DIR`, or `$XDG_CACHE_HOME/gearjax` (default `~/.cache/gearjax`)."""
    root = os.environ.get("GEARJAX_CACHE_DIR")
    if root:
        return Path(root).expanduser()
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "gearjax"


def enable_compilation_cache() -> str | None:
    """Switch on JAX's persistent compilation cache in `cache_root()/jax` (idempotent);
    returns the folder in use, or None when it is off."""
    import jax

    current = jax.config.jax_compilation_cache_dir
    if current is not None:
        return current
    if caches_off():
        return None
    path = cache_root() / "jax"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", str(path))
    # An entry point's first call compiles dozens of small programs (the eager
    # operations around its main program, 10-50 ms each), which the cache serves
    # faster than XLA compiles them (2 ms against 10-50 ms): all of them are kept.
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    return str(path)


@functools.cache
def source_fingerprint() -> str:
    """gearjax's source and the versions of the libraries whose code its programs trace:
    part of the key of everything kept from a trace (exported programs, kernels' traced
    steps)."""
    import importlib.metadata as md

    h = hashlib.sha256()
    root = Path(__file__).resolve().parent
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    for dist in ("jax", "jaxlib", "equinox", "lineax", "optimistix", "diffrax", "numpy", "numba"):
        try:
            h.update(f"{dist}={md.version(dist)};".encode())
        except md.PackageNotFoundError:
            h.update(f"{dist};".encode())
    h.update(sys.version.encode())
    return h.hexdigest()


def kernel_dir() -> Path:
    """The kernel folder: `$GEARJAX_KERNEL_DIR`, else `kernels/` under the cache folder (a
    temporary folder where neither can be written)."""
    root = os.environ.get("GEARJAX_KERNEL_DIR")
    path = Path(root) if root else cache_root() / "kernels"
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".write-test-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError:
        path = Path(tempfile.gettempdir()) / f"gearjax-kernels-{os.getuid()}"
        path.mkdir(parents=True, exist_ok=True)
    return path
