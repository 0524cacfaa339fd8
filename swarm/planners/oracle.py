"""Oracle references for the search study: who could meet a survivor, and how soon.

Knowing every survivor's true path (a `Track`), these answer what a planner
cannot know: the earliest time a UAV flying straight at constant speed could
come within its detection radius of a survivor (`intercept`), a lower bound on
any strategy's time to find each survivor (`bound`), and a greedy
soonest-intercept assignment of UAVs to survivors under endurance (`oracle`).

A UAV leaving `s` at t0 at speed v can be anywhere within v (t - t0) of `s` at
t, so it can see a survivor at p(t) iff |p(t) - s| <= r + v (t - t0). On each
linear piece of the path that is a quadratic inequality in t, solved exactly;
all pieces of all paths are solved at once with numpy, and the first time is the
minimum over the pieces. Nothing assumes the UAV outruns the survivor: a faster
survivor may pass within reach for a while and then escape, and every piece is
checked. Pure: numpy only, no I/O, no clock.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from swarm.space.motion import Point, Track

__all__ = ["OracleResult", "OracleUav", "bound", "intercept", "oracle", "where_met"]


@dataclass(frozen=True)
class _Legs:
    """Every leg of some paths as one table, so one numpy pass solves them all.

    A path of n points has its stationary lead-in (-inf, t_0], its moving legs
    [t_k, t_k+1] of positive duration, and its stationary tail [t_n-1, inf).
    Leg k runs over [lo, hi] at (x + vx (t - t), y + vy (t - t)): the same
    arithmetic as `Track.at`. `first` indexes each path's first leg.
    """

    lo: NDArray[np.float64]
    hi: NDArray[np.float64]
    t: NDArray[np.float64]
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    vx: NDArray[np.float64]
    vy: NDArray[np.float64]
    first: NDArray[np.intp]


def _legs(paths: Sequence[Track]) -> _Legs:
    """The legs table of `paths`, in order (at least one path)."""
    cols: list[list[NDArray[np.float64]]] = [[] for _ in range(7)]
    first = np.zeros(len(paths), dtype=np.intp)
    m = 0
    for i, path in enumerate(paths):
        ts, pts = path.arrays
        dt = np.diff(ts)
        keep = dt > 0  # a zero-length interval is a jump, not a leg
        dx, dy = np.diff(pts[:, 0])[keep], np.diff(pts[:, 1])[keep]
        d = dt[keep]
        t0s = ts[:-1][keep]
        inf, zero = np.array([np.inf]), np.zeros(1)
        t_a, t_b = ts[:1], ts[-1:]
        cols[0].append(np.concatenate([-inf, t0s, t_b]))
        cols[1].append(np.concatenate([t_a, ts[1:][keep], inf]))
        cols[2].append(np.concatenate([t_a, t0s, t_b]))
        cols[3].append(np.concatenate([pts[:1, 0], pts[:-1, 0][keep], pts[-1:, 0]]))
        cols[4].append(np.concatenate([pts[:1, 1], pts[:-1, 1][keep], pts[-1:, 1]]))
        cols[5].append(np.concatenate([zero, dx / d, zero]))
        cols[6].append(np.concatenate([zero, dy / d, zero]))
        first[i] = m
        m += len(d) + 2
    lo, hi, t, x, y, vx, vy = (np.concatenate(c) for c in cols)
    return _Legs(lo, hi, t, x, y, vx, vy, first)


def _first_times(
    legs: _Legs, start: Point, t0: float, speed: float, radius: float, t_max: float
) -> NDArray[np.float64]:
    """Per path of `legs`, the earliest t in [t0, t_max] with
    |p(t) - start| <= radius + speed (t - t0), or inf.

    On a leg, with tau = t - a from the piece's start a, q = p(a) - start and
    g = radius + speed (a - t0): |q + w tau|^2 - (g + speed tau)^2 = A tau^2 + B tau + C.
    If C <= 0 the piece starts in reach; otherwise its first root, in the form
    that does not cancel: 2C / (sqrt(D) - B) for B <= 0, (-B - sqrt(D)) / 2A for
    B > 0 and A < 0 (with B > 0 and A >= 0 both roots are negative: no reach).
    """
    a = np.maximum(legs.lo, t0)
    e = np.minimum(legs.hi, t_max)
    qx = legs.x + legs.vx * (a - legs.t) - start[0]
    qy = legs.y + legs.vy * (a - legs.t) - start[1]
    g = radius + speed * (a - t0)
    aa = legs.vx * legs.vx + legs.vy * legs.vy - speed * speed
    bb = 2.0 * (qx * legs.vx + qy * legs.vy - g * speed)
    cc = qx * qx + qy * qy - g * g
    disc = bb * bb - 4.0 * aa * cc
    root = np.sqrt(np.maximum(disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        rising = np.where(root - bb > 0.0, 2.0 * cc / (root - bb), np.inf)
        falling = np.where(aa < 0.0, (-bb - root) / (2.0 * aa), np.inf)
    tau = np.where(bb <= 0.0, rising, falling)
    tau = np.where(disc < 0.0, np.inf, tau)
    tau = np.where(cc <= 0.0, 0.0, tau)
    ok = (a <= e) & (tau <= e - a)
    t = np.where(ok, np.minimum(a + tau, e), np.inf)
    return np.minimum.reduceat(t, legs.first)


def _check(speed: float, radius: float) -> None:
    if not speed >= 0.0:
        raise ValueError(f"speed must be >= 0, got {speed}")
    if not radius >= 0.0:
        raise ValueError(f"radius must be >= 0, got {radius}")


def intercept(
    start: Point, t0: float, speed: float, path: Track, radius: float, t_max: float
) -> float:
    """The earliest t in [t0, t_max] at which a UAV leaving `start` at t0 at `speed`
    could be within `radius` of a survivor on `path`, or inf.

    That is the smallest t with |path(t) - start| - radius <= speed (t - t0), exact per
    piece of the path (no sampling), whether or not the survivor is the faster.
    """
    _check(speed, radius)
    if not t_max >= t0:
        return math.inf
    return float(_first_times(_legs([path]), start, t0, speed, radius, t_max)[0])


def where_met(start: Point, t0: float, speed: float, path: Track, t: float) -> Point:
    """Where a UAV that left `start` at t0 is at time t when it flew straight at the
    survivor's position path(t): min(speed (t - t0), |path(t) - start|) along that line.

    At t = `intercept(...)` that point is within the radius of the survivor.
    """
    px, py = path.at(t)
    dx, dy = px - start[0], py - start[1]
    d = math.hypot(dx, dy)
    go = max(speed * (t - t0), 0.0)
    if go >= d:
        return (px, py)
    return (start[0] + dx * (go / d), start[1] + dy * (go / d))


def bound(
    homes: Sequence[tuple[Point, float, float]], paths: Mapping[str, Track], t_max: float
) -> dict[str, float]:
    """Per survivor, the earliest time any UAV could meet it flying straight from its
    home from t = 0, knowing its true path (inf if none by t_max).

    homes are (home, speed, radius) per UAV. Each survivor is taken alone, with every
    UAV free for it: no strategy can find it sooner, so this is a true lower bound.
    """
    ids = list(paths)
    if not ids:
        return {}
    best = np.full(len(ids), np.inf)
    if t_max >= 0.0:
        legs = _legs([paths[i] for i in ids])
        for home, speed, radius in homes:
            _check(speed, radius)
            best = np.minimum(best, _first_times(legs, home, 0.0, speed, radius, t_max))
    return dict(zip(ids, best.tolist(), strict=True))


@dataclass(frozen=True)
class OracleUav:
    """A UAV for `oracle`: home (m), speed (m/s), detection radius (m), endurance (s)."""

    home: Point
    speed: float
    radius: float
    endurance: float

    def __post_init__(self) -> None:
        _check(self.speed, self.radius)
        if not self.speed > 0.0:
            raise ValueError(f"an oracle UAV needs a speed > 0 to fly home, got {self.speed}")
        if not self.endurance >= 0.0:
            raise ValueError(f"endurance must be >= 0, got {self.endurance}")


@dataclass(frozen=True)
class OracleResult:
    """`oracle`'s outcome: survivor -> time met (the unfound are absent), in the order
    found, and the metres each UAV flew, its final flight home included."""

    found: dict[str, float]
    distance: list[float]


def oracle(
    uavs: Sequence[OracleUav], paths: Mapping[str, Track], t_max: float, reserve: float = 0.0
) -> OracleResult:
    """A greedy soonest-intercept assignment of UAVs to survivors whose paths it knows.

    A reference, not an optimum (a cleverer order can find more, or sooner). Each UAV is
    at a position, free from a time (home, 0). Repeatedly, over every (UAV, unfound
    survivor) pair, take the intercept from the UAV's position at its free time; a pair is
    feasible if that is <= t_max and the UAV, at `where_met`, could still fly home within
    endurance * (1 - reserve). The feasible pair with the soonest intercept (ties: lower
    UAV index, then lower survivor id) finds its survivor then; that UAV is at the meeting
    point from then. When no pair is feasible, every UAV flies home.

    Only a pair's earliest meeting is considered: a later one, nearer home, is not.
    Intercepts are kept per pair and only the moved UAV's are recomputed, as the others'
    positions, free times and the paths are unchanged.
    """
    if not 0.0 <= reserve < 1.0:
        raise ValueError(f"reserve must be in [0, 1), got {reserve}")
    ids = sorted(paths)
    pos = [(float(u.home[0]), float(u.home[1])) for u in uavs]
    distance = [0.0] * len(uavs)
    found: dict[str, float] = {}
    if ids and uavs:
        tracks = [paths[i] for i in ids]
        legs = _legs(tracks)
        free = [0.0] * len(uavs)
        budget = [u.endurance * (1.0 - reserve) for u in uavs]
        open_ = np.ones(len(ids), dtype=bool)
        times = np.full((len(uavs), len(ids)), np.inf)
        met: list[list[Point | None]] = [[None] * len(ids) for _ in uavs]

        def refresh(k: int) -> None:
            """UAV k's feasible intercepts, from where it is when it is free."""
            u = uavs[k]
            horizon = min(t_max, budget[k])  # meeting later leaves no time to fly home
            row = times[k]
            row[:] = np.inf
            if horizon < free[k]:
                return
            ts = _first_times(legs, pos[k], free[k], u.speed, u.radius, horizon)
            for j in np.flatnonzero(open_ & np.isfinite(ts)).tolist():
                t = float(ts[j])
                p = where_met(pos[k], free[k], u.speed, tracks[j], t)
                back = math.hypot(p[0] - u.home[0], p[1] - u.home[1]) / u.speed
                if t + back <= budget[k]:
                    row[j] = t
                    met[k][j] = p

        for k in range(len(uavs)):
            refresh(k)
        while True:
            k, j = divmod(int(np.argmin(times)), len(ids))  # row-major: the tie order
            t = float(times[k, j])
            if not math.isfinite(t):
                break
            p = met[k][j]
            assert p is not None
            found[ids[j]] = t
            distance[k] += math.hypot(p[0] - pos[k][0], p[1] - pos[k][1])
            pos[k], free[k] = p, t
            open_[j] = False
            times[:, j] = np.inf
            refresh(k)
    for k, u in enumerate(uavs):
        distance[k] += math.hypot(pos[k][0] - u.home[0], pos[k][1] - u.home[1])
    return OracleResult(found=found, distance=distance)
