"""The checks of an output path, made before any work: where a gearjax file may be
written, and that an existing file is replaced only when asked."""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import NotAGearjaxFile
from ._header import open_gearjax


def check_output_path(path) -> Path:
    """`path` as a `Path`, checked as a place to write a gearjax file before any work:
    named `.h5`/`.hdf5`, not a directory, in a directory that exists and is writable.
    Raises `ValueError`, `IsADirectoryError`, `FileNotFoundError` or `PermissionError`."""
    path = Path(path)
    if path.suffix not in (".h5", ".hdf5"):
        raise ValueError(f"the output must be an .h5 or .hdf5 file, got {str(path)!r}")
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a directory")
    if not path.parent.is_dir():
        raise FileNotFoundError(f"directory {path.parent} does not exist")
    if not os.access(path.parent, os.W_OK):
        raise PermissionError(f"cannot write in {path.parent} (read-only or not permitted)")
    return path


def check_new_output(path, *, overwrite: bool = False) -> None:
    """Refuse to replace an existing file unless `overwrite` (call with the lock held)."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a directory")
    if not path.exists() or overwrite:
        return
    hint = ""
    try:
        with open_gearjax(path, kind="sweep") as f:
            done = f["chunk_done"][...]
        if not done.all():
            hint = (f" and holds an interrupted run ({int(done.sum())} of {len(done)} chunks done): "
                    "finish it with --resume (gearjax.resume), or")
    except (NotAGearjaxFile, KeyError, OSError):
        pass
    raise FileExistsError(f"{path} exists{hint or ':'} pass --overwrite (overwrite=True) to replace it")
