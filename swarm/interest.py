"""What a UAV watches of the survivors' truth: a box that holds its footprint wherever
its cell and its plan take it.

Survivors publish their truth on change, in the region of their position (see
`swarm.keys.Keys.region_of`), and a UAV subscribes to the regions its box touches. A
box is convex, so a survivor's straight dead-reckoned path that leaves it never comes
back: a survivor heard inside is tracked right while inside (it publishes when it
turns and when it enters a region), and one whose last state lies outside what is
watched is forgotten, for it may have turned unheard.
"""

from __future__ import annotations

from swarm.keys import Box
from swarm.uav import CellBox, UavState


def watched_box(s: UavState) -> Box:
    """The cells the UAV owns and every point of its plan, widened by its footprint and
    a grid cell."""
    cell = s.cfg.grid.cell
    xs = [p[0] for p in s.track.points]
    ys = [p[1] for p in s.track.points]
    if s.own:
        ii = [c[0] for c in s.own]
        jj = [c[1] for c in s.own]
        xs += [min(ii) * cell, (max(ii) + 1) * cell]
        ys += [min(jj) * cell, (max(jj) + 1) * cell]
    pad = s.cfg.radius + cell
    return (min(xs) - pad, min(ys) - pad, max(xs) + pad, max(ys) + pad)


def own_box(s: UavState) -> CellBox | None:
    """The cells (i0, j0, i1, j1, inclusive) around the UAV's own: what it asks the team's
    coverage of when they grew (None: it owns none)."""
    if not s.own:
        return None
    ii, jj = zip(*s.own, strict=True)
    return min(ii), min(jj), max(ii), max(jj)


def forget_outside(s: UavState, box: Box) -> None:
    """Drop the survivors whose newest state lies outside `box` (what is heard)."""
    x0, y0, x1, y1 = box
    gone = [
        sid
        for sid, path in s.survivors.items()
        if not (x0 <= path.points[0][0] <= x1 and y0 <= path.points[0][1] <= y1)
    ]
    for sid in gone:
        del s.survivors[sid]
