"""The UAV state machine driven with scripted inputs, no network."""

from __future__ import annotations

import math

from schemas.messages import Alert, Coverage, Detection, Event, Leave, Plan, SurvivorState
from swarm import uav
from swarm.space.coverage import from_runs
from swarm.space.grid import Grid

GRID = Grid(20.0, 20.0, 1.0)
HOMES = {"uav1": (0.0, 0.0), "uav2": (0.0, 19.0), "uav3": (19.0, 19.0)}


def cfg(after_find: str = "resume", strategy: str = "wbe", uid: str = "uav1") -> uav.UavConfig:
    return uav.UavConfig(
        id=uid,
        home=HOMES[uid],
        speed=1.5,
        altitude=2.0,
        radius=0.83,
        endurance=1800.0,
        after_find=after_find,  # type: ignore[arg-type]
        strategy=strategy,  # type: ignore[arg-type]
        grid=GRID,
        homes=HOMES,
        reserve=180.0,
        survivor_speed=0.5,
    )


def alert(lkp: tuple[float, float], heading: float, t: float, survivor: str = "s1") -> Alert:
    return Alert(
        observer="obs1", t=t, survivor=survivor, lkp=lkp, heading=heading, speed=0.5, t_seen=t
    )


def kinds(out: list) -> list[str]:
    return [
        m.detail.split()[0] if isinstance(m, Event) and m.kind == "mode" else type(m).__name__
        for m in out
    ]


def run_until(s: uav.UavState, t_end: float, dt: float = 0.5, msgs=()) -> list:
    out: list = []
    t = s.t
    first = True
    while t < t_end:
        t = min(t + dt, t_end)
        _, o = uav.step(s, uav.Inputs(messages=list(msgs) if first else []), t)
        first = False
        out.extend(o)
    return out


def test_init_sweeps_own_cell_in_lawnmower() -> None:
    s, out = uav.init(cfg(), 0.0)
    assert s.mode == "lawnmower"
    plans = [m for m in out if isinstance(m, Plan)]
    assert plans and plans[-1].mode == "lawnmower"
    own_centres = {GRID.center(c) for c in s.own}
    assert set(plans[-1].waypoints) <= own_centres
    assert len(plans[-1].waypoints) >= len(s.own) - 1


def test_lawnmower_alert_wbe_detection_return_done() -> None:
    s, _ = uav.init(cfg(after_find="return"), 0.0)
    out = run_until(s, 3.0)
    assert s.mode == "lawnmower"
    assert any(isinstance(m, Coverage) for m in out)
    # An alert whose LKP is in uav1's cell: switch to WBE aimed at it.
    lkp = (6.5, 4.5)
    heading = -math.pi / 2
    _, out = uav.step(s, uav.Inputs(messages=[alert(lkp, heading, 3.0)]), 3.0)
    assert s.mode == "wbe" and s.target == "s1"
    wbe_plan = [m for m in out if isinstance(m, Plan)][-1]
    assert wbe_plan.mode == "wbe" and wbe_plan.waypoints[0] == GRID.center(GRID.cell_of(*lkp))
    assert any(isinstance(m, Event) and m.kind == "wbe_start" for m in out)
    # The survivor walks south from the LKP: the UAV must see it.
    truth = SurvivorState(survivor="s1", t=3.0, position=lkp, velocity=(0.0, -0.5))
    out = run_until(s, 60.0, msgs=[truth])
    dets = [m for m in out if isinstance(m, Detection)]
    assert len(dets) == 1 and dets[0].survivor == "s1" and dets[0].distance <= 0.83 + 1e-6
    assert any(isinstance(m, Event) and m.detail.startswith("wbe->return") for m in out)
    assert s.mode == "done"
    assert math.dist(s.position, HOMES["uav1"]) < 1e-6


def test_after_find_resume_sweeps_uncovered_cells() -> None:
    s, _ = uav.init(cfg(after_find="resume"), 0.0)
    lkp = (8.5, 2.5)
    truth = SurvivorState(survivor="s1", t=0.5, position=lkp, velocity=(0.0, 0.0))
    run_until(s, 0.5, msgs=[alert(lkp, 0.0, 0.5), truth])
    assert s.mode == "wbe"
    t = s.t
    resume = None
    while resume is None and t < 60.0:
        covered_before = s.covered()
        t += 0.5
        _, out = uav.step(s, uav.Inputs(), t)
        resume = next((m for m in out if isinstance(m, Plan) and m.mode == "resume"), None)
    assert resume is not None and "s1" in s.found
    assert s.mode == "resume"
    planned = [GRID.cell_of(*w) for w in resume.waypoints]
    assert planned and not set(planned) & covered_before
    assert set(planned) | covered_before >= s.own
    run_until(s, 400.0)
    assert s.mode == "done"
    assert s.own <= s.covered()


def test_exhausted_wbe_widens_until_the_battery_calls_it_home() -> None:
    s, _ = uav.init(cfg(), 0.0)
    # No survivor truth at all: WBE can never detect. It must not give up while it can fly.
    run_until(s, 1.0, msgs=[alert((4.5, 4.5), 0.0, 1.0)])
    assert s.mode == "wbe"
    out = run_until(s, 600.0, dt=2.0)
    assert any(isinstance(m, Event) and m.kind == "wbe_exhausted" for m in out)
    widen = [m for m in out if isinstance(m, Event) and m.kind == "wbe_widen"]
    assert widen, "no pursuit round after the exhausted WBE run"
    assert s.mode == "wbe" and s.target == "s1"
    reach = [float(m.detail.split("reach=")[1].rstrip("m")) for m in widen]
    assert reach == sorted(reach) and reach[-1] > reach[0]
    # The rounds leave the own cell: the survivor may have walked out of it.
    flown = {
        GRID.cell_of(*w)
        for m in out
        if isinstance(m, Plan) and m.mode == "wbe"
        for w in m.waypoints
    }
    assert flown - s.own
    # Until the battery says go home: it leaves with the way home and the reserve to spare.
    out = run_until(s, 1900.0, dt=2.0)
    leaves = [m for m in out if isinstance(m, Leave)]
    assert len(leaves) == 1 and leaves[0].uav == "uav1"
    assert s.mode == "done" and math.dist(s.position, HOMES["uav1"]) < 1e-6
    left = uav.battery(s) * s.cfg.endurance
    assert s.cfg.reserve - 1.0 <= left <= s.cfg.reserve + 1.0, (left, s.cfg.reserve)
    # Landed: no more flight time spent.
    run_until(s, 2000.0, dt=2.0)
    assert uav.battery(s) * s.cfg.endurance == left


def test_widen_finds_a_survivor_that_walked_out_of_the_own_cell() -> None:
    s, _ = uav.init(cfg(), 0.0)
    # Reported heading south, it walks north into uav2's cell, which nobody searches again.
    lkp = (4.5, 6.5)
    truth = SurvivorState(survivor="s1", t=1.0, position=lkp, velocity=(0.0, 0.4))
    run_until(s, 1.0, msgs=[alert(lkp, -math.pi / 2, 1.0), truth])
    out = run_until(s, 900.0)
    dets = [m for m in out if isinstance(m, Detection)]
    kinds_ = [m.kind for m in out if isinstance(m, Event)]
    assert "wbe_exhausted" in kinds_ and "wbe_widen" in kinds_
    assert len(dets) == 1 and dets[0].survivor == "s1", kinds_
    assert GRID.cell_of(*dets[0].position) not in s.own
    assert kinds_.index("wbe_widen") < kinds_.index("detection")


def test_alert_outside_own_cell_is_kept_but_not_pursued() -> None:
    s, _ = uav.init(cfg(), 0.0)
    far = (18.5, 18.5)  # uav3's cell
    uav.step(s, uav.Inputs(messages=[alert(far, 0.0, 1.0)]), 1.0)
    assert s.mode == "lawnmower" and "s1" in s.alerts


def test_lawnmower_strategy_ignores_alerts() -> None:
    s, _ = uav.init(cfg(strategy="lawnmower"), 0.0)
    uav.step(s, uav.Inputs(messages=[alert((4.5, 4.5), 0.0, 1.0)]), 1.0)
    assert s.mode == "lawnmower"


def test_peer_detection_of_target_ends_pursuit() -> None:
    s, _ = uav.init(cfg(), 0.0)
    uav.step(s, uav.Inputs(messages=[alert((4.5, 4.5), 0.0, 1.0)]), 1.0)
    assert s.mode == "wbe"
    peer = Detection(
        uav="uav2", t=2.0, survivor="s1", position=(4.0, 4.0), t_seen=2.0, distance=0.1
    )
    _, out = uav.step(s, uav.Inputs(messages=[peer]), 2.0)
    assert s.mode == "resume"
    assert any(isinstance(m, Event) and m.kind == "target_found_by_peer" for m in out)


def test_repartition_takes_over_lost_cell_and_its_alert() -> None:
    s, _ = uav.init(cfg(uid="uav1"), 0.0)
    before = set(s.own)
    lkp = (1.5, 12.5)  # uav2's cell, nearer uav1 than uav3
    uav.step(s, uav.Inputs(messages=[alert(lkp, 0.0, 1.0)]), 1.0)
    assert s.mode == "lawnmower"
    _, out = uav.step(s, uav.Inputs(alive=frozenset({"uav1", "uav3"})), 2.0)
    assert s.own > before
    assert GRID.cell_of(*lkp) in s.own
    assert s.mode == "wbe" and s.target == "s1"
    assert any(isinstance(m, Event) and m.kind == "repartition" for m in out)


def test_peer_coverage_is_not_reflown() -> None:
    s, _ = uav.init(cfg(), 0.0)
    cells = sorted(s.own)[:10]
    cov = Coverage(uav="uav2", t=0.5, runs=[(i, j, j) for i, j in cells])
    _, out = uav.step(s, uav.Inputs(messages=[cov]), 0.5)
    _, out = uav.step(s, uav.Inputs(alive=frozenset({"uav1", "uav3"})), 1.0)
    plan = [m for m in out if isinstance(m, Plan)][-1]
    flown = {GRID.cell_of(*w) for w in plan.waypoints}
    assert not flown & set(cells)
    assert from_runs(cov.runs) <= s.covered()


def test_a_short_team_searches_on_after_a_find_and_takes_off_again() -> None:
    # The team is whole: uav1 finds s1 and flies home (the paper's behaviour).
    s, _ = uav.init(cfg(after_find="return"), 0.0)
    lkp = (3.5, 1.5)
    truth = SurvivorState(survivor="s1", t=0.5, position=lkp, velocity=(0.0, 0.0))
    run_until(s, 60.0, msgs=[truth])
    assert "s1" in s.found and s.mode == "done"
    assert math.dist(s.position, HOMES["uav1"]) < 1e-6
    home_cells = set(s.own)
    # uav2 is lost: uav1, at home, takes off for what is uncovered of its grown cell.
    _, out = uav.step(s, uav.Inputs(alive=frozenset({"uav1", "uav3"})), 61.0)
    assert s.own > home_cells and s.mode == "resume", kinds(out)
    # And it no longer goes home after a find: it finds s2 in uav2's old cell and sweeps on.
    far = (2.5, 14.5)
    seen = SurvivorState(survivor="s2", t=61.0, position=far, velocity=(0.0, 0.0))
    out = run_until(s, 400.0, msgs=[seen])
    assert "s2" in s.found and s.found["s2"].uav == "uav1"
    assert not any(isinstance(m, Plan) and m.mode == "return" for m in out)
    assert s.own <= s.covered()


def test_a_peers_leave_splits_it_out_at_once() -> None:
    s, _ = uav.init(cfg(), 0.0)
    before = set(s.own)
    leave = Leave(uav="uav2", t=5.0, battery=0.1)
    _, out = uav.step(s, uav.Inputs(messages=[leave]), 5.0)
    assert "uav2" not in s.partition.members and s.own > before
    assert any(isinstance(m, Event) and m.kind == "repartition" for m in out)
    # The same alive set later does not bring it back.
    uav.step(s, uav.Inputs(alive=frozenset(HOMES)), 6.0)
    assert "uav2" not in s.partition.members


def test_hover_holds_position_covers_nothing_and_spends_flight_time() -> None:
    s, _ = uav.init(cfg(), 0.0)
    run_until(s, 10.0)
    here, covered, flown = s.position, s.covered(), s.flown_s
    out = uav.hover(s, 40.0)
    assert s.t == 40.0 and s.position == here and s.covered() - covered <= {GRID.cell_of(*here)}
    assert s.flown_s == flown + 30.0
    assert [m.kind for m in out if isinstance(m, Event)][0] == "hover"
    plan = next(m for m in out if isinstance(m, Plan))
    assert plan.start == here and plan.t_start == 40.0 and plan.mode == "lawnmower"
