"""Boustrophedon (lawnmower) sweep over the cells of one partition.

Lanes are grid columns or rows, one cell (one camera footprint) apart, flown
in alternating directions. Of the eight ways to sweep (lane axis, first lane,
first direction) the one with the shortest path from the UAV is chosen, which
starts at the end nearest the UAV and avoids long jumps between lanes.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Collection, Iterable

import numpy as np

from swarm.grid import Cell, Grid


def _serpentine(cells: list[Cell], axis: int, lanes_reversed: bool, first_up: bool) -> list[Cell]:
    """Group cells into lanes along `axis` (0: columns i, 1: rows j) and snake through them."""
    lanes: dict[int, list[int]] = defaultdict(list)
    for c in cells:
        lanes[c[axis]].append(c[1 - axis])
    keys = sorted(lanes, reverse=lanes_reversed)
    out: list[Cell] = []
    for n, lane in enumerate(keys):
        up = first_up if n % 2 == 0 else not first_up
        for along in sorted(lanes[lane], reverse=not up):
            out.append((lane, along) if axis == 0 else (along, lane))
    return out


def path_length(grid: Grid, start: tuple[float, float], order: list[Cell]) -> float:
    """Length of the polyline from `start` through the centres of `order`."""
    if not order:
        return 0.0
    pts = np.array([start] + [grid.center(c) for c in order])
    return float(np.hypot(*np.diff(pts, axis=0).T).sum())


def plan(
    grid: Grid,
    cells: Iterable[Cell],
    start: tuple[float, float],
    covered: Collection[Cell] = (),
) -> list[Cell]:
    """Cells of `cells` not in `covered`, in lawnmower order beginning nearest `start`."""
    todo = sorted(c for c in set(cells) if c not in covered)
    if not todo:
        return []
    best: list[Cell] = []
    best_len = float("inf")
    for axis in (0, 1):
        for lanes_reversed in (False, True):
            for first_up in (True, False):
                order = _serpentine(todo, axis, lanes_reversed, first_up)
                length = path_length(grid, start, order)
                if length < best_len - 1e-9:
                    best, best_len = order, length
    return best
