"""Every message on the bus, as tagged, frozen msgspec Structs in one union.

Positions are ENU metres, angles radians counter-clockwise from +x, and `t` is
the sender's simulated time in seconds. New fields must get defaults so that
old recordings still decode.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import msgspec
from msgspec import Meta

Id = Annotated[str, Meta(pattern=r"^[A-Za-z0-9_-]{1,32}$", description="agent id")]
SimTime = Annotated[float, Meta(ge=0.0, description="sender's simulated time, s")]
Metres = Annotated[float, Meta(description="ENU metres")]
Point = tuple[Metres, Metres]
NonNeg = Annotated[float, Meta(ge=0.0)]
Angle = Annotated[float, Meta(ge=-2 * math.pi, le=2 * math.pi, description="radians, CCW from +x")]

Mode = Literal["lawnmower", "wbe", "pmap", "return", "resume", "done"]
EventKind = Literal[
    "mode",
    "wbe_start",
    "wbe_exhausted",
    "wbe_widen",
    "pmap_start",
    "pmap_widen",
    "detection",
    "target_found_by_peer",
    "repartition",
    "membership",
    "rejoin",
    "fault",
    "respawn",
    "hover",
]
"""Every kind of timeline Event; drop counts travel as `Dropped`, not as an Event."""


class _Msg(msgspec.Struct, frozen=True, tag_field="type", forbid_unknown_fields=False):
    """Base of every message: a `type` tag and nothing else."""


class Pose(_Msg, tag="pose", frozen=True):
    """A UAV's position, 10 Hz wall."""

    uav: Id
    t: SimTime
    x: Metres
    y: Metres
    z: Metres
    yaw: Angle
    mode: Mode


class Heartbeat(_Msg, tag="heartbeat", frozen=True):
    """A UAV is alive: its mode, battery, home and the partition version it uses."""

    uav: Id
    t: SimTime
    mode: Mode
    battery: Annotated[float, Meta(ge=0.0, le=1.0)]
    home: Point
    partition_version: str
    seq: Annotated[int, Meta(ge=0)] = 0
    distance: NonNeg = 0.0


class Plan(_Msg, tag="plan", frozen=True):
    """A UAV's current flight plan: from `start` at `t_start`, through `waypoints`."""

    uav: Id
    t: SimTime
    mode: Mode
    start: Point
    t_start: SimTime
    speed: Annotated[float, Meta(gt=0.0)]
    waypoints: list[Point]
    target: Id | None = None
    lkp: Point | None = None
    heading: Angle | None = None


class Partition(_Msg, tag="partition", frozen=True):
    """The partition a UAV computed from the alive set, and its own polygon."""

    uav: Id
    t: SimTime
    members: list[Id]
    version: str
    polygon: list[Point]
    cells: Annotated[int, Meta(ge=0)] = 0


class Coverage(_Msg, tag="coverage", frozen=True):
    """Newly covered grid cells, as column runs `[i, j_first, j_last]`."""

    uav: Id
    t: SimTime
    runs: list[
        tuple[Annotated[int, Meta(ge=0)], Annotated[int, Meta(ge=0)], Annotated[int, Meta(ge=0)]]
    ]


class Detection(_Msg, tag="detection", frozen=True):
    """A UAV saw a survivor at `t_seen` (closest approach inside its footprint)."""

    uav: Id
    t: SimTime
    survivor: Id
    position: Point
    t_seen: SimTime
    distance: NonNeg


class SurvivorState(_Msg, tag="survivor_state", frozen=True):
    """A survivor's ground truth: position and velocity at `t`."""

    survivor: Id
    t: SimTime
    position: Point
    velocity: tuple[float, float]


class Alert(_Msg, tag="alert", frozen=True):
    """An observer's report: last known position, heading and speed at `t_seen`."""

    observer: Id
    t: SimTime
    survivor: Id
    lkp: Point
    heading: Angle
    speed: NonNeg
    t_seen: SimTime


class Event(_Msg, tag="event", frozen=True):
    """Something worth a line in the timeline: mode changes, finds, errors, faults."""

    agent: Id
    t: SimTime
    kind: EventKind
    detail: str = ""


FaultAction = Literal["kill", "died", "freeze", "cut", "resume", "split", "heal"]
"""What the launcher did: killed, froze or cut an agent, found one dead that will
respawn (`died`), ended a freeze or cut (`resume`), split the sites or healed them."""


class FaultEvent(_Msg, tag="fault", frozen=True):
    """A fault the launcher injects or ends, announced just before it acts: peers react
    within milliseconds, and what they say must not come before its cause."""

    t: SimTime
    action: FaultAction
    # Kill, died, freeze, cut and resume: whom it is aimed at.
    agent: Id | None = None
    # Freeze, cut and split: how long it lasts, in wall seconds.
    duration: NonNeg = 0.0
    # Resume: the fault it ends (a freeze and a cut of one agent may both be on).
    ends: Literal["freeze", "cut"] | None = None
    # Split: the site ids on each side, and the UAVs at those sites.
    sides: list[list[Id]] = []
    uavs: list[list[Id]] = []


class MembershipChange(_Msg, tag="membership", frozen=True):
    """A UAV's view of who is up changed: whom it lost, who came back, and the members
    it now partitions among."""

    uav: Id
    t: SimTime
    lost: list[Id] = []
    back: list[Id] = []
    members: list[Id] = []


class Dropped(_Msg, tag="dropped", frozen=True):
    """An agent's cumulative count of payloads its receivers refused, per reason."""

    agent: Id
    t: SimTime
    counts: dict[Annotated[str, Meta(pattern=r"^[a-z_]{1,40}$")], Annotated[int, Meta(ge=0)]]

    @property
    def total(self) -> int:
        return sum(self.counts.values())


class Start(_Msg, tag="start", frozen=True):
    """The launcher's hand-over of the mission clock: t = (wall - epoch) * time_scale."""

    t: SimTime
    epoch: Annotated[float, Meta(gt=0.0, description="UNIX wall time of sim t = 0")]
    time_scale: Annotated[float, Meta(gt=0.0)]
    # When the mission ends: agents that outlive the launcher carry on until then.
    t_end: SimTime | None = None


class Liveliness(_Msg, tag="liveliness", frozen=True):
    """A liveliness token appeared or vanished, as the recorder saw it (wall time `t`)."""

    t: Annotated[float, Meta(ge=0.0, description="receive wall time, UNIX s")]
    key: str
    alive: bool


class Leave(_Msg, tag="leave", frozen=True):
    """A UAV leaves the search on purpose (its battery is low) and flies home: the team
    re-partitions without it at once, with no timeout to wait out."""

    uav: Id
    t: SimTime
    battery: Annotated[float, Meta(ge=0.0, le=1.0)]
    reason: Literal["endurance"] = "endurance"


class MissionState(_Msg, tag="mission_state", frozen=True):
    """What a UAV knows of the mission, served to a (re)starting UAV through a queryable."""

    uav: Id
    t: SimTime
    alerts: list[Alert] = []
    detections: list[Detection] = []
    survivors: list[SurvivorState] = []
    covered: list[
        tuple[Annotated[int, Meta(ge=0)], Annotated[int, Meta(ge=0)], Annotated[int, Meta(ge=0)]]
    ] = []
    left: list[Leave] = []


Message = (
    Start
    | MissionState
    | Liveliness
    | Pose
    | Heartbeat
    | Plan
    | Partition
    | Coverage
    | Detection
    | SurvivorState
    | Alert
    | Event
    | FaultEvent
    | MembershipChange
    | Dropped
    | Leave
)
MESSAGE_TYPES: tuple[type[_Msg], ...] = (
    Start,
    MissionState,
    Liveliness,
    Pose,
    Heartbeat,
    Plan,
    Partition,
    Coverage,
    Detection,
    SurvivorState,
    Alert,
    Event,
    FaultEvent,
    MembershipChange,
    Dropped,
    Leave,
)
