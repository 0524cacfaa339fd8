"""Which grid cells a circular footprint sweeps, and compact run encoding of cell sets.

A cell counts as covered when the whole cell lies inside the area swept by
the footprint (the segment grown by the radius). That region is convex, so a
cell is inside it exactly when all four of its corners are.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import NDArray

from swarm.grid import Cell, Grid

Run = tuple[int, int, int]


def _dist_to_segment(
    px: NDArray[np.float64], py: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]
) -> NDArray[np.float64]:
    d = b - a
    dd = float(d @ d)
    if dd <= 0.0:
        return np.asarray(np.hypot(px - a[0], py - a[1]))
    u = np.clip(((px - a[0]) * d[0] + (py - a[1]) * d[1]) / dd, 0.0, 1.0)
    return np.asarray(np.hypot(px - (a[0] + u * d[0]), py - (a[1] + u * d[1])))


def swept_cells(grid: Grid, path: NDArray[np.float64], radius: float) -> set[Cell]:
    """Cells wholly inside the footprint of radius `radius` swept along polyline `path`."""
    out: set[Cell] = set()
    c = grid.cell
    for a, b in zip(path[:-1], path[1:], strict=True):
        lo = np.minimum(a, b) - radius
        hi = np.maximum(a, b) + radius
        i0, i1 = max(int(lo[0] // c), 0), min(int(hi[0] // c), grid.nx - 1)
        j0, j1 = max(int(lo[1] // c), 0), min(int(hi[1] // c), grid.ny - 1)
        if i1 < i0 or j1 < j0:
            continue
        ii, jj = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1), indexing="ij")
        x0, y0 = (ii * c).astype(np.float64), (jj * c).astype(np.float64)
        x1, y1 = np.minimum(x0 + c, grid.width), np.minimum(y0 + c, grid.height)
        worst = np.zeros(ii.shape)
        for cx, cy in ((x0, y0), (x0, y1), (x1, y0), (x1, y1)):
            worst = np.maximum(worst, _dist_to_segment(cx, cy, a, b))
        hit = worst <= radius + 1e-9
        out.update(zip(ii[hit].tolist(), jj[hit].tolist(), strict=True))
    return out


def to_runs(cells: Iterable[Cell]) -> list[Run]:
    """Encode cells as column runs (i, j_first, j_last), sorted."""
    runs: list[Run] = []
    for i, j in sorted(set(cells)):
        if runs and runs[-1][0] == i and runs[-1][2] == j - 1:
            runs[-1] = (i, runs[-1][1], j)
        else:
            runs.append((i, j, j))
    return runs


def from_runs(runs: Iterable[tuple[int, int, int]]) -> set[Cell]:
    """Decode column runs back into cells."""
    return {(i, j) for i, j0, j1 in runs for j in range(j0, j1 + 1)}
