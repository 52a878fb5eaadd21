"""The exceptions gearjax raises for its files, importable as `gearjax.errors.<Name>`
(and from the top level, `gearjax.<Name>`).

Everything else gearjax refuses is a built-in exception with a message saying why: a
`ValueError` for an argument out of range, a `FileNotFoundError`, `FileExistsError`,
`IsADirectoryError` or `PermissionError` for an output path, an `OSError` for a full
disk (`errno.ENOSPC`).
"""

from __future__ import annotations


class NotAGearjaxFile(ValueError):
    """The path is not a (readable) gearjax file: not HDF5, an HDF5 file without the
    `format = "gearjax"` attribute, a gearjax file of another kind than the one asked
    for, or a file of an older format that can be read but not written.

    A `ValueError`, so code that catches bad input catches it too.
    """


class DamagedFile(NotAGearjaxFile):
    """A gearjax file that lacks something it must hold (a dataset, an attribute), or
    whose committed chunks do not match their checksums.

    The message names what is missing or which chunks are bad; a sweep file's bad
    chunks are redone by `gearjax sweep --resume` ([`gearjax.resume`][]).
    """


class NotAnalysed(LookupError):
    """A sweep file holds no analysis (or no attractors) yet: `gearjax analyse FILE`
    ([`gearjax.analyse`][]) adds it; the attractors need a sweep with several initial
    conditions per point (`gearjax sweep --starts N`)."""


class WriterRunning(RuntimeError):
    """Another live process holds the file's writer lock (`<path>.lock`): the message
    names its pid, host, start time and command. Raised before the file is touched;
    wait for that run to finish or stop it."""


class WriteFailed(OSError):
    """Writing a chunk of a sweep file failed (disk full, I/O error). The file holds
    the chunks committed before it, and the message says how many are safe;
    `gearjax sweep --resume` ([`gearjax.resume`][]) finishes the run once the cause is
    fixed. An `OSError`, so code that handles I/O errors handles it too."""
