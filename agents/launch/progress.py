"""What `swarm launch` shows and reports: the mission as heard on the bus, and the summary.

What the mission came to is worked out by `swarm.mission.outcome`, the reducer that
`swarm inspect` and the in-process engines use too; this adds the console.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from schemas.messages import Alert, Detection, Event, Leave, MembershipChange, Message
from schemas.outcome import EndReason
from schemas.scenario import Scenario
from swarm.evidence.notices import change_text
from swarm.mission.outcome import Outcome, summary_doc
from swarm.planners.partition import sort_ids


@dataclass
class Tracker:
    """The mission as heard on the bus: the one outcome reducer, and the console's lines."""

    scenario: Scenario
    outcome: Outcome = field(init=False)
    lines: list[str] = field(default_factory=list)
    t: float = 0.0

    def __post_init__(self) -> None:
        self.outcome = Outcome(self.scenario)

    def take(self, key: str, msg: Message) -> None:
        out = self.outcome
        match msg:
            case Detection() if msg.survivor not in out.found:
                self.lines.append(
                    f"t={msg.t_seen:7.1f}  {msg.uav} found {msg.survivor} at "
                    f"({msg.position[0]:.1f}, {msg.position[1]:.1f})"
                )
            case Alert() if msg.survivor not in out.alerts:
                self.lines.append(
                    f"t={msg.t_seen:7.1f}  {msg.observer} alerts: {msg.survivor} last seen at "
                    f"({msg.lkp[0]:.1f}, {msg.lkp[1]:.1f})"
                )
            case Leave() if msg.uav not in out.left:
                self.lines.append(
                    f"t={msg.t:7.1f}  {msg.uav} leaves the search ({msg.reason}, battery "
                    f"{100 * msg.battery:.0f}%) and flies home"
                )
            case Event() if msg.kind in _SHOWN:
                self.lines.append(f"t={msg.t:7.1f}  {msg.agent} {msg.kind} {msg.detail}")
            case MembershipChange():
                self.lines.append(f"t={msg.t:7.1f}  {msg.uav} membership {change_text(msg)}")
            case _:
                pass
        out.take(msg)


_SHOWN = ("mode", "wbe_start", "wbe_exhausted", "wbe_widen", "rejoin", "hover")


def status_line(tr: Tracker, n_surv: int, alive: int, n_uav: int) -> str:
    """The one-line progress shown on a terminal."""
    return (
        f"t={tr.t:7.1f}s  UAVs alive {alive}/{n_uav}  alerts {len(tr.outcome.alerts)}  "
        f"found {len(tr.outcome.found)}/{n_surv}"
    )


def summary(
    tr: Tracker,
    scenario_path: Path,
    mission: str,
    time_scale: float,
    wall: float,
    end_reason: EndReason,
    alive_uavs: set[str],
    recording: str | None,
) -> dict[str, Any]:
    """The launch summary (what `--summary` writes), from the outcome reducer."""
    return summary_doc(
        tr.outcome,
        mission=mission,
        scenario_path=scenario_path,
        time_scale=time_scale,
        sim_time=tr.t,
        wall_time=wall,
        end_reason=end_reason,
        alive=alive_uavs,
        recording=recording,
    )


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
    _print_network(doc, out)
    print(f"{'uav':<10}{'mode':>10}{'distance':>10}{'alive':>7}{'left':>9}", file=out)
    for u in doc["uavs"]:
        left = u.get("left_at")
        print(
            f"{u['id']:<10}{u['final_mode'] or '-':>10}{u['distance_m']:>9.1f}m"
            f"{'yes' if u['alive'] else 'no':>7}{'-' if left is None else f'{left:.1f}':>9}",
            file=out,
        )
    st = doc.get("search_theory")
    if st:
        segs = ", ".join(
            f"{g['uav']} POD {g['pod']:.2f} POA {g['poa_before']:.2f}->{g['poa_after']:.2f}"
            for g in st["segments"]
        )
        print(f"search theory (pd {st['pd']:g}): POS {st['pos']:.3f}; {segs}", file=out)


def _print_network(doc: dict[str, Any], out: TextIO) -> None:
    """The sites and the radio's counts, and each partition the UAVs took up after the first."""
    sites = doc.get("sites")
    if sites:
        for site in sites["sites"]:
            print(f"site {site['id']} ({site['address']}): {' '.join(site['agents'])}", file=out)
        radio = (sites.get("radio") or {}).get("radio", {})
        counts = ", ".join(f"{k} {v}" for k, v in radio.items())
        print(f"links {sites['link'] or 'clean'}; radio packets: {counts}", file=out)
    # One line per partition taken up: a version joined again after a change is a new line.
    lines: list[tuple[float, list[str], list[str]]] = []
    open_: dict[str, tuple[float, list[str], list[str]]] = {}
    for c in doc.get("partition_changes", []):
        line = open_.get(c["version"])
        if line is None or c["uav"] in line[2]:
            line = open_[c["version"]] = (c["t"], c["members"], [])
            lines.append(line)
        line[2].append(c["uav"])
    if len(lines) > 1:
        for t, members, uavs in lines:
            who = ",".join(sort_ids(uavs))
            print(f"t={t:7.1f}  partition of {','.join(members)} taken up by {who}", file=out)


def closing_report(log_path: Path, starts: str = "{") -> dict[str, Any] | None:
    """The last JSON line starting with `starts` that an agent (the noise agent, the radio)
    wrote to its log when it stopped."""
    if not log_path.exists():
        return None
    for line in reversed(log_path.read_text(errors="replace").splitlines()):
        if line.startswith(starts):
            try:
                doc: dict[str, Any] = json.loads(line)
            except ValueError:
                continue
            return doc
    return None
