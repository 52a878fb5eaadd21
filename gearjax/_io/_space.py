"""Disk space: how large a sweep file is (all of it is allocated at creation), and the
check that refuses a run before any work when the disk cannot hold its file."""

from __future__ import annotations

import errno
import shutil
from pathlib import Path


def sweep_file_nbytes(n_points: int, n_ic: int, n_second: int, n_record: int, n_comp: int, n_chunks: int,
                      n_varied: int) -> int:
    """About how many bytes a sweep file takes (all of it is allocated at creation)."""
    per_point = 8 * (n_second * (n_record * n_comp + 34) + n_ic * 34 + n_varied + 1) + n_second + 4
    return int(n_points) * per_point + 13 * int(n_chunks) + (64 << 10)


def check_space(path, nbytes: int) -> None:
    """Refuse (one line) when the disk holding `path` has less than `nbytes` free."""
    path = Path(path)
    try:
        free = shutil.disk_usage(path.parent).free
    except OSError:
        return
    if nbytes > free:
        raise OSError(errno.ENOSPC, f"not enough disk space for {path}: the sweep file needs {human_bytes(nbytes)}, "
                                    f"{human_bytes(free)} free in {path.parent}")


def human_bytes(n: float) -> str:
    """`n` bytes for a message: "512 B", "3.2 MiB"."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n} B"

