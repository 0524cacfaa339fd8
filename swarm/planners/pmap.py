"""Probability-map search (`pmap`): a particle cloud per alerted survivor, Bayes on "not
found", and a receding-horizon path that gains the most detection probability per second.

Why particles, not a grid: our survivors keep one heading and speed until the area's
edge stops them, so a survivor's state is (x, y, heading, speed), not (x, y). A 2-D grid
cannot carry that memory (a grid convolution spreads mass in every direction at every
step); a particle carries it exactly, its motion is the survivors' own model (straight,
stopping at the edge, with the random-walk turns when the scenario has them), and the
"not found" update is exact along the continuous flight path, so no crossing between
grid cells or ticks is missed.

A cloud is seeded from an alert with a generator derived from the alert alone, so every
UAV that hears the alert holds the same cloud; each applies its own flight and its
peers' published plans to it, so no UAV searches mass another has just searched.

Weights are not renormalised: `mass` is the prior probability the survivor is still
where the model allows and nobody has looked. Normalised, it is the posterior.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from schemas.messages import Alert
from swarm.space.grid import Cell, Grid
from swarm.space.motion import Track

Point = tuple[float, float]
Floats = NDArray[np.float64]


@dataclass(frozen=True)
class Model:
    """The survivor motion a UAV assumes: the scenario's bounds, never one survivor's truth."""

    width: float
    height: float
    speed_max: float
    turn_deg: float = 0.0
    turn_every: float = 10.0


@dataclass(frozen=True)
class Params:
    """Tuning of the strategy; the defaults are what `swarm bench search` measures."""

    particles: int = 1000
    # Cells in the planned horizon, and how many of them are flown before re-planning.
    horizon: int = 16
    commit: int = 8
    # Probability that the camera sees a survivor inside the footprint.
    pd: float = 1.0
    # Floors on the observers' noise: a cloud on one exact ray would ignore rounding.
    min_pos_sd: float = 2.0
    min_heading_sd_deg: float = 2.0
    # Widen when less than this of a cloud's prior mass is left; each round widens more.
    low_mass: float = 0.02
    widen_heading_deg: float = 30.0
    widen_speed: float = 0.25
    # A UAV whose own cells hold at least this share of the mass left joins the search.
    engage_share: float = 0.1
    # How often a UAV not searching looks at whether the mass has come into its cells, s.
    check_s: float = 15.0
    # Search the prior of the unreported survivors (observers' silence and every sweep
    # update it) instead of sweeping before the first alert.
    prior: bool = True
    prior_particles: int = 1000
    prior_commit: int = 24
    # A report in a new cell re-plans at most this often; repeats (an observer reports
    # every second while it sees the survivor) are taken in at most every fuse_s.
    refresh_s: float = 5.0
    fuse_s: float = 3.0
    # Seconds of the first sweep before the prior takes over the search.
    prior_after_s: float = 60.0
    # Plan on the prior's 3 x 3 mean: a count of a few particles per cell would send the UAV
    # hopping between lucky cells.
    smooth: bool = True


def _legs(
    xy: Floats, heading: Floats, speed: Floats, t: float, model: Model
) -> tuple[Floats, Floats]:
    """Velocity (n x 2) of straight legs from xy at t, and when each stops at the edge."""
    v = np.stack([speed * np.cos(heading), speed * np.sin(heading)], axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        lim = np.where(v > 0, (np.array([model.width, model.height]) - xy) / v, -xy / v)
    lim = np.where(v == 0, np.inf, lim)
    return v, t + np.maximum(lim.min(axis=1), 0.0)


@dataclass
class Cloud:
    """Particles of one survivor: straight legs from `xy0` at `t0` with velocity `v`, each
    stopping for good at `t_stop` (the edge); `w` is each particle's prior mass left, and
    `t` how far the flights applied to it reach."""

    survivor: str
    # The alert it was seeded from; None for the prior of survivors nobody has reported.
    alert: Alert | None
    t: float
    t0: float
    xy0: Floats
    v: Floats
    t_stop: Floats
    heading: Floats
    w: Floats
    rng: np.random.Generator
    round: int = 0
    next_turn: float = math.inf
    # The t_seen of the last report taken in, and of the last that changed the plan.
    heard: float = -math.inf
    planned: float = -math.inf
    # For a prior: the observers whose silence counts, and when each particle would be seen.
    watch: Floats | None = None
    seen_at: Floats | None = None

    @classmethod
    def make(
        cls,
        survivor: str,
        alert: Alert | None,
        t: float,
        xy: Floats,
        heading: Floats,
        speed: Floats,
        rng: np.random.Generator,
        model: Model,
        round_: int = 0,
    ) -> Cloud:
        v, t_stop = _legs(xy, heading, speed, t, model)
        turn = t + model.turn_every if model.turn_deg > 0 else math.inf
        return cls(
            survivor, alert, t, t, xy, v, t_stop, heading, np.ones(len(xy)), rng, round_, turn
        )

    @property
    def mass(self) -> float:
        """Prior probability not yet searched away (1 at seeding)."""
        return float(self.w.sum()) / len(self.w)

    def at(self, t: float) -> Floats:
        """Positions at t >= t0 on the current legs (a turning model's next turns left out:
        their mean is 0)."""
        dt = np.minimum(self.t_stop, t) - self.t0
        return self.xy0 + self.v * np.maximum(dt, 0.0)[:, None]

    @property
    def xy(self) -> Floats:
        return self.at(self.t)


def _rng(alert: Alert, round_: int) -> np.random.Generator:
    """A generator every UAV derives the same from the same alert."""
    key = f"{alert.survivor}|{alert.t_seen!r}|{alert.lkp[0]!r}|{alert.lkp[1]!r}|{round_}"
    return np.random.default_rng(zlib.crc32(key.encode()))


def seed(
    alert: Alert,
    model: Model,
    noise_m: float,
    noise_deg: float,
    params: Params = Params(),
    round_: int = 0,
) -> Cloud:
    """Particles at the alert's LKP and t_seen, spread by the observer's noise; speeds
    uniform in [0, speed_max]. Round k > 0 widens heading and speed for a missed survivor;
    from the fourth round on, headings are uniform."""
    n = params.particles
    rng = _rng(alert, round_)
    pos_sd = max(noise_m, params.min_pos_sd)
    head_sd = math.radians(
        max(noise_deg, params.min_heading_sd_deg) + round_ * params.widen_heading_deg
    )
    xy = np.asarray(alert.lkp, dtype=np.float64) + rng.normal(0.0, pos_sd, (n, 2))
    xy = np.clip(xy, 0.0, [model.width, model.height])
    if round_ >= 4:
        heading = rng.uniform(-math.pi, math.pi, n)
    else:
        heading = alert.heading + rng.normal(0.0, head_sd, n)
    speed = rng.uniform(0.0, model.speed_max * (1.0 + round_ * params.widen_speed), n)
    c = Cloud.make(alert.survivor, alert, alert.t_seen, xy, heading, speed, rng, model, round_)
    c.heard = c.planned = alert.t_seen
    return c


def report(c: Cloud, alert: Alert, noise_m: float, noise_deg: float, model: Model,
           params: Params = Params()) -> bool:  # fmt: skip
    """Bayes on a new report of the same survivor: weight each particle by how likely the
    observer's position and heading are from it, then resample if few carry the weight.
    False if the cloud cannot explain the report (then seed a new one)."""
    sd = max(noise_m, params.min_pos_sd)
    hsd = math.radians(max(noise_deg, params.min_heading_sd_deg))
    d = c.at(alert.t_seen) - np.asarray(alert.lkp)
    # A von Mises kernel in the heading (its normal limit for small spreads), no wrapping.
    turn = np.cos(c.heading - alert.heading) - 1.0
    like = np.exp(turn / (hsd * hsd) - 0.5 * (d * d).sum(axis=1) / (sd * sd))
    w = c.w * like
    total = float(w.sum())
    if not total > 1e-9 * max(float(c.w.sum()), 1e-300):
        return False
    n = len(w)
    w *= n / total  # seen just now: whatever was searched away, it is among these
    c.alert = alert
    if (w.sum() ** 2) / (w * w).sum() >= n / 4:
        c.w = w
        return True
    # Systematic resampling, jittered by a tenth of the report's spread.
    idx = np.searchsorted(np.cumsum(w), (c.rng.random() + np.arange(n)) * (w.sum() / n))
    idx = np.minimum(idx, n - 1)
    xy = c.at(c.t)[idx] + c.rng.normal(0.0, 0.1 * sd, (n, 2))
    xy = np.clip(xy, 0.0, [model.width, model.height])
    heading = c.heading[idx] + c.rng.normal(0.0, 0.1 * hsd, n)
    speed = np.hypot(c.v[idx, 0], c.v[idx, 1])
    walking = speed > 0
    speed = np.where(
        walking, np.clip(speed + c.rng.normal(0.0, 0.02 * model.speed_max, n), 0.0, None), 0.0
    )
    c.xy0, c.t0, c.heading = xy, c.t, heading
    c.v, c.t_stop = _legs(xy, heading, speed, c.t, model)
    c.w = np.ones(n)
    return True


def seed_prior(
    model: Model, n: int, watch: Floats | None = None, t: float = 0.0, key: int = 0
) -> Cloud:
    """The mission's prior for survivors nobody has reported yet: anywhere in the area,
    any heading, any speed up to the bound; the observers in `watch` have not seen them."""
    rng = np.random.default_rng(key)
    xy = rng.uniform((0.0, 0.0), (model.width, model.height), (n, 2))
    heading = rng.uniform(-math.pi, math.pi, n)
    speed = rng.uniform(0.0, model.speed_max, n)
    c = Cloud.make("", None, t, xy, heading, speed, rng, model)
    if watch is not None and len(watch):
        c.watch = watch
        c.seen_at = first_sighting(c, watch)
        c.w[c.seen_at <= t] = 0.0
    return c


def propagate(c: Cloud, t: float, model: Model) -> None:
    """Move the cloud forward to t with the survivors' own motion model (in place): at each
    turn of a turning model, the particles still walking take new headings."""
    while c.next_turn <= t:
        tn = c.next_turn
        xy = c.at(tn)
        walking = c.t_stop > tn
        c.heading = c.heading + c.rng.normal(0.0, math.radians(model.turn_deg), len(c.w))
        speed = np.where(walking, np.hypot(c.v[:, 0], c.v[:, 1]), 0.0)
        c.xy0, c.t0 = xy, tn
        c.v, c.t_stop = _legs(xy, c.heading, speed, tn, model)
        c.next_turn = tn + model.turn_every
        if c.watch is not None and c.seen_at is not None:
            c.seen_at = np.minimum(c.seen_at, first_sighting(c, c.watch, c.next_turn))
    c.t = max(c.t, t)


# Particles are placed exactly this often while a flight is applied; in between they move
# along the chord: exact unless it turned or stopped at the edge in between.
# A prior is spread over the whole area and never needs the precision: 24 s.
CHUNK_S = 6.0
PRIOR_CHUNK_S = 24.0


def observe(
    c: Cloud, tracks: Sequence[Track], t1: float, radius: float, model: Model, pd: float
) -> None:
    """Bayes on "not found": fly `tracks` from c.t to t1; every particle one of them passed
    within `radius` of keeps 1 - pd of its weight (one look per call: a pass split across
    calls a few seconds apart counts twice); a prior's particles an observer would have
    seen by t1 are gone. The cloud ends at t1."""
    t0 = c.t
    if t1 <= t0:
        return
    keep = 1.0 - pd
    r2 = radius * radius
    chunk = CHUNK_S if c.alert is not None else PRIOR_CHUNK_S
    margin = radius + model.speed_max * chunk + 1e-6
    n_chunks = max(1, math.ceil((t1 - t0) / chunk - 1e-9))
    edges = [t0 + (t1 - t0) * k / n_chunks for k in range(n_chunks + 1)]
    qb = c.xy
    seen_any = np.zeros(len(c.w), dtype=bool)
    for ca, cb in zip(edges[:-1], edges[1:], strict=False):
        qa = qb
        propagate(c, cb, model)
        qb = c.xy
        for tr in tracks:
            ts = [ca, *tr.inside(ca, cb), cb]
            pts = np.array([tr.at(x) for x in ts])
            lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
            x, y = qa[:, 0], qa[:, 1]
            cand = np.flatnonzero((x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1]))
            if not len(cand):
                continue
            f = (np.asarray(ts) - ca) / (cb - ca)
            a0, step = qa[cand], qb[cand] - qa[cand]
            rel = pts[:, None, :] - (a0[None] + f[:, None, None] * step[None])
            start_, d = rel[:-1], rel[1:] - rel[:-1]
            dd = (d * d).sum(axis=-1)
            with np.errstate(divide="ignore", invalid="ignore"):
                u = np.where(dd > 0, np.clip(-(start_ * d).sum(axis=-1) / dd, 0.0, 1.0), 0.0)
            e = start_ + u[..., None] * d
            seen_any[cand[((e * e).sum(axis=-1) <= r2).any(axis=0)]] = True
    c.w[seen_any] *= keep
    if c.seen_at is not None:
        c.w[c.seen_at <= t1] = 0.0


def first_sighting(c: Cloud, watch: Floats, until: float = math.inf) -> Floats:
    """When each particle still carrying weight, on its current leg from `c.t0`, first comes
    within an observer's radius (`watch`: k x 3 of x, y, radius) before `until`; inf if
    not."""
    out = np.full(len(c.w), np.inf)
    live = np.flatnonzero(c.w > 0)
    if not len(live) or not len(watch):
        return out
    xy0, v = c.xy0[live], c.v[live]
    span = np.minimum(c.t_stop[live], until) - c.t0
    vv = (v * v).sum(axis=1)
    px = xy0[None, :, 0] - watch[:, 0, None]
    py = xy0[None, :, 1] - watch[:, 1, None]
    # Only a path whose line passes within the radius can enter the circle.
    cross = px * v[None, :, 1] - py * v[None, :, 0]
    r2 = (watch[:, 2] ** 2)[:, None]
    k, n = np.nonzero(cross * cross <= r2 * vv[None, :])
    px, py, vx, vy, w2 = px[k, n], py[k, n], v[n, 0], v[n, 1], vv[n]
    c0 = px * px + py * py - r2[k, 0]
    b = px * vx + py * vy
    disc = b * b - w2 * c0
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.where(c0 <= 0, 0.0, (-b - np.sqrt(np.maximum(disc, 0.0))) / w2)
    ok = (c0 <= 0) | ((disc >= 0) & (w2 > 0) & (tau >= 0) & (tau <= span[n]))
    best = np.full(len(live), np.inf)
    np.minimum.at(best, n[ok], tau[ok])
    out[live] = c.t0 + best
    return out


def observe_cells(
    c: Cloud,
    grid: Grid,
    covered_at: NDArray[np.float64],
    model: Model,
    pd: float,
    bin_s: float = 10.0,
) -> None:
    """Bayes on "not found" from a coverage map (cell -> last time wholly seen): for a
    re-seeded cloud, whose past flights are known only as covered cells."""
    ii, jj = np.nonzero(np.isfinite(covered_at) & (covered_at >= c.t))
    if not len(ii):
        return
    when = covered_at[ii, jj]
    flat = ii * grid.ny + jj
    edges = np.unique(np.ceil(when / bin_s) * bin_s)
    for e in edges:
        propagate(c, float(e), model)
        cells = flat[(when > e - bin_s) & (when <= e)]
        mask = np.zeros(grid.nx * grid.ny, dtype=bool)
        mask[cells] = True
        xy = c.xy
        c.w[mask[_flat_cells(grid, xy[:, 0], xy[:, 1])]] *= 1.0 - pd


def _flat_cells(grid: Grid, x: Floats, y: Floats) -> NDArray[np.int64]:
    """The flat cell index (i * ny + j) of each point."""
    inv = 1.0 / grid.cell
    i = np.minimum(np.maximum(x * inv, 0.0).astype(np.int64), grid.nx - 1)
    j = np.minimum(np.maximum(y * inv, 0.0).astype(np.int64), grid.ny - 1)
    return np.asarray(i * grid.ny + j, dtype=np.int64)


def mass_map(clouds: Sequence[Cloud], grid: Grid, t: float) -> Floats:
    """Expected prior mass per cell at time t >= each cloud's, shape (nx, ny)."""
    m = np.zeros(grid.nx * grid.ny)
    for c in clouds:
        xy = c.at(max(t, c.t))
        m += np.bincount(_flat_cells(grid, xy[:, 0], xy[:, 1]), c.w, grid.nx * grid.ny) / len(c.w)
    return m.reshape(grid.shape)


@dataclass(frozen=True)
class PathPlan:
    """The planned cells, their expected arrival times, and the mass each is expected to gain."""

    cells: list[Cell]
    arrival: list[float]
    gain: list[float]


def _box_mean(m: Floats) -> Floats:
    """Each cell's mean over its 3 x 3 neighbourhood (fewer at the edges)."""
    p = np.pad(m, 1)
    n = np.pad(np.ones_like(m), 1)
    tot = sum(p[1 + di : p.shape[0] - 1 + di, 1 + dj : p.shape[1] - 1 + dj]
              for di in (-1, 0, 1) for dj in (-1, 0, 1))  # fmt: skip
    cnt = sum(n[1 + di : n.shape[0] - 1 + di, 1 + dj : n.shape[1] - 1 + dj]
              for di in (-1, 0, 1) for dj in (-1, 0, 1))  # fmt: skip
    return np.asarray(tot / cnt)


def _plan_map(
    mass: Floats, grid: Grid, start: Point, t: float, speed: float, horizon: int
) -> PathPlan:
    """`plan` on a map that holds still: the greedy steps over the cells with mass only."""
    out = PathPlan([], [], [])
    cand = np.flatnonzero(mass > 0)
    gain = mass[cand]
    cx, cy = grid.centers.reshape(-1, 2)[cand].T
    hx, hy, now = float(start[0]), float(start[1]), t
    cross = grid.cell / speed
    for _ in range(min(horizon, len(cand))):
        hop = np.hypot(cx - hx, cy - hy) / speed
        k = int(np.argmax(gain / (hop + cross)))
        if not gain[k] > 0.0:
            break
        best = int(cand[k])
        out.gain.append(float(gain[k]))
        gain[k] = 0.0
        out.cells.append((best // grid.ny, best % grid.ny))
        now += float(hop[k])
        out.arrival.append(now)
        hx, hy = float(cx[k]), float(cy[k])
    return out


def plan(
    clouds: Sequence[Cloud],
    grid: Grid,
    own: NDArray[np.bool_],
    start: Point,
    t: float,
    speed: float,
    model: Model,
    params: Params = Params(),
    steps: int | None = None,
) -> PathPlan:
    """A receding-horizon path of `steps` cells (default the horizon) over the own cells:
    greedily, the cell with the most mass per
    second of flight (getting there plus crossing it); what a chosen cell takes is not
    counted again. An alerted survivor's particles count where the UAV, flying straight,
    would first meet them; a prior is spread thin and slow, so its map is taken as it is now.
    """
    ncell = grid.nx * grid.ny
    own_flat = own.reshape(-1)
    prior = _prior_map(clouds, grid, own_flat, t, params.smooth)
    walkers = _walkers(clouds, speed)
    n_steps = params.horizon if steps is None else steps
    if not len(walkers.w):
        return _plan_map(prior, grid, start, t, speed, n_steps)
    out = PathPlan([], [], [])
    w = walkers.w
    centres = grid.centers.reshape(-1, 2)
    hx, hy = float(start[0]), float(start[1])
    now = t
    cross = grid.cell / speed
    for _ in range(n_steps):
        cell_of = _meeting_cells(walkers, grid, hx, hy, now)
        alerted = np.bincount(cell_of, w, ncell)
        alerted[~own_flat] = 0.0
        gain = prior + alerted
        cand = np.flatnonzero(gain > 0)
        if not len(cand):
            break
        hop = np.hypot(centres[cand, 0] - hx, centres[cand, 1] - hy) / speed
        k = int(np.argmax(gain[cand] / (hop + cross)))
        best = int(cand[k])
        out.gain.append(float(gain[best]))
        prior[best] = 0.0
        w = np.where(cell_of == best, 0.0, w)
        out.cells.append((best // grid.ny, best % grid.ny))
        now += float(hop[k])
        out.arrival.append(now)
        hx, hy = float(centres[best, 0]), float(centres[best, 1])
    return out


def _prior_map(
    clouds: Sequence[Cloud], grid: Grid, own_flat: NDArray[np.bool_], t: float, smooth: bool
) -> Floats:
    """The priors' (clouds of no alert) mass per cell at t, flat; with `smooth` each cell's
    3 x 3 mean; nothing outside the own cells."""
    ncell = grid.nx * grid.ny
    prior = np.zeros(ncell)
    for c in clouds:
        if c.alert is None and c.w.any():
            xy = c.at(t)
            prior += np.bincount(_flat_cells(grid, xy[:, 0], xy[:, 1]), c.w, ncell) / len(c.w)
    if smooth and prior.any():
        prior = _box_mean(prior.reshape(grid.shape)).reshape(-1)
    prior[~own_flat] = 0.0
    return prior


@dataclass(frozen=True)
class _Walkers:
    """The alerted clouds' live particles as flat arrays, for a UAV flying at `speed`."""

    x0: Floats
    y0: Floats
    vx: Floats
    vy: Floats
    # Where and when each stops (a standing one stops where it stands).
    sx: Floats
    sy: Floats
    t0: Floats
    t_stop: Floats
    # Weight over its cloud's size: mass, as `mass_map` counts it.
    w: Floats
    # speed^2 - |v|^2, and its inverse: the meeting time's quadratic.
    a: Floats
    inv_a: Floats


def _walkers(clouds: Sequence[Cloud], speed: float) -> _Walkers:
    """Every alerted cloud's particles of weight > 0, end to end."""
    parts = [(c, c.w > 0) for c in clouds if c.alert is not None]
    parts = [(c, k) for c, k in parts if k.any()]
    xy0 = np.concatenate([c.xy0[k] for c, k in parts]) if parts else np.zeros((0, 2))
    v = np.concatenate([c.v[k] for c, k in parts]) if parts else np.zeros((0, 2))
    t0 = np.concatenate([np.full(int(k.sum()), c.t0) for c, k in parts]) if parts else np.zeros(0)
    t_stop = np.concatenate([c.t_stop[k] for c, k in parts]) if parts else np.zeros(0)
    w = np.concatenate([c.w[k] / len(c.w) for c, k in parts]) if parts else np.zeros(0)
    vv = (v * v).sum(axis=1)
    walk = np.where(np.isfinite(t_stop), t_stop - t0, 0.0)  # a standing one never stops
    stop = xy0 + v * walk[:, None]
    a = speed * speed - vv
    return _Walkers(
        x0=np.ascontiguousarray(xy0[:, 0]),
        y0=np.ascontiguousarray(xy0[:, 1]),
        vx=np.ascontiguousarray(v[:, 0]),
        vy=np.ascontiguousarray(v[:, 1]),
        sx=np.ascontiguousarray(stop[:, 0]),
        sy=np.ascontiguousarray(stop[:, 1]),
        t0=t0,
        t_stop=t_stop,
        w=w,
        a=a,
        inv_a=1.0 / a,
    )


def _meeting_cells(p: _Walkers, grid: Grid, hx: float, hy: float, now: float) -> NDArray[np.int64]:
    """The flat cell where the UAV, flying straight from (hx, hy) at `now`, first meets
    each particle; where it stops, for one the UAV would reach only after it stopped."""
    dt = np.minimum(now, p.t_stop) - p.t0
    qx = p.x0 + p.vx * dt - hx
    qy = p.y0 + p.vy * dt - hy
    b = qx * p.vx + qy * p.vy
    tau = (b + np.sqrt(b * b + p.a * (qx * qx + qy * qy))) * p.inv_a
    late = tau > p.t_stop - now
    mx = np.where(late, p.sx, qx + (p.vx * tau + hx))
    my = np.where(late, p.sy, qy + (p.vy * tau + hy))
    return _flat_cells(grid, mx, my)
