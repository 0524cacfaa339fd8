"""Routes around no-fly zones, and missions whose flights never enter one."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from schemas.messages import Plan
from swarm.mission.scenario import parse
from swarm.planners.routing import MARGIN_M, Obstacles, obstacles_of
from swarm.sim.mission import run
from swarm.space.motion import track_of

pytestmark = pytest.mark.unit

SQUARE = ((40.0, 40.0), (60.0, 40.0), (60.0, 60.0), (40.0, 60.0))


def _legs_clear(obs: Obstacles, pts: list[tuple[float, float]], zone: shapely.Polygon) -> None:
    for a, b in zip(pts, pts[1:], strict=False):
        assert shapely.LineString([a, b]).distance(zone) >= MARGIN_M / 2 - 1e-6, (a, b)


def test_a_leg_through_a_zone_goes_around_its_nearer_side() -> None:
    obs = Obstacles((SQUARE,))
    a, b = (10.0, 45.0), (90.0, 45.0)
    corners = obs.route(a, b)
    assert len(corners) == 2 and all(y < 40.0 for _, y in corners)  # under it: shorter
    _legs_clear(obs, [a, *corners, b], shapely.Polygon(SQUARE))
    assert math.dist(a, b) < obs.length(a, b) < math.dist(a, b) + 2 * (5.0 + MARGIN_M)


def test_a_clear_leg_is_left_straight_and_no_zones_is_none() -> None:
    obs = Obstacles((SQUARE,))
    assert obs.route((0.0, 0.0), (100.0, 0.0)) == []
    assert obstacles_of([]) is None


def test_a_waypoint_inside_a_zone_is_moved_out() -> None:
    obs = Obstacles((SQUARE,))
    pts = obs.routed((10.0, 10.0), [(45.0, 50.0), (90.0, 90.0)])
    zone = shapely.Polygon(SQUARE)
    assert all(not zone.buffer(MARGIN_M / 2 - 1e-6).contains(shapely.Point(p)) for p in pts)
    _legs_clear(obs, [(10.0, 10.0), *pts], zone)


# A 120 x 60 m area with a no-fly strip across its middle, the homes on either side.
STRIP = """
timeout = 300.0
stop_early = false
[environment]
width = 120.0
height = 60.0
cell = 10.0
no_fly = [{ name = "lines", outer = [[55, 0], [65, 0], [65, 50], [55, 50]] }]

[[uavs]]
id = "uav1"
home = [5.0, 55.0]
speed = 3.0
footprint_m = 10.0

[[uavs]]
id = "uav2"
home = [115.0, 55.0]
speed = 3.0
footprint_m = 10.0
"""


def test_no_flight_of_a_mission_enters_the_no_fly_zone() -> None:
    sc = parse(STRIP, "strip")
    zone = shapely.Polygon(sc.environment.no_fly[0].outer)
    res = run(sc, keep_log=True, kills={"uav2": 30.0})  # uav1 takes over across the strip
    assert res.log is not None
    plans = [m for _, m in res.log if isinstance(m, Plan) and m.waypoints]
    assert any(p.uav == "uav1" and p.t >= 30.0 for p in plans), "no takeover plan"
    for p in plans:
        pts = [p.start, *p.waypoints]
        for a, b in zip(pts, pts[1:], strict=False):
            assert shapely.LineString([a, b]).distance(zone) >= MARGIN_M / 2 - 1e-6, (p.uav, a, b)
        track = track_of(p)
        ts = np.linspace(p.t_start, track.t_end, 200)
        xy = track.at_many(ts)
        assert not shapely.contains_xy(zone, xy[:, 0], xy[:, 1]).any()


def test_verify_judges_the_airspace_of_that_mission() -> None:
    from swarm.evidence.verify.checker import check_log

    sc = parse(STRIP, "strip")
    res = run(sc, keep_log=True, kills={"uav2": 30.0})
    assert res.log is not None
    verdict = check_log(res.log, sc, tick_s=0.25)
    assert verdict.checked["airspace"] > 50
    assert not [v for v in verdict.violations if v.promise == "airspace"], verdict.violations
