"""Helpers for the fault-injection tests: launch a mission with faults, read back what happened.

Every run is real processes on loopback at time scale 10. The measurements come from
the launcher's JSON summary (faults, convergence) and from the recorder's .mcap.
"""

from __future__ import annotations

import os
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from schemas.messages import Coverage, Event, Heartbeat, Partition, Plan, Pose
from schemas.scenario import Scenario
from swarm.coverage import from_runs, swept_cells
from swarm.grid import Cell, Grid, grid_of, uav_radius
from swarm.partition import Partition as PartitionMap
from swarm.partition import compute
from swarm.scenario import parse
from swarm.tools import recording as fmt
from tests.integration.conftest import run_launch, scenario_copy  # noqa: F401  (fixture)

TIME_SCALE = 10.0
RESUME = {'after_find = "return"': 'after_find = "resume"'}
# The launcher ends a mission as soon as every survivor is found (all_found), and whether the
# sweep happens to find s4 (it walks east to the edge) before the sweep is complete is a coin
# toss. Killing s4's process before the clock starts (t = 0 fires before the epoch, so it never
# publishes its truth) means no UAV ever knows of it: the mission can only end by
# coverage_complete, so "everything got covered" is a meaningful check.
HIDE_S4 = ("--kill", "s4@0")


@dataclass
class Run:
    """One finished launch: its summary, its console output and its recording."""

    doc: dict[str, Any]
    stdout: str
    rec: fmt.Recording
    scenario: Scenario

    @property
    def grid(self) -> Grid:
        return grid_of(self.scenario)

    def partition(self, members: list[str] | None = None) -> PartitionMap:
        homes = {u.id: u.home for u in self.scenario.uavs}
        if members is not None:
            homes = {k: v for k, v in homes.items() if k in members}
        return compute(self.grid, homes)

    def all_cells(self) -> set[Cell]:
        g = self.grid
        return {(i, j) for i in range(g.nx) for j in range(g.ny)}

    def events(self, kind: str, agent: str | None = None) -> list[fmt.Record]:
        return [
            r
            for r in self.rec.messages(Event)
            if isinstance(r.message, Event)
            and r.message.kind == kind
            and (agent is None or r.message.agent == agent)
        ]

    def fault(self, detail: str) -> fmt.Record:
        """The launcher's Event kind "fault" whose detail starts with `detail`."""
        hits = [r for r in self.events("fault", "launcher") if r.message.detail.startswith(detail)]
        assert hits, f"no fault event {detail!r} in the recording"
        return hits[0]

    def membership(self, who: str, change: str) -> dict[str, fmt.Record]:
        """Each UAV's first membership Event saying `change` (lost/back) = `who`."""
        out: dict[str, fmt.Record] = {}
        for r in self.events("membership"):
            fields = dict(tok.split("=", 1) for tok in r.message.detail.split() if "=" in tok)
            if who in fields.get(change, "").split(",") and r.message.agent not in out:
                out[r.message.agent] = r
        return out

    def coverage(self, until_t: float | None = None) -> dict[str, set[Cell]]:
        """Cells each UAV reported covered (Coverage messages), optionally up to sim time t."""
        by: dict[str, set[Cell]] = {}
        for r in self.rec.messages(Coverage):
            m = r.message
            if until_t is None or m.t <= until_t:
                by.setdefault(m.uav, set()).update(from_runs(m.runs))
        return by

    def covered(self, until_t: float | None = None) -> set[Cell]:
        return set().union(*self.coverage(until_t).values())

    def covered_twice(self) -> int:
        """Cells reported covered by more than one UAV."""
        n = Counter(c for cells in self.coverage().values() for c in cells)
        return sum(1 for v in n.values() if v > 1)

    def partition_senders(self, version: str) -> set[str]:
        return {
            r.message.uav
            for r in self.rec.messages(Partition)
            if isinstance(r.message, Partition) and r.message.version == version
        }

    def last_versions(self) -> dict[str, list[str]]:
        """Each UAV's partition members as of its last recorded heartbeat."""
        by_version = {
            r.message.version: list(r.message.members)
            for r in self.rec.messages(Partition)
            if isinstance(r.message, Partition)
        }
        last = {
            r.message.uav: r.message.partition_version
            for r in self.rec.messages(Heartbeat)
            if isinstance(r.message, Heartbeat)
        }
        return {u: by_version.get(v, [v]) for u, v in sorted(last.items())}

    def plans(self, uav: str) -> list[fmt.Record]:
        return [
            r
            for r in self.rec.messages(Plan)
            if isinstance(r.message, Plan) and r.message.uav == uav
        ]

    def swept_unreported(self, uav: str) -> set[Cell]:
        """Cells the UAV flew over (its recorded poses) but never reported in a Coverage."""
        pts = [
            (r.message.x, r.message.y)
            for r in self.rec.messages(Pose)
            if isinstance(r.message, Pose) and r.message.uav == uav and r.message.mode != "return"
        ]
        if len(pts) < 2:
            return set()
        spec = next(u for u in self.scenario.uavs if u.id == uav)
        flown = swept_cells(self.grid, np.array(pts, dtype=float), uav_radius(spec))
        return flown - self.coverage().get(uav, set())

    def convergence(self, cause: str) -> dict[str, Any]:
        hits = [c for c in self.doc["convergence"] if cause in c["cause"]]
        assert hits, f"no convergence entry for {cause!r}: {self.doc['convergence']}"
        return hits[0]

    def survivor(self, sid: str) -> dict[str, Any]:
        return next(s for s in self.doc["survivors"] if s["id"] == sid)


def launch(scenario: Path, tmp: Path, name: str, *extra: str) -> Run:
    """Run a mission with a unique name and no report; exit code 0 is asserted."""
    mission = f"{name}_{os.getpid()}"
    out = tmp / "run"
    doc, proc = run_launch(
        scenario,
        out,
        "--mission",
        mission,
        "--time-scale",
        repr(TIME_SCALE),
        "--no-report",
        *extra,
        timeout=240.0,
    )
    assert doc["recording"], f"no recording:\n{proc.stdout}"
    with Path(doc["recording"]).open("rb") as f:
        rec = fmt.read(f)
    sc = parse(scenario.read_text(), mission)
    return Run(doc, proc.stdout, rec, sc)


def detection(run: Run, fault: fmt.Record, who: str) -> tuple[dict[str, float], float]:
    """Per UAV, sim seconds from the fault to its "lost=who" membership event; and the worst
    wall delay (receive times at the recorder)."""
    # Judged by sim time, not by arrival at the recorder: peers now react within
    # milliseconds, and their events may reach the recording before the fault's own.
    since = fault.message.t - 1.0
    lost = {a: r for a, r in run.membership(who, "lost").items() if r.message.t >= since}
    sim = {a: round(r.message.t - fault.message.t, 2) for a, r in lost.items()}
    wall = max((max(r.log_ns - fault.log_ns, 0) / 1e9 for r in lost.values()), default=float("nan"))
    return sim, wall


def print_common(run: Run, title: str) -> None:
    d = run.doc
    print(
        f"\n[{title}] end {d['end_reason']} at t={d['sim_time']:.1f}s sim, "
        f"{d['wall_time']:.1f}s wall, coverage {100 * d['coverage']:.1f}%, "
        f"cells covered twice {run.covered_twice()}"
    )
    for c in d["convergence"]:
        print(
            f"  convergence: {c['cause']:<28} t={c['t']:6.1f}  members={','.join(c['members'])}"
            f"  converged_s={c['converged_s']}"
        )
    found = [
        f"{s['id']}:{s['found_by']}@{s['t_found']}" + ("(alerted)" if s["alerted"] else "")
        for s in d["survivors"]
        if s["found"]
    ]
    missed = [s["id"] for s in d["survivors"] if not s["found"]]
    print(f"  survivors found: {' '.join(found) or '-'}; not found: {' '.join(missed) or '-'}")
