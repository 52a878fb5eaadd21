"""The machine a sweep runs on: progress bars, the check that a
sweep fits memory and disk, and the Dask client."""

from __future__ import annotations

import os
import sys

import numpy as np

from .. import _io


def progress_bar(total: int, enabled: bool | None, desc: str):
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="pt", desc=desc, dynamic_ncols=True, smoothing=0.3)


def planned_points(vary, mode: str, n_samples) -> int:
    """How many points `make_points` will make, without making them (0 if unclear)."""
    try:
        if mode in ("sobol", "lhs"):
            return int(n_samples)
        sizes = [int(np.size(v)) for v in vary.values()]
        return int(np.prod(sizes, dtype=object)) if mode == "grid" else max(sizes)
    except (TypeError, ValueError, AttributeError):
        return 0


def _available_memory() -> int | None:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, AttributeError):
        return None


def check_size(n_points: int, *, n_ic: int = 1, n_second: int = 1, n_record: int, n_comp: int = 34,
               n_varied: int = 1, chunk_size: int = 256, path=None, keep_in_memory: bool = True) -> None:
    """Refuse a sweep too large for this machine's memory or for the disk of `path`,
    before anything is allocated, saying how large it is (one-line `ValueError` or
    `OSError`)."""
    n_points = int(n_points)
    if n_points <= 0:
        return
    # The points' parameters (every field broadcast), initial states and bookkeeping;
    # with keep_in_memory the results too. A rough lower bound, doubled for temporaries.
    per_point = 8 * (40 + 2 * n_varied + 2 * 34 * n_ic)
    if keep_in_memory:
        per_point += 8 * n_second * (n_record * n_comp + 34)
    need = 2 * n_points * per_point
    avail = _available_memory()
    if avail is not None and need > avail:
        raise ValueError(f"the sweep is too large: {n_points} points need about {_io.human_bytes(need)} of memory, "
                         f"{_io.human_bytes(avail)} available")
    if path is not None:
        n_chunks = -(-n_points // max(1, chunk_size))
        _io.check_space(path, _io.sweep_file_nbytes(n_points, n_ic, n_second, n_record, n_comp, n_chunks,
                                                    n_varied))


def connect(scheduler):
    """A `distributed.Client` for `scheduler` (an address is connected to now, within
    `GEARJAX_SCHEDULER_TIMEOUT` seconds, default 5), and whether it is ours to close."""
    if scheduler is None or not isinstance(scheduler, str):
        return scheduler, False
    try:
        from distributed import Client
    except ImportError:
        raise ValueError("a scheduler address needs dask.distributed (pip install 'gearjax[dask]')") from None
    timeout = float(os.environ.get("GEARJAX_SCHEDULER_TIMEOUT", "5"))
    try:
        return Client(scheduler, timeout=timeout), True
    except (OSError, TimeoutError, ValueError, TypeError) as e:
        detail = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise ConnectionError(f"cannot reach the Dask scheduler at {scheduler} within {timeout:g} s "
                              f"({detail})") from None
