"""Search-theory accounting: POD from passes, POA before and after, POS per segment."""

from __future__ import annotations

import math

import numpy as np
import pytest

from schemas.messages import Plan
from swarm.mission.search_theory import account, initial_segments, passes_per_cell, table
from swarm.space.grid import Grid


def grid(n: int = 4, cell: float = 10.0) -> Grid:
    return Grid(n * cell, n * cell, cell)


def test_pod_per_cell_and_the_bayes_update() -> None:
    g = grid()
    passes = np.zeros(g.shape, dtype=np.int64)
    passes[:2, :] = 2  # the west half swept twice
    halves = {
        "west": [(i, j) for i in range(2) for j in range(4)],
        "east": [(i, j) for i in range(2, 4) for j in range(4)],
    }
    acc = account(g, halves, passes, pd=0.5)
    west, east = acc.segments
    assert west.poa_before == pytest.approx(0.5) and east.poa_before == pytest.approx(0.5)
    assert west.pod == pytest.approx(1 - 0.5**2) and east.pod == 0.0
    assert west.pos == pytest.approx(0.375) and acc.pos == pytest.approx(0.375)
    # Bayes: what is left of each, over what is left in all.
    assert west.poa_after == pytest.approx(0.125 / 0.625)
    assert east.poa_after == pytest.approx(0.5 / 0.625)
    assert acc.poa_after.sum() == pytest.approx(1.0)
    assert west.area_m2 == 800.0 and west.cells == 8
    lines = table(acc)
    assert "cumulative POS 0.375" in lines[-1] and "pd 0.5" in lines[0]


def test_everything_found_leaves_no_poa() -> None:
    g = grid(2)
    acc = account(g, {"a": g.cells()}, np.ones(g.shape, dtype=np.int64), pd=1.0)
    assert acc.pos == 1.0 and acc.segments[0].poa_after == 0.0
    assert not np.isnan(acc.poa_after).any()


def test_passes_count_flown_plans_not_later_ones() -> None:
    """A plan counts only until the UAV's next plan; flights home sweep nothing."""
    g = grid(4)
    row = Plan(uav="u", t=0.0, mode="lawnmower", start=(5.0, 5.0), t_start=0.0, speed=10.0,
               waypoints=[(35.0, 5.0)])  # fmt: skip
    again = Plan(uav="u", t=1.5, mode="wbe", start=(20.0, 5.0), t_start=1.5, speed=10.0,
                 waypoints=[(5.0, 5.0)])  # fmt: skip
    home = Plan(uav="u", t=3.0, mode="return", start=(5.0, 5.0), t_start=3.0, speed=10.0,
                waypoints=[(35.0, 35.0)])  # fmt: skip
    passes = passes_per_cell(g, {"u": [home, row, again]}, {"u": 8.0}, t_end=10.0)
    assert passes[:, 0].tolist() == [2, 2, 0, 0]  # the row flown to x = 20, then back
    assert passes[:, 1:].sum() == 0


def test_segments_are_the_initial_cells() -> None:
    g = grid(6)
    seg = initial_segments(g, {"a": (0.0, 0.0), "b": (60.0, 60.0)}, {})
    assert set(seg) == {"a", "b"}
    assert len(seg["a"]) + len(seg["b"]) == 36 and not seg["a"] & seg["b"]
    assert math.isclose(
        account(g, seg, np.zeros(g.shape, dtype=np.int64), 1.0).segments[0].poa_before,
        len(seg["a"]) / 36,
    )
