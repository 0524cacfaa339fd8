"""The checks of a scenario's polygons: the area's and the no-fly zones' (shapely)."""

from __future__ import annotations

from collections.abc import Sequence

import shapely
import shapely.validation

from schemas.scenario import Point, Scenario
from swarm.mission.errors import ScenarioError

# A polygon of the area may stick out of the rectangle by round-off of its conversion.
EDGE_TOLERANCE_M = 1e-6


def _zone_name(s: Scenario, z: int) -> str:
    name = s.environment.no_fly[z].name
    return f"environment.no_fly[{z}]" + (f" ({name!r})" if name else "")


def _polygon(
    path: str, outer: Sequence[Point], holes: Sequence[Sequence[Point]]
) -> shapely.Polygon:
    """A valid polygon of these rings, or ScenarioError saying where it is not."""
    poly = shapely.Polygon(outer, holes)
    if not poly.is_valid:
        why = shapely.validation.explain_validity(poly)
        raise ScenarioError(path, f"not a valid polygon: {why}")
    if poly.area <= 0:
        raise ScenarioError(path, "a polygon with no area")
    return poly


def check_areas(s: Scenario) -> None:
    """The area's polygons valid and inside the rectangle; the no-fly zones valid, and no
    home inside one."""
    env = s.environment
    box = shapely.box(0.0, 0.0, env.width, env.height).buffer(EDGE_TOLERANCE_M)
    for k, r in enumerate(env.area):
        poly = _polygon(f"environment.area[{k}]", r.outer, r.holes)
        if not box.contains(poly):
            raise ScenarioError(
                f"environment.area[{k}]",
                f"sticks out of the {env.width:g} x {env.height:g} m environment",
            )
    for z, zone in enumerate(env.no_fly):
        poly = _polygon(f"environment.no_fly[{z}]", zone.outer, [])
        for k, u in enumerate(s.uavs):
            if poly.intersects(shapely.Point(u.home)):
                raise ScenarioError(
                    f"uavs[{k}].home",
                    f"({u.home[0]:g}, {u.home[1]:g}) is inside {_zone_name(s, z)}: "
                    "no flight enters it",
                )
