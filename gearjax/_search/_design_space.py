"""The space a design search moves in: dimensionless model fields, or `GearDesign`
fields in SI units, and the model fields they move."""

from __future__ import annotations

import numpy as np

from .._model import GearParams, is_continuous


class _Space:
    """The optimised values `x` (dimensionless `GearParams` fields, or `GearDesign`
    fields in SI units) and the `GearParams` fields they move, `v(x)`, with the
    Jacobian `dv/dx`: the identity for dimensionless names; for design fields, central
    differences of `GearDesign.params` (a closed-form, smooth conversion: relative
    error about 1e-10) through which the gradients in the model's fields are carried."""

    def __init__(self, params, names, box, design):
        from .._design import DESIGN_UNITS, GearDesign, design_replace

        if design is not None and not isinstance(design, GearDesign):
            raise TypeError(f"design must be a GearDesign, got {type(design).__name__}")
        self.names, self.box, self.design = names, box, design
        self.si = tuple(design is not None and k in DESIGN_UNITS for k in names)
        for k, si in zip(names, self.si):
            if not si and not is_continuous(k):
                more = "" if design is None else f" or design fields ({', '.join(DESIGN_UNITS)})"
                raise ValueError(f"names must be scalar, continuous parameters{more}, got {k!r}")
        self._replace = design_replace
        fields = [k for k, si in zip(names, self.si) if not si]
        if any(self.si):
            base = design.params().to_dict()
            for i, (k, si) in enumerate(zip(names, self.si)):
                if not si:
                    continue
                moved = set()
                for v in box[i]:
                    try:
                        q = self._design({k: float(v)}).params().to_dict()
                    except ValueError as e:
                        raise ValueError(f"bounds of design field {k!r}: {e}") from None
                    for f, b in base.items():
                        if np.ndim(b) and not np.array_equal(np.asarray(q[f]), np.asarray(b)):
                            raise ValueError(f"design field {k!r} changes the stiffness waveform ({f}); "
                                             "it cannot be optimised")  # fmt: skip
                        if not np.ndim(b) and float(q[f]) != float(b):
                            moved.add(f)
                if not moved:
                    raise ValueError(f"design field {k!r} changes no model parameter in its bounds")
                clash = moved & set(fields)
                if clash:
                    raise ValueError(f"design field {k!r} moves {', '.join(sorted(clash))}, which is optimised too")
                fields += sorted(moved - set(fields))
        self.fields = tuple(fields)
        self.params = params

    def _design(self, changes):
        return self._replace(self.design, **changes)

    def values(self, x) -> np.ndarray:
        x = np.asarray(x, float)
        out = {k: x[i] for i, (k, si) in enumerate(zip(self.names, self.si)) if not si}
        if any(self.si):
            d = self._design({k: float(x[i]) for i, (k, si) in enumerate(zip(self.names, self.si)) if si})
            q = d.params().to_dict()
            out.update({f: float(q[f]) for f in self.fields if f not in out})
        return np.array([out[f] for f in self.fields])

    def jacobian(self, x) -> np.ndarray:
        x = np.asarray(x, float)
        jac = np.zeros((len(self.fields), len(self.names)))
        for i, (k, si) in enumerate(zip(self.names, self.si)):
            if not si:
                jac[self.fields.index(k), i] = 1.0
                continue
            h = 1e-6 * (self.box[i, 1] - self.box[i, 0])
            up, down = x.copy(), x.copy()
            up[i] += h
            down[i] -= h
            jac[:, i] = (self.values(up) - self.values(down)) / (2 * h)
        return jac

    def point(self, x) -> GearParams:
        return self.params.replace(**{f: float(v) for f, v in zip(self.fields, self.values(x))})
