"""What every promise's check shares: the bounds, violations, the verdict, the facts."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

import msgspec

from schemas.messages import Message
from schemas.scenario import Scenario
from swarm.evidence.history import History
from swarm.mission.scenario import timing
from swarm.space.grid import uav_radius
from swarm.team.peer import FAILOVER_GRACE_S, PeerTiming
from swarm.wire.keys import Keys

PROMISES: dict[str, str] = {
    "motion": "physically possible motion",
    "airspace": "out of no-fly zones, over the area",
    "detection": "honest detections",
    "coverage": "honest coverage",
    "alert": "every alert acted on",
    "loss": "no false loss",
    "convergence": "convergence",
    "nothing_lost": "nothing lost",
    "records": "clean records",
}
"""Every promise checked, by the name a violation carries."""


class BoundsError(ValueError):
    """A `--bounds` override that names no bound or holds no number."""


class Bounds(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """How much slack each promise allows. Times are sim seconds, lengths metres."""

    time_scale: float
    # A mover may exceed its speed by this fraction, plus `position_m` per step.
    speed_tolerance: float = 0.01
    # Metres of slack on every position and distance (rounding, float noise).
    position_m: float = 0.05
    # From the moment an owner of an alert's LKP is free (and up) to its search.
    alert_s: float
    # From a membership change to every live UAV flying the new partition.
    convergence_s: float
    # After a freeze, cut or split heals: how long its losses may still be reported.
    loss_s: float
    # A freeze or kill takes effect a moment after the launcher announces it.
    stop_s: float
    # A UAV hears a survivor's new state (its first, or a turn) within this.
    hear_s: float

    @classmethod
    def for_scenario(cls, scenario: Scenario, time_scale: float, tick_s: float = 0.0) -> Bounds:
        """Bounds from the scenario's lease, membership timeout and the UAVs' periods.

        Wall seconds at `time_scale`: an alert is taken up within a second of wall time
        (delivery plus a tick); a membership change settles within a heartbeat, a
        router's failover grace and four leases (a frozen UAV's router must expire its
        link first); a fault stops a UAV, and a message reaches it, within two pose
        periods (or, in `swarm.sim`, one tick of `tick_s` sim s, when that is longer).
        """
        tm = timing(scenario)
        lease = max(tm.link_lease_s, tm.membership_timeout_s)
        peer = PeerTiming.for_scenario(scenario)
        return cls(
            time_scale=time_scale,
            alert_s=1.0 * time_scale,
            convergence_s=(peer.heartbeat_period_s + FAILOVER_GRACE_S + 4 * lease) * time_scale,
            loss_s=(peer.heartbeat_period_s + 2 * lease) * time_scale,
            stop_s=max(2 * peer.pose_period_s * time_scale, tick_s),
            hear_s=max(2 * peer.pose_period_s * time_scale, tick_s),
        )

    def override(self, changes: Mapping[str, str]) -> Bounds:
        """These bounds with `name=value` pairs replaced; BoundsError names a bad one."""
        known = set(self.__struct_fields__)
        values: dict[str, float] = {}
        for name, text in changes.items():
            if name not in known:
                raise BoundsError(
                    f"--bounds: no bound {name!r} (known: {', '.join(sorted(known))})"
                )
            try:
                v = float(text)
            except ValueError:
                raise BoundsError(f"--bounds: {name}={text!r} is not a number") from None
            if not math.isfinite(v) or v < 0 or (name == "time_scale" and v == 0):
                raise BoundsError(f"--bounds: {name}={text!r} must be finite and >= 0")
            values[name] = v
        return msgspec.structs.replace(self, **values)


class Violation(msgspec.Struct, frozen=True):
    """One broken promise: by whom, when (sim s), what, and the messages that show it."""

    promise: str
    agent: str
    t: float
    detail: str
    evidence: list[dict[str, Any]] = []

    def line(self) -> str:
        """The violation on one line, its evidence named by kind, sender and sim time."""
        shown = ", ".join(_named(e) for e in self.evidence)
        tail = f" [evidence: {shown}]" if shown else ""
        return f"{self.promise}: {self.agent} t={self.t:.2f}: {self.detail}{tail}"


def _named(doc: dict[str, Any]) -> str:
    """`pose uav1 t=10.50` for a message as builtins."""
    who = next((doc[k] for k in ("uav", "agent", "observer", "survivor") if k in doc), "")
    t = doc.get("t")
    return " ".join(str(x) for x in (doc.get("type", "?"), who) if x) + (
        f" t={t:.2f}" if isinstance(t, float | int) else ""
    )


class Verdict(msgspec.Struct):
    """What the checker found: violations, how much each promise judged, and the bounds."""

    bounds: Bounds
    checked: dict[str, int]
    violations: list[Violation]
    # Cases a promise could not judge (the recording ended first, a change came sooner).
    unjudged: dict[str, int]
    # Payloads the agents refused on the bus, per agent (their Dropped reports).
    refused: dict[str, int]
    # Survivors alerted but not found, and why that breaks no promise.
    misses: dict[str, str]
    faults: list[str]
    # The closest each promise came to its bound (speed ratio, metres, sim seconds).
    worst: dict[str, float] = {}
    notes: list[str] = []
    # A camera that can miss: the passes over each survivor that found nothing.
    camera_misses: dict[str, int] = {}

    @property
    def ok(self) -> bool:
        return not self.violations

    def doc(self) -> dict[str, Any]:
        out: dict[str, Any] = msgspec.to_builtins(self)
        out["ok"] = self.ok
        out["promises"] = PROMISES
        out["violations_by_promise"] = dict(Counter(v.promise for v in self.violations))
        return out


class Facts(History):
    """The history, the bounds it is judged by, and what the checks noticed on the way."""

    def __init__(self, scenario: Scenario, keys: Keys, bounds: Bounds) -> None:
        super().__init__(scenario, keys, bounds.time_scale, bounds.stop_s, bounds.hear_s)
        self.bounds = bounds
        # The closest each promise came to its bound, for the verdict's `worst`.
        self.worst: dict[str, float] = {}
        self.notes: list[str] = []

    def note(self, measure: str, value: float) -> None:
        if value > self.worst.get(measure, -math.inf):
            self.worst[measure] = value


Result = tuple[int, list[Violation], int]
"""A promise's check: how many cases it judged, its violations, how many it could not judge."""


def ev(msg: Message) -> dict[str, Any]:
    """A message as evidence (builtins)."""
    out: dict[str, Any] = msgspec.to_builtins(msg)
    return out


def pt(p: Sequence[float] | None) -> str:
    """A point as `(x, y)` to two decimals, `-` for none."""
    return "-" if p is None else f"({p[0]:.2f}, {p[1]:.2f})"


def reach_unheard(f: Facts, uid: str, p: tuple[float, float], t: float) -> bool:
    """The UAV went unheard (`Flight.unheard`) before t, and p lay within its footprint's
    reach of where it was last heard (or of home, if never heard before): for all the
    history shows, its footprint was at p."""
    life = f.lives[uid]
    spec = f.specs[uid]
    for a, z in life.unheard:
        if a > t:
            continue
        here = life.at(a)
        if here is None and life.plan_at(a) is None:
            here = spec.home
        if here is None:
            continue
        reach = spec.speed * (min(z, t) - a + f.bounds.stop_s) + uav_radius(spec) + f.grid.cell
        if math.dist(here, p) <= reach:
            return True
    return False
