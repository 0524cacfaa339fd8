"""The UAV's state machine: `step(state, inputs, t) -> (state, outputs)`, whatever its strategy.

Modes: `lawnmower` (sweep the own cell), `return` (fly home: after a find, the
paper's behaviour, or on a low battery), `resume` (sweep what is still
uncovered after a find or a search that ended) and `done` (nothing left to do:
hold, or landed at home), and the mode of a strategy's own searches (`wbe`,
`pmap`: `swarm.uav.search` says what a strategy decides). The state changes on
an alert, a detection, an exhausted plan, a new alive set, a peer's leave, a low
battery, or a hover (the process was stopped).

Nothing is given up while there is flight time: once the team is short of a
member (lost, or left on a low battery), nobody goes home after a find, and a
UAV at home takes off again for the cells that lost their UAV.

Time and messages come in as arguments; nothing here reads a clock or touches a
socket. `step` updates the state it is given in place (copying the grids every
step would cost the Monte-Carlo engine dearly) and returns that same object.
"""

from __future__ import annotations

import copy
import math
from bisect import bisect_left, bisect_right
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from functools import lru_cache
from itertools import chain
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from schemas.messages import (
    Alert,
    Coverage,
    Detection,
    Event,
    EventKind,
    Heartbeat,
    Leave,
    Message,
    MissionState,
    Mode,
    Partition,
    Plan,
    Pose,
    SurvivorState,
)
from schemas.scenario import Scenario, Strategy
from swarm.planners import lawnmower, pmap
from swarm.planners.partition import Capability, capability_of
from swarm.planners.partition import Partition as PartitionMap
from swarm.planners.partition import compute as compute_partition
from swarm.planners.routing import Obstacles, obstacles_of
from swarm.space.coverage import from_runs, mask_runs, swept_cells, swept_paths, to_runs
from swarm.space.grid import Cell, Grid, grid_of, uav_radius
from swarm.space.motion import Track, first_contact, passes, plan_track, stationary
from swarm.uav import camera
from swarm.uav.search import Search, search_of
from swarm.world.survivor import model_of, track_from_state

Point = tuple[float, float]


@dataclass(frozen=True)
class UavConfig:
    """What a UAV knows before take-off: itself, the grid and the roster's homes."""

    id: str
    home: Point
    speed: float
    altitude: float
    radius: float
    endurance: float
    after_find: Literal["resume", "return"]
    strategy: Strategy
    grid: Grid
    homes: Mapping[str, Point]
    # Flight time kept back for the way home, s.
    reserve: float = 0.0
    # The fastest a survivor may walk (the scenario's fastest), for pursuit rounds, m/s.
    survivor_speed: float = 1.0
    # For `pmap`: the survivor motion assumed, each observer's (position m, heading deg)
    # noise, and the strategy's tuning.
    model: pmap.Model | None = None
    observer_noise: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    pmap_params: pmap.Params = pmap.Params()
    # Observers (x, y, radius) and how many survivors are missing, for pmap's prior.
    observers: tuple[tuple[float, float, float], ...] = ()
    missing: int = 0
    # The roster's speeds and flight times, which weight the partition of a mixed team
    # (empty: plain Voronoi).
    capabilities: Mapping[str, Capability] = field(default_factory=dict)
    # The no-fly zones every leg goes around (None: none).
    obstacles: Obstacles | None = None
    # The chance that one pass over a survivor detects it, and the mission seed its
    # draws come from (`swarm.uav.camera`).
    pd: float = 1.0
    detection_seed: int = 0

    @classmethod
    def from_scenario(cls, scenario: Scenario, uav_id: str) -> UavConfig:
        spec = next(u for u in scenario.uavs if u.id == uav_id)
        grid = grid_of(scenario)
        pd = camera.pass_pd(scenario.detection, grid.cell)
        return cls(
            id=spec.id,
            home=spec.home,
            speed=spec.speed,
            altitude=spec.altitude,
            radius=uav_radius(spec),
            endurance=spec.endurance,
            after_find=spec.after_find,
            strategy=scenario.strategy,
            grid=grid,
            homes={u.id: u.home for u in scenario.uavs},
            reserve=spec.reserve * spec.endurance,
            survivor_speed=max((v.speed for v in scenario.survivors), default=1.0),
            model=survivor_model(scenario),
            observer_noise={o.id: (o.noise_m, o.noise_deg) for o in scenario.observers},
            observers=tuple((*o.position, o.radius) for o in scenario.observers if o.radius > 0),
            missing=len(scenario.survivors),
            capabilities={u.id: capability_of(u) for u in scenario.uavs},
            obstacles=obstacles_of(
                [z.outer for z in scenario.environment.no_fly],
                (0.0, 0.0, scenario.environment.width, scenario.environment.height),
            ),
            pd=pd,
            detection_seed=scenario.seed,
            # pmap's "not found" keeps 1 - pd of a swept particle's weight.
            pmap_params=pmap.Params(pd=pd) if pd < 1.0 else pmap.Params(),
        )


def survivor_model(scenario: Scenario) -> pmap.Model:
    """The motion a UAV may assume: the scenario's bounds (a Monte-Carlo table's speeds and
    turns count, so a trial's UAVs do not learn its drawn truth)."""
    m = model_of(scenario)
    env = scenario.environment
    return pmap.Model(env.width, env.height, m.speed_max, m.turn_deg, m.turn_every)


@dataclass(frozen=True)
class Inputs:
    """What arrived since the last step: bus messages and, if it changed, the alive set."""

    messages: Sequence[Message] = ()
    alive: frozenset[str] | None = None


@dataclass
class UavState:
    """Everything a UAV remembers. `step` updates it in place and returns it."""

    cfg: UavConfig
    t: float
    t0: float
    mode: Mode
    track: Track
    plan: Plan
    partition: PartitionMap
    own: frozenset[Cell]
    # When each cell was last swept (-inf: never) and which this UAV covered first: read
    # them through `covered_at` and `mine`, which sweep what was flown first.
    covered_raw: NDArray[np.float64]
    mine_raw: NDArray[np.bool_]
    alerts: dict[str, Alert] = field(default_factory=dict)
    spent: dict[str, float] = field(default_factory=dict)
    found: dict[str, Detection] = field(default_factory=dict)
    survivors: dict[str, Track] = field(default_factory=dict)
    target: str | None = None
    wbe_since: float = 0.0
    distance: float = 0.0
    plan_done: bool = False
    newly: set[Cell] = field(default_factory=set)
    contact: tuple[tuple[object, ...], float] | None = None
    # Who the team is: the last alive set heard, and who left it on purpose (self too).
    alive: frozenset[str] = frozenset()
    left: dict[str, Leave] = field(default_factory=dict)
    # Pursuit rounds flown per survivor (the first is the paper's WBE run in the own cell).
    rounds: dict[str, int] = field(default_factory=dict)
    flown_s: float = 0.0
    # When the strategy looks again by itself (`Search.decide(due=True)`; inf: never).
    search_due: float = math.inf
    # `pmap`: a particle cloud per alerted survivor still missing, and the peers' flight
    # plans (their sweeps update the clouds too).
    clouds: dict[str, pmap.Cloud] = field(default_factory=dict)
    peer_tracks: dict[str, Track] = field(default_factory=dict)
    # What was flown (track, from, to) and not yet swept for coverage: the cells come when
    # coverage is read (the same cells and times as sweeping every step).
    unswept: list[tuple[Track, float, float]] = field(default_factory=list)
    # No per-step Coverage (a peer batches from `mine`), so nothing is swept until read.
    lazy: bool = False
    # The first sweep's legs, shared by every copy of a remembered start (see `Starts`).
    legs: SharedLegs | None = None
    # A camera that can miss (pd < 1): the passes begun over each survivor so far, and
    # those under way at `t`.
    passes: dict[str, int] = field(default_factory=dict)
    in_pass: set[str] = field(default_factory=set)

    @property
    def position(self) -> Point:
        return self.track.at(self.t)

    @property
    def covered_at(self) -> NDArray[np.float64]:
        """When each cell was last swept (-inf: never), up to s.t."""
        if self.unswept:
            _sweep_flown(self)
        return self.covered_raw

    @property
    def mine(self) -> NDArray[np.bool_]:
        """The cells this UAV covered first: up to its last Coverage, or (lazy) up to s.t."""
        if self.lazy:
            if self.unswept:
                _sweep_flown(self)
            _fold_newly(self)
        return self.mine_raw

    def covered(self) -> set[Cell]:
        ii, jj = np.nonzero(np.isfinite(self.covered_at))
        return set(zip(ii.tolist(), jj.tolist(), strict=True))

    def covered_since(self, t: float) -> set[Cell]:
        # What was flown before t ends before t: it cannot make a cell covered since t.
        if self.unswept:
            _sweep_flown(self, since=t)
        ii, jj = np.nonzero(self.covered_raw >= t)
        return set(zip(ii.tolist(), jj.tolist(), strict=True))

    def own_uncovered(self) -> set[Cell]:
        arr = _cell_array(self.own)
        if not len(arr):
            return set()
        open_ = ~np.isfinite(self.covered_at[arr[:, 0], arr[:, 1]])
        return set(zip(arr[open_, 0].tolist(), arr[open_, 1].tolist(), strict=True))


@lru_cache(maxsize=64)
def _cell_array(cells: frozenset[Cell]) -> NDArray[np.int64]:
    """A cell set as a sorted (n, 2) array; partitions repeat, so this is remembered."""
    return np.array(sorted(cells), dtype=np.int64).reshape(-1, 2)


def _event(s: UavState, t: float, kind: EventKind, detail: str) -> Event:
    return Event(agent=s.cfg.id, t=t, kind=kind, detail=detail)


def _partition_msg(s: UavState, t: float) -> Partition:
    poly = s.partition.polygon(s.cfg.id)
    coords = (
        []
        if poly is None or poly.is_empty
        else [(float(x), float(y)) for x, y in poly.exterior.coords]
    )
    return Partition(
        uav=s.cfg.id,
        t=t,
        members=list(s.partition.members),
        version=s.partition.version,
        polygon=coords,
        cells=len(s.own),
    )


def _set_plan(
    s: UavState,
    t: float,
    mode: Mode,
    waypoints: list[Point],
    out: list[Message],
    target: str | None = None,
    lkp: Point | None = None,
    heading: float | None = None,
) -> None:
    _search(s).before_plan(s, t)
    start = s.track.at(t)
    if mode != s.mode:
        out.append(
            _event(s, t, "mode", f"{s.mode}->{mode}" + (f" target={target}" if target else ""))
        )
    s.mode = mode
    s.target = target
    if s.cfg.obstacles is not None:
        waypoints = s.cfg.obstacles.routed(start, waypoints)
    s.track = plan_track(start, t, waypoints, s.cfg.speed) if waypoints else stationary(start)
    s.plan_done = False
    if mode != "return":
        here = np.array([start, start])
        s.newly |= _mark_covered(s, swept_cells(s.cfg.grid, here, s.cfg.radius), t)
    s.plan = Plan(
        uav=s.cfg.id,
        t=t,
        mode=mode,
        start=start,
        t_start=t,
        speed=s.cfg.speed,
        waypoints=waypoints,
        target=target,
        lkp=lkp,
        heading=heading,
    )
    out.append(s.plan)


def _centres(s: UavState, cells: list[Cell]) -> list[Point]:
    if not cells:
        return []
    try:
        return list(map(_centre_table(s.cfg.grid).__getitem__, cells))
    except (KeyError, TypeError):  # a cell off the grid, or not a tuple
        flat = np.fromiter(chain.from_iterable(cells), dtype=np.int64, count=2 * len(cells))
        xs, ys = s.cfg.grid.centres_of(flat.reshape(-1, 2)).T.tolist()
        return list(zip(xs, ys, strict=True))


@lru_cache(maxsize=8)
def _centre_table(grid: Grid) -> dict[Cell, Point]:
    """Every cell's centre (as `Grid.centres_of` gives it), to look plans' waypoints up in."""
    ii, jj = np.meshgrid(np.arange(grid.nx), np.arange(grid.ny), indexing="ij")
    cells = np.stack([ii.ravel(), jj.ravel()], axis=1)
    xs, ys = grid.centres_of(cells).T.tolist()
    keys = zip(cells[:, 0].tolist(), cells[:, 1].tolist(), strict=True)
    return dict(zip(keys, zip(xs, ys, strict=True), strict=True))


def answers_at(s: UavState, p: Point) -> bool:
    """Whether an alert at `p` is this UAV's: its cell is one of the own cells, or, on a
    polygon area, a cell with nothing to search (a hole, a no-fly zone: a survivor may
    walk in) that the UAV's partition region holds."""
    grid = s.cfg.grid
    c = grid.cell_of(*p)
    if c in s.own:
        return True
    return (
        grid.free is not None
        and bool(s.own)
        and not grid.searchable[c]
        and s.partition.owner_of(c) == s.cfg.id
    )


def _search(s: UavState) -> Search:
    """The UAV's strategy."""
    return search_of(s.cfg.strategy)


def _sweep(s: UavState, t: float, mode: Mode, out: list[Message]) -> None:
    """Lawnmower (or resume) over the own cells not yet covered; when none are left, the
    strategy may search on for someone still missing, else done."""
    cells = lawnmower.plan(s.cfg.grid, s.own_uncovered(), s.track.at(t))
    if cells:
        _set_plan(s, t, mode, _centres(s, cells), out)
        return
    if not _search(s).pursue(s, t, out):
        _set_plan(s, t, "done", [], out)


def _short(s: UavState) -> bool:
    """Someone of the roster is out of the partition: cells have lost their UAV."""
    return len(s.partition.members) < len(s.cfg.homes)


def _may_go_home(s: UavState) -> bool:
    """The paper's return after a find, unless the team is short or an alert is open here."""
    return s.cfg.after_find == "return" and not _short(s) and not _search(s).keeps_searching(s)


def _mark_covered(s: UavState, cells: set[Cell], t: float) -> set[Cell]:
    # Sweeping what was flown first or after gives the same: times only go up (the later
    # wins) and a cell is new once either way; `newly` gets the union.
    at = s.covered_raw
    new = {c for c in cells if not math.isfinite(at[c])}
    for c in cells:
        if not at[c] >= t:
            at[c] = t
    return new


def _sweep_flown(s: UavState, since: float = -math.inf) -> None:
    """Sweep what was flown since the last read (the pieces that end at `since` or later; the
    others wait), all at once: each piece's cells get the time it ended, as
    `_mark_covered(swept_cells(path of the piece), its end)` piece by piece."""
    flown = [p for p in s.unswept if p[2] >= since]
    s.unswept = [p for p in s.unswept if p[2] < since] if len(flown) < len(s.unswept) else []
    grid, radius = s.cfg.grid, s.cfg.radius
    paths: list[NDArray[np.float64]] = []
    owner: list[int] = []
    known: list[tuple[int, NDArray[np.int64]]] = []
    for k, (tr, t0, t1) in enumerate(flown):
        legs = s.legs.of(tr, grid, radius) if s.legs is not None else None
        lo, hi = bisect_right(tr.times, t0), bisect_left(tr.times, t1)
        if legs is None or hi - lo < 2:
            paths.append(tr.path_between(t0, t1))
            owner.append(k)
            continue
        # The whole legs in between were swept once; only the two part legs are left.
        ptr, cells = legs
        known.append((k, cells[ptr[lo] : ptr[hi - 1]]))
        ends, pts = tr.at_many(np.array([t0, t1])), tr.arrays[1]
        paths += [np.stack([ends[0], pts[lo]]), np.stack([pts[hi - 1], ends[1]])]
        owner += [k, k]
    piece, flat = swept_paths(grid, paths, radius)
    piece = np.array(owner, dtype=np.int64)[piece]
    if known:
        piece = np.concatenate([piece, *(np.full(len(f), k, dtype=np.int64) for k, f in known)])
        flat = np.concatenate([flat, *(f for _, f in known)])
    if not len(flat):
        return
    at = s.covered_raw.reshape(-1)
    new = np.unique(flat[~np.isfinite(at[flat])])
    np.maximum.at(at, flat, np.array([t1 for _, _, t1 in flown])[piece])
    ny = s.cfg.grid.ny
    s.newly.update(zip((new // ny).tolist(), (new % ny).tolist(), strict=True))


_Legs = tuple[NDArray[np.int64], NDArray[np.int64]]


@dataclass(eq=False)
class SharedLegs:
    """The swept cells of each leg of the track that the copies of a remembered start
    share (their first sweep), swept on first use: leg j's cells are cells[ptr[j]:ptr[j+1]]."""

    track: Track
    grid: Grid
    radius: float
    swept: _Legs | None = None

    def of(self, tr: Track, grid: Grid, radius: float) -> _Legs | None:
        """The legs of `tr` if it is the shared track, swept the same way; else None."""
        if tr is not self.track or grid != self.grid or radius != self.radius:
            return None
        if self.swept is None:
            pts = tr.arrays[1]
            leg, cells = swept_paths(grid, [pts[j : j + 2] for j in range(len(pts) - 1)], radius)
            ptr = np.searchsorted(leg, np.arange(len(pts)))  # pairs come sorted by leg
            self.swept = (ptr, cells)
        return self.swept


def _fold_newly(s: UavState) -> None:
    """What this UAV newly covered, into `mine`."""
    if s.newly:
        ii, jj = zip(*s.newly, strict=True)
        s.mine_raw[ii, jj] = True
        s.newly = set()


def _landed(s: UavState) -> bool:
    """Done and at home: on the ground, spending no flight time."""
    return s.mode == "done" and math.dist(s.track.at(s.t), s.cfg.home) < 1e-6


def _advance(s: UavState, t1: float) -> None:
    """Fly the current plan from s.t to t1: distance, flight time and swept cells."""
    if t1 <= s.t:
        return
    if s.cfg.pd < 1.0:
        _count_passes(s, t1)
    if not _landed(s):
        s.flown_s += t1 - s.t
    tr = s.track
    if bisect_right(tr.times, s.t) >= bisect_left(tr.times, t1):
        # On one leg: the sum over the two-point path, without making it.
        (x0, y0), (x1, y1) = tr.at(s.t), tr.at(t1)
        s.distance += float(np.hypot(x1 - x0, y1 - y0))
    else:
        path = tr.path_between(s.t, t1)
        s.distance += float(np.hypot(*np.diff(path, axis=0).T).sum())
    if s.mode != "return":
        s.unswept.append((s.track, s.t, t1))  # swept when coverage is read
    s.t = t1


def _in_reach(s: UavState, me: Point, path: Track, t1: float) -> bool:
    """Whether the survivor on `path` could come under the footprint between s.t and t1:
    with 100 survivors most cannot (and a contact check per survivor per step was most
    of a big team's CPU)."""
    x, y = path.at(s.t)
    reach = s.cfg.radius + (s.cfg.speed + path.max_speed) * (t1 - s.t)
    return (x - me[0]) ** 2 + (y - me[1]) ** 2 <= reach * reach


def _next_detection(s: UavState, t1: float) -> tuple[float, str] | None:
    best: tuple[float, str] | None = None
    me = s.track.at(s.t)
    for sid, path in s.survivors.items():
        if sid in s.found or not _in_reach(s, me, path, t1):
            continue
        if s.cfg.pd < 1.0:
            tc = _next_seen(s, sid, path, t1)
        else:
            tc = first_contact(s.track, path, s.t, t1, s.cfg.radius)
        if tc is not None and (best is None or tc < best[0]):
            best = (tc, sid)
    return best


def _next_seen(s: UavState, sid: str, path: Track, t1: float) -> float | None:
    """The first pass over `sid` in [s.t, t1] whose draw detects it, or None."""
    begun, _ = passes(s.track, path, s.t, t1, s.cfg.radius, sid in s.in_pass)
    k = s.passes.get(sid, 0)
    for j, tc in enumerate(begun):
        if camera.detects(s.cfg.detection_seed, s.cfg.id, sid, k + j, s.cfg.pd):
            return tc
    return None


def _count_passes(s: UavState, t1: float) -> None:
    """Flying from s.t to t1 without a find: count the passes (all missed) begun."""
    me = s.track.at(s.t)
    for sid, path in s.survivors.items():
        if sid in s.found or (sid not in s.in_pass and not _in_reach(s, me, path, t1)):
            continue
        begun, inside = passes(s.track, path, s.t, t1, s.cfg.radius, sid in s.in_pass)
        if begun:
            s.passes[sid] = s.passes.get(sid, 0) + len(begun)
        if inside:
            s.in_pass.add(sid)
        else:
            s.in_pass.discard(sid)


def _on_find(s: UavState, t: float, sid: str, out: list[Message]) -> None:
    pos = s.survivors[sid].at(t)
    me = s.track.at(t)
    det = Detection(
        uav=s.cfg.id,
        t=t,
        survivor=sid,
        position=pos,
        t_seen=t,
        distance=math.hypot(pos[0] - me[0], pos[1] - me[1]),
    )
    s.found[sid] = det
    out.append(det)
    out.append(_event(s, t, "detection", f"survivor={sid} at ({pos[0]:.2f}, {pos[1]:.2f})"))
    search = _search(s)
    searching = search.searching(s)
    if searching and search.ends_search(s, sid):
        search.resolved(s, t, out, found_by_me=True)
    elif _may_go_home(s) and (searching or s.mode in ("lawnmower", "resume")):
        _set_plan(s, t, "return", [s.cfg.home], out)


def _on_plan_end(s: UavState, t: float, out: list[Message]) -> None:
    s.plan_done = True
    search = _search(s)
    if search.searching(s):
        search.go_on(s, t, out, "plan_end")
    elif s.mode in ("lawnmower", "resume"):
        _sweep(s, t, s.mode, out)
    elif s.mode == "return":
        _set_plan(s, t, "done", [], out)
    s.plan_done = not s.track.t_end > t


def _repartition(s: UavState, alive: frozenset[str], t: float, out: list[Message]) -> None:
    """Split the area among who is alive and has not left; take up what that changes."""
    s.alive = alive
    if s.cfg.id in s.left:
        return  # on the way home for good: the team's split is no longer ours
    homes = {u: s.cfg.homes[u] for u in alive if u in s.cfg.homes and u not in s.left}
    homes.setdefault(s.cfg.id, s.cfg.home)
    part = compute_partition(s.cfg.grid, homes, s.cfg.capabilities)
    if part.members == s.partition.members:
        return
    old = s.partition.members
    s.partition = part
    s.own = part.cells_of(s.cfg.id)
    out.append(
        _event(s, t, "repartition", f"{len(old)}->{len(part.members)} members {part.version}")
    )
    out.append(_partition_msg(s, t))
    s.peer_tracks = {u: tr for u, tr in s.peer_tracks.items() if u in part.members}
    search = _search(s)
    if search.searching(s):
        search.go_on(s, t, out, "team")
    elif s.mode in ("lawnmower", "resume", "done") or (s.mode == "return" and _short(s)):
        # A UAV that went home after its find flies again for cells that lost their UAV.
        _sweep(s, t, "resume" if s.mode in ("done", "return") else s.mode, out)


def _absorb(s: UavState, msg: Message) -> None:
    """Take in what a message tells; decisions come after."""
    match msg:
        case SurvivorState():
            # A state from a cache or a peer may come after a newer one: keep the newest.
            held = s.survivors.get(msg.survivor)
            if held is None or msg.t >= held.times[0]:
                s.survivors[msg.survivor] = track_from_state(
                    msg, s.cfg.grid.width, s.cfg.grid.height
                )
        case Alert():
            old = s.alerts.get(msg.survivor)
            if old is None or msg.t_seen > old.t_seen:
                s.alerts[msg.survivor] = msg
        case Detection():
            if msg.survivor not in s.found:
                s.found[msg.survivor] = msg
        case Plan() if msg.uav != s.cfg.id:
            _search(s).hears_plan(s, msg)
        case Leave() if msg.uav != s.cfg.id:
            s.left.setdefault(msg.uav, msg)
        case Coverage() if msg.uav != s.cfg.id:
            # Peers resend what they covered; keep the time we first heard of a cell.
            cells = {
                c
                for c in from_runs(msg.runs)
                if s.cfg.grid.contains(c) and not math.isfinite(s.covered_at[c])
            }
            _mark_covered(s, cells, msg.t)
        case MissionState() if msg.uav != s.cfg.id:
            # A peer's answer to our query after a change of the team: what it knows.
            known: list[Message] = [*msg.alerts, *msg.detections, *msg.survivors, *msg.left]
            for m in known:
                _absorb(s, m)
            _absorb(s, Coverage(uav=msg.uav, t=msg.t, runs=msg.covered))
        case _:
            pass


def init(
    cfg: UavConfig,
    t0: float,
    alive: frozenset[str] | None = None,
    prior: Sequence[Message] = (),
    lazy: bool = False,
    starts: Starts | None = None,
) -> tuple[UavState, list[Message]]:
    """A UAV at home at t0, sweeping its cell of the partition among `alive` (default: roster).

    `prior` is what peers told a (re)starting UAV: their alerts, finds, coverage and survivors.
    `lazy`: the caller takes no per-step Coverage (it reads `mine`), so what is flown is
    swept for coverage only when coverage is read. A start with no `prior` comes from
    `starts` if given: a copy of the start of the same configuration made before.
    """
    if prior or starts is None:
        s, out = _init(cfg, t0, alive, prior, lazy)
    else:
        s, out = starts.copy_of(cfg, t0, alive, lazy)
    _search(s).seed(s, t0)
    return s, out


@dataclass
class Starts:
    """Starts remembered across missions that start alike (Monte-Carlo trials, thousands
    of times): whoever runs them owns one, and the same configuration gets a copy of the
    same start, its first sweep's legs swept once for all of them. At most `limit` kept."""

    limit: int = 64
    kept: dict[tuple[object, ...], tuple[UavState, list[Message]]] = field(default_factory=dict)

    def copy_of(
        self, cfg: UavConfig, t0: float, alive: frozenset[str] | None, lazy: bool
    ) -> tuple[UavState, list[Message]]:
        """A fresh copy of the start of `cfg` (made now if not remembered), not yet seeded
        by its strategy (`Search.seed`)."""
        key = (_config_key(cfg), t0, alive, lazy)
        start = self.kept.get(key)
        if start is None:
            if len(self.kept) >= self.limit:
                self.kept.clear()
            state, out = _init(cfg, t0, alive, (), lazy)
            state.legs = SharedLegs(state.track, cfg.grid, cfg.radius)
            start = self.kept[key] = (state, out)
        state, out = start
        # A copy as deep as it must be: what nothing changes in place is shared.
        fresh = copy.copy(state)
        for name, value in vars(state).items():
            if not isinstance(value, _IMMUTABLE):
                setattr(fresh, name, copy.deepcopy(value))
        fresh.cfg = cfg
        return fresh, list(out)


# What a UAV state holds that nothing changes in place (a remembered start shares it;
# SharedLegs only fills in its memo).
_IMMUTABLE = (
    UavConfig,
    SharedLegs,
    Track,
    Plan,
    PartitionMap,
    frozenset,
    tuple,
    str,
    int,
    float,
    type(None),
)


# What a start does not depend on: the observers enter only pmap's prior, seeded after.
_NOT_IN_START = frozenset({"observers", "observer_noise", "detection_seed"})


def _config_key(cfg: UavConfig) -> tuple[object, ...]:
    """Every field of a configuration a start depends on, hashable (mappings as sorted
    pairs)."""
    return tuple(
        tuple(sorted(v.items())) if isinstance(v := getattr(cfg, f.name), Mapping) else v
        for f in fields(cfg)
        if f.name not in _NOT_IN_START
    )


def _init(
    cfg: UavConfig, t0: float, alive: frozenset[str] | None, prior: Sequence[Message], lazy: bool
) -> tuple[UavState, list[Message]]:
    members = alive if alive is not None else frozenset(cfg.homes)
    homes = {u: cfg.homes[u] for u in members if u in cfg.homes}
    part = compute_partition(cfg.grid, {**homes, cfg.id: cfg.home}, cfg.capabilities)
    hold = stationary(cfg.home)
    s = UavState(
        cfg=cfg,
        t=t0,
        t0=t0,
        mode="lawnmower",
        track=hold,
        plan=Plan(
            uav=cfg.id,
            t=t0,
            mode="lawnmower",
            start=cfg.home,
            t_start=t0,
            speed=cfg.speed,
            waypoints=[],
        ),
        partition=part,
        own=part.cells_of(cfg.id),
        covered_raw=np.full(cfg.grid.shape, -np.inf),
        mine_raw=np.zeros(cfg.grid.shape, dtype=bool),
        alive=members,
        lazy=lazy,
    )
    for msg in prior:
        if isinstance(msg, MissionState):
            known: list[Message] = [*msg.alerts, *msg.detections, *msg.survivors, *msg.left]
            for m in known:
                _absorb(s, m)
            _absorb(s, Coverage(uav=msg.uav, t=msg.t, runs=msg.covered))
        else:
            _absorb(s, msg)
    if s.left:  # peers that left before we started get no cell
        homes = {u: cfg.homes[u] for u in members if u in cfg.homes and u not in s.left}
        s.partition = compute_partition(cfg.grid, {**homes, cfg.id: cfg.home}, cfg.capabilities)
        s.own = s.partition.cells_of(cfg.id)
    out: list[Message] = [_partition_msg(s, t0)]
    _sweep(s, t0, "lawnmower", out)
    _search(s).decide(s, t0, out)
    _emit_coverage(s, t0, out)
    return s, out


# Slack (s of flight time beyond the way home and the reserve) at which a UAV turns home.
TURN_SLACK_S = 0.5


def _slack(s: UavState, t: float) -> float:
    """Flight time left at t (flying on from s.t) beyond the way home and the reserve."""
    flown = s.flown_s + (0.0 if _landed(s) else max(0.0, t - s.t))
    here, obstacles = s.track.at(t), s.cfg.obstacles
    way = math.dist(here, s.cfg.home) if obstacles is None else obstacles.length(here, s.cfg.home)
    home = way / s.cfg.speed
    return s.cfg.endurance - flown - home - s.cfg.reserve


def _battery_check(s: UavState) -> float:
    """When to look at the battery next: halfway to the earliest the slack can run out
    (it falls by at most 2 s per s, flight time and way home), or never (landed, leaving)."""
    if s.cfg.id in s.left or _landed(s):
        return math.inf
    slack = _slack(s, s.t)
    return s.t if slack <= TURN_SLACK_S else s.t + slack / 2.0


def _leave(s: UavState, t: float, out: list[Message]) -> None:
    """Low battery: say so, so the team re-partitions at once, and fly home for good."""
    msg = Leave(uav=s.cfg.id, t=t, battery=battery(s))
    s.left[s.cfg.id] = msg
    out.append(msg)
    s.own = frozenset()
    _set_plan(s, t, "return", [s.cfg.home], out)


def battery(s: UavState) -> float:
    """The fraction of the endurance not yet flown."""
    return min(1.0, max(0.0, 1.0 - s.flown_s / s.cfg.endurance))


def _fly_until(s: UavState, t: float, out: list[Message]) -> None:
    """Fly from s.t to t, handling detections, plan ends and a low battery the moment they
    happen."""
    while True:
        plan_end = s.track.t_end
        horizon = t if s.plan_done else min(t, max(plan_end, s.t))
        check = _battery_check(s)
        if check <= horizon:
            horizon = check
        if s.search_due <= horizon:
            horizon = s.search_due
        det = _next_detection(s, horizon)
        if det is not None:
            _advance(s, det[0])
            _on_find(s, det[0], det[1], out)
            continue
        _advance(s, horizon)
        if horizon >= check and _slack(s, horizon) <= TURN_SLACK_S:
            _leave(s, horizon, out)
            continue
        if horizon >= s.search_due:
            s.search_due = math.inf  # the strategy sets the next one if it is still due
            _search(s).decide(s, horizon, out, due=True)
            continue
        if not s.plan_done and horizon >= plan_end:
            _on_plan_end(s, horizon, out)
            _search(s).decide(s, horizon, out)
            continue
        if horizon >= t:
            break
    s.t = max(s.t, t)


def step(s: UavState, inputs: Inputs, t: float) -> tuple[UavState, list[Message]]:
    """Fly to time t, then take in what arrived at t and decide; return what to publish.

    Updates `s` in place and returns it.
    """
    out: list[Message] = []
    _fly_until(s, t, out)
    target_found_before = s.target is not None and s.target in s.found
    left = len(s.left)
    for msg in inputs.messages:
        _absorb(s, msg)
    if inputs.alive is not None or len(s.left) != left:
        _repartition(s, s.alive if inputs.alive is None else inputs.alive, t, out)
    search = _search(s)
    if (
        search.searching(s)
        and s.target is not None
        and s.target in s.found
        and not target_found_before
    ):
        out.append(_event(s, t, "target_found_by_peer", f"survivor={s.target}"))
        search.resolved(s, t, out, found_by_me=False)
    search.decide(s, t, out)
    if s.track.t_end <= t and not s.plan_done:
        _fly_until(s, t, out)
    _emit_coverage(s, t, out)
    return s, out


def hover(s: UavState, t: float) -> list[Message]:
    """The UAV could not act from s.t to t (its process was stopped): it hovered where it
    was, covering nothing and spending flight time, and now goes on from there."""
    out: list[Message] = []
    if t <= s.t:
        return out
    here = s.track.at(s.t)
    if not _landed(s):
        s.flown_s += t - s.t
    held = t - s.t
    s.track = stationary(here)
    s.t = t
    out.append(_event(s, t, "hover", f"held {held:.1f}s at ({here[0]:.2f}, {here[1]:.2f})"))
    if s.mode in ("lawnmower", "resume"):
        _sweep(s, t, s.mode, out)
    elif (search := _search(s)).searching(s):
        search.go_on(s, t, out, "hover")
    elif s.mode == "return":
        _set_plan(s, t, "return", [s.cfg.home], out)
    _emit_coverage(s, t, out)
    return out


def _emit_coverage(s: UavState, t: float, out: list[Message]) -> None:
    """What this UAV newly covered since the last step: one Coverage, and into `mine`.

    Lazy, nobody takes it: what was flown is swept when coverage is read."""
    if s.lazy:
        return
    if s.unswept:
        _sweep_flown(s)
    if s.newly:
        out.append(Coverage(uav=s.cfg.id, t=t, runs=to_runs(s.newly)))
        _fold_newly(s)


def next_wakeup(s: UavState) -> float:
    """The next sim time at which the UAV changes by itself, or inf.

    That is when its plan ends or when it first sees a survivor it knows of; between
    now and then a step with no messages would only fly. The contact time is cached
    in `s.contact` (the one write) until the plan or the known survivors change.
    """
    end = s.track.t_end if not s.plan_done and s.track.t_end > s.t else math.inf
    end = min(end, _battery_check(s), s.search_due)
    key = (len(s.found), s.track, *s.survivors.values())
    old = s.contact
    fresh = (
        old is not None
        and old[1] >= s.t
        and len(old[0]) == len(key)
        and old[0][0] == key[0]
        and all(a is b for a, b in zip(old[0][1:], key[1:], strict=True))
    )
    if not fresh:
        # Once both tracks have ended they stand still: a contact comes by then or never.
        horizon = max([s.track.t_end, s.t, *(p.t_end for p in s.survivors.values())])
        det = _next_detection(s, horizon)
        s.contact = (key, det[0] if det is not None else math.inf)
    assert s.contact is not None
    return min(end, s.contact[1])


def pose(s: UavState, t: float) -> Pose:
    x, y = s.track.at(t)
    return Pose(uav=s.cfg.id, t=t, x=x, y=y, z=s.cfg.altitude, yaw=s.track.heading(t), mode=s.mode)


def heartbeat(s: UavState, t: float, seq: int = 0) -> Heartbeat:
    return Heartbeat(
        uav=s.cfg.id,
        t=t,
        mode=s.mode,
        battery=battery(s),
        home=s.cfg.home,
        partition_version=s.partition.version,
        seq=seq,
        distance=s.distance,
    )


CellBox = tuple[int, int, int, int]


def mission_state(s: UavState, t: float, box: CellBox | None = None) -> MissionState:
    """Everything this UAV knows that a restarting peer needs, for the state queryable.

    With `box` (cells i0, j0, i1, j1, inclusive) only what it knows covered in there: a
    peer whose cells grew asks that of the team (its topics bring it the rest), and at
    100 UAVs everything each knows, to each peer, swamped the routers at every change."""
    if box is not None:
        i0, j0, i1, j1 = box
        known = np.isfinite(s.covered_at)
        inside = np.zeros_like(known)
        inside[max(i0, 0) : i1 + 1, max(j0, 0) : j1 + 1] = True
        return MissionState(uav=s.cfg.id, t=t, covered=mask_runs(known & inside))
    return MissionState(
        uav=s.cfg.id,
        t=t,
        alerts=list(s.alerts.values()),
        detections=list(s.found.values()),
        # Each survivor's newest state as heard, not dead-reckoned to t: a receiver that
        # hears a newer one keeps that.
        survivors=[
            SurvivorState(
                survivor=sid,
                t=path.times[0],
                position=path.points[0],
                velocity=path.velocity(path.times[0]),
            )
            for sid, path in s.survivors.items()
        ],
        covered=to_runs(s.covered()),
        left=list(s.left.values()),
    )
