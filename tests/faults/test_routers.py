"""No single point of failure: kill either router, or the launcher, mid-mission.

The mission runs `paper_5uav.toml` (a copy with `after_find = "resume"` and a fixed end)
at time scale 10 on two routers. Judged by the recording, an independent observer: which
UAVs ever declared a peer lost, which partitions were published, whether the UAVs' poses
kept coming, and whether every alerted survivor was found.
"""

from __future__ import annotations

import os
import re
import signal
import time
from pathlib import Path

import pytest

from agents.runtime.common import LINGER_S
from mcapio import recording as fmt
from schemas.messages import Pose
from swarm.tools.inspect import outcome
from tests.integration.conftest import agent_pids

from .conftest import (
    LEASE_S,
    POSE_S,
    RESUME,
    TIME_SCALE,
    Live,
    assert_agreement,
    assert_killed,
    assert_timeout_end,
    ends_at,
    print_common,
)

UAVS = ["uav1", "uav2", "uav3", "uav4", "uav5"]
# The shipped alerts come at t=5; later ones go out after the failover (or the launcher's end).
LATE_ALERTS = {"t = 5.0": "t = 12.0"}


@pytest.mark.parametrize("router", ["router1", "router2"])
def test_kill_a_router_costs_no_repartition(tmp_path: Path, scenario_copy, router: str) -> None:  # type: ignore[no-untyped-def]
    """A router dies at t=8 (before the alerts at t=12): its clients fail over to the other
    router, nobody is judged lost, no UAV goes unheard for a lease, and every alerted
    survivor is still found."""
    end = 90.0
    path = scenario_copy(
        "paper_5uav.toml", {**RESUME, **LATE_ALERTS, **ends_at(end)}, stem=f"kill_{router}"
    )
    with Live(path, tmp_path, f"fault_{router}", "--kill", f"{router}@8") as live:
        live.watch(router)
        run = live.finish()
    print_common(run, f"kill {router}@8")
    fault = run.fault(f"kill {router}")
    t_dead = assert_killed(run, router, fault)
    lost = [r for r in run.changes() if r.message.lost]
    versions = {r.message.version for r in run.rec.records if r.schema == "Partition"}
    gaps = pose_gaps(run.rec, t_dead, 2 * LEASE_S * TIME_SCALE)
    print(
        f"  {router} killed at t={fault.message.t:.1f} (dead t={t_dead:.1f}); membership losses "
        f"{len(lost)}; partition versions {len(versions)}; longest gap between a UAV's poses "
        f"around the kill (wall s): " + ", ".join(f"{u} {g:.3f}" for u, g in sorted(gaps.items()))
    )
    assert_timeout_end(run, end)
    assert not lost, [r.message for r in lost]
    assert len(versions) == 1, versions
    # Every UAV is heard on after the kill, through the other router, with no silence near a
    # lease: a router would have expired a client that quiet.
    assert set(gaps) == set(UAVS), gaps
    assert max(gaps.values()) < LEASE_S, gaps
    alerted = [s for s in run.doc["survivors"] if s["alerted"]]
    assert alerted, "no survivor was alerted"
    for s in alerted:
        assert s["found"], f"{s['id']} was alerted but not found"
    assert_agreement(run, UAVS)


def pose_gaps(rec: fmt.Recording, t: float, span: float) -> dict[str, float]:
    """Per UAV, the longest gap, in wall seconds, between two of its recorded poses made
    within `span` sim seconds either side of sim time `t` (poses it made but that were lost
    show as gaps); only UAVs with a pose made after `t`."""
    by_uav: dict[str, list[float]] = {}
    for r in rec.messages(Pose):
        m = r.message
        if isinstance(m, Pose) and t - span <= m.t <= t + span:
            by_uav.setdefault(m.uav, []).append(m.t)
    out = {}
    for uav, times in by_uav.items():
        times.sort()
        if times[-1] > t:
            steps = [b - a for a, b in zip(times, times[1:], strict=False)]
            out[uav] = max(steps, default=POSE_S * TIME_SCALE) / TIME_SCALE
    return out


def test_kill_the_launcher_the_mission_completes(tmp_path: Path, scenario_copy) -> None:  # type: ignore[no-untyped-def]
    """SIGKILL the launcher once it is mid-mission (right after its own fault at t=8 fired):
    the agents carry on to the mission's end (t=60), then stop by themselves; the recording
    is complete and every alerted survivor found."""
    end = 60.0
    path = scenario_copy(
        "paper_5uav.toml", {**RESUME, **LATE_ALERTS, **ends_at(end)}, stem="kill_launcher"
    )
    # s4 is never alerted: its kill at t=8 is only the launcher's sign of being mid-mission.
    live = Live(path, tmp_path, "fault_launcher", "--kill", "s4@8")
    mission = live.mission
    try:
        with live:
            k = live.wait_line("launcher injects kill s4")
            m = re.match(r"t=\s*([0-9.]+)", live.lines[k])
            assert m is not None, live.lines[k]
            t_kill = float(m.group(1))
            live.proc.send_signal(signal.SIGKILL)
            killed = time.monotonic()
            live.proc.wait(timeout=10)
            # They stop at the mission's end, the routers and the recorder LINGER_S later,
            # each within a second's sleep and a session close of it.
            budget = (end - t_kill) / TIME_SCALE + LINGER_S + 10 * LEASE_S
            while agent_pids(mission) and time.monotonic() - killed < budget:
                time.sleep(0.2)  # polling /proc: there is nothing to wait on
            left = agent_pids(mission)
            took = time.monotonic() - killed
    finally:
        for pid in agent_pids(mission):
            os.kill(pid, signal.SIGKILL)
    mcap = next(live.out.glob("*.mcap"))
    with mcap.open("rb") as f:
        rec = fmt.read(f)
    reduced = outcome(rec)
    # The UAVs' own last words (the recorder's derived /scene goes on while it lingers).
    last = max(r.message.t for r in rec.messages(Pose) if isinstance(r.message, Pose))
    rows = reduced.survivors()
    print(
        f"\n[kill launcher at t={t_kill:.1f}] agents gone {took:.1f}s wall after the kill "
        f"(budget {budget:.1f}s); recording complete={rec.complete}, {len(rec.records)} "
        f"messages, last UAV pose t={last:.1f}; "
        + ", ".join(f"{s.id}:{'found' if s.found else '-'}" for s in rows if s.alerted)
    )
    assert left == [], f"agents still running {took:.0f}s after the kill: {left}"
    # They did not stop when the launcher died: they flew on to the end.
    assert took >= (end - t_kill) / TIME_SCALE - LEASE_S, took
    assert rec.complete, rec.error
    assert last >= end - 2 * POSE_S * TIME_SCALE, last
    alerted = [s for s in rows if s.alerted]
    assert alerted, "no survivor was alerted"
    for s in alerted:
        assert s.found, f"{s.id} was alerted but not found"
        assert s.t_alert is not None and s.t_alert > t_kill, s
