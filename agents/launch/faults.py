"""Fault injection for `swarm launch`: what to break and when, and how fast the swarm heals.

A fault fires at a sim time; freezes, cuts and splits last a number of wall
seconds. After every change of who is up (or who can hear whom), the launcher
has `swarm.evidence.convergence.Convergence` measure the time until every UAV that is up
reports the partition version of exactly the set it can reach.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

from schemas.messages import FaultEvent
from schemas.scenario import Fault
from swarm.evidence.notices import resume

_SPEC = re.compile(r"^(?P<agent>[A-Za-z0-9_-]{1,32})@(?P<t>[0-9.]+)(?:\+(?P<d>[0-9.]+))?$")


class FaultSyntaxError(ValueError):
    """A --kill/--freeze/--cut argument that does not read ID@T or ID@T+D."""


_SPLIT = re.compile(r"^(?P<t>[0-9.]+)\+(?P<d>[0-9.]+)$")


def parse(kind: str, text: str) -> Fault:
    """`uav2@30` (kill), `uav2@30+3` (freeze, cut: D wall seconds) or `30+3` (split) into a
    Fault."""
    if kind == "split":
        return _parse_split(text)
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


def _parse_split(text: str) -> Fault:
    m = _SPLIT.match(text)
    try:
        t, d = (float(m.group("t")), float(m.group("d"))) if m else (0.0, 0.0)
    except ValueError:
        raise FaultSyntaxError(f"--split: bad number in {text!r}") from None
    if m is None or d <= 0:
        raise FaultSyntaxError(
            f"--split: expected T+D (sim time T, wall seconds D > 0), got {text!r}"
        )
    return Fault(kind="split", t=t, duration=d)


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
            and f.kind in ("freeze", "cut", "split")
            and now >= self.fired_wall + f.duration
        )


class Network(Protocol):
    """What the injector needs of the sites' network (`agents.network.sites.Sites`)."""

    def split(self, sides: list[list[str]]) -> None: ...
    def heal(self) -> None: ...


class Handle(Protocol):
    """What the injector needs of an agent process (`agents.launch.supervisor.AgentProc`)."""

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

    Every fault is announced (`announce(notice)`, the launcher's `FaultEvent`)
    before it is injected: peers react within milliseconds, and their events must
    not reach the recording before the fault that caused them.
    """

    pending: list[Pending]
    procs: Mapping[str, Handle]
    announce: Callable[[FaultEvent], None]
    # Agents that come back after a death, and after how many wall seconds.
    respawn_delay: Mapping[str, float]
    schedule_respawn: Callable[[str, float], None]
    # Console lines, one per change.
    lines: list[str]
    # The sites' network, for splits (None: the mission runs on one host).
    network: Network | None = None
    # Site ids on each side while a split lasts (None: whole).
    sides: list[list[str]] | None = None
    # The UAVs at each site, so that a split's Event names who can hear whom.
    site_uavs: Mapping[str, list[str]] = field(default_factory=dict)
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
            f = pf.fault
            if f.kind == "split":
                if self.network is None:
                    continue
                if pf.fired_wall is None and t >= f.t:
                    pf.fired_wall = now
                    changed.append(self._split(f, t))
                elif pf.healed_wall is None and pf.due_to_heal(now):
                    pf.healed_wall = now
                    changed.append(self._rejoin(t))
                continue
            p = self.procs.get(f.agent or "")
            if p is None or not p.started():
                continue
            if pf.fired_wall is None and t >= f.t:
                pf.fired_wall = now
                changed.append(self._fire(f, p, t, now))
            elif pf.fired_wall is not None and pf.healed_wall is None and pf.due_to_heal(now):
                pf.healed_wall = now
                changed.append(self._heal(f, p, t))
        return changed

    def _split(self, f: Fault, t: float) -> str:
        assert self.network is not None
        sides = [list(side) for side in f.sides]
        detail = "|".join(",".join(side) for side in sides)
        uavs = (
            [[u for s in side for u in self.site_uavs.get(s, [])] for side in sides]
            if self.site_uavs
            else []
        )
        self.announce(FaultEvent(t=t, action="split", duration=f.duration, sides=sides, uavs=uavs))
        self.network.split(sides)
        self.sides = sides
        self.log.append({"kind": "split", "sides": sides, "t": round(t, 3), "duration": f.duration})
        self.lines.append(f"t={t:7.1f}  launcher splits the sites {detail} for {f.duration:g}s")
        return f"split {detail}"

    def _rejoin(self, t: float) -> str:
        assert self.network is not None
        self.announce(FaultEvent(t=t, action="heal"))
        self.network.heal()
        self.sides = None
        self.lines.append(f"t={t:7.1f}  launcher heals the split")
        return "heal split"

    def _fire(self, f: Fault, p: Handle, t: float, now: float) -> str:
        assert f.agent is not None
        self.announce(FaultEvent(t=t, action=f.kind, agent=f.agent, duration=f.duration))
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
        assert f.agent is not None
        # The kind too: a freeze and a cut of one agent may both be on.
        self.announce(resume(t, f.agent, f.kind))
        if f.kind == "freeze":
            p.thaw()
        else:
            p.plug(True)
        self.frozen.discard(f.agent)
        self.lines.append(f"t={t:7.1f}  launcher resumes {f.agent}")
        return f"resume {f.agent}"
