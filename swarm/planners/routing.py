"""Flights around no-fly zones: the shortest route in free space between two points.

A visibility graph over the zones' corners: the zones are grown by `MARGIN_M` and the
route runs along that grown outline, so it keeps at least half the margin from every
zone (the visibility test uses zones grown by half the margin, so legs along the
outline count as clear), and inside the mission's rectangle (corners outside it are
not used, so a zone at the edge is passed on its inner side). Holes of the area are not
obstacles: a UAV may overfly a lake. A waypoint that lies inside a zone (the centre of
a cell the zone cuts) is moved to the nearest point of the grown outline.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import shapely

Point = tuple[float, float]

# How far a route stays from a no-fly zone, m: GPS error and wind, for a small multirotor.
MARGIN_M = 2.0


@dataclass(frozen=True)
class Obstacles:
    """The no-fly zones of a mission (rings in local metres), ready to route around."""

    rings: tuple[tuple[Point, ...], ...]
    # The mission's rectangle (x0, y0, x1, y1): routes stay inside it (None: anywhere).
    box: tuple[float, float, float, float] | None = None

    def _zones_grown_by(self, margin: float) -> shapely.Geometry:
        zones = [shapely.Polygon(r) for r in self.rings]
        return shapely.union_all([z.buffer(margin, join_style="mitre") for z in zones])

    @cached_property
    def _grown(self) -> shapely.Geometry:
        return self._zones_grown_by(MARGIN_M)

    @cached_property
    def _blocked(self) -> shapely.Geometry:
        blocked = self._zones_grown_by(MARGIN_M / 2.0)
        if self.box is not None:
            x0, y0, x1, y1 = self.box
            room = shapely.box(x0 - 1e-6, y0 - 1e-6, x1 + 1e-6, y1 + 1e-6)
            blocked = shapely.union_all([blocked, room.buffer(1.0).difference(room)])
        shapely.prepare(blocked)
        return blocked

    @cached_property
    def corners(self) -> tuple[Point, ...]:
        """The grown outline's corners: the vertices a shortest route may turn at."""
        out: list[Point] = []
        grown = self._grown
        polys = list(grown.geoms) if hasattr(grown, "geoms") else [grown]
        for poly in polys:
            out += [(float(x), float(y)) for x, y in list(poly.exterior.coords)[:-1]]
        if self.box is not None:
            x0, y0, x1, y1 = self.box
            out = [(x, y) for x, y in out if x0 <= x <= x1 and y0 <= y <= y1]
        return tuple(out)

    def clear(self, a: Point, b: Point) -> bool:
        """Whether the straight leg a -> b stays out of every zone (with half the margin)."""
        leg = shapely.LineString([a, b]) if a != b else shapely.Point(a)
        return not self._blocked.intersects(leg)

    def outside(self, p: Point) -> Point:
        """`p`, or the nearest point of the grown outline if `p` is too near a zone."""
        if not self._blocked.intersects(shapely.Point(p)):
            return p
        ring = self._grown.boundary
        q = ring.interpolate(ring.project(shapely.Point(p)))
        return (float(q.x), float(q.y))

    def route(self, a: Point, b: Point) -> list[Point]:
        """The corners a shortest route from a to b turns at (empty: straight is clear)."""
        if self.clear(a, b):
            return []
        nodes = [a, b, *self.corners]
        dist = {0: 0.0}
        prev: dict[int, int] = {}
        heap = [(0.0, 0)]
        done: set[int] = set()
        while heap:
            d, u = heapq.heappop(heap)
            if u in done:
                continue
            if u == 1:
                break
            done.add(u)
            for v in range(1, len(nodes)):
                if v in done or v == u:
                    continue
                if not self.clear(nodes[u], nodes[v]):
                    continue
                nd = d + math.dist(nodes[u], nodes[v])
                if nd < dist.get(v, math.inf) - 1e-12:
                    dist[v] = nd
                    prev[v] = u
                    heapq.heappush(heap, (nd, v))
        if 1 not in prev:
            return []  # walled in: nothing better than straight
        path: list[Point] = []
        v = prev[1]
        while v != 0:
            path.append(nodes[v])
            v = prev[v]
        return path[::-1]

    def length(self, a: Point, b: Point) -> float:
        """The length of the shortest route from a to b."""
        pts = [a, *self.route(a, b), b]
        return sum(math.dist(p, q) for p, q in zip(pts, pts[1:], strict=False))

    def routed(self, start: Point, waypoints: Sequence[Point]) -> list[Point]:
        """`waypoints` with every one moved out of the zones, and the corners inserted that
        take each leg (from `start` on) around them."""
        out: list[Point] = []
        here = start
        for w in waypoints:
            w = self.outside(w)
            out += self.route(here, w)
            out.append(w)
            here = w
        return out


def obstacles_of(
    rings: Sequence[Sequence[Point]], box: tuple[float, float, float, float] | None = None
) -> Obstacles | None:
    """The zones to route around, inside `box` (None: no zones)."""
    if not rings:
        return None
    return Obstacles(tuple(tuple((float(x), float(y)) for x, y in r) for r in rings), box)
