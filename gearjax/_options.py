"""The options every batched entry point shares, grouped as `SolverSettings` groups the
integration's: how a run is executed ([`Execution`][]), what a sweep writes
([`Output`][]) and how its points are made ([`Points`][]).

Each is a small frozen `eqx.Module`, checked when it is made, so that a bad value is
refused before any work starts; a field left at None takes the entry point's own
default (a sweep's chunks are 256 points, an attractor search's 8,192 lanes).
"""

from __future__ import annotations

from collections.abc import Mapping

import equinox as eqx
import numpy as np

__all__ = ["Execution", "Output", "Points"]


def check_option(value, kind: type, name: str, where: str | None = None):
    """`value`, an instance of the options class `kind` (the argument `name`), refused by
    name otherwise; an [`Execution`][] of an entry point `where` that runs in this process
    also refuses its sweep-only fields."""
    if not isinstance(value, kind):
        raise TypeError(f"{name} must be a gearjax.{kind.__name__}, got {type(value).__name__}")
    return value._here(where) if where is not None else value


def _count(name, value, minimum):
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


class Execution(eqx.Module):
    """How a batched run is executed: its batches and where they run. The results do
    not depend on it.

    - `chunk_size`: points (lanes) compiled and run together in one batch; memory does
      not grow with the number of points (default: the entry point's own, 256 points
      of a sweep or an analysis, 8,192 lanes of `attractors` and `basins`).
    - `devices`: how many devices (CPU cores, with
      `XLA_FLAGS=--xla_force_host_platform_device_count=N`) each batch is split over
      (default: all for a sweep and the attractor searches, one for `analyse_points`).
    - `scheduler`: run a sweep's chunks on Dask distributed workers: a
      `distributed.Client` or a scheduler address (`tcp://host:8786`). `devices` is
      then the JAX devices per worker (default 1). Sweeps only.
    - `shard`: `(i, n)` runs only the chunks `c` of a sweep with `c % n == i` (Slurm
      array jobs); [`gearjax.merge`][] joins the `n` files. Sweeps only.
    - `progress`: a progress bar (default: when stderr is a terminal).
    """

    chunk_size: int | None = eqx.field(default=None, static=True)
    devices: int | None = eqx.field(default=None, static=True)
    scheduler: object = eqx.field(default=None, static=True)
    shard: tuple[int, int] | None = eqx.field(default=None, static=True)
    progress: bool | None = eqx.field(default=None, static=True)

    def __init__(self, chunk_size: int | None = None, devices: int | None = None, scheduler=None,
                 shard: tuple[int, int] | None = None, progress: bool | None = None):  # fmt: skip
        self.chunk_size = _count("chunk_size", chunk_size, 1)
        self.devices = _count("devices", devices, 1)
        self.scheduler = scheduler
        if shard is not None:
            try:
                i, n = (int(v) for v in shard)
            except (TypeError, ValueError):
                raise ValueError(f"shard must be (i, n), got {shard!r}") from None
            if not (n >= 1 and 0 <= i < n):
                raise ValueError(f"shard must be (i, n) with 0 <= i < n, got {shard!r}")
            shard = (i, n)
        self.shard = shard
        if progress is not None and not isinstance(progress, bool | np.bool_):
            raise TypeError(f"progress must be True, False or None, got {progress!r}")
        self.progress = None if progress is None else bool(progress)

    def _here(self, where: str) -> Execution:
        """This execution, refused by name where `where` (an entry point that runs in this
        process, on whole batches) cannot honour its sweep-only fields."""
        for name in ("scheduler", "shard"):
            if getattr(self, name) is not None:
                raise ValueError(f"{where} runs in this process: execution.{name} applies to sweeps only")
        return self

    def _chunk(self, default: int) -> int:
        return default if self.chunk_size is None else self.chunk_size


class Output(eqx.Module):
    """What a sweep records and how it writes its file.

    - `components`: the state entries recorded: `"chart"` (default) the 10 of
      [`gearjax.CHART_COMPONENTS`][] (what the figures and the analysis use), with any
      state entry named in `labels["quantities"]`; `"all"` (or None) every one of the
      34; or a list of names or indices. The final state of every point is kept whole.
    - `measures`: observe the mesh at every step of the recorded periods and keep the
      measures of [`gearjax.mesh_measures`][] per point (default True).
    - `labels`: how plots label the result in physical units, stored in the file
      (see [`gearjax.sweep`][]).
    - `overwrite`: replace an existing file (default: refuse it).
    - `keep_in_memory`: also return the samples (default). With `False` (needs a
      path) they only go to the file, so memory stays flat however many points.
    - `command_line`: recorded in the file as its provenance (default `sys.argv`).
    """

    components: object = eqx.field(default="chart", static=True)
    measures: bool = eqx.field(default=True, static=True)
    labels: Mapping | None = eqx.field(default=None, static=True)
    overwrite: bool = eqx.field(default=False, static=True)
    keep_in_memory: bool = eqx.field(default=True, static=True)
    command_line: str | None = eqx.field(default=None, static=True)

    def __check_init__(self):
        for name in ("measures", "overwrite", "keep_in_memory"):
            if not isinstance(getattr(self, name), bool | np.bool_):
                raise TypeError(f"output.{name} must be True or False, got {getattr(self, name)!r}")
        if self.labels is not None and not isinstance(self.labels, Mapping):
            raise TypeError(f"output.labels must be a mapping, got {type(self.labels).__name__}")
        if self.command_line is not None and not isinstance(self.command_line, str):
            raise TypeError(f"output.command_line must be a string, got {type(self.command_line).__name__}")


MODES = ("grid", "paired", "sobol", "lhs")


class Points(eqx.Module):
    """How a sweep makes its points from `vary`, and the order they run in.

    - `mode`: `"grid"` (default: all combinations of the listed values; one name is a
      1-D sweep, two a 2-D map), `"paired"` (the points given explicitly, one value of
      each name per point), `"sobol"` or `"lhs"` (`n_samples` space-filling samples over
      `(low, high)` bounds, drawn by `seed`).
    - `continuation`: run a 1-D grid upward and then downward as one chain, each point
      starting from its neighbour's final state (hysteresis and jumps show).
    """

    mode: str = eqx.field(default="grid", static=True)
    n_samples: int | None = eqx.field(default=None, static=True)
    seed: int = eqx.field(default=0, static=True)
    continuation: bool = eqx.field(default=False, static=True)

    def __check_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        if self.mode in ("sobol", "lhs") and (self.n_samples is None or int(self.n_samples) < 1):
            raise ValueError(f"mode {self.mode!r} needs n_samples >= 1, got {self.n_samples!r}")
        _count("seed", self.seed, 0)
        if not isinstance(self.continuation, bool | np.bool_):
            raise TypeError(f"continuation must be True or False, got {self.continuation!r}")
