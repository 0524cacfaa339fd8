"""Weight-Based Exploration (paper eqs. 1-4): a prioritised order of grid cells.

Quadrants are taken relative to the survivor's heading: along it (W1), left
(W2), right (W3), opposite (W4 = 1), and the LKP itself (W5). A cell's weight
is its quadrant weight times (N + 1 - ring), ring being its Chebyshev distance
from the LKP in cells. Since W_q > W_{q+1} * N, sorting by weight visits the
LKP, then the heading quadrant ring by ring, then left, right and opposite.
Within a ring cells go in serpentine order, alternating direction per ring.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterable
from dataclasses import dataclass
from functools import lru_cache
from itertools import chain

import numpy as np
from numpy.typing import NDArray

from swarm.space.grid import Cell, Grid, cell_mask

_EPS = 1e-9
# Direction of each quadrant's centre relative to the heading: along, left, right, opposite.
_QUADRANT_CENTRE = {1: 0.0, 2: math.pi / 2, 3: -math.pi / 2, 4: math.pi}
# The same by quadrant number 0..5, for indexing a quadrant map (0 and 5: no sweep angle).
_CENTRE_OF = np.array([_QUADRANT_CENTRE.get(q, 0.0) for q in range(6)])


@dataclass(frozen=True)
class Weights:
    """The paper's quadrant weights for one N (exact integers)."""

    N: int
    W1: int
    W2: int
    W3: int
    W4: int
    W5: int

    def of_quadrant(self, q: int) -> int:
        return (self.W1, self.W2, self.W3, self.W4, self.W5)[q - 1]

    def as_dict(self) -> dict[str, int]:
        return {"W1": self.W1, "W2": self.W2, "W3": self.W3, "W4": self.W4, "W5": self.W5}


def weights(n: int, w4: int = 1) -> Weights:
    """Eqs. 1-4: W1 = W4 N^3 + N^2 + N + 1, W2 = (W1-1)/N, W3 = (W1-N-1)/N^2, W5 = W1 N + 1."""
    if n < 1:
        raise ValueError("N must be at least 1")
    w1 = w4 * n**3 + n**2 + n + 1
    w2, r2 = divmod(w1 - 1, n)
    w3, r3 = divmod(w1 - n - 1, n * n)
    if r2 or r3:
        raise ValueError(f"weights are not integers for N={n}, W4={w4}")
    return Weights(n, w1, w2, w3, w4, w1 * n + 1)


def steps_to_boundary(grid: Grid, lkp: Cell) -> int:
    """N: grid steps from the LKP cell to the farthest boundary of the area (at least 1)."""
    i, j = lkp
    return max(1, i, grid.nx - 1 - i, j, grid.ny - 1 - j)


def _wrap(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """Angles into (-pi, pi]."""
    return np.asarray(-((-a + math.pi) % (2 * math.pi) - math.pi), dtype=np.float64)


def quadrants(di: NDArray[np.int64], dj: NDArray[np.int64], heading: float) -> NDArray[np.int64]:
    """Quadrant 1..4 of each offset from the LKP (5 for the LKP); boundaries go to the higher."""
    return _quadrants(np.arctan2(dj, di), di, dj, heading)


@dataclass(frozen=True)
class WbePlan:
    """A WBE order plus the maps that explain it (`weight_map[i][j]`, 0 outside the cells)."""

    lkp: Cell
    heading: float
    weights: Weights
    order: list[Cell]
    weight_map: NDArray[np.int64]
    quadrant_map: NDArray[np.int64]
    ring_map: NDArray[np.int64]


def plan(
    grid: Grid,
    lkp: tuple[float, float],
    heading: float,
    cells: Iterable[Cell] | None = None,
    covered: Collection[Cell] = (),
) -> WbePlan:
    """WBE order of `cells` (default: the whole grid) for a survivor last seen at `lkp`.

    `heading` is in radians CCW from +x. Cells in `covered` are skipped, except the
    LKP cell, which always comes first when it is one of `cells`.
    """
    lkp_cell = grid.cell_of(*lkp)
    f = _frame(grid, lkp_cell)
    n, w, ring = f.n, f.weights, f.ring
    quad = _quadrants(f.angle, f.di, f.dj, heading)
    # Weights grow as N^4: int64 holds them exactly far beyond any grid we fly.
    exact = np.int64 if w.W5 * (n + 1) < 2**62 else object
    qw = np.array([0, w.W1, w.W2, w.W3, w.W4, w.W5], dtype=exact)[quad]
    weight = np.where(quad == 5, qw, qw * (n + 1 - ring))
    allowed = _mask(grid, cells)
    weight_map = np.where(allowed, weight, 0).astype(np.int64)

    centre = _CENTRE_OF[quad]
    along = _wrap(f.angle - heading - centre)
    direction = f.direction
    keep = allowed.copy()
    skip = _cell_array([c for c in covered if c != lkp_cell])
    if len(skip):
        inside = (skip >= 0).all(axis=1) & (skip[:, 0] < grid.nx) & (skip[:, 1] < grid.ny)
        keep[skip[inside, 0], skip[inside, 1]] = False
    sel_i, sel_j = np.nonzero(keep)
    # Highest weight first; within one (quadrant, ring) sweep by angle, alternating per ring.
    keys = np.lexsort(
        (
            (direction * along)[sel_i, sel_j],
            -weight_map[sel_i, sel_j].astype(np.float64),
        )
    )
    order = list(zip(sel_i[keys].tolist(), sel_j[keys].tolist(), strict=True))
    return WbePlan(lkp_cell, heading, w, order, weight_map, quad, ring.copy())


@dataclass(frozen=True)
class _Frame:
    """What a WBE plan around one LKP cell owes nothing to the heading: N, the weights, and
    each cell's offset, ring, angle from the LKP and sweep direction (by ring parity)."""

    n: int
    weights: Weights
    di: NDArray[np.int64]
    dj: NDArray[np.int64]
    ring: NDArray[np.int64]
    angle: NDArray[np.float64]
    direction: NDArray[np.float64]


@lru_cache(maxsize=4096)
def _frame(grid: Grid, lkp_cell: Cell) -> _Frame:
    """The heading-free part of `plan` for an LKP cell, remembered (trials share LKP cells)."""
    n = steps_to_boundary(grid, lkp_cell)
    ii, jj = np.meshgrid(np.arange(grid.nx), np.arange(grid.ny), indexing="ij")
    di, dj = ii - lkp_cell[0], jj - lkp_cell[1]
    ring = np.maximum(np.abs(di), np.abs(dj)).astype(np.int64)
    direction = np.where(ring % 2 == 1, 1.0, -1.0)
    frame = _Frame(n, weights(n), di, dj, ring, np.arctan2(dj, di), direction)
    for a in (di, dj, ring, frame.angle, direction):
        a.flags.writeable = False
    return frame


def _quadrants(
    angle: NDArray[np.float64], di: NDArray[np.int64], dj: NDArray[np.int64], heading: float
) -> NDArray[np.int64]:
    """`quadrants` with the offsets' angle arctan2(dj, di) given."""
    phi = _wrap(angle - heading)
    q = np.full(phi.shape, 4, dtype=np.int64)
    q[(phi >= -3 * math.pi / 4 - _EPS) & (phi < -math.pi / 4 + _EPS)] = 3
    q[(phi > math.pi / 4 - _EPS) & (phi <= 3 * math.pi / 4 + _EPS)] = 2
    q[np.abs(phi) <= math.pi / 4 + _EPS] = 1
    q[(di == 0) & (dj == 0)] = 5
    return q


def _cell_array(cells: Iterable[Cell]) -> NDArray[np.int64]:
    """Cells as an (n, 2) int array."""
    seq = cells if isinstance(cells, (list, tuple)) else list(cells)
    flat = np.fromiter(chain.from_iterable(seq), dtype=np.int64, count=2 * len(seq))
    return flat.reshape(-1, 2)


def _mask(grid: Grid, cells: Iterable[Cell] | None) -> NDArray[np.bool_]:
    """The grid cells of `cells` (all of them for None), as a new mask."""
    if cells is None:
        return np.ones(grid.shape, dtype=bool)
    if isinstance(cells, frozenset):
        return cell_mask(grid, cells).copy()
    allowed = np.zeros(grid.shape, dtype=bool)
    arr = _cell_array(cells)
    allowed[arr[:, 0], arr[:, 1]] = True
    return allowed
