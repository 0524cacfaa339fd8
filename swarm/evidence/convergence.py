"""How fast the swarm agrees again after a change of who is up (or who can hear whom).

Fed live by the launcher (`agents.launch.faults`): each change is a `Target`, the groups of
UAVs that should each come to fly the partition of exactly their own group, and
every Partition or Heartbeat says which version a UAV used at which sim time. Pure:
no clock, no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from swarm.planners.partition import sort_ids, version_of


@dataclass
class Target:
    """One membership change to watch: the groups of UAVs that should now each agree on the
    partition of their own group (one group, unless the sites are split)."""

    cause: str
    t: float
    groups: tuple[tuple[str, ...], ...]
    adopted: dict[str, float] = field(default_factory=dict)
    # Each member's group's version, hashed once (saw() asks for every message heard).
    versions: dict[str, str] = field(init=False)

    def __post_init__(self) -> None:
        self.versions = {m: version_of(g) for g in self.groups for m in g}

    @property
    def members(self) -> tuple[str, ...]:
        return sort_ids([m for g in self.groups for m in g])

    def version(self, uav: str) -> str | None:
        return self.versions.get(uav)

    def converged_sim_s(self) -> float | None:
        if set(self.adopted) >= set(self.members):
            return max(self.adopted[m] for m in self.members) - self.t
        return None


@dataclass
class Convergence:
    """Sim time from each fault (or recovery) until all UAVs that are up agree on the
    partition of the UAVs they can reach, judged by the sim times the UAVs stamp on
    their partitions and heartbeats (so a side heard only after a split heals still
    counts from when it acted)."""

    time_scale: float = 1.0
    targets: list[Target] = field(default_factory=list)

    def expect(self, cause: str, t: float, groups: list[set[str]]) -> None:
        kept = tuple(sort_ids(g) for g in groups if g)
        self.targets.append(Target(cause, t, kept))

    def saw(self, uav: str, version: str, t: float) -> None:
        """UAV `uav` used `version` at sim time `t` (a Partition or Heartbeat)."""
        for tg in self.targets:
            if uav in tg.adopted or t < tg.t:
                continue
            if version == tg.version(uav):
                tg.adopted[uav] = t

    def summary(self) -> list[dict[str, Any]]:
        out = []
        for tg in self.targets:
            sim = tg.converged_sim_s()
            whole = len(tg.groups) == 1
            out.append(
                {
                    "cause": tg.cause,
                    "t": round(tg.t, 3),
                    "members": list(tg.members),
                    "version": version_of(tg.members) if whole else None,
                    "groups": [{"members": list(g), "version": version_of(g)} for g in tg.groups],
                    "converged_sim_s": None if sim is None else round(sim, 4),
                    "converged_s": None if sim is None else round(sim / self.time_scale, 4),
                }
            )
        return out
