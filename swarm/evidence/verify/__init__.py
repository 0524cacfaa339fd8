"""The checker behind `swarm verify`: could this history have happened under the swarm's promises?

A history (`swarm.evidence.history`) is what an independent observer heard: every message
with its key, its exact bytes and its receive time (a recording, or a `swarm.sim`
run's bus log). The checks are pure: they take the history, the scenario and the bounds, and
return violations, each naming the promise, the agent, the sim time and the
messages that prove it. What happened to the network comes from the launcher's
fault Events (kill, freeze, cut, split, their heals, respawns) and from `Leave`
messages; everything else the checks derive themselves, from the physics (plans
are pure functions of time) and the partition (a pure function of its members).

One module per promise (`motion`, `detections`, `coverage`, `alerts`, `losses`,
`convergence`, `nothing_lost`, `records`), the shared pieces in `common`, the run
of them all in `checker`.
"""

from __future__ import annotations

from swarm.evidence.verify.alerts import FREE, SEARCHING
from swarm.evidence.verify.checker import check, check_log
from swarm.evidence.verify.common import PROMISES, Bounds, BoundsError, Verdict, Violation
from swarm.evidence.verify.report import report_lines

__all__ = [
    "FREE",
    "PROMISES",
    "SEARCHING",
    "Bounds",
    "BoundsError",
    "Verdict",
    "Violation",
    "check",
    "check_log",
    "report_lines",
]
