"""No single point of failure: kill either router, or the launcher, mid-mission.

The mission runs `paper_5uav.toml` (a copy with `after_find = "resume"`) at time
scale 10 on two routers. Judged by the recording, an independent observer: which
UAVs ever declared a peer lost, which partitions were published, and whether
every alerted survivor was found.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

from swarm.tools import recording as fmt
from swarm.tools.inspect import outcome
from tests.integration.conftest import agent_pids, start_launch, wait_for_agents

from .conftest import RESUME, TIME_SCALE, launch, print_common

UAVS = ["uav1", "uav2", "uav3", "uav4", "uav5"]
# 5 UAVs, 5 survivors, 3 observers, the recorder and 2 routers.
AGENTS = 16


@pytest.mark.parametrize("router", ["router1", "router2"])
def test_kill_a_router_costs_no_repartition(tmp_path: Path, scenario_copy, router: str) -> None:  # type: ignore[no-untyped-def]
    """A router dies at t=8 (before the alerts at t=10..): its clients fail over to the other
    router, nobody is judged lost, and every alerted survivor is still found."""
    # The shipped alerts come at t=5; later ones go out after the failover.
    path = scenario_copy(
        "paper_5uav.toml", {**RESUME, "t = 5.0": "t = 12.0"}, stem=f"kill_{router}"
    )
    run = launch(path, tmp_path, f"fault_{router}", "--kill", f"{router}@8", "--timeout", "90")
    print_common(run, f"kill {router}@8")
    fault = run.fault(f"kill {router}")
    lost = [r for r in run.events("membership") if "lost=" in r.message.detail]
    versions = {r.message.version for r in run.rec.records if r.schema == "Partition"}
    gaps = pose_gaps(run.rec, fault.log_ns)
    print(
        f"  {router} killed at t={fault.message.t:.1f}; membership losses {len(lost)}; "
        f"partition versions {len(versions)}; worst pose gap around the kill per UAV (wall s): "
        + ", ".join(f"{u} {g:.3f}" for u, g in sorted(gaps.items()))
    )
    assert not lost, [r.message for r in lost]
    assert len(versions) == 1, versions
    # Every UAV is heard again after the kill, through the other router.
    assert set(gaps) == set(UAVS), gaps
    alerted = [s for s in run.doc["survivors"] if s["alerted"]]
    assert alerted, "no survivor was alerted"
    for s in alerted:
        assert s["found"], f"{s['id']} was alerted but not found"
    assert run.doc["end_reason"] != "agent_died"


def pose_gaps(rec: fmt.Recording, t_ns: int) -> dict[str, float]:
    """Per UAV, the longest wall gap between two of its poses at the recorder within 2 s
    after `t_ns` (its failover, as the recorder saw it); only UAVs heard after `t_ns`."""
    by_uav: dict[str, list[int]] = {}
    for r in rec.records:
        if r.schema == "Pose" and r.log_ns >= t_ns - 200_000_000:
            by_uav.setdefault(r.message.uav, []).append(r.log_ns)
    out = {}
    for uav, times in by_uav.items():
        times.sort()
        window = [t for t in times if t <= t_ns + 2_000_000_000]
        if any(t > t_ns for t in times):
            steps = [b - a for a, b in zip(window, window[1:], strict=False)]
            out[uav] = max(steps, default=0) / 1e9
    return out


def test_kill_the_launcher_the_mission_completes(tmp_path: Path, scenario_copy) -> None:  # type: ignore[no-untyped-def]
    """SIGKILL the launcher at about t=8: the agents carry on to the mission's end (t=60),
    then stop by themselves; the recording is complete and every alerted survivor found."""
    path = scenario_copy(
        "paper_5uav.toml", {**RESUME, "t = 5.0": "t = 12.0"}, stem="kill_launcher"
    )
    mission = f"fault_launcher_{os.getpid()}"
    proc = start_launch(path, tmp_path, mission, "--timeout", "60", time_scale=TIME_SCALE)
    try:
        wait_for_agents(mission, AGENTS)
        assert proc.stdout is not None
        # The Start is out once the launcher reports the first sim-time line.
        deadline = time.monotonic() + 60
        for line in proc.stdout:
            if line.startswith("t=") or time.monotonic() > deadline:
                break
        time.sleep(0.8)  # t is about 8 at time scale 10
        killed = time.monotonic()
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        deadline = time.monotonic() + 60
        while agent_pids(mission) and time.monotonic() < deadline:
            time.sleep(0.2)
        left = agent_pids(mission)
        took = time.monotonic() - killed
    finally:
        for pid in agent_pids(mission):
            os.kill(pid, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()
    mcap = next(tmp_path.glob("*.mcap"))
    with mcap.open("rb") as f:
        rec = fmt.read(f)
    reduced = outcome(rec)
    last = max(r.t for r in rec.records)
    rows = reduced.survivors()
    print(
        f"\n[kill launcher] agents gone {took:.1f}s wall after the kill; recording complete="
        f"{rec.complete}, {len(rec.records)} messages, last t={last:.1f}; "
        + ", ".join(f"{s.id}:{'found' if s.found else '-'}" for s in rows if s.alerted)
    )
    assert left == [], f"agents still running {took:.0f}s after the kill: {left}"
    assert rec.complete, rec.error
    assert last >= 58.0, last
    alerted = [s for s in rows if s.alerted]
    assert alerted, "no survivor was alerted"
    for s in alerted:
        assert s.found, f"{s.id} was alerted but not found"
