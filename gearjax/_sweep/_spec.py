"""[`SweepSpec`][]: what a sweep runs, built once by [`gearjax.sweep`][] and written
to (and read back from) a sweep file's root attributes by itself."""

from __future__ import annotations

import json
from collections.abc import Mapping

import equinox as eqx
import numpy as np

from .. import _io
from .._integrate import SolverSettings
from .._model import N_STATE, SCALAR_NAMES, GearParams
from .._options import MODES

#: The keys of `labels` (see [`gearjax.sweep`][]).
LABEL_KEYS = ("axis", "length_mm", "rpm_per_omega", "marks", "quantities", "title", "design")
#: The root attributes a spec writes, in the order files have always held them.
_ATTRS = ("mode", "grid_shape", "n_transient", "n_record", "continuation", "seed", "single", "vary")
_OPTIONAL_ATTRS = ("labels", "max_transient", "settle_extend", "measures")


def _vary(vary) -> dict:
    return {str(k): tuple(float(x) for x in np.asarray(v, float).ravel()) for k, v in dict(vary).items()}


def _shape(shape) -> tuple:
    return tuple(int(s) for s in shape)


def _components(components):
    return None if components is None else tuple(int(c) for c in components)


def check_labels(labels: Mapping | None, n_points: int) -> dict | None:
    """`labels` (see [`gearjax.sweep`][]) checked and reduced to JSON-ready values."""
    if labels is None:
        return None
    unknown = sorted(set(labels) - set(LABEL_KEYS))
    if unknown:
        raise ValueError(f"unknown labels key(s) {', '.join(unknown)}; known: {', '.join(LABEL_KEYS)}")
    out = {k: float(labels[k]) for k in ("length_mm", "rpm_per_omega") if labels.get(k) is not None}
    if labels.get("marks"):
        out["marks"] = {str(k): float(v) for k, v in dict(labels["marks"]).items()}
    if labels.get("quantities"):
        out["quantities"] = [str(q) for q in labels["quantities"]]
    if labels.get("title"):
        out["title"] = str(labels["title"])
    design = labels.get("design")
    if design is not None:
        from .._design import GearDesign

        if isinstance(design, GearDesign):
            design = design.to_dict()
        try:
            out["design"] = GearDesign.from_dict(dict(design)).to_dict()  # checked: a design it can rebuild
        except (TypeError, ValueError) as e:
            raise ValueError(f"labels['design'] must be a GearDesign or its fields (GearDesign.to_dict()): "
                             f"{e}") from None
    axis = labels.get("axis")
    if axis is not None:
        try:
            name, values = str(axis["name"]), np.asarray(axis["values"], dtype=float)
        except (KeyError, TypeError, ValueError):
            raise ValueError("labels['axis'] must be a mapping with 'name' and numeric 'values'") from None
        if values.shape != (n_points,):
            raise ValueError(f"labels['axis'] must have one value per point ({n_points}), got shape {values.shape}")
        out["axis"] = {"name": name, "values": values.tolist(), "unit": str(axis.get("unit", ""))}
    return out


def _seed(v):
    return None if v is None else int(v)


class SweepSpec(eqx.Module):
    """What a sweep runs: the base point, what varies and how, the sizes and settings.

    [`gearjax.sweep`][] builds one from its arguments (checked here), runs it and
    writes it to the file; [`gearjax.load`][] reads it back as `SweepResult.spec`.

    **Fields:**

    - `params`: the base [`GearParams`][] (one point); fields not varied hold their
      value. Read from a file, the varied fields hold their defaults (the file keeps
      only the fixed ones).
    - `vary`: parameter name to values: the grid's axis values (`"grid"`), the
      points' values (`"paired"`) or `(low, high)` bounds (`"sobol"`, `"lhs"`).
    - `mode`: `"grid"`, `"paired"`, `"sobol"` or `"lhs"`; `seed`, of the samples.
    - `grid_shape`: the grid's shape (points in C order over it); `(points,)` when not
      a grid.
    - `n_transient`, `n_record`: the mesh periods discarded, then recorded.
    - `n_ic`: initial conditions per point; `single`: one start, given as `(34,)` (the
      results have no initial-condition axis); `continuation`: a 1-D grid swept upward
      and downward (a direction axis of length 2).
    - `components`: the state entries recorded (None: all 34).
    - `settings`: the [`SolverSettings`][] (with the kernel that runs); its `model` is
      [`SweepSpec.model`][].
    - `labels`: how plots label the result (see [`gearjax.sweep`][]), or None.
    - `max_transient`, `settle_extend`: the transient's limit and step for points still
      settling, or None.
    - `measures`: whether the recorded periods observe the mesh measures
      ([`gearjax.mesh_measures`][]: contact regime, dynamic factor, transmission error,
      mesh orders), written as datasets; False for files written before them.
    """

    params: GearParams
    vary: dict = eqx.field(converter=_vary)
    n_transient: int = eqx.field(converter=int)
    n_record: int = eqx.field(converter=int)
    grid_shape: tuple = eqx.field(converter=_shape)
    mode: str = "grid"
    seed: int | None = eqx.field(default=0, converter=_seed)
    n_ic: int = eqx.field(default=1, converter=int)
    single: bool = eqx.field(default=True, converter=bool)
    continuation: bool = eqx.field(default=False, converter=bool)
    components: tuple | None = eqx.field(default=None, converter=_components)
    settings: SolverSettings = SolverSettings()
    labels: dict | None = None
    max_transient: int | None = None
    settle_extend: int | None = None
    measures: bool = eqx.field(default=False, converter=bool)

    def __check_init__(self):
        if not isinstance(self.params, GearParams):
            raise TypeError(f"params must be a GearParams, got {type(self.params).__name__}")
        if not isinstance(self.settings, SolverSettings):
            raise TypeError(f"settings must be a SolverSettings, got {type(self.settings).__name__}")
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        if not self.vary:
            raise ValueError("vary must map at least one parameter name to values")
        unknown = [n for n in self.vary if n not in SCALAR_NAMES]
        if unknown:
            raise ValueError(f"unknown parameter name(s) {', '.join(unknown)} in vary")
        sizes = [len(v) for v in self.vary.values()]
        if self.mode == "grid":
            expected = tuple(sizes)
        elif self.mode == "paired":
            expected = (sizes[0],) if len(set(sizes)) == 1 else None
        else:
            expected = self.grid_shape if set(sizes) == {2} and len(self.grid_shape) == 1 else None
        if expected != self.grid_shape or min(self.grid_shape, default=0) < 1:
            raise ValueError(f"grid_shape {self.grid_shape} does not fit vary ({self.mode}, sizes {sizes})")
        if self.n_transient < 0 or self.n_record < 1 or self.n_ic < 1:
            raise ValueError("n_transient must be >= 0, n_record >= 1 and n_ic >= 1")
        if self.continuation and (self.mode != "grid" or len(self.vary) != 1 or self.n_ic != 1):
            raise ValueError("continuation needs a 1-D grid (mode='grid', one varied parameter) and one start")
        if self.single and (self.continuation or self.n_ic != 1):
            raise ValueError("single means one initial condition and no continuation")
        if self.components is not None and not all(0 <= c < N_STATE for c in self.components):
            raise ValueError(f"components must be state indices in [0, {N_STATE}), got {self.components}")
        if (self.max_transient is None) != (self.settle_extend is None):
            raise ValueError("max_transient and settle_extend go together")
        if self.max_transient is not None and not (self.max_transient >= self.n_transient and self.settle_extend >= 1):
            raise ValueError(f"max_transient ({self.max_transient}) must be at least n_transient "
                             f"({self.n_transient}), settle_extend at least 1")  # fmt: skip
        if self.labels is not None and set(self.labels) - set(LABEL_KEYS):
            raise ValueError(f"unknown labels key(s); known: {', '.join(LABEL_KEYS)}")

    @property
    def names(self) -> tuple[str, ...]:
        """The varied parameters, in order."""
        return tuple(self.vary)

    @property
    def n_points(self) -> int:
        return int(np.prod(self.grid_shape, dtype=np.int64))

    @property
    def n_second(self) -> int:
        """The length of the axis after the points: directions (2) or initial conditions."""
        return 2 if self.continuation else self.n_ic

    @property
    def second_axis(self) -> str:
        """The name of the axis after the points in the file: `"direction"`,
        `"initial_condition"`, or `""` when there is none (`single`)."""
        return "direction" if self.continuation else ("" if self.single else "initial_condition")

    @property
    def model(self) -> str:
        """The model the run integrates (`settings.model`: `"full"`, a reduction or a
        paper variant)."""
        return self.settings.model

    @property
    def recorded(self) -> tuple[int, ...]:
        """The state indices recorded (all 34 when `components` is None)."""
        return tuple(range(N_STATE)) if self.components is None else self.components

    @property
    def settles(self) -> bool:
        """Whether points still settling run on (`max_transient`)."""
        return self.max_transient is not None

    def label(self, key: str, default=None):
        """The plot label `key` (see `labels`), or `default`."""
        return (self.labels or {}).get(key, default)

    def to_attrs(self) -> dict[str, str]:
        """The sweep file's root attributes of this spec (JSON texts), as files have
        always held them; the base parameters and settings go to the file's header
        (`param_*`, `solver_*`), the components to its `state` scale."""
        values = dict(mode=self.mode, grid_shape=list(self.grid_shape), n_transient=self.n_transient,
                      n_record=self.n_record, continuation=self.continuation, seed=self.seed, single=self.single,
                      vary={k: list(v) for k, v in self.vary.items()}, labels=self.labels,
                      max_transient=self.max_transient, settle_extend=self.settle_extend,
                      measures=True if self.measures else None)  # fmt: skip
        return {k: json.dumps(values[k]) for k in _ATTRS + _OPTIONAL_ATTRS if values[k] is not None}

    @classmethod
    def from_attrs(cls, attrs: Mapping, *, components=None, n_second: int = 1) -> SweepSpec:
        """The spec of a sweep file from its root attributes (files written by every
        gearjax version; those without `single` have an initial-condition axis).

        **Arguments:**

        - `attrs`: the file's root attributes.
        - `components`: the recorded state indices (the file's `state` scale).
        - `n_second`: the length of the axis after the points (initial conditions, or
          the two directions of a continuation sweep); default 1.

        Raises `KeyError`, `ValueError` or `TypeError` when an attribute is missing or
        malformed.
        """
        kw = {k: json.loads(attrs[k]) for k in _ATTRS if k != "single"}
        kw["single"] = json.loads(attrs["single"]) if "single" in attrs else False
        for k in _OPTIONAL_ATTRS:
            if k in attrs:
                kw[k] = json.loads(attrs[k])
        comps = None if components is None or tuple(components) == tuple(range(N_STATE)) else components
        return cls(params=GearParams(**_io.params_from_attrs(attrs)), settings=_io.settings_from_attrs(attrs),
                   components=comps, n_ic=1 if kw["continuation"] else n_second, **kw)
