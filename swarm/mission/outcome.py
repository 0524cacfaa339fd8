"""The one mission-outcome reducer: alerts, finds, final modes, coverage, partitions, drops.

The launcher, `swarm inspect` and both sim engines feed it the messages they see, in
whatever order they see them, and read the same rows back. It is pure: no clock, no
I/O; the caller passes the sim time and who is up. Order does not change a find or an
alert: the earliest `t_seen` wins (ties: the first taken), so a late-arriving alert
that was seen earlier replaces the one that arrived first.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from os import PathLike
from typing import TYPE_CHECKING, Any

from schemas.messages import (
    Alert,
    Coverage,
    Detection,
    Dropped,
    Heartbeat,
    Leave,
    Message,
    Mode,
    Partition,
    Plan,
)
from schemas.outcome import (
    EndReason,
    MissionOutcome,
    PartitionChange,
    PartitionSeen,
    SurvivorOutcome,
    UavOutcome,
)
from schemas.scenario import Scenario
from swarm.space.coverage import from_runs
from swarm.space.grid import Cell, Grid, grid_of, uav_radius

if TYPE_CHECKING:
    from swarm.mission.search_theory import Accounting

COVERAGE_COMPLETE = 0.99
"""The covered fraction of the area from which "every UAV idle" counts as `coverage_complete`."""


class Outcome:
    """A mission's outcome so far, reduced from the messages taken.

    Built from the scenario (survivor and UAV ids, the grid). Without one (a recording
    that does not hold it) the ids are those heard, sorted, and there is no coverage.
    """

    def __init__(self, scenario: Scenario | None = None) -> None:
        self.scenario = scenario
        self.grid: Grid | None = grid_of(scenario) if scenario is not None else None
        self.found: dict[str, Detection] = {}
        self.alerts: dict[str, Alert] = {}
        self.heartbeats: dict[str, Heartbeat] = {}
        self.plans: dict[str, Plan] = {}
        # Every plan each UAV sent, in arrival order: what it flew, for the accounting.
        self.flights: dict[str, list[Plan]] = {}
        self.partitions: list[PartitionSeen] = []
        self.versions_seen: set[str] = set()
        self.covered: set[Cell] = set()
        self.dropped: dict[str, dict[str, int]] = {}
        self.left: dict[str, Leave] = {}
        self.detections: dict[tuple[str, str, float], Detection] = {}
        # uav -> sim t -> (version, members) of every Partition it sent.
        self.partitions_of: dict[str, dict[float, tuple[str, list[str]]]] = {}

    def take(self, msg: Message) -> None:
        """Fold one message in; messages that do not bear on the outcome are ignored."""
        match msg:
            case Detection():
                self.detections.setdefault((msg.uav, msg.survivor, msg.t_seen), msg)
                old = self.found.get(msg.survivor)
                if old is None or msg.t_seen < old.t_seen:
                    self.found[msg.survivor] = msg
            case Alert():
                prev = self.alerts.get(msg.survivor)
                if prev is None or msg.t_seen < prev.t_seen:
                    self.alerts[msg.survivor] = msg
            case Heartbeat():
                self.heartbeats[msg.uav] = msg
            case Plan():
                self.flights.setdefault(msg.uav, []).append(msg)
                plan = self.plans.get(msg.uav)
                if plan is None or msg.t >= plan.t:
                    self.plans[msg.uav] = msg
            case Partition():
                by_t = self.partitions_of.setdefault(msg.uav, {})
                by_t[msg.t] = (msg.version, list(msg.members))
                if msg.version not in self.versions_seen:
                    self.versions_seen.add(msg.version)
                    self.partitions.append(PartitionSeen(msg.t, msg.version, list(msg.members)))
            case Coverage():
                cells = from_runs(msg.runs)
                grid = self.grid
                self.covered |= cells if grid is None else {c for c in cells if grid.contains(c)}
            case Dropped():
                self.dropped[msg.agent] = {"total": msg.total, **msg.counts}
            case Leave():
                if msg.uav not in self.left or msg.t < self.left[msg.uav].t:
                    self.left[msg.uav] = msg
            case _:
                pass

    @property
    def survivor_ids(self) -> list[str]:
        """The scenario's survivors in its order, else every survivor heard of, sorted."""
        if self.scenario is not None:
            return [v.id for v in self.scenario.survivors]
        return sorted(set(self.found) | set(self.alerts))

    @property
    def uav_ids(self) -> list[str]:
        """The scenario's UAVs in its order, else every UAV heard from, sorted."""
        if self.scenario is not None:
            return [u.id for u in self.scenario.uavs]
        return sorted(set(self.heartbeats) | set(self.plans))

    def final_mode(self, uav: str) -> Mode | None:
        """The UAV's mode: its last heartbeat's, unless a plan with a later sim t came since.

        The sim engines send no heartbeats, so there the latest plan decides.
        """
        hb, plan = self.heartbeats.get(uav), self.plans.get(uav)
        if hb is not None and (plan is None or hb.t > plan.t):
            return hb.mode
        return plan.mode if plan is not None else None

    def all_found(self) -> bool:
        """There are survivors, and every one of them has been found."""
        ids = self.survivor_ids
        return bool(ids) and all(s in self.found for s in ids)

    def all_done(self, up: Collection[str]) -> bool:
        """Every UAV that is up says it has nothing left to do (true when none is up)."""
        return all(self.final_mode(u) == "done" for u in self.uav_ids if u in up)

    def end_reason(
        self,
        t: float,
        t_max: float,
        up: Collection[str],
        stop_when_found: bool = True,
        stop_early: bool | None = None,
    ) -> EndReason | None:
        """Whether the mission is over at sim time t, and why; None while it goes on.

        Only the reasons the outcome decides: the caller still decides `interrupted`,
        `agent_died` and `setup_failed`. `stop_early` (default: the scenario's) false
        runs every mission to `t_max`.
        """
        if stop_early is None:
            stop_early = self.scenario.stop_early if self.scenario is not None else True
        settled = self._settled(up, stop_when_found) if stop_early else None
        if settled is not None:
            return settled
        return "timeout" if t >= t_max else None

    def _settled(self, up: Collection[str], stop_when_found: bool) -> EndReason | None:
        """All found, or every UAV up idle (and how much that left covered), or none up."""
        if stop_when_found and self.all_found():
            return "all_found"
        ups = [u for u in self.uav_ids if u in up]
        if not ups:
            return "all_lost" if self.uav_ids else None
        if not self.all_done(up):
            return None
        if all(u in self.left for u in ups):
            return "endurance_out"
        cov = self.coverage()
        return "coverage_complete" if cov is not None and cov >= COVERAGE_COMPLETE else "all_idle"

    def coverage(self) -> float | None:
        """Fraction of the area reported covered by anyone (a cell the boundary cuts counts
        by its searchable part); None without a scenario."""
        grid = self.grid
        if grid is None:
            return None
        if grid.free is None:
            return len(self.covered) / (grid.nx * grid.ny)
        return sum(grid.weight(c) for c in self.covered) / grid.searchable_cells()

    def survivors(self) -> list[SurvivorOutcome]:
        """Each survivor's earliest find and earliest alert."""
        rows = []
        for sid in self.survivor_ids:
            d, a = self.found.get(sid), self.alerts.get(sid)
            rows.append(
                SurvivorOutcome(
                    id=sid,
                    found=d is not None,
                    found_by=d.uav if d is not None else None,
                    t_found=d.t_seen if d is not None else None,
                    alerted=a is not None,
                    t_alert=a.t_seen if a is not None else None,
                )
            )
        return rows

    def uavs(
        self, alive: Collection[str], distances: Mapping[str, float] | None = None
    ) -> list[UavOutcome]:
        """Each UAV's distance flown (the caller's figure if given, else its last heartbeat's)
        and final mode, and whether it is in `alive`."""
        rows = []
        for uid in self.uav_ids:
            hb = self.heartbeats.get(uid)
            if distances is not None and uid in distances:
                dist = distances[uid]
            else:
                dist = hb.distance if hb is not None else 0.0
            left = self.left.get(uid)
            rows.append(
                UavOutcome(
                    uid,
                    dist,
                    self.final_mode(uid),
                    uid in alive,
                    left.t if left is not None else None,
                )
            )
        return rows

    def partition_changes(self) -> list[PartitionChange]:
        """Each UAV's partition each time it changed, all UAVs merged in sim-time order."""
        out = []
        for uav, by_t in self.partitions_of.items():
            prev = None
            for t in sorted(by_t):
                version, members = by_t[t]
                if version != prev:
                    out.append(PartitionChange(t, uav, version, members))
                prev = version
        return sorted(out, key=lambda c: (c.t, c.uav))

    def search_theory(self, t_end: float) -> Accounting | None:
        """POD, POA and POS per initial UAV cell from the plans flown until t_end (see
        `swarm.mission.search_theory`); None without a scenario."""
        # Here, not at the top: loading an outcome needs no partition (shapely) or camera.
        from swarm.mission.search_theory import account, initial_segments, passes_per_cell
        from swarm.planners.partition import capability_of
        from swarm.uav import camera

        sc, grid = self.scenario, self.grid
        if sc is None or grid is None:
            return None
        segments = initial_segments(
            grid, {u.id: u.home for u in sc.uavs}, {u.id: capability_of(u) for u in sc.uavs}
        )
        radius = {u.id: uav_radius(u) for u in sc.uavs}
        flights = {u: ps for u, ps in self.flights.items() if u in radius}
        passes = passes_per_cell(grid, flights, radius, t_end)
        return account(grid, segments, passes, camera.pass_pd(sc.detection, grid.cell))

    def summary(
        self, alive: Collection[str], distances: Mapping[str, float] | None = None
    ) -> MissionOutcome:
        """Every row at once, unrounded."""
        return MissionOutcome(
            survivors=self.survivors(),
            uavs=self.uavs(alive, distances),
            coverage=self.coverage(),
            partitions=list(self.partitions),
            dropped=dict(sorted(self.dropped.items())),
            partition_changes=self.partition_changes(),
            detections=sorted(self.detections.values(), key=lambda d: (d.t_seen, d.uav)),
        )


def survivor_doc(row: SurvivorOutcome) -> dict[str, Any]:
    """A survivor row as the launch summary and `swarm inspect --json` write it (times to ms)."""
    return {
        "id": row.id,
        "found": row.found,
        "found_by": row.found_by,
        "t_found": round(row.t_found, 3) if row.t_found is not None else None,
        "alerted": row.alerted,
        "t_alert": round(row.t_alert, 3) if row.t_alert is not None else None,
    }


def uav_doc(row: UavOutcome) -> dict[str, Any]:
    """A UAV row as the launch summary writes it (distance to the mm)."""
    return {
        "id": row.id,
        "distance_m": round(row.distance_m, 3),
        "final_mode": row.final_mode,
        "alive": row.alive,
        "left_at": round(row.left_at, 3) if row.left_at is not None else None,
    }


def summary_doc(
    outcome: Outcome,
    *,
    mission: str,
    scenario_path: str | PathLike[str],
    time_scale: float,
    sim_time: float,
    wall_time: float,
    end_reason: EndReason,
    alive: Collection[str],
    recording: str | None,
    distances: Mapping[str, float] | None = None,
) -> dict[str, Any]:
    """The launch summary's JSON document, key for key and rounding for rounding as before."""
    out = outcome.summary(alive, distances)
    return {
        "mission": mission,
        "scenario": str(scenario_path),
        "time_scale": time_scale,
        "sim_time": round(sim_time, 3),
        "wall_time": round(wall_time, 3),
        "end_reason": end_reason,
        "survivors": [survivor_doc(s) for s in out.survivors],
        "uavs": [uav_doc(u) for u in out.uavs],
        "coverage": round(out.coverage, 4) if out.coverage is not None else None,
        "partitions": [
            {"t": p.t, "version": p.version, "members": list(p.members)} for p in out.partitions
        ],
        "partition_changes": [
            {"t": round(c.t, 3), "uav": c.uav, "version": c.version, "members": list(c.members)}
            for c in out.partition_changes
        ],
        "detections": [
            {
                "uav": d.uav,
                "survivor": d.survivor,
                "t_seen": round(d.t_seen, 3),
                "position": [round(d.position[0], 3), round(d.position[1], 3)],
            }
            for d in out.detections
        ],
        "dropped": out.dropped,
        "search_theory": _search_theory_doc(outcome, sim_time),
        "recording": recording,
    }


def _search_theory_doc(outcome: Outcome, t_end: float) -> dict[str, Any] | None:
    from swarm.mission.search_theory import PRIOR, segment_doc

    acc = outcome.search_theory(t_end)
    if acc is None:
        return None
    return {
        "segments_are": "the UAVs' initial cells",
        "prior": PRIOR,
        "pd": round(acc.pd, 4),
        "pos": round(acc.pos, 4),
        "segments": [segment_doc(s) for s in acc.segments],
    }
