"""A survivor's motion: a straight line, or a seeded heading random walk; and its bounds."""

from __future__ import annotations

import math
from itertools import pairwise
from pathlib import Path

import msgspec
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from schemas.messages import Detection, SurvivorState
from schemas.scenario import MonteCarlo, Scenario, SurvivorSpec
from swarm.mission.scenario import parse
from swarm.sim import events, mission
from swarm.space.motion import Track, bounded_linear_track
from swarm.tools import search
from swarm.world import survivor as sm

ROOT = Path(__file__).resolve().parents[3]


def spec(**kw: object) -> SurvivorSpec:
    base: dict[str, object] = {"id": "s1", "start": (50.0, 50.0), "bearing_deg": 30.0}
    base["speed"] = 1.0
    base.update(kw)
    return msgspec.convert(base, SurvivorSpec)


def on_edge(p: tuple[float, float], w: float, h: float) -> bool:
    return min(abs(p[0]), abs(p[0] - w), abs(p[1]), abs(p[1] - h)) <= 1e-9 * max(w, h, 1.0)


# --------------------------------------------------------------------------- straight


@settings(derandomize=True, max_examples=300, deadline=None)
@given(
    st.floats(1.0, 1000.0),
    st.floats(1.0, 1000.0),
    st.floats(0.0, 1.0),
    st.floats(0.0, 1.0),
    st.floats(0.0, 360.0, exclude_max=True),
    st.one_of(st.just(0.0), st.floats(1e-3, 5.0)),
    st.floats(0.1, 60.0),
    st.integers(0, 2**63 - 1),
    st.one_of(st.just(math.inf), st.floats(0.0, 5000.0)),
)
def test_no_turn_is_the_straight_line_bit_for_bit(w, h, fx, fy, bearing, speed, every, seed, hz):
    """turn_deg = 0 is today's path exactly, whatever the seed, horizon and turn_every."""
    s = spec(start=(fx * w, fy * h), bearing_deg=bearing, speed=speed, turn_every=every)
    old = bounded_linear_track(s.start, sm.velocity(bearing, speed), 0.0, w, h)
    assert sm.track(s, w, h, seed=seed, horizon=hz) == old
    assert sm.track(s, w, h) == old


def test_scenario_tracks_are_the_straight_lines_of_a_file_without_turns() -> None:
    sc = parse((ROOT / "launch/paper_5uav.toml").read_bytes(), "paper_5uav")
    env = sc.environment
    want = {
        v.id: bounded_linear_track(
            v.start, sm.velocity(v.bearing_deg, v.speed), 0.0, env.width, env.height
        )
        for v in sc.survivors
    }
    assert sm.tracks(sc) == want


# --------------------------------------------------------------------------- the random walk


def test_the_walk_is_seeded_by_scenario_seed_and_survivor_id() -> None:
    s = spec(turn_deg=30.0)
    a = sm.track(s, 100.0, 100.0, seed=7, horizon=600.0)
    assert a == sm.track(s, 100.0, 100.0, seed=7, horizon=600.0)
    assert len(a.times) > 3
    assert a != sm.track(s, 100.0, 100.0, seed=8, horizon=600.0)
    assert a != sm.track(msgspec.structs.replace(s, id="s2"), 100.0, 100.0, seed=7, horizon=600.0)


def test_every_process_builds_the_same_walk() -> None:
    """The survivor agent, both engines and a Monte-Carlo trial all call `tracks`."""
    base = parse((ROOT / "launch/montecarlo_600m_turning.toml").read_bytes(), "turning")
    sc = search.draw(base, 3, 1, "wbe")
    v = sc.survivors[0]
    assert v.turn_deg == 30.0
    got = sm.tracks(sc)[v.id]
    assert got == sm.track(v, 600.0, 600.0, seed=sc.seed, horizon=sc.timeout)
    # a fresh generator for every build: nothing carries over from one to the next
    assert sm.tracks(sc)[v.id] == got
    assert len(got.times) > 2


@settings(derandomize=True, max_examples=300, deadline=None)
@given(
    st.floats(5.0, 500.0),
    st.floats(5.0, 500.0),
    st.floats(0.0, 1.0),
    st.floats(0.0, 1.0),
    st.floats(0.0, 360.0, exclude_max=True),
    st.floats(0.05, 5.0),
    st.floats(0.5, 180.0),
    st.floats(0.5, 30.0),
    st.floats(0.0, 900.0),
    st.floats(-50.0, 50.0),
    st.integers(0, 2**31),
)
def test_the_walk_stays_inside_turns_on_time_and_keeps_its_speed(
    w, h, fx, fy, bearing, speed, turn, every, horizon, t0, seed
):
    s = spec(
        start=(fx * w, fy * h), bearing_deg=bearing, speed=speed, turn_deg=turn, turn_every=every
    )
    tr = sm.track(s, w, h, t0, seed=seed, horizon=t0 + horizon)
    ts, ps = tr.times, tr.points
    assert ts[0] == t0 and ps[0] == s.start
    assert all(b > a for a, b in pairwise(ts))
    for x, y in ps:
        assert 0.0 <= x <= w and 0.0 <= y <= h
    # Turns every `turn_every` s, on the clock (no drift from adding up leg lengths)...
    for k, t in enumerate(ts[1:-1], start=1):
        assert t == t0 + k * every
        assert t < t0 + horizon
    # ...and every leg, the last one too, at the survivor's speed.
    for (ta, pa), (tb, pb) in pairwise(zip(ts, ps, strict=True)):
        assert math.dist(pa, pb) / (tb - ta) == pytest.approx(speed, rel=1e-6)
    # The last leg ends at the edge (or it started there heading out): stopped for good.
    assert on_edge(ps[-1], w, h)
    last_turn = ts[-2] if len(ts) > 1 else t0
    if last_turn + every < t0 + horizon:  # more turns were due: the edge came first
        assert ts[-1] - last_turn <= every
    assert tr.velocity(ts[-1] + 1.0) == (0.0, 0.0)
    assert tr.at(ts[-1] + 1e6) == ps[-1]


def test_turns_are_normal_with_std_turn_deg() -> None:
    """In an area too big to reach the edge, 2,000 turns have mean 0 and std turn_deg."""
    s = spec(start=(5e5, 5e5), turn_deg=30.0, turn_every=1.0)
    tr = sm.track(s, 1e6, 1e6, seed=1, horizon=2000.0)
    assert len(tr.times) == 2001  # the start, 1,999 turns (t = 1 .. 1999), then on to the edge
    ts, ps = tr.arrays
    head = np.degrees(np.arctan2(*np.diff(ps, axis=0).T[::-1]))
    turn = (np.diff(head) + 180.0) % 360.0 - 180.0
    assert abs(turn.mean()) < 2.0
    assert turn.std() == pytest.approx(30.0, rel=0.06)
    assert ts[0] == 0.0 and ts[1] == 1.0 and ts[1999] == 1999.0


def test_a_later_horizon_only_adds_turns() -> None:
    s = spec(start=(5e3, 5e3), turn_deg=20.0, turn_every=10.0)
    short = sm.track(s, 1e4, 1e4, seed=3, horizon=100.0)
    long = sm.track(s, 1e4, 1e4, seed=3, horizon=500.0)
    n = sum(t < 100.0 for t in short.times)
    assert n == 10
    assert short.times[:n] == long.times[:n] and short.points[:n] == long.points[:n]
    assert short.at(100.0) == long.at(100.0)
    # after its horizon the short one walks straight on to the edge
    assert len(short.times) == n + 1 and on_edge(short.points[-1], 1e4, 1e4)


def test_a_walk_stops_for_good_at_the_edge() -> None:
    s = spec(start=(5.0, 5.0), bearing_deg=225.0, speed=2.0, turn_deg=10.0, turn_every=1.0)
    tr = sm.track(s, 100.0, 100.0, seed=0, horizon=600.0)
    assert tr.t_end < 10.0 and on_edge(tr.points[-1], 100.0, 100.0)
    assert sm.state_at("s1", tr, 300.0).velocity == (0.0, 0.0)
    # starting on the edge heading out, it never moves (as a straight survivor)
    out = spec(start=(0.0, 5.0), bearing_deg=270.0, turn_deg=10.0)
    assert sm.track(out, 100.0, 100.0, horizon=600.0) == Track((0.0,), ((0.0, 5.0),))


def test_a_turning_track_needs_a_finite_horizon() -> None:
    with pytest.raises(ValueError, match="horizon"):
        sm.track(spec(turn_deg=5.0), 100.0, 100.0)
    assert sm.track(spec(turn_deg=5.0, speed=0.0), 100.0, 100.0) == Track((0.0,), ((50.0, 50.0),))


def test_dead_reckoning_from_each_change_is_the_walk_until_the_next() -> None:
    """What a UAV or observer makes of the state published at each velocity change is the
    truth until the next change: detection from dead reckoning stays exact."""
    tr = sm.track(spec(turn_deg=40.0, turn_every=3.0), 100.0, 100.0, seed=9, horizon=300.0)
    assert len(tr.times) > 5
    for ta, tb in pairwise(tr.times):
        assert sm.changed_between(tr, math.nextafter(ta, -math.inf), ta)
        assert not sm.changed_between(tr, ta, math.nextafter(tb, -math.inf))
        guess = sm.track_from_state(sm.state_at("s1", tr, ta), 100.0, 100.0)
        for t in np.linspace(ta, tb, 7):
            assert guess.at(float(t)) == pytest.approx(tr.at(float(t)), abs=1e-9)


# --------------------------------------------------------------------------- in both engines

# Two lawnmower UAVs and two survivors turning every few seconds. A lawnmower can miss a
# moving survivor (it may cross a lane the UAV has just flown): seed 9 is one in which both
# are found, each after many turns.
TURNING = """\
mission = "turning"
strategy = "lawnmower"
timeout = 600.0
seed = 9

[environment]
width = 100.0
height = 100.0

[[uavs]]
id = "uav1"
home = [0.0, 0.0]
speed = 5.0
footprint_m = 8.0

[[uavs]]
id = "uav2"
home = [100.0, 100.0]
speed = 5.0
footprint_m = 8.0

[[survivors]]
id = "s1"
start = [60.0, 40.0]
bearing_deg = 300.0
speed = 0.8
turn_deg = 45.0
turn_every = 4.0

[[survivors]]
id = "s2"
start = [30.0, 70.0]
bearing_deg = 100.0
speed = 0.5
turn_deg = 90.0
turn_every = 7.0
"""


def _turns_before(truth: Track, t: float) -> list[float]:
    return [b for b in truth.times[1:] if b <= t]


def test_the_event_engine_finds_a_turning_survivor_where_it_truly_is() -> None:
    sc = parse(TURNING, "turning")
    trial = events.run(sc, stop_when_found=False)
    truth = sm.tracks(sc)
    assert set(trial.found) == {"s1", "s2"}
    for sid, det in trial.found.items():
        assert len(_turns_before(truth[sid], det.t_seen)) >= 3, sid
        assert det.position == pytest.approx(truth[sid].at(det.t_seen), abs=1e-9)
        assert det.distance <= 4.0 * math.sqrt(2) + 1e-9
    for u in trial.uavs.values():  # each UAV's last state of each survivor is the truth
        for sid, guess in u.survivors.items():
            assert guess.at(trial.t_end) == pytest.approx(truth[sid].at(trial.t_end), abs=1e-9)


def test_the_tick_engine_publishes_every_turn_within_a_tick() -> None:
    sc = parse(TURNING, "turning")
    dt = 0.25
    res = mission.run(sc, dt=dt, keep_log=True)
    truth = sm.tracks(sc)
    assert res.log is not None
    states: dict[str, list[SurvivorState]] = {}
    for _, m in res.log:
        if isinstance(m, SurvivorState):
            states.setdefault(m.survivor, []).append(m)
    assert set(res.found) == {"s1", "s2"}
    jumps = events.run(sc, stop_when_found=False)  # the same finds as the event engine's
    for sid, det in res.found.items():
        assert (det.uav, det.t_seen) == (
            jumps.found[sid].uav,
            pytest.approx(jumps.found[sid].t_seen, abs=1.0),
        )
    for sid, path in truth.items():
        turns = _turns_before(path, res.t_end - dt)
        assert len(turns) >= 3
        for b in turns:
            # the first state published after the turn, within the tick, has the new velocity
            st = next(s for s in states[sid] if s.t >= b)
            assert st.t - b <= dt + 1e-9
            assert st.velocity == pytest.approx(path.velocity(b), abs=1e-12)
            assert st.position == pytest.approx(path.at(st.t), abs=1e-9)
    # a tick's delivery delay: the find is where the UAV believed the survivor to be, off
    # the truth by at most two ticks of the survivor's movement since its last turn
    for sid, det in res.found.items():
        assert isinstance(det, Detection)
        assert math.dist(det.position, truth[sid].at(det.t_seen)) <= 2 * 2 * dt * 0.8 + 1e-9


# --------------------------------------------------------------------------- model_of


def scenario(**kw: object) -> Scenario:
    sc = parse(TURNING, "turning")
    return msgspec.structs.replace(sc, **kw)


def test_model_of_straight_survivors() -> None:
    sc = scenario(survivors=[spec(speed=0.5), spec(id="s2", speed=1.2)])
    assert sm.model_of(sc) == sm.SurvivorModel(speed_max=1.2, turn_deg=0.0, turn_every=10.0)
    assert sm.model_of(scenario(survivors=[])) == sm.SurvivorModel(0.0, 0.0, 10.0)


def test_model_of_turning_survivors_takes_the_widest_turn_and_the_shortest_leg() -> None:
    sc = scenario(
        survivors=[
            spec(speed=0.5, turn_deg=20.0, turn_every=5.0),
            spec(id="s2", speed=0.3, turn_deg=40.0, turn_every=15.0),
            spec(id="s3", speed=0.1, turn_every=1.0),  # does not turn: its leg does not count
        ]
    )
    assert sm.model_of(sc) == sm.SurvivorModel(speed_max=0.5, turn_deg=40.0, turn_every=5.0)


def test_model_of_a_monte_carlo_scenario_covers_every_draw() -> None:
    mc = MonteCarlo(survivor_speeds=[0.6, 2.0], survivor_turn_deg=50.0, survivor_turn_every=3.0)
    sc = scenario(survivors=[spec(speed=0.4)], montecarlo=mc)
    assert sm.model_of(sc) == sm.SurvivorModel(speed_max=2.0, turn_deg=50.0, turn_every=3.0)
    only_every = MonteCarlo(survivor_turn_every=3.0)  # each survivor keeps its own std
    got = sm.model_of(scenario(montecarlo=only_every))
    assert (got.turn_deg, got.turn_every) == (90.0, 3.0)  # TURNING's own s2, every 3 s
    assert sm.model_of(scenario(survivors=[], montecarlo=MonteCarlo())).speed_max == 2.0


@pytest.mark.parametrize("name", ["montecarlo_600m", "montecarlo_600m_turning"])
def test_a_trial_learns_nothing_of_its_draw_from_the_model(name: str) -> None:
    base = parse((ROOT / "launch" / f"{name}.toml").read_bytes(), name)
    want = sm.model_of(base)
    assert want.speed_max == 2.0
    speeds = set()
    for k in range(20):
        sc = search.draw(base, 11, k, "wbe")
        speeds.add(sc.survivors[0].speed)
        assert sm.model_of(sc) == want
    assert speeds == {0.6, 2.0}


def test_a_survivor_says_its_state_on_each_region_line_it_crosses() -> None:
    from swarm.space.motion import Track
    from swarm.world.survivor import region_crossings

    path = Track((0.0, 100.0), ((150.0, 50.0), (350.0, 250.0)))  # 2 m/s east, 2 m/s north
    # x = 200 at t = 25, y = 100 at t = 25 too, x = 300 and y = 200 at t = 75.
    assert region_crossings(path, 100.0) == [25.0, 25.0, 75.0, 75.0]
    back = Track((0.0, 10.0), ((100.0, 5.0), (80.0, 5.0)))  # west from a line: at once
    assert region_crossings(back, 100.0) == [0.0]
    assert region_crossings(path, float("inf")) == []
