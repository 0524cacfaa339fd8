"""Fault injection for `swarm launch`: what to break and when, and how fast the swarm heals.

A fault fires at a sim time; freezes and cuts last a number of wall seconds.
After every change of who is up, `Convergence` measures the wall time until
every UAV that is up reports the partition version of exactly that set.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

from schemas.scenario import Fault
from swarm.partition import sort_ids, version_of

_SPEC = re.compile(r"^(?P<agent>[A-Za-z0-9_-]{1,32})@(?P<t>[0-9.]+)(?:\+(?P<d>[0-9.]+))?$")


class FaultSyntaxError(ValueError):
    """A --kill/--freeze/--cut argument that does not read ID@T or ID@T+D."""


def parse(kind: str, text: str) -> Fault:
    """`uav2@30` (kill) or `uav2@30+3` (freeze, cut: D wall seconds) into a Fault."""
    m = _SPEC.match(text)
    if m is None:
        form = "ID@T" if kind == "kill" else "ID@T+D"
        raise FaultSyntaxError(
            f"--{kind}: expected {form} (sim time T, wall seconds D), got {text!r}"
        )
    try:
        t = float(m.group("t"))
        d = float(m.group("d")) if m.group("d") else 0.0
    except ValueError:
        raise FaultSyntaxError(f"--{kind}: bad number in {text!r}") from None
    if kind == "kill" and m.group("d"):
        raise FaultSyntaxError(f"--kill: a kill has no duration (ID@T), got {text!r}")
    if kind in ("freeze", "cut") and d <= 0:
        raise FaultSyntaxError(f"--{kind}: needs a duration, ID@T+D with D > 0, got {text!r}")
    return Fault(kind=kind, agent=m.group("agent"), t=t, duration=d)  # type: ignore[arg-type]


@dataclass
class Pending:
    """A scheduled fault and its progress."""

    fault: Fault
    fired_wall: float | None = None
    healed_wall: float | None = None


@dataclass
class Target:
    """One membership change to watch: the set that should now be partitioned."""

    cause: str
    t: float
    wall: float
    members: tuple[str, ...]
    version: str
    adopted: dict[str, float] = field(default_factory=dict)

    def converged_s(self) -> float | None:
        if set(self.adopted) >= set(self.members):
            return max(self.adopted[m] for m in self.members) - self.wall
        return None


@dataclass
class Convergence:
    """Wall time from each fault (or recovery) until all UAVs that are up agree on its partition."""

    targets: list[Target] = field(default_factory=list)

    def expect(self, cause: str, t: float, wall: float, up: set[str]) -> None:
        members = sort_ids(up)
        self.targets.append(Target(cause, t, wall, members, version_of(members)))

    def saw(self, uav: str, version: str, wall: float) -> None:
        """UAV `uav` was heard using `version` at `wall` (a Partition or Heartbeat)."""
        for tg in self.targets:
            fresh = uav in tg.members and uav not in tg.adopted and wall >= tg.wall
            if fresh and version == tg.version:
                tg.adopted[uav] = wall

    def summary(self) -> list[dict[str, Any]]:
        out = []
        for tg in self.targets:
            conv = tg.converged_s()
            out.append(
                {
                    "cause": tg.cause,
                    "t": round(tg.t, 3),
                    "members": list(tg.members),
                    "version": tg.version,
                    "converged_s": None if conv is None else round(conv, 4),
                }
            )
        return out
