"""The search grid: cell (i, j) covers [i*c, (i+1)*c) x [j*c, (j+1)*c), clipped to the area."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import TYPE_CHECKING

from schemas.scenario import Scenario, UavSpec

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

Cell = tuple[int, int]


def footprint_radius(altitude: float, fov_deg: float) -> float:
    """Ground radius seen by a nadir camera: r = h * tan(FOV / 2)."""
    return altitude * math.tan(math.radians(fov_deg) / 2.0)


def default_cell(radius: float) -> float:
    """Side of the largest square inside a footprint of radius r: r * sqrt(2)."""
    return radius * math.sqrt(2.0)


# A cell whose searchable part is below this fraction of its area is a sliver of round-off
# where the area's boundary runs along a grid line: nothing to search.
MIN_SEARCHABLE = 1e-6


@dataclass(frozen=True)
class Grid:
    """A width x height rectangle cut into square cells of side `cell` (edge cells clipped).

    `free`, when given, is the searchable part of the rectangle (the area's polygons less
    their holes and the no-fly zones) as WKB: cells outside it are not searched."""

    width: float
    height: float
    cell: float
    free: bytes | None = None

    @property
    def searchable_fraction(self) -> NDArray[np.float64]:
        """Per cell, the fraction of its area that is searchable (1 without `free`)."""
        return _fraction(self.width, self.height, self.cell, self.free)

    def weight(self, c: Cell) -> float:
        """How much of a whole cell's searching cell `c` is: 1, or its searchable fraction
        on a polygon area (0 for a cell with nothing to search)."""
        return 1.0 if self.free is None else float(self.searchable_fraction[c])

    def searchable_cells(self) -> float:
        """How many cells' worth of area there is to search (`weight` summed)."""
        if self.free is None:
            return float(self.nx * self.ny)
        return float(self.searchable_fraction.sum())

    @cached_property
    def searchable(self) -> NDArray[np.bool_]:
        """Which cells hold some searchable area (all, without `free`)."""
        mask = self.searchable_fraction > 0.0
        mask.setflags(write=False)
        return mask

    @cached_property
    def nx(self) -> int:
        return max(1, math.ceil(self.width / self.cell - 1e-9))

    @cached_property
    def ny(self) -> int:
        return max(1, math.ceil(self.height / self.cell - 1e-9))

    @property
    def shape(self) -> tuple[int, int]:
        return (self.nx, self.ny)

    def cell_of(self, x: float, y: float) -> Cell:
        """The cell holding point (x, y); points on the far edges belong to the last cell."""
        i = min(max(int(math.floor(x / self.cell)), 0), self.nx - 1)
        j = min(max(int(math.floor(y / self.cell)), 0), self.ny - 1)
        return (i, j)

    def bounds(self, c: Cell) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1) of a cell, clipped to the area."""
        i, j = c
        return (
            i * self.cell,
            j * self.cell,
            min((i + 1) * self.cell, self.width),
            min((j + 1) * self.cell, self.height),
        )

    def center(self, c: Cell) -> tuple[float, float]:
        x0, y0, x1, y1 = self.bounds(c)
        return ((x0 + x1) / 2.0, (y0 + y1) / 2.0)

    def centres_of(self, cells: NDArray[np.int64]) -> NDArray[np.float64]:
        """Centres of an (n, 2) array of cells, bit for bit as `center` computes them."""
        import numpy as np  # here, not at the top: survivors and observers need no numpy

        c = self.cell
        lo = cells.astype(np.float64) * c
        hi = np.minimum((cells + 1).astype(np.float64) * c, [self.width, self.height])
        return np.asarray((lo + hi) / 2.0)

    @cached_property
    def centers(self) -> NDArray[np.float64]:
        """Centres of all cells, shape (nx, ny, 2)."""
        import numpy as np

        xs = (np.arange(self.nx) + 0.5) * self.cell
        ys = (np.arange(self.ny) + 0.5) * self.cell
        xs[-1] = ((self.nx - 1) * self.cell + self.width) / 2.0
        ys[-1] = ((self.ny - 1) * self.cell + self.height) / 2.0
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        return np.stack([gx, gy], axis=-1)

    def cells(self) -> list[Cell]:
        return [(i, j) for i in range(self.nx) for j in range(self.ny)]

    def area(self, c: Cell) -> float:
        x0, y0, x1, y1 = self.bounds(c)
        return (x1 - x0) * (y1 - y0)

    def contains(self, c: Cell) -> bool:
        return 0 <= c[0] < self.nx and 0 <= c[1] < self.ny


@lru_cache(maxsize=16)
def _fraction(width: float, height: float, cell: float, free: bytes | None) -> NDArray[np.float64]:
    """`Grid.searchable_fraction`, remembered: every grid of a mission is the same grid."""
    import numpy as np

    g = Grid(width, height, cell)
    if free is None:
        frac = np.ones(g.shape)
    else:
        import shapely

        geom = shapely.from_wkb(free)
        ii, jj = np.meshgrid(np.arange(g.nx), np.arange(g.ny), indexing="ij")
        x0, y0 = ii * cell, jj * cell
        x1 = np.minimum(x0 + cell, width)
        y1 = np.minimum(y0 + cell, height)
        shapely.prepare(geom)
        part = shapely.area(shapely.intersection(shapely.box(x0, y0, x1, y1), geom))
        frac = np.asarray(part / ((x1 - x0) * (y1 - y0)), dtype=np.float64)
        frac[frac < MIN_SEARCHABLE] = 0.0
    frac.setflags(write=False)
    return frac


def uav_radius(spec: UavSpec) -> float:
    """Ground detection radius: a given square footprint's outer circle, else h*tan(FOV/2)."""
    if spec.footprint_m is not None:
        return spec.footprint_m / math.sqrt(2.0)
    return footprint_radius(spec.altitude, spec.fov_deg)


def grid_of(scenario: Scenario) -> Grid:
    """The mission grid: the scenario's cell, else the smallest UAV footprint's inner square."""
    env = scenario.environment
    cell = (
        env.cell
        if env.cell is not None
        else min(default_cell(uav_radius(u)) for u in scenario.uavs)
    )
    return Grid(env.width, env.height, cell, free_space(scenario))


def free_space(scenario: Scenario) -> bytes | None:
    """The searchable part of the scenario's rectangle as WKB (None: all of it)."""
    env = scenario.environment
    if not env.area and not env.no_fly:
        return None
    import shapely

    box = shapely.box(0.0, 0.0, env.width, env.height)
    area = (
        shapely.union_all([shapely.Polygon(r.outer, r.holes) for r in env.area])
        if env.area
        else box
    )
    zones = shapely.union_all([shapely.Polygon(z.outer) for z in env.no_fly])
    return bytes(shapely.to_wkb(shapely.difference(shapely.intersection(area, box), zones)))


@lru_cache(maxsize=64)
def cell_mask(grid: Grid, cells: frozenset[Cell]) -> NDArray[np.bool_]:
    """A frozen cell set (a UAV's own cells) as a read-only grid mask; partitions repeat,
    so it is remembered."""
    import numpy as np

    mask = np.zeros(grid.shape, dtype=bool)
    if cells:
        ii, jj = zip(*cells, strict=True)
        mask[list(ii), list(jj)] = True
    mask.setflags(write=False)
    return mask
