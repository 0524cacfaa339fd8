"""What one in-process run gave: the one result type of both engines.

The tick engine (`swarm.sim.mission`) fills the history: every Event said, the bus
log when asked for, the membership changes. The event-driven engine
(`swarm.sim.events`) counts its work: steps, decisions and their planning time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from schemas.messages import Detection, Event, MembershipChange, Message
from swarm import uav as uav_sm
from swarm.mission.outcome import Outcome


@dataclass
class SimResult:
    """Finds, the end, and every UAV's final state; what else each engine keeps beside."""

    t_end: float
    end_reason: str
    found: dict[str, Detection]
    alerted: dict[str, float]
    uavs: dict[str, uav_sm.UavState]
    outcome: Outcome | None = None
    # The tick engine's history.
    events: list[Event] = field(default_factory=list)
    log: list[tuple[float, Message]] | None = None
    changes: list[MembershipChange] = field(default_factory=list)  # in bus order
    # The event engine's work: its steps, the decisions taken and their wall seconds.
    steps: int = 0
    decisions: int = 0
    plan_s: float = 0.0

    @property
    def distance(self) -> dict[str, float]:
        """Metres each UAV flew."""
        return {uid: s.distance for uid, s in self.uavs.items()}

    def time_to_find(self, survivor: str) -> float:
        """Sim seconds until `survivor` was first seen, or inf."""
        d = self.found.get(survivor)
        return math.inf if d is None else d.t_seen

    def coverage(self) -> float:
        """Fraction of grid cells covered by anyone (the union of every UAV's knowledge)."""
        arrays = [u.covered_at for u in self.uavs.values()]
        covered = np.zeros(arrays[0].shape, dtype=bool)
        for a in arrays:
            covered |= np.isfinite(a)
        return float(covered.mean())
