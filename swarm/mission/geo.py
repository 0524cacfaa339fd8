"""WGS84 and the local frame: the tangent-plane projection and polygon files.

A geographic scenario is converted once, at load, to the local east/north frame
(REP-103 ENU) whose tangent point is the scenario's origin; pymap3d does the
geodesy. Polygon files (GeoJSON, KML) are read from bytes, so the caller does the
I/O. Everything here raises ValueError with a message for a person; the scenario
loader adds the field or the file's path.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import pymap3d
import shapely
from numpy.typing import ArrayLike, NDArray
from shapely.validation import explain_validity

LatLon = tuple[float, float]
Ring = list[LatLon]

# A local tangent plane is good near its tangent point. Every point of a scenario lies
# within this distance of the origin: there, the plane's distance from the origin differs
# from the geodesic by at most 3.3 cm (pymap3d's vincenty, measured on 24 bearings at
# 51 N; 0.5 m at 50 km), far below a camera footprint or a GPS fix.
MAX_RANGE_M = 20_000.0

NO_FLY_ROLE = "no_fly"


@dataclass(frozen=True)
class LocalFrame:
    """The local frame: east/north metres from the tangent point (lat0, lon0), minus
    `offset` (the east/north of the frame's (0, 0))."""

    lat0: float
    lon0: float
    offset: tuple[float, float] = (0.0, 0.0)

    def to_local(self, lat: ArrayLike, lon: ArrayLike) -> tuple[NDArray[np.float64], ...]:
        """(x, y) in the frame of WGS84 points on the ellipsoid (height 0)."""
        e, n, _ = pymap3d.geodetic2enu(
            np.asarray(lat, float), np.asarray(lon, float), 0.0, self.lat0, self.lon0, 0.0
        )
        return np.asarray(e) - self.offset[0], np.asarray(n) - self.offset[1]

    def point(self, lat: float, lon: float) -> tuple[float, float]:
        x, y = self.to_local(lat, lon)
        return float(x), float(y)

    def to_wgs84(self, x: ArrayLike, y: ArrayLike) -> tuple[NDArray[np.float64], ...]:
        """(lat, lon) of frame points, on the ground: the plane point's height above the
        ellipsoid is found by fixed point (it converges in two steps within 20 km)."""
        e = np.asarray(x, float) + self.offset[0]
        n = np.asarray(y, float) + self.offset[1]
        up = np.zeros_like(e)
        for _ in range(3):
            lat, lon, _h = pymap3d.enu2geodetic(e, n, up, self.lat0, self.lon0, 0.0)
            _e, _n, up = pymap3d.geodetic2enu(lat, lon, 0.0, self.lat0, self.lon0, 0.0)
        lat, lon, _h = pymap3d.enu2geodetic(e, n, up, self.lat0, self.lon0, 0.0)
        return np.asarray(lat), np.asarray(lon)

    def range_m(self, lat: float, lon: float) -> float:
        """Distance on the tangent plane from the tangent point."""
        e, n, _ = pymap3d.geodetic2enu(lat, lon, 0.0, self.lat0, self.lon0, 0.0)
        return math.hypot(float(e), float(n))


def check_latlon(p: Sequence[float]) -> LatLon:
    """A [lat, lon] pair in range, or ValueError saying which is wrong."""
    if len(p) != 2:
        raise ValueError(f"{list(p)} is not a [lat, lon] pair")
    lat, lon = float(p[0]), float(p[1])
    if not (math.isfinite(lat) and math.isfinite(lon)):
        raise ValueError(f"[{lat:g}, {lon:g}] is not a finite position")
    if not -90.0 <= lat <= 90.0:
        swap = " (swapped? give [lat, lon])" if -90.0 <= lon <= 90.0 else ""
        raise ValueError(f"latitude {lat:g} is out of range [-90, 90]{swap}")
    if not -180.0 <= lon <= 180.0:
        raise ValueError(f"longitude {lon:g} is out of range [-180, 180]")
    return lat, lon


@dataclass(frozen=True)
class GeoPolygon:
    """A polygon read from a file, in [lat, lon]: an area polygon or a no-fly zone."""

    outer: Ring
    holes: list[Ring]
    role: Literal["area", "no_fly"]
    name: str = ""
    where: str = ""  # in its file


def read_polygons(data: bytes, kind: Literal["geojson", "kml"]) -> list[GeoPolygon]:
    """The polygons of a GeoJSON or KML document (ValueError if there are none)."""
    polys = _geojson(data) if kind == "geojson" else _kml(data)
    if not polys:
        raise ValueError("holds no Polygon or MultiPolygon")
    for g in polys:
        flat = shapely.Polygon([p[::-1] for p in g.outer], [[p[::-1] for p in h] for h in g.holes])
        if not flat.is_valid:
            raise ValueError(f"{g.where}: not a valid polygon: {explain_validity(flat)}")
    return polys


def kind_of(name: str) -> Literal["geojson", "kml"]:
    """The polygon format a file name says (ValueError for another)."""
    low = name.lower()
    if low.endswith((".geojson", ".json")):
        return "geojson"
    if low.endswith(".kml"):
        return "kml"
    raise ValueError("is neither GeoJSON (.geojson, .json) nor KML (.kml)")


def _lonlat_ring(coords: Any, where: str) -> Ring:
    """A GeoJSON ring ([lon, lat] positions) as [lat, lon], checked."""
    if not isinstance(coords, list) or len(coords) < 4:
        raise ValueError(f"{where}: a ring needs at least 4 positions (closed)")
    ring: Ring = []
    for k, pos in enumerate(coords):
        if not isinstance(pos, list) or len(pos) < 2:
            raise ValueError(f"{where}[{k}]: not a [lon, lat] position")
        try:
            ring.append(check_latlon((pos[1], pos[0])))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}[{k}]: {exc} (GeoJSON gives [lon, lat])") from None
    return ring


def _geojson(data: bytes) -> list[GeoPolygon]:
    try:
        doc = json.loads(data)
    except (ValueError, UnicodeDecodeError) as exc:
        raise ValueError(f"not a JSON document ({exc})") from None
    if not isinstance(doc, dict):
        raise ValueError("not a GeoJSON object")
    if doc.get("type") == "FeatureCollection":
        feats = doc.get("features")
        if not isinstance(feats, list):
            raise ValueError("a FeatureCollection needs a features list")
    elif doc.get("type") == "Feature":
        feats = [doc]
    else:
        feats = [{"type": "Feature", "geometry": doc, "properties": {}}]
    out: list[GeoPolygon] = []
    for f, feat in enumerate(feats):
        geom = feat.get("geometry") if isinstance(feat, dict) else None
        if not isinstance(geom, dict):
            continue
        props = feat.get("properties") or {}
        role: Literal["area", "no_fly"] = "no_fly" if props.get("role") == NO_FLY_ROLE else "area"
        name = str(props.get("name", ""))
        kind, coords = geom.get("type"), geom.get("coordinates")
        polys = [coords] if kind == "Polygon" else coords if kind == "MultiPolygon" else []
        if not isinstance(polys, list):
            raise ValueError(f"features[{f}]: coordinates must be a list")
        for p, rings in enumerate(polys):
            where = f"features[{f}]" + (f".coordinates[{p}]" if kind == "MultiPolygon" else "")
            if not isinstance(rings, list) or not rings:
                raise ValueError(f"{where}: a polygon needs an outer ring")
            outer = _lonlat_ring(rings[0], f"{where}.coordinates[0]")
            holes = [
                _lonlat_ring(r, f"{where}.coordinates[{h}]") for h, r in enumerate(rings[1:], 1)
            ]
            out.append(GeoPolygon(outer, holes, role, name, where))
    return out


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _kml_ring(el: ET.Element | None, where: str) -> Ring:
    coords = (
        None if el is None else next((c for c in el.iter() if _local(c.tag) == "coordinates"), None)
    )
    if coords is None or not (coords.text or "").strip():
        raise ValueError(f"{where}: a ring without coordinates")
    ring: Ring = []
    for k, tup in enumerate((coords.text or "").split()):
        try:
            lon, lat = (float(v) for v in tup.split(",")[:2])
            ring.append(check_latlon((lat, lon)))
        except ValueError as exc:
            raise ValueError(f"{where}, position {k}: {exc} (KML gives lon,lat)") from None
    if len(ring) < 4:
        raise ValueError(f"{where}: a ring needs at least 4 positions (closed)")
    return ring


def _kml(data: bytes) -> list[GeoPolygon]:
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise ValueError(f"not a KML document ({exc})") from None
    out: list[GeoPolygon] = []
    for m, mark in enumerate(e for e in root.iter() if _local(e.tag) == "Placemark"):
        name = next((e.text or "" for e in mark if _local(e.tag) == "name"), "")
        data_role = [
            (d.findtext("{*}value") or "").strip()
            for d in mark.iter()
            if _local(d.tag) == "Data" and d.get("name") == "role"
        ]
        role: Literal["area", "no_fly"] = "no_fly" if NO_FLY_ROLE in data_role else "area"
        for p, poly in enumerate(e for e in mark.iter() if _local(e.tag) == "Polygon"):
            where = f"Placemark {m}" + (f" {name!r}" if name else "") + f", Polygon {p}"
            outer_el = next((e for e in poly if _local(e.tag) == "outerBoundaryIs"), None)
            outer = _kml_ring(outer_el, f"{where} outer ring")
            holes = [
                _kml_ring(e, f"{where} inner ring {h}")
                for h, e in enumerate(e for e in poly if _local(e.tag) == "innerBoundaryIs")
            ]
            out.append(GeoPolygon(outer, holes, role, name, where))
    return out
