"""Files of kind `"branch"`: a [`gearjax.Branch`][] and the branches born from it, in the
generic result layout ([`write_result`][])."""

from __future__ import annotations

import dataclasses
import json

import numpy as np

from .._model import N_STATE, GearParams
from ._result_file import _missing, read_result, write_result

#: The per-point datasets of each branch (group `branches/<id>/`).
BRANCH_ARRAYS = ("values", "states", "tangents", "multipliers", "stable", "poincare", "x_min", "x_max", "lam_rms",
                 "dte_rms", "dynamic_factor", "regime")  # fmt: skip
#: The datasets of each branch's special points (group `branches/<id>/special/`).
SPECIAL_ARRAYS = ("kind", "value", "state", "multiplier", "angle", "index", "residual")


def _text(v) -> str:
    return v.decode() if isinstance(v, bytes) else str(v)


def _ids(branch, prefix="0"):
    """`(id, parent id, branch)` of the tree, depth first: ids "0", "0.0", "0.1", "0.0.0", ..."""
    out = [(prefix, None, branch)]
    for i, c in enumerate(branch.children):
        out += [(cid, pid if pid is not None else prefix, b) for cid, pid, b in _ids(c, f"{prefix}.{i}")]
    return out


def write_branch(result, path, *, overwrite: bool = False, command_line: str | None = None, design=None) -> None:
    """Write a [`gearjax.Branch`][] and its children to the HDF5 file `path` (kind
    `"branch"`, ``docs/hdf5.md``; `.h5`/`.hdf5`, an existing file only with `overwrite`)."""
    from .._integrate import SolverSettings

    b = result
    arrays = {"bounds": np.asarray(b.bounds, float)}
    tree = []
    for bid, parent, br in _ids(b):
        g = f"branches/{bid}"
        for k in BRANCH_ARRAYS:
            arrays[f"{g}/{k}"] = np.asarray(getattr(br, k))
        sp = br.special
        arrays[f"{g}/special/kind"] = np.array([s.kind for s in sp], dtype=object).astype(str)
        arrays[f"{g}/special/value"] = np.array([s.value for s in sp], float)
        arrays[f"{g}/special/state"] = np.array([s.state for s in sp], float).reshape(len(sp), N_STATE)
        arrays[f"{g}/special/multiplier"] = np.array([s.multiplier for s in sp], complex)
        arrays[f"{g}/special/angle"] = np.array([s.angle for s in sp], float)
        arrays[f"{g}/special/index"] = np.array([s.index for s in sp], np.int64)
        arrays[f"{g}/special/residual"] = np.array([s.residual for s in sp], float)
        arrays[f"{g}/special/flank"] = np.array([s.flank for s in sp], dtype=object).astype(str)
        if br.harmonics is not None:
            arrays[f"{g}/harmonics"] = np.asarray(br.harmonics, complex)
        tree.append({"id": bid, "parent": parent, "period": int(br.period), "birth": int(br.birth), "stop": br.stop})
    attrs = {"name": b.name, "n_steps": int(b.n_steps), "evaluations": int(b.evaluations),
             "integrations": int(b.integrations), "seconds": float(b.seconds), "tree": tree,
             "method": b.method}  # fmt: skip
    if design is not None:
        attrs["design"] = {f.name: getattr(design, f.name) for f in dataclasses.fields(design)}
    write_result(path, "branch", b.params or GearParams(), b.settings or SolverSettings(), arrays, attrs,
                 overwrite=overwrite, command_line=command_line)  # fmt: skip


def read_branch(path, cls=None):
    """Read a branch file written by [`write_branch`][], as a [`gearjax.Branch`][] (or
    `cls`) with its children."""
    from .._search import Branch, SpecialPoint

    cls = Branch if cls is None else cls
    r = read_result(path, "branch")
    a, at = r["arrays"], r["attrs"]
    try:
        tree = json.loads(at["tree"])
        common = dict(name=str(at["name"]), bounds=tuple(float(v) for v in a["bounds"]), n_steps=int(at["n_steps"]),
                      params=r["params"], settings=r["settings"], evaluations=int(at["evaluations"]),
                      integrations=int(at["integrations"]), seconds=float(at["seconds"]),
                      method=str(at.get("method", "shooting")))  # fmt: skip
        built = {}
        for node in reversed(tree):  # children before their parents
            g = f"branches/{node['id']}"
            s = {k: a[f"{g}/special/{k}"] for k in SPECIAL_ARRAYS}
            flank = a.get(f"{g}/special/flank", [""] * len(s["value"]))  # none before grazings were located
            special = tuple(SpecialPoint(kind=str(s["kind"][i]), value=float(s["value"][i]), state=s["state"][i],
                                         multiplier=complex(s["multiplier"][i]), angle=float(s["angle"][i]),
                                         index=int(s["index"][i]), residual=float(s["residual"][i]),
                                         flank=_text(flank[i]))
                            for i in range(len(s["value"])))  # fmt: skip
            kids = tuple(built.pop(n["id"]) for n in tree if n["parent"] == node["id"])
            fields = {k: a[f"{g}/{k}"] for k in BRANCH_ARRAYS}
            fields["stable"] = fields["stable"].astype(bool)
            fields["harmonics"] = a.get(f"{g}/harmonics")
            built[node["id"]] = cls(**fields, period=int(node["period"]), special=special, children=kids,
                                    stop=str(node["stop"]), birth=int(node["birth"]), **common)  # fmt: skip
        return built[tree[0]["id"]]
    except KeyError as e:
        raise _missing(path, e) from None


def read_branch_design(path):
    """The [`GearDesign`][] a branch file was written with, or None."""
    from .._design import GearDesign

    at = read_result(path, "branch")["attrs"]
    if "design" not in at:
        return None
    d = json.loads(at["design"])
    return GearDesign(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})
