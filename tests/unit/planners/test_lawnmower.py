"""Lawnmower (boustrophedon) sweep of one partition."""

from __future__ import annotations

import math
from collections import Counter
from itertools import pairwise

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import given, settings

from swarm.planners import lawnmower
from swarm.planners.partition import compute
from swarm.space.grid import Cell, Grid

PAPER_HOMES = {
    3: [(0.0, 0.0), (0.0, 19.0), (19.0, 19.0)],
    4: [(0.0, 0.0), (0.0, 19.0), (19.0, 19.0), (19.0, 0.0)],
    5: [(0.0, 0.0), (0.0, 19.0), (19.0, 19.0), (19.0, 0.0), (9.0, 9.0)],
}

# (team size, uav index, cell) of every UAV of the paper's partitions
PAPER_CASES = [
    (n, k, cell)
    for cell in (1.0, 0.7)
    for n, homes in PAPER_HOMES.items()
    for k in range(len(homes))
]

# Known genuine violation of the neighbour property (see test_paper_partition_known_jump):
# with 0.7 m cells the centre UAV's discretised cell in the 5-UAV team has a 2-cell staircase
# step on both of its steep edges, so every boustrophedon (any axis, any start) jumps 2 cells once.
KNOWN_JUMP = {(5, 4, 0.7)}


def cheb(a: Cell, b: Cell) -> int:
    return max(abs(a[0] - b[0]), abs(a[1] - b[1]))


def paper_partition(n: int, cell: float):
    grid = Grid(20.0, 20.0, cell)
    homes = {f"uav{k + 1}": h for k, h in enumerate(PAPER_HOMES[n])}
    return grid, homes, compute(grid, homes)


def _id(case):
    n, k, cell = case
    return f"{n}uav-uav{k + 1}-cell{cell}"


# --------------------------------------------------------------------------- paper partitions


@pytest.mark.parametrize("case", PAPER_CASES, ids=_id)
def test_paper_partition_every_cell_exactly_once(case):
    n, k, cell = case
    grid, homes, part = paper_partition(n, cell)
    uav = f"uav{k + 1}"
    cells = part.cells_of(uav)
    order = lawnmower.plan(grid, cells, homes[uav])
    assert len(order) == len(cells)
    assert Counter(order) == Counter(cells)


# The one case whose discretised cell forces a jump is pinned exactly by
# test_paper_partition_known_jump below.
@pytest.mark.parametrize("case", [c for c in PAPER_CASES if c not in KNOWN_JUMP], ids=_id)
def test_paper_partition_consecutive_waypoints_are_neighbours(case):
    n, k, cell = case
    grid, homes, part = paper_partition(n, cell)
    uav = f"uav{k + 1}"
    order = lawnmower.plan(grid, part.cells_of(uav), homes[uav])
    jumps = [(a, b, cheb(a, b)) for a, b in pairwise(order) if cheb(a, b) != 1]
    assert not jumps, jumps


def test_paper_partition_known_jump():
    """The one genuine exception, pinned: 5 UAVs, 0.7 m cells, uav5 (home (9, 9)).

    Its discretised cell steps by two cells between lanes (columns 24 -> 25 start at rows 11 and
    13; rows 24 -> 25 likewise), so no serpentine avoids a jump; the planner makes exactly one
    jump, of Chebyshev distance 2.
    """
    grid, homes, part = paper_partition(5, 0.7)
    cells = sorted(part.cells_of("uav5"))
    order = lawnmower.plan(grid, cells, homes["uav5"])
    gaps = [cheb(a, b) for a, b in pairwise(order)]
    assert max(gaps) == 2
    assert gaps.count(2) == 1
    # every one of the eight serpentines has such a jump: it is the cell set, not the planner
    arr = np.array(cells)
    for axis in (0, 1):
        for rev in (False, True):
            for up in (True, False):
                o = [tuple(c) for c in arr[lawnmower._serpentine(arr, axis, rev, up)]]
                assert max(cheb(a, b) for a, b in pairwise(o)) == 2


@pytest.mark.parametrize("n", [3, 4, 5])
def test_paper_partition_starts_at_home_cell(n):
    """Every paper UAV's home is a corner (or centre) cell of its own partition: it starts there
    or, for the centre UAV, at the nearest end of a lane."""
    grid, homes, part = paper_partition(n, 1.0)
    for uav, home in homes.items():
        order = lawnmower.plan(grid, part.cells_of(uav), home)
        if home != (9.0, 9.0):
            assert order[0] == grid.cell_of(*home)


@pytest.mark.parametrize("cell", [1.0, 0.7])
@pytest.mark.parametrize("n", [3, 4, 5])
def test_paper_partition_covered_cells_skipped(n, cell):
    grid, homes, part = paper_partition(n, cell)
    for uav, home in homes.items():
        cells = sorted(part.cells_of(uav))
        covered = set(cells[::3]) | {(999, 999)}  # a cell outside the partition is ignored
        order = lawnmower.plan(grid, cells, home, covered)
        assert Counter(order) == Counter(set(cells) - covered)


# --------------------------------------------------------------------------- rectangles


@st.composite
def rect_case(draw: st.DrawFn):
    cell = draw(st.sampled_from([1.0, 0.7, 2.0, 18.0]))
    nx = draw(st.integers(1, 25))
    ny = draw(st.integers(1, 25))
    grid = Grid(nx * cell, ny * cell, cell)
    assert grid.shape == (nx, ny)
    i0 = draw(st.integers(0, nx - 1))
    i1 = draw(st.integers(i0, nx - 1))
    j0 = draw(st.integers(0, ny - 1))
    j1 = draw(st.integers(j0, ny - 1))
    cells = [(i, j) for i in range(i0, i1 + 1) for j in range(j0, j1 + 1)]
    start = (
        draw(st.floats(0.0, grid.width, allow_nan=False)),
        draw(st.floats(0.0, grid.height, allow_nan=False)),
    )
    return grid, (i0, i1, j0, j1), cells, start


@settings(derandomize=True, max_examples=300, deadline=None)
@given(rect_case())
def test_rectangle_every_cell_once_and_neighbours(case):
    grid, _, cells, start = case
    order = lawnmower.plan(grid, cells, start)
    assert Counter(order) == Counter(cells)
    for a, b in pairwise(order):
        assert cheb(a, b) == 1, (a, b)


@settings(derandomize=True, max_examples=300, deadline=None)
@given(rect_case())
def test_rectangle_is_boustrophedon(case):
    """Whole lanes along one axis, one after the other, in alternating directions."""
    grid, (i0, i1, j0, j1), cells, start = case
    order = lawnmower.plan(grid, cells, start)
    w, h = i1 - i0 + 1, j1 - j0 + 1

    def lanes_along(axis: int, length: int) -> bool:
        if len(order) % length:
            return False
        lanes = [order[k : k + length] for k in range(0, len(order), length)]
        dirs = []
        for lane in lanes:
            if len({c[axis] for c in lane}) != 1:
                return False
            along = [c[1 - axis] for c in lane]
            if along == sorted(along):
                dirs.append(1)
            elif along == sorted(along, reverse=True):
                dirs.append(-1)
            else:
                return False
        keys = [lane[0][axis] for lane in lanes]
        if keys not in (sorted(keys), sorted(keys, reverse=True)):
            return False
        # one cell per lane is both directions; otherwise they must alternate
        return length == 1 or all(a == -b for a, b in pairwise(dirs))

    assert lanes_along(0, h) or lanes_along(1, w), order


@settings(derandomize=True, max_examples=200, deadline=None)
@given(rect_case(), st.data())
def test_rectangle_covered_cells_skipped(case, data):
    grid, _, cells, start = case
    covered = data.draw(st.sets(st.sampled_from(cells)))
    order = lawnmower.plan(grid, cells, start, covered)
    assert Counter(order) == Counter(set(cells) - covered)
    if covered == set(cells):
        assert order == []


@settings(derandomize=True, max_examples=200, deadline=None)
@given(rect_case(), st.sampled_from(["ll", "lr", "ul", "ur"]))
def test_rectangle_starting_at_corner_starts_at_corner_cell(case, corner):
    grid, (i0, i1, j0, j1), cells, _ = case
    c = grid.cell
    start = {
        "ll": (i0 * c, j0 * c),
        "lr": ((i1 + 1) * c, j0 * c),
        "ul": (i0 * c, (j1 + 1) * c),
        "ur": ((i1 + 1) * c, (j1 + 1) * c),
    }[corner]
    expect = {"ll": (i0, j0), "lr": (i1, j0), "ul": (i0, j1), "ur": (i1, j1)}[corner]
    order = lawnmower.plan(grid, cells, start)
    assert order[0] == expect


@settings(derandomize=True, max_examples=300, deadline=None)
@given(rect_case())
def test_rectangle_first_cell_is_nearest_corner(case):
    """All eight sweeps of a rectangle have the same length after the first cell, so the plan
    must begin at the corner cell nearest the start."""
    grid, (i0, i1, j0, j1), cells, start = case
    corners = {(i0, j0), (i1, j0), (i0, j1), (i1, j1)}
    dist = {k: math.dist(start, grid.center(k)) for k in corners}
    best = min(dist.values())
    order = lawnmower.plan(grid, cells, start)
    assert order[0] in corners
    assert dist[order[0]] <= best + 1e-9


def test_empty_and_single():
    grid = Grid(5.0, 5.0, 1.0)
    assert lawnmower.plan(grid, [], (0.0, 0.0)) == []
    assert lawnmower.plan(grid, [(2, 3)], (0.0, 0.0)) == [(2, 3)]
    assert lawnmower.plan(grid, [(2, 3)], (0.0, 0.0), covered={(2, 3)}) == []


def test_path_length():
    grid = Grid(5.0, 5.0, 1.0)
    assert lawnmower.path_length(grid, (0.5, 0.5), []) == 0.0
    assert lawnmower.path_length(grid, (0.5, 0.5), [(0, 0), (0, 1), (1, 1)]) == pytest.approx(2.0)
    assert lawnmower.path_length(grid, (0.0, 0.0), [(3, 4)]) == pytest.approx(math.hypot(3.5, 4.5))
