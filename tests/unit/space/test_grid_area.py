"""A polygon area on the grid: which cells are searchable, how much of each, and what the
partition and the lawnmower make of them."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import shapely

from swarm.mission.scenario import parse
from swarm.planners import lawnmower
from swarm.planners.lawnmower import turns_of
from swarm.planners.partition import compute
from swarm.space.grid import grid_of

pytestmark = pytest.mark.unit

# 100 x 60 m; the area is an L (the top-right 40 x 30 m cut off), with a 20 x 10 m hole
# and a no-fly zone 10 m square.
POLY = """
[environment]
width = 100.0
height = 60.0
cell = 10.0
no_fly = [{ name = "mast", outer = [[70, 5], [80, 5], [80, 15], [70, 15]] }]

[[environment.area]]
outer = [[0, 0], [100, 0], [100, 30], [60, 30], [60, 60], [0, 60]]
holes = [[[10, 10], [30, 10], [30, 20], [10, 20]]]

[[uavs]]
id = "uav1"
home = [5.0, 5.0]
speed = 2.0

[[uavs]]
id = "uav2"
home = [95.0, 5.0]
speed = 2.0
"""


def _scenario(text: str = POLY):  # type: ignore[no-untyped-def]
    return parse(text, "poly")


def test_a_rectangle_has_no_free_space_and_every_cell_whole() -> None:
    rect = "\n".join(
        ln
        for ln in POLY.splitlines()
        if not ln.startswith(("outer", "holes", "no_fly", "[[environment.area"))
    )
    sc = _scenario(rect)
    grid = grid_of(sc)
    assert grid.free is None
    assert grid.searchable.all() and (grid.searchable_fraction == 1.0).all()


def test_holes_no_fly_and_outside_cells_are_not_searchable() -> None:
    grid = grid_of(_scenario())
    frac = grid.searchable_fraction
    assert frac.shape == (10, 6)
    assert (frac[1:3, 1] == 0).all()  # the hole
    assert frac[7, 0] == pytest.approx(0.5) and frac[7, 1] == pytest.approx(0.5)  # the mast
    assert (frac[6:, 3:] == 0).all()  # the L's cut-off corner
    assert frac[0, 0] == 1.0
    free = shapely.from_wkb(grid.free)
    assert frac.sum() * 100 == pytest.approx(free.area)


def test_the_partition_hands_out_only_searchable_cells() -> None:
    sc = _scenario()
    grid = grid_of(sc)
    part = compute(grid, {u.id: u.home for u in sc.uavs})
    mine = [part.cells_of(u) for u in part.members]
    assert not mine[0] & mine[1]
    got = mine[0] | mine[1]
    ii, jj = np.nonzero(grid.searchable)
    assert got == set(zip(ii.tolist(), jj.tolist(), strict=True))


def test_the_polygon_lawnmower_takes_the_fewest_turns() -> None:
    sc = _scenario()
    grid = grid_of(sc)
    cells = compute(grid, {u.id: u.home for u in sc.uavs}).cells_of("uav1")
    order = lawnmower.plan(grid, cells, (5.0, 5.0))
    assert sorted(order) == sorted(cells)
    chosen = turns_of(grid.centres_of(np.array(order)))
    arr = np.array(sorted(cells))
    every = [
        turns_of(grid.centres_of(arr[lawnmower._serpentine(arr, axis, rev, up)]))
        for axis, rev, up in itertools.product((0, 1), (False, True), (True, False))
    ]
    assert chosen == min(every)


def test_a_mission_on_the_polygon_plans_no_waypoint_where_nothing_is_searched() -> None:
    from schemas.messages import Plan
    from swarm.sim.mission import run

    sc = _scenario("timeout = 300.0\n" + POLY)
    grid = grid_of(sc)
    res = run(sc, keep_log=True)
    assert res.log is not None
    plans = [m for _, m in res.log if isinstance(m, Plan) and m.waypoints]
    assert {p.uav for p in plans} == {"uav1", "uav2"}
    for p in plans:
        for w in p.waypoints:
            assert grid.searchable[grid.cell_of(*w)], (p.uav, w)


def test_coverage_counts_a_cut_cell_by_its_searchable_part() -> None:
    from schemas.messages import Coverage
    from swarm.mission.outcome import Outcome
    from swarm.space.coverage import to_runs

    sc = _scenario()
    grid = grid_of(sc)
    out = Outcome(sc)
    ii, jj = np.nonzero(grid.searchable)
    every = list(zip(ii.tolist(), jj.tolist(), strict=True))
    out.take(Coverage(uav="uav1", t=1.0, runs=to_runs(every)))
    assert out.coverage() == pytest.approx(1.0)
    half = Outcome(sc)
    half.take(Coverage(uav="uav1", t=1.0, runs=to_runs([(7, 0)])))  # half of it is the mast
    assert half.coverage() == pytest.approx(0.5 / grid.searchable_cells())


def test_a_widened_wbe_round_ranks_only_searchable_cells() -> None:
    from schemas.messages import Alert, Plan
    from swarm.sim.mission import run

    # uav1 is alerted about a survivor standing in the hole, where nothing is searched: it
    # misses it, and its rounds widen around the LKP, but never onto a cell of the hole.
    text = (
        "timeout = 200.0\n"
        + POLY
        + """
[[survivors]]
id = "s1"
start = [20.0, 15.0]
bearing_deg = 0.0
speed = 0.0

[[observers]]
id = "obs1"
position = [20.0, 25.0]
alerts = [{ survivor = "s1", t = 1.0 }]
"""
    )
    sc = _scenario(text)
    grid = grid_of(sc)
    res = run(sc, keep_log=True)
    assert res.log is not None
    assert any(isinstance(m, Alert) for _, m in res.log)
    wbe = [m for _, m in res.log if isinstance(m, Plan) and m.mode == "wbe"]
    assert len(wbe) >= 2, "no widened WBE round"
    for p in wbe:
        for w in p.waypoints:
            assert grid.searchable[grid.cell_of(*w)], (p.uav, w)
    from swarm.evidence.verify.checker import check_log

    verdict = check_log(res.log, sc, tick_s=0.25)
    assert verdict.checked["alert"] >= 1 and verdict.ok, [v.line() for v in verdict.violations]
