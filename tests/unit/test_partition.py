"""Voronoi partition (paper eq. 5): polygons tile the area, grid cells go to the nearest home."""

from __future__ import annotations

import itertools
import math

import hypothesis.strategies as st
import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from shapely.geometry import box

from swarm.grid import Grid
from swarm.partition import compute, id_key, sort_ids, version_of, voronoi_cells

PAPER_5 = [(0.0, 0.0), (0.0, 19.0), (19.0, 19.0), (19.0, 0.0), (9.0, 9.0)]
IDS = ["uav1", "uav2", "uav3", "uav4", "uav5", "uav6", "uav7", "uav8", "uav9", "uav10", "uav11"]


@st.composite
def rect_and_points(draw: st.DrawFn, integer: bool = False, max_n: int = 8):
    """A W x H rectangle (W, H in [5, 100]) and 1..max_n distinct generator points inside it."""
    if integer:
        w = float(draw(st.integers(5, 100)))
        h = float(draw(st.integers(5, 100)))
        coord_x = st.integers(0, int(w)).map(float)
        coord_y = st.integers(0, int(h)).map(float)
    else:
        w = draw(st.floats(5.0, 100.0, allow_nan=False))
        h = draw(st.floats(5.0, 100.0, allow_nan=False))
        coord_x = st.floats(0.0, w, allow_nan=False)
        coord_y = st.floats(0.0, h, allow_nan=False)
    pts = draw(
        st.lists(
            st.tuples(coord_x, coord_y),
            min_size=1,
            max_size=max_n,
            # distinct, and not so close that the Voronoi construction degenerates
            unique_by=lambda p: (round(p[0], 3), round(p[1], 3)),
        )
    )
    return w, h, pts


# --------------------------------------------------------------------------- polygons


@settings(derandomize=True, max_examples=300, deadline=None)
@given(rect_and_points())
def test_voronoi_cells_tile_the_rectangle(case):
    w, h, gens = case
    cells = voronoi_cells(w, h, gens)
    assert len(cells) == len(gens)
    env_area = w * h
    union = shapely.union_all(cells)
    assert union.area == pytest.approx(env_area, rel=1e-6)
    assert union.symmetric_difference(box(0, 0, w, h)).area <= 1e-6 * env_area
    assert sum(c.area for c in cells) == pytest.approx(env_area, rel=1e-6)
    for a, b in itertools.combinations(cells, 2):
        assert a.intersection(b).area <= 1e-9 * env_area
    for poly, g in zip(cells, gens, strict=True):
        assert not poly.is_empty
        # contains or touches: generators on the boundary of the area lie on the polygon edge
        assert poly.distance(shapely.Point(g)) <= 1e-9 * max(w, h)


@settings(derandomize=True, max_examples=200, deadline=None)
@given(rect_and_points())
def test_voronoi_cell_points_are_nearest_their_generator(case):
    """Each polygon is its generator's Voronoi cell: no vertex is nearer another generator."""
    w, h, gens = case
    g = np.array(gens)
    for k, poly in enumerate(voronoi_cells(w, h, gens)):
        verts = np.asarray(poly.exterior.coords)
        d = np.hypot(verts[:, None, 0] - g[None, :, 0], verts[:, None, 1] - g[None, :, 1])
        assert np.all(d[:, k] <= d.min(axis=1) + 1e-6 * max(w, h))


def test_single_generator_owns_the_whole_rectangle():
    (cell,) = voronoi_cells(30.0, 7.0, [(3.0, 4.0)])
    assert cell.area == pytest.approx(210.0)


def test_paper_five_uav_example_areas_add_up():
    cells = voronoi_cells(20.0, 20.0, PAPER_5)
    assert len(cells) == 5
    assert all(c.area > 0 for c in cells)
    assert sum(c.area for c in cells) == pytest.approx(400.0, rel=1e-9)
    # symmetric about the diagonal y = x: uav2 (0,19) and uav4 (19,0) get equal areas
    assert cells[1].area == pytest.approx(cells[3].area, rel=1e-9)
    # the centre UAV's cell holds its home strictly inside
    assert cells[4].contains(shapely.Point(9.0, 9.0))

    part = compute(Grid(20.0, 20.0, 1.0), dict(zip(IDS[:5], PAPER_5, strict=True)))
    counts = [len(part.cells_of(m)) for m in part.members]
    assert sum(counts) == 400
    assert all(n > 0 for n in counts)
    # grid-cell areas approximate the polygon areas
    for m, n in zip(part.members, counts, strict=True):
        assert abs(n - part.polygons[m].area) <= 20.0


# --------------------------------------------------------------------------- grid ownership


@st.composite
def partition_case(draw: st.DrawFn, integer: bool):
    w, h, pts = draw(rect_and_points(integer=integer))
    cell = draw(st.sampled_from([1.0, 0.7, 2.5, 3.0]))
    ids = draw(st.permutations(IDS))[: len(pts)]
    return Grid(w, h, cell), dict(zip(ids, pts, strict=True))


def _check_ownership(grid: Grid, homes: dict[str, tuple[float, float]], exact: bool) -> None:
    part = compute(grid, homes)
    assert part.members == tuple(sorted(homes, key=id_key))
    assert part.owner.shape == grid.shape
    # every cell is owned exactly once
    seen: dict[tuple[int, int], str] = {}
    for m in homes:
        for c in part.cells_of(m):
            assert c not in seen, f"cell {c} owned by {seen[c]} and {m}"
            seen[c] = m
    assert set(seen) == set(grid.cells())
    # owner is a nearest generator; ties go to the lower id
    ranked = sorted(homes, key=id_key)
    for c in grid.cells():
        cx, cy = grid.center(c)
        d2 = {m: (cx - homes[m][0]) ** 2 + (cy - homes[m][1]) ** 2 for m in ranked}
        best = min(d2.values())
        owner = part.owner_of(c)
        assert owner == seen[c]
        if exact:
            # integer homes and half-integer centres: squared distances are exact
            nearest = [m for m in ranked if d2[m] == best]
            assert owner == nearest[0], (c, d2)
        else:
            assert d2[owner] <= best * (1 + 1e-12) + 1e-12, (c, owner, d2)
            near = [m for m in ranked if d2[m] <= best * (1 + 1e-12) + 1e-12]
            # a clear winner must be chosen
            if len(near) == 1:
                assert owner == near[0]
        assert part.owner_at(cx, cy) == owner


@settings(derandomize=True, max_examples=200, deadline=None)
@given(partition_case(integer=False))
def test_grid_ownership_is_nearest_generator(case):
    grid, homes = case
    _check_ownership(grid, homes, exact=False)


@settings(derandomize=True, max_examples=200, deadline=None)
@given(partition_case(integer=True))
def test_grid_ownership_ties_go_to_lower_id(case):
    grid, homes = case
    grid = Grid(grid.width, grid.height, 1.0)  # centres at half-integers: exact ties
    _check_ownership(grid, homes, exact=True)


def test_tie_uses_natural_id_order():
    """A cell centre equidistant from uav2 and uav10 goes to uav2 (natural sort, not lexical)."""
    grid = Grid(10.0, 1.0, 1.0)
    # centres x = 0.5 .. 9.5; homes at 4.5 and 6.5 are equidistant from the centre 5.5
    part = compute(grid, {"uav10": (4.5, 0.5), "uav2": (6.5, 0.5)})
    assert part.owner_of((5, 0)) == "uav2"
    part = compute(grid, {"uav10": (6.5, 0.5), "uav2": (4.5, 0.5)})
    assert part.owner_of((5, 0)) == "uav2"
    assert sort_ids(["uav10", "uav2", "uav1"]) == ("uav1", "uav2", "uav10")


def test_non_member_owns_nothing():
    part = compute(Grid(5.0, 5.0, 1.0), {"uav1": (0.0, 0.0)})
    assert part.cells_of("uav9") == frozenset()
    assert len(part.cells_of("uav1")) == 25


def test_compute_needs_a_member():
    with pytest.raises(ValueError):
        compute(Grid(5.0, 5.0, 1.0), {})


# --------------------------------------------------------------------------- version


@settings(derandomize=True, max_examples=200, deadline=None)
@given(
    st.lists(st.sampled_from(IDS + ["a", "b-1", "x_2"]), min_size=1, max_size=10, unique=True),
    st.randoms(use_true_random=False),
)
def test_version_is_order_independent(members, rnd):
    shuffled = list(members)
    rnd.shuffle(shuffled)
    v = version_of(members)
    assert version_of(shuffled) == v
    assert version_of(tuple(shuffled)) == v
    assert version_of(set(members)) == v
    assert version_of(frozenset(members)) == v
    assert isinstance(v, str) and v


@settings(derandomize=True, max_examples=300, deadline=None)
@given(
    st.sets(st.sampled_from(IDS + ["a", "b-1", "x_2"]), min_size=1, max_size=8),
    st.sets(st.sampled_from(IDS + ["a", "b-1", "x_2"]), min_size=1, max_size=8),
)
def test_version_differs_for_different_sets(a, b):
    if a == b:
        assert version_of(a) == version_of(b)
    else:
        assert version_of(a) != version_of(b)


def test_version_all_subsets_distinct():
    versions = {version_of(s) for r in range(1, 6) for s in itertools.combinations(IDS[:8], r)}
    assert len(versions) == sum(math.comb(8, r) for r in range(1, 6))


def test_partition_version_matches_members():
    homes = dict(zip(IDS[:5], PAPER_5, strict=True))
    part = compute(Grid(20.0, 20.0, 1.0), homes)
    assert part.version == version_of(list(reversed(IDS[:5])))
