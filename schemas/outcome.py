"""A mission's outcome as the launch summary, `swarm inspect` and the sim engines report it."""

from __future__ import annotations

from typing import Literal

import msgspec

from schemas.messages import Detection, Id, Mode

EndReason = Literal[
    "all_found",
    "coverage_complete",
    "all_idle",
    "endurance_out",
    "all_lost",
    "timeout",
    "interrupted",
    "agent_died",
    "setup_failed",
]
"""Why a mission ended: every survivor found; every UAV up idle with at least
`COVERAGE_COMPLETE` of the area covered; every UAV up idle short of that; every UAV up
left on a low battery and landed; no UAV up at all; the sim timeout; Ctrl-C; an agent
nobody asked to kill died; or the agents never all came up."""


class SurvivorOutcome(msgspec.Struct, frozen=True):
    """One survivor's fate: its earliest alert and its earliest find (by sim time seen)."""

    id: Id
    found: bool
    found_by: Id | None
    t_found: float | None
    alerted: bool
    t_alert: float | None


class UavOutcome(msgspec.Struct, frozen=True):
    """One UAV at the end: distance flown and mode, from its last heartbeat."""

    id: Id
    distance_m: float
    final_mode: Mode | None
    alive: bool
    left_at: float | None = None


class PartitionSeen(msgspec.Struct, frozen=True):
    """A partition version the first time it was heard: when, and who it splits the area among."""

    t: float
    version: str
    members: list[Id]


class PartitionChange(msgspec.Struct, frozen=True):
    """A UAV took up a partition other than its previous one at sim time `t`."""

    t: float
    uav: Id
    version: str
    members: list[Id]


class MissionOutcome(msgspec.Struct, frozen=True):
    """The outcome rows together: what the launch summary and the sim engines report."""

    survivors: list[SurvivorOutcome]
    uavs: list[UavOutcome]
    coverage: float | None
    partitions: list[PartitionSeen]
    dropped: dict[str, dict[str, int]]
    # Every UAV's partitions in sim-time order (a split shows as two disjoint member sets).
    partition_changes: list[PartitionChange] = []
    # Every distinct detection (uav, survivor, t_seen), found first or not.
    detections: list[Detection] = []
