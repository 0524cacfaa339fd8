"""The derived Foxglove channels of a mission: their topics, messages and JSON Schemas.

The recorder writes them into the recording and `swarm view` serves them live,
beside every raw bus key, so a layout names fixed topics whatever the mission:

- `/scene`: `foxglove.SceneUpdate` (Foxglove's published JSON Schema, kept in
  `schemas/json/`; foxglove-sdk ships its schemas as protobuf only);
- `/survivors`: one row per survivor (missing, alerted or found), for a Table;
- `/mission`: coverage, finds and UAVs up, for a Plot;
- `/log`: the swarm's Events as `foxglove.Log`, for the Log panel;
- geographic missions only (a scenario with an origin), for the Map panel:
  `/map/area`, a `foxglove.GeoJSON` of the area, its no-fly zones and each UAV's
  partition cell; `/map/uav/<id>` and `/map/survivor/<id>`, `foxglove.LocationFix`.
"""

from __future__ import annotations

from importlib import resources
from typing import Annotated, Literal

import msgspec
from msgspec import Meta

from schemas.messages import Id

SCENE_TOPIC = "/scene"
SCENE_SCHEMA = "foxglove.SceneUpdate"
SURVIVORS_TOPIC = "/survivors"
SURVIVORS_SCHEMA = "sar.SurvivorTable"
MISSION_TOPIC = "/mission"
MISSION_SCHEMA = "sar.MissionStatus"
LOG_TOPIC = "/log"
LOG_SCHEMA = "foxglove.Log"

MAP_AREA_TOPIC = "/map/area"
MAP_PREFIX = "/map/"
GEOJSON_SCHEMA = "foxglove.GeoJSON"
LOCATION_SCHEMA = "foxglove.LocationFix"

DERIVED_TOPICS = (SCENE_TOPIC, SURVIVORS_TOPIC, MISSION_TOPIC, LOG_TOPIC)
"""The derived topics of every mission (a geographic one adds those under MAP_PREFIX)."""


def map_topic(kind: Literal["uav", "survivor"], ident: str) -> str:
    """The LocationFix topic of one UAV or survivor."""
    return f"{MAP_PREFIX}{kind}/{ident}"


# foxglove.LogLevel
INFO = 2
WARNING = 3
ERROR = 4

Status = Literal["missing", "alerted", "found"]


class Time(msgspec.Struct, frozen=True):
    """Foxglove's time: whole seconds and nanoseconds."""

    sec: Annotated[int, Meta(ge=0)]
    nsec: Annotated[int, Meta(ge=0, le=999_999_999)]


class Log(msgspec.Struct, frozen=True):
    """foxglove.Log: what the Log panel lists (level 1 debug .. 5 fatal)."""

    timestamp: Time
    level: Annotated[int, Meta(ge=0, le=5)]
    message: str
    name: str
    file: str = ""
    line: Annotated[int, Meta(ge=0)] = 0


class SurvivorRow(msgspec.Struct, frozen=True):
    """A survivor's fate so far: its earliest alert and earliest find."""

    id: Id
    status: Status
    observer: str
    t_alert: float | None
    found_by: str
    t_found: float | None


class SurvivorTable(msgspec.Struct, frozen=True):
    """Every survivor of the scenario, in its order, at sim time `t`."""

    t: float
    survivors: list[SurvivorRow]


class MissionStatus(msgspec.Struct, frozen=True):
    """The mission at sim time `t`: covered fraction of the area, finds, UAVs up."""

    t: float
    coverage: Annotated[float, Meta(ge=0.0, le=1.0)]
    found: Annotated[int, Meta(ge=0)]
    alerted: Annotated[int, Meta(ge=0)]
    survivors: Annotated[int, Meta(ge=0)]
    uavs_up: Annotated[int, Meta(ge=0)]
    uavs: Annotated[int, Meta(ge=0)]


class LocationFix(msgspec.Struct, frozen=True):
    """foxglove.LocationFix: a position on the earth, for the Map panel."""

    timestamp: Time
    frame_id: str
    latitude: float
    longitude: float
    altitude: float
    position_covariance: list[float]
    # 0 unknown, 1 approximated, 2 diagonal known, 3 known
    position_covariance_type: Annotated[int, Meta(ge=0, le=3)] = 0


class GeoJSON(msgspec.Struct, frozen=True):
    """foxglove.GeoJSON: a GeoJSON document as a string, for the Map panel."""

    geojson: str


DERIVED_TYPES: dict[str, type] = {
    LOCATION_SCHEMA: LocationFix,
    GEOJSON_SCHEMA: GeoJSON,
    LOG_SCHEMA: Log,
    SURVIVORS_SCHEMA: SurvivorTable,
    MISSION_SCHEMA: MissionStatus,
}
"""Schema name -> the Struct behind every derived channel but `/scene`."""


def scene_schema() -> bytes:
    """Foxglove's published JSON Schema for SceneUpdate (see schemas/json/*.VERSION)."""
    return (resources.files("schemas") / "json" / f"{SCENE_SCHEMA}.json").read_bytes()
