"""A mission over sites: network namespaces as hosts, a router each, joined by the radio.

Split the sites apart and heal them; run three sites over lossy, slow links; kill the
launcher and find nothing left behind. Judged from the recording (by the sim times the
agents stamp), the summary, and what is left in the kernel.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from collections import Counter
from pathlib import Path

import pytest
from shapely.geometry import Polygon, box
from shapely.ops import unary_union

from schemas.messages import Alert, Coverage, Detection, Partition
from swarm.evidence.notices import change_text
from swarm.planners.partition import version_of
from swarm.space.coverage import from_runs
from tests.integration.conftest import LAUNCH, agent_pids

from .conftest import RESUME, TIME_SCALE, Live, Run, ends_at, fields, print_common

pytestmark = pytest.mark.skipif(os.geteuid() != 0, reason="sites are network namespaces: root")

UAVS = ["uav1", "uav2", "uav3", "uav4", "uav5"]
# --sites 2 deals the UAVs out in turn: site1 (with the recorder) and site2.
SIDE_A, SIDE_B = ["uav1", "uav3", "uav5"], ["uav2", "uav4"]
SPLIT_AT, SPLIT_S = 8.0, 5.0
SPLIT_END = 200.0
# The bound: after the heal, all five agree within 2 wall s.
HEAL_AGREE_S = 2.0


def sites_line(live: Live) -> dict[str, str]:
    """Site id -> its namespace, from the launcher's `sites:` console line."""
    k = live.wait_line("sites: ")
    return dict(re.findall(r"(site\d+) \([0-9.]+, netns (\S+)\)", live.lines[k]))


def split_window(run: Run) -> tuple[float, float]:
    return run.fault("split").message.t, run.fault("heal split").message.t


def partitions(run: Run, members: list[str]) -> dict[str, Partition]:
    """Each UAV's first Partition of exactly `members`."""
    want = version_of(members)
    out: dict[str, Partition] = {}
    for r in sorted(run.rec.messages(Partition), key=lambda r: r.message.t):
        m = r.message
        if isinstance(m, Partition) and m.version == want and m.uav not in out:
            out[m.uav] = m
    return out


def test_two_sites_split_then_heal(tmp_path: Path, scenario_copy) -> None:  # type: ignore[no-untyped-def]
    """The links between two sites are cut for 5 s wall: each side re-partitions the whole
    area among the UAVs it can hear and searches all of it, the far side's detections reach
    the recorder once the split heals (exactly once), all five agree within 2 s of the heal,
    and every alerted survivor is found."""
    path = scenario_copy("paper_5uav.toml", {**RESUME, **ends_at(SPLIT_END)}, stem="split5")
    split = f"{SPLIT_AT:g}+{SPLIT_S:g}"
    with Live(path, tmp_path, "fault_split", "--sites", "2", "--split", split) as live:
        sites = sites_line(live)
        run = live.finish()
    print_common(run, f"sites 2, split {split}")
    t0, t1 = split_window(run)
    sc = run.scenario
    area = box(0, 0, sc.environment.width, sc.environment.height)
    layout = {s["id"]: s["agents"] for s in run.doc["sites"]["sites"]}
    assert set(sites) == {"site1", "site2"} and "recorder" in layout["site1"]
    assert [u for u in layout["site1"] if u in UAVS] == SIDE_A, layout
    assert [u for u in layout["site2"] if u in UAVS] == SIDE_B, layout

    # Each side took up a partition of exactly its own UAVs, during the split, and that
    # partition's cells (as each UAV published its own) tile the whole area.
    for side in (SIDE_A, SIDE_B):
        got = partitions(run, side)
        assert set(got) == set(side), (side, sorted(got))
        assert all(t0 <= p.t <= t1 for p in got.values()), {u: p.t for u, p in got.items()}
        assert sum(p.cells for p in got.values()) == run.grid.nx * run.grid.ny
        union = unary_union([Polygon(p.polygon) for p in got.values()])
        assert union.symmetric_difference(area).area < 1e-6, union.area
        print(
            f"  side {','.join(side)}: partition at t="
            + ", ".join(f"{u} {p.t:.1f}" for u, p in sorted(got.items()))
        )
    # The summary says so too: the two disjoint partitions, then the whole one again.
    changes = [(c["t"], c["uav"], c["members"]) for c in run.doc["partition_changes"]]
    for side in (SIDE_A, SIDE_B):
        assert {u for t, u, m in changes if m == side and t0 <= t <= t1} == set(side)
    assert {u for t, u, m in changes if m == UAVS and t > t1} == set(UAVS), changes

    # Each side searched the other side's cells too (the safe split brain).
    whole = run.partition(UAVS)
    for side, other in ((SIDE_A, SIDE_B), (SIDE_B, SIDE_A)):
        theirs = set().union(*(set(whole.cells_of(u)) for u in other))
        flown = {
            c
            for r in run.rec.messages(Coverage)
            if isinstance(m := r.message, Coverage) and m.uav in side and t0 <= m.t <= t1
            for c in from_runs(m.runs)
        }
        print(f"  side {','.join(side)} covered {len(flown & theirs)} cells of the other's")
        assert flown & theirs, f"{side} never searched {other}'s cells during the split"

    # After the heal, all five agree within 2 s (by the sim times on their partitions and
    # heartbeats), and end on the whole team's partition.
    heal = run.convergence("heal split")
    assert heal["members"] == UAVS and heal["converged_s"] is not None, heal
    print(f"  heal: all five agree {heal['converged_s']} s wall after it")
    assert heal["converged_s"] <= HEAL_AGREE_S, heal
    assert run.convergence("split")["converged_s"] is not None

    # Every alerted survivor is found.
    alerted = {r.message.survivor for r in run.rec.messages(Alert) if isinstance(r.message, Alert)}
    assert alerted and all(run.survivor(s)["found"] for s in alerted), run.doc["survivors"]

    # Detections: both sides', site2's made while it was cut off from the recorder's site
    # among them; each exactly once in the recording and in the summary.
    dets = [r.message for r in run.rec.messages(Detection) if isinstance(r.message, Detection)]
    keys = Counter((d.uav, d.survivor, d.t_seen) for d in dets)
    assert all(n == 1 for n in keys.values()), keys
    summ = Counter((d["uav"], d["survivor"], round(d["t_seen"], 3)) for d in run.doc["detections"])
    assert summ == Counter((u, s, round(t, 3)) for u, s, t in keys), (summ, keys)
    far = [d for d in dets if d.uav in SIDE_B and t0 <= d.t_seen <= t1]
    print(f"  detections: {sorted(keys)}; site2's during the split: {far}")
    assert any(d.uav in SIDE_A for d in dets) and far, sorted(keys)
    assert run.doc["end_reason"] == "timeout"


def alert_to_plan(run: Run) -> dict[str, float]:
    """Per alerted survivor, sim s from the alert's t to the first wbe_start for it."""
    alerts = {
        r.message.survivor: r.message.t
        for r in sorted(run.rec.messages(Alert), key=lambda r: -r.message.t)
        if isinstance(r.message, Alert)
    }
    out: dict[str, float] = {}
    for r in run.events("wbe_start"):
        sid = fields(r.message.detail).get("survivor")
        if sid in alerts and sid not in out:
            out[sid] = round(r.message.t - alerts[sid], 3)
    return out


def false_losses(run: Run) -> list[str]:
    """Membership losses in a mission with no fault: each one is false."""
    return [
        f"{r.message.uav} t={r.message.t:.1f} {change_text(r.message)}"
        for r in run.changes()
        if r.message.lost
    ]


def test_three_sites_over_lossy_slow_links_complete(tmp_path: Path, scenario_copy) -> None:  # type: ignore[no-untyped-def]
    """Three sites whose links delay 50 ms (+-10) and lose 5 % of packets, every link TLS:
    the mission still ends by itself, every alerted survivor is found, and the radio really
    lost packets."""
    path = scenario_copy("paper_5uav.toml", RESUME, stem="netem3")
    link = "delay 50ms 10ms loss 5%"
    flags = ("--sites", "3", "--link", link, "--secure")
    with Live(path, tmp_path, "sites_netem", *flags) as live:
        run = live.finish()
    print_common(run, f"sites 3, links {link}, mutual TLS")
    assert run.doc["secure"] is not None
    radio = run.doc["sites"]["radio"]
    print(f"  radio: {radio}; alert to WBE plan (sim s): {alert_to_plan(run)}")
    print(f"  false losses: {false_losses(run)}")
    assert radio["link"] == {"delay_ms": 50.0, "jitter_ms": 10.0, "loss": 0.05, "duplicate": 0.0}
    counts = radio["radio"]
    assert counts["carried"] > 500 and counts["lost"] > 0, counts
    assert 0.02 < counts["lost"] / (counts["carried"] + counts["lost"]) < 0.10, counts
    assert run.doc["end_reason"] in ("coverage_complete", "all_found"), run.doc["end_reason"]
    alerted = [s for s in run.doc["survivors"] if s["alerted"]]
    assert alerted and all(s["found"] for s in alerted), run.doc["survivors"]
    assert set(alert_to_plan(run)) == {s["id"] for s in alerted}


def test_shipped_sites_scenario_pins_agents_and_splits_named_sides(tmp_path: Path) -> None:
    """launch/paper_5uav_sites.toml: its [[sites]] pin the agents, its `link` impairs the
    links and its split fault cuts "base" from "forward"; the mission ends by itself."""
    with Live(LAUNCH / "paper_5uav_sites.toml", tmp_path, "sites_shipped") as live:
        run = live.finish()
    print_common(run, "launch/paper_5uav_sites.toml")
    pinned = {s.id: s.agents for s in run.scenario.sites}
    got = {s["id"]: s["agents"] for s in run.doc["sites"]["sites"]}
    assert got == {"base": ["recorder", *pinned["base"]], "forward": pinned["forward"]}, got
    assert run.doc["sites"]["link"] == run.scenario.link
    assert run.doc["sites"]["radio"]["radio"]["lost"] > 0
    (split,) = [f for f in run.doc["faults"] if f["kind"] == "split"]
    assert split["sides"] == [["base"], ["forward"]], split
    assert run.fault("split base|forward").message.t >= 8.0
    # Over lossy links too, both sides' partitions reach the summary (the far side's after
    # the heal, from its publishers' caches).
    sets = {tuple(c["members"]) for c in run.doc["partition_changes"]}
    assert {("uav1", "uav3", "uav5"), ("uav2", "uav4")} <= sets, sets
    assert run.doc["end_reason"] in ("coverage_complete", "all_found", "all_idle"), run.doc
    alerted = [s for s in run.doc["survivors"] if s["alerted"]]
    assert alerted and all(s["found"] for s in alerted), run.doc["survivors"]


def leftovers(namespaces: list[str]) -> list[str]:
    """What is left of the sites: their namespaces and the root's TUN (rt<tag>r)."""
    ns = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    links = subprocess.run(["ip", "-o", "link"], capture_output=True, text=True).stdout
    tags = {n.removeprefix("sar").rsplit("s", 1)[0] for n in namespaces}
    left = [n for n in namespaces if n in ns.split()]
    return left + [f"rt{t}r" for t in tags if f"rt{t}r:" in links]


def test_nothing_left_after_the_launcher_is_killed(tmp_path: Path, scenario_copy) -> None:  # type: ignore[no-untyped-def]
    """SIGKILL the launcher mid-mission: the agents fly on to the mission's end and the radio
    carries them, then every namespace and interface of the sites is gone, and so is every
    process of the mission."""
    path = scenario_copy("paper_5uav.toml", ends_at(80.0), stem="orphan")
    with Live(path, tmp_path, "sites_orphan", "--sites", "2") as live:
        names = list(sites_line(live).values())
        live.wait_line("alerts:")
        assert not leftovers([]) and leftovers(names) == names + [
            f"rt{names[0].removeprefix('sar').rsplit('s', 1)[0]}r"
        ]
        os.kill(live.proc.pid, signal.SIGKILL)
        live.proc.wait(timeout=10)
        mission = live.mission
        # The mission ends at t=80 (8 s wall at time scale 10) and the agents linger a
        # few seconds: wait for the radio to clean up, with room to spare.
        deadline = time.monotonic() + 80 / TIME_SCALE + 60.0
        while leftovers(names) and time.monotonic() < deadline:
            time.sleep(0.5)  # polling the kernel: there is nothing to wait on
        assert not leftovers(names), leftovers(names)
        assert not agent_pids(mission), agent_pids(mission)
        assert not radios(names), radios(names)


def radios(namespaces: list[str]) -> list[int]:
    """PIDs of the radio processes of these sites (their command line names the tag)."""
    tags = {n.removeprefix("sar").rsplit("s", 1)[0] for n in namespaces}
    out = []
    for proc in Path("/proc").iterdir():
        try:
            cmd = (proc / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"agents.network.radio" in cmd and any(t.encode() in cmd for t in tags):
            out.append(int(proc.name))
    return out


def test_the_radio_dying_ends_the_mission_and_leaves_nothing(tmp_path: Path, scenario_copy) -> None:  # type: ignore[no-untyped-def]
    """SIGKILL the radio: no site can reach another any more, so the launcher ends the
    mission with exit 1 naming the radio, and removes the sites itself."""
    path = scenario_copy("paper_5uav.toml", ends_at(300.0), stem="radio_dies")
    with Live(path, tmp_path, "sites_radio", "--sites", "2") as live:
        names = list(sites_line(live).values())
        live.wait_line("alerts:")
        (radio,) = radios(names)
        os.kill(radio, signal.SIGKILL)
        rc = live.proc.wait(timeout=60)
        live.reader.join(timeout=10)
    out = "\n".join(live.lines)
    assert rc == 1, out
    assert "the sites' radio died" in out, out
    assert not leftovers(names), leftovers(names)
    assert not agent_pids(live.mission), agent_pids(live.mission)
