"""Fault injection for `swarm launch`: what to break and when, and how fast the swarm heals.

A fault fires at a sim time; freezes and cuts last a number of wall seconds.
After every change of who is up, `Convergence` measures the wall time until
every UAV that is up reports the partition version of exactly that set.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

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

    def due_to_heal(self, now: float) -> bool:
        """A freeze or cut whose duration is over at wall time `now`."""
        f = self.fault
        return (
            self.fired_wall is not None
            and f.kind in ("freeze", "cut")
            and now >= self.fired_wall + f.duration
        )


class Handle(Protocol):
    """What the injector needs of an agent process (`agents.supervisor.AgentProc`)."""

    expected_exit: bool

    def started(self) -> bool: ...
    def kill(self) -> None: ...
    def freeze(self) -> None: ...
    def thaw(self) -> None: ...
    def cuttable(self) -> bool: ...
    def plug(self, up: bool) -> None: ...


@dataclass
class Injector:
    """Fires each scheduled fault at its sim time and ends freezes and cuts after their
    wall-second durations.

    Every fault is announced (`announce(t, detail)`, the launcher's fault Event)
    before it is injected: peers react within milliseconds, and their events must
    not reach the recording before the fault that caused them.
    """

    pending: list[Pending]
    procs: Mapping[str, Handle]
    announce: Callable[[float, str], None]
    # Agents that come back after a death, and after how many wall seconds.
    respawn_delay: Mapping[str, float]
    schedule_respawn: Callable[[str, float], None]
    # Console lines, one per change.
    lines: list[str]
    # Agents frozen or cut right now.
    frozen: set[str] = field(default_factory=set)
    # One row per fault fired, for the summary.
    log: list[dict[str, Any]] = field(default_factory=list)

    @classmethod
    def of(cls, faults: list[Fault], **kw: Any) -> Injector:
        """An injector for `faults`, fired in order of sim time."""
        return cls([Pending(f) for f in sorted(faults, key=lambda f: f.t)], **kw)

    def step(self, t: float, now: float) -> list[str]:
        """Fire the faults due at sim time t and end those over at wall time `now`; say what
        changed."""
        changed: list[str] = []
        for pf in self.pending:
            p = self.procs.get(pf.fault.agent)
            if p is None or not p.started():
                continue
            if pf.fired_wall is None and t >= pf.fault.t:
                pf.fired_wall = now
                changed.append(self._fire(pf.fault, p, t, now))
            elif pf.fired_wall is not None and pf.healed_wall is None and pf.due_to_heal(now):
                pf.healed_wall = now
                changed.append(self._heal(pf.fault, p, t))
        return changed

    def _fire(self, f: Fault, p: Handle, t: float, now: float) -> str:
        self.announce(t, f"{f.kind} {f.agent} {f.duration:g}")
        if f.kind == "kill":
            p.expected_exit = True
            p.kill()
            if f.agent in self.respawn_delay:
                self.schedule_respawn(f.agent, now + self.respawn_delay[f.agent])
        elif f.kind == "freeze":
            p.freeze()
            self.frozen.add(f.agent)
        elif f.kind == "cut" and p.cuttable():
            p.plug(False)
            self.frozen.add(f.agent)
        self.log.append(
            {"kind": f.kind, "agent": f.agent, "t": round(t, 3), "duration": f.duration}
        )
        self.lines.append(
            f"t={t:7.1f}  launcher injects {f.kind} {f.agent}"
            + (f" for {f.duration:g}s" if f.duration else "")
        )
        return f"{f.kind} {f.agent}"

    def _heal(self, f: Fault, p: Handle, t: float) -> str:
        self.announce(t, f"resume {f.agent}")
        if f.kind == "freeze":
            p.thaw()
        else:
            p.plug(True)
        self.frozen.discard(f.agent)
        self.lines.append(f"t={t:7.1f}  launcher resumes {f.agent}")
        return f"resume {f.agent}"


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
