"""Check every received payload against the mission before it reaches a state machine.

A receiver must not be steerable by junk: a payload is accepted only if it is
small enough, decodes as the one type its key carries, comes from a roster id
that matches the key, holds finite numbers and in-area positions, and is
neither from the future nor stale. Each failure has one reason, so that
receivers can count drops per reason. Pure: the receiver passes in its sim time.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import msgspec

from schemas.messages import (
    Alert,
    Coverage,
    Detection,
    Heartbeat,
    MembershipChange,
    Message,
    MissionState,
    Partition,
    Plan,
    Pose,
    Start,
    SurvivorState,
)
from schemas.scenario import Scenario
from swarm.mission.scenario import timing
from swarm.space.grid import grid_of
from swarm.wire import codec
from swarm.wire.keys import BY_TYPE, Keys, Role, place_of
from swarm.wire.keys import sender_of as sender_of

REASONS = (
    "size",
    "decode",
    "key",
    "wrong_type",
    "unknown_sender",
    "spoofed",
    "non_finite",
    "out_of_area",
    "early",
    "future",
    "stale",
    "replay",
)
"""Why a payload was dropped, in the order the checks run."""

# Agents that are not in the roster but may speak on `agent` topics (events, drop reports).
_SERVICE_IDS = frozenset({"launcher", "recorder"})
# Streams whose sender time only ever grows; an older one is a replay.
_MONOTONIC = (Heartbeat, Pose)


class Rejected(ValueError):
    """A payload that failed a check; `reason` is one of REASONS."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason
        self.detail = detail


@dataclass(frozen=True)
class Limits:
    """How much a receiver tolerates. Times are sim seconds."""

    max_bytes: int = 64 * 1024
    # Mission-state replies carry alerts, detections and coverage, and a lawnmower plan a
    # waypoint per cell (a 1.4 x 2.2 km area of 25 m cells, one UAV: 75 kB): allow more.
    max_state_bytes: int = 1024 * 1024
    future_s: float = 5.0
    stale_s: float = 30.0
    margin_m: float = 1.0

    def bytes_for(self, kind: type) -> int:
        """The largest payload of message type `kind` a receiver takes."""
        return self.max_state_bytes if kind in (MissionState, Plan) else self.max_bytes

    @classmethod
    def for_scenario(cls, scenario: Scenario, time_scale: float) -> Limits:
        """Windows of a few wall seconds at the mission's time scale; a margin of 1% of the area."""
        env = scenario.environment
        return cls(
            future_s=2.0 * time_scale + 1.0,
            stale_s=timing(scenario).stale_window_s * time_scale + 1.0,
            margin_m=max(1.0, 0.01 * max(env.width, env.height)),
        )


@dataclass
class Validator:
    """Checks payloads of one mission for one receiver; remembers senders' latest times."""

    scenario: Scenario
    keys: Keys
    limits: Limits = field(default_factory=Limits)
    _last: dict[str, float] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        s = self.scenario
        self.uavs = frozenset(u.id for u in s.uavs)
        self.survivors = frozenset(v.id for v in s.survivors)
        self.observers = frozenset(o.id for o in s.observers)
        self.agents = self.uavs | self.survivors | self.observers | _SERVICE_IDS
        self.rosters: dict[Role, frozenset[str]] = {
            "uav": self.uavs,
            "survivor": self.survivors,
            "observer": self.observers,
            "agent": self.agents,
        }
        grid = grid_of(s)
        self.nx, self.ny = grid.nx, grid.ny
        m = self.limits.margin_m
        self.box = (-m, -m, s.environment.width + m, s.environment.height + m)

    def expected(self, key: str) -> tuple[type, str | None]:
        """The message type a key carries and the sender id the key names."""
        found = self.keys.lookup(key)
        if found is None:
            raise Rejected("key", key[:80])
        row, ident = found
        return row.message, ident

    def check(self, key: str, payload: bytes, t_now: float | None) -> Message:
        """The decoded message, or Rejected; `t_now` is our sim time (None: no epoch yet)."""
        kind, ident = self.expected(key)
        limit = self.limits.bytes_for(kind)
        if len(payload) > limit:
            raise Rejected("size", f"{len(payload)} bytes > {limit}")
        try:
            msg = codec.decode(payload)
        except codec.DecodeError as exc:
            raise Rejected("decode", str(exc)[:80]) from None
        if type(msg) is not kind:
            raise Rejected("wrong_type", f"{type(msg).__name__} on {kind.__name__} key")
        if ident is not None:
            self._check_sender(msg, ident)
        bad = _first_non_finite(msg)
        if bad is not None:
            raise Rejected("non_finite", bad)
        self._check_content(msg)
        where = place_of(msg)
        if where is not None:
            self._check_region(key, where)
        if not isinstance(msg, Start):
            t = msg.t
            if t_now is None:
                # No clock yet, so no way to judge it; nobody real speaks before the epoch.
                raise Rejected("early", f"t={t:.1f} before the epoch is known")
            if t > t_now + self.limits.future_s:
                raise Rejected("future", f"t={t:.1f} at {t_now:.1f}")
            # A durable topic's history (a late joiner, a healed link) is old but still news.
            if t < t_now - self.limits.stale_s and not BY_TYPE[kind].durable:
                raise Rejected("stale", f"t={t:.1f} at {t_now:.1f}")
        if isinstance(msg, _MONOTONIC):
            last = self._last.get(key)
            if last is not None and msg.t < last:
                raise Rejected("replay", f"t={msg.t:.2f} after {last:.2f}")
            self._last[key] = msg.t
        return msg

    def _check_sender(self, msg: Message, ident: str) -> None:
        """The key's (or a nested message's) `ident` is in its topic's roster, and is the sender."""
        row = BY_TYPE[type(msg)]
        sender = sender_of(msg)
        if row.role is None or ident not in self.rosters[row.role]:
            raise Rejected("unknown_sender", ident)
        if sender != ident:
            raise Rejected("spoofed", f"{sender} on {ident}'s key")

    def _check_content(self, msg: Message) -> None:
        match msg:
            case Pose():
                self._point((msg.x, msg.y))
            case Heartbeat():
                self._point(msg.home)
            case Plan():
                self._points([msg.start, *msg.waypoints])
                if msg.lkp is not None:
                    self._point(msg.lkp)
                if msg.target is not None:
                    self._known(msg.target, self.survivors)
            case Partition():
                self._points(msg.polygon)
                for m in msg.members:
                    self._known(m, self.uavs)
            case MembershipChange():
                for m in (*msg.lost, *msg.back, *msg.members):
                    self._known(m, self.uavs)
            case Coverage():
                self._runs(msg.runs)
            case Detection():
                self._point(msg.position)
                self._known(msg.survivor, self.survivors)
            case SurvivorState():
                self._point(msg.position)
            case Alert():
                self._point(msg.lkp)
                self._known(msg.survivor, self.survivors)
            case MissionState():
                self._known(msg.uav, self.uavs)
                for a in msg.alerts:
                    self._check_sender(a, a.observer)
                    self._check_content(a)
                for d in msg.detections:
                    self._check_sender(d, d.uav)
                    self._check_content(d)
                for v in msg.survivors:
                    self._check_sender(v, v.survivor)
                    self._check_content(v)
                self._runs(msg.covered)
            case _:
                pass

    def _check_region(self, key: str, where: tuple[float, float]) -> None:
        """A truth (an alert) travels in the region of its position (LKP): receivers watch
        regions."""
        keys = self.keys
        if math.isinf(keys.region_m):
            return  # keys that do not know the mission's regions (a reader of old files)
        region = keys.region_in(key)
        if region is None:
            raise Rejected("key", f"no region in {key[:80]}")
        box = keys.region_box(region)
        if box is None:
            raise Rejected("key", f"region {region[:20]} in {key[:80]}")
        m, (x, y) = self.limits.margin_m, where
        if not (box[0] - m <= x <= box[2] + m and box[1] - m <= y <= box[3] + m):
            raise Rejected("out_of_area", f"({x:.1f}, {y:.1f}) outside region {region}")

    def _point(self, p: tuple[float, float]) -> None:
        x0, y0, x1, y1 = self.box
        if not (x0 <= p[0] <= x1 and y0 <= p[1] <= y1):
            raise Rejected("out_of_area", f"({p[0]:.1f}, {p[1]:.1f})")

    def _points(self, ps: Iterable[tuple[float, float]]) -> None:
        for p in ps:
            self._point(p)

    def _runs(self, runs: Iterable[tuple[int, int, int]]) -> None:
        for i, j0, j1 in runs:
            if i >= self.nx or j1 >= self.ny or j0 > j1:
                raise Rejected("out_of_area", f"run ({i}, {j0}, {j1}) outside {self.nx}x{self.ny}")

    @staticmethod
    def _known(ident: str, roster: frozenset[str]) -> None:
        if ident not in roster:
            raise Rejected("unknown_sender", f"names unknown {ident}")


def _first_non_finite(value: object, path: str = "") -> str | None:
    """The path of the first NaN or infinity anywhere in a message, else None."""
    if isinstance(value, float):
        return None if math.isfinite(value) else (path or "value")
    if isinstance(value, msgspec.Struct):
        for name in value.__struct_fields__:
            bad = _first_non_finite(getattr(value, name), f"{path}.{name}" if path else name)
            if bad is not None:
                return bad
    elif isinstance(value, (list, tuple)):
        for k, item in enumerate(value):
            bad = _first_non_finite(item, f"{path}[{k}]")
            if bad is not None:
                return bad
    return None
