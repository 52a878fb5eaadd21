"""Merging the shard files of one sweep (`gearjax merge`) into one file."""

from __future__ import annotations

import json
import os
import shutil
import sys
from pathlib import Path

import h5py
import numpy as np

from ..errors import DamagedFile
from ._atomic import part_path, publish
from ._header import open_gearjax, require_writable
from ._lock import WriterLock, describe_holder, writer_of
from ._paths import check_new_output
from ._sweep_file import chunk_groups, committed_datasets
from ._sweep_writer import verify_chunks

_VOLATILE = {"created", "command_line", "shard", "git_commit", "merged_from"}


def merge_sweep_files(paths, output, *, overwrite: bool = False, command_line: str | None = None) -> None:
    """Join shard files of one sweep into `output` (written as `<output>.part`, then
    renamed). Refuses a file given twice, an output among the inputs, files that
    overlap (the same shard, or a chunk done in two), a shard still being written and
    committed chunks that fail their checksums."""
    paths = [Path(p) for p in paths]
    output = Path(output)
    if not paths:
        raise ValueError("merge needs at least one file")
    for i, p in enumerate(paths):
        if not p.exists():
            raise FileNotFoundError(f"no such file: {p}")
        for q in paths[:i]:
            if os.path.samefile(p, q):
                raise ValueError(f"{p} is given twice" + ("" if p == q else f" (as {q} and {p})"))
        if output.exists() and os.path.samefile(p, output):
            raise ValueError(f"the output {output} is one of the files to merge")
    attrs, dones = [], []
    for p in paths:
        with open_gearjax(p, kind="sweep") as f:
            require_writable(f, p)
            attrs.append(dict(f.attrs))
        w = writer_of(p)
        if w is not None:
            raise ValueError(f"{p} is still being written ({describe_holder(w)}); merge it once that run ends")
        done, bad = verify_chunks(p)
        if bad:
            raise DamagedFile(f"{p} is damaged: chunk(s) {', '.join(map(str, bad))} do not match their checksums; "
                              f"`gearjax sweep --resume -o {p}` redoes them")
        dones.append(done)
    first = attrs[0]
    for p, a in zip(paths[1:], attrs[1:]):
        for k in set(first) | set(a):
            if k in _VOLATILE or k.startswith("version_"):
                continue
            va, vb = first.get(k), a.get(k)
            if not np.array_equal(np.asarray(va), np.asarray(vb)):
                raise ValueError(f"{p} is not a shard of the same sweep as {paths[0]}: attribute {k!r} differs")
    for i, p in enumerate(paths):
        for j in range(i):
            si, sj = json.loads(attrs[i]["shard"]), json.loads(attrs[j]["shard"])
            if si is not None and si == sj:
                raise ValueError(f"{paths[j]} and {p} are both shard {si[0]}/{si[1]}: they overlap")
            both = np.flatnonzero(dones[i] & dones[j])
            if len(both):
                raise ValueError(f"{paths[j]} and {p} overlap: both hold chunk {int(both[0])}")
    with WriterLock(output, command_line):
        check_new_output(output, overwrite=overwrite)
        tmp = part_path(output)
        try:
            shutil.copyfile(paths[0], tmp)
            with h5py.File(tmp, "r+", locking=False) as out:
                groups = chunk_groups(out["point_chunk"][...], len(dones[0]))
                for p, done in zip(paths[1:], dones[1:]):
                    with h5py.File(p, "r", locking=False) as f:
                        rows = np.sort(np.concatenate([groups[k] for k in np.flatnonzero(done)] or [[]])).astype(int)
                        if len(rows):
                            for name in committed_datasets(out):
                                out[name][rows] = f[name][rows]
                        d = np.flatnonzero(done)
                        if len(d):
                            out["chunk_checksum"][d] = f["chunk_checksum"][d]
                            out["chunk_done"][d] = 1
                        for name in f["written"] if "written" in f else ():
                            w = f[f"written/{name}"][...].astype(bool)
                            if name in out and w.any():
                                out[name][np.flatnonzero(w)] = f[name][np.flatnonzero(w)]
                                out[f"written/{name}"][np.flatnonzero(w)] = 1
                out.attrs["shard"] = json.dumps(None)
                out.attrs["command_line"] = command_line if command_line is not None else " ".join(sys.argv)
                out.attrs["merged_from"] = json.dumps([str(p) for p in paths])
            publish(tmp, output)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
