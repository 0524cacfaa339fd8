"""Voronoi partition of the area among UAV home points (paper eq. 5).

The partition is a pure function of the member set, so every UAV computes the
same one without a leader. Polygons come from shapely; cell ownership is the
nearest generator to a cell's centre, ties going to the lower id.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import MultiPoint, Polygon, box

from swarm.grid import Cell, Grid

Point = tuple[float, float]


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


def voronoi_cells(width: float, height: float, generators: list[Point]) -> list[Polygon]:
    """Voronoi cells of `generators` clipped to [0, width] x [0, height], in generator order."""
    env = box(0.0, 0.0, width, height)
    if len(generators) == 1:
        return [env]
    regions = shapely.voronoi_polygons(MultiPoint(generators), extend_to=env, ordered=True)
    cells: list[Polygon] = []
    for poly in regions.geoms:
        clipped = poly.intersection(env)
        cells.append(clipped if isinstance(clipped, Polygon) else Polygon())
    return cells


@dataclass(frozen=True)
class Partition:
    """Who owns what: polygons and grid-cell owners for one member set."""

    grid: Grid
    members: tuple[str, ...]
    homes: tuple[Point, ...]
    owner: NDArray[np.int64] = field(repr=False)

    @cached_property
    def version(self) -> str:
        return version_of(self.members)

    @cached_property
    def polygons(self) -> dict[str, Polygon]:
        polys = voronoi_cells(self.grid.width, self.grid.height, list(self.homes))
        return dict(zip(self.members, polys, strict=True))

    def cells_of(self, uav: str) -> frozenset[Cell]:
        """The grid cells this member owns (empty if it is not a member)."""
        if uav not in self.members:
            return frozenset()
        k = self.members.index(uav)
        ii, jj = np.nonzero(self.owner == k)
        return frozenset(zip(ii.tolist(), jj.tolist(), strict=True))

    def owner_of(self, c: Cell) -> str:
        return self.members[int(self.owner[c])]

    def owner_at(self, x: float, y: float) -> str:
        return self.owner_of(self.grid.cell_of(x, y))


def compute(grid: Grid, homes: Mapping[str, Point]) -> Partition:
    """Partition `grid` among the members in `homes` (id -> generator point)."""
    if not homes:
        raise ValueError("a partition needs at least one member")
    members = sort_ids(list(homes))
    gens = np.array([homes[m] for m in members], dtype=float)
    d2 = ((grid.centers[:, :, None, :] - gens[None, None, :, :]) ** 2).sum(axis=-1)
    owner = np.argmin(d2, axis=-1).astype(np.int64)
    return Partition(grid, members, tuple((float(x), float(y)) for x, y in gens), owner)
