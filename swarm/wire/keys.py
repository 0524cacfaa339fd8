"""The key space: one table of every topic a mission uses, under `sar/<mission>/`.

Each `Topic` row names a key pattern, the one message type it carries, the
field holding the sender id and the roster that id must come from. Keys,
subscription patterns, key lookup, `sender_of` and the Validator's type and
sender checks all derive from `TOPICS`. To add a message kind: the Struct in
`schemas/messages.py` (plus `Message` and `MESSAGE_TYPES`), one row here, then
`swarm schemas --out schemas/json`; content checks in `swarm/wire/validate.py` only
if it carries positions or names other agents.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Literal

from schemas.messages import (
    Alert,
    Coverage,
    Detection,
    Dropped,
    Event,
    FaultEvent,
    Heartbeat,
    Leave,
    MembershipChange,
    Message,
    MissionState,
    Partition,
    Plan,
    Pose,
    Start,
    SurvivorState,
)

ROOT = "sar"
# Survivors' truth carries a square region of the area in its key (`.../truth/<i>_<j>`), so
# that the routers hand each receiver only the regions it looks at: regions of at least
# REGION_MIN_M, REGIONS_ACROSS of them across the area's longer side.
REGION_MIN_M = 100.0
REGIONS_ACROSS = 6
ALIVE = "@alive"
"""Liveliness tokens live at `@alive/<kind>/<id>`: keys, but not messages."""

Role = Literal["uav", "survivor", "observer", "agent"]
"""Which roster a sender id must be in; `agent` is any of them plus the service agents."""


@dataclass(frozen=True)
class Topic:
    """One row of the wire table: what a key pattern carries and who may send on it.

    `pattern` is relative to the mission prefix; a `*` chunk stands for the
    sender id, so the pattern is also the Zenoh subscription for every sender.
    """

    kind: str
    pattern: str
    message: type[Message]
    sender: str | None
    role: Role | None
    # Mission state that must not be lost: each publisher keeps its last `cache` samples
    # for late joiners and healed links (zenoh-ext advanced pub/sub); 0: best effort.
    cache: int = 0
    # The key ends in one more chunk, the region of the message's position (see `Keys`).
    regional: bool = False

    @property
    def durable(self) -> bool:
        return self.cache > 0

    @cached_property
    def ident_at(self) -> int | None:
        """Index of the sender-id chunk in the pattern, None if the key names no sender."""
        chunks = self.pattern.split("/")
        return chunks.index("*") if "*" in chunks else None

    @cached_property
    def _around(self) -> tuple[str, str] | None:
        """The pattern before and after its `*`, for building keys by concatenation."""
        if self.ident_at is None:
            return None
        before, after = self.pattern.split("*")
        return before, after

    def relative(self, ident: str | None = None) -> str:
        """The key under the mission prefix, for sender `ident`."""
        around = self._around
        if around is None:
            return self.pattern
        if ident is None:
            raise ValueError(f"topic {self.kind} needs a sender id")
        return around[0] + ident + around[1]


TOPICS: tuple[Topic, ...] = (
    Topic("pose", "uav/*/pose", Pose, "uav", "uav"),
    Topic("heartbeat", "uav/*/heartbeat", Heartbeat, "uav", "uav"),
    Topic("plan", "uav/*/plan", Plan, "uav", "uav", cache=2),
    Topic("partition", "uav/*/partition", Partition, "uav", "uav", cache=4),
    # Deltas; a UAV also resends all it has covered every few seconds.
    Topic("coverage", "uav/*/coverage", Coverage, "uav", "uav", cache=16),
    Topic("detection", "uav/*/detection", Detection, "uav", "uav", cache=64),
    Topic("leave", "uav/*/leave", Leave, "uav", "uav", cache=4),
    # Older recordings carry these as Events, kind "membership".
    Topic("membership", "uav/*/membership", MembershipChange, "uav", "uav", cache=32),
    # On change only (a turn, the edge, a new region): the cache's last state is what a late
    # joiner needs. Keyed by region too: a receiver subscribes to the regions it watches.
    Topic("truth", "survivor/*/truth", SurvivorState, "survivor", "survivor", 1, True),
    # One alert per survivor per interval: enough for every survivor an observer can see.
    # Keyed by the region of its LKP: the UAVs that own it hear it.
    Topic("alert", "observer/*/alert", Alert, "observer", "observer", 64, True),
    Topic("event", "event/*", Event, "agent", "agent", cache=32),
    Topic("dropped", "dropped/*", Dropped, "agent", "agent"),
    # A queryable: a UAV serves the mission state it knows here.
    Topic("state", "state/*", MissionState, "uav", "uav"),
    # Said once (and once more with the end): a late joiner gets it from the cache.
    Topic("start", "control/start", Start, None, None, cache=1),
    # The launcher's faults, typed (older recordings carry them as Events, kind "fault").
    Topic("fault", "control/fault", FaultEvent, None, None, cache=32),
)
"""The wire table: key pattern under `sar/<mission>/` -> message type -> sender."""


def _checked(topics: tuple[Topic, ...]) -> tuple[Topic, ...]:
    """The table, after making sure every lookup derived from it is unambiguous."""
    for name, values in (
        ("kind", [t.kind for t in topics]),
        ("pattern", [t.pattern for t in topics]),
        ("message type", [t.message for t in topics]),
    ):
        if len(set(values)) != len(values):
            raise ValueError(f"two topics share a {name}")
    for t in topics:
        chunks = t.pattern.split("/")
        wild = [c for c in chunks if "*" in c or "$" in c]
        if wild not in ([], ["*"]) or ALIVE in chunks or "" in chunks:
            raise ValueError(f"topic {t.kind}: pattern {t.pattern!r} needs one plain * at most")
        if (t.ident_at is None) != (t.sender is None) or (t.sender is None) != (t.role is None):
            raise ValueError(f"topic {t.kind}: a sender id needs a * chunk, a field and a role")
        if t.sender is not None and t.sender not in t.message.__struct_fields__:
            raise ValueError(f"topic {t.kind}: {t.message.__name__} has no field {t.sender}")
    return topics


_TOPICS = _checked(TOPICS)
BY_KIND: dict[str, Topic] = {t.kind: t for t in _TOPICS}
BY_TYPE: dict[type, Topic] = {t.message: t for t in _TOPICS}
_BY_PATTERN: dict[str, Topic] = {t.pattern: t for t in _TOPICS}
_FIXED: dict[str, Topic] = {t.pattern: t for t in _TOPICS if t.ident_at is None}
_IDENT_AT: tuple[int, ...] = tuple(sorted({t.ident_at for t in _TOPICS if t.ident_at is not None}))
_REGIONAL: frozenset[str] = frozenset(t.pattern for t in _TOPICS if t.regional)


def place_of(msg: Message) -> tuple[float, float] | None:
    """The position whose region a regional message's key names (None: not regional)."""
    if isinstance(msg, SurvivorState):
        return msg.position
    if isinstance(msg, Alert):
        return msg.lkp
    return None


def region_side(width: float, height: float) -> float:
    """The side of a truth region for an area (m): one region holds a small area whole."""
    return max(REGION_MIN_M, max(width, height) / REGIONS_ACROSS)


Box = tuple[float, float, float, float]
"""(x0, y0, x1, y1), metres."""


def topic_of(msg: Message) -> Topic | None:
    """The row a message travels under; None for types with no topic (Liveliness)."""
    return BY_TYPE.get(type(msg))


def sender_of(msg: Message) -> str | None:
    """The id a message claims to come from, read from its row's sender field."""
    row = BY_TYPE.get(type(msg))
    if row is None or row.sender is None:
        return None
    sender: str = getattr(msg, row.sender)
    return sender


@dataclass(frozen=True)
class Keys:
    """Key expressions of one mission; two missions never share a key.

    `region_m` is the side of the squares that regional keys (truth) name; every process
    of a mission must use the same (`region_side` of its area). The default, inf, puts
    the whole plane in one region, `0_0`.
    """

    mission: str
    region_m: float = math.inf

    @classmethod
    def for_area(cls, mission: str, width: float, height: float) -> Keys:
        return cls(mission, region_side(width, height))

    @cached_property
    def prefix(self) -> str:
        return f"{ROOT}/{self.mission}"

    @cached_property
    def _head(self) -> str:
        return self.prefix + "/"

    @property
    def all(self) -> str:
        """Every message key of the mission (Zenoh's `**` skips the `@alive` tokens)."""
        return f"{self.prefix}/**"

    @property
    def all_alive(self) -> str:
        """Every liveliness token of the mission, of any kind and depth."""
        return f"{self.prefix}/{ALIVE}/**"

    def key(self, kind: str, ident: str | None = None, region: str | None = None) -> str:
        """The key of topic `kind` for sender `ident` (no ident for sender-less topics);
        a regional topic's key needs its `region`."""
        row = BY_KIND[kind]
        key = self._head + row.relative(ident)
        if row.regional:
            if region is None:
                raise ValueError(f"topic {kind} needs a region")
            return f"{key}/{region}"
        return key

    def pattern(self, kind: str) -> str:
        """The subscription covering topic `kind` from every sender (and every region)."""
        row = BY_KIND[kind]
        return self._head + row.pattern + ("/*" if row.regional else "")

    # -- regions -------------------------------------------------------------
    def _index(self, v: float) -> int:
        return 0 if math.isinf(self.region_m) else math.floor(v / self.region_m)

    def region_of(self, x: float, y: float) -> str:
        """The region chunk of a position."""
        return f"{self._index(x)}_{self._index(y)}"

    def region_box(self, region: str) -> Box | None:
        """The square a region chunk names (None: not a region of ours)."""
        try:
            i, j = (int(v) for v in region.split("_"))
        except ValueError:
            return None
        if math.isinf(self.region_m):
            return (-math.inf, -math.inf, math.inf, math.inf) if (i, j) == (0, 0) else None
        m = self.region_m
        return (i * m, j * m, (i + 1) * m, (j + 1) * m)

    def regions(self, box: Box) -> list[str]:
        """Every region a box touches, row by row: a rectangle of regions."""
        i0, j0, i1, j1 = (self._index(v) for v in box)
        return [f"{i}_{j}" for j in range(j0, j1 + 1) for i in range(i0, i1 + 1)]

    def regions_box(self, box: Box) -> Box:
        """The square union of `regions(box)`: everything a watcher of those regions hears."""
        if math.isinf(self.region_m):
            return (-math.inf, -math.inf, math.inf, math.inf)
        m = self.region_m
        i0, j0, i1, j1 = (self._index(v) for v in box)
        return (i0 * m, j0 * m, (i1 + 1) * m, (j1 + 1) * m)

    def in_region(self, kind: str, region: str) -> str:
        """The subscription to a regional topic from every sender, in one region."""
        return f"{self.pattern(kind)[:-1]}{region}"

    def truth_in(self, region: str) -> str:
        """The subscription to every survivor's truth in one region."""
        return self.in_region("truth", region)

    def truth_of(self, survivor: str) -> str:
        """The subscription to one survivor's truth, in every region."""
        return self.key("truth", survivor, "*")

    @cached_property
    def _caches(self) -> dict[str, int]:
        return {}

    def cache_of(self, key: str) -> int:
        """How many samples the publisher of `key` caches (0: a best-effort key); remembered
        per key, for it is asked for every message sent."""
        known = self._caches.get(key)
        if known is None:
            found = self.lookup(key)
            known = 0 if found is None else found[0].cache
            if len(self._caches) < 100_000:  # keys of junk must not grow it without end
                self._caches[key] = known
        return known

    def patterns(self, *kinds: str) -> list[str]:
        """Subscriptions for several topics, in the order given."""
        return [self.pattern(k) for k in kinds]

    def sent_by(self, role: Role, ident: str) -> list[str]:
        """Every key (a regional one: every region's) a sender `ident` of `role` publishes
        on: its role's rows and `agent` rows."""
        rows = [t for t in TOPICS if t.role in (role, "agent")]
        return [self.key(t.kind, ident, "*" if t.regional else None) for t in rows]

    def lookup(self, key: str) -> tuple[Topic, str | None] | None:
        """(row, sender id) of a mission message key; None if foreign or not in the table."""
        head = self._head
        if not key.startswith(head):
            return None
        rest = key[len(head) :]
        fixed = _FIXED.get(rest)
        if fixed is not None:
            return fixed, None
        chunks = rest.split("/")
        for at in _IDENT_AT:
            if at < len(chunks):
                ident, chunks[at] = chunks[at], "*"
                row = _BY_PATTERN.get("/".join(chunks))
                if row is not None:  # a regional row's key without a region: a legacy key
                    return row, ident
                if len(chunks) > at + 2:  # a regional key: its row and one chunk more
                    row = _BY_PATTERN.get("/".join(chunks[:-1]))
                    if row is not None and row.regional and chunks[-1]:
                        return row, ident
                chunks[at] = ident
        return None

    def region_in(self, key: str) -> str | None:
        """The region chunk of a regional key (None for other keys)."""
        found = self.lookup(key)
        if found is None or not found[0].regional:
            return None
        if key.count("/") != self._head.count("/") + found[0].pattern.count("/") + 1:
            return None
        return key.rsplit("/", 1)[-1]

    def for_message(self, msg: Message) -> str:
        """The key a message is published on, from its type and sender."""
        row = BY_TYPE.get(type(msg))
        if row is None:
            raise TypeError(f"no key for {type(msg).__name__}")
        key = self._head + row.relative(sender_of(msg))
        where = place_of(msg)
        return key if where is None else f"{key}/{self.region_of(*where)}"

    def uav(self, uav: str, topic: str) -> str:
        """A UAV key for any topic name, also ones not in the table (for tests of junk)."""
        return f"{self.prefix}/uav/{uav}/{topic}"

    def pose(self, uav: str) -> str:
        return self.key("pose", uav)

    def heartbeat(self, uav: str) -> str:
        return self.key("heartbeat", uav)

    def plan(self, uav: str) -> str:
        return self.key("plan", uav)

    def partition(self, uav: str) -> str:
        return self.key("partition", uav)

    def coverage(self, uav: str) -> str:
        return self.key("coverage", uav)

    def detection(self, uav: str) -> str:
        return self.key("detection", uav)

    def truth(self, survivor: str, region: str = "0_0") -> str:
        return self.key("truth", survivor, region)

    def alert(self, observer: str, region: str = "0_0") -> str:
        return self.key("alert", observer, region)

    def event(self, agent: str) -> str:
        return self.key("event", agent)

    def dropped(self, agent: str) -> str:
        """Where an agent reports what its receivers refused."""
        return self.key("dropped", agent)

    def state(self, uav: str) -> str:
        """Queryable key where a UAV serves the mission state it knows."""
        return self.key("state", uav)

    @property
    def start(self) -> str:
        """Where the launcher announces the epoch and time scale."""
        return self.key("start")

    @property
    def fault(self) -> str:
        """Where the launcher announces each fault it injects or ends."""
        return self.key("fault")

    @property
    def scenario(self) -> str:
        """Where the launcher and the recorder answer with the scenario's TOML text."""
        return f"{self.prefix}/control/scenario"

    def alive(self, kind: str, ident: str) -> str:
        return f"{self.prefix}/{ALIVE}/{kind}/{ident}"

    def alive_all(self, kind: str = "*") -> str:
        return f"{self.prefix}/{ALIVE}/{kind}/*"

    def is_alive(self, key: str) -> bool:
        """Whether a key is one of this mission's liveliness tokens."""
        return key.startswith(self._head + ALIVE + "/")

    def parse(self, key: str) -> tuple[str, str, str] | None:
        """(kind, id, topic) of a mission key, e.g. ("uav", "uav1", "pose"); None if foreign.

        `kind` is the pattern's first chunk, `topic` the row's kind; a token
        `@alive/<kind>/<id>` gives (kind, id, "alive"); sender-less keys give None.
        """
        found = self.lookup(key)
        if found is not None:
            row, ident = found
            return None if ident is None else (row.pattern.split("/", 1)[0], ident, row.kind)
        head = self._head + ALIVE + "/"
        if key.startswith(head):
            parts = key[len(head) :].split("/")
            if len(parts) == 2:
                return (parts[0], parts[1], "alive")
        return None
