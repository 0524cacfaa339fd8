"""Which grid cells a circular footprint sweeps, and compact run encoding of cell sets.

A cell counts as covered when the whole cell lies inside the area swept by
the footprint (the segment grown by the radius). That region is convex, so a
cell is inside it exactly when all four of its corners are.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np
from numpy.typing import NDArray

from swarm.space.grid import Cell, Grid

Run = tuple[int, int, int]


# Paths this short go through the plain-Python version.
_FEW_POINTS = 4
# Segments whose cell box is at most this many cells a side are done together, in one array.
_BATCH_CELLS = 6
# Boxes at most this many cells a side (legs between neighbouring centres) are batched apart.
_NEAR_CELLS = 4
# Up to this many segments in all, `swept_paths` goes through the plain-Python version.
_FEW_SEGMENTS = 16


def _seg_dist(
    px: NDArray[np.float64],
    py: NDArray[np.float64],
    ax: NDArray[np.float64],
    ay: NDArray[np.float64],
    dx: NDArray[np.float64],
    dy: NDArray[np.float64],
    dd: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Distance from points to segments a + u*d, broadcast over leading axes."""
    safe = np.where(dd > 0.0, dd, 1.0)
    u = np.where(dd > 0.0, np.clip(((px - ax) * dx + (py - ay) * dy) / safe, 0.0, 1.0), 0.0)
    return np.asarray(np.hypot(px - (ax + u * dx), py - (ay + u * dy)))


Box = tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]


def _hit_pairs(
    grid: Grid,
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    box: Box,
    size: tuple[int, int],
    radius: float,
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """(segment, flat index i * ny + j) of the cells swept by segments a[k]-b[k] within their
    boxes (i0, j0, i1, j1), tried on a window of `size` (cells along i, along j) from (i0, j0)."""
    i0, j0, i1, j1 = box
    c = grid.cell
    ii, jj = np.broadcast_arrays(
        i0[:, None, None] + np.arange(size[0])[None, :, None],
        j0[:, None, None] + np.arange(size[1])[None, None, :],
    )
    valid = (ii <= i1[:, None, None]) & (jj <= j1[:, None, None])
    ax, ay = a[:, 0, None, None], a[:, 1, None, None]
    dx, dy = (b[:, 0] - a[:, 0])[:, None, None], (b[:, 1] - a[:, 1])[:, None, None]
    dd = dx * dx + dy * dy
    x0, y0 = (ii * c).astype(np.float64), (jj * c).astype(np.float64)
    x1 = np.minimum(x0 + c, grid.width).astype(np.float64)
    y1 = np.minimum(y0 + c, grid.height).astype(np.float64)
    cx, cy = np.stack([x0, x0, x1, x1]), np.stack([y0, y1, y0, y1])
    worst = _seg_dist(cx, cy, ax, ay, dx, dy, dd).max(axis=0)
    hit = valid & (worst <= radius + 1e-9)
    seg = np.nonzero(hit)[0]
    return seg, np.asarray(ii[hit] * grid.ny + jj[hit], dtype=np.int64)


def _swept_few(grid: Grid, pts: list[list[float]], radius: float) -> set[Cell]:
    """`swept_cells` for a short path in plain Python (numpy's overhead dominates there)."""
    c, w, h, lim = grid.cell, grid.width, grid.height, radius + 1e-9
    out: set[Cell] = set()
    for (ax, ay), (bx, by) in zip(pts[:-1], pts[1:], strict=False):
        dx, dy = bx - ax, by - ay
        dd = dx * dx + dy * dy
        i0 = max(int((min(ax, bx) - radius) // c), 0)
        i1 = min(int((max(ax, bx) + radius) // c), grid.nx - 1)
        j0 = max(int((min(ay, by) - radius) // c), 0)
        j1 = min(int((max(ay, by) + radius) // c), grid.ny - 1)
        for i in range(i0, i1 + 1):
            x0 = i * c
            x1 = min(x0 + c, w)
            for j in range(j0, j1 + 1):
                if (i, j) in out:
                    continue
                y0 = j * c
                y1 = min(y0 + c, h)
                for px, py in ((x0, y0), (x0, y1), (x1, y0), (x1, y1)):
                    u = 0.0
                    if dd > 0.0:
                        u = min(max(((px - ax) * dx + (py - ay) * dy) / dd, 0.0), 1.0)
                    if math.hypot(px - (ax + u * dx), py - (ay + u * dy)) > lim:
                        break
                else:
                    out.add((i, j))
    return out


def swept_cells(grid: Grid, path: NDArray[np.float64], radius: float) -> set[Cell]:
    """Cells wholly inside the footprint of radius `radius` swept along polyline `path`."""
    if len(path) < 2:
        return set()
    if len(path) <= _FEW_POINTS and (np.ptp(path, axis=0).max() + 2 * radius) < 4 * grid.cell:
        return _swept_few(grid, path.tolist(), radius)
    _, flat = _segment_hits(grid, path[:-1], path[1:], radius)
    if not len(flat):
        return set()
    flat = np.unique(flat)
    return set(zip((flat // grid.ny).tolist(), (flat % grid.ny).tolist(), strict=True))


def _segment_hits(
    grid: Grid, a: NDArray[np.float64], b: NDArray[np.float64], radius: float
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Every (segment, flat cell) with the cell wholly inside the footprint swept along
    segment a[k]-b[k]; segments with a small cell box go together, in one array."""
    c = grid.cell
    lo = np.minimum(a, b) - radius
    hi = np.maximum(a, b) + radius
    i0 = np.maximum((lo[:, 0] // c).astype(np.int64), 0)
    i1 = np.minimum((hi[:, 0] // c).astype(np.int64), grid.nx - 1)
    j0 = np.maximum((lo[:, 1] // c).astype(np.int64), 0)
    j1 = np.minimum((hi[:, 1] // c).astype(np.int64), grid.ny - 1)
    si, sj = i1 - i0 + 1, j1 - j0 + 1
    ok = (si >= 1) & (sj >= 1)
    small = ok & (np.maximum(si, sj) <= _BATCH_CELLS)
    # Legs between neighbouring centres (boxes up to 4 x 4) on the smallest window they need,
    # other small boxes on theirs, and big ones one by one.
    near = (si <= _NEAR_CELLS) & (sj <= _NEAR_CELLS)
    segs, found = [np.zeros(0, dtype=np.int64)], [np.zeros(0, dtype=np.int64)]
    for k in (np.nonzero(small & near)[0], np.nonzero(small & ~near)[0]):
        if len(k):
            size = (int(si[k].max()), int(sj[k].max()))
            seg, flat = _hit_pairs(grid, a[k], b[k], (i0[k], j0[k], i1[k], j1[k]), size, radius)
            segs.append(k[seg])
            found.append(flat)
    for n in np.nonzero(ok & ~small)[0]:
        one = slice(n, n + 1)
        box = (i0[one], j0[one], i1[one], j1[one])
        seg, flat = _hit_pairs(grid, a[one], b[one], box, (int(si[n]), int(sj[n])), radius)
        segs.append(seg + n)
        found.append(flat)
    return np.concatenate(segs), np.concatenate(found)


def swept_paths(
    grid: Grid, paths: Sequence[NDArray[np.float64]], radius: float
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """`swept_cells` of many polylines at once: every (path index, flat cell i * ny + j) with
    the cell in `swept_cells(grid, paths[k], radius)`, each pair once."""
    keep = [k for k, p in enumerate(paths) if len(p) >= 2]
    if not keep:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    if sum(len(paths[k]) - 1 for k in keep) <= _FEW_SEGMENTS:  # numpy's overhead dominates
        few = sorted(
            (k, i * grid.ny + j)
            for k in keep
            for i, j in _swept_few(grid, paths[k].tolist(), radius)
        )
        both = np.array(few, dtype=np.int64).reshape(-1, 2)
        return both[:, 0], both[:, 1]
    a = np.concatenate([paths[k][:-1] for k in keep])
    b = np.concatenate([paths[k][1:] for k in keep])
    owner = np.repeat(np.array(keep, dtype=np.int64), [len(paths[k]) - 1 for k in keep])
    seg, flat = _segment_hits(grid, a, b, radius)
    pairs = np.unique(owner[seg] * (grid.nx * grid.ny) + flat)
    return pairs // (grid.nx * grid.ny), pairs % (grid.nx * grid.ny)


def to_runs(cells: Iterable[Cell]) -> list[Run]:
    """Encode cells as column runs (i, j_first, j_last), sorted."""
    runs: list[Run] = []
    for i, j in sorted(set(cells)):
        if runs and runs[-1][0] == i and runs[-1][2] == j - 1:
            runs[-1] = (i, runs[-1][1], j)
        else:
            runs.append((i, j, j))
    return runs


def mask_runs(mask: NDArray[np.bool_]) -> list[Run]:
    """Column runs of the True cells of a grid mask: `to_runs` of its cells, without the set."""
    ii, jj = np.nonzero(mask)
    runs: list[Run] = []
    for i, j in zip(ii.tolist(), jj.tolist(), strict=True):
        if runs and runs[-1][0] == i and runs[-1][2] == j - 1:
            runs[-1] = (i, runs[-1][1], j)
        else:
            runs.append((i, j, j))
    return runs


def from_runs(runs: Iterable[tuple[int, int, int]]) -> set[Cell]:
    """Decode column runs back into cells."""
    return {(i, j) for i, j0, j1 in runs for j in range(j0, j1 + 1)}
