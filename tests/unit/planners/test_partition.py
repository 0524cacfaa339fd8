"""Voronoi partition (paper eq. 5): polygons tile the area, grid cells go to the nearest home.

Power diagram (mixed teams): sweep times balanced, equal teams exactly Voronoi, deterministic,
re-solved on a smaller alive set, polygons that agree with the owner array."""

from __future__ import annotations

import importlib.util
import itertools
import math
import sys
from pathlib import Path

import hypothesis.strategies as st
import numpy as np
import pytest
import shapely
from hypothesis import example, given, settings
from shapely.geometry import box

from agents.runtime.scenario_file import read_scenario
from schemas.messages import Partition as PartitionMessage
from swarm import uav
from swarm.mission.scenario import parse
from swarm.planners import lawnmower
from swarm.planners.partition import (
    WELD,
    Capability,
    Partition,
    capability_of,
    compute,
    id_key,
    sort_ids,
    sweep_lengths,
    sweep_times,
    version_of,
    voronoi_cell,
    voronoi_cells,
)
from swarm.space.grid import Grid, grid_of

# Examples that do not change with the set of modules loaded (see the fixture)
pytestmark = pytest.mark.usefixtures("hypothesis_without_local_constants")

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


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4, 5, 6, 7])
def test_voronoi_cells_of_a_grid_of_homes_with_some_missing_tile_the_area(seed: int) -> None:
    """Homes on a regular grid, a few of them gone (a big team after losses): many
    generators on one circle, where GEOS's Voronoi gives invalid polygons or fails."""
    print(f"seed {seed}")
    rng = np.random.default_rng(seed)
    w = h = 600.0
    grid = [(23.1 + 46.15 * i, 23.1 + 46.15 * j) for j in range(13) for i in range(12)]
    gens = [p for p in grid if rng.random() < 0.95]
    cells = voronoi_cells(w, h, gens)
    assert len(cells) == len(gens)
    assert all(c.is_valid and c.area > 0 for c in cells)
    assert sum(c.area for c in cells) == pytest.approx(w * h, rel=1e-9)
    assert shapely.union_all(cells).area == pytest.approx(w * h, rel=1e-9)
    g = np.array(gens)
    for k, poly in enumerate(cells):
        verts = np.asarray(poly.exterior.coords)
        d = np.hypot(verts[:, None, 0] - g[None, :, 0], verts[:, None, 1] - g[None, :, 1])
        assert np.all(d[:, k] <= d.min(axis=1) + 1e-6 * w)
        one = voronoi_cell(w, h, gens, k)  # one cell alone, as a UAV publishes its own
        assert one.symmetric_difference(poly).area <= 1e-9 * w * h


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


# --------------------------------------------------------------------------- power diagram

ROOT = Path(__file__).resolve().parents[3]
MIXED = ROOT / "launch" / "mixed_team.toml"
PAPER_LAYOUTS = {
    3: [(0.0, 0.0), (0.0, 19.0), (19.0, 19.0)],
    4: [(0.0, 0.0), (0.0, 19.0), (19.0, 19.0), (19.0, 0.0)],
    5: PAPER_5,
}
SPEEDS = [6.0, 12.0, 18.0, 9.0, 15.0]


def ratio(times: dict[str, float]) -> float:
    """Slowest over fastest sweep time (inf when someone has nothing to sweep)."""
    lo = min(times.values())
    return max(times.values()) / lo if lo > 0 else math.inf


def mixed_scenario():
    sc = parse(MIXED.read_bytes(), "mixed_team")
    grid = grid_of(sc)
    homes = {u.id: u.home for u in sc.uavs}
    caps = {u.id: capability_of(u) for u in sc.uavs}
    return sc, grid, homes, caps


def test_launch_mixed_team_is_balanced_and_voronoi_is_not():
    sc, grid, homes, caps = mixed_scenario()
    assert sorted(c.speed for c in caps.values()) == [6.0, 12.0, 18.0]
    part, plain = compute(grid, homes, caps), compute(grid, homes)
    assert part.weights is not None and plain.weights is None
    assert ratio(sweep_times(part, caps)) <= 1.25
    assert ratio(sweep_times(plain, caps)) > 2.0
    # the fast UAV takes the most cells, the slow one the fewest; every cell owned once
    counts = {m: len(part.cells_of(m)) for m in part.members}
    assert counts["uav1"] < counts["uav2"] < counts["uav3"]
    assert sum(counts.values()) == grid.nx * grid.ny
    # the version stays the hash of the member set
    assert part.version == plain.version == version_of(list(homes))


@pytest.mark.parametrize("scale", [1.0, 30.0], ids=["20m", "600m"])
@pytest.mark.parametrize("n", [3, 4, 5])
@pytest.mark.parametrize("shift", [0, 1, 2])
def test_paper_layouts_with_mixed_speeds_balance_within_1_25(scale, n, shift):
    grid = Grid(20.0, 20.0, 1.0) if scale == 1.0 else Grid(600.0, 600.0, 18.0)
    homes = {IDS[k]: (x * scale, y * scale) for k, (x, y) in enumerate(PAPER_LAYOUTS[n])}
    caps = {IDS[k]: Capability(SPEEDS[(k + shift) % 5]) for k in range(n)}
    part = compute(grid, homes, caps)
    assert ratio(sweep_times(part, caps)) <= 1.25
    assert ratio(sweep_times(part, caps)) <= ratio(sweep_times(compute(grid, homes), caps))


def test_sweep_time_is_the_lawnmower_path_over_speed():
    """The solver's sweep length is what `lawnmower.plan` would fly, member by member."""
    sc, grid, homes, caps = mixed_scenario()
    for part in (compute(grid, homes, caps), compute(grid, homes)):
        times = sweep_times(part, caps)
        for k, m in enumerate(part.members):
            start = part.homes[k]
            order = lawnmower.plan(grid, part.cells_of(m), start)
            length = lawnmower.path_length(grid, start, order)
            assert times[m] * caps[m].speed == pytest.approx(length, rel=1e-12, abs=1e-9)


@st.composite
def mixed_team(draw: st.DrawFn, max_n: int = 8):
    """A grid and 2..max_n homes with speeds of which at least two differ."""
    w, h, pts = draw(rect_and_points(max_n=max_n).filter(lambda c: len(c[2]) >= 2))
    cell = draw(st.sampled_from([1.0, 2.5, 3.0]))
    speeds = draw(
        st.lists(st.sampled_from(SPEEDS), min_size=len(pts), max_size=len(pts)).filter(
            lambda v: len(set(v)) > 1
        )
    )
    homes = dict(zip(IDS, pts, strict=False))
    caps = {m: Capability(v) for m, v in zip(IDS, speeds, strict=False)}
    return Grid(w, h, cell), homes, caps


@settings(derandomize=True, max_examples=60, deadline=None)
@given(mixed_team())
def test_power_never_balances_worse_than_voronoi(case):
    """The solver starts from Voronoi (w = 0) and keeps only steps that improve the balance."""
    grid, homes, caps = case
    part = compute(grid, homes, caps)
    assert ratio(sweep_times(part, caps)) <= ratio(sweep_times(compute(grid, homes), caps))


def _owner_from_weights(grid: Grid, part: Partition) -> np.ndarray:
    g = np.array(part.homes)
    d2 = ((grid.centers[:, :, None, :] - g[None, None, :, :]) ** 2).sum(axis=-1)
    return np.argmin(d2 - np.array(part.weights), axis=-1)


# Two cells whose shared edge came out of each cell's own clipping a few ulps apart: GEOS
# took the intersection of uav2's and uav4's cells (which only touch) for all of uav4's.
GEOS_NEAR_COINCIDENT_EDGE = (
    Grid(width=87.05337737060213, height=69.06433793582167, cell=2.5),
    {
        "uav1": (8.726300379227848, 22.80120052409174),
        "uav2": (14.141478932520739, 35.68327026905941),
        "uav3": (64.47105621880043, 42.0390758278224),
        "uav4": (7.179661145201955, 40.15837330383092),
        "uav5": (64.71167209158547, 0.0),
        "uav6": (37.39798150978241, 67.51172321119269),
        "uav7": (0.0, 68.55266090936162),
        "uav8": (0.0, 14.439807781615439),
    },
    {
        m: Capability(speed=v, budget=math.inf)
        for m, v in zip(IDS, [6.0, 18.0, 6.0, 6.0, 15.0, 6.0, 6.0, 6.0], strict=False)
    },
)


@settings(derandomize=True, max_examples=60, deadline=None)
@given(mixed_team())
@example(GEOS_NEAR_COINCIDENT_EDGE)
def test_power_polygons_agree_with_owner_array(case):
    grid, homes, caps = case
    part = compute(grid, homes, caps)
    assert part.weights is not None
    # owners are the power diagram of the published weights, ties to the lower id
    assert np.array_equal(part.owner, _owner_from_weights(grid, part))
    polys = part.polygons
    env_area = grid.width * grid.height
    union = shapely.union_all([p for p in polys.values() if not p.is_empty])
    assert union.area == pytest.approx(env_area, rel=1e-6)
    assert sum(p.area for p in polys.values()) == pytest.approx(env_area, rel=1e-6)
    for a, b in itertools.combinations(polys.values(), 2):
        assert a.intersection(b).area <= 1e-9 * env_area
    tol = 1e-7 * max(grid.width, grid.height)
    for c in grid.cells():
        x, y = grid.center(c)
        assert polys[part.owner_of(c)].distance(shapely.Point(x, y)) <= tol, c
    for m, poly in polys.items():
        if poly.is_empty:
            assert not part.cells_of(m)
    # neighbours share their corners bit for bit: two vertices are one or clearly apart
    verts = np.unique(
        np.concatenate([np.asarray(p.exterior.coords) for p in polys.values() if not p.is_empty]),
        axis=0,
    )
    gap = np.abs(verts[:, None, :] - verts[None, :, :]).max(axis=-1)
    np.fill_diagonal(gap, np.inf)
    assert gap.min() > WELD * max(grid.width, grid.height)


def test_examples_do_not_depend_on_the_loaded_modules(tmp_path):
    """Loading one more module of constants leaves this file's examples as they were.

    Hypothesis would otherwise draw some values from the constants of every loaded module
    (here, floats and integers that `mixed_team` can take), and a whole-suite run loads
    many more modules than this file alone."""
    seen: list[str] = []

    @settings(derandomize=True, max_examples=40, deadline=None)
    @given(mixed_team())
    def draw(case):
        seen.append(repr(case))

    draw()
    alone = list(seen)
    bait = tmp_path / "partition_constants_bait.py"
    floats = ", ".join(f"{5.0 + 0.37 * k!r}" for k in range(200))
    bait.write_text(f"FLOATS = ({floats})\nINTS = ({', '.join(map(str, range(200)))})\n")
    spec = importlib.util.spec_from_file_location(bait.stem, bait)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[bait.stem] = module
    try:
        spec.loader.exec_module(module)
        seen.clear()
        draw()
    finally:
        del sys.modules[bait.stem]
    assert len(alone) == 40
    assert seen == alone


@settings(derandomize=True, max_examples=40, deadline=None)
@given(mixed_team())
def test_sweep_lengths_match_the_planner(case):
    grid, homes, caps = case
    part = compute(grid, homes, caps)
    sw = sweep_lengths(grid, np.array(part.homes), part.owner.ravel())
    for k, m in enumerate(part.members):
        order = lawnmower.plan(grid, part.cells_of(m), part.homes[k])
        length = lawnmower.path_length(grid, part.homes[k], order)
        assert sw.length[k] == pytest.approx(length, rel=1e-12, abs=1e-9)
        if order:
            assert sw.back[k] == pytest.approx(math.dist(grid.center(order[-1]), part.homes[k]))


def _same(a: Partition, b: Partition) -> None:
    assert a.members == b.members and a.homes == b.homes
    assert a.owner.dtype == b.owner.dtype and np.array_equal(a.owner, b.owner)
    assert a.weights == b.weights
    assert a.version == b.version
    for m in a.members:
        pa, pb = a.polygons[m], b.polygons[m]
        assert pa.wkb == pb.wkb


def _is_mixed(path: Path) -> bool:
    """Whether the launch file's UAVs differ in capability."""
    sc = read_scenario(path)
    return len({capability_of(u) for u in sc.uavs}) > 1


LAUNCH_FILES = sorted((ROOT / "launch").glob("*.toml"))
MIXED_TEAMS = [p for p in LAUNCH_FILES if _is_mixed(p)]
EQUAL_TEAMS = [p for p in LAUNCH_FILES if p not in MIXED_TEAMS]


def test_launch_files_split_into_equal_and_mixed_teams():
    """The bit-for-bit test below runs on the equal teams; the mixed one is mixed indeed."""
    assert MIXED in MIXED_TEAMS
    assert EQUAL_TEAMS and len(EQUAL_TEAMS) + len(MIXED_TEAMS) == len(LAUNCH_FILES)


@pytest.mark.parametrize("path", EQUAL_TEAMS, ids=lambda p: p.stem)
def test_equal_team_is_plain_voronoi_bit_for_bit(path):
    sc = read_scenario(path)
    grid = grid_of(sc)
    homes = {u.id: u.home for u in sc.uavs}
    caps = {u.id: capability_of(u) for u in sc.uavs}
    part = compute(grid, homes, caps)
    assert part.weights is None
    _same(part, compute(grid, homes))
    # and the UAV state machine, configured from the scenario, starts on that same partition
    s, _ = uav.init(uav.UavConfig.from_scenario(sc, sc.uavs[0].id), 0.0)
    _same(s.partition, compute(grid, homes))


@settings(derandomize=True, max_examples=100, deadline=None)
@given(partition_case(integer=False), st.sampled_from(SPEEDS), st.sampled_from([600.0, math.inf]))
def test_equal_capabilities_give_voronoi(case, speed, budget):
    grid, homes = case
    caps = {m: Capability(speed, budget) for m in homes}
    _same(compute(grid, homes, caps), compute(grid, homes))


def test_losing_the_odd_member_gives_plain_voronoi():
    """Losing the one odd member leaves an equal team: plain Voronoi again."""
    grid = Grid(600.0, 600.0, 18.0)
    homes = {IDS[k]: (x * 30.0, y * 30.0) for k, (x, y) in enumerate(PAPER_LAYOUTS[4])}
    caps = {m: Capability(12.0) for m in homes} | {"uav4": Capability(18.0)}
    assert compute(grid, homes, caps).weights is not None
    rest = {m: h for m, h in homes.items() if m != "uav4"}
    _same(compute(grid, rest, caps), compute(grid, rest))


def test_power_partition_is_deterministic():
    sc, grid, homes, caps = mixed_scenario()
    first = compute(grid, homes, caps)
    again = compute(grid, dict(reversed(list(homes.items()))), dict(reversed(list(caps.items()))))
    _same(first, again)
    _same(first, compute(grid, homes, caps))


def test_smaller_alive_set_after_a_loss_re_solves():
    sc, grid, homes, caps = mixed_scenario()
    full = compute(grid, homes, caps)
    for lost in homes:
        alive = {m: h for m, h in homes.items() if m != lost}
        part = compute(grid, alive, caps)
        assert part.members == tuple(m for m in full.members if m != lost)
        assert part.version == version_of(list(alive))
        # the survivors share the whole grid, balanced again
        assert sum(len(part.cells_of(m)) for m in part.members) == grid.nx * grid.ny
        assert ratio(sweep_times(part, caps)) <= 1.25
        assert ratio(sweep_times(part, caps)) <= ratio(sweep_times(compute(grid, alive), caps))
        # the same solver on the smaller set: what a fresh solve gives, not a patch of the old
        _same(part, compute(grid, dict(alive), dict(caps)))
        assert not np.array_equal(part.owner, full.owner)


def test_uav_state_machine_uses_the_power_partition_and_re_solves():
    sc, grid, homes, caps = mixed_scenario()
    cfg = uav.UavConfig.from_scenario(sc, "uav2")
    assert dict(cfg.capabilities) == caps
    s, out = uav.init(cfg, 0.0)
    _same(s.partition, compute(grid, homes, caps))
    msg = next(m for m in out if isinstance(m, PartitionMessage))
    poly = compute(grid, homes, caps).polygons["uav2"]
    assert shapely.Polygon(msg.polygon).symmetric_difference(poly).area <= 1e-6 * poly.area
    assert msg.cells == len(s.own) == len(compute(grid, homes, caps).cells_of("uav2"))
    s, out = uav.step(s, uav.Inputs(alive=frozenset({"uav1", "uav2"})), 1.0)
    smaller = compute(grid, {m: homes[m] for m in ("uav1", "uav2")}, caps)
    _same(s.partition, smaller)
    assert s.own == smaller.cells_of("uav2")


def test_endurance_caps_a_share_and_the_others_absorb_it():
    sc, grid, homes, caps = mixed_scenario()
    capped = dict(caps) | {"uav3": Capability(18.0, 300.0)}
    part = compute(grid, homes, capped)
    times = sweep_times(part, capped)
    sw = sweep_lengths(grid, np.array(part.homes), part.owner.ravel())
    k = part.members.index("uav3")
    # uav3's sweep and its way home fit its 300 s (within a lane's flight of it)
    assert times["uav3"] + sw.back[k] / 18.0 <= 300.0 + grid.nx * grid.cell / 18.0
    assert len(part.cells_of("uav3")) < len(compute(grid, homes, caps).cells_of("uav3"))
    # the other two share the rest evenly, taking longer than uav3
    assert ratio({m: times[m] for m in ("uav1", "uav2")}) <= 1.25
    assert min(times["uav1"], times["uav2"]) > times["uav3"]


def test_team_short_of_flight_time_shares_by_budget():
    """When the area cannot fit the team's flight time, each gets the same fraction of its own."""
    sc, grid, homes, caps = mixed_scenario()
    short = {"uav1": Capability(6.0, 300.0), "uav2": Capability(12.0, 300.0)}
    short["uav3"] = Capability(18.0, 150.0)
    part = compute(grid, homes, short)
    times = sweep_times(part, short)
    sw = sweep_lengths(grid, np.array(part.homes), part.owner.ravel())
    share = {
        m: times[m] / (short[m].budget - sw.back[k] / short[m].speed)
        for k, m in enumerate(part.members)
    }
    assert min(share.values()) > 1.0  # nobody fits
    assert ratio(share) <= 1.25


def test_capabilities_must_name_every_member():
    with pytest.raises(ValueError, match="uav3"):
        compute(
            Grid(20.0, 20.0, 1.0),
            {"uav1": (0.0, 0.0), "uav2": (19.0, 0.0), "uav3": (9.0, 9.0)},
            {"uav1": Capability(1.0), "uav2": Capability(2.0)},
        )
