"""The key space: every Zenoh key a mission uses, under `sar/<mission>/`."""

from __future__ import annotations

from dataclasses import dataclass

from schemas.messages import (
    Alert,
    Coverage,
    Detection,
    Dropped,
    Event,
    Heartbeat,
    Message,
    Partition,
    Plan,
    Pose,
    Start,
    SurvivorState,
)

ROOT = "sar"


@dataclass(frozen=True)
class Keys:
    """Key expressions of one mission; two missions never share a key."""

    mission: str

    @property
    def prefix(self) -> str:
        return f"{ROOT}/{self.mission}"

    @property
    def all(self) -> str:
        return f"{self.prefix}/**"

    def uav(self, uav: str, topic: str) -> str:
        return f"{self.prefix}/uav/{uav}/{topic}"

    def pose(self, uav: str) -> str:
        return self.uav(uav, "pose")

    def heartbeat(self, uav: str) -> str:
        return self.uav(uav, "heartbeat")

    def plan(self, uav: str) -> str:
        return self.uav(uav, "plan")

    def partition(self, uav: str) -> str:
        return self.uav(uav, "partition")

    def coverage(self, uav: str) -> str:
        return self.uav(uav, "coverage")

    def detection(self, uav: str) -> str:
        return self.uav(uav, "detection")

    def truth(self, survivor: str) -> str:
        return f"{self.prefix}/survivor/{survivor}/truth"

    def alert(self, observer: str) -> str:
        return f"{self.prefix}/observer/{observer}/alert"

    def event(self, agent: str) -> str:
        return f"{self.prefix}/event/{agent}"

    def dropped(self, agent: str) -> str:
        """Where an agent reports what its receivers refused."""
        return f"{self.prefix}/dropped/{agent}"

    def pattern(self, topic: str) -> str:
        """The key expression matching every sender's `topic` key, e.g. all alerts."""
        kind = {"truth": "survivor", "alert": "observer"}.get(topic, "uav")
        if topic in ("event", "dropped", "state"):
            return f"{self.prefix}/{topic}/*"
        return f"{self.prefix}/{kind}/*/{topic}"

    def alive(self, kind: str, ident: str) -> str:
        return f"{self.prefix}/@alive/{kind}/{ident}"

    def alive_all(self, kind: str = "*") -> str:
        return f"{self.prefix}/@alive/{kind}/*"

    @property
    def start(self) -> str:
        """Where the launcher announces the epoch and time scale."""
        return f"{self.prefix}/control/start"

    def state(self, uav: str) -> str:
        """Queryable key where a UAV serves the mission state it knows."""
        return f"{self.prefix}/state/{uav}"

    def parse(self, key: str) -> tuple[str, str, str] | None:
        """(kind, id, topic) of a mission key, e.g. ("uav", "uav1", "pose"); None if foreign."""
        head = self.prefix + "/"
        if not key.startswith(head):
            return None
        parts = key[len(head) :].split("/")
        if len(parts) == 3 and parts[0] in ("uav", "survivor", "observer"):
            return (parts[0], parts[1], parts[2])
        if len(parts) == 2 and parts[0] in ("event", "state", "dropped"):
            return (parts[0], parts[1], parts[0])
        if len(parts) == 3 and parts[0] == "@alive":
            return (parts[1], parts[2], "alive")
        return None

    def for_message(self, msg: Message) -> str:
        """The key a message is published on, from its type and sender."""
        match msg:
            case Pose() | Heartbeat() | Plan() | Partition() | Coverage() | Detection():
                return self.uav(msg.uav, type(msg).__name__.lower())
            case SurvivorState():
                return self.truth(msg.survivor)
            case Alert():
                return self.alert(msg.observer)
            case Event():
                return self.event(msg.agent)
            case Dropped():
                return self.dropped(msg.agent)
            case Start():
                return self.start
        raise TypeError(f"no key for {type(msg).__name__}")
