"""`swarm launch` end to end: real processes over Zenoh on loopback.

Assertions are about sim-time outcomes and published events, with generous
wall timeouts, never about wall-clock luck.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from agents.runtime.node import free_port
from schemas.messages import Alert, Detection
from swarm.planners.partition import compute
from swarm.space.grid import grid_of
from swarm_cli.main import load_scenario

from .conftest import (
    LAUNCH,
    ROOT,
    Tap,
    agent_pids,
    run_launch,
    start_launch,
    swarm_cmd,
    verified,
    wait_for_agents,
)


def settled_reason(doc: dict) -> str:  # type: ignore[type-arg]
    """What a mission that ended by itself must call its end, from the summary's own rows."""
    if all(s["found"] for s in doc["survivors"]):
        return "all_found"
    assert all(u["final_mode"] == "done" for u in doc["uavs"] if u["alive"]), doc["uavs"]
    return "coverage_complete" if doc["coverage"] >= 0.99 else "all_idle"


def _launch_tapped(path: Path, tmp_path: Path, name: str) -> tuple[dict, Tap]:  # type: ignore[type-arg]
    """Launch a mission at time scale 20 with a Tap listening on the bus; its summary and
    what the Tap heard."""
    mission = f"{name}_{os.getpid()}"
    ep = f"tcp/127.0.0.1:{free_port()}"
    listener = Tap(mission, ep)
    try:
        doc, _ = run_launch(
            path, tmp_path, "--time-scale", "20", "--mission", mission, "--listen", ep
        )
    finally:
        time.sleep(0.2)
        listener.close()
    return doc, listener


@pytest.mark.parametrize("name", ["paper_3uav", "paper_4uav", "paper_5uav"])
def test_paper_team_missions(name: str, tmp_path: Path) -> None:
    path = LAUNCH / f"{name}.toml"
    sc = load_scenario(path)
    doc, listener = _launch_tapped(path, tmp_path, name)
    part = compute(grid_of(sc), {u.id: u.home for u in sc.uavs})
    alerted = {s["id"]: s for s in doc["survivors"] if s["alerted"]}
    scheduled = {a.survivor for o in sc.observers for a in o.alerts}
    assert set(alerted) == scheduled
    print(f"\n{name}: end {doc['end_reason']} at t={doc['sim_time']}s, wall {doc['wall_time']}s")
    for sid, s in alerted.items():
        lkp = next(a.lkp for a in listener.messages(Alert) if a.survivor == sid)
        owner = part.owner_at(*lkp)
        print(f"  {sid}: alert t={s['t_alert']}, found by {s['found_by']} at t={s['t_found']}")
        assert s["found"], f"{sid} was alerted but not found"
        assert s["found_by"] == owner, f"{sid}: LKP in {owner}'s cell, found by {s['found_by']}"
        assert s["t_found"] > s["t_alert"]
    # The summary agrees with what the UAV processes published.
    published = {}
    for d in listener.messages(Detection):
        if d.survivor not in published or d.t_seen < published[d.survivor].t_seen:
            published[d.survivor] = d
    for s in doc["survivors"]:
        if s["found"]:
            assert published[s["id"]].uav == s["found_by"]
            assert abs(published[s["id"]].t_seen - s["t_found"]) < 1e-3
        else:
            assert s["id"] not in published
    assert doc["end_reason"] == settled_reason(doc), doc["coverage"]
    assert [p["members"] for p in doc["partitions"]] == [[u.id for u in sc.uavs]]
    assert all(u["alive"] for u in doc["uavs"])


def test_pmap_team_mission(tmp_path: Path) -> None:
    """The paper's team under pmap, as processes: every survivor found, the UAVs of the
    alerted cells searched by probability and published those plans."""
    from schemas.messages import Event, Plan

    path = LAUNCH / "paper_5uav_pmap.toml"
    sc = load_scenario(path)
    doc, listener = _launch_tapped(path, tmp_path, "pmap")
    print(f"\npmap: end {doc['end_reason']} at t={doc['sim_time']}s")
    assert doc["end_reason"] == "all_found", doc["survivors"]
    assert {s["id"] for s in doc["survivors"] if s["found"]} == {v.id for v in sc.survivors}
    starts = [e for e in listener.messages(Event) if e.kind == "pmap_start"]
    assert {e.agent for e in starts} >= {"uav1", "uav3", "uav5"}  # the alerted cells' UAVs
    assert any(p.mode == "pmap" for p in listener.messages(Plan))


def test_table2_wbe_beats_lawnmower(tmp_path: Path, scenario_copy) -> None:  # type: ignore[no-untyped-def]
    times = {}
    for strategy in ("wbe", "lawnmower"):
        path = scenario_copy(
            "table2_18m_v06.toml",
            {'strategy = "wbe"': f'strategy = "{strategy}"'},
            stem=f"t2_{strategy}_{os.getpid()}",
        )
        doc, _ = run_launch(path, tmp_path, "--time-scale", "100")
        (s1,) = doc["survivors"]
        assert s1["found"], f"{strategy} did not find the survivor: {doc}"
        times[strategy] = s1["t_found"]
    print(
        f"\nTable 2, 18 x 18 m, 0.6 m/s: T_W = {times['wbe']:.1f} s, "
        f"T_L = {times['lawnmower']:.1f} s (paper: 173 vs 624)"
    )
    assert times["wbe"] < times["lawnmower"]


def test_two_missions_side_by_side_do_not_mix(tmp_path: Path) -> None:
    a = f"iso_a_{os.getpid()}"
    b = f"iso_b_{os.getpid()}"
    procs = {}
    for mission, scen in ((a, "paper_3uav"), (b, "paper_4uav")):
        procs[mission] = start_launch(
            LAUNCH / f"{scen}.toml", tmp_path / mission, mission, time_scale=20.0
        )
    for p in procs.values():
        text, _ = p.communicate(timeout=240)
        assert p.returncode == 0, text
    sa = json.loads((tmp_path / a / "s.json").read_text())
    sb = json.loads((tmp_path / b / "s.json").read_text())
    verified(sa["recording"])
    verified(sb["recording"])
    # Both rosters use uav1..uav3; mixing would show foreign members or foreign finds.
    assert [p["members"] for p in sa["partitions"]] == [["uav1", "uav2", "uav3"]]
    assert [p["members"] for p in sb["partitions"]] == [["uav1", "uav2", "uav3", "uav4"]]
    assert {s["id"] for s in sa["survivors"]} == {"s1", "s2", "s3"}
    assert sa["mission"] == a and sb["mission"] == b
    for doc in (sa, sb):
        assert all(s["found"] for s in doc["survivors"] if s["alerted"])


def test_sigint_stops_everything(tmp_path: Path, scenario_copy) -> None:  # type: ignore[no-untyped-def]
    mission = f"sigint_{os.getpid()}"
    path = scenario_copy("paper_5uav.toml", {"timeout = 300.0": "timeout = 3000.0"})
    p = start_launch(path, tmp_path, mission)
    wait_for_agents(mission, 16)  # 13 agents, the recorder and 2 routers
    # Let the mission get going (the launcher hands out the epoch once all are up).
    time.sleep(3.0)
    p.send_signal(signal.SIGINT)
    text, _ = p.communicate(timeout=30)
    assert p.returncode == 130, text
    assert "interrupted" in text
    deadline = time.monotonic() + 10
    while agent_pids(mission) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert agent_pids(mission) == []
    doc = json.loads((tmp_path / "s.json").read_text())
    assert doc["end_reason"] == "interrupted"
    verified(doc["recording"])


def test_bad_scenario_exits_2(scenario_copy) -> None:  # type: ignore[no-untyped-def]
    path = scenario_copy("paper_3uav.toml", {"speed = 1.5": "speed = -1.5"})
    p = subprocess.run(
        swarm_cmd("launch", str(path)), capture_output=True, text=True, cwd=ROOT, timeout=60
    )
    assert p.returncode == 2
    assert "uavs[0].speed" in p.stderr


def test_external_agent_joins_through_the_first_router(tmp_path: Path) -> None:
    """docs/transport.md's multi-host recipe on loopback: obs1 is started by hand, not by launch,
    and dials the first router's extra listener."""
    mission = f"ext_{os.getpid()}"
    ep = f"tcp/127.0.0.1:{free_port()}"
    path = LAUNCH / "paper_3uav.toml"
    obs = subprocess.Popen(
        swarm_cmd(
            "agent",
            "observer",
            "--scenario",
            str(path),
            "--id",
            "obs1",
            "--mission",
            mission,
            "--connect",
            ep,
        ),
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        doc, proc = run_launch(
            path,
            tmp_path,
            "--time-scale",
            "20",
            "--mission",
            mission,
            "--listen",
            ep,
            "--external",
            "obs1",
        )
    finally:
        obs.send_signal(signal.SIGTERM)
        _, err = obs.communicate(timeout=10)
    assert obs.returncode == 0, err
    s1 = next(s for s in doc["survivors"] if s["id"] == "s1")
    assert s1["alerted"] and s1["found"] and s1["found_by"] == "uav1"
    assert "waiting for external agents: obs1" in proc.stdout
