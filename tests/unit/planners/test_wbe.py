"""Weight-Based Exploration (paper eqs. 1-4): weights, quadrant order, rings, serpentine."""

from __future__ import annotations

import math
from collections import Counter
from itertools import pairwise

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import example, given, settings

from swarm.planners import wbe
from swarm.planners.partition import compute
from swarm.space.compass import heading_from_bearing
from swarm.space.grid import Cell, Grid

MARGIN = 1e-6  # rad: "strictly inside" a quadrant


# --------------------------------------------------------------------------- weights


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7, 10, 19, 20, 33, 100, 1000])
def test_weights_match_paper_equations(n):
    w = wbe.weights(n)
    assert n == w.N
    assert w.W4 == 1
    assert n**3 + n**2 + n + 1 == w.W1
    assert w.W4 * n**3 + n**2 + n + 1 == w.W1
    assert w.W2 * n == w.W1 - 1
    assert w.W3 * n * n == w.W1 - n - 1
    assert w.W1 * n + 1 == w.W5
    # the closed forms of the design page
    assert (n**2 + n + 1, n + 1) == (w.W2, w.W3)
    assert w.as_dict() == {"W1": w.W1, "W2": w.W2, "W3": w.W3, "W4": w.W4, "W5": w.W5}
    assert [w.of_quadrant(q) for q in range(1, 6)] == [w.W1, w.W2, w.W3, w.W4, w.W5]
    assert all(isinstance(v, int) for v in w.as_dict().values())


@pytest.mark.parametrize("n", list(range(1, 60)) + [100, 999])
def test_weights_are_strictly_lexicographic(n):
    """The lowest weight of one quadrant (ring N) beats the highest of the next (ring 1)."""
    w = wbe.weights(n)
    seq = [w.W5, w.W1, w.W2, w.W3, w.W4]
    # W5 is applied without a ring factor; it must beat W1 at ring 1 (factor N)
    assert w.W1 * n < w.W5
    for hi, lo in pairwise(seq[1:]):
        assert hi * 1 > lo * n


def test_weights_reject_n_below_one():
    with pytest.raises(ValueError):
        wbe.weights(0)


# --------------------------------------------------------------------------- plan


def _phi(d: Cell, heading: float) -> float:
    """Angle of an offset from the heading, in (-pi, pi]."""
    a = math.atan2(d[1], d[0]) - heading
    return -((-a + math.pi) % (2 * math.pi) - math.pi)


def _strict_quadrant(d: Cell, heading: float) -> str | None:
    """H(eading), L(eft), R(ight), O(pposite) when strictly inside, else None (or LKP)."""
    if d == (0, 0):
        return None
    p = _phi(d, heading)
    q = math.pi / 4
    if abs(p) < q - MARGIN:
        return "H"
    if q + MARGIN < p < 3 * q - MARGIN:
        return "L"
    if -3 * q + MARGIN < p < -q - MARGIN:
        return "R"
    if abs(p) > 3 * q + MARGIN:
        return "O"
    return None


@st.composite
def wbe_case(draw: st.DrawFn, subset: bool):
    cell = draw(st.sampled_from([1.0, 1.0, 0.7, 2.5]))
    w = draw(st.floats(1.0, 30.0, allow_nan=False))
    h = draw(st.floats(1.0, 30.0, allow_nan=False))
    grid = Grid(w, h, cell)
    lkp = (draw(st.floats(0.0, w, allow_nan=False)), draw(st.floats(0.0, h, allow_nan=False)))
    bearing = draw(
        st.one_of(
            st.floats(0.0, 360.0, exclude_max=True, allow_nan=False),
            st.sampled_from([0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0]),
        )
    )
    cells: list[Cell] | None = None
    if subset:
        kind = draw(st.sampled_from(["all", "partition", "random"]))
        if kind == "all":
            cells = grid.cells()
        elif kind == "partition":
            homes = draw(
                st.lists(
                    st.tuples(
                        st.floats(0.0, w, allow_nan=False), st.floats(0.0, h, allow_nan=False)
                    ),
                    min_size=1,
                    max_size=5,
                )
            )
            part = compute(grid, {f"uav{k + 1}": p for k, p in enumerate(homes)})
            cells = sorted(part.cells_of(draw(st.sampled_from(part.members))))
        else:
            cells = sorted(draw(st.sets(st.sampled_from(grid.cells()), min_size=1)))
    covered: set[Cell] = set()
    if subset:
        covered = draw(st.sets(st.sampled_from(grid.cells())))
    return grid, lkp, bearing, cells, covered


def _check_order(grid: Grid, lkp, bearing, cells, covered) -> wbe.WbePlan:
    heading = heading_from_bearing(bearing)
    p = wbe.plan(grid, lkp, heading, cells, covered)
    lkp_cell = grid.cell_of(*lkp)
    assert p.lkp == lkp_cell
    allowed = set(grid.cells()) if cells is None else set(cells)
    expect = {c for c in allowed if c not in covered} | ({lkp_cell} & allowed)

    # only partition cells, each exactly once, covered ones skipped (except the LKP)
    assert Counter(p.order) == Counter(expect)
    if lkp_cell in allowed:
        assert p.order[0] == lkp_cell

    # N: steps from the LKP to the farthest boundary
    i, j = lkp_cell
    n = max(1, i, grid.nx - 1 - i, j, grid.ny - 1 - j)
    assert p.weights == wbe.weights(n)

    off = {c: (c[0] - i, c[1] - j) for c in p.order}
    ring = {c: max(abs(d[0]), abs(d[1])) for c, d in off.items()}
    for c in p.order:
        assert int(p.ring_map[c]) == ring[c]

    # the quadrant strictly containing each cell
    pos = {c: k for k, c in enumerate(p.order)}
    groups: dict[str, list[Cell]] = {"H": [], "L": [], "R": [], "O": []}
    for c in p.order:
        q = _strict_quadrant(off[c], heading)
        if q is not None:
            groups[q].append(c)
            assert int(p.quadrant_map[c]) == {"H": 1, "L": 2, "R": 3, "O": 4}[q], (c, q)

    def span(qs: str) -> tuple[int, int]:
        ks = [pos[c] for q in qs for c in groups[q]]
        return (min(ks), max(ks)) if ks else (len(p.order), -1)

    h_lo, h_hi = span("H")
    lr_lo, lr_hi = span("LR")
    o_lo, o_hi = span("O")
    assert h_hi < lr_lo, "a left/right cell comes before a heading cell"
    assert lr_hi < o_lo, "an opposite cell comes before a left/right cell"
    assert h_hi < o_lo
    # left and right quadrants are not interleaved (W2 > W3 * N)
    l_lo, l_hi = span("L")
    r_lo, r_hi = span("R")
    assert l_hi < r_lo or r_hi < l_lo

    # rings never decrease within a quadrant (strict classification ...)
    for q, cs in groups.items():
        rings = [ring[c] for c in cs]
        assert rings == sorted(rings), (q, rings)
    # ... nor by the plan's own quadrant map, whose quadrants come in order 5, 1, 2, 3, 4
    quads = [int(p.quadrant_map[c]) for c in p.order]
    if lkp_cell in allowed:
        assert quads[0] == 5
        quads = quads[1:]
    assert 5 not in quads
    assert quads == sorted(quads)
    for q in (1, 2, 3, 4):
        rings = [ring[c] for c in p.order if int(p.quadrant_map[c]) == q and c != lkp_cell]
        assert rings == sorted(rings)

    # weights: W_q * (N + 1 - ring), W5 at the LKP, 0 outside the cells; order by weight
    w = p.weights
    for c in grid.cells():
        q = int(p.quadrant_map[c])
        r = max(abs(c[0] - i), abs(c[1] - j))
        if c not in allowed:
            assert p.weight_map[c] == 0
        elif c == lkp_cell:
            assert q == 5 and p.weight_map[c] == w.W5
        else:
            assert p.weight_map[c] == w.of_quadrant(q) * (n + 1 - r)
    ws = [int(p.weight_map[c]) for c in p.order]
    assert ws == sorted(ws, reverse=True)
    return p


@settings(derandomize=True, max_examples=400, deadline=None)
@given(wbe_case(subset=False))
@example((Grid(18.0, 18.0, 1.0), (9.0, 9.0), 135.0, None, set()))
@example((Grid(20.0, 20.0, 1.0), (0.0, 0.0), 45.0, None, set()))
@example((Grid(20.0, 20.0, 1.0), (19.9, 0.1), 300.0, None, set()))
@example((Grid(1.0, 1.0, 1.0), (0.5, 0.5), 10.0, None, set()))
def test_plan_full_grid_quadrant_and_ring_order(case):
    _check_order(*case)


@settings(derandomize=True, max_examples=400, deadline=None)
@given(wbe_case(subset=True))
def test_plan_partition_cells_and_covered(case):
    _check_order(*case)


@settings(derandomize=True, max_examples=400, deadline=None)
@given(wbe_case(subset=False))
@example((Grid(18.0, 18.0, 1.0), (9.0, 9.0), 135.0, None, set()))
@example((Grid(20.0, 20.0, 1.0), (3.0, 17.0), 0.0, None, set()))
def test_plan_serpentine_within_quadrant_ring(case):
    """On a full grid, consecutive waypoints of one (quadrant, ring) group are neighbours."""
    grid, lkp, bearing, _, _ = case
    p = wbe.plan(grid, lkp, heading_from_bearing(bearing))
    key = [(int(p.quadrant_map[c]), int(p.ring_map[c])) for c in p.order]
    # each group is one contiguous block of the order
    blocks = [k for n, k in enumerate(key) if n == 0 or key[n - 1] != k]
    assert len(blocks) == len(set(blocks))
    for (a, ka), (b, kb) in pairwise(zip(p.order, key, strict=True)):
        if ka == kb:
            assert max(abs(a[0] - b[0]), abs(a[1] - b[1])) == 1, (a, b, ka)


def test_plan_lkp_covered_still_first_and_outside_cells_absent():
    grid = Grid(10.0, 10.0, 1.0)
    lkp = (4.5, 4.5)
    cells = [(i, j) for i in range(3, 8) for j in range(2, 9)]
    covered = {(4, 4), (5, 5), (3, 2)}
    p = wbe.plan(grid, lkp, 0.0, cells, covered)
    assert p.order[0] == (4, 4)
    assert set(p.order) == (set(cells) - covered) | {(4, 4)}
    # an LKP outside the given cells is not flown
    p = wbe.plan(grid, (0.5, 0.5), 0.0, cells)
    assert (0, 0) not in p.order
    assert set(p.order) == set(cells)


def test_plan_heading_east_explicit():
    """Survivor heading east from the centre of a 5 x 5 grid: the east wedge comes first."""
    grid = Grid(5.0, 5.0, 1.0)
    p = wbe.plan(grid, (2.5, 2.5), heading_from_bearing(90.0))
    assert p.order[0] == (2, 2)
    first_ring = p.order[1:4]
    assert set(first_ring) == {(3, 1), (3, 2), (3, 3)}
    assert first_ring[1] == (3, 2)  # swept by angle: a serpentine through the wedge
    ring2 = set(p.order[4:9])
    assert ring2 == {(4, j) for j in range(5)}
    # then north (left of east), then south (right), then west
    qs = [int(p.quadrant_map[c]) for c in p.order]
    assert qs[0] == 5 and qs[1:] == sorted(qs[1:])
    assert [c for c in p.order if p.quadrant_map[c] == 2][0] in {(1, 3), (2, 3)}
    assert np.all(p.quadrant_map[0:4, 4] == 2)
    assert p.quadrant_map[4, 4] == 1  # on the 45 deg boundary: the higher weight
