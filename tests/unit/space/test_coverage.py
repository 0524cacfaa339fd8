"""Swept footprint coverage and the run encoding of cell sets."""

from __future__ import annotations

import math
from itertools import pairwise

import hypothesis.strategies as st
import numpy as np
from hypothesis import given, settings

from swarm.space.coverage import from_runs, swept_cells, to_runs
from swarm.space.grid import Grid

CELLS = [1.0, 0.7, 2.5, 18.0, 1.0 / 3.0]


@st.composite
def lane_case(draw: st.DrawFn):
    c = draw(st.sampled_from(CELLS))
    nx = draw(st.integers(1, 30))
    ny = draw(st.integers(1, 30))
    grid = Grid(nx * c, ny * c, c)
    axis = draw(st.sampled_from([0, 1]))
    n_lanes, n_along = (nx, ny) if axis == 0 else (ny, nx)
    lane = draw(st.integers(0, n_lanes - 1))
    a = draw(st.integers(0, n_along - 1))
    b = draw(st.integers(0, n_along - 1))
    return grid, axis, lane, a, b


@settings(derandomize=True, max_examples=400, deadline=None)
@given(lane_case())
def test_lane_through_centres_covers_exactly_the_lane(case):
    """Flying a column (axis 0) or row (axis 1) through cell centres with r = c / sqrt(2)
    covers that lane's cells from a to b and nothing else."""
    grid, axis, lane, a, b = case
    cells = [(lane, k) if axis == 0 else (k, lane) for k in range(min(a, b), max(a, b) + 1)]
    p0 = grid.center(cells[0] if a <= b else cells[-1])
    p1 = grid.center(cells[-1] if a <= b else cells[0])
    path = np.array([p0, p1])
    got = swept_cells(grid, path, grid.cell / math.sqrt(2.0))
    assert got == set(cells)


@settings(derandomize=True, max_examples=300, deadline=None)
@given(lane_case())
def test_lane_with_waypoints_at_every_centre(case):
    """Same lane flown as a polyline through every centre (as the planners emit it)."""
    grid, axis, lane, a, b = case
    ks = range(a, b + 1) if a <= b else range(a, b - 1, -1)
    cells = [(lane, k) if axis == 0 else (k, lane) for k in ks]
    path = np.array([grid.center(c) for c in cells] + [grid.center(cells[-1])])
    assert swept_cells(grid, path, grid.cell / math.sqrt(2.0)) == set(cells)


@settings(derandomize=True, max_examples=300, deadline=None)
@given(lane_case())
def test_slightly_smaller_radius_misses_the_lane_ends(case):
    """With r just under c / sqrt(2) the end cells' far corners are out of reach; the inner
    cells (corners c / 2 from the line) stay covered."""
    grid, axis, lane, a, b = case
    cells = [(lane, k) if axis == 0 else (k, lane) for k in range(min(a, b), max(a, b) + 1)]
    path = np.array([grid.center(cells[0]), grid.center(cells[-1])])
    assert swept_cells(grid, path, grid.cell / math.sqrt(2.0) * 0.999) == set(cells[1:-1])


@settings(derandomize=True, max_examples=300, deadline=None)
@given(
    st.sampled_from(CELLS),
    st.integers(1, 20),
    st.integers(1, 20),
    st.data(),
)
def test_zero_length_path_covers_cell_under_it(c, nx, ny, data):
    grid = Grid(nx * c, ny * c, c)
    cell = data.draw(st.sampled_from(grid.cells()))
    # hovering over the centre with r = c / sqrt(2): exactly that cell
    cx, cy = grid.center(cell)
    assert swept_cells(grid, np.array([[cx, cy], [cx, cy]]), c / math.sqrt(2.0)) == {cell}
    # hovering anywhere over the cell with r = c * sqrt(2) (the diagonal): at least that cell
    x0, y0, x1, y1 = grid.bounds(cell)
    fx = data.draw(st.floats(0.0, 1.0))
    fy = data.draw(st.floats(0.0, 1.0))
    p = [x0 + fx * (x1 - x0), y0 + fy * (y1 - y0)]
    got = swept_cells(grid, np.array([p, p]), c * math.sqrt(2.0))
    assert cell in got
    for i, j in got:  # and only cells whose every corner is within the radius
        bx0, by0, bx1, by1 = grid.bounds((i, j))
        for qx, qy in ((bx0, by0), (bx0, by1), (bx1, by0), (bx1, by1)):
            assert math.hypot(qx - p[0], qy - p[1]) <= c * math.sqrt(2.0) + 1e-9


def test_clipped_edge_cells():
    """The last column of a 2.5 m wide area with 1 m cells is half a cell; a lane down its
    centre line with r = 1/sqrt(2) covers it."""
    grid = Grid(2.5, 3.0, 1.0)
    assert grid.shape == (3, 3)
    path = np.array([grid.center((2, 0)), grid.center((2, 2))])
    assert swept_cells(grid, path, 1.0 / math.sqrt(2.0)) == {(2, 0), (2, 1), (2, 2)}


def test_path_outside_area_covers_nothing():
    grid = Grid(5.0, 5.0, 1.0)
    assert swept_cells(grid, np.array([[-10.0, -10.0], [-8.0, -10.0]]), 0.7) == set()


# --------------------------------------------------------------------------- runs

cell_sets = st.sets(st.tuples(st.integers(0, 40), st.integers(0, 40)), max_size=300)


@settings(derandomize=True, max_examples=500, deadline=None)
@given(cell_sets)
def test_runs_round_trip(cells):
    runs = to_runs(cells)
    assert from_runs(runs) == cells
    # canonical: sorted, disjoint, maximal (touching runs in a column are merged)
    assert runs == sorted(runs)
    assert sum(j1 - j0 + 1 for _, j0, j1 in runs) == len(cells)
    for (i, j0, j1), (k, l0, _l1) in pairwise(runs):
        assert j0 <= j1
        if i == k:
            assert l0 > j1 + 1
    # canonical runs survive the other round trip
    assert to_runs(from_runs(runs)) == runs


@settings(derandomize=True, max_examples=300, deadline=None)
@given(cell_sets)
def test_runs_ignore_duplicates_and_order(cells):
    lst = list(cells)
    assert to_runs(lst + lst[::-1]) == to_runs(cells)


def test_runs_explicit():
    cells = {(0, 0), (0, 1), (0, 2), (0, 4), (1, 1), (3, 3), (3, 4)}
    assert to_runs(cells) == [(0, 0, 2), (0, 4, 4), (1, 1, 1), (3, 3, 4)]
    assert to_runs([]) == []
    assert from_runs([]) == set()


def _reference_swept(grid: Grid, path: np.ndarray, radius: float) -> set[tuple[int, int]]:
    """The plain per-segment, per-cell definition that the vectorised version must match."""
    out = set()
    for a, b in zip(path[:-1], path[1:], strict=True):
        for i in range(grid.nx):
            for j in range(grid.ny):
                x0, y0, x1, y1 = grid.bounds((i, j))
                d = b - a
                worst = 0.0
                for px, py in ((x0, y0), (x0, y1), (x1, y0), (x1, y1)):
                    dd = float(d @ d)
                    u = (
                        0.0
                        if dd == 0
                        else min(1.0, max(0.0, ((px - a[0]) * d[0] + (py - a[1]) * d[1]) / dd))
                    )
                    worst = max(worst, math.hypot(px - a[0] - u * d[0], py - a[1] - u * d[1]))
                if worst <= radius + 1e-9:
                    out.add((i, j))
    return out


@settings(max_examples=150, deadline=None)
@given(
    w=st.floats(3, 40),
    h=st.floats(3, 40),
    cell=st.floats(0.7, 6),
    radius=st.floats(0.1, 12),
    pts=st.lists(st.tuples(st.floats(-5, 45), st.floats(-5, 45)), min_size=2, max_size=6),
)
def test_swept_cells_matches_the_definition(w, h, cell, radius, pts) -> None:  # type: ignore[no-untyped-def]
    grid = Grid(w, h, cell)
    path = np.array(pts, dtype=float)
    assert swept_cells(grid, path, radius) == _reference_swept(grid, path, radius)


@settings(max_examples=150, deadline=None)
@given(
    cell=st.floats(5, 20),
    radius=st.floats(0.1, 15),
    x=st.floats(-5, 65),
    y=st.floats(-5, 65),
    steps=st.lists(st.tuples(st.floats(-6, 6), st.floats(-6, 6)), min_size=1, max_size=3),
)
def test_short_paths_match_the_definition(cell, radius, x, y, steps) -> None:  # type: ignore[no-untyped-def]
    """Short paths take the plain-Python route; it must agree with the definition too."""
    grid = Grid(60.0, 60.0, cell)
    pts = [(x, y)]
    for dx, dy in steps:
        pts.append((pts[-1][0] + dx, pts[-1][1] + dy))
    path = np.array(pts, dtype=float)
    assert swept_cells(grid, path, radius) == _reference_swept(grid, path, radius)
