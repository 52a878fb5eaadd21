"""`gearjax merge`: join the shard files of one sweep."""

from __future__ import annotations

from ._args import h5_path
from ._errors import CLIError, one_line


def configure_parser(sub) -> None:
    p = sub.add_parser("merge", help="join the shard files of one sweep",
                       description="Join the files of a sweep run as shards (`gearjax sweep --shard I/N`) "
                                   "into one file, equal to a single run's.")
    p.add_argument("files", nargs="+", help="the shard files")
    p.add_argument("-o", "--output", required=True, help="the merged HDF5 file")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    p.set_defaults(func=execute)


def execute(args) -> int:
    import numpy as np

    from .. import _io
    from .._sweep import merge

    out = h5_path(args.output)
    try:  # merge checks the output (not one of the inputs, not replaced without --overwrite) under its lock
        result = merge(args.files, out, overwrite=args.overwrite, command_line=args.command_line)
    except (OSError, _io.NotAGearjaxFile, ValueError) as e:
        raise CLIError(one_line(e)) from None
    st = np.asarray(result.status).reshape(len(result.status), -1)
    missing = int(np.sum(np.any(st == _io.STATUS_NOT_RUN, axis=1)))
    print(f"merged {len(args.files)} files into {out}" + (f"; {missing} points not run" if missing else ""))
    return 0
