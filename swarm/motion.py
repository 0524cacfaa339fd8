"""Computed motion: positions as pure functions of a plan and t, and closest approach.

A `Track` is a piecewise-linear path in time. Before its first time it sits
at its first point, after its last time at its last point. Detection checks
the closest approach of two tracks over an interval analytically, so no
crossing is missed at any tick rate or time scale.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Point = tuple[float, float]


@dataclass(frozen=True)
class Track:
    """Breakpoint times (non-decreasing) and the points reached at them."""

    times: NDArray[np.float64]
    points: NDArray[np.float64]

    @property
    def t_end(self) -> float:
        return float(self.times[-1])

    def at(self, t: float) -> Point:
        """Position at time t."""
        return (
            float(np.interp(t, self.times, self.points[:, 0])),
            float(np.interp(t, self.times, self.points[:, 1])),
        )

    def at_many(self, ts: NDArray[np.float64]) -> NDArray[np.float64]:
        """Positions at many times, shape (len(ts), 2)."""
        return np.stack(
            [
                np.interp(ts, self.times, self.points[:, 0]),
                np.interp(ts, self.times, self.points[:, 1]),
            ],
            axis=-1,
        )

    def velocity(self, t: float) -> tuple[float, float]:
        """Velocity on the leg in progress at t (zero when stopped)."""
        k = int(np.searchsorted(self.times, t, side="right"))
        if k <= 0 or k >= len(self.times):
            return (0.0, 0.0)
        dt = self.times[k] - self.times[k - 1]
        if dt <= 0:
            return (0.0, 0.0)
        d = (self.points[k] - self.points[k - 1]) / dt
        return (float(d[0]), float(d[1]))

    def heading(self, t: float, default: float = 0.0) -> float:
        """Direction of travel at t (radians CCW from +x), or the last one when stopped."""
        k = int(np.searchsorted(self.times, t, side="right"))
        k = min(max(k, 1), len(self.times) - 1)
        while k >= 1:
            d = self.points[k] - self.points[k - 1]
            if d[0] != 0.0 or d[1] != 0.0:
                return math.atan2(float(d[1]), float(d[0]))
            k -= 1
        return default

    def inside(self, t0: float, t1: float) -> NDArray[np.float64]:
        """Breakpoint times strictly between t0 and t1 (a slice: times are sorted)."""
        lo = int(np.searchsorted(self.times, t0, side="right"))
        hi = int(np.searchsorted(self.times, t1, side="left"))
        return self.times[lo:hi]

    def path_between(self, t0: float, t1: float) -> NDArray[np.float64]:
        """The polyline flown between t0 and t1 (at least two points)."""
        ts = np.concatenate([[t0], self.inside(t0, t1), [t1]])
        return self.at_many(ts)


def stationary(p: Point) -> Track:
    return Track(np.array([0.0]), np.array([p], dtype=float))


def plan_track(start: Point, t_start: float, waypoints: Sequence[Point], speed: float) -> Track:
    """Fly from `start` at `t_start` through `waypoints` at constant `speed`, then hold."""
    pts = np.array([start, *waypoints], dtype=float).reshape(-1, 2)
    seg = np.hypot(*np.diff(pts, axis=0).T) if len(pts) > 1 else np.zeros(0)
    keep = np.concatenate([[True], seg > 1e-12])
    pts = pts[keep]
    seg = seg[seg > 1e-12]
    times = t_start + np.concatenate([[0.0], np.cumsum(seg) / speed])
    return Track(times, pts)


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
    if not math.isfinite(t_hit) or t_hit <= 0:
        return Track(np.array([t0]), np.array([start], dtype=float))
    end = (min(max(x + vx * t_hit, 0.0), width), min(max(y + vy * t_hit, 0.0), height))
    return Track(np.array([t0, t0 + t_hit]), np.array([start, end], dtype=float))


def _pieces(
    a: Track, b: Track, t0: float, t1: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Split [t0, t1] at both tracks' breakpoints; return piece start times, r0 and dr."""
    ts = np.unique(np.concatenate([[t0, t1], a.inside(t0, t1), b.inside(t0, t1)]))
    rel = a.at_many(ts) - b.at_many(ts)
    return ts, rel[:-1], np.diff(rel, axis=0)


def closest_approach(a: Track, b: Track, t0: float, t1: float) -> tuple[float, float]:
    """(t, distance) of the closest approach of a and b over [t0, t1]."""
    if t1 <= t0:
        pa, pb = a.at(t0), b.at(t0)
        return t0, math.hypot(pa[0] - pb[0], pa[1] - pb[1])
    ts, r0, dr = _pieces(a, b, t0, t1)
    dd = (dr * dr).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(dd > 0, -(r0 * dr).sum(axis=1) / dd, 0.0)
    u = np.clip(u, 0.0, 1.0)
    d = np.hypot(*(r0 + u[:, None] * dr).T)
    k = int(np.argmin(d))
    return float(ts[k] + u[k] * (ts[k + 1] - ts[k])), float(d[k])


_FEW_PIECES = 16


def max_speed(track: Track) -> float:
    """The fastest leg of a track, m/s (0 for a stationary one)."""
    ts = np.asarray(track.times, dtype=np.float64)
    pts = np.asarray(track.points, dtype=np.float64).reshape(-1, 2)
    dt = np.diff(ts)
    moving = dt > 0
    if not moving.any():
        return 0.0
    seg = np.hypot(*np.diff(pts, axis=0).T)
    return float((seg[moving] / dt[moving]).max())


def first_contact(a: Track, b: Track, t0: float, t1: float, radius: float) -> float | None:
    """The earliest t in [t0, t1] with |a(t) - b(t)| <= radius, or None."""
    if t1 < t0:
        return None
    if t1 == t0:
        _, d = closest_approach(a, b, t0, t1)
        return t0 if d <= radius else None
    ts, r0, dr = _pieces(a, b, t0, t1)
    r2 = radius * radius
    c = (r0 * r0).sum(axis=1) - r2
    aa = (dr * dr).sum(axis=1)
    bb = 2.0 * (r0 * dr).sum(axis=1)
    if len(c) > _FEW_PIECES:
        # Long tracks: find the first piece that can hold a contact without a Python loop.
        disc = bb * bb - 4.0 * aa * c
        maybe = (c <= 0.0) | ((aa > 0.0) & (disc >= 0.0))
        if not maybe.any():
            return None
        start = int(np.argmax(maybe))
    else:
        start = 0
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
            return float(ts[k] + u * (ts[k + 1] - ts[k]))
    return None
