"""Labels, colours and saving shared by the figures: state and parameter names, the motion classes' colours."""

from __future__ import annotations

import numpy as np

from .._model import DESCRIPTIONS, STATE_LABELS
from ._mpl import plt


def state_label(i: int) -> str:
    name = STATE_LABELS[i]
    if i == 0:
        return "x1 = X (displacement along LOA)"
    if i == 17:
        return "x2 = X' (velocity along LOA)"
    return name

def param_label(name: str) -> str:
    """Axis label for a parameter: its name and meaning."""
    desc = DESCRIPTIONS.get(name, "")
    return f"{name} ({desc})" if desc else name

def save(fig, path) -> None:
    fig.savefig(path, dpi=150)
    plt.close(fig)

def component_index(components, preferred: int = 0) -> int:
    comps = list(components)
    return comps.index(preferred) if preferred in comps else 0

QUANTITY_LABELS = {"X": "x1 = X (displacement along LOA)", "lam": "λ (mesh deflection along LOA)"}

CLASS_COLOURS = {
    "period-1": "#1f77b4", "period-2": "#2ca02c", "period-3": "#17becf", "period-4": "#9467bd",
    "period-n": "#8c564b", "quasi-periodic": "#ff7f0e", "chaotic": "#d62728", "not settled": "#7f7f7f",
    "diverged": "#000000", "failed": "#e377c2", "not analysed": "#dddddd",
}  # fmt: skip

def class_groups(motion, period):
    """Plot groups of motion classes: period-1 to 4 each, longer periods together."""
    from .._analysis import motion_label

    labels = []
    for m, n in zip(np.ravel(motion), np.ravel(period)):
        lab = motion_label(m, n)
        if lab.startswith("period-") and int(n) > 4:
            lab = "period-n"
        labels.append(lab)
    return np.array(labels).reshape(np.shape(motion))
