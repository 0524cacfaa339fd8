"""The airspace a UAV keeps: out of every no-fly zone, and over its area.

- No-fly: no leg of any plan, and no pose, comes inside a no-fly zone by more than
  `position_m` (a route keeps 1 m clear: `swarm.planners.routing`).
- Over the area (polygon areas only; a rectangle's is `motion`'s): no pose lies
  farther than `AREA_MARGIN_CELLS` cells plus the routing margin outside the area's
  polygons, except while a UAV flies from home to its first waypoint, or home. A
  boundary cell is searched at its centre, which may lie outside the polygon, and a
  route around a zone at the boundary may leave it.
"""

from __future__ import annotations

import math

import shapely

from schemas.messages import Plan
from swarm.evidence.verify.common import Facts, Result, Violation, ev, pt
from swarm.planners.routing import MARGIN_M

# How far outside the area's polygons a pose may lie, in cells (plus the routing margin).
AREA_MARGIN_CELLS = 1.0


def check_airspace(f: Facts) -> Result:
    """Plans and poses out of the no-fly zones; poses over the area."""
    env = f.scenario.environment
    if not env.no_fly and not env.area:
        return 0, [], 0
    tol = f.bounds.position_m
    zones = [(k, shapely.Polygon(z.outer).buffer(-tol)) for k, z in enumerate(env.no_fly)]
    for _, z in zones:
        shapely.prepare(z)
    out: list[Violation] = []
    n = 0
    for uid, plans in f.plans.items():
        for p in plans:
            pts = [p.start, *p.waypoints]
            for a, b in zip(pts, pts[1:], strict=False):
                n += 1
                leg = shapely.LineString([a, b]) if a != b else shapely.Point(a)
                hit = next((k for k, z in zones if z.intersects(leg)), None)
                if hit is not None:
                    why = f"plan leg {pt(a)} -> {pt(b)} enters {_zone(f, hit)}"
                    out.append(Violation("airspace", uid, p.t, why, [ev(p)]))
                    break
    for uid, poses in f.poses.items():
        for q in poses:
            n += 1
            hit = next((k for k, z in zones if z.intersects(shapely.Point(q.x, q.y))), None)
            if hit is not None:
                why = f"at ({q.x:.2f}, {q.y:.2f}) inside {_zone(f, hit)}"
                out.append(Violation("airspace", uid, q.t, why, [ev(q)]))
    if env.area:
        k, found = _over_area(f)
        n += k
        out += found
    return n, out, 0


def _zone(f: Facts, k: int) -> str:
    name = f.scenario.environment.no_fly[k].name
    return f"no-fly zone {k}" + (f" ({name!r})" if name else "")


def _over_area(f: Facts) -> tuple[int, list[Violation]]:
    env = f.scenario.environment
    area = shapely.union_all([shapely.Polygon(r.outer) for r in env.area])
    margin = AREA_MARGIN_CELLS * f.grid.cell + MARGIN_M + f.bounds.position_m
    near = area.buffer(margin)
    shapely.prepare(near)
    out: list[Violation] = []
    n = 0
    for uid, poses in f.poses.items():
        spec = f.specs.get(uid)
        if spec is None:
            continue
        transit = _transit(f.plans.get(uid, []), spec.home, spec.speed)
        for q in poses:
            if any(a <= q.t <= b for a, b in transit):
                continue
            n += 1
            if not near.intersects(shapely.Point(q.x, q.y)):
                far = area.distance(shapely.Point(q.x, q.y))
                why = f"at ({q.x:.2f}, {q.y:.2f}), {far:.1f} m outside the area"
                why += f" (margin {margin:.1f} m)"
                out.append(Violation("airspace", uid, q.t, why, [ev(q)]))
    return n, out


def _transit(
    plans: list[Plan], home: tuple[float, float], speed: float
) -> list[tuple[float, float]]:
    """When a UAV flies from home to its first waypoint, or home: (from, to) sim times."""
    out: list[tuple[float, float]] = []
    for k, p in enumerate(plans):
        end = plans[k + 1].t if k + 1 < len(plans) else math.inf
        if p.mode in ("return", "done"):
            out.append((p.t, end))
        elif p.waypoints and math.dist(p.start, home) < 1.0:
            out.append((p.t_start, p.t_start + math.dist(p.start, p.waypoints[0]) / speed))
    return out
