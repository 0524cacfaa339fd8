"""`swarm export`: a recording in WGS84, for the tools search teams use.

- GeoJSON (RFC 7946, [lon, lat]): the area and its holes, the no-fly zones, every
  partition cell each UAV published (with its version and time), each UAV's flown
  track, the cells it covered, the alerts (LKP and heading) and the finds.
- KML (Google Earth): the same features, one Placemark each.
- Per UAV, its last plan with waypoints as a QGroundControl `.plan` (simple waypoint
  items, the no-fly zones as exclusion fences) and as a `QGC WPL 110` waypoint file.

Positions go back to WGS84 through the scenario's frame (`swarm.mission.geo`), or
through an origin given for a metric scenario, which then sits with its (0, 0) there.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from typing import TYPE_CHECKING, Any

import shapely
from numpy.typing import ArrayLike

from mcapio.recording import Recording
from schemas.messages import Coverage, Partition, Plan
from schemas.scenario import Scenario
from swarm.mission.geo import LatLon, LocalFrame
from swarm.space.compass import bearing_from_heading
from swarm.space.coverage import from_runs
from swarm.space.grid import grid_of
from swarm.tools.report import distinct_alerts, finds, uav_tracks
from swarm.view import geo_map
from swarm.view.geo_map import area_features, feature, lonlat

if TYPE_CHECKING:
    from matplotlib.figure import Figure

# MAVLink: MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL (home), MAV_FRAME_GLOBAL_RELATIVE_ALT.
NAV_WAYPOINT = 16
FRAME_GLOBAL = 0
FRAME_RELATIVE_ALT = 3
# QGroundControl's plan file: MAV_AUTOPILOT_GENERIC, MAV_TYPE_QUADROTOR.
FIRMWARE_GENERIC = 0
VEHICLE_QUADROTOR = 2


class ExportError(ValueError):
    """A recording that cannot be exported as asked."""


def frame_of(scenario: Scenario | None, origin: LatLon | None = None) -> LocalFrame:
    """The recording's way back to WGS84: its scenario's frame, else `origin` as (0, 0)."""
    frame = None if scenario is None else geo_map.frame_of(scenario)
    if frame is not None:
        if origin is not None:
            raise ExportError("--origin: the scenario is geographic already (it has its origin)")
        return frame
    if origin is None:
        raise ExportError("the scenario has no origin: give --origin LAT,LON for its (0, 0)")
    return LocalFrame(*origin)


def geojson(rec: Recording, frame: LocalFrame) -> dict[str, Any]:
    """The recording as one GeoJSON FeatureCollection; `kind` tells the features apart."""
    sc = rec.scenario()
    if sc is None:
        raise ExportError("the recording holds no scenario")
    feats = area_features(frame, sc)
    free = geo_map.free_of(sc)
    seen: set[tuple[str, str]] = set()
    for rp in rec.messages(Partition):
        p = rp.message
        assert isinstance(p, Partition)
        if (p.uav, p.version) in seen or len(p.polygon) < 3:
            continue
        seen.add((p.uav, p.version))
        cell = geo_map.cell_shape(p.polygon, free)
        if cell is None:
            continue
        feats.append(
            feature(
                frame,
                cell,
                kind="partition",
                uav=p.uav,
                version=p.version,
                t=p.t,
            )
        )
    for uav, track in uav_tracks(rec).items():
        if len(track) >= 2:
            line = shapely.LineString(track[:, 1:3])
            feats.append(
                feature(frame, line, kind="track", uav=uav, t0=track[0, 0], t1=track[-1, 0])
            )
    grid = grid_of(sc)
    cells: dict[str, set[tuple[int, int]]] = {}
    for rc in rec.messages(Coverage):
        c = rc.message
        assert isinstance(c, Coverage)
        cells.setdefault(c.uav, set()).update(from_runs(c.runs))
    for uav in sorted(u for u in cells if cells[u]):
        squares = [shapely.box(*grid.bounds(c)) for c in sorted(cells[uav])]
        union = shapely.union_all(squares)
        feats.append(feature(frame, union, kind="coverage", uav=uav, cells=len(cells[uav])))
    for a in distinct_alerts(rec):
        bearing = bearing_from_heading(a.heading)
        feats.append(
            feature(
                frame,
                shapely.Point(a.lkp),
                kind="alert",
                survivor=a.survivor,
                observer=a.observer,
                t=a.t,
                t_seen=a.t_seen,
                bearing_deg=round(bearing, 3),
                speed=a.speed,
            )
        )
    for d in finds(rec):
        feats.append(
            feature(
                frame,
                shapely.Point(d.position),
                kind="find",
                survivor=d.survivor,
                uav=d.uav,
                t=d.t_seen,
            )
        )
    return {"type": "FeatureCollection", "features": feats}


_KML_NS = "http://www.opengis.net/kml/2.2"


def _kml_coords(ring: list[list[float]]) -> str:
    return " ".join(f"{lon:.8f},{lat:.8f},0" for lon, lat in ring)


def _kml_polygon(parent: ET.Element, rings: list[list[list[float]]]) -> None:
    poly = ET.SubElement(parent, "Polygon")
    for k, ring in enumerate(rings):
        side = ET.SubElement(poly, "outerBoundaryIs" if k == 0 else "innerBoundaryIs")
        lr = ET.SubElement(side, "LinearRing")
        ET.SubElement(lr, "coordinates").text = _kml_coords(ring)


def kml(doc: dict[str, Any], name: str) -> str:
    """A GeoJSON FeatureCollection (from `geojson`) as a KML document."""
    root = ET.Element("kml", xmlns=_KML_NS)
    document = ET.SubElement(root, "Document")
    ET.SubElement(document, "name").text = name
    for feat in doc["features"]:
        props, geom = feat["properties"], feat["geometry"]
        mark = ET.SubElement(document, "Placemark")
        label = " ".join(str(props[k]) for k in ("kind", "uav", "survivor", "name") if props.get(k))
        ET.SubElement(mark, "name").text = label
        data = ET.SubElement(mark, "ExtendedData")
        for key, value in props.items():
            d = ET.SubElement(data, "Data", name=key)
            ET.SubElement(d, "value").text = str(value)
        kind, coords = geom["type"], geom["coordinates"]
        if kind == "Point":
            ET.SubElement(ET.SubElement(mark, "Point"), "coordinates").text = _kml_coords([coords])
        elif kind == "LineString":
            ET.SubElement(ET.SubElement(mark, "LineString"), "coordinates").text = _kml_coords(
                coords
            )
        elif kind == "Polygon":
            _kml_polygon(mark, coords)
        else:
            multi = ET.SubElement(mark, "MultiGeometry")
            for rings in coords:
                _kml_polygon(multi, rings)
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def last_plans(rec: Recording) -> dict[str, Plan]:
    """Each UAV's last plan in the recording that goes somewhere (by its sim time): a UAV
    whose mission is over says "done" with no waypoints, and its last flight is wanted."""
    out: dict[str, Plan] = {}
    for r in rec.messages(Plan):
        p = r.message
        assert isinstance(p, Plan)
        if p.waypoints and (p.uav not in out or p.t >= out[p.uav].t):
            out[p.uav] = p
    return out


def _latlon(frame: LocalFrame, xy: ArrayLike) -> list[tuple[float, float]]:
    return [(lat, lon) for lon, lat in lonlat(frame, xy)]


def _route(frame: LocalFrame, plan: Plan) -> list[tuple[float, float]]:
    """The plan's points in [lat, lon]: where it starts, then its waypoints."""
    return _latlon(frame, [plan.start, *plan.waypoints])


def qgc_plan(
    frame: LocalFrame, plan: Plan, altitude: float, home: tuple[float, float], scenario: Scenario
) -> dict[str, Any]:
    """`plan` as a QGroundControl plan file: simple waypoint items at `altitude` m above
    home, the no-fly zones as exclusion polygons of its geofence."""
    (hlat, hlon), *_ = _latlon(frame, [home])
    items = [
        {
            "type": "SimpleItem",
            "autoContinue": True,
            "command": NAV_WAYPOINT,
            "doJumpId": k + 1,
            "frame": FRAME_RELATIVE_ALT,
            "params": [0, 0, 0, None, lat, lon, altitude],
            "Altitude": altitude,
            "AltitudeMode": 1,
            "AMSLAltAboveTerrain": None,
        }
        for k, (lat, lon) in enumerate(_route(frame, plan))
    ]
    fences = [
        {"inclusion": False, "version": 1, "polygon": [list(p) for p in _latlon(frame, z.outer)]}
        for z in scenario.environment.no_fly
    ]
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "sar-swarm",
        "mission": {
            "version": 2,
            "firmwareType": FIRMWARE_GENERIC,
            "vehicleType": VEHICLE_QUADROTOR,
            "cruiseSpeed": plan.speed,
            "hoverSpeed": plan.speed,
            "plannedHomePosition": [hlat, hlon, 0],
            "items": items,
        },
        "geoFence": {"version": 2, "circles": [], "polygons": fences},
        "rallyPoints": {"version": 2, "points": []},
    }


def wpl(frame: LocalFrame, plan: Plan, altitude: float, home: tuple[float, float]) -> str:
    """`plan` as a `QGC WPL 110` waypoint file: item 0 the home, then the waypoints."""
    (hlat, hlon), *_ = _latlon(frame, [home])
    rows = [(0, 1, FRAME_GLOBAL, hlat, hlon, 0.0)]
    rows += [
        (k, 0, FRAME_RELATIVE_ALT, lat, lon, altitude)
        for k, (lat, lon) in enumerate(_route(frame, plan), 1)
    ]
    lines = ["QGC WPL 110"]
    for seq, current, fr, lat, lon, alt in rows:
        fields = [
            seq,
            current,
            fr,
            NAV_WAYPOINT,
            0,
            0,
            0,
            0,
            f"{lat:.8f}",
            f"{lon:.8f}",
            f"{alt:.3f}",
            1,
        ]
        lines.append("\t".join(str(v) for v in fields))
    return "\n".join(lines) + "\n"


def altitude_of(scenario: Scenario, uav: str) -> float:
    """The UAV's flight altitude in the scenario (its camera's), m above home."""
    return next((u.altitude for u in scenario.uavs if u.id == uav), math.nan)


def draw(doc: dict[str, Any]) -> Figure:
    """A map of an exported FeatureCollection (as read back from its file): the area and
    its holes, no-fly zones, each UAV's last partition cell, track and coverage, the alerts
    and the finds, in longitude and latitude."""
    from matplotlib.figure import Figure
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path as MplPath

    fig = Figure(figsize=(9, 6.5), layout="constrained")
    ax = fig.add_subplot()
    feats = doc["features"]

    def polys(geom: dict[str, Any]) -> list[list[list[list[float]]]]:
        return [geom["coordinates"]] if geom["type"] == "Polygon" else geom["coordinates"]

    def patch(rings: list[list[list[float]]], **style: Any) -> None:
        verts = [tuple(p) for r in rings for p in r]
        codes = [c for r in rings for c in [MplPath.MOVETO] + [MplPath.LINETO] * (len(r) - 1)]
        ax.add_patch(PathPatch(MplPath(verts, codes), **style))

    uavs = sorted({f["properties"]["uav"] for f in feats if "uav" in f["properties"]})
    colour = {u: f"C{k % 10}" for k, u in enumerate(uavs)}
    last: dict[str, dict[str, Any]] = {}
    for f in feats:
        p = f["properties"]
        if p["kind"] == "partition" and (
            p["uav"] not in last or p["t"] >= last[p["uav"]]["properties"]["t"]
        ):
            last[p["uav"]] = f
    for f in feats:
        p, g = f["properties"], f["geometry"]
        if p["kind"] == "area":
            for rings in polys(g):
                patch(rings, facecolor="#e8f1fa", edgecolor="#1f4e79", lw=1.5, label="area")
        elif p["kind"] == "coverage":
            for rings in polys(g):
                patch(rings, facecolor=colour[p["uav"]], alpha=0.18, lw=0)
    for f in feats:
        p, g = f["properties"], f["geometry"]
        if p["kind"] == "no_fly":
            for rings in polys(g):
                patch(rings, facecolor="#f4b6b6", edgecolor="#b00000", hatch="//", lw=1.2)
        elif p["kind"] == "track":
            xs, ys = zip(*g["coordinates"], strict=True)
            ax.plot(xs, ys, color=colour[p["uav"]], lw=0.8, label=p["uav"])
        elif p["kind"] == "alert":
            ax.plot(*g["coordinates"], "m^", ms=7)
        elif p["kind"] == "find":
            ax.plot(*g["coordinates"], "*", color="gold", mec="k", ms=13)
    for u, f in last.items():
        for rings in polys(f["geometry"]):
            patch(rings, facecolor="none", edgecolor=colour[u], lw=1.0, ls="--")
    lats = [
        c[1]
        for f in feats
        if f["properties"]["kind"] == "area"
        for r in polys(f["geometry"])
        for c in r[0]
    ]
    mid = (min(lats) + max(lats)) / 2.0 if lats else 0.0
    ax.set_aspect(1.0 / math.cos(math.radians(mid)))
    ax.autoscale_view()
    ax.set_xlabel("longitude (deg)")
    ax.set_ylabel("latitude (deg)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    ax.set_title(
        "exported GeoJSON: area, no-fly (red), tracks, coverage, alerts (^), finds (*)",
        fontsize="small",
    )
    return fig


def planned(scenario: Scenario) -> Recording:
    """What the UAVs publish at t = 0 (partitions and first plans, routed), as an in-memory
    recording: `swarm plan` exports a scenario before any flight from it."""
    import io

    from mcapio.recording import RecordingWriter, read
    from mcapio.sim_log import record
    from swarm.mission.scenario import to_json
    from swarm.sim.mission import run
    from swarm.wire.keys import Keys

    res = run(scenario, t_max=1e-9, keep_log=True)
    assert res.log is not None
    keys = Keys(scenario.mission or "mission")
    buf = io.BytesIO()
    writer = RecordingWriter(buf)
    writer.metadata("scenario", {"json": to_json(scenario).decode(), "mission": keys.mission})
    for t, msg in res.log:
        if t <= 0.0:
            record(writer, keys, t, msg)
    writer.finish()
    buf.seek(0)
    return read(buf)
