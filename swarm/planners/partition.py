"""Partition of the area among UAV home points: Voronoi (paper eq. 5) or a power diagram.

The partition is a pure function of the member set, so every UAV computes the
same one without a leader. Polygons come from shapely; cell ownership is the
generator nearest a cell's centre, ties going to the lower id.

**Mixed teams: the power diagram.** When the members' capabilities differ,
cell owner = argmin_i |x - g_i|^2 - w_i (g_i the home points, as for Voronoi).
The weights w_i are solved so that every UAV's sweep of its own cells takes
the same time. A UAV's sweep time is the length of the path `swarm.planners.lawnmower`
would fly over its cells from its home (the best of the planner's eight
boustrophedons, computed here for all UAVs at once by `sweep_lengths`, equal
to `lawnmower.path_length(lawnmower.plan(...))`), divided by its speed. The
solver is a damped Newton iteration on grid-cell ownership: the Jacobian of
the cell counts in the weights is the graph Laplacian of the cells' shared
edges (edge count / (2 |g_i - g_j| c)); a step is kept only if it improves
the balance, and halved otherwise; it stops after at most MAX_STEPS tries,
or earlier once balanced within GOOD_ENOUGH or when a step moves no cell.
The balance reached is limited by the grid: a power bisector moves a whole
row of cells at a time where it runs along the grid.

What enters, per UAV (`Capability`):

- speed: time = path length / speed, so a UAV three times as fast gets about
  three times the cells.
- endurance: the sweep must fit the flight time (`budget` = endurance minus
  reserve, less the flight home from where the sweep ends). A UAV whose
  balanced share would not fit gets only what fits and the others absorb the
  rest; if the whole team cannot fit the area in its flight time, every UAV
  gets the same fraction of its budget.
- footprint: nothing. The lawnmower flies cell centres one grid cell apart
  whatever the camera sees (the grid cell comes from the smallest footprint),
  so a wider camera does not shorten a sweep in this planner.

A team whose members' capabilities are all equal keeps the paper's plain
Voronoi partition, bit for bit (same owners, polygons, version), even where
its cells' sweep times differ.

Determinism: everything the solver does is elementwise IEEE arithmetic,
integer counting, sorting and `math.fsum`; no BLAS, no libm transcendental
functions, no randomness. The same numpy gives every UAV the same weights.
"""

from __future__ import annotations

import hashlib
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import MultiPoint, Polygon, box

from schemas.scenario import UavSpec
from swarm.space.grid import Cell, Grid

Point = tuple[float, float]

# Solver effort: Newton steps tried (accepted or halved), and the smallest step kept.
MAX_STEPS = 40
MIN_DAMPING = 1.0 / 64.0
# Balance (max/min of sweep time over target) at which the solver stops early.
GOOD_ENOUGH = 1.02
# Power-cell vertices closer than this (times the area's longer side) are one vertex.
WELD = 1e-9


def id_key(ident: str) -> tuple[tuple[int, int, str], ...]:
    """Natural sort key, so that `uav2` sorts before `uav10`."""
    parts = re.split(r"(\d+)", ident)
    return tuple((1, int(p), "") if p.isdigit() else (0, 0, p) for p in parts if p)


def sort_ids(ids: list[str] | tuple[str, ...] | set[str] | frozenset[str]) -> tuple[str, ...]:
    return tuple(sorted(ids, key=id_key))


def version_of(members: list[str] | tuple[str, ...] | set[str] | frozenset[str]) -> str:
    """A short hash of the sorted member set: equal sets give equal versions."""
    text = "\n".join(sort_ids(members))
    return hashlib.blake2b(text.encode(), digest_size=8).hexdigest()


@dataclass(frozen=True)
class Capability:
    """What a UAV brings to the split: speed (m/s) and flight time for its sweep (s)."""

    speed: float
    budget: float = math.inf


def capability_of(spec: UavSpec) -> Capability:
    """A roster entry's capability: its speed, and its endurance less the reserve."""
    return Capability(speed=spec.speed, budget=spec.endurance * (1.0 - spec.reserve))


def voronoi_cells(width: float, height: float, generators: list[Point]) -> list[Polygon]:
    """Voronoi cells of `generators` clipped to [0, width] x [0, height], in generator order.

    GEOS builds them (`_geos_voronoi`), unless the generators are degenerate for it; the
    cells are then the unweighted power cells, which are the same diagram cut by
    half-planes."""
    cells = _geos_voronoi(width, height, generators)
    if cells is None:
        cells = power_cells(width, height, generators, [0.0] * len(generators), nearest_first=True)
    return cells


def voronoi_cell(width: float, height: float, generators: list[Point], i: int) -> Polygon:
    """Generator i's cell of `voronoi_cells`, without building the others where GEOS cannot
    (then unwelded: its vertices may differ from its neighbours' by a few ulps)."""
    cells = _geos_voronoi(width, height, generators)
    if cells is not None:
        return cells[i]
    ring = _voronoi_ring(width, height, generators, [0.0] * len(generators), i)
    cell = Polygon(ring) if len(ring) >= 3 else Polygon()
    return cell if cell.area > 0.0 else Polygon()


def _geos_voronoi(width: float, height: float, generators: list[Point]) -> list[Polygon] | None:
    """GEOS's Voronoi cells, clipped; None where the generators are degenerate for it:
    many on one circle, as homes on a regular grid with some missing are. GEOS then
    returns invalid polygons or fails outright (seen: "unable to assign free hole to a
    shell" as a 150-UAV team re-partitioned)."""
    env = box(0.0, 0.0, width, height)
    if len(generators) == 1:
        return [env]
    try:
        regions = shapely.voronoi_polygons(MultiPoint(generators), extend_to=env, ordered=True)
        if not all(poly.is_valid for poly in regions.geoms):
            return None
        cells: list[Polygon] = []
        for poly in regions.geoms:
            clipped = poly.intersection(env)
            cells.append(clipped if isinstance(clipped, Polygon) else Polygon())
    except shapely.errors.GEOSException:
        return None
    return cells


def _clip(poly: list[Point], a: Point, b: float) -> list[Point]:
    """The part of convex polygon `poly` (vertex list) where a . x <= b (Sutherland-Hodgman)."""
    out: list[Point] = []
    n = len(poly)
    for k in range(n):
        p, q = poly[k], poly[(k + 1) % n]
        sp = a[0] * p[0] + a[1] * p[1] - b
        sq = a[0] * q[0] + a[1] * q[1] - b
        if sp <= 0.0:
            out.append(p)
        if (sp < 0.0 < sq) or (sq < 0.0 < sp):
            f = sp / (sp - sq)
            out.append((p[0] + f * (q[0] - p[0]), p[1] + f * (q[1] - p[1])))
    return out


def power_cells(
    width: float,
    height: float,
    generators: list[Point],
    weights: list[float],
    *,
    nearest_first: bool = False,
) -> list[Polygon]:
    """Power cells {x : |x-g_i|^2 - w_i <= |x-g_j|^2 - w_j for all j} clipped to the area.

    Each is the area box cut by the half-planes of its power bisectors (convex), its
    vertices then welded to the other cells' (`_weld`) so that neighbours share their edges
    bit for bit; a cell that vanishes is an empty Polygon. With `nearest_first` (equal
    weights only: a Voronoi diagram) each cell is cut by the nearest generators first,
    and no further once the next is twice as far as any of its vertices."""
    if nearest_first:
        assert len(set(weights)) <= 1, "nearest_first is for equal weights"
        cut = _voronoi_ring
    else:
        cut = _power_ring
    rings = [cut(width, height, generators, weights, i) for i in range(len(generators))]
    welded = _weld(rings, width, height)
    cells: list[Polygon] = []
    for raw, ring in zip(rings, welded, strict=True):
        cell = Polygon(ring) if len(ring) >= 3 else Polygon()
        if cell.area > 0.0 and not cell.is_valid:
            cell = Polygon(raw)  # welding folded a sliver thinner than WELD: keep it unwelded
        cells.append(cell if cell.area > 0.0 else Polygon())
    return cells


def _power_ring(
    width: float, height: float, generators: list[Point], weights: list[float], i: int
) -> list[Point]:
    """The vertices of generator i's power cell in the area box (empty if it vanishes)."""
    gi, wi = generators[i], weights[i]
    poly: list[Point] = [(0.0, 0.0), (width, 0.0), (width, height), (0.0, height)]
    for j, (gj, wj) in enumerate(zip(generators, weights, strict=True)):
        if j == i or not poly:
            continue
        # |x-gi|^2 - wi <= |x-gj|^2 - wj  <=>  2 x.(gj-gi) <= |gj|^2 - |gi|^2 - wj + wi
        a = (2.0 * (gj[0] - gi[0]), 2.0 * (gj[1] - gi[1]))
        b = gj[0] ** 2 + gj[1] ** 2 - gi[0] ** 2 - gi[1] ** 2 - wj + wi
        poly = _clip(poly, a, b)
    return poly


def _voronoi_ring(
    width: float, height: float, generators: list[Point], weights: list[float], i: int
) -> list[Point]:
    """`_power_ring` for equal weights, cut nearest first: a generator at distance d cuts
    nothing within d / 2 of generator i, so once d is at least twice the cell's farthest
    vertex, no farther one cuts it either."""
    g = np.asarray(generators, dtype=float)
    gi = generators[i]
    dist = np.hypot(g[:, 0] - gi[0], g[:, 1] - gi[1])
    poly: list[Point] = [(0.0, 0.0), (width, 0.0), (width, height), (0.0, height)]
    for j in np.argsort(dist, kind="stable").tolist():
        if j == i:
            continue
        reach = max(math.hypot(p[0] - gi[0], p[1] - gi[1]) for p in poly)
        if dist[j] >= 2.0 * reach:
            break
        gj = generators[j]
        a = (2.0 * (gj[0] - gi[0]), 2.0 * (gj[1] - gi[1]))
        b = gj[0] ** 2 + gj[1] ** 2 - gi[0] ** 2 - gi[1] ** 2
        poly = _clip(poly, a, b)
        if not poly:
            break
    return poly


def _weld(rings: list[list[Point]], width: float, height: float) -> list[list[Point]]:
    """The rings with every vertex replaced by one representative of all the vertices (of any
    ring) within WELD * max(width, height) of it, chained (single linkage); consecutive
    repeats dropped.

    Each cell is clipped on its own, so the corner that neighbours share comes out of each
    of them a few ulps apart, and their common edge is two nearly coincident segments
    instead of one. GEOS overlay can get such input badly wrong (libgeos/geos#1344: the
    intersection of two touching cells as big as one of them, a union missing a cell).
    Welded, the shared edge is the same segment in both, as in `voronoi_cells`. The
    representative is the one on the most box sides, then the lowest (x, y), so that the
    box's corners and sides stay exact."""
    pts = [p for ring in rings for p in ring]
    if not pts:
        return [[] for _ in rings]
    xy = np.array(pts, dtype=float)
    tol = WELD * max(width, height)
    near = np.abs(xy[:, None, :] - xy[None, :, :]).max(axis=-1) <= tol
    root = list(range(len(pts)))

    def find(k: int) -> int:
        while root[k] != k:
            root[k] = root[root[k]]
            k = root[k]
        return k

    for a, b in zip(*np.nonzero(np.triu(near, 1)), strict=True):
        ra, rb = find(int(a)), find(int(b))
        if ra != rb:
            root[max(ra, rb)] = min(ra, rb)

    def rank(p: Point) -> tuple[int, float, float]:
        sides = (p[0] in (0.0, width)) + (p[1] in (0.0, height))
        return (-sides, p[0], p[1])

    rep: dict[int, Point] = {}
    for k, p in enumerate(pts):
        r = find(k)
        if r not in rep or rank(p) < rank(rep[r]):
            rep[r] = p
    out: list[list[Point]] = []
    k = 0
    for ring in rings:
        welded: list[Point] = []
        for _ in ring:
            q = rep[find(k)]
            k += 1
            if not welded or welded[-1] != q:
                welded.append(q)
        while len(welded) > 1 and welded[-1] == welded[0]:
            welded.pop()
        out.append(welded)
    return out


@dataclass(frozen=True)
class Partition:
    """Who owns what: polygons and grid-cell owners for one member set.

    `weights` are the power-diagram weights (m^2, member order); None for plain Voronoi."""

    grid: Grid
    members: tuple[str, ...]
    homes: tuple[Point, ...]
    owner: NDArray[np.int64] = field(repr=False)
    weights: tuple[float, ...] | None = None

    @cached_property
    def version(self) -> str:
        return version_of(self.members)

    @cached_property
    def polygons(self) -> dict[str, Polygon]:
        w, h = self.grid.width, self.grid.height
        if self.weights is None:
            polys = voronoi_cells(w, h, list(self.homes))
        else:
            polys = power_cells(w, h, list(self.homes), list(self.weights))
        return dict(zip(self.members, polys, strict=True))

    def polygon(self, uav: str) -> Polygon | None:
        """`polygons[uav]` (None: not a member), without building every member's where
        that is dear (a degenerate Voronoi diagram: see `voronoi_cell`)."""
        if uav not in self.members:
            return None
        if self.weights is not None or "polygons" in self.__dict__:
            return self.polygons[uav]
        w, h = self.grid.width, self.grid.height
        return voronoi_cell(w, h, list(self.homes), self.members.index(uav))

    def cells_of(self, uav: str) -> frozenset[Cell]:
        """The grid cells this member owns (empty if it is not a member)."""
        if uav not in self.members:
            return frozenset()
        k = self.members.index(uav)
        mine = self.owner == k
        if self.grid.free is not None:
            mine &= self.grid.searchable
        ii, jj = np.nonzero(mine)
        return frozenset(zip(ii.tolist(), jj.tolist(), strict=True))

    def neighbours(self, uav: str) -> frozenset[str]:
        """The members whose cells touch this member's (sides or corners): who may hand it
        cells when a member goes, and whose sweeps may cross its edge."""
        if uav not in self.members:
            return frozenset()
        mine = self.owner == self.members.index(uav)
        near = mine.copy()
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                shifted = np.zeros_like(mine)
                xs = slice(max(dx, 0), mine.shape[0] + min(dx, 0))
                ys = slice(max(dy, 0), mine.shape[1] + min(dy, 0))
                xd = slice(max(-dx, 0), mine.shape[0] + min(-dx, 0))
                yd = slice(max(-dy, 0), mine.shape[1] + min(-dy, 0))
                shifted[xs, ys] = mine[xd, yd]
                near |= shifted
        return frozenset(self.members[k] for k in np.unique(self.owner[near & ~mine]).tolist())

    def owner_of(self, c: Cell) -> str:
        return self.members[int(self.owner[c])]

    def owner_at(self, x: float, y: float) -> str:
        return self.owner_of(self.grid.cell_of(x, y))


def _sq_dist(grid: Grid, gens: NDArray[np.float64]) -> NDArray[np.float64]:
    """Squared distance from every cell centre to every generator, shape (nx, ny, n)."""
    return np.asarray(((grid.centers[:, :, None, :] - gens[None, None, :, :]) ** 2).sum(axis=-1))


def compute(
    grid: Grid,
    homes: Mapping[str, Point],
    capabilities: Mapping[str, Capability] | None = None,
) -> Partition:
    """Partition `grid` among the members in `homes` (id -> generator point).

    Without `capabilities`, or when every member's is the same, the Voronoi
    partition; otherwise the power diagram balancing sweep times (see the module
    docstring). `capabilities` must then name every member."""
    if not homes:
        raise ValueError("a partition needs at least one member")
    members = sort_ids(list(homes))
    gens = np.array([homes[m] for m in members], dtype=float)
    home_pts = tuple((float(x), float(y)) for x, y in gens)
    d2 = _sq_dist(grid, gens)
    caps = _member_caps(members, capabilities)
    if caps is None:
        owner = np.argmin(d2, axis=-1).astype(np.int64)
        return Partition(grid, members, home_pts, owner)
    weights, flat_owner = solve_weights(grid, gens, caps, d2)
    owner = flat_owner.reshape(grid.shape).astype(np.int64)
    return Partition(grid, members, home_pts, owner, tuple(float(w) for w in weights))


def _member_caps(
    members: tuple[str, ...], capabilities: Mapping[str, Capability] | None
) -> list[Capability] | None:
    """The members' capabilities in member order, or None when they call for plain Voronoi."""
    if not capabilities:
        return None
    missing = [m for m in members if m not in capabilities]
    if missing:
        raise ValueError(f"no capability for {', '.join(missing)}")
    caps = [capabilities[m] for m in members]
    if all(c == caps[0] for c in caps):
        return None
    for c in caps:
        if not (c.speed > 0.0 and math.isfinite(c.speed) and c.budget > 0.0):
            raise ValueError(f"capability needs a finite speed > 0 and a budget > 0: {c}")
    return caps


# --------------------------------------------------------------------------- sweep lengths


@dataclass(frozen=True)
class Sweeps:
    """Per member: lawnmower path length from home (m) and distance back home from its end."""

    length: NDArray[np.float64]
    back: NDArray[np.float64]


def _dist(d: NDArray[np.float64]) -> NDArray[np.float64]:
    """Row norms of an (m, 2) array, as sqrt(x*x + y*y): correctly rounded everywhere."""
    return np.asarray(np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]))


def sweep_lengths(grid: Grid, gens: NDArray[np.float64], owner: NDArray[np.int64]) -> Sweeps:
    """The length of the path `swarm.planners.lawnmower.plan` flies over each member's cells
    from its home (`gens[k]` for member k, `owner` the flat member index of each cell), all
    members at once: the same eight boustrophedons (lane axis, first lane, first direction),
    the shortest kept, ties to the planner's first. A member without cells gets 0 and 0."""
    n = len(gens)
    nx, ny = grid.shape
    span = max(nx, ny) + 1
    owner = np.asarray(owner, dtype=np.int64).ravel()
    ij = _cell_index(nx, ny)
    centres = grid.centers.reshape(-1, 2)
    if grid.free is not None:  # only what is searched is flown
        keep = grid.searchable.ravel()
        owner, ij, centres = owner[keep], ij[keep], centres[keep]
    best = np.full(n, np.inf)
    back = np.zeros(n)
    has = np.bincount(owner, minlength=n) > 0
    for axis in (0, 1):
        lane, along = ij[:, axis], ij[:, 1 - axis]
        # rank of each cell's lane among its owner's lanes (lanes a member lacks are skipped)
        uniq, inv = np.unique(owner * span + lane, return_inverse=True)
        uniq_owner = uniq // span
        first = np.searchsorted(uniq_owner, uniq_owner, side="left")
        rank0 = (np.arange(len(uniq)) - first)[inv]
        lanes = np.bincount(uniq_owner, minlength=n)
        for lanes_reversed in (False, True):
            rank = lanes[owner] - 1 - rank0 if lanes_reversed else rank0
            for first_up in (True, False):
                up = (rank % 2 == 0) == first_up
                # one unique integer key: owner, then lane rank, then position along the lane
                key = (owner * span + rank) * span + np.where(up, along, span - 1 - along)
                order = np.argsort(key)
                who = owner[order]
                pts = centres[order]
                step = _dist(pts[1:] - pts[:-1])
                same = who[1:] == who[:-1]
                length = np.asarray(
                    np.bincount(who[1:][same], weights=step[same], minlength=n), dtype=np.float64
                )
                starts = np.flatnonzero(np.concatenate(([True], ~same)))
                ends = np.concatenate((starts[1:] - 1, [len(who) - 1]))
                m = who[starts]
                length[m] += _dist(pts[starts] - gens[m])
                better = np.zeros(n, dtype=bool)
                better[m] = length[m] < best[m] - 1e-9
                best = np.where(better, length, best)
                tail = np.zeros(n)
                tail[m] = _dist(pts[ends] - gens[m])
                back = np.where(better, tail, back)
    return Sweeps(np.where(has, best, 0.0), np.where(has, back, 0.0))


@lru_cache(maxsize=8)
def _cell_index(nx: int, ny: int) -> NDArray[np.int64]:
    """(i, j) of every cell in flat (row-major, i then j) order, shape (nx * ny, 2)."""
    ij = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij"), axis=-1)
    out = ij.reshape(-1, 2).astype(np.int64)
    out.setflags(write=False)
    return out


def sweep_times(part: Partition, capabilities: Mapping[str, Capability]) -> dict[str, float]:
    """Each member's time to sweep its cells of `part` from home, s (lawnmower length / speed)."""
    gens = np.array(part.homes, dtype=float)
    sw = sweep_lengths(part.grid, gens, part.owner.ravel())
    return {m: float(sw.length[k]) / capabilities[m].speed for k, m in enumerate(part.members)}


# --------------------------------------------------------------------------- the solver


def _targets(lengths: list[float], backs: list[float], caps: list[Capability]) -> list[float]:
    """Target sweep time per member, s: one common time T, capped where a member's budget
    (less its way home) is shorter, with sum(target * speed) = the team's total path length
    (water-filling). A team that cannot fit: every member the same fraction of its budget."""
    speeds = [c.speed for c in caps]
    room = [max(c.budget - b / c.speed, 0.0) for c, b in zip(caps, backs, strict=True)]
    total = math.fsum(lengths)
    capacity = math.fsum(r * v for r, v in zip(room, speeds, strict=True))
    if capacity <= total:
        if capacity <= 0.0:
            return [ln / v for ln, v in zip(lengths, speeds, strict=True)]
        return [r * (total / capacity) for r in room]
    capped: set[int] = set()
    while True:  # ends: capping all would need capacity < total
        free = [k for k in range(len(caps)) if k not in capped]
        rest = total - math.fsum(room[k] * speeds[k] for k in capped)
        t = rest / math.fsum(speeds[k] for k in free)
        over = {k for k in free if room[k] < t}
        if not over:
            return [room[k] if k in capped else t for k in range(len(caps))]
        capped |= over


@dataclass(frozen=True)
class _Eval:
    """One candidate weight vector: its owners, balance score and Newton step."""

    w: NDArray[np.float64]
    owner: NDArray[np.int64]
    score: float
    err: NDArray[np.float64]


def _evaluate(
    grid: Grid,
    gens: NDArray[np.float64],
    flat: NDArray[np.float64],
    w: NDArray[np.float64],
    caps: list[Capability],
) -> _Eval:
    """Owners under weights `w`, the exact sweep times, and how far off balance they are."""
    owner = np.argmin(flat - w, axis=1).astype(np.int64)
    sw = sweep_lengths(grid, gens, owner)
    lengths = sw.length.tolist()
    times = [ln / c.speed for ln, c in zip(lengths, caps, strict=True)]
    target = _targets(lengths, sw.back.tolist(), caps)
    ratio = [t / max(g, 1e-300) for t, g in zip(times, target, strict=True)]
    score = max(ratio) / max(min(ratio), 1e-300)
    # cells to gain (about one cell side of path per cell)
    err = np.array(
        [(g - t) * c.speed / grid.cell for t, g, c in zip(times, target, caps, strict=True)]
    )
    return _Eval(w, owner, score, err)


def _jacobian(
    grid: Grid, gens: NDArray[np.float64], owner: NDArray[np.int64], n: int
) -> NDArray[np.float64]:
    """d(cell count)/d(weight): the Laplacian of the members' shared grid edges, each edge
    between members i and j weighing 1 / (2 |g_i - g_j| c); isolated members get a diagonal."""
    o = owner.reshape(grid.shape)
    a = np.concatenate([o[1:, :].ravel(), o[:, 1:].ravel()])
    b = np.concatenate([o[:-1, :].ravel(), o[:, :-1].ravel()])
    cut = a != b
    a, b = a[cut], b[cut]
    gap = _dist(gens[a] - gens[b])
    inv = 1.0 / (2.0 * gap * grid.cell)
    jac = np.zeros((n, n))
    np.add.at(jac, (a, b), -inv)
    np.add.at(jac, (b, a), -inv)
    diag: NDArray[np.float64] = np.asarray(
        np.bincount(a, weights=inv, minlength=n) + np.bincount(b, weights=inv, minlength=n),
        dtype=np.float64,
    )
    top = float(diag.max()) if diag.max() > 0 else 1.0 / (grid.cell * grid.cell)
    jac[np.arange(n), np.arange(n)] = np.where(diag > 0, diag, top) + 1e-6 * top
    return jac


def _solve(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """x with a x = b for symmetric positive definite `a`, by Gaussian elimination in
    elementwise operations only (no BLAS: the same bits on every machine)."""
    a = a.copy()
    b = b.copy()
    n = len(b)
    for k in range(n - 1):
        f = a[k + 1 :, k] / a[k, k]
        a[k + 1 :, k:] -= f[:, None] * a[k, k:][None, :]
        b[k + 1 :] -= f * b[k]
    x = np.zeros(n)
    for k in range(n - 1, -1, -1):
        x[k] = b[k] / a[k, k]
        b[:k] -= a[:k, k] * x[k]
    return x


def solve_weights(
    grid: Grid,
    gens: NDArray[np.float64],
    caps: list[Capability],
    d2: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Power weights (m^2) balancing the members' sweep times, and the flat owner array.

    Damped Newton from w = 0 (the Voronoi partition): a step is kept if it improves the
    balance score, else halved from the best point so far; at most MAX_STEPS tries."""
    n = len(gens)
    if d2 is None:
        d2 = _sq_dist(grid, gens)
    flat = d2.reshape(-1, n)
    best = _evaluate(grid, gens, flat, np.zeros(n), caps)
    damping = 1.0
    step = _solve(_jacobian(grid, gens, best.owner, n), best.err)
    for _ in range(MAX_STEPS):
        if best.score <= GOOD_ENOUGH or damping < MIN_DAMPING:
            break
        trial = _evaluate(grid, gens, flat, best.w + damping * step, caps)
        if np.array_equal(trial.owner, best.owner):
            break  # a shorter step moves no cell either
        if trial.score < best.score:
            best = trial
            damping = min(1.0, 2.0 * damping)
            step = _solve(_jacobian(grid, gens, best.owner, n), best.err)
        else:
            damping /= 2.0
    return best.w, best.owner
