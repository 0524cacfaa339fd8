"""Boustrophedon (lawnmower) sweep over the cells of one partition.

Lanes are grid columns or rows, one cell (one camera footprint) apart, flown
in alternating directions. Of the eight ways to sweep (lane axis, first lane,
first direction) the one with the shortest path from the UAV is chosen, which
starts at the end nearest the UAV and avoids long jumps between lanes. Over a
polygon area (a grid with `free`), the one with the fewest turns, ties the shortest.
"""

from __future__ import annotations

import sys
from collections.abc import Collection, Iterable
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from swarm.space.grid import Cell, Grid


def _serpentine(
    todo: NDArray[np.int64], axis: int, lanes_reversed: bool, first_up: bool
) -> NDArray[np.int64]:
    """Indices into `todo` (n x 2 cells) grouped into lanes along `axis` (0: columns i,
    1: rows j), the lanes snaked through alternately."""
    lane, along = todo[:, axis], todo[:, 1 - axis]
    keys, rank = np.unique(lane, return_inverse=True)
    if lanes_reversed:
        rank = len(keys) - 1 - rank
    up = (rank % 2 == 0) == first_up
    return np.lexsort((np.where(up, along, -along), rank))


def turns_of(pts: NDArray[np.float64]) -> int:
    """How many times a polyline through `pts` changes direction."""
    d = np.diff(pts, axis=0)
    if len(d) < 2:
        return 0
    cross = d[:-1, 0] * d[1:, 1] - d[:-1, 1] * d[1:, 0]
    dot = (d[:-1] * d[1:]).sum(axis=1)
    return int(np.count_nonzero((np.abs(cross) > 1e-9) | (dot < 0)))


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
    todo = tuple(sorted(c for c in set(cells) if c not in covered))
    if not todo:
        return []
    return list(_plan(grid, todo, (float(start[0]), float(start[1]))))


@lru_cache(maxsize=256)
def _plan(grid: Grid, todo: tuple[Cell, ...], start: tuple[float, float]) -> tuple[Cell, ...]:
    """The pure core of `plan`, remembered: Monte-Carlo trials start from the same sweep."""
    arr = np.array(todo, dtype=np.int64)
    centres = grid.centres_of(arr)
    best: NDArray[np.int64] | None = None
    best_turns, best_len = sys.maxsize, float("inf")
    # A rectangle's sweeps all turn alike: the shortest wins. A polygon's lanes differ:
    # the fewest turns win (a turn costs a multirotor more than its length), ties the shortest.
    by_turns = grid.free is not None
    for axis in (0, 1):
        for lanes_reversed in (False, True):
            for first_up in (True, False):
                order = _serpentine(arr, axis, lanes_reversed, first_up)
                pts = centres[order]
                hop = pts[0] - np.asarray(start, dtype=np.float64)
                length = float(np.hypot(*hop) + np.hypot(*np.diff(pts, axis=0).T).sum())
                turns = turns_of(pts) if by_turns else 0
                if turns < best_turns or (turns == best_turns and length < best_len - 1e-9):
                    best, best_turns, best_len = order, turns, length
    assert best is not None
    return tuple((int(i), int(j)) for i, j in arr[best])
