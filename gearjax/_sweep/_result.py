"""The results of a sweep, of its analysis and of its ranges: [`SweepResult`][],
[`AnalysisResult`][], [`RangesResult`][]. Per-point statuses are the codes of
`gearjax.STATUS_CODES` (`gearjax.STATUS_NOT_RUN` for points not run)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import equinox as eqx
import numpy as np
from jaxtyping import Array, Float, Int

from .._analysis import AnalysisResult as AnalysisResult
from .._analysis import StableRange, Transition
from .._results import Keyed, Result
from ._spec import SweepSpec


class SweepResult(Result):
    """What a [`sweep`][] returns, and what [`load`][] reads back from a file.

    **Fields:**

    - `poincare`: `(points, n_record, n_components)`, the stroboscopic samples of the
      last `n_record` periods. With several initial conditions (`y0` of shape
      `(n_ic, 34)` or `(points, n_ic, 34)`) an axis after the points runs over them:
      `(points, n_ic, n_record, n_components)`; with `continuation=True` it runs over
      the direction (0 upward, 1 downward).
    - `values`: the varied parameters, one array of length `points` each.
    - `status`: `(points,)` per-point status (0 ok; see `gearjax.STATUS_NAMES`; -1,
      `gearjax.STATUS_NOT_RUN`, not run yet), or `(points, n_ic)`.
    - `final_state`: `(points, 34)` (or `(points, n_ic, 34)`), the full state at the end.
    - `grid_shape`: the shape of the grid (points are in C order over it).
    - `components`: the state indices recorded; `path`: the HDF5 file, if any.
    - `transient`: `(points,)` (or `(points, n_ic)`), the mesh periods each point ran
      before its recorded ones, when the sweep extended the transient of points still
      settling (`max_transient`); else None (every point ran `n_transient`).
    - `spec`: the [`SweepSpec`][] that was run (the plots read their labels from it).
    - `mesh`: the mesh measures of each point (`sweep(..., measures=True)`, the default):
      a dict of the datasets `contact_regime`, `dynamic_factor`, `separated_fraction`,
      `back_contact_fraction`, `mesh_force_max`, `mesh_force_rms`, `dte_rms`, `dte_pp`
      (each `(points,)` or `(points, n_ic)`) and `orders` (an axis of
      `gearjax.MESH_ORDERS` last); None for sweeps without them.

    With `keep_in_memory=False` the samples live only in the file: `poincare` and
    `final_state` are `None` (read them with [`load`][]).
    """

    poincare: Float[Array, "points ic samples components"] | None
    values: dict
    status: Int[Array, "points ic"]
    final_state: Float[Array, "points ic 34"] | None
    grid_shape: tuple = eqx.field(static=True)
    components: tuple = eqx.field(static=True)
    path: str | None = eqx.field(static=True, default=None)
    transient: Int[Array, "points ic"] | None = None
    spec: SweepSpec | None = None
    mesh: dict | None = None

    @classmethod
    def from_data(cls, data: Mapping, path=None) -> SweepResult:
        """The result of a sweep file's contents as [`gearjax._io.read_sweep`][] reads
        them (every array with its second axis), with its spec from the attributes."""
        pc, st, fs, tr = data["poincare"], data["status"], data["final_state"], data["transient"]
        mesh = data.get("mesh")
        spec = SweepSpec.from_attrs(data["attrs"], components=data["recorded"], n_second=st.shape[1])
        if spec.single:
            pc, st = pc[:, 0], st[:, 0]
            fs = None if fs is None else fs[:, 0]
            tr = None if tr is None else tr[:, 0]
            mesh = None if mesh is None else {k: v[:, 0] for k, v in mesh.items()}
        return cls(poincare=pc, values=data["values"], status=st, final_state=fs, grid_shape=spec.grid_shape,
                   components=tuple(data["components"]), path=None if path is None else str(path), transient=tr,
                   spec=spec, mesh=mesh)  # fmt: skip

    def with_second_axis(self) -> SweepResult:
        """This result with the axis after the points that a sweep of one start drops
        (`spec.single`): `poincare` `(points, n_second, n_record, n_components)` and so on
        (itself when it has that axis)."""
        if np.ndim(self.status) == 2:
            return self

        def add(a):
            return None if a is None else np.asarray(a)[:, None]

        mesh = None if self.mesh is None else {k: add(v) for k, v in self.mesh.items()}
        return dataclasses.replace(self, poincare=add(self.poincare), status=add(self.status),
                                   final_state=add(self.final_state), transient=add(self.transient),
                                   mesh=mesh)  # fmt: skip


def _transition_json(t: Transition | None) -> dict | None:
    if t is None:
        return None
    mu = t.multiplier
    return {"value": float(t.value), "resolution": float(t.resolution), "left": t.left, "right": t.right,
            "kind": t.kind, "multiplier": None if np.isnan(mu.real) else f"{mu.real:+.6f}{mu.imag:+.6f}j",
            **({"flank": t.flank} if t.flank else {})}  # fmt: skip


class RangesResult(Keyed):
    """The stable ranges and located transitions of an analysed 1-D sweep ([`ranges`][]).

    **Fields:**

    - `path`: the sweep file; `name`: the varied parameter; `motion_class`: the class
      whose ranges these are.
    - `values`: the parameter's values, increasing; `status`: the sweep's status at
      each (`gearjax.STATUS_CODES`).
    - `ranges`: the [`gearjax.StableRange`][]s; `transitions`: the
      [`gearjax.Transition`][]s.
    - `grazings`: the contact-regime boundaries ([`gearjax.locate_grazings`][]:
      [`gearjax.Transition`][]s of kind `"grazing"` between contact regimes, each with its
      flank); empty for a sweep without mesh measures.

    [`RangesResult.to_json`][] gives the JSON-ready dict (`gearjax ranges --json`),
    and the result indexes like it: `result["ranges"]`, `result["transitions"]`.
    """

    path: str = eqx.field(static=True)
    name: str = eqx.field(static=True)
    motion_class: str = eqx.field(static=True)
    values: np.ndarray
    status: np.ndarray
    ranges: tuple[StableRange, ...]
    transitions: tuple[Transition, ...]
    grazings: tuple[Transition, ...] = ()

    def to_json(self) -> dict:
        """The JSON-ready dict: `file`, `name`, `motion_class`, `values`, `ranges`
        (each `lo`, `hi`, `n_points`, `label`, `lo_end`, `hi_end`), `transitions`,
        `grazings`."""
        return {
            "file": self.path, "name": self.name, "motion_class": self.motion_class,
            "values": np.asarray(self.values).tolist(),
            "ranges": [{"lo": r.lo, "hi": r.hi, "n_points": r.n_points, "label": r.label,
                        "lo_end": _transition_json(r.lo_end), "hi_end": _transition_json(r.hi_end)}
                       for r in self.ranges],
            "transitions": [_transition_json(t) for t in self.transitions],
            "grazings": [_transition_json(t) for t in self.grazings],
        }  # fmt: skip

    def _items(self) -> dict:
        return self.to_json()


