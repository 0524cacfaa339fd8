"""Fault injection end to end: real processes on loopback at time scale 10.

Each test launches `paper_5uav.toml` (a copy with `after_find = "resume"`, so the UAVs
keep sweeping after a find) with `--kill` / `--freeze`, then checks sim-time outcomes in
the launcher's summary and the recorded events, and prints what it measured: detection
(membership) time, re-partition convergence time, cells covered twice and survivors found.
"""

from __future__ import annotations

import re
from pathlib import Path

from schemas.messages import Detection, Plan

from .conftest import HIDE_S4, RESUME, TIME_SCALE, detection, launch, print_common

UAVS = ["uav1", "uav2", "uav3", "uav4", "uav5"]


def others(*gone: str) -> list[str]:
    return [u for u in UAVS if u not in gone]


def test_kill_one_uav_mid_lawnmower(tmp_path: Path, scenario_copy) -> None:  # type: ignore[no-untyped-def]
    """uav4 (no alert in its cell) dies at t=10 while sweeping: the rest re-partition within a
    second and between them cover all of uav4's cell."""
    path = scenario_copy("paper_5uav.toml", RESUME, stem="kill_one")
    run = launch(path, tmp_path, "fault_kill_one", "--kill", "uav4@10", *HIDE_S4)
    print_common(run, "kill uav4@10")
    rest = others("uav4")

    conv = run.convergence("kill uav4")
    fault = run.fault("kill uav4")
    sim, wall = detection(run, fault, "uav4")
    lost_cells = run.swept_unreported("uav4")
    orig = run.partition().cells_of("uav4")
    covered = run.covered()
    print(
        f"  detection: fault t={fault.message.t:.2f}, lost=uav4 after {sim} sim s "
        f"(worst {wall:.2f}s wall); convergence {conv['converged_s']}s wall"
    )
    print(
        f"  uav4's cell: {len(orig)} cells, {len(orig & covered)} covered at the end; "
        f"{len(lost_cells)} cells uav4 flew but never reported (re-flown by others)"
    )

    assert conv["members"] == rest
    assert conv["converged_s"] is not None and conv["converged_s"] < 1.0, conv
    assert set(sim) == set(rest), f"lost=uav4 seen by {sorted(sim)}"
    assert run.partition_senders(conv["version"]) == set(rest)
    assert orig <= covered, f"uav4's cells never covered: {sorted(orig - covered)}"
    for s in run.doc["survivors"]:
        if s["alerted"]:
            assert s["found"], f"{s['id']} was alerted but not found"
    assert run.doc["end_reason"] in ("coverage_complete", "all_found")


def test_kill_uav_pursuing_an_alert(tmp_path: Path, scenario_copy) -> None:  # type: ignore[no-untyped-def]
    """uav5 dies in WBE before finding s5: the new owner of s5's LKP takes the alert over."""
    # With the shipped s5 (8, 12) bearing 255 and the alert at t=5, uav5 finds s5 about 2 s
    # sim after its WBE start (0.2 s wall): no kill time in between is reliable. In this copy
    # s5 walks from (17.5, 8.5) at 0.3 m/s bearing 225 (still in uav5's cell) and is reported
    # at t=10; uav5 then searches about 15 s sim before it finds s5 (checked without faults),
    # and without uav5 the LKP (15.4, 6.4) is uav4's.
    s5_old = 'id = "s5"\nstart = [8.0, 12.0]\nbearing_deg = 255.0\nspeed = 0.5'
    s5_new = 'id = "s5"\nstart = [17.5, 8.5]\nbearing_deg = 225.0\nspeed = 0.3'
    alert_old = 'alerts = [{ survivor = "s5", t = 5.0 }]'
    alert_new = 'alerts = [{ survivor = "s5", t = 10.0 }]'
    path = scenario_copy(
        "paper_5uav.toml", {**RESUME, s5_old: s5_new, alert_old: alert_new}, stem="kill_wbe"
    )
    run = launch(path, tmp_path, "fault_kill_wbe", "--kill", "uav5@14", "--timeout", "60")
    print_common(run, "kill uav5@14 in WBE")
    fault = run.fault("kill uav5")
    t_kill = fault.message.t

    starts = [r for r in run.events("wbe_start") if "survivor=s5" in r.message.detail]
    before = [r for r in starts if r.message.agent == "uav5" and r.log_ns < fault.log_ns]
    assert before, "uav5 did not start WBE on s5 before the kill"
    early = [
        r
        for r in run.rec.messages(Detection)
        if r.message.survivor == "s5" and r.message.t_seen <= t_kill
    ]
    assert not early, f"s5 was found before the kill: {early[0].message}"
    after = [r for r in starts if r.message.agent != "uav5" and r.log_ns >= fault.log_ns]
    assert after, "nobody took the s5 alert over"
    taker = after[0].message.agent
    m = re.search(r"lkp=\(([-0-9.]+), ([-0-9.]+)\)", after[0].message.detail)
    assert m is not None
    lkp = (float(m.group(1)), float(m.group(2)))
    owner_full = run.partition().owner_at(*lkp)
    owner_new = run.partition(others("uav5")).owner_at(*lkp)
    s5 = run.survivor("s5")
    sim, wall = detection(run, fault, "uav5")
    print(
        f"  uav5 wbe_start t={before[0].message.t:.1f}, kill t={t_kill:.1f}, lost=uav5 after "
        f"{sim} sim s (worst {wall:.2f}s wall); LKP {lkp} owner {owner_full} -> {owner_new}; "
        f"{taker} wbe_start t={after[0].message.t:.1f} ({after[0].message.t - t_kill:.1f}s "
        f"after the kill), s5 found by {s5['found_by']} at t={s5['t_found']}"
    )
    assert owner_full == "uav5"
    assert taker == owner_new
    assert s5["found"] and s5["found_by"] == taker, s5
    assert s5["t_found"] > t_kill
    conv = run.convergence("kill uav5")
    assert conv["members"] == others("uav5") and conv["converged_s"] is not None


def test_kill_two_at_once(tmp_path: Path, scenario_copy) -> None:  # type: ignore[no-untyped-def]
    """uav2 and uav4 die together: the three left agree and still cover everything.

    uav4's kill comes from the scenario's [[faults]] table, uav2's from the command line."""
    path = scenario_copy("paper_5uav.toml", RESUME, stem="kill_two")
    path.write_text(path.read_text() + '\n[[faults]]\nkind = "kill"\nagent = "uav4"\nt = 10.0\n')
    run = launch(path, tmp_path, "fault_kill_two", "--kill", "uav2@10", *HIDE_S4)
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
    d2, w2 = detection(run, f2, "uav2")
    d4, w4 = detection(run, f4, "uav4")
    uncovered = run.all_cells() - run.covered()
    print(
        f"  detection: lost=uav2 after {d2} sim s (worst {w2:.2f}s wall), lost=uav4 after {d4} "
        f"sim s (worst {w4:.2f}s wall); 3-member convergence {conv['converged_s']}s wall; "
        f"uncovered cells {len(uncovered)}"
    )
    assert conv["converged_s"] is not None, conv
    assert run.partition_senders(conv["version"]) == set(rest)
    assert run.doc["end_reason"] in ("all_found", "coverage_complete"), run.doc["end_reason"]
    assert not uncovered, sorted(uncovered)
    assert run.doc["coverage"] == 1.0


def test_kill_first_agent_and_respawn(tmp_path: Path, scenario_copy) -> None:  # type: ignore[no-untyped-def]
    """uav1, whose endpoint the next agents dialled, dies and comes back: the mesh holds, it
    rejoins with the peers' state and does not fly again what was covered before it died."""
    # Killed at t=15, after the UAVs' first coverage flush (1 s wall = 10 s sim after the
    # start): at t=10 nothing uav1 swept has been published yet and the re-fly check is empty.
    respawn = {'id = "uav1"\n': 'id = "uav1"\nrespawn = true\nrespawn_delay = 1.0\n'}
    path = scenario_copy("paper_5uav.toml", {**RESUME, **respawn}, stem="respawn")
    run = launch(path, tmp_path, "fault_respawn", "--kill", "uav1@15", "--timeout", "80")
    print_common(run, "kill uav1@15, respawn after 1 s")
    fault = run.fault("kill uav1")
    t_kill = fault.message.t
    down = run.convergence("kill uav1")
    sim, wall = detection(run, fault, "uav1")
    resp = [r for r in run.events("respawn", "launcher") if r.message.detail == "uav1"]
    assert resp, "the launcher did not respawn uav1"
    rejoin = [r for r in run.events("rejoin", "uav1") if r.log_ns >= resp[0].log_ns]
    up = [c for c in run.doc["convergence"] if "respawn uav1" in c["cause"]]
    back = {a: r for a, r in run.membership("uav1", "back").items() if r.log_ns >= resp[0].log_ns}
    before_kill = run.covered(until_t=t_kill)
    plans = [r.message for r in run.plans("uav1") if r.log_ns >= resp[0].log_ns]
    assert plans, "the restarted uav1 published no plan"
    plan = plans[0]
    assert isinstance(plan, Plan)
    cells = [run.grid.cell_of(x, y) for x, y in plan.waypoints]
    again = [c for c in cells[1:] if c in before_kill]
    refound = [
        r.message
        for r in run.rec.messages(Detection)
        if r.message.uav == "uav1" and r.log_ns >= resp[0].log_ns
    ]
    print(
        f"  lost=uav1 after {sim} sim s (worst {wall:.2f}s wall); 4-member convergence "
        f"{down['converged_s']}s; respawn t={resp[0].message.t:.1f}; rejoin "
        f"{[(round(r.message.t, 1), r.message.detail) for r in rejoin]}; back=uav1 seen by "
        f"{sorted(back)}; 5-member convergence {up[0]['converged_s'] if up else None}s after "
        f"the respawn"
    )
    print(
        f"  first plan after the respawn: t={plan.t:.1f} {plan.mode}, {len(cells)} waypoints, "
        f"{len(again)} in cells covered before the kill ({len(before_kill)} such cells); "
        f"finds by the restarted uav1: {[(d.survivor, round(d.t_seen, 1)) for d in refound]}"
    )

    assert down["members"] == others("uav1")
    assert down["converged_s"] is not None, down
    assert run.partition_senders(down["version"]) == set(others("uav1"))
    assert set(sim) == set(others("uav1")), f"lost=uav1 seen by {sorted(sim)}"
    assert before_kill & run.partition().cells_of("uav1"), "nothing of uav1's cell published"
    assert rejoin, "no rejoin event from the restarted uav1"
    m = re.search(r"state from (\d+) peers", rejoin[0].message.detail)
    assert m is not None and int(m.group(1)) >= 1, rejoin[0].message.detail
    assert up and up[0]["members"] == UAVS, run.doc["convergence"]
    assert up[0]["converged_s"] is not None, up[0]
    assert not again, f"uav1 re-flies {len(again)} cells covered before the kill: {again}"


def test_freeze_one_uav(tmp_path: Path, scenario_copy) -> None:  # type: ignore[no-untyped-def]
    """uav2 is stopped (SIGSTOP) for 3 s wall: declared lost, then back, nothing crashes."""
    path = scenario_copy("paper_5uav.toml", RESUME, stem="freeze")
    run = launch(path, tmp_path, "fault_freeze", "--freeze", "uav2@20+3", "--timeout", "180")
    print_common(run, "freeze uav2@20+3")
    fault = run.fault("freeze uav2")
    resume = run.fault("resume uav2")
    sim, wall = detection(run, fault, "uav2")
    back = {a: r for a, r in run.membership("uav2", "back").items() if r.log_ns >= resume.log_ns}
    down = run.convergence("freeze uav2")
    up = run.convergence("resume uav2")
    back_wall = max(((r.log_ns - resume.log_ns) / 1e9 for r in back.values()), default=None)
    print(
        f"  freeze t={fault.message.t:.1f}, lost=uav2 after {sim} sim s (worst {wall:.2f}s "
        f"wall); resume t={resume.message.t:.1f}, back=uav2 seen by {sorted(back)} "
        f"(worst {back_wall}s wall); convergence down {down['converged_s']}s, "
        f"up {up['converged_s']}s"
    )
    assert set(sim) == set(others("uav2")), f"lost=uav2 seen by {sorted(sim)}"
    assert down["members"] == others("uav2") and down["converged_s"] is not None, down
    split = f"back=uav2 seen by {sorted(back)}; members at the end {run.last_versions()}"
    assert set(back) == set(others("uav2")), split
    assert up["members"] == UAVS and up["converged_s"] is not None, (up, split)
    assert run.doc["end_reason"] != "agent_died"
    assert all(u["alive"] for u in run.doc["uavs"]), run.doc["uavs"]


def test_kill_recorder(tmp_path: Path, scenario_copy) -> None:  # type: ignore[no-untyped-def]
    """The recorder dies: the mission goes on and ends with 0; the file reads up to the kill."""
    path = scenario_copy("paper_5uav.toml", RESUME, stem="kill_rec")
    run = launch(path, tmp_path, "fault_kill_rec", "--kill", "recorder@10", "--timeout", "40")
    d = run.doc
    t_kill = next(f["t"] for f in d["faults"] if f["agent"] == "recorder")
    last = max(r.t for r in run.rec.records)
    print(
        f"\n[kill recorder@10] end {d['end_reason']} at t={d['sim_time']:.1f}s sim; recording "
        f"complete={run.rec.complete}, {len(run.rec.records)} messages, last t={last:.2f} "
        f"(kill at t={t_kill:.2f}), error={run.rec.error}"
    )
    assert d["end_reason"] in ("timeout", "all_found", "coverage_complete"), d["end_reason"]
    assert d["sim_time"] > t_kill + 10
    assert all(u["alive"] for u in d["uavs"])
    assert run.rec.complete is False
    assert run.rec.records
    # Flushed twice a second: at most 0.5 s wall (5 s sim) lost, plus a tick of slack.
    assert t_kill - 0.6 * TIME_SCALE <= last <= t_kill + 0.2 * TIME_SCALE, (last, t_kill)
