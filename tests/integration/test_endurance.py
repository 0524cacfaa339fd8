"""No cell left unsearched while a UAV can fly: real processes, judged from the recording.

A lost UAV's cells get searched (the paper mission with uav2 killed finds uav2's
survivor), and a UAV on a low battery leaves, is split out at once, and the others
cover its cells.
"""

from __future__ import annotations

from pathlib import Path

from schemas.messages import Coverage, Event, Leave, MembershipChange
from swarm.planners.partition import compute
from swarm.space.coverage import from_runs
from swarm.space.grid import grid_of
from swarm_cli.main import load_scenario

from .conftest import LAUNCH, run_launch
from .test_launch import settled_reason
from .test_recording import read_file

TEAM = {"uav1": (0.0, 0.0), "uav2": (0.0, 19.0), "uav3": (19.0, 19.0)}


def test_a_killed_uavs_survivor_is_still_found(tmp_path: Path) -> None:
    """The issue's case: uav2 killed at t = 5; its cell's survivor s2 is found anyway."""
    doc, _ = run_launch(LAUNCH / "paper_5uav.toml", tmp_path, "--kill", "uav2@5", "--no-report")
    rows = {s["id"]: s for s in doc["survivors"]}
    print(f"\nkill uav2@5: {doc['end_reason']} at t={doc['sim_time']}, s2 {rows['s2']}")
    assert rows["s2"]["found"] and rows["s2"]["found_by"] != "uav2", rows["s2"]
    assert all(s["found"] for s in doc["survivors"] if s["alerted"])
    assert doc["end_reason"] == settled_reason(doc)


def test_a_uav_on_a_low_battery_leaves_and_the_others_cover_its_cells(tmp_path: Path) -> None:
    uavs = "".join(
        f'[[uavs]]\nid = "{u}"\nhome = [{x}, {y}]\nspeed = 1.5\n'
        + ("endurance = 40.0\nreserve = 0.25\n" if u == "uav2" else "")
        for u, (x, y) in TEAM.items()
    )
    path = tmp_path / "leave.toml"
    path.write_text(
        f"time_scale = 10.0\ntimeout = 400.0\n[environment]\nwidth = 20.0\nheight = 20.0\n"
        f"cell = 1.0\n{uavs}"
    )
    sc = load_scenario(path)
    doc, proc = run_launch(path, tmp_path, "--no-report")
    rec = read_file(doc["recording"])
    leaves = [r.message for r in rec.messages(Leave)]
    assert [m.uav for m in leaves] == ["uav2"], leaves
    t_leave = leaves[0].t
    # uav2 turned home with the way home and its 10 s reserve still in hand.
    assert t_leave < 40.0 - 10.0, t_leave
    # The others split the area between them at once: no timeout, no loss declared.
    lease_sim = 1.0 * sc.time_scale  # the default lease, 1 wall s, in sim s
    for peer in ("uav1", "uav3"):
        rep = [
            r.message
            for r in rec.messages(Event)
            if r.message.agent == peer and r.message.kind == "repartition"
        ]
        assert rep and rep[0].detail.startswith("3->2"), rep
        print(f"{peer} re-partitions {rep[0].t - t_leave:.2f} sim s after the leave")
        assert t_leave <= rep[0].t < t_leave + lease_sim / 2
    lost = [r.message for r in rec.messages(MembershipChange)]
    assert not lost, lost
    # Every cell of uav2's own Voronoi cell was covered by the end, most by the others.
    grid = grid_of(sc)
    theirs = compute(grid, TEAM).cells_of("uav2")
    by: dict[str, set[tuple[int, int]]] = {u: set() for u in TEAM}
    for r in rec.messages(Coverage):
        by[r.message.uav] |= from_runs(r.message.runs)
    assert theirs <= by["uav1"] | by["uav2"] | by["uav3"]
    assert (theirs - by["uav2"]) and (theirs - by["uav2"]) <= by["uav1"] | by["uav3"]
    row = next(u for u in doc["uavs"] if u["id"] == "uav2")
    assert row["left_at"] is not None and abs(row["left_at"] - t_leave) < 1e-3, row
    assert row["final_mode"] == "done" and row["alive"], row
    assert doc["end_reason"] == "coverage_complete" and doc["coverage"] >= 0.99, doc
    assert "uav2 leaves the search" in proc.stdout
