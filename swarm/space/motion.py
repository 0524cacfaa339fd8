"""Computed motion: positions as pure functions of a plan and t, and closest approach.

A `Track` is a piecewise-linear path in time. Before its first time it sits
at its first point, after its last time at its last point. Detection checks
the closest approach of two tracks over an interval analytically, so no
crossing is missed at any tick rate or time scale.
"""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right
from collections.abc import Sequence
from dataclasses import FrozenInstanceError
from functools import cached_property
from itertools import chain
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    from schemas.messages import Plan

    Floats = Sequence[float] | NDArray[np.float64]

Point = tuple[float, float]


class Track:
    """Breakpoint times (non-decreasing) and the points reached at them.

    Plain tuples and scalar queries in pure Python, so that a survivor or an
    observer process never loads numpy; the vectorised queries (`at_many`,
    `path_between`, contact over many pieces) use arrays made on first use.
    Immutable, and equal (and hashing) by times and points. A track made from
    arrays (a UAV's plan, a thousand points) makes the tuple of points only if
    asked for it: its scalar queries read the coordinates as two lists.
    """

    times: tuple[float, ...]

    def __init__(self, times: tuple[float, ...], points: tuple[Point, ...]) -> None:
        self.__dict__.update(times=times, points=points)

    @cached_property
    def points(self) -> tuple[Point, ...]:
        """The points reached at `times`."""
        xs, ys = self._xy
        return tuple(zip(xs, ys, strict=True))

    @cached_property
    def _xy(self) -> tuple[list[float], list[float]]:
        """The points' x and y as lists (the same floats)."""
        pts = self.points
        return [p[0] for p in pts], [p[1] for p in pts]

    def __setattr__(self, name: str, value: object) -> None:
        raise FrozenInstanceError(f"cannot assign to field {name!r}")

    def __delattr__(self, name: str) -> None:
        raise FrozenInstanceError(f"cannot delete field {name!r}")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Track):
            return NotImplemented
        return self is other or (self.times == other.times and self.points == other.points)

    def __hash__(self) -> int:
        return hash((self.times, self.points))

    def __repr__(self) -> str:
        return f"Track(times={self.times!r}, points={self.points!r})"

    @cached_property
    def arrays(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """`times` as an (n,) array and `points` as (n, 2)."""
        import numpy as np

        return np.array(self.times, dtype=float), np.array(self.points, dtype=float)

    @cached_property
    def max_speed(self) -> float:
        """The fastest leg, m/s (0 when stationary): bounds how far it gets in a while."""
        ts, (xs, ys) = self.times, self._xy
        best = 0.0
        for k in range(len(ts) - 1):
            dt = ts[k + 1] - ts[k]
            if dt > 0:
                step = math.hypot(xs[k + 1] - xs[k], ys[k + 1] - ys[k])
                best = max(best, step / dt)
        return best

    @property
    def t_end(self) -> float:
        return self.times[-1]

    def at(self, t: float) -> Point:
        """Position at time t (the same arithmetic as numpy.interp, so the same bits)."""
        ts, (xs, ys) = self.times, self._xy
        if t <= ts[0]:
            return (xs[0], ys[0])
        if t >= ts[-1]:
            return (xs[-1], ys[-1])
        k = bisect_right(ts, t) - 1
        t0 = ts[k]
        if t == t0:
            return (xs[k], ys[k])
        x0, y0, x1, y1 = xs[k], ys[k], xs[k + 1], ys[k + 1]
        dt = ts[k + 1] - t0
        return ((x1 - x0) / dt * (t - t0) + x0, (y1 - y0) / dt * (t - t0) + y0)

    def at_many(self, ts: NDArray[np.float64]) -> NDArray[np.float64]:
        """Positions at many times, shape (len(ts), 2)."""
        import numpy as np

        times = self.arrays[0]
        xs, ys = self.coords
        return np.stack([np.interp(ts, times, xs), np.interp(ts, times, ys)], axis=-1)

    def velocity(self, t: float) -> tuple[float, float]:
        """Velocity on the leg in progress at t (zero when stopped)."""
        k = bisect_right(self.times, t)
        if k <= 0 or k >= len(self.times):
            return (0.0, 0.0)
        dt = self.times[k] - self.times[k - 1]
        if dt <= 0:
            return (0.0, 0.0)
        xs, ys = self._xy
        return ((xs[k] - xs[k - 1]) / dt, (ys[k] - ys[k - 1]) / dt)

    def heading(self, t: float, default: float = 0.0) -> float:
        """Direction of travel at t (radians CCW from +x), or the last one when stopped."""
        k = bisect_right(self.times, t)
        k = min(max(k, 1), len(self.times) - 1)
        xs, ys = self._xy
        while k >= 1:
            x0, y0, x1, y1 = xs[k - 1], ys[k - 1], xs[k], ys[k]
            if x1 - x0 != 0.0 or y1 - y0 != 0.0:
                return math.atan2(y1 - y0, x1 - x0)
            k -= 1
        return default

    def inside(self, t0: float, t1: float) -> tuple[float, ...]:
        """Breakpoint times strictly between t0 and t1 (a slice: times are sorted)."""
        return self.times[bisect_right(self.times, t0) : bisect_left(self.times, t1)]

    def inside_array(self, t0: float, t1: float) -> NDArray[np.float64]:
        """`inside` as a slice of the times array."""
        return self.arrays[0][bisect_right(self.times, t0) : bisect_left(self.times, t1)]

    @cached_property
    def coords(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The points' x and y, each a contiguous array."""
        import numpy as np

        pts = self.arrays[1]
        return np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1])

    def next_break(self, t: float) -> float:
        """The first breakpoint time after t (where the velocity may change), or inf."""
        k = bisect_right(self.times, t)
        return self.times[k] if k < len(self.times) else math.inf

    def path_between(self, t0: float, t1: float) -> NDArray[np.float64]:
        """The polyline flown between t0 and t1 (at least two points)."""
        import numpy as np

        lo, hi = bisect_right(self.times, t0), bisect_left(self.times, t1)
        if lo >= hi:  # a UAV's usual step, on one leg: no interpolation over arrays
            return np.array([self.at(t0), self.at(t1)])
        return self.at_many(np.concatenate([[t0], self.arrays[0][lo:hi], [t1]]))


def _from_arrays(times: NDArray[np.float64], points: NDArray[np.float64]) -> Track:
    """A track from numpy arrays, keeping them as its `arrays`."""
    # What the cached properties would store; `points` is left to be made if asked for.
    tr = Track.__new__(Track)
    tr.__dict__.update(times=tuple(times.tolist()), _xy=tuple(points.T.tolist()))
    tr.__dict__["arrays"] = (times, points)
    return tr


def stationary(p: Point) -> Track:
    return Track((0.0,), ((float(p[0]), float(p[1])),))


def track_of(p: Plan) -> Track:
    """A plan's track, as the UAV flies it (`swarm.uav`): the one Plan-to-Track rule."""
    if p.waypoints:
        return plan_track(p.start, p.t_start, p.waypoints, p.speed)
    return stationary(p.start)


def plan_track(start: Point, t_start: float, waypoints: Sequence[Point], speed: float) -> Track:
    """Fly from `start` at `t_start` through `waypoints` at constant `speed`, then hold."""
    import numpy as np

    # fromiter over the flat coordinates: twice as fast as np.array on a list of pairs.
    flat = chain((start[0], start[1]), chain.from_iterable(waypoints))
    pts = np.fromiter(flat, dtype=np.float64, count=2 * len(waypoints) + 2).reshape(-1, 2)
    seg = np.hypot(*np.diff(pts, axis=0).T) if len(pts) > 1 else np.zeros(0)
    keep = np.concatenate([[True], seg > 1e-12])
    pts = pts[keep]
    seg = seg[seg > 1e-12]
    times = t_start + np.concatenate([[0.0], np.cumsum(seg) / speed])
    return _from_arrays(times, pts)


def bounded_linear_track(
    start: Point, velocity: tuple[float, float], t0: float, width: float, height: float
) -> Track:
    """Move from `start` at `velocity` from t0 until the area's boundary, then stop there."""
    x, y = start
    vx, vy = velocity
    t_hit = math.inf
    for p, v, hi in ((x, vx, width), (y, vy, height)):
        if v > 0:
            t_hit = min(t_hit, (hi - p) / v)
        elif v < 0:
            t_hit = min(t_hit, -p / v)
    here = (float(x), float(y))
    # A leg too short for float arithmetic to place its end (seen: 3e-322 s from a start
    # 5e-324 m off the edge) is no leg: it is at the boundary already.
    if not math.isfinite(t_hit) or t_hit <= 1e-9:
        return Track((float(t0),), (here,))
    end = (min(max(x + vx * t_hit, 0.0), width), min(max(y + vy * t_hit, 0.0), height))
    return Track((float(t0), t0 + t_hit), (here, end))


def _pieces(
    a: Track, b: Track, t0: float, t1: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Split [t0, t1] at both tracks' breakpoints; return piece start times, r0 and dr."""
    import numpy as np

    ts = np.unique(np.concatenate([[t0, t1], a.inside(t0, t1), b.inside(t0, t1)]))
    rel = a.at_many(ts) - b.at_many(ts)
    return ts, rel[:-1], np.diff(rel, axis=0)


def closest_approach(a: Track, b: Track, t0: float, t1: float) -> tuple[float, float]:
    """(t, distance) of the closest approach of a and b over [t0, t1]."""
    import numpy as np

    if t1 <= t0:
        return t0, _distance(a, b, t0)
    ts, r0, dr = _pieces(a, b, t0, t1)
    dd = (dr * dr).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(dd > 0, -(r0 * dr).sum(axis=1) / dd, 0.0)
    u = np.clip(u, 0.0, 1.0)
    d = np.hypot(*(r0 + u[:, None] * dr).T)
    k = int(np.argmin(d))
    return float(ts[k] + u[k] * (ts[k + 1] - ts[k])), float(d[k])


def _distance(a: Track, b: Track, t: float) -> float:
    pa, pb = a.at(t), b.at(t)
    return math.hypot(pa[0] - pb[0], pa[1] - pb[1])


# Up to this many pieces, first contact is checked in plain Python (no numpy to load or call).
_FEW_PIECES = 16


def first_contact(a: Track, b: Track, t0: float, t1: float, radius: float) -> float | None:
    """The earliest t in [t0, t1] with |a(t) - b(t)| <= radius, or None."""
    if t1 < t0:
        return None
    if t1 == t0:
        return t0 if _distance(a, b, t0) <= radius else None
    inner = a.inside(t0, t1) + b.inside(t0, t1)
    r2 = radius * radius
    if len(inner) >= _FEW_PIECES:
        return _first_contact_chunks(a, b, t0, t1, r2)
    ts = sorted({t0, t1, *inner})
    rel = [(pa[0] - pb[0], pa[1] - pb[1]) for pa, pb in ((a.at(t), b.at(t)) for t in ts)]
    c, aa, bb = [], [], []
    for (x0, y0), (x1, y1) in zip(rel, rel[1:], strict=False):
        dx, dy = x1 - x0, y1 - y0
        c.append(x0 * x0 + y0 * y0 - r2)
        aa.append(dx * dx + dy * dy)
        bb.append(2.0 * (x0 * dx + y0 * dy))
    return _scan(ts, c, aa, bb, 0)


def contact_end(a: Track, b: Track, t0: float, t1: float, radius: float) -> float | None:
    """The earliest t in [t0, t1] from which |a(t) - b(t)| > radius, or None if they stay
    within it (a pass that began before t0 ends there: the camera's next pass starts after)."""
    if t1 < t0:
        return None
    ts = sorted({t0, t1, *a.inside(t0, t1), *b.inside(t0, t1)})
    r2 = radius * radius
    # On the circle within rounding (as at a contact's own root) is still inside.
    slack = 1e-9 * max(r2, 1.0)
    for ta, tb in zip(ts, ts[1:], strict=False):
        (ax, ay), (bx, by) = a.at(ta), b.at(ta)
        (cx, cy), (dx_, dy_) = a.at(tb), b.at(tb)
        x0, y0 = ax - bx, ay - by
        dx, dy = (cx - dx_) - x0, (cy - dy_) - y0
        c = x0 * x0 + y0 * y0 - r2
        if c > slack:
            return ta
        aa = dx * dx + dy * dy
        if aa <= 0.0:
            continue
        bb = 2.0 * (x0 * dx + y0 * dy)
        # Inside at the start (c <= 0): out past the larger root of aa u^2 + bb u + c.
        u = (-bb + math.sqrt(max(bb * bb - 4.0 * aa * c, 0.0))) / (2.0 * aa)
        if u < 1.0:
            return ta + u * (tb - ta)
    if len(ts) == 1 and _distance(a, b, t0) ** 2 > r2 + slack:
        return t0
    return None


# After a pass ends, the next is looked for this long later (s): at the exit root itself
# the two are still `radius` apart, which would count the same pass again.
PASS_GAP_S = 1e-6


def passes(
    a: Track, b: Track, t0: float, t1: float, radius: float, inside: bool
) -> tuple[list[float], bool]:
    """When each pass of b within `radius` of a begins in [t0, t1], and whether one is
    under way at t1; `inside`: one was under way at t0 (it began before, so is not listed)."""
    begun: list[float] = []
    t = t0
    while True:
        if inside:
            te = contact_end(a, b, t, t1, radius)
            if te is None:
                return begun, True
            t = te + PASS_GAP_S
            if t > t1:
                return begun, False
        tc = first_contact(a, b, t, t1, radius)
        if tc is None:
            return begun, False
        begun.append(tc)
        t, inside = tc, True


# A long track is searched this many of its legs first, then four times as many each time.
_FIRST_CHUNK = 64


def _first_contact_chunks(a: Track, b: Track, t0: float, t1: float, r2: float) -> float | None:
    """`_first_contact_many` over a's legs in growing chunks, as a contact mostly comes early
    on a long plan. Chunks end at a's breakpoints, which split [t0, t1] anyway: the pieces
    are the same as in one pass, and so is the first root."""
    lo, hi = bisect_right(a.times, t0), bisect_left(a.times, t1)
    start, k, size = t0, lo + _FIRST_CHUNK, _FIRST_CHUNK
    while k < hi - _FIRST_CHUNK:
        mid = a.times[k]
        tc = _first_contact_many(a, b, start, mid, r2)
        if tc is not None:
            return tc
        start, size = mid, 4 * size
        k += size
    return _first_contact_many(a, b, start, t1, r2)


def _first_contact_many(a: Track, b: Track, t0: float, t1: float, r2: float) -> float | None:
    """`first_contact` over many pieces: numpy finds the pieces that can hold one.

    The arithmetic of `_pieces` and `_scan`, coordinate by coordinate (x*x + y*y is what
    summing the pair gives): only the pieces that can hold a root are looked at one by one.
    """
    import numpy as np

    ts = np.unique(np.concatenate([[t0, t1], a.inside_array(t0, t1), b.inside_array(t0, t1)]))
    (ax, ay), (bx, by) = a.coords, b.coords
    ta, tb = a.arrays[0], b.arrays[0]
    rx = np.interp(ts, ta, ax) - np.interp(ts, tb, bx)
    ry = np.interp(ts, ta, ay) - np.interp(ts, tb, by)
    x0, y0 = rx[:-1], ry[:-1]
    dx, dy = rx[1:] - x0, ry[1:] - y0
    c = (x0 * x0 + y0 * y0) - r2
    aa = dx * dx + dy * dy
    bb = 2.0 * (x0 * dx + y0 * dy)
    disc = bb * bb - 4.0 * aa * c
    maybe = np.flatnonzero((c <= 0.0) | ((aa > 0.0) & (disc >= 0.0)))
    if not len(maybe):
        return None
    # Elsewhere `_scan` would pass over: no contact (c > 0) and no root (aa <= 0 or disc < 0).
    return _scan(
        ts[maybe].tolist(),
        c[maybe].tolist(),
        aa[maybe].tolist(),
        bb[maybe].tolist(),
        0,
        ends=ts[maybe + 1].tolist(),
    )


def _scan(
    ts: Floats, c: Floats, aa: Floats, bb: Floats, start: int, ends: Floats | None = None
) -> float | None:
    """The first root of |r0 + u dr|^2 = r^2 with u in [0, 1], piece by piece from `start`;
    piece k runs from ts[k] to ends[k] (default: ts[k + 1])."""
    if ends is None:
        ends = ts[1:]
    for k in range(start, len(c)):
        if c[k] <= 0.0:
            return float(ts[k])
        if aa[k] <= 0.0:
            continue
        disc = bb[k] * bb[k] - 4.0 * aa[k] * c[k]
        if disc < 0.0:
            continue
        u = (-bb[k] - math.sqrt(disc)) / (2.0 * aa[k])
        if 0.0 <= u <= 1.0:
            return float(ts[k] + u * (ends[k] - ts[k]))
    return None
