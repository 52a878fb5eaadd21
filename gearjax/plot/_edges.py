"""The traced edge of a stable region ([`gearjax.Boundary`][]) drawn on axes."""

from __future__ import annotations

import numpy as np

KIND_STYLES = {"period-doubling": ("k", "-"), "fold": ("navy", "--"), "Neimark-Sacker": ("darkgreen", "-.")}

#: Markers of a bifurcation curve's special points.
SPECIAL_MARKERS = {"cusp": "v", "fold-flip": "D", "1:1 resonance": "s", "1:2 resonance": "s",
                   "1:3 resonance": "^", "1:4 resonance": "^", "fold-Neimark-Sacker": "P",
                   "flip-Neimark-Sacker": "P", "bounds": "o"}


def draw_curve(ax, c, names) -> None:
    """A [`gearjax.BifurcationCurve`][] on axes whose x and y are `names` (either order):
    solid where it bounds stable orbits (every other multiplier inside the circle),
    dotted elsewhere, its codimension-2 points marked and named."""
    if set(c.names) != set(names):
        raise ValueError(f"the curve is in ({', '.join(c.names)}), the axes in ({', '.join(names)})")
    flip = tuple(c.names) != tuple(names)
    pts = np.asarray(c.values, float)[:, ::-1] if flip else np.asarray(c.values, float)
    colour, _ = KIND_STYLES.get(c.kind, ("m", ":"))
    stable = np.asarray(c.stable, bool)
    first = True
    for lo in range(len(pts) - 1):
        ls = "-" if stable[lo] and stable[lo + 1] else ":"
        ax.plot(pts[lo : lo + 2, 0], pts[lo : lo + 2, 1], ls, color=colour, lw=2.2,
                label=f"{c.kind} curve (period {c.period})" if first else None)  # fmt: skip
        first = False
    for s in c.special:
        x, y = (np.asarray(s.values, float)[::-1] if flip else np.asarray(s.values, float))
        ax.plot([x], [y], SPECIAL_MARKERS.get(s.kind, "o"), color="k" if s.kind == "bounds" else "crimson", ms=6,
                zorder=5)  # fmt: skip
        if s.kind != "bounds":
            ax.annotate(s.kind, (x, y), textcoords="offset points", xytext=(6, 6), fontsize=8, color="crimson")


def draw_edge(ax, b, names) -> None:
    """A [`gearjax.Boundary`][] or a [`gearjax.BifurcationCurve`][]."""
    (draw_curve if hasattr(b, "special") and hasattr(b, "kappa") else draw_boundary)(ax, b, names)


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
