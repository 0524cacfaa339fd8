"""What `swarm launch` shows and reports: the mission as heard on the bus, and the summary.

`Tracker.take(key, msg)` and `summary(...)` are the seam where one shared
mission-outcome reducer can take over.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from schemas.messages import Alert, Coverage, Detection, Dropped, Event, Heartbeat, Partition
from schemas.scenario import Scenario
from swarm.coverage import from_runs
from swarm.grid import Cell, grid_of


@dataclass
class Tracker:
    """The mission as seen from the bus: finds, alerts, modes, partitions, coverage."""

    scenario: Scenario
    found: dict[str, Detection] = field(default_factory=dict)
    alerts: dict[str, Alert] = field(default_factory=dict)
    heartbeats: dict[str, Heartbeat] = field(default_factory=dict)
    partitions: list[dict[str, Any]] = field(default_factory=list)
    versions_seen: set[str] = field(default_factory=set)
    covered: set[Cell] = field(default_factory=set)
    lines: list[str] = field(default_factory=list)
    t: float = 0.0
    dropped: dict[str, dict[str, int]] = field(default_factory=dict)

    def take(self, key: str, msg: Any) -> None:
        match msg:
            case Detection():
                old = self.found.get(msg.survivor)
                if old is None or msg.t_seen < old.t_seen:
                    if old is None:
                        self.lines.append(
                            f"t={msg.t_seen:7.1f}  {msg.uav} found {msg.survivor} at "
                            f"({msg.position[0]:.1f}, {msg.position[1]:.1f})"
                        )
                    self.found[msg.survivor] = msg
            case Alert():
                if msg.survivor not in self.alerts:
                    self.alerts[msg.survivor] = msg
                    self.lines.append(
                        f"t={msg.t_seen:7.1f}  {msg.observer} alerts: {msg.survivor} last seen at "
                        f"({msg.lkp[0]:.1f}, {msg.lkp[1]:.1f})"
                    )
            case Heartbeat():
                self.heartbeats[msg.uav] = msg
            case Partition():
                if msg.version not in self.versions_seen:
                    self.versions_seen.add(msg.version)
                    self.partitions.append(
                        {"t": msg.t, "version": msg.version, "members": list(msg.members)}
                    )
            case Coverage():
                self.covered |= from_runs(msg.runs)
            case Dropped():
                self.dropped[msg.agent] = {"total": msg.total, **msg.counts}
            case Event() if msg.kind in (
                "mode",
                "wbe_start",
                "wbe_exhausted",
                "membership",
                "rejoin",
            ):
                self.lines.append(f"t={msg.t:7.1f}  {msg.agent} {msg.kind} {msg.detail}")
            case _:
                pass

    def all_done(self, up: set[str]) -> bool:
        """Every UAV that is up says it has nothing left to do."""
        ids = [u.id for u in self.scenario.uavs if u.id in up]
        return all(u in self.heartbeats and self.heartbeats[u].mode == "done" for u in ids)


def status_line(tr: Tracker, n_surv: int, alive: int, n_uav: int) -> str:
    """The one-line progress shown on a terminal."""
    return (
        f"t={tr.t:7.1f}s  UAVs alive {alive}/{n_uav}  alerts {len(tr.alerts)}  "
        f"found {len(tr.found)}/{n_surv}"
    )


def summary(
    tr: Tracker,
    scenario_path: Path,
    mission: str,
    time_scale: float,
    wall: float,
    end_reason: str,
    alive_uavs: set[str],
    recording: str | None,
) -> dict[str, Any]:
    sc = tr.scenario
    grid = grid_of(sc)
    total = grid.nx * grid.ny
    return {
        "mission": mission,
        "scenario": str(scenario_path),
        "time_scale": time_scale,
        "sim_time": round(tr.t, 3),
        "wall_time": round(wall, 3),
        "end_reason": end_reason,
        "survivors": [
            {
                "id": v.id,
                "found": v.id in tr.found,
                "found_by": tr.found[v.id].uav if v.id in tr.found else None,
                "t_found": round(tr.found[v.id].t_seen, 3) if v.id in tr.found else None,
                "alerted": v.id in tr.alerts,
                "t_alert": round(tr.alerts[v.id].t_seen, 3) if v.id in tr.alerts else None,
            }
            for v in sc.survivors
        ],
        "uavs": [
            {
                "id": u.id,
                "distance_m": round(tr.heartbeats[u.id].distance, 3)
                if u.id in tr.heartbeats
                else 0.0,
                "final_mode": tr.heartbeats[u.id].mode if u.id in tr.heartbeats else None,
                "alive": u.id in alive_uavs,
            }
            for u in sc.uavs
        ],
        "coverage": round(len({c for c in tr.covered if grid.contains(c)}) / total, 4),
        "partitions": tr.partitions,
        "dropped": dict(sorted(tr.dropped.items())),
        "recording": recording,
    }


def print_summary(doc: dict[str, Any], out: TextIO) -> None:
    print(
        f"\nmission {doc['mission']}: {doc['end_reason']} at t={doc['sim_time']:.1f}s sim, "
        f"{doc['wall_time']:.1f}s wall, coverage {100 * doc['coverage']:.1f}%",
        file=out,
    )
    print(
        f"{'survivor':<10}{'alerted':>9}{'t_alert':>9}{'found':>7}{'by':>7}{'t_found':>9}", file=out
    )
    for s in doc["survivors"]:
        ta = f"{s['t_alert']:.1f}" if s["t_alert"] is not None else "-"
        tf = f"{s['t_found']:.1f}" if s["t_found"] is not None else "-"
        print(
            f"{s['id']:<10}{'yes' if s['alerted'] else 'no':>9}{ta:>9}"
            f"{'yes' if s['found'] else 'no':>7}{s['found_by'] or '-':>7}{tf:>9}",
            file=out,
        )
    if doc.get("noise"):
        n = doc["noise"]
        print(
            f"noise: {n['sent']} junk payloads at {n['rate']:.0f} msg/s (seed {n['seed']})",
            file=out,
        )
    if doc["dropped"]:
        total = sum(c.get("total", 0) for c in doc["dropped"].values())
        worst = ", ".join(f"{a} {c.get('total', 0)}" for a, c in doc["dropped"].items())
        print(f"dropped by receivers: {total} ({worst})", file=out)
    print(f"{'uav':<10}{'mode':>10}{'distance':>10}{'alive':>7}", file=out)
    for u in doc["uavs"]:
        print(
            f"{u['id']:<10}{u['final_mode'] or '-':>10}{u['distance_m']:>9.1f}m"
            f"{'yes' if u['alive'] else 'no':>7}",
            file=out,
        )


def noise_report(log_path: Path) -> dict[str, Any] | None:
    """The JSON line the noise agent prints when it stops."""
    if not log_path.exists():
        return None
    for line in reversed(log_path.read_text(errors="replace").splitlines()):
        if line.startswith("{"):
            try:
                doc: dict[str, Any] = json.loads(line)
            except ValueError:
                continue
            return doc
    return None
