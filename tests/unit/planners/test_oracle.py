"""Oracle references: exact intercepts, the lower bound, and the greedy assignment."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from swarm.planners.oracle import OracleResult, OracleUav, bound, intercept, oracle, where_met
from swarm.space.motion import Point, Track, plan_track, stationary

pytestmark = pytest.mark.unit

SEED = 20260611


def _gap(
    start: Point, t0: float, speed: float, path: Track, radius: float, ts: NDArray[np.float64]
) -> NDArray[np.float64]:
    """|path(t) - start| - radius - speed (t - t0): <= 0 where the UAV could be in range."""
    p = path.at_many(ts)
    return np.hypot(p[:, 0] - start[0], p[:, 1] - start[1]) - radius - speed * (ts - t0)


# --------------------------------------------------------------------------- intercept


@pytest.mark.parametrize("d", [10.0, 55.0, 100.0, 1234.5])
@pytest.mark.parametrize("t0", [0.0, 7.5])
def test_a_stationary_survivor_is_met_after_its_distance_less_the_radius(
    d: float, t0: float
) -> None:
    speed, radius = 8.0, 5.0
    path = stationary((d * 0.6, d * 0.8))  # at distance d from the origin
    t = intercept((0.0, 0.0), t0, speed, path, radius, 1e6)
    assert t == pytest.approx(t0 + (d - radius) / speed, rel=1e-12)


def test_a_survivor_already_in_range_is_met_at_once() -> None:
    assert intercept((0.0, 0.0), 3.0, 8.0, stationary((4.0, 0.0)), 5.0, 100.0) == 3.0
    # speed 0: in range or never
    assert intercept((0.0, 0.0), 3.0, 0.0, stationary((4.0, 0.0)), 5.0, 100.0) == 3.0
    assert intercept((0.0, 0.0), 3.0, 0.0, stationary((6.0, 0.0)), 5.0, 100.0) == math.inf


@pytest.mark.parametrize("v", [0.5, 3.0, 7.9])
def test_a_survivor_walking_straight_away_is_met_after_d_less_r_over_the_speed_gap(
    v: float,
) -> None:
    speed, radius, d = 8.0, 10.0, 200.0
    path = plan_track((d, 0.0), 0.0, [(d + 1e6, 0.0)], v)
    t = intercept((0.0, 0.0), 0.0, speed, path, radius, 1e7)
    assert t == pytest.approx((d - radius) / (speed - v), rel=1e-9)


def test_a_survivor_faster_than_the_uav_escapes_walking_away_but_not_walking_towards_it() -> None:
    speed, radius, d, v = 5.0, 10.0, 200.0, 12.0
    away = plan_track((d, 0.0), 0.0, [(d + 1e6, 0.0)], v)
    towards = plan_track((d, 0.0), 0.0, [(d - 1e6, 0.0)], v)
    assert intercept((0.0, 0.0), 0.0, speed, away, radius, 1e5) == math.inf
    t = intercept((0.0, 0.0), 0.0, speed, towards, radius, 1e5)
    assert t == pytest.approx((d - radius) / (speed + v), rel=1e-12)


def test_a_fast_survivor_passing_by_is_met_while_in_reach_though_it_escapes_later() -> None:
    """The reachable set is not monotone when the survivor is the faster: the first
    window counts, even if a later check would find it out of reach."""
    start, speed, radius = (0.0, 0.0), 1.0, 5.0
    path = plan_track((-100.0, 5.0), 0.0, [(1e5, 5.0)], 50.0)
    t = intercept(start, 0.0, speed, path, radius, 1e3)
    assert 1.5 < t < 2.0  # it passes x = 0 at t = 2
    assert _gap(start, 0.0, speed, path, radius, np.array([t]))[0] == pytest.approx(0.0, abs=1e-9)
    later = np.linspace(3.0, 1e3, 1000)
    assert np.all(_gap(start, 0.0, speed, path, radius, later) > 0)  # out of reach for good


def test_a_path_that_stops_is_met_after_it_stops_when_too_fast_before() -> None:
    # survivor at 10 m/s from (100, 0) to (200, 0) in 10 s, then still; the UAV does 5 m/s
    path = plan_track((100.0, 0.0), 0.0, [(200.0, 0.0)], 10.0)
    assert path.times == (0.0, 10.0)
    assert intercept((0.0, 0.0), 0.0, 5.0, path, 10.0, 1e3) == pytest.approx(38.0, rel=1e-12)
    # and one that stops, turns and goes on later, across three legs
    path = Track((0.0, 10.0, 20.0, 30.0), ((100.0, 0.0), (200.0, 0.0), (200.0, 0.0), (0.0, 0.0)))
    # still at 200 from 10 to 20 s (out of reach: 190 > 5 t), then coming back at 20 m/s:
    # 200 - 20 (t - 20) - 10 = 5 t  ->  t = 590 / 25
    assert intercept((0.0, 0.0), 0.0, 5.0, path, 10.0, 1e3) == pytest.approx(23.6, rel=1e-12)


def test_a_path_starting_later_waits_at_its_first_point_and_holds_at_its_last() -> None:
    path = plan_track((100.0, 0.0), 50.0, [(300.0, 0.0)], 1.0)  # still until t = 50
    assert intercept((0.0, 0.0), 0.0, 2.0, path, 0.0, 1e3) == pytest.approx(50.0)
    assert intercept((0.0, 0.0), 0.0, 4.0, path, 0.0, 1e3) == pytest.approx(25.0)
    # leaving after it has stopped at (300, 0): only the distance to its last point counts
    assert intercept((0.0, 0.0), 1e4, 3.0, path, 0.0, 2e4) == pytest.approx(1e4 + 100.0)


def test_t_max_cuts_the_search_and_an_infinite_t_max_is_allowed() -> None:
    path = stationary((100.0, 0.0))
    assert intercept((0.0, 0.0), 0.0, 10.0, path, 0.0, 9.999) == math.inf
    assert intercept((0.0, 0.0), 0.0, 10.0, path, 0.0, 10.0) == pytest.approx(10.0)
    assert intercept((0.0, 0.0), 0.0, 10.0, path, 0.0, math.inf) == pytest.approx(10.0)
    assert intercept((0.0, 0.0), 20.0, 10.0, path, 0.0, 10.0) == math.inf  # t_max < t0
    moving = plan_track((100.0, 0.0), 0.0, [(200.0, 0.0)], 10.0)
    assert intercept((0.0, 0.0), 0.0, 5.0, moving, 10.0, math.inf) == pytest.approx(38.0)


def test_bad_speed_or_radius_is_refused() -> None:
    with pytest.raises(ValueError):
        intercept((0.0, 0.0), 0.0, -1.0, stationary((1.0, 1.0)), 1.0, 10.0)
    with pytest.raises(ValueError):
        intercept((0.0, 0.0), 0.0, 1.0, stationary((1.0, 1.0)), -1.0, 10.0)


def _random_case(rng: np.random.Generator) -> tuple[Point, float, float, float, Track]:
    start = (float(rng.uniform(0, 500)), float(rng.uniform(0, 500)))
    t0 = float(rng.uniform(0, 30))
    speed = float(rng.uniform(0.5, 15.0))
    radius = float(rng.uniform(0.0, 40.0))
    v = float(rng.choice([rng.uniform(0.1, 0.9), rng.uniform(1.1, 4.0)]) * speed)  # slower/faster
    wps = [(float(x), float(y)) for x, y in rng.uniform(-200, 700, size=(rng.integers(1, 6), 2))]
    p0 = (float(rng.uniform(0, 500)), float(rng.uniform(0, 500)))
    path = plan_track(p0, float(rng.uniform(0, 60)), wps, v)
    return start, t0, speed, radius, path


def test_intercept_agrees_with_sampling_on_a_fine_grid_over_random_paths() -> None:
    """Exact vs. sampled: the intercept is in reach, on the boundary of reach (unless at
    t0), no sample before it is in reach, and when the UAV is the faster (reach only
    grows) the first sample in reach is at most one step after it."""
    print(f"seed={SEED}")
    rng = np.random.default_rng(SEED)
    step, met, faster_met = 0.01, 0, 0
    for case in range(200):
        start, t0, speed, radius, path = _random_case(rng)
        t_max = t0 + 150.0
        t = intercept(start, t0, speed, path, radius, t_max)
        ts = np.arange(t0, t_max + step / 2, step)
        gap = _gap(start, t0, speed, path, radius, ts)
        scale = 1e-9 * (1.0 + float(np.abs(gap).max()))
        ctx = (case, start, t0, speed, radius, path, t)
        if math.isinf(t):
            assert np.all(gap > -scale), ctx
            continue
        met += 1
        assert t0 <= t <= t_max, ctx
        here = _gap(start, t0, speed, path, radius, np.array([t]))[0]
        assert here <= 1e-7, ctx
        if t > t0:
            assert here == pytest.approx(0.0, abs=1e-6), ctx
        assert np.all(gap[ts < t - 1e-9] > -scale), ctx  # never later than a sampled hit
        if path.max_speed < speed:
            hit = ts[np.flatnonzero(gap <= 0.0)[0]]
            assert t <= hit + 1e-9 and hit - step <= t, ctx  # within one step before
        else:
            faster_met += 1
    assert met > 50 and faster_met > 5  # the cases do exercise both kinds


# --------------------------------------------------------------------------- where_met


def test_where_met_is_on_the_line_towards_the_survivor_at_the_distance_flown() -> None:
    path = stationary((300.0, 400.0))  # 500 m away
    assert where_met((0.0, 0.0), 0.0, 10.0, path, 20.0) == pytest.approx((120.0, 160.0))
    assert where_met((0.0, 0.0), 0.0, 10.0, path, 80.0) == (300.0, 400.0)  # not beyond it
    assert where_met((0.0, 0.0), 5.0, 10.0, path, 5.0) == (0.0, 0.0)
    assert where_met((1.0, 2.0), 0.0, 10.0, stationary((1.0, 2.0)), 9.0) == (1.0, 2.0)


def test_where_met_at_the_intercept_is_within_the_radius_of_the_survivor() -> None:
    print(f"seed={SEED}")
    rng = np.random.default_rng(SEED + 1)
    for _ in range(100):
        start, t0, speed, radius, path = _random_case(rng)
        t = intercept(start, t0, speed, path, radius, t0 + 300.0)
        if math.isinf(t):
            continue
        p, s = where_met(start, t0, speed, path, t), path.at(t)
        assert math.dist(p, s) <= radius + 1e-6
        assert math.dist(p, start) <= speed * (t - t0) + 1e-6


# --------------------------------------------------------------------------- bound


def test_bound_is_the_soonest_intercept_over_the_homes_from_time_zero() -> None:
    print(f"seed={SEED}")
    rng = np.random.default_rng(SEED + 2)
    homes = [((0.0, 0.0), 10.0, 20.0), ((600.0, 0.0), 6.0, 40.0), ((300.0, 600.0), 14.0, 5.0)]
    paths = {f"s{k}": _random_case(rng)[4] for k in range(12)}
    paths["far"] = stationary((1e6, 1e6))
    b = bound(homes, paths, 500.0)
    assert list(b) == list(paths)
    for sid, path in paths.items():
        each = [intercept(h, 0.0, v, path, r, 500.0) for h, v, r in homes]
        assert b[sid] == min(each), sid
    assert b["far"] == math.inf
    assert bound(homes, {}, 10.0) == {}
    assert bound([], {"a": stationary((0.0, 0.0))}, 10.0) == {"a": math.inf}


def test_bound_takes_the_uav_that_gets_there_first_not_the_nearest() -> None:
    path = stationary((100.0, 0.0))
    homes = [((50.0, 0.0), 1.0, 0.0), ((-200.0, 0.0), 30.0, 0.0)]  # 50 s vs 10 s
    assert bound(homes, {"a": path}, 1e3) == {"a": pytest.approx(10.0)}


# --------------------------------------------------------------------------- oracle


def test_one_uav_finds_one_survivor_at_the_bound_and_flies_there_and_back() -> None:
    path = plan_track((400.0, 300.0), 0.0, [(900.0, 300.0)], 2.0)
    uav = OracleUav(home=(0.0, 0.0), speed=10.0, radius=25.0, endurance=1e4)
    res = oracle([uav], {"a": path}, 1e3)
    b = bound([(uav.home, uav.speed, uav.radius)], {"a": path}, 1e3)
    assert res.found == {"a": b["a"]}
    p = where_met(uav.home, 0.0, uav.speed, path, b["a"])
    assert res.distance == [pytest.approx(2.0 * math.hypot(*p))]
    assert res.distance[0] == pytest.approx(2.0 * uav.speed * b["a"])  # straight out, back


def test_two_uavs_each_take_the_survivor_near_their_home() -> None:
    uavs = [
        OracleUav(home=(0.0, 0.0), speed=10.0, radius=10.0, endurance=1e4),
        OracleUav(home=(1000.0, 0.0), speed=10.0, radius=10.0, endurance=1e4),
    ]
    # listed so that id order and nearness disagree: "a" is near UAV 1
    paths = {"a": stationary((900.0, 0.0)), "b": stationary((0.0, 150.0))}
    res = oracle(uavs, paths, 1e3)
    assert res.found == {"a": pytest.approx(9.0), "b": pytest.approx(14.0)}
    assert res.distance == [pytest.approx(280.0), pytest.approx(180.0)]


def test_one_uav_chains_survivors_from_where_it_met_the_last() -> None:
    uav = OracleUav(home=(0.0, 0.0), speed=10.0, radius=10.0, endurance=1e4)
    paths = {"near": stationary((100.0, 0.0)), "far": stationary((300.0, 0.0))}
    res = oracle([uav], paths, 1e3)
    assert list(res.found) == ["near", "far"]  # the soonest first
    assert res.found["near"] == pytest.approx(9.0)  # met at (90, 0)
    assert res.found["far"] == pytest.approx(29.0)  # 200 m more, met at (290, 0)
    assert res.distance == [pytest.approx(290.0 + 290.0)]


def test_endurance_and_reserve_leave_out_a_survivor_too_far_to_reach_and_return() -> None:
    path = {"a": stationary((1000.0, 0.0))}  # met at 99 s, 990 m out: home by 198 s

    def run(endurance: float, reserve: float = 0.0) -> OracleResult:
        return oracle([OracleUav((0.0, 0.0), 10.0, 10.0, endurance)], path, 1e3, reserve)

    assert run(198.0).found == {"a": pytest.approx(99.0)}
    assert run(198.0).distance == [pytest.approx(1980.0)]
    assert run(197.0).found == {} and run(197.0).distance == [0.0]
    assert run(220.0, reserve=0.05).found  # 209 s usable
    assert run(220.0, reserve=0.15).found == {}  # 187 s usable
    # reachable in time but unable to return: still not found (t_max is no help)
    assert oracle([OracleUav((0.0, 0.0), 10.0, 10.0, 150.0)], path, 1e4).found == {}


def test_a_far_uav_takes_what_the_near_one_cannot_return_from() -> None:
    """The rule is per pair: the UAV that could meet it sooner but not return is passed over."""
    path = {"a": stationary((1000.0, 0.0))}
    uavs = [
        OracleUav((0.0, 0.0), 20.0, 10.0, 60.0),  # met at 49.5 s, home at 99 s: too late
        OracleUav((-500.0, 0.0), 10.0, 10.0, 1e4),  # met at 149 s
    ]
    res = oracle(uavs, path, 1e3)
    assert res.found == {"a": pytest.approx(149.0)}
    assert res.distance == [0.0, pytest.approx(2980.0)]


def test_t_max_bounds_the_oracle() -> None:
    uav = OracleUav((0.0, 0.0), 10.0, 10.0, 1e4)
    paths = {"a": stationary((100.0, 0.0)), "b": stationary((500.0, 0.0))}
    res = oracle([uav], paths, 30.0)
    assert res.found == {"a": pytest.approx(9.0)}  # b would be met at 49 s
    assert res.distance == [pytest.approx(180.0)]


def test_ties_go_to_the_lower_uav_index_then_the_lower_survivor_id() -> None:
    paths = {"b": stationary((0.0, 100.0)), "a": stationary((0.0, -100.0))}
    uavs = [OracleUav((0.0, 0.0), 10.0, 0.0, 1e4), OracleUav((0.0, 0.0), 10.0, 0.0, 1e4)]
    res = oracle(uavs, paths, 1e3)
    # both pairs of UAV 0 tie at 10 s: it takes "a"; UAV 1 then takes "b" at 10 s
    assert list(res.found) == ["a", "b"]
    assert res.found == {"a": pytest.approx(10.0), "b": pytest.approx(10.0)}
    assert res.distance == [pytest.approx(200.0), pytest.approx(200.0)]
    # (UAV 0, "b") and (UAV 1, "a") tie at 10 s: the lower UAV index goes first
    paths = {"a": stationary((1000.0, 100.0)), "b": stationary((0.0, 100.0))}
    uavs = [OracleUav((0.0, 0.0), 10.0, 0.0, 1e4), OracleUav((1000.0, 0.0), 10.0, 0.0, 1e4)]
    assert list(oracle(uavs, paths, 1e3).found) == ["b", "a"]


def test_the_oracle_never_beats_the_bound_and_its_distances_add_up() -> None:
    print(f"seed={SEED}")
    rng = np.random.default_rng(SEED + 3)
    for _ in range(20):
        uavs = [
            OracleUav(
                home=(float(rng.uniform(0, 500)), float(rng.uniform(0, 500))),
                speed=float(rng.uniform(5, 15)),
                radius=float(rng.uniform(5, 40)),
                endurance=float(rng.uniform(100, 600)),
            )
            for _ in range(int(rng.integers(1, 6)))
        ]
        paths = {f"s{k:02d}": _random_case(rng)[4] for k in range(int(rng.integers(1, 12)))}
        res = oracle(uavs, paths, 400.0, reserve=0.1)
        b = bound([(u.home, u.speed, u.radius) for u in uavs], paths, 400.0)
        assert set(res.found) <= set(paths)
        for sid, t in res.found.items():
            assert b[sid] <= t <= 400.0
        for u, d in zip(uavs, res.distance, strict=True):
            assert 0.0 <= d <= u.speed * u.endurance * 0.9 + 1e-6  # within the usable time


def test_the_oracle_with_nothing_to_do_and_bad_arguments() -> None:
    uav = OracleUav((0.0, 0.0), 10.0, 10.0, 100.0)
    assert oracle([uav], {}, 100.0) == oracle([uav], {}, 100.0)
    assert oracle([uav], {}, 100.0).distance == [0.0]
    assert oracle([], {"a": stationary((1.0, 1.0))}, 100.0).found == {}
    with pytest.raises(ValueError):
        oracle([uav], {}, 100.0, reserve=1.0)
    with pytest.raises(ValueError):
        OracleUav((0.0, 0.0), 0.0, 10.0, 100.0)
    with pytest.raises(ValueError):
        OracleUav((0.0, 0.0), 10.0, 10.0, -1.0)
