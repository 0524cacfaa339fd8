"""The sans-IO UAV peer: membership, coverage gossip and rejoin, on the in-memory bus.

The tick engine runs the same `UavPeer` the UAV process runs, on a virtual wall
clock, so freezes, cuts and respawns are exact and repeatable here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from schemas.messages import (
    Coverage,
    Event,
    Heartbeat,
    Leave,
    MembershipChange,
    MissionState,
    Plan,
    Pose,
)
from schemas.scenario import Fault
from swarm.evidence.verify import check_log
from swarm.mission.scenario import parse
from swarm.sim.mission import run
from swarm.sim.result import SimResult
from swarm.space.coverage import from_runs, swept_cells
from swarm.space.grid import Grid
from swarm.space.motion import track_of
from swarm.team.peer import PeerTiming, UavPeer, provisional
from swarm.uav import Starts, UavConfig

TEAM = ("uav1", "uav2", "uav3")


def scenario(respawn: bool = False) -> str:
    """Three UAVs sweeping 20 m x 20 m with nobody to find: the sweep ends the mission."""
    uavs = "".join(
        f"""
[[uavs]]
id = "{u}"
home = [{x}, {y}]
speed = 1.5
after_find = "resume"
respawn = {"true" if respawn and u == "uav1" else "false"}
"""
        for u, (x, y) in zip(TEAM, [(0.0, 0.0), (0.0, 19.0), (19.0, 19.0)], strict=True)
    )
    return f"""
time_scale = 10.0
timeout = 600.0
heartbeat_timeout = 1.0
[environment]
width = 20.0
height = 20.0
cell = 1.0
{uavs}"""


def sim(*faults: Fault, respawn: bool = False) -> SimResult:
    sc = parse(scenario(respawn).encode(), "peer_test")
    return run(sc, faults=list(faults), keep_log=True)


def membership(res: SimResult, agent: str) -> list[MembershipChange]:
    """An agent's membership changes, in order."""
    return [c for c in res.changes if c.uav == agent]


def covered(res: SimResult) -> float:
    return res.coverage()


def final_members(res: SimResult) -> dict[str, tuple[str, ...]]:
    return {u: tuple(s.partition.members) for u, s in res.uavs.items()}


def test_no_fault_no_membership_change() -> None:
    res = sim()
    assert res.end_reason == "coverage_complete"
    assert covered(res) == 1.0
    assert not res.changes


def test_a_frozen_uav_is_lost_then_back_and_does_not_judge_its_peers() -> None:
    # Frozen at t = 10 (wall 1.0) for 3 wall s; lease and membership timeout are 1 wall s.
    res = sim(Fault(kind="freeze", agent="uav2", t=10.0, duration=3.0))
    for peer in ("uav1", "uav3"):
        changes = membership(res, peer)
        lost = [c.t for c in changes if c.lost == ["uav2"]]
        back = [c.t for c in changes if c.back == ["uav2"]]
        print(f"{peer}: lost uav2 at {lost}, back at {back}")
        # Lost within timeout + a tick of the freeze; back within a tick or two of the resume.
        assert len(lost) == 1 and 10.0 + 5.0 <= lost[0] <= 10.0 + 10.0 + 0.5
        assert len(back) == 1 and 40.0 <= back[0] <= 40.0 + 1.0
    # On resume uav2 sees a wall gap: it was asleep, so it loses nobody.
    assert not [c for c in membership(res, "uav2") if c.lost]
    assert set(final_members(res).values()) == {TEAM}
    assert covered(res) == 1.0


def test_a_cut_uav_searches_alone_then_the_team_converges() -> None:
    res = sim(Fault(kind="cut", agent="uav3", t=10.0, duration=3.0))
    alone = [c for c in membership(res, "uav3") if c.members == ["uav3"]]
    assert alone, membership(res, "uav3")
    for peer in ("uav1", "uav2"):
        assert any(c.lost == ["uav3"] for c in membership(res, peer))
        assert any(c.back == ["uav3"] for c in membership(res, peer))
    repart = [e for e in res.events if e.agent == "uav3" and e.kind == "repartition"]
    assert any(e.detail.startswith("3->1") for e in repart)
    assert set(final_members(res).values()) == {TEAM}
    assert covered(res) == 1.0


def test_a_respawned_uav_rejoins_with_its_peers_state() -> None:
    res = sim(Fault(kind="kill", agent="uav1", t=10.0), respawn=True)
    rejoin = [e for e in res.events if e.agent == "uav1" and e.kind == "rejoin"]
    assert len(rejoin) == 1 and rejoin[0].detail.startswith("state from 2 peers"), rejoin
    t_rejoin = rejoin[0].t
    # Its first plan after the rejoin flies no cell that the team knew covered by then
    # (a message takes one 0.25 s tick to arrive).
    assert res.log is not None
    before = set()
    for t, m in res.log:
        if isinstance(m, Coverage) and t < t_rejoin - 0.25:
            before |= from_runs(m.runs)
    plan = next(m for t, m in res.log if isinstance(m, Plan) and m.uav == "uav1" and t >= t_rejoin)
    cfg = res.uavs["uav1"].cfg
    flown = {cfg.grid.cell_of(*w) for w in plan.waypoints}
    assert flown and not flown & before
    assert set(final_members(res).values()) == {TEAM}
    assert covered(res) == 1.0


def peer(wall0: float = 0.0, timing: PeerTiming | None = None, uid: str = "uav1") -> UavPeer:
    sc = parse(scenario().encode(), "peer_test")
    cfg = UavConfig.from_scenario(sc, uid)
    return UavPeer(cfg, frozenset(TEAM), timing or PeerTiming(), 0.0, wall0)


def test_a_late_joiner_waits_for_a_peers_state_then_gives_up() -> None:
    p = peer(wall0=10.0)
    assert p.join(10.0, 100.0, TEAM, []) is None and not p.joined
    assert p.join(14.9, 149.0, TEAM, []) is None
    out = p.join(15.1, 151.0, TEAM, [])
    assert out is not None and p.joined
    rejoin = [m for m in out if isinstance(m, Event) and m.kind == "rejoin"]
    assert rejoin and rejoin[0].detail.startswith("state from 0 peers")


def test_a_late_joiner_takes_a_peers_state_at_once() -> None:
    other = peer(uid="uav2")
    assert other.join(0.0, 0.0, TEAM, []) is not None
    other.tick(1.0, 10.0)
    state = other.mission_state()
    assert isinstance(state, MissionState) and state.covered
    p = peer(wall0=10.0)
    out = p.join(10.0, 100.0, TEAM, [state])
    assert out is not None and p.state is not None
    assert from_runs(state.covered) <= p.state.covered()


def test_an_early_joiner_starts_at_once_with_the_tokens_it_sees() -> None:
    p = peer()
    out = p.join(0.2, 2.0, ["uav1", "uav2"], [])
    assert out is not None and p.state is not None
    # uav3 holds no token: it is not a member of the first partition.
    assert p.state.partition.members == ("uav1", "uav2")


def test_the_join_at_the_epoch_copies_the_provisional_start() -> None:
    # A process makes its provisional peer before the Start; joining at the epoch with the
    # same team must not make the start again (every UAV at once, on a full machine).
    sc = parse(scenario().encode(), "peer_test")
    starts = Starts(limit=1)
    prov = provisional(sc, "uav1", starts)
    real = UavPeer.for_scenario(sc, "uav1", PeerTiming.for_scenario(sc), 5.0, 4.0, starts=starts)
    out = real.join(4.5, 0.0, TEAM, [])
    assert out is not None and prov.state is not None and real.state is not None
    assert real.state.legs is not None and real.state.legs is prov.state.legs
    assert real.state is not prov.state and real.state.track is prov.state.track
    fresh = UavPeer.for_scenario(sc, "uav1", PeerTiming.for_scenario(sc), 5.0, 4.0)
    made = fresh.join(4.5, 0.0, TEAM, [])
    assert made is not None and fresh.state is not None and fresh.state.legs is None
    assert [m for m in out if isinstance(m, Plan)] == [m for m in made if isinstance(m, Plan)]


def test_a_joiner_counts_the_tokens_its_watch_reported_when_its_query_came_back_short() -> None:
    p = peer()
    p.token("uav2", True, 0.1)
    p.token("uav3", True, 0.1)
    out = p.join(0.2, 2.0, ["uav1"], [])  # the query timed out on a busy machine
    assert out is not None and p.state is not None
    assert p.state.partition.members == ("uav1", "uav2", "uav3")


def test_coverage_is_batched_per_period_and_resent_in_full_to_a_peer_that_comes_back() -> None:
    p = peer(timing=PeerTiming(coverage_period_s=1.0, coverage_resend_s=math.inf))
    assert p.join(0.0, 0.0, TEAM, []) is not None
    beat = {
        u: Heartbeat(
            uav=u, t=0.0, mode="lawnmower", battery=1.0, home=(0, 0), partition_version="v"
        )
        for u in ("uav2", "uav3")
    }
    sent: list[Coverage] = []
    wall = 0.0
    while wall < 3.0:
        wall = round(wall + 0.1, 3)
        for b in beat.values():
            p.receive(b, wall)
        sent += [m for m in p.tick(wall, 10 * wall) if isinstance(m, Coverage)]
    # One Coverage per wall second (and the first at once), never the same cell twice.
    assert 3 <= len(sent) <= 4
    sent += [m for m in p.flush() if isinstance(m, Coverage)]
    cells = [c for m in sent for c in from_runs(m.runs)]
    assert len(cells) == len(set(cells))
    assert p.state is not None
    assert set(cells) == {tuple(c) for c in np.argwhere(p.state.mine).tolist()}
    # uav3 falls silent, is lost, then beats again: everything is sent again at once.
    for k in range(25):
        wall = round(wall + 0.1, 3)
        p.receive(beat["uav2"], wall)
        if k >= 20:
            p.receive(beat["uav3"], wall)
        out = p.tick(wall, 10 * wall)
        changes = [m for m in out if isinstance(m, MembershipChange)]
        if k >= 20 and changes:
            assert changes[0].back == ["uav3"]
            resend = [m for m in out if isinstance(m, Coverage)]
            assert resend and {tuple(c) for c in np.argwhere(p.state.mine).tolist()} <= set(
                from_runs(resend[0].runs)
            )
            return
    raise AssertionError("uav3 never came back")


def test_next_due_wall_is_when_the_next_periodic_output_is_due() -> None:
    """A process UAV sleeps until then: pose (a hair early), then heartbeat, coverage, resend."""
    p = peer(timing=PeerTiming(membership_timeout_s=1.0))
    assert p.join(0.0, 0.0, TEAM, []) is not None
    assert p.next_due_wall() == -math.inf  # nothing said yet: all of it is due
    p.tick(2.0, 20.0)
    assert p.next_due_wall() == pytest.approx(2.099)  # the pose, period 0.1 s * 0.99
    # The heartbeat (2.198) is due within 0.1 s of the pose: one tick says both.
    assert p.next_due_wall(coalesce=0.1) == pytest.approx(2.198)
    assert p.next_due_wall(coalesce=0.01) == pytest.approx(2.099)
    out = p.tick(2.099, 20.99)
    assert [type(m) for m in out] == [Pose]
    # Nothing due before the wake-up time comes out of a tick at it.
    due = p.next_due_wall()
    assert not p.tick(due - 1e-6, 10 * due) and p.tick(due, 10 * due)


def test_next_due_wall_with_periodic_outputs_off() -> None:
    """With no periodic output, only the membership timeout bounds the sleep (at half of it,
    so that the peer never mistakes its own quiet for a freeze); without one, never."""
    off = dict(
        pose_period_s=math.inf,
        heartbeat_period_s=math.inf,
        coverage_period_s=math.inf,
        coverage_resend_s=math.inf,
    )
    p = peer(timing=PeerTiming(membership_timeout_s=1.0, **off))
    assert p.join(0.0, 0.0, TEAM, []) is not None
    p.tick(3.0, 30.0)
    assert p.next_due_wall() == pytest.approx(3.5)
    p.tick(3.5, 35.0)
    assert not [m for m in p.tick(3.9, 39.0) if isinstance(m, MembershipChange)]
    q = peer(timing=PeerTiming(membership_timeout_s=None, **off))
    assert q.join(0.0, 0.0, TEAM, []) is not None
    q.tick(3.0, 30.0)
    assert q.next_due_wall() == math.inf


def test_a_frozen_uav_hovers_and_covers_nothing_while_stopped() -> None:
    # Frozen at t = 10 (wall 1.0) for 3 wall s at time scale 10: 30 sim s held.
    res = sim(Fault(kind="freeze", agent="uav2", t=10.0, duration=3.0))
    assert res.log is not None
    hover = [e for e in res.events if e.agent == "uav2" and e.kind == "hover"]
    assert len(hover) == 1, hover
    t_resume = hover[0].t
    assert 40.0 <= t_resume <= 40.5
    plans = [m for _, m in res.log if isinstance(m, Plan) and m.uav == "uav2"]
    before = [p for p in plans if p.t <= 10.0][-1]
    after = next(p for p in plans if p.t >= t_resume)
    # It goes on from where it was when stopped (its last tick was at t <= 10).
    was = track_of(before)
    assert math.dist(after.start, was.at(10.0)) <= before.speed * 0.25 + 1e-6
    # Nothing it reports as covered lies on the path it would have flown while stopped.
    told = set()
    for _, m in res.log:
        if isinstance(m, Coverage) and m.uav == "uav2" and m.t <= t_resume:
            told |= from_runs(m.runs)
    grid = Grid(20.0, 20.0, 1.0)
    skipped = swept_cells(grid, was.path_between(10.5, min(t_resume, was.t_end)), 0.83)
    flown = swept_cells(grid, was.path_between(before.t_start, 10.0), 0.83)
    ghost = (told & skipped) - flown - swept_cells(grid, np.array([after.start] * 2), 0.83)
    assert not ghost, f"uav2 claims cells it never flew over: {sorted(ghost)}"


def test_a_short_freeze_hovers_too_and_verify_finds_nothing_claimed_while_stopped() -> None:
    # 0.6 wall s: shorter than the tick gap that reads as a stop; the SIGCONT tells it.
    res = sim(Fault(kind="freeze", agent="uav2", t=10.0, duration=0.6))
    assert res.log is not None
    hover = [e for e in res.events if e.agent == "uav2" and e.kind == "hover"]
    assert len(hover) == 1, hover
    assert 16.0 <= hover[0].t <= 16.5
    sc = parse(scenario().encode(), "peer_test")
    v = check_log(res.log, sc, 0.25)
    assert v.ok, [x.line() for x in v.violations]
    assert v.checked["coverage"] > 0


def test_a_continued_peer_hovers_at_its_next_tick_however_short_the_stop() -> None:
    q = peer()
    assert q.join(0.0, 0.0, ["uav1"], []) is not None
    q.tick(0.1, 1.0)
    q.continued(0.15)
    out = q.tick(0.2, 2.0)
    assert [m.kind for m in out if isinstance(m, Event)] == ["hover"]
    assert not [m for m in q.tick(0.3, 3.0) if isinstance(m, Event) and m.kind == "hover"]


def test_a_continue_heard_just_after_the_stops_gap_hovers_once_and_a_later_one_again() -> None:
    """The SIGCONT handler may run after the first tick of the resume, which saw the gap:
    that stop is hovered once (a second plan would contradict the first); a continue
    heard later is a stop of its own."""
    q = peer(timing=PeerTiming(membership_timeout_s=None, hover_gap_s=2.0))
    assert q.join(0.0, 0.0, ["uav1"], []) is not None
    q.tick(0.1, 1.0)

    def hovers(wall: float) -> list[str]:
        out = q.tick(wall, 10.0 * wall)
        return [m.detail for m in out if isinstance(m, Event) and m.kind == "hover"]

    assert len(hovers(3.2)) == 1, "a gap of 3.1 s is a stop"
    q.continued(3.204)
    assert hovers(3.21) == [], "the same stop, hovered twice"
    q.continued(3.5)
    assert len(hovers(3.6)) == 1, "a stop of its own, however short"


def test_pose_only_ticks_say_the_flight_and_a_stop_after_them_hovers_where_they_said() -> None:
    timing = PeerTiming(membership_timeout_s=None, heartbeat_period_s=10.0, pose_only_ticks=True)
    q = peer(timing=timing)
    assert q.join(0.0, 0.0, ["uav1"], []) is not None
    q.tick(0.0, 0.0)  # the first tick is a full one: the heartbeat and coverage are due
    steps = q._steps
    poses = [m for w in range(1, 6) for m in q.tick(0.1 * w, 1.0 * w) if isinstance(m, Pose)]
    assert q._steps == steps, "ticks with nothing to decide step the state machine"
    assert [p.t for p in poses] == [1.0, 2.0, 3.0, 4.0, 5.0]
    assert len({(p.x, p.y) for p in poses}) == 5, "pose-only ticks must still fly"
    q.continued(0.55)
    out = q.tick(0.6, 6.0)
    hover = [m for m in out if isinstance(m, Event) and m.kind == "hover"]
    assert len(hover) == 1, out
    # Held where the last pose said (t = 5), not where the last full step was (t = 0).
    assert f"({poses[-1].x:.2f}, {poses[-1].y:.2f})" in hover[0].detail, (hover, poses[-1])
    assert "held 1.0s" in hover[0].detail, hover


def test_tick_if_quiet_says_the_pose_of_a_quiet_tick_and_leaves_any_other_alone() -> None:
    timing = PeerTiming(membership_timeout_s=None, heartbeat_period_s=10.0, pose_only_ticks=True)
    q, full = peer(timing=timing), peer(timing=timing)
    for p in (q, full):
        assert p.join(0.0, 0.0, ["uav1", "uav2"], []) is not None
        p.tick(0.0, 0.0)
    out = q.tick_if_quiet(0.1, 1.0)
    assert out == full.tick(0.1, 1.0) and [type(m) for m in out] == [Pose]
    q.token("uav2", False, 0.15)  # someone to judge: not a quiet tick
    steps = q.steps
    assert q.tick_if_quiet(0.2, 2.0) is None and q.steps == steps
    assert any(isinstance(m, MembershipChange) for m in q.tick(0.2, 2.0)), "the loss is judged"


def test_a_leaving_uav_is_out_of_the_split_at_once_and_its_cells_get_searched() -> None:
    text = scenario().replace('id = "uav2"', 'id = "uav2"\nendurance = 60.0\nreserve = 0.2', 1)
    res = run(parse(text.encode(), "leave_test"), keep_log=True)
    assert res.log is not None
    leaves = [m for _, m in res.log if isinstance(m, Leave)]
    assert [m.uav for m in leaves] == ["uav2"]
    t_leave = leaves[0].t
    # It left with the way home and the 12 s reserve still in the battery.
    assert 0.0 < t_leave < 60.0 - 12.0
    for peer in ("uav1", "uav3"):
        rep = [e for e in res.events if e.agent == peer and e.kind == "repartition"]
        assert rep and rep[0].detail.startswith("3->2"), rep
        # At once: the first tick that heard the Leave (one tick of 0.25 s later).
        assert t_leave <= rep[0].t <= t_leave + 0.5
    # No membership change: nobody timed it out.
    assert not res.changes
    home = math.dist(res.uavs["uav2"].position, (0.0, 19.0))
    assert res.uavs["uav2"].mode == "done" and home < 1e-6
    assert covered(res) == 1.0 and res.end_reason == "coverage_complete"


def test_going_done_sends_all_its_coverage_before_saying_so() -> None:
    # Coverage batched every 1,000 wall s: only going done can make it go out on time.
    p = peer(timing=PeerTiming(membership_timeout_s=None, coverage_period_s=1000.0))
    assert p.join(0.0, 0.0, TEAM, []) is not None
    p.tick(0.0, 0.0)  # the first batch goes out at once
    done_at = None
    wall = 0.0
    while done_at is None and wall < 100.0:
        wall = round(wall + 0.5, 3)
        out = p.tick(wall, wall)
        kinds_ = [type(m).__name__ if not isinstance(m, Plan) else m.mode for m in out]
        if "done" in kinds_:
            done_at = wall
            assert "Coverage" in kinds_ and kinds_.index("Coverage") < kinds_.index("done")
    assert done_at is not None and p.state is not None and p.state.mode == "done"
    assert p.flush() == [], "coverage left unsent after going done"
