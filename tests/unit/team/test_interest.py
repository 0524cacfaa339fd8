"""What a UAV watches of the survivors' truth: its box, and forgetting what lies outside."""

from __future__ import annotations

from schemas.messages import MissionState, SurvivorState
from swarm.mission.scenario import parse
from swarm.team.interest import watched_box
from swarm.team.peer import PeerTiming, UavPeer
from swarm.wire.keys import Keys

SCENARIO = b"""
time_scale = 1.0
timeout = 600.0
[environment]
width = 600.0
height = 600.0
cell = 18.0
"""
TEAM = {
    "uav1": (150.0, 150.0),
    "uav2": (450.0, 150.0),
    "uav3": (150.0, 450.0),
    "uav4": (450.0, 450.0),
}
SCENARIO += b"".join(
    f'[[uavs]]\nid = "{u}"\nhome = [{x}, {y}]\nspeed = 2.0\nfootprint_m = 18.0\n'.encode()
    for u, (x, y) in TEAM.items()
)


def joined() -> UavPeer:
    sc = parse(SCENARIO, "interest")
    peer = UavPeer.for_scenario(sc, "uav1", PeerTiming.for_scenario(sc), 0.0, -1.0)
    peer.join(0.0, 0.0, list(TEAM), [])
    return peer


def state(sid: str, x: float, y: float, t: float = 1.0) -> SurvivorState:
    return SurvivorState(survivor=sid, t=t, position=(x, y), velocity=(0.5, 0.0))


def test_the_box_holds_the_own_cells_and_the_whole_plan_with_a_footprint_to_spare() -> None:
    peer = joined()
    s = peer.state
    assert s is not None
    x0, y0, x1, y1 = watched_box(s)
    pad = s.cfg.radius + s.cfg.grid.cell
    for i, j in s.own:
        assert x0 + pad <= i * 18.0 and (i + 1) * 18.0 <= x1 - pad
        assert y0 + pad <= j * 18.0 and (j + 1) * 18.0 <= y1 - pad
    for x, y in s.track.points:
        assert x0 + pad <= x <= x1 - pad and y0 + pad <= y <= y1 - pad
    # A quadrant each: far from the others' homes.
    for x, y in list(TEAM.values())[1:]:
        assert not (x0 <= x <= x1 and y0 <= y <= y1)
    assert (
        peer.hearing.watched() is peer.hearing.watched()
    )  # the same until the cell or plan changes


def test_a_uav_forgets_and_refuses_survivors_outside_what_it_hears() -> None:
    peer = joined()
    for msg in (state("s1", 50.0, 50.0), state("s2", 590.0, 590.0)):
        peer.receive(msg, 0.5)
    peer.tick(0.6, 1.0)
    s = peer.state
    assert s is not None and set(s.survivors) == {"s1", "s2"}
    box = watched_box(s)
    heard = Keys.for_area("interest", 600.0, 600.0).regions_box(box)
    peer.hearing.hears_only(heard)
    assert set(s.survivors) == {"s1"}
    peer.receive(state("s2", 590.0, 590.0, 2.0), 0.7)  # from a region just left
    peer.receive(state("s3", 60.0, 40.0, 2.0), 0.7)
    peer.tick(0.8, 2.0)
    assert set(s.survivors) == {"s1", "s3"}


def test_an_older_state_does_not_replace_a_newer_one() -> None:
    peer = joined()
    peer.receive(state("s1", 50.0, 50.0, 5.0), 0.5)
    peer.receive(state("s1", 40.0, 50.0, 3.0), 0.5)  # a cache's, after the live one
    peer.tick(0.6, 6.0)
    s = peer.state
    assert s is not None and s.survivors["s1"].points[0] == (50.0, 50.0)


def test_a_uav_follows_its_neighbours_coverage_and_asks_the_team_when_its_cells_grow() -> None:
    peer = joined()
    assert peer.hearing.coverage_from() == {"uav2", "uav3", "uav4"}  # quadrants: corners touch
    assert not peer.hearing.ask_due()
    s = peer.state
    assert s is not None
    before = s.own
    # uav4, across the diagonal: its quadrant goes to uav2 and uav3, ours stays.
    peer.token("uav4", False, 1.0)
    peer.tick(1.5, 1.5)
    assert s.own == before and set(s.partition.members) == {"uav1", "uav2", "uav3"}
    assert not peer.hearing.ask_due()
    # uav2, beside us: we take part of its quadrant, and ask the team about our cells once.
    peer.token("uav2", False, 2.0)
    peer.tick(2.5, 2.5)
    assert s.own > before
    assert peer.hearing.ask_due() and not peer.hearing.ask_due()
    i0, j0, i1, j1 = box = peer.hearing.ask_box() or (0, 0, 0, 0)
    assert all(i0 <= i <= i1 and j0 <= j <= j1 for i, j in s.own), box
    # Both come back: our cells shrink again, and nothing is asked.
    peer.token("uav2", True, 3.0)
    peer.token("uav4", True, 3.0)
    peer.tick(3.5, 3.5)
    assert s.own == before
    assert not peer.hearing.ask_due()


def test_an_answer_to_a_peer_whose_cells_grew_holds_only_its_cells_coverage() -> None:
    peer = joined()
    s = peer.state
    assert s is not None
    peer.receive(MissionState(uav="uav4", t=1.0, covered=[(2, 3, 5), (30, 30, 31)]), 0.9)
    peer.tick(1.0, 1.0)
    full = peer.mission_state()
    part = peer.mission_state((0, 0, 10, 10))
    assert full is not None and part is not None
    assert (30, 30, 31) in full.covered and (2, 3, 5) in full.covered
    assert part.covered == [(2, 3, 5)]
    assert part.alerts == [] and part.survivors == [] and part.detections == []


def test_a_peers_mission_state_brings_its_coverage_and_what_it_heard() -> None:
    peer = joined()
    s = peer.state
    assert s is not None
    peer.hearing.hears_only((0.0, 0.0, 300.0, 300.0))
    far = MissionState(
        uav="uav4",
        t=2.0,
        covered=[(30, 30, 31)],
        survivors=[state("s1", 50.0, 50.0), state("s2", 590.0, 590.0)],
    )
    peer.receive(far, 1.9)
    peer.tick(2.0, 2.0)
    assert s.covered_at[30, 30] == 2.0 and s.covered_at[30, 31] == 2.0
    assert set(s.survivors) == {"s1"}


def test_neighbours_are_the_members_whose_cells_touch() -> None:
    sc = parse(SCENARIO, "interest")
    peer = UavPeer.for_scenario(sc, "uav1", PeerTiming.for_scenario(sc), 0.0, -1.0)
    peer.join(0.0, 0.0, ["uav1", "uav2", "uav3"], [])  # uav4 never came up
    assert peer.state is not None and set(peer.state.partition.members) == {"uav1", "uav2", "uav3"}
    assert peer.hearing.coverage_from() == {"uav2", "uav3"}


def test_a_pose_only_tick_is_quiet_and_steps_nothing_the_shell_follows() -> None:
    """Most ticks only say where we are: they judge nobody (no link state wanted) and
    leave the step count, by which the shell's subscriptions know nothing changed."""
    peer = joined()
    steps = peer.steps
    assert steps >= 1  # joining is a step: what it watches is new
    peer.tick(1.0, 0.0)  # the first tick judges and says the heartbeat
    steps = peer.steps
    assert peer.quiet(1.1, 0.1)
    peer.tick(1.1, 0.1)
    assert peer.steps == steps
    peer.receive(state("s1", 100.0, 100.0, t=0.15), 1.15)
    assert not peer.quiet(1.2, 0.2)  # something heard: a full step
    peer.tick(1.2, 0.2)
    assert peer.steps == steps + 1
    assert not peer.quiet(1.2 + 2 * peer.timing.hover_gap_s, 0.3)  # a stall: it hovered
