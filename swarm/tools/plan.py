"""`swarm plan`: one planner's order and maps, as JSON and as the paper's Fig. 3 figure."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap, LogNorm  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from swarm.planners import lawnmower  # noqa: E402
from swarm.planners.partition import Capability, Partition, sweep_times  # noqa: E402
from swarm.planners.pmap import PathPlan  # noqa: E402
from swarm.planners.wbe import WbePlan  # noqa: E402
from swarm.space.compass import bearing_from_heading  # noqa: E402
from swarm.space.grid import Cell, Grid  # noqa: E402


def wbe_json(p: WbePlan) -> dict[str, Any]:
    """The documented `--json` shape; `weight_map[i][j]` is cell (i east, j north)."""
    return {
        "order": [list(c) for c in p.order],
        "N": p.weights.N,
        "weights": p.weights.as_dict(),
        "weight_map": p.weight_map.tolist(),
        "lkp_cell": list(p.lkp),
        "bearing_deg": round(bearing_from_heading(p.heading), 6),
    }


def lawnmower_json(grid: Grid, order: list[Cell], start: tuple[float, float]) -> dict[str, Any]:
    return {
        "order": [list(c) for c in order],
        "cells": len(order),
        "length_m": round(lawnmower.path_length(grid, start, order), 3),
    }


def _ratio(times: dict[str, float]) -> float | None:
    """Slowest over fastest sweep time (None when a UAV has no cells to sweep)."""
    lo = min(times.values())
    return round(max(times.values()) / lo, 4) if lo > 0 else None


def partition_json(
    part: Partition, voronoi: Partition, caps: dict[str, Capability]
) -> dict[str, Any]:
    """The documented `plan partition --json` shape: per UAV its cells and lawnmower sweep
    time under `part` (the partition the UAVs use) and under plain `voronoi`, and each
    partition's slowest/fastest sweep-time ratio."""
    t_part, t_vor = sweep_times(part, caps), sweep_times(voronoi, caps)
    weights = part.weights or (0.0,) * len(part.members)
    return {
        "method": "voronoi" if part.weights is None else "power",
        "members": list(part.members),
        "version": part.version,
        "uavs": [
            {
                "id": m,
                "speed": caps[m].speed,
                "budget_s": round(caps[m].budget, 3),
                "weight": round(w, 3),
                "cells": len(part.cells_of(m)),
                "sweep_s": round(t_part[m], 3),
                "voronoi_cells": len(voronoi.cells_of(m)),
                "voronoi_sweep_s": round(t_vor[m], 3),
            }
            for m, w in zip(part.members, weights, strict=True)
        ],
        "ratio": _ratio(t_part),
        "voronoi_ratio": _ratio(t_vor),
    }


def draw_partition(part: Partition, voronoi: Partition, caps: dict[str, Capability]) -> Figure:
    """Owner maps, polygons and homes of `part` and of plain `voronoi`, side by side, each
    UAV labelled with its speed and sweep time."""
    grid = part.grid
    fig, axes = plt.subplots(1, 2, figsize=(11, 5.2), constrained_layout=True)
    n = len(part.members)
    base = plt.get_cmap("tab10" if n <= 10 else "tab20")
    cmap = ListedColormap([base(k % base.N) for k in range(max(n, 1))])
    for ax, p in zip(axes, (part, voronoi), strict=True):
        times = sweep_times(p, caps)
        ax.imshow(
            p.owner.T,
            origin="lower",
            extent=_extent(grid),
            cmap=cmap,
            vmin=-0.5,
            vmax=n - 0.5,
            alpha=0.45,
        )
        for k, m in enumerate(p.members):
            poly = p.polygons[m]
            if not poly.is_empty:
                xs, ys = poly.exterior.xy
                ax.plot(xs, ys, "-", color="k", lw=0.8)
            hx, hy = p.homes[k]
            ax.plot([hx], [hy], "o", color=cmap(k), mec="k", ms=8)
            # label on the side of the home that faces the middle of the area
            right, up = hx < grid.width / 2, hy < grid.height / 2
            ax.annotate(
                f"{m} {caps[m].speed:g} m/s\n{len(p.cells_of(m))} cells, {times[m]:.0f} s",
                (hx, hy),
                textcoords="offset points",
                xytext=(6 if right else -6, 6 if up else -6),
                ha="left" if right else "right",
                va="bottom" if up else "top",
                fontsize="small",
            )
        ratio = _ratio(times)
        kind = "Voronoi" if p.weights is None else "power diagram"
        shown = f"{ratio:.2f}" if ratio is not None else "n/a"
        ax.set_title(f"{kind}: slowest / fastest sweep {shown}")
        ax.set_xlim(0, grid.width)
        ax.set_ylim(0, grid.height)
        ax.set_xlabel("x east (m)")
        ax.set_ylabel("y north (m)")
    return fig


def _rank_map(grid: Grid, order: list[Cell]) -> np.ndarray:
    ranks = np.full(grid.shape, np.nan)
    for k, c in enumerate(order):
        ranks[c] = k + 1
    return ranks


def _extent(grid: Grid) -> tuple[float, float, float, float]:
    return (0.0, grid.nx * grid.cell, 0.0, grid.ny * grid.cell)


def draw_wbe(grid: Grid, p: WbePlan) -> Figure:
    """Density-of-weights map and priority-of-waypoints map side by side (paper Fig. 3)."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 5), constrained_layout=True)
    w = np.where(p.weight_map > 0, p.weight_map, np.nan).astype(float)
    im = a.imshow(w.T, origin="lower", extent=_extent(grid), cmap="viridis", norm=LogNorm())
    a.set_title(f"Density of weights (N = {p.weights.N})")
    fig.colorbar(im, ax=a, label="weight (log)")
    ranks = _rank_map(grid, p.order)
    im2 = b.imshow(ranks.T, origin="lower", extent=_extent(grid), cmap="plasma_r")
    pts = np.array([grid.center(c) for c in p.order]) if p.order else np.zeros((0, 2))
    b.plot(pts[:, 0], pts[:, 1], "-", color="white", lw=0.6, alpha=0.8)
    b.set_title("Priority of waypoints (1 = first)")
    fig.colorbar(im2, ax=b, label="visit order")
    lx, ly = grid.center(p.lkp)
    for ax in (a, b):
        ax.plot([lx], [ly], "r*", ms=12, label="LKP")
        ax.arrow(
            lx,
            ly,
            np.cos(p.heading) * 2 * grid.cell,
            np.sin(p.heading) * 2 * grid.cell,
            color="red",
            width=0.05 * grid.cell,
            length_includes_head=True,
        )
        ax.set_xlabel("x east (m)")
        ax.set_ylabel("y north (m)")
    a.legend(loc="upper right")
    return fig


def draw_lawnmower(grid: Grid, order: list[Cell], start: tuple[float, float]) -> Figure:
    fig, ax = plt.subplots(figsize=(6, 5.5), constrained_layout=True)
    ranks = _rank_map(grid, order)
    im = ax.imshow(ranks.T, origin="lower", extent=_extent(grid), cmap="plasma_r")
    pts = np.array([start] + [grid.center(c) for c in order])
    ax.plot(pts[:, 0], pts[:, 1], "-", color="white", lw=0.8)
    ax.plot([start[0]], [start[1]], "go", ms=8, label="start")
    ax.set_title(f"Lawnmower order ({len(order)} cells)")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.legend(loc="upper right")
    fig.colorbar(im, ax=ax, label="visit order")
    return fig


def pmap_json(
    grid: Grid, mass: np.ndarray, path: PathPlan, start: tuple[float, float], t: float
) -> dict[str, Any]:
    """The documented `--json` shape of `swarm plan pmap`; `mass_map[i][j]` is cell (i, j)."""
    return {
        "t": t,
        "start": list(start),
        "order": [list(c) for c in path.cells],
        "arrival": [round(x, 3) for x in path.arrival],
        "gain": [round(g, 6) for g in path.gain],
        "expected_gain": round(float(sum(path.gain)), 6),
        "mass": round(float(mass.sum()), 6),
        "mass_map": np.round(mass, 6).tolist(),
    }


def draw_pmap(
    grid: Grid, mass: np.ndarray, path: PathPlan, start: tuple[float, float], t: float
) -> Figure:
    """The survivor's probability map at the planning time, and the planned path on it."""
    fig, ax = plt.subplots(figsize=(6.5, 5.5), constrained_layout=True)
    m = np.where(mass > 0, mass, np.nan)
    im = ax.imshow(m.T, origin="lower", extent=_extent(grid), cmap="viridis")
    pts = np.array([start] + [grid.center(c) for c in path.cells])
    ax.plot(pts[:, 0], pts[:, 1], "-o", color="tab:red", lw=1.0, ms=3)
    ax.plot([start[0]], [start[1]], "ro", ms=7, label="UAV")
    ax.set_title(
        f"pmap at t = {t:g} s: mass left {mass.sum():.2f}, "
        f"{len(path.cells)} cells gain {sum(path.gain):.2f}"
    )
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.legend(loc="upper right")
    fig.colorbar(im, ax=ax, label="probability per cell")
    return fig


def save(fig: Figure, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
