"""When a peer's periodic outputs are next due: pose, heartbeat, coverage and its resend.

Wall time throughout: rates are set in wall time, so that a faster mission does not
multiply them (see docs/transport.md).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

KINDS = ("pose", "beat", "cov", "resend")
# Pose and heartbeat count a hair early: ticks land just before the period as often as
# just after.
EARLY = {"pose": 0.99, "beat": 0.99, "cov": 1.0, "resend": 1.0}


@dataclass
class Cadence:
    """The wall period of each kind (inf: never) and the wall time it is next due."""

    periods: dict[str, float]
    next: dict[str, float] = field(default_factory=dict)

    @classmethod
    def start(cls, periods: dict[str, float], wall0: float) -> Cadence:
        """Everything due at once but the full coverage resend, one period after `wall0`."""
        nxt = {kind: -math.inf for kind in KINDS}
        nxt["resend"] = wall0 + periods["resend"]
        return cls(dict(periods), nxt)

    def due(self, kind: str, wall: float) -> bool:
        """Whether `kind` is due at `wall`, and if so, count it sent."""
        period = self.periods[kind]
        if wall < self.next[kind] or period == math.inf:
            return False
        self.next[kind] = wall + period * EARLY[kind]
        return True

    def now(self, kind: str) -> None:
        """Make `kind` due at once."""
        self.next[kind] = -math.inf

    def before(self, wall: float, kinds: Iterable[str]) -> bool:
        """Whether none of `kinds` is due yet at `wall`."""
        return wall < min(self.next[kind] for kind in kinds)

    def next_wall(self, coalesce: float = 0.0, also: Iterable[float] = ()) -> float:
        """The wall time of the next output due (or of `also`), inf: never; with
        `coalesce`, as late as the last one due within that time of the first."""
        due = [self.next[k] for k in KINDS if self.periods[k] != math.inf]
        due += list(also)
        first = min(due, default=math.inf)
        return max(d for d in due if d <= first + coalesce) if due else math.inf
