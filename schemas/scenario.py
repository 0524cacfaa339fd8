"""The scenario file: a mission's environment, agents, strategy and faults.

Types and ranges are checked by msgspec while decoding; checks that relate
fields to each other (positions inside the area, unique ids, home spacing) live
in `swarm.mission.scenario`, which turns every failure into one line naming the field.

Ranges: lengths, speeds, durations and rates are > 0 wherever 0 would make the
mission meaningless (area, cell, UAV speed, altitude, footprint, endurance,
time scale, timeout, membership timeout, link lease, stale window); >= 0 where 0 means something (a
survivor's speed 0: it stays put; observer radius 0: scheduled alerts only;
noise 0: exact reports; a survivor's turn std 0: a straight line; respawn delay 0:
at once; times t = 0: at the start). The camera FOV lies strictly inside (0, 180)
degrees, bearings in [0, 360), angular noise and a survivor's turn (standard
deviations) in [0, 180]. The seed is a non-negative
64-bit integer (what numpy's generators accept, TOML's integer range).
"""

from __future__ import annotations

from typing import Annotated, Literal

import msgspec
from msgspec import Meta

from schemas.messages import Id

Positive = Annotated[float, Meta(gt=0.0)]
NonNeg = Annotated[float, Meta(ge=0.0)]
Point = tuple[float, float]
Bearing = Annotated[float, Meta(ge=0.0, lt=360.0, description="compass bearing, deg")]
Fov = Annotated[float, Meta(gt=0.0, lt=180.0, description="full camera FOV, deg")]
AngleNoise = Annotated[float, Meta(ge=0.0, le=180.0, description="bearing noise std, deg")]
Seed = Annotated[int, Meta(ge=0, le=2**63 - 1)]


class _Spec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Base of every scenario table: unknown keys (typos) are errors."""


Ring = Annotated[list[Point], Meta(min_length=3, description="polygon ring, m or [lat, lon]")]
Latitude = Annotated[float, Meta(ge=-90.0, le=90.0, description="WGS84 latitude, deg")]
Longitude = Annotated[float, Meta(ge=-180.0, le=180.0, description="WGS84 longitude, deg")]


class Region(_Spec, frozen=True):
    """One polygon of the search area: its outer ring and its holes (a lake, a block
    already cleared), which are not searched."""

    outer: Ring
    holes: list[Ring] = []


class NoFlyZone(_Spec, frozen=True):
    """A polygon no flight enters (power lines, a helipad, a TFR)."""

    outer: Ring
    name: str = ""


class GeoFrame(_Spec, frozen=True):
    """Where the local frame sits on the earth: `origin` [lat, lon] is the tangent point
    of the east/north plane (REP-103 ENU), and `offset` the east/north metres of the
    local (0, 0) from it (the area's south-west corner)."""

    origin: tuple[Latitude, Longitude]
    offset: Point = (0.0, 0.0)


class Environment(_Spec, frozen=True):
    """The search rectangle [0, width] x [0, height] and its grid cell size.

    With `area`, the searchable area is those polygons (minus their holes) inside the
    rectangle; without, the whole rectangle. No flight enters a `no_fly` zone. `frame`
    ties the local metres to WGS84 (a geographic scenario's, set at load).
    """

    width: Positive
    height: Positive
    cell: Positive | None = None
    area: list[Region] = []
    no_fly: list[NoFlyZone] = []
    frame: GeoFrame | None = None


class GeoNoFly(_Spec, frozen=True):
    """A no-fly zone of a geographic scenario: a ring of [lat, lon], or a GeoJSON/KML file
    (its polygons, each a zone)."""

    outer: list[Point] = []
    file: str | None = None
    name: str = ""


class GeoEnvironment(_Spec, frozen=True):
    """The `[environment]` of a geographic scenario (one that gives `origin`).

    Every position in the file (homes, survivor starts, observers) is then [lat, lon].
    The area is `area_file` (GeoJSON or KML beside the scenario: Polygon and
    MultiPolygon, with holes; features whose `role` property is "no_fly" are no-fly
    zones), or `area` (rings of [lat, lon]), or else `width` x `height` m north-east of
    the origin. Converted once, at load, to an `Environment` in local metres.
    """

    origin: tuple[Latitude, Longitude]
    area_file: str | None = None
    area: list[Region] = []
    no_fly: list[GeoNoFly] = []
    width: Positive | None = None
    height: Positive | None = None
    cell: Positive | None = None


class UavSpec(_Spec, frozen=True):
    """One UAV: home (its Voronoi generator), flight and camera parameters.

    Homes must be at least `swarm.mission.scenario.MIN_HOME_SEPARATION` (0.5 m) apart.
    """

    id: Id
    home: Point
    speed: Positive
    altitude: Positive = 2.0
    fov_deg: Fov = 45.0
    footprint_m: Positive | None = None
    endurance: Positive = 1800.0
    # Flight time kept back for the way home, as a fraction of the endurance.
    reserve: Annotated[float, Meta(ge=0.0, lt=1.0)] = 0.1
    after_find: Literal["resume", "return"] = "resume"
    respawn: bool = False
    respawn_delay: NonNeg = 1.0


class SurvivorSpec(_Spec, frozen=True):
    """One survivor: start point, compass bearing and speed; stops at the boundary.

    With `turn_deg` > 0 it walks straight legs of `turn_every` s and turns between them,
    its bearing changing by a normal draw of std `turn_deg` at each turn (a heading
    random walk, seeded by the scenario's seed and the survivor's id: see
    `swarm.world.survivor.track`). 0, the default, is a straight line.
    """

    id: Id
    start: Point
    bearing_deg: Bearing
    speed: NonNeg
    turn_deg: AngleNoise = 0.0
    turn_every: Positive = 10.0


class ScheduledAlert(_Spec, frozen=True):
    """An alert the observer sends at sim time `t` about `survivor`'s true state."""

    survivor: Id
    t: NonNeg
    bearing_deg: Bearing | None = None


class ObserverSpec(_Spec, frozen=True):
    """A ground observer: sees survivors within `radius` (0: scheduled alerts only)."""

    id: Id
    position: Point
    radius: NonNeg = 0.0
    alerts: list[ScheduledAlert] = []
    noise_m: NonNeg = 0.0
    noise_deg: AngleNoise = 0.0


class Fault(_Spec, frozen=True):
    """An injected fault: kill at `t`, or freeze/cut/split at `t` for `duration` wall s.

    A freeze or cut needs `duration` > 0; a kill takes none (0, the default). A kill,
    freeze or cut names its `agent`; a split names none but cuts the links between the
    `sides`, lists of site ids (default: every site on a side of its own).
    """

    kind: Literal["kill", "freeze", "cut", "split"]
    t: NonNeg
    agent: Id | None = None
    duration: NonNeg = 0.0
    sides: list[list[Id]] = []


class Site(_Spec, frozen=True):
    """A host of the mission: its own network namespace and router, and the agents it runs.

    Agents no site names go to the sites in turn; the recorder runs at the first site.
    """

    id: Id
    agents: list[Id] = []


class MonteCarlo(_Spec, frozen=True):
    """What a Monte-Carlo trial randomises: survivor start, bearing, observer positions.

    The noise of every drawn observer is `observer_noise_m` and `observer_noise_deg`.
    `homes` says where the UAVs take off (see the field).
    `survivor_turn_deg` and `survivor_turn_every`, when given, replace every drawn
    survivor's `turn_deg` and `turn_every`; unset, each keeps its own.
    """

    observers: Annotated[int, Meta(ge=0)] = 30
    observer_radius: NonNeg = 30.0
    survivor_speeds: Annotated[list[NonNeg], Meta(min_length=1)] = msgspec.field(
        default_factory=lambda: [0.6, 2.0]
    )
    observer_noise_m: NonNeg = 0.0
    observer_noise_deg: AngleNoise = 0.0
    survivor_turn_deg: AngleNoise | None = None
    survivor_turn_every: Positive | None = None
    # Where each trial's UAVs take off: "file" keeps every UAV's home; "uniform" draws each
    # home uniformly in the area's bounding box, per trial.
    homes: Literal["file", "uniform"] = "file"


class DetectionModel(_Spec, frozen=True):
    """A camera that can miss: each pass of a UAV's footprint over a survivor (from the
    moment it comes within the detection radius until it leaves) detects it with
    probability `pd`, drawn once per pass. Or give `sweep_width` W (m) instead: then a
    pass detects with 1 - exp(-W/S), S being the track spacing (the grid cell), so one
    sweep of parallel tracks has search theory's POD = 1 - exp(-W/S). Neither: pd = 1.
    """

    pd: Annotated[float, Meta(gt=0.0, le=1.0)] | None = None
    sweep_width: Positive | None = None


# The search strategies (each one is a `swarm.uav.search.Search`, registered by name).
Strategy = Literal["wbe", "lawnmower", "pmap"]


class Scenario(_Spec, frozen=True):
    """A whole mission. `mission` defaults to the file's stem."""

    environment: Environment
    uavs: Annotated[list[UavSpec], Meta(min_length=1)]
    survivors: list[SurvivorSpec] = []
    observers: list[ObserverSpec] = []
    faults: list[Fault] = []
    # Hosts the mission runs on, one router each (`swarm launch --sites K` makes K).
    sites: list[Site] = []
    # `tc netem` settings of the links between sites ("delay 50ms 10ms loss 5%").
    link: str = ""
    mission: Id | None = None
    strategy: Strategy = "wbe"
    time_scale: Positive = 1.0
    timeout: Positive = 600.0
    # End as soon as the outcome is settled (all found, or every UAV idle); false: always
    # run to `timeout`, so that a fault test's mission cannot end before its heal.
    stop_early: bool = True
    # Wall seconds a UAV may go unheard before its peers count it lost (default 1).
    membership_timeout_s: Positive | None = None
    # Zenoh link lease, wall seconds (default: the membership timeout).
    link_lease_s: Positive | None = None
    # Receivers refuse messages older than this many wall seconds at the mission's time
    # scale (default: 3 membership timeouts, at least 5 s).
    stale_window_s: Positive | None = None
    # The old name of membership_timeout_s, still read as it.
    heartbeat_timeout: Positive | None = None
    seed: Seed = 0
    montecarlo: MonteCarlo | None = None
    # The camera's chance to see a survivor on a pass (default: it never misses).
    detection: DetectionModel | None = None
    description: str = ""
