"""The traced edge of a stable region ([`gearjax.Boundary`][]) drawn on axes."""

from __future__ import annotations

import numpy as np

KIND_STYLES = {"period-doubling": ("k", "-"), "fold": ("navy", "--"), "Neimark-Sacker": ("darkgreen", "-.")}

def draw_boundary(ax, b, names) -> None:
    """The polyline of a [`gearjax.Boundary`][] on axes whose x and y are `names`,
    split where the critical multiplier changes type."""
    if set(b.names) != set(names):
        raise ValueError(f"the boundary is in ({', '.join(b.names)}), the map in ({', '.join(names)})")
    pts = np.asarray(b.points, float)
    if tuple(b.names) != tuple(names):
        pts = pts[:, ::-1]
    kinds = list(b.kinds)
    start = 0
    seen = set()
    for i in range(1, len(kinds) + 1):
        if i == len(kinds) or kinds[i] != kinds[start]:
            colour, ls = KIND_STYLES.get(kinds[start], ("m", ":"))
            seg = pts[start:min(i + 1, len(pts))]
            label = None if kinds[start] in seen else f"margin = 0: {kinds[start]}"
            seen.add(kinds[start])
            ax.plot(seg[:, 0], seg[:, 1], ls, color=colour, lw=2.2, label=label)
            start = i
    ax.plot(pts[[0, -1], 0], pts[[0, -1], 1], "o", color="k", ms=4)
