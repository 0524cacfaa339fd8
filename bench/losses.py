"""False losses, judged by what a recording shows.

UAVs no longer hear each other's heartbeats (a liveliness token tells a death), so
a count of heartbeats says nothing about whether the swarm lost a UAV it should
have kept. This reads every membership change in a recording: each UAV it lost
is one loss, reported by the UAV that says the change. A loss is

- explained as `swarm verify` explains one (`swarm.evidence.history.loss_explained`): the
  lost UAV had said Leave, or a fault the launcher announced (kill, freeze or cut
  of either UAV, or a split between them) covered it, from the fault until its
  respawn, resume or heal plus `grace_s` sim seconds to notice;
- false if not, and the lost UAV was heard after it (a Pose or Heartbeat it
  stamped later): it was alive, and the swarm dropped it;
- unknown if neither: the lost UAV is never heard again, so it died, or the
  recording missed it.

A count of false losses is a measurement only if the recording could have shown
one: no UAV heard at all, or (given the mission's end `t_end`) no UAV heard in its
last `cover_s` sim seconds, leaves a zero unproven, and `false_or_none()` is None.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from schemas.messages import Event, FaultEvent, Heartbeat, Leave, MembershipChange, Pose
from swarm.evidence.history import loss_explained, parse_faults
from swarm.evidence.notices import legacy

NO_DATA = "no data"


@dataclass
class Losses:
    """Every loss in a recording, sorted into explained, false and unknown."""

    total: int = 0
    explained: int = 0
    false: int = 0
    unknown: int = 0
    # Whether the recording holds any UAV's Pose or Heartbeat, and up to what sim time.
    heard: bool = False
    heard_until: float | None = None
    # Whether it covers the mission up to its end (None: no end given).
    covers_end: bool | None = None
    false_examples: list[dict[str, Any]] = field(default_factory=list)

    @property
    def measured(self) -> bool:
        """Could the recording have shown a false loss?"""
        return self.heard and self.covers_end is not False

    def false_or_none(self) -> int | None:
        """The count of false losses; None where a zero would come from nothing.

        A positive count stands whatever the coverage: each one is seen.
        """
        return self.false if self.false or self.measured else None

    def doc(self) -> dict[str, Any]:
        return {
            "losses": self.total,
            "false_losses": self.false_or_none(),
            "explained_losses": self.explained,
            "unknown_losses": self.unknown,
            "uavs_heard_until": None if self.heard_until is None else round(self.heard_until, 3),
            "false_loss_examples": self.false_examples,
        }


def judge(
    messages: Iterable[Any],
    *,
    grace_s: float = 5.0,
    t_end: float | None = None,
    cover_s: float = 5.0,
    examples: int = 5,
    time_scale: float = 1.0,
) -> Losses:
    """Sort the losses of a recording's decoded messages (file order) into explained,
    false and unknown; `grace_s` and `cover_s` are sim seconds."""
    losses: list[tuple[str, str, float]] = []  # (reporter, lost UAV, sim t)
    notices: list[FaultEvent] = []
    respawns: list[Event] = []
    heard: dict[str, list[float]] = defaultdict(list)
    left: dict[str, float] = {}
    for m in messages:
        if isinstance(m, Pose | Heartbeat):
            heard[m.uav].append(m.t)
        elif isinstance(m, Leave):
            left[m.uav] = min(left.get(m.uav, math.inf), m.t)
        elif isinstance(m, Event) and m.kind == "respawn":
            respawns.append(m)
        else:
            if isinstance(m, Event):
                m = legacy(m)  # what an older recording said in words
            if isinstance(m, FaultEvent):
                notices.append(m)
            elif isinstance(m, MembershipChange):
                losses += [(m.uav, u, m.t) for u in m.lost]
    faults = parse_faults(notices, respawns, time_scale)
    last = {u: max(ts) for u, ts in heard.items()}
    out = Losses(total=len(losses), heard=bool(last))
    out.heard_until = max(last.values()) if last else None
    if t_end is not None:
        out.covers_end = out.heard_until is not None and out.heard_until >= t_end - cover_s

    for reporter, uav, t in losses:
        if loss_explained(faults, left, reporter, uav, t, grace_s):
            out.explained += 1
        elif last.get(uav, -math.inf) > t:
            out.false += 1
            if len(out.false_examples) < examples:
                after = min(x for x in heard[uav] if x > t)
                out.false_examples.append(
                    {
                        "reporter": reporter,
                        "lost": uav,
                        "t": round(t, 3),
                        "heard_at": round(after, 3),
                    }
                )
        else:
            out.unknown += 1
    return out


def cell(n: int | None, unknown: int = 0) -> str:
    """A false-loss count for a table: "no data", "3", or "0 (+2 unknown)"."""
    if n is None:
        return NO_DATA
    return f"{n} (+{unknown} unknown)" if unknown else str(n)
