"""A geographic mission on a map: local geometry as GeoJSON in WGS84, and the Map panel's
channels (`schemas/foxglove.py`: `/map/area`, `/map/uav/<id>`, `/map/survivor/<id>`).

Pure, like `swarm.view.derived`, which feeds `MapLayer` and writes or serves its output;
`swarm.tools.export` builds its files from the same geometry.
"""

from __future__ import annotations

import json
from typing import Any

import msgspec
import numpy as np
import shapely
from numpy.typing import ArrayLike

from schemas.foxglove import (
    GEOJSON_SCHEMA,
    LOCATION_SCHEMA,
    MAP_AREA_TOPIC,
    GeoJSON,
    LocationFix,
    Time,
    map_topic,
)
from schemas.messages import Message, Partition, Pose, SurvivorState
from schemas.scenario import Scenario
from swarm.mission.geo import LocalFrame
from swarm.space.grid import free_space

# Sim-stamp seconds between two LocationFix of one agent: a map needs no 10 Hz.
FIX_PERIOD_S = 1.0

_encoder = msgspec.json.Encoder()


def frame_of(scenario: Scenario) -> LocalFrame | None:
    """The scenario's way back to WGS84 (None: a metric scenario)."""
    fr = scenario.environment.frame
    return None if fr is None else LocalFrame(fr.origin[0], fr.origin[1], fr.offset)


def lonlat(frame: LocalFrame, xy: ArrayLike) -> list[list[float]]:
    """Local points as GeoJSON positions, [lon, lat] to 1e-8 degree (about a millimetre)."""
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    lat, lon = frame.to_wgs84(pts[:, 0], pts[:, 1])
    return [[round(float(a), 8), round(float(b), 8)] for a, b in zip(lon, lat, strict=True)]


def _closed(ring: list[list[float]]) -> list[list[float]]:
    return ring if ring[0] == ring[-1] else [*ring, ring[0]]


def geometry(frame: LocalFrame, geom: shapely.Geometry) -> dict[str, Any]:
    """A shapely geometry in local metres as a GeoJSON geometry in WGS84 (RFC 7946: outer
    rings anticlockwise). ValueError for a kind GeoJSON export does not use."""
    if isinstance(geom, shapely.Point):
        return {"type": "Point", "coordinates": lonlat(frame, [geom.x, geom.y])[0]}
    if isinstance(geom, shapely.LineString):
        return {"type": "LineString", "coordinates": lonlat(frame, list(geom.coords))}
    if isinstance(geom, shapely.Polygon):
        geom = shapely.geometry.polygon.orient(geom)
        rings = [geom.exterior, *geom.interiors]
        coords = [_closed(lonlat(frame, list(r.coords))) for r in rings]
        return {"type": "Polygon", "coordinates": coords}
    if isinstance(geom, shapely.MultiPolygon):
        return {
            "type": "MultiPolygon",
            "coordinates": [geometry(frame, p)["coordinates"] for p in geom.geoms],
        }
    raise ValueError(f"cannot export a {geom.geom_type}")


def feature(frame: LocalFrame, geom: shapely.Geometry, **props: Any) -> dict[str, Any]:
    return {"type": "Feature", "geometry": geometry(frame, geom), "properties": props}


def free_of(scenario: Scenario) -> shapely.Geometry | None:
    """The searchable part of the scenario's rectangle (None: all of it)."""
    wkb = free_space(scenario)
    return None if wkb is None else shapely.from_wkb(wkb)


def cell_shape(polygon: list[tuple[float, float]], free: shapely.Geometry | None) -> Any:
    """A UAV's published partition cell as the part of the area it searches: its polygon
    within the free space, as a Polygon or MultiPolygon (None: nothing left)."""
    cell = shapely.Polygon(polygon)
    if free is not None:
        parts = [g for g in shapely.get_parts(cell.intersection(free)) if g.geom_type == "Polygon"]
        cell = parts[0] if len(parts) == 1 else shapely.MultiPolygon(parts)
    return None if cell.is_empty else cell


def area_features(frame: LocalFrame, scenario: Scenario) -> list[dict[str, Any]]:
    """The area (its polygons with their holes, or the rectangle) and the no-fly zones."""
    env = scenario.environment
    out: list[dict[str, Any]] = []
    if env.area:
        for k, r in enumerate(env.area):
            out.append(feature(frame, shapely.Polygon(r.outer, r.holes), kind="area", index=k))
    else:
        out.append(feature(frame, shapely.box(0, 0, env.width, env.height), kind="area", index=0))
    for k, z in enumerate(env.no_fly):
        out.append(feature(frame, shapely.Polygon(z.outer), kind="no_fly", index=k, name=z.name))
    return out


class MapLayer:
    """The Map panel's channels of one geographic mission, kept up to date."""

    def __init__(self, scenario: Scenario, frame: LocalFrame) -> None:
        self.frame = frame
        self.base = area_features(frame, scenario)
        self.free = free_of(scenario)
        self.cells: dict[str, Partition] = {}
        self.dirty = True
        self._last: dict[str, float] = {}

    def take(self, msg: Message, stamp_ns: int) -> list[tuple[str, str, bytes]]:
        """A LocationFix for a pose or truth (at most one per agent every FIX_PERIOD_S)."""
        match msg:
            case Pose():
                return self._fix("uav", msg.uav, msg.x, msg.y, msg.z, msg.t, stamp_ns)
            case SurvivorState():
                x, y = msg.position
                return self._fix("survivor", msg.survivor, x, y, 0.0, msg.t, stamp_ns)
            case Partition():
                old = self.cells.get(msg.uav)
                if old is None or (old.version, old.t) != (msg.version, msg.t):
                    self.cells[msg.uav] = msg
                    self.dirty = True
        return []

    def _fix(
        self, kind: str, ident: str, x: float, y: float, z: float, t: float, stamp_ns: int
    ) -> list[tuple[str, str, bytes]]:
        key = f"{kind}/{ident}"
        if t < self._last.get(key, -FIX_PERIOD_S) + FIX_PERIOD_S:
            return []
        self._last[key] = t
        lat, lon = self.frame.to_wgs84(x, y)
        sec, nsec = divmod(max(int(stamp_ns), 0), 1_000_000_000)
        fix = LocationFix(
            timestamp=Time(sec, nsec),
            frame_id=ident,
            latitude=float(lat),
            longitude=float(lon),
            altitude=z,
            position_covariance=[0.0] * 9,
        )
        topic = map_topic("uav" if kind == "uav" else "survivor", ident)
        return [(topic, LOCATION_SCHEMA, _encoder.encode(fix))]

    def area(self) -> tuple[str, str, bytes]:
        """The area, the no-fly zones and each UAV's latest partition cell, as one GeoJSON."""
        self.dirty = False
        feats = list(self.base)
        for uav in sorted(self.cells):
            p = self.cells[uav]
            cell = cell_shape(p.polygon, self.free) if len(p.polygon) >= 3 else None
            if cell is not None:
                feats.append(
                    feature(self.frame, cell, kind="partition", uav=uav, version=p.version)
                )
        doc = json.dumps({"type": "FeatureCollection", "features": feats})
        return (MAP_AREA_TOPIC, GEOJSON_SCHEMA, _encoder.encode(GeoJSON(doc)))
