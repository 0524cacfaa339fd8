"""A geographic scenario to the local frame: the decoded TOML document in, the same
document in local metres out, once, at load.

The origin is the tangent point; the frame's (0, 0) is the south-west corner of the
area's bounding box (or the origin, for an area given as width x height), so that
every cell index and coverage run stays non-negative. Polygon files are read through
the caller's `read`; a bad file is named by its path.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import msgspec

from schemas.scenario import GeoEnvironment
from swarm.mission.errors import ScenarioError, decoding
from swarm.mission.geo import (
    MAX_RANGE_M,
    GeoPolygon,
    LatLon,
    LocalFrame,
    Ring,
    check_latlon,
    kind_of,
    read_polygons,
)

# Where each agent section keeps its position, as written in the file.
POSITIONS = (("uavs", "home"), ("survivors", "start"), ("observers", "position"))


def to_local(raw: dict[str, Any], read: Callable[[str], bytes] | None) -> dict[str, Any]:
    """`raw` (a decoded scenario whose environment has `origin`) in local metres."""
    with decoding("environment"):
        env = msgspec.convert(raw["environment"], type=GeoEnvironment)
    tangent = LocalFrame(*env.origin)
    area, zones = _polygons(env, read)
    _check_range(tangent, [p for g in (*area, *zones) for r in (g.outer, *g.holes) for p in r])
    if area:
        if env.width is not None or env.height is not None:
            which = "width" if env.width is not None else "height"
            raise ScenarioError(
                f"environment.{which}", "the area gives the size: give one or the other"
            )
        xs, ys = tangent.to_local(
            [p[0] for g in area for p in g.outer], [p[1] for g in area for p in g.outer]
        )
        offset = (float(xs.min()), float(ys.min()))
        width, height = float(xs.max()) - offset[0], float(ys.max()) - offset[1]
    else:
        for which in ("width", "height"):
            if getattr(env, which) is None:
                raise ScenarioError(
                    f"environment.{which}", "required without an area (area_file or area)"
                )
        assert env.width is not None and env.height is not None
        offset, width, height = (0.0, 0.0), env.width, env.height
    frame = LocalFrame(tangent.lat0, tangent.lon0, offset)
    out = dict(raw)
    out["environment"] = {
        "width": width,
        "height": height,
        **({"cell": env.cell} if env.cell is not None else {}),
        "area": [_region(frame, g) for g in area],
        "no_fly": [{"outer": _ring(frame, g.outer), "name": g.name} for g in zones],
        "frame": {"origin": list(env.origin), "offset": list(offset)},
    }
    for section, fld in POSITIONS:
        items = raw.get(section)
        if not isinstance(items, list):
            continue
        out[section] = [
            _moved(frame, f"{section}[{k}].{fld}", item, fld) for k, item in enumerate(items)
        ]
    return out


def _moved(frame: LocalFrame, path: str, item: Any, fld: str) -> Any:
    if not isinstance(item, dict) or fld not in item:
        return item  # the typed decode names what is missing
    value = item[fld]
    if not isinstance(value, list) or not all(isinstance(v, (int, float)) for v in value):
        return item
    try:
        lat, lon = check_latlon(value)
    except ValueError as exc:
        raise ScenarioError(path, str(exc)) from None
    _check_range(frame, [(lat, lon)], path)
    return {**item, fld: list(frame.point(lat, lon))}


def _polygons(
    env: GeoEnvironment, read: Callable[[str], bytes] | None
) -> tuple[list[GeoPolygon], list[GeoPolygon]]:
    """The area's polygons and the no-fly zones, in [lat, lon]."""
    area: list[GeoPolygon] = []
    zones: list[GeoPolygon] = []
    if env.area_file is not None:
        if env.area:
            raise ScenarioError("environment.area", "give area or area_file, not both")
        for g in _file(env.area_file, read):
            (zones if g.role == "no_fly" else area).append(g)
        if not area:
            raise ScenarioError(env.area_file, "holds no area polygon (only no-fly zones)")
    for k, region in enumerate(env.area):
        rings = [region.outer, *region.holes]
        where = [f"environment.area[{k}].outer"] + [
            f"environment.area[{k}].holes[{h}]" for h in range(len(region.holes))
        ]
        outer, *holes = (_checked(w, r) for w, r in zip(where, rings, strict=True))
        area.append(GeoPolygon(outer, holes, "area"))
    for k, z in enumerate(env.no_fly):
        if (z.file is None) == (not z.outer):
            raise ScenarioError(f"environment.no_fly[{k}]", "give outer or file, one of them")
        if z.file is not None:
            got = _file(z.file, read)
            zones += [GeoPolygon(g.outer, [], "no_fly", z.name or g.name) for g in got]
        else:
            zones.append(
                GeoPolygon(
                    _checked(f"environment.no_fly[{k}].outer", z.outer), [], "no_fly", z.name
                )
            )
    return area, zones


def _checked(path: str, ring: list[tuple[float, float]]) -> Ring:
    out: Ring = []
    for j, p in enumerate(ring):
        try:
            out.append(check_latlon(p))
        except ValueError as exc:
            raise ScenarioError(f"{path}[{j}]", str(exc)) from None
    return out


def _file(name: str, read: Callable[[str], bytes] | None) -> list[GeoPolygon]:
    if read is None:
        raise ScenarioError(name, "a scenario read from memory cannot name files")
    try:
        kind = kind_of(name)
        data = read(name)
    except OSError as exc:
        raise ScenarioError(name, f"cannot read: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise ScenarioError(name, str(exc)) from None
    try:
        return read_polygons(data, kind)
    except ValueError as exc:
        raise ScenarioError(name, str(exc)) from None


def _check_range(frame: LocalFrame, points: list[LatLon], path: str = "environment") -> None:
    for lat, lon in points:
        far = frame.range_m(lat, lon)
        if far > MAX_RANGE_M:
            raise ScenarioError(
                path,
                f"[{lat:g}, {lon:g}] is {far / 1000:.1f} km from the origin: a local tangent "
                f"plane is good to {MAX_RANGE_M / 1000:g} km (3.3 cm of error there); "
                "split the area or move the origin",
            )


def _ring(frame: LocalFrame, ring: Ring) -> list[list[float]]:
    xs, ys = frame.to_local([p[0] for p in ring], [p[1] for p in ring])
    return [[float(x), float(y)] for x, y in zip(xs, ys, strict=True)]


def _region(frame: LocalFrame, g: GeoPolygon) -> dict[str, Any]:
    return {"outer": _ring(frame, g.outer), "holes": [_ring(frame, h) for h in g.holes]}
