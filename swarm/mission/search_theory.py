"""Search-theory accounting, as SAR planners report it: POD, POA and POS per segment.

The segments are the UAVs' initial cells (the partition among the whole roster; cells
change at re-partitions, segments do not). The prior is uniform over the searchable
area: a cell's probability of area (POA) is its searchable part over the whole. A cell
swept by k flown plans has POD = 1 - (1 - pd)^k, pd being the camera's chance per pass
(`swarm.uav.camera`). A segment's POD is its cells' POD weighted by their POA, its
probability of success POS = POA x POD, and its POA after the search is the Bayes
posterior, POA x (1 - POD) / (1 - the total POS).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from schemas.messages import Plan
from swarm.planners.partition import Capability
from swarm.planners.partition import compute as compute_partition
from swarm.space.coverage import swept_paths
from swarm.space.grid import Cell, Grid
from swarm.space.motion import track_of

PRIOR = "uniform over the searchable area"


@dataclass(frozen=True)
class Segment:
    """One initial cell's accounting."""

    uav: str
    cells: int
    area_m2: float
    poa_before: float
    pod: float
    pos: float
    poa_after: float


@dataclass(frozen=True)
class Accounting:
    """Every segment's accounting, the total POS, and the cell maps behind them."""

    pd: float
    segments: list[Segment]
    pos: float
    # Per grid cell: passes flown over it, its POD, and its POA before and after.
    passes: NDArray[np.int64]
    pod: NDArray[np.float64]
    poa_before: NDArray[np.float64]
    poa_after: NDArray[np.float64]


def passes_per_cell(
    grid: Grid, flights: Mapping[str, Sequence[Plan]], radius: Mapping[str, float], t_end: float
) -> NDArray[np.int64]:
    """How many flown plans swept each cell: a plan is flown from its time until the same
    UAV's next plan (or t_end); a flight home or a hold sweeps nothing, as in the UAVs'
    own coverage."""
    count = np.zeros(grid.nx * grid.ny, dtype=np.int64)
    for uav, plans in flights.items():
        order = sorted(plans, key=lambda p: p.t)
        paths = []
        for k, p in enumerate(order):
            if p.mode in ("return", "done") or not p.waypoints:
                continue
            t1 = order[k + 1].t if k + 1 < len(order) else t_end
            if t1 > p.t:
                paths.append(track_of(p).path_between(max(p.t, p.t_start), t1))
        _, flat = swept_paths(grid, paths, radius[uav])
        np.add.at(count, flat, 1)
    return count.reshape(grid.shape)


def account(
    grid: Grid, segments: Mapping[str, Iterable[Cell]], passes: NDArray[np.int64], pd: float
) -> Accounting:
    """POD, POA before and after, and POS per segment, from the passes over each cell."""
    weight = grid.searchable_fraction if grid.free is not None else np.ones(grid.shape)
    poa0 = weight / weight.sum()
    pod = 1.0 - (1.0 - pd) ** passes
    pos_total = float((poa0 * pod).sum())
    poa1 = poa0 * (1.0 - pod) / (1.0 - pos_total) if pos_total < 1.0 else np.zeros(grid.shape)
    out = []
    for uav, cells in segments.items():
        idx = tuple(np.array(sorted(cells), dtype=np.int64).reshape(-1, 2).T)
        a = float(poa0[idx].sum())
        seg_pod = float((poa0[idx] * pod[idx]).sum() / a) if a > 0 else 0.0
        out.append(
            Segment(
                uav=uav,
                cells=len(idx[0]),
                area_m2=float(weight[idx].sum()) * grid.cell * grid.cell,
                poa_before=a,
                pod=seg_pod,
                pos=a * seg_pod,
                poa_after=float(poa1[idx].sum()),
            )
        )
    return Accounting(pd, out, pos_total, passes, pod, poa0, poa1)


def initial_segments(
    grid: Grid, homes: Mapping[str, tuple[float, float]], capabilities: Mapping[str, Capability]
) -> dict[str, frozenset[Cell]]:
    """Each UAV's cell in the partition among the whole roster: the search's segments."""
    part = compute_partition(grid, dict(homes), dict(capabilities))
    return {u: part.cells_of(u) for u in homes}


def segment_doc(seg: Segment) -> dict[str, float | int | str]:
    """A segment as the summary's JSON gives it."""
    return {
        "uav": seg.uav,
        "cells": seg.cells,
        "area_m2": round(seg.area_m2, 1),
        "poa_before": round(seg.poa_before, 4),
        "pod": round(seg.pod, 4),
        "pos": round(seg.pos, 4),
        "poa_after": round(seg.poa_after, 4),
    }


def table(acc: Accounting) -> list[str]:
    """The accounting as lines for a terminal."""
    lines = [
        f"search theory (segments: the initial cells; prior {PRIOR}; pd {acc.pd:g} a pass)",
        f"  {'segment':<10}{'cells':>6}{'POA before':>12}{'POD':>8}{'POS':>8}{'POA after':>11}",
    ]
    for s in acc.segments:
        lines.append(
            f"  {s.uav:<10}{s.cells:>6}{s.poa_before:>12.3f}{s.pod:>8.3f}{s.pos:>8.3f}"
            f"{s.poa_after:>11.3f}"
        )
    lines.append(f"  cumulative POS {acc.pos:.3f}")
    return lines
