import os
import tempfile
from pathlib import Path

# One on-disk compilation cache for the whole run, set before JAX starts: the two xdist
# workers and the CLI's subprocesses compile many of the same programs, and each such
# program is then compiled once. `GEARJAX_TEST_JAX_CACHE` moves it; an empty value turns it
# off (every process compiles its own).
_cache = os.environ.get("GEARJAX_TEST_JAX_CACHE", str(Path(tempfile.gettempdir()) / f"gearjax-tests-jax-{os.getuid()}"))
if _cache and "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _cache
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.2")

import jax  # noqa: E402
import pytest  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")


@pytest.fixture(scope="session")
def rng():
    import numpy as np

    return np.random.default_rng(20221212)
