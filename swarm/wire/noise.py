"""Seeded hostile traffic for a mission's keys: what `swarm agent noise` sends.

Every payload made here is meant to be dropped by a receiver's Validator, each
kind for its own reason, so a flood can load a mission without steering it.
(A well-formed message from a roster id on its own key cannot be told from the
real thing without `--secure`; that is not noise, it is forgery.) Pure: the
caller passes in sim time and what it captured for replays.
"""

from __future__ import annotations

import math
import random
from collections.abc import Sequence
from dataclasses import dataclass, field

import msgspec

from schemas.messages import (
    Alert,
    Detection,
    Event,
    Heartbeat,
    Message,
    Partition,
    Plan,
    Pose,
    SurvivorState,
)
from schemas.scenario import Scenario
from swarm.wire import codec
from swarm.wire.keys import Keys, sender_of, topic_of
from swarm.wire.validate import Limits

KINDS = (
    "bytes",
    "wrong_type",
    "non_finite",
    "out_of_area",
    "spoofed",
    "stale",
    "future",
    "replay",
    "huge",
)
"""Noise kinds, each aimed at one Validator reason (replay: `stale`/`replay`)."""

# What each kind should be dropped for.
EXPECTED: dict[str, frozenset[str]] = {
    "bytes": frozenset({"decode", "size"}),
    "wrong_type": frozenset({"wrong_type"}),
    "non_finite": frozenset({"non_finite", "decode"}),
    "out_of_area": frozenset({"out_of_area"}),
    "spoofed": frozenset({"spoofed", "unknown_sender"}),
    # Early in a mission nothing can be stale yet: those come from the future instead.
    "stale": frozenset({"stale", "future"}),
    "future": frozenset({"future"}),
    "replay": frozenset({"stale", "replay", "future"}),
    "huge": frozenset({"size"}),
}

Captured = tuple[float, str, bytes]
"""A real message seen on the bus: its sender time, key and payload."""
REPLAY_DRAWS = 16
FAR_FUTURE = 1e9


@dataclass
class Noise:
    """A seeded source of (key, payload) pairs for one mission."""

    scenario: Scenario
    keys: Keys
    seed: int = 0
    kinds: Sequence[str] = KINDS
    limits: Limits = field(default_factory=Limits)

    def __post_init__(self) -> None:
        bad = [k for k in self.kinds if k not in KINDS]
        if bad or not self.kinds:
            raise ValueError(f"unknown noise kinds {bad}; choose from {', '.join(KINDS)}")
        self.rng = random.Random(self.seed)
        s = self.scenario
        self.uavs = [u.id for u in s.uavs]
        self.survivors = [v.id for v in s.survivors] or ["s1"]
        self.observers = [o.id for o in s.observers] or ["o1"]
        self.w, self.h = s.environment.width, s.environment.height

    # -- well-formed messages, each for the key of its sender ------------------
    def _inside(self) -> tuple[float, float]:
        return (self.rng.uniform(0, self.w), self.rng.uniform(0, self.h))

    def _any(self, t: float, p: tuple[float, float], durable: bool = True) -> tuple[str, Message]:
        """A well-formed message of a random kind; `durable=False`: only kinds whose age is
        checked (a durable topic's history is old by nature, see `swarm.wire.keys.TOPICS`)."""
        r = self.rng
        u, v, o = r.choice(self.uavs), r.choice(self.survivors), r.choice(self.observers)
        pick = r.randrange(8) if durable else r.choice((0, 1))
        msg: Message
        if pick == 0:
            msg = Pose(uav=u, t=t, x=p[0], y=p[1], z=5.0, yaw=0.5, mode="lawnmower")
        elif pick == 1:
            msg = Heartbeat(uav=u, t=t, mode="wbe", battery=0.5, home=p, partition_version="x")
        elif pick == 2:
            msg = Plan(uav=u, t=t, mode="wbe", start=p, t_start=t, speed=1.0, waypoints=[p, p])
        elif pick == 3:
            msg = Partition(uav=u, t=t, members=[u], version="x", polygon=[p, p, p])
        elif pick == 4:
            msg = Detection(uav=u, t=t, survivor=v, position=p, t_seen=t, distance=0.5)
        elif pick == 5:
            msg = SurvivorState(survivor=v, t=t, position=p, velocity=(0.1, 0.1))
        elif pick == 6:
            msg = Alert(observer=o, t=t, survivor=v, lkp=p, heading=1.0, speed=0.5, t_seen=t)
        else:
            msg = Event(agent=u, t=t, kind="mode", detail="noise")
        return self.keys.for_message(msg), msg

    def _far(self) -> tuple[float, float]:
        r = self.rng
        d = 10.0 * max(self.w, self.h) + 100.0
        return (r.choice((-d, self.w + d)), r.uniform(-d, self.h + d))

    # -- one payload per kind ---------------------------------------------------
    def make(
        self, kind: str, t_now: float | None, captured: Sequence[Captured] = ()
    ) -> tuple[str, bytes]:
        """One hostile (key, payload) of `kind` at the receivers' sim time `t_now`.

        With `t_now` None (we have not heard the epoch) the time-based kinds come from
        far in the future: a "future" relative to a wrong clock could land in the window.
        """
        t = 0.0 if t_now is None else max(t_now, 0.0)
        match kind:
            case "bytes":
                return self._bytes(t)
            case "wrong_type":
                return self._wrong_type(t)
            case "non_finite":
                return self._non_finite(t)
            case "out_of_area":
                return self._out_of_area(t)
            case "spoofed":
                return self._spoofed(t)
            case "stale":
                return self._stale(t, t_now)
            case "future":
                return self._future(t, t_now)
            case "replay":
                return self._replay(t, t_now, captured)
            case "huge":
                return self._huge(t)
        raise ValueError(f"unknown noise kind {kind!r}")

    def _bytes(self, t: float) -> tuple[str, bytes]:
        """Random bytes, mostly on a real message's key, now and then on Start's."""
        r = self.rng
        key, _ = self._any(t, self._inside())
        if r.random() < 0.1:
            key = self.keys.start
        return key, r.randbytes(r.randint(0, 256))

    def _wrong_type(self, t: float) -> tuple[str, bytes]:
        """A well-formed message of another type than its key carries."""
        key, msg = self._any(t, self._inside())
        while True:
            _, other = self._any(t, self._inside())
            if type(other) is not type(msg):
                return key, codec.encode(other)

    def _non_finite(self, t: float) -> tuple[str, bytes]:
        """A message whose position or time is infinite or NaN."""
        key, msg = self._any(t, self._inside())
        while isinstance(msg, Event):
            key, msg = self._any(t, self._inside())
        text = codec.encode(msg).decode()
        value = self.rng.choice(("1e999", "-1e999", "NaN", "Infinity"))
        # Replace the first number after a position or time field.
        for name in ('"x":', '"home":[', '"start":[', '"position":[', '"lkp":[', '"t":'):
            at = text.find(name)
            if at >= 0:
                at += len(name)
                end = at
                while text[end] not in ",]}":
                    end += 1
                return key, (text[:at] + value + text[end:]).encode()
        raise AssertionError("no number to spoil")  # pragma: no cover

    def _out_of_area(self, t: float) -> tuple[str, bytes]:
        """A message placed far outside the area."""
        key, msg = self._any(t, self._far())
        while isinstance(msg, Event):
            key, msg = self._any(t, self._far())
        return key, codec.encode(msg)

    def _spoofed(self, t: float) -> tuple[str, bytes]:
        """A message from a stranger on a key of its own, or naming someone else than
        the roster member whose key it is on."""
        r = self.rng
        key, msg = self._any(t, self._inside())
        roster = self.uavs + self.survivors + self.observers
        if r.random() < 0.5:
            fake = f"{r.choice(('uav', 's', 'o', 'x'))}{r.randint(90, 999)}"
            while fake in roster:
                fake += "x"
            msg = _with_sender(msg, fake)
            return self.keys.for_message(msg), codec.encode(msg)
        others = [a for a in roster if a != sender_of(msg)]
        return key, codec.encode(_with_sender(msg, r.choice(others or ["intruder"])))

    def _stale(self, t: float, t_now: float | None) -> tuple[str, bytes]:
        """A message older than the receivers' window, of a kind whose age is checked."""
        # Well clear of the edge: a receiver's clock may lag ours a little.
        old = t - 2 * self.limits.stale_s - 10.0
        if t_now is None or old < 0.0:
            # Nothing can be stale yet: make it from the future instead.
            return self.make("future", t_now)
        key, msg = self._any(old, self._inside(), durable=False)
        return key, codec.encode(msg)

    def _future(self, t: float, t_now: float | None) -> tuple[str, bytes]:
        """A message from beyond the receivers' window (far beyond, without an epoch)."""
        ahead = FAR_FUTURE if t_now is None else t + 2 * self.limits.future_s + 10.0
        key, msg = self._any(ahead, self._inside())
        return key, codec.encode(msg)

    def _replay(
        self, t: float, t_now: float | None, captured: Sequence[Captured]
    ) -> tuple[str, bytes]:
        """A real message captured long enough ago to be stale, on a key without history;
        a made-up stale one if a few draws find none."""
        r = self.rng
        # A few random draws: the capture is mostly recent, and this runs per payload.
        for _ in range(REPLAY_DRAWS if captured else 0):
            t_sent, key, payload = captured[r.randrange(len(captured))]
            if t_sent < t - 2 * self.limits.stale_s - 10.0 and not self.keys.cache_of(key):
                return key, payload
        return self.make("stale", t_now)

    def _huge(self, t: float) -> tuple[str, bytes]:
        """A real message, padded past the size limit with an unknown field."""
        key, msg = self._any(t, self._inside())
        size = self.limits.bytes_for(type(msg)) + self.rng.randint(1, 4096)
        raw = codec.encode(msg)
        return key, raw[:-1] + b',"pad":"' + b"z" * size + b'"}'

    def next(self, t_now: float | None, captured: Sequence[Captured] = ()) -> tuple[str, bytes]:
        """One payload of a kind picked at random from `kinds`."""
        return self.make(self.rng.choice(list(self.kinds)), t_now, captured)


def _with_sender(msg: Message, ident: str) -> Message:
    row = topic_of(msg)
    assert row is not None and row.sender is not None, f"{type(msg).__name__} names no sender"
    return msgspec.structs.replace(msg, **{row.sender: ident})


def captured(key: str, msg: Message) -> Captured:
    """What to keep of a real message for replaying it later."""
    return (float(getattr(msg, "t", math.inf)), key, codec.encode(msg))
