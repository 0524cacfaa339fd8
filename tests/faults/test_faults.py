"""Fault injection end to end: real processes on loopback at time scale 10.

Each test launches `paper_5uav.toml` (a copy with `after_find = "resume"`, so the UAVs
keep sweeping after a find, and `stop_early = false`, so the mission runs to a fixed end
a margin after its last fault) with `--kill` / `--freeze`, watches the faulted process
from /proc while it runs, then checks sim-time outcomes in the recording and the
launcher's summary, and prints what it measured: detection (membership) time,
re-partition convergence time, cells covered twice and survivors found.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from schemas.messages import Detection, Plan
from swarm.space.motion import track_of
from swarm.team.peer import HOVER_GAP_S
from tests.integration.conftest import copy_scenario

from .conftest import (
    DEAD,
    EXPIRY_SEEN_S,
    HEAL_SEEN_S,
    HIDE_S4,
    KILL_SEEN_S,
    LEASE_S,
    MARGIN_S,
    POSE_S,
    RESUME,
    TIME_SCALE,
    Live,
    Run,
    assert_agreement,
    assert_killed,
    assert_stopped,
    assert_timeout_end,
    ends_at,
    print_common,
)

UAVS = ["uav1", "uav2", "uav3", "uav4", "uav5"]


def others(*gone: str) -> list[str]:
    return [u for u in UAVS if u not in gone]


def test_kill_one_uav_mid_lawnmower(tmp_path: Path, scenario_copy) -> None:  # type: ignore[no-untyped-def]
    """uav4 (no alert in its cell) dies at t=10 while sweeping: the rest re-partition within a
    lease and between them cover all of uav4's cell."""
    # Without uav4 the sweep is over by about t=170 (t=150 on the in-process engine).
    end = 240.0
    path = scenario_copy("paper_5uav.toml", {**RESUME, **ends_at(end)}, stem="kill_one")
    with Live(path, tmp_path, "fault_kill_one", "--kill", "uav4@10", *HIDE_S4) as live:
        live.watch("uav4")
        run = live.finish()
    print_common(run, "kill uav4@10")
    rest = others("uav4")

    conv = run.convergence("kill uav4")
    fault = run.fault("kill uav4")
    t_dead = assert_killed(run, "uav4", fault)
    sim = run.reactions("uav4", "lost", fault)
    lost_cells = run.swept_unreported("uav4")
    orig = run.partition().cells_of("uav4")
    covered = run.covered()
    print(
        f"  detection: fault t={fault.message.t:.2f}, dead t={t_dead:.2f}, lost=uav4 after "
        f"{sim} sim s; convergence {conv['converged_s']}s wall"
    )
    print(
        f"  uav4's cell: {len(orig)} cells, {len(orig & covered)} covered at the end; "
        f"{len(lost_cells)} cells uav4 flew but never reported (re-flown by others)"
    )

    assert_timeout_end(run, end)
    assert conv["members"] == rest
    assert conv["converged_s"] is not None and conv["converged_s"] < KILL_SEEN_S, conv
    assert set(sim) == set(rest), f"lost=uav4 seen by {sorted(sim)}"
    assert max(sim.values()) <= KILL_SEEN_S * TIME_SCALE, sim
    assert run.partition_senders(conv["version"]) == set(rest)
    assert orig <= covered, f"uav4's cells never covered: {sorted(orig - covered)}"
    assert run.doc["coverage"] == 1.0
    alerted = {s["id"]: s["found"] for s in run.doc["survivors"] if s["alerted"]}
    assert alerted == {"s1": True, "s3": True, "s5": True}, alerted
    assert_agreement(run, rest)


def test_kill_uav_pursuing_an_alert(tmp_path: Path, scenario_copy) -> None:  # type: ignore[no-untyped-def]
    """uav5 dies in WBE before finding s5: the new owner of s5's LKP takes the alert over."""
    # With the shipped s5 (8, 12) bearing 255 and the alert at t=5, uav5 finds s5 about 2 s
    # sim after its WBE start (0.2 s wall): no kill time in between is reliable. In this copy
    # s5 walks from (17.5, 8.5) at 0.3 m/s bearing 225 (still in uav5's cell) and is reported
    # at t=10; uav5 then searches about 11 s sim before it finds s5 (checked without faults),
    # and without uav5 the LKP (15.4, 6.4) is uav4's. uav4's take-over must start by t = 16.9:
    # from t = 17.0 on its search never finds s5, which stops at the edge (9, 0) at t = 40
    # (the tick engine, kills from 13 to 18). Killed at 14, uav4 started at 16.1 as a rule,
    # and at 17.0 once, when its loss took 2.0 s sim to be seen instead of 1.3.
    s5_old = 'id = "s5"\nstart = [8.0, 12.0]\nbearing_deg = 255.0\nspeed = 0.5'
    s5_new = 'id = "s5"\nstart = [17.5, 8.5]\nbearing_deg = 225.0\nspeed = 0.3'
    alert_old = 'alerts = [{ survivor = "s5", t = 5.0 }]'
    alert_new = 'alerts = [{ survivor = "s5", t = 10.0 }]'
    end = 60.0
    path = scenario_copy(
        "paper_5uav.toml",
        {**RESUME, s5_old: s5_new, alert_old: alert_new, **ends_at(end)},
        stem="kill_wbe",
    )
    with Live(path, tmp_path, "fault_kill_wbe", "--kill", "uav5@13") as live:
        live.watch("uav5")
        run = live.finish()
    print_common(run, "kill uav5@13 in WBE")
    fault = run.fault("kill uav5")
    t_kill = fault.message.t
    t_dead = assert_killed(run, "uav5", fault)

    starts = [r for r in run.events("wbe_start") if "survivor=s5" in r.message.detail]
    before = [r for r in starts if r.message.agent == "uav5" and r.message.t < t_kill]
    assert before, "uav5 did not start WBE on s5 before the kill"
    early = [
        r
        for r in run.rec.messages(Detection)
        if r.message.survivor == "s5" and r.message.t_seen <= t_kill
    ]
    assert not early, f"s5 was found before the kill: {early[0].message}"
    after = [r for r in starts if r.message.agent != "uav5" and r.message.t >= t_kill]
    assert after, "nobody took the s5 alert over"
    taker = after[0].message.agent
    m = re.search(r"lkp=\(([-0-9.]+), ([-0-9.]+)\)", after[0].message.detail)
    assert m is not None
    lkp = (float(m.group(1)), float(m.group(2)))
    owner_full = run.partition().owner_at(*lkp)
    owner_new = run.partition(others("uav5")).owner_at(*lkp)
    s5 = run.survivor("s5")
    sim = run.reactions("uav5", "lost", fault)
    print(
        f"  uav5 wbe_start t={before[0].message.t:.1f}, kill t={t_kill:.1f} (dead t="
        f"{t_dead:.1f}), lost=uav5 after {sim} sim s; LKP {lkp} owner {owner_full} -> "
        f"{owner_new}; {taker} wbe_start t={after[0].message.t:.1f} "
        f"({after[0].message.t - t_kill:.1f}s after the kill), s5 found by {s5['found_by']} "
        f"at t={s5['t_found']}"
    )
    assert_timeout_end(run, end)
    assert owner_full == "uav5"
    assert taker == owner_new
    # The take-over is a reaction to the loss: it comes once the taker saw uav5 lost.
    saw = run.membership("uav5", "lost", t_kill)
    assert taker in saw and saw[taker].message.t <= after[0].message.t, (saw, after[0].message)
    assert s5["found"] and s5["found_by"] == taker, s5
    assert s5["t_found"] > t_kill
    conv = run.convergence("kill uav5")
    assert conv["members"] == others("uav5") and conv["converged_s"] is not None
    assert conv["converged_s"] < KILL_SEEN_S, conv
    assert set(sim) == set(others("uav5")), f"lost=uav5 seen by {sorted(sim)}"
    assert_agreement(run, others("uav5"))


def test_kill_two_at_once(tmp_path: Path, scenario_copy) -> None:  # type: ignore[no-untyped-def]
    """uav2 and uav4 die together: the three left agree and still cover everything.

    uav4's kill comes from the scenario's [[faults]] table, uav2's from the command line."""
    # Without uav2 and uav4 the sweep is over by about t=210 (t=185 on the in-process engine).
    end = 280.0
    path = scenario_copy("paper_5uav.toml", {**RESUME, **ends_at(end)}, stem="kill_two")
    path.write_text(path.read_text() + '\n[[faults]]\nkind = "kill"\nagent = "uav4"\nt = 10.0\n')
    with Live(path, tmp_path, "fault_kill_two", "--kill", "uav2@10", *HIDE_S4) as live:
        live.watch("uav2")
        live.watch("uav4")
        run = live.finish()
    assert {(f["kind"], f["agent"]) for f in run.doc["faults"]} >= {
        ("kill", "uav2"),
        ("kill", "uav4"),
    }
    print_common(run, "kill uav2@10 + uav4@10")
    rest = others("uav2", "uav4")
    three = [c for c in run.doc["convergence"] if c["members"] == rest]
    assert three, run.doc["convergence"]
    conv = three[0]
    f2, f4 = run.fault("kill uav2"), run.fault("kill uav4")
    assert_killed(run, "uav2", f2)
    assert_killed(run, "uav4", f4)
    d2 = run.reactions("uav2", "lost", f2)
    d4 = run.reactions("uav4", "lost", f4)
    uncovered = run.all_cells() - run.covered()
    print(
        f"  detection: lost=uav2 after {d2} sim s, lost=uav4 after {d4} sim s; 3-member "
        f"convergence {conv['converged_s']}s wall; uncovered cells {len(uncovered)}"
    )
    assert_timeout_end(run, end)
    assert set(d2) == set(d4) == set(rest), (d2, d4)
    assert conv["converged_s"] is not None and conv["converged_s"] < KILL_SEEN_S, conv
    assert run.partition_senders(conv["version"]) == set(rest)
    assert not uncovered, sorted(uncovered)
    assert run.doc["coverage"] == 1.0
    assert_agreement(run, rest)


def test_kill_first_agent_and_respawn(tmp_path: Path, scenario_copy) -> None:  # type: ignore[no-untyped-def]
    """uav1, whose endpoint the next agents dialled, dies and comes back: the mesh holds, it
    rejoins with the peers' state and does not fly again what was covered before it died."""
    # Killed at t=15, after the UAVs' first coverage flush (1 s wall = 10 s sim after the
    # start): at t=10 nothing uav1 swept has been published yet and the re-fly check is empty.
    respawn = {'id = "uav1"\n': 'id = "uav1"\nrespawn = true\nrespawn_delay = 1.0\n'}
    end = 80.0
    path = scenario_copy("paper_5uav.toml", {**RESUME, **respawn, **ends_at(end)}, stem="respawn")
    with Live(path, tmp_path, "fault_respawn", "--kill", "uav1@15") as live:
        live.watch("uav1")
        run = live.finish()
    print_common(run, "kill uav1@15, respawn after 1 s")
    fault = run.fault("kill uav1")
    t_kill = fault.message.t
    down = run.convergence("kill uav1")
    sim = run.reactions("uav1", "lost", fault)
    resp = [r for r in run.events("respawn", "launcher") if r.message.detail == "uav1"]
    assert resp, "the launcher did not respawn uav1"
    t_resp = resp[0].message.t
    t_dead = assert_killed(run, "uav1", fault, until=t_resp)
    rejoin = [r for r in run.events("rejoin", "uav1") if r.message.t >= t_resp]
    up = [c for c in run.doc["convergence"] if "respawn uav1" in c["cause"]]
    back = run.membership("uav1", "back", t_resp)
    before_kill = run.covered(until_t=t_kill)
    plans = [r.message for r in run.plans("uav1") if r.message.t >= t_resp]
    assert plans, "the restarted uav1 published no plan"
    plan = plans[0]
    assert isinstance(plan, Plan)
    cells = [run.grid.cell_of(x, y) for x, y in plan.waypoints]
    again = [c for c in cells[1:] if c in before_kill]
    refound = [
        r.message
        for r in run.rec.messages(Detection)
        if r.message.uav == "uav1" and r.message.t >= t_resp
    ]
    pids = run.doc["pids"]["uav1"]
    print(
        f"  lost=uav1 after {sim} sim s (dead t={t_dead:.1f}); 4-member convergence "
        f"{down['converged_s']}s; respawn t={t_resp:.1f} (pids {pids}); rejoin "
        f"{[(round(r.message.t, 1), r.message.detail) for r in rejoin]}; back=uav1 seen by "
        f"{sorted(back)} after {[round(r.message.t - t_resp, 2) for r in back.values()]} s "
        f"sim; 5-member convergence {up[0]['converged_s'] if up else None}s after the respawn"
    )
    print(
        f"  first plan after the respawn: t={plan.t:.1f} {plan.mode}, {len(cells)} waypoints, "
        f"{len(again)} in cells covered before the kill ({len(before_kill)} such cells); "
        f"finds by the restarted uav1: {[(d.survivor, round(d.t_seen, 1)) for d in refound]}"
    )

    assert_timeout_end(run, end)
    # A new process: the old PID was seen dead, the launcher started another one.
    assert len(pids) == 2 and pids[1] != pids[0], pids
    assert down["members"] == others("uav1")
    assert down["converged_s"] is not None and down["converged_s"] < KILL_SEEN_S, down
    assert run.partition_senders(down["version"]) == set(others("uav1"))
    assert set(sim) == set(others("uav1")), f"lost=uav1 seen by {sorted(sim)}"
    assert before_kill & run.partition().cells_of("uav1"), "nothing of uav1's cell published"
    assert rejoin, "no rejoin event from the restarted uav1"
    m = re.search(r"state from (\d+) peers", rejoin[0].message.detail)
    assert m is not None and int(m.group(1)) >= 1, rejoin[0].message.detail
    assert set(back) == set(others("uav1")), f"back=uav1 after the respawn seen by {sorted(back)}"
    assert up and up[0]["members"] == UAVS, run.doc["convergence"]
    assert up[0]["converged_s"] is not None, up[0]
    assert not again, f"uav1 re-flies {len(again)} cells covered before the kill: {again}"
    assert_agreement(run, UAVS)


FREEZE_AT = 20.0
FREEZE_S = 3.0
FREEZE_END = FREEZE_AT + (FREEZE_S + MARGIN_S) * TIME_SCALE


@pytest.fixture(scope="module")
def frozen(tmp_path_factory: pytest.TempPathFactory) -> Run:
    """uav2 stopped (SIGSTOP) at t=20 for 3 s wall, watched from /proc; one run for the tests
    of what a freeze does to the team and to the frozen UAV."""
    # A freeze shorter than the time to notice it (for the team: the lease; for the frozen
    # UAV: a gap between its ticks long enough to be a stop) would test nothing.
    assert max(EXPIRY_SEEN_S, HOVER_GAP_S) < FREEZE_S, (FREEZE_S, EXPIRY_SEEN_S, HOVER_GAP_S)
    tmp = tmp_path_factory.mktemp("freeze")
    path = copy_scenario(tmp, "paper_5uav.toml", {**RESUME, **ends_at(FREEZE_END)}, "freeze")
    spec = f"uav2@{FREEZE_AT:g}+{FREEZE_S:g}"
    with Live(path, tmp, "fault_freeze", "--freeze", spec) as live:
        live.watch("uav2")
        run = live.finish()
    print_common(run, f"freeze {spec}")
    return run


def test_freeze_one_uav(frozen: Run) -> None:
    """uav2 is stopped for 3 s wall: it really was stopped and silent, every other UAV declared
    it lost within the lease and back after the resume, and all five end on one partition."""
    run = frozen
    fault = run.fault("freeze uav2")
    resume = run.fault("resume uav2")
    t_stop = assert_stopped(run, "uav2", fault, resume)
    sim = run.reactions("uav2", "lost", fault)
    back = run.reactions("uav2", "back", resume)
    down = run.convergence("freeze uav2")
    up = run.convergence("resume uav2")
    print(
        f"  freeze t={fault.message.t:.1f} (stopped t={t_stop:.1f}), lost=uav2 after {sim} "
        f"sim s; resume t={resume.message.t:.1f}, back=uav2 after {back} sim s; convergence "
        f"down {down['converged_s']}s, up {up['converged_s']}s"
    )
    assert_timeout_end(run, FREEZE_END)
    split = f"members at the end {run.last_versions()}"
    assert set(sim) == set(others("uav2")), f"lost=uav2 seen by {sorted(sim)}"
    # No sooner than a lease would be a guess, not a detection; no later than two.
    assert all(0.5 * LEASE_S * TIME_SCALE <= d <= EXPIRY_SEEN_S * TIME_SCALE for d in sim.values())
    assert down["members"] == others("uav2"), down
    assert down["converged_s"] is not None and down["converged_s"] <= EXPIRY_SEEN_S, down
    assert set(back) == set(others("uav2")), f"back=uav2 seen by {sorted(back)}; {split}"
    assert max(back.values()) <= EXPIRY_SEEN_S * TIME_SCALE, back
    assert up["members"] == UAVS and up["converged_s"] is not None, (up, split)
    assert up["converged_s"] <= HEAL_SEEN_S, up
    assert all(u["alive"] for u in run.doc["uavs"]), run.doc["uavs"]
    assert_agreement(run, UAVS)


def test_freeze_means_hover(frozen: Run) -> None:
    """While frozen, uav2 neither moves, covers nor sees anything: after the resume it says
    so (a hover Event) and re-plans from a point its own plans reached between its last
    pose heard and the first sample that saw it stopped, its poses from then on lie on that
    plan (no jump), it never reports covered a cell its footprint did not pass over, and it
    reports no find made while it was stopped."""
    run = frozen
    fault = run.fault("freeze uav2")
    resume = run.fault("resume uav2")
    t_stop = assert_stopped(run, "uav2", fault, resume)
    poses = run.poses("uav2")
    last = [p for p in poses if p.t < t_stop][-1]
    # The pose of the tick that notices the stop may go out on the link the router expired
    # meanwhile, so the first one heard can be a pose period later: judge it by the plan.
    first = next(p for p in poses if p.t >= resume.message.t)
    made = [m for r in run.plans("uav2") if isinstance(m := r.message, Plan)]
    plans = [m for m in made if m.t >= t_stop]
    spec = next(u for u in run.scenario.uavs if u.id == "uav2")
    step = spec.speed * POSE_S * TIME_SCALE
    reported = run.coverage().get("uav2", set())
    flown = run.flown("uav2")
    extra = sorted(reported - flown)
    hover = [r for r in run.events("hover", "uav2") if r.message.t >= t_stop]
    # A stopped process sees nothing: no find of its may fall in the frozen spell.
    seen = [
        r.message
        for r in run.rec.messages(Detection)
        if r.message.uav == "uav2" and t_stop <= r.message.t_seen < resume.message.t
    ]
    assert plans, "uav2 made no plan after its freeze"
    plan = plans[0]
    moved = math.hypot(plan.start[0] - last.x, plan.start[1] - last.y)
    # Judged by its flight, not by one pose step from the last pose heard: the pose sent
    # just before the stop can be lost on the link the router expired meanwhile, and then
    # the last one heard is a period older (seen once: 1.54 m on, a step being 1.50 m).
    off_flight = _off_flight([m for m in made if m.t < t_stop], plan.start, last.t, t_stop)
    on_plan = track_of(plan).at(first.t) if first.t < _next_t(plans, plan) else None
    print(
        f"  last pose before the stop t={last.t:.1f} ({last.x:.2f}, {last.y:.2f}); after the "
        f"resume a plan at t={plan.t:.1f} from ({plan.start[0]:.2f}, {plan.start[1]:.2f}), "
        f"{moved:.2f} m on (one step {step:.2f} m), {off_flight:.4f} m off its flight from "
        f"t={last.t:.2f} to {t_stop:.2f}; first pose heard t={first.t:.1f} "
        f"({first.x:.2f}, {first.y:.2f}); reported {len(reported)} cells, {len(extra)} never "
        f"flown over; hover events "
        f"{[(round(r.message.t, 1), r.message.detail) for r in hover]}"
    )
    assert hover, "uav2 reported no hover after its freeze"
    assert resume.message.t <= plan.t <= hover[0].message.t, (plan, hover[0].message)
    assert off_flight <= 1e-3, (
        f"uav2 re-planned from {off_flight:.3f} m off where it flew from its last pose heard "
        f"to its stop ({moved:.2f} m from that pose): it flew while frozen"
    )
    assert on_plan is not None, f"another plan before the first pose at t={first.t:.1f}"
    off = math.hypot(first.x - on_plan[0], first.y - on_plan[1])
    assert off <= 1e-6, f"uav2's first pose after the resume is {off:.2f} m off its plan"
    assert not extra, f"uav2 reports {len(extra)} cells it never flew over: {extra[:20]}"
    assert not seen, f"uav2 found a survivor while it was frozen: {seen}"


def _off_flight(plans: list[Plan], point: tuple[float, float], t0: float, t1: float) -> float:
    """How far `point` is from where `plans` (each in force from its t until the next)
    took the UAV from sim time t0 to t1, sampled every 0.1 ms of sim time."""
    assert plans and plans[0].t <= t0, "no plan in force at the last pose before the stop"
    tracks = [(p.t, track_of(p)) for p in plans]
    best = math.inf
    for k in range(int((t1 - t0) * 1e4) + 2):
        tau = min(t0 + k / 1e4, t1)
        x, y = next(track for t, track in reversed(tracks) if t <= tau).at(tau)
        best = min(best, math.hypot(x - point[0], y - point[1]))
    return best


def _next_t(plans: list[Plan], plan: Plan) -> float:
    """When the plan after `plan` took over (inf: none did)."""
    later = [p.t for p in plans if p.t > plan.t]
    return min(later, default=math.inf)


def test_kill_recorder(tmp_path: Path, scenario_copy) -> None:  # type: ignore[no-untyped-def]
    """The recorder dies: the mission goes on and ends with 0; the file reads up to the kill."""
    end = 40.0
    path = scenario_copy("paper_5uav.toml", {**RESUME, **ends_at(end)}, stem="kill_rec")
    with Live(path, tmp_path, "fault_kill_rec", "--kill", "recorder@10") as live:
        live.watch("recorder")
        run = live.finish()
    d = run.doc
    t_kill = next(f["t"] for f in d["faults"] if f["agent"] == "recorder")
    last = max(r.t for r in run.rec.records)
    seen = run.process("recorder")
    before = [v for t, v in seen if t < t_kill]
    dead = [t for t, v in seen if t >= t_kill and v in DEAD]
    print(
        f"\n[kill recorder@10] end {d['end_reason']} at t={d['sim_time']:.1f}s sim; recording "
        f"complete={run.rec.complete}, {len(run.rec.records)} messages, last t={last:.2f} "
        f"(kill at t={t_kill:.2f}, dead t={dead[0] if dead else None}), error={run.rec.error}"
    )
    assert_timeout_end(run, end)
    # The recorder process ran until the kill, then was dead within a lease and stayed so.
    assert before and before[-1] not in DEAD, seen[:3]
    assert dead and dead[0] - t_kill <= LEASE_S * TIME_SCALE, (t_kill, seen[-3:])
    assert all(v in DEAD for t, v in seen if t >= dead[0]), seen[-3:]
    assert run.doc["pids"]["recorder"] == [run.watched["recorder"]]
    assert all(u["alive"] for u in d["uavs"])
    # The UAVs flew on without it: by the end the launcher heard each of them farther along
    # than the last heartbeat the recorder kept.
    recorded = run.last_heartbeats()
    for u in d["uavs"]:
        assert u["distance_m"] > recorded[u["id"]].distance + 1.0, (u, recorded[u["id"]])
    assert run.rec.complete is False
    # Flushed twice a second: at most 0.5 s wall (5 s sim) lost, plus a tick of slack.
    assert t_kill - 0.6 * TIME_SCALE <= last <= t_kill + 0.2 * TIME_SCALE, (last, t_kill)
