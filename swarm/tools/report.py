"""`swarm report`: the paper's figures drawn from a mission recording.

Every `*_map`, `trajectories_3d`, `positions_vs_time` and `coverage_vs_time`
builds and returns a matplotlib Figure (Agg, no window), so tests can look at
the artists; `write_report` saves them all as PNGs and closes them.

- `trajectories_3d`: 3D paths of every UAV (Pose) and survivor (SurvivorState,
  z = 0) with an X-Y projection (paper Figs 7, 9, 11). One line per agent per axes,
  labelled with the agent id.
- `positions_vs_time`: x, y and z against sim time, one line per agent (Figs 8, 10, 12).
- `partition_map`: the Voronoi cells as the UAVs published them (one Polygon patch per
  cell), homes, observers and their radii, LKPs and finds (Figs 4, 5).
- `wbe_maps`: the weight and priority maps of every WBE start, recomputed with the
  partition in force at that moment (Fig. 3, drawn by `swarm.tools.plan.draw_wbe`).
- `coverage_vs_time`: fraction of grid cells covered by anyone against sim time.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from mcapio.recording import Recording  # noqa: E402
from schemas.messages import (  # noqa: E402
    Alert,
    Coverage,
    Detection,
    Heartbeat,
    Message,
    Partition,
    Plan,
    Pose,
    SurvivorState,
)
from schemas.scenario import Scenario  # noqa: E402
from swarm.mission.outcome import Outcome  # noqa: E402
from swarm.mission.search_theory import Accounting  # noqa: E402
from swarm.planners import wbe  # noqa: E402
from swarm.planners.partition import Capability, capability_of, sort_ids  # noqa: E402
from swarm.planners.partition import compute as compute_partition  # noqa: E402
from swarm.space.compass import bearing_from_heading  # noqa: E402
from swarm.space.coverage import from_runs  # noqa: E402
from swarm.space.grid import Cell, Grid, grid_of  # noqa: E402
from swarm.tools.plan import draw_wbe  # noqa: E402
from swarm.tools.plan import save as save_figure  # noqa: E402

Point = tuple[float, float]
M = TypeVar("M", bound=Message)


# --------------------------------------------------------------------------- reading


def _scenario(rec: Recording) -> Scenario | None:
    try:
        return rec.scenario()
    except (ValueError, KeyError):
        return None


def _grid(rec: Recording) -> Grid | None:
    sc = _scenario(rec)
    return grid_of(sc) if sc is not None else None


def _msgs(rec: Recording, kind: type[M]) -> list[M]:
    """Every message of one type, ordered by the sender's sim time (ties: file order)."""
    found = [r.message for r in rec.records if isinstance(r.message, kind)]
    return sorted(found, key=lambda m: float(getattr(m, "t", 0.0)))


def _end_t(rec: Recording) -> float:
    ts = [float(getattr(r.message, "t", r.t)) for r in rec.records if r.message is not None]
    return max((t for t in ts if t < 1e8), default=0.0)  # Liveliness carries wall time


def uav_tracks(rec: Recording) -> dict[str, NDArray[np.float64]]:
    """Per UAV (natural id order): Pose samples as rows (t, x, y, z), sorted by t."""
    rows: dict[str, list[tuple[float, float, float, float]]] = {}
    for p in _msgs(rec, Pose):
        rows.setdefault(p.uav, []).append((p.t, p.x, p.y, p.z))
    return {u: np.array(rows[u], dtype=float) for u in sort_ids(list(rows))}


def survivor_tracks(rec: Recording) -> dict[str, NDArray[np.float64]]:
    """Per survivor (natural id order): SurvivorState samples as rows (t, x, y, 0), sorted by t."""
    rows: dict[str, list[tuple[float, float, float, float]]] = {}
    for s in _msgs(rec, SurvivorState):
        rows.setdefault(s.survivor, []).append((s.t, s.position[0], s.position[1], 0.0))
    return {v: np.array(rows[v], dtype=float) for v in sort_ids(list(rows))}


def _capabilities(rec: Recording, members: Iterable[str]) -> dict[str, Capability] | None:
    """The scenario's capabilities of `members`, which weight a mixed team's partition as
    the UAVs weighed it (None: no scenario, or a member it does not know: plain Voronoi)."""
    sc = _scenario(rec)
    if sc is None:
        return None
    caps = {u.id: capability_of(u) for u in sc.uavs}
    return caps if all(m in caps for m in members) else None


def homes(rec: Recording) -> dict[str, Point]:
    """UAV homes: the scenario's, plus any UAV only known from its heartbeats."""
    out: dict[str, Point] = {}
    sc = _scenario(rec)
    if sc is not None:
        out.update({u.id: (float(u.home[0]), float(u.home[1])) for u in sc.uavs})
    for hb in _msgs(rec, Heartbeat):
        out.setdefault(hb.uav, (float(hb.home[0]), float(hb.home[1])))
    return {u: out[u] for u in sort_ids(list(out))}


def partition_versions(rec: Recording) -> list[str]:
    """Partition versions in the order they first appear (the first is the initial one)."""
    seen: dict[str, None] = {}
    for p in _msgs(rec, Partition):
        seen.setdefault(p.version, None)
    return list(seen)


def partition_polygons(rec: Recording, version: str | None = None) -> dict[str, list[Point]]:
    """Per UAV, the polygon of its first Partition message of `version` (default: the initial).

    Without any Partition message, the partition the scenario's roster implies."""
    parts = _msgs(rec, Partition)
    if not parts:
        grid, hs = _grid(rec), homes(rec)
        if grid is None or not hs:
            return {}
        polys = compute_partition(grid, hs, _capabilities(rec, hs)).polygons
        return {
            u: [(float(x), float(y)) for x, y in poly.exterior.coords]
            for u, poly in polys.items()
            if not poly.is_empty
        }
    version = version if version is not None else parts[0].version
    out: dict[str, list[Point]] = {}
    for p in parts:
        if p.version == version and p.uav not in out:
            out[p.uav] = [(float(x), float(y)) for x, y in p.polygon]
    return {u: out[u] for u in sort_ids(list(out))}


# --------------------------------------------------------------------------- drawing helpers


def _colours(rec: Recording) -> dict[str, str]:
    """One colour per agent: UAV k and survivor k share a colour, as the paper pairs them."""
    out: dict[str, str] = {}
    for k, u in enumerate(sort_ids(list(homes(rec)) + list(uav_tracks(rec)))):
        out.setdefault(u, f"C{k % 10}")
    for k, v in enumerate(survivor_tracks(rec)):
        out.setdefault(v, f"C{k % 10}")
    return out


def _area(ax: Axes, rec: Recording) -> None:
    sc = _scenario(rec)
    if sc is not None:
        w, h = sc.environment.width, sc.environment.height
        pad = 0.03 * max(w, h)
        ax.set_xlim(-pad, w + pad)
        ax.set_ylim(-pad, h + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")


def finds(rec: Recording) -> list[Detection]:
    """The first detection of each survivor."""
    first: dict[str, Detection] = {}
    for d in _msgs(rec, Detection):
        if d.survivor not in first or d.t_seen < first[d.survivor].t_seen:
            first[d.survivor] = d
    return list(first.values())


# --------------------------------------------------------------------------- figures


def trajectories_3d(rec: Recording) -> Figure:
    """3D trajectories of every UAV and survivor, and their X-Y projection (Figs 7, 9, 11)."""
    uavs, survivors = uav_tracks(rec), survivor_tracks(rec)
    col = _colours(rec)
    fig = Figure(figsize=(14, 6.5), layout="constrained")
    ax3: Any = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    for agents, ls, lw in ((uavs, "-", 1.4), (survivors, "--", 1.8)):
        for aid, a in agents.items():
            ax3.plot(a[:, 1], a[:, 2], a[:, 3], label=aid, color=col[aid], ls=ls, lw=lw)
            ax2.plot(a[:, 1], a[:, 2], label=aid, color=col[aid], ls=ls, lw=lw)
            ax3.scatter([a[0, 1]], [a[0, 2]], [a[0, 3]], color=col[aid], marker="o", s=18)
            ax2.scatter([a[0, 1]], [a[0, 2]], color=col[aid], marker="o", s=18)
    found = finds(rec)
    if found:
        fx = [d.position[0] for d in found]
        fy = [d.position[1] for d in found]
        ax3.scatter(fx, fy, [0.0] * len(found), color="red", marker="*", s=90, label="find")
        ax2.scatter(fx, fy, color="red", marker="*", s=90, label="find", zorder=5)
    sc = _scenario(rec)
    if sc is not None:
        ax3.set_xlim(0, sc.environment.width)
        ax3.set_ylim(0, sc.environment.height)
    zmax = max((float(a[:, 3].max()) for a in uavs.values()), default=1.0)
    ax3.set_zlim(0, max(zmax * 1.2, 1.0))
    ax3.set_xlabel("x east (m)")
    ax3.set_ylabel("y north (m)")
    ax3.set_zlabel("z up (m)")
    ax3.set_title("Trajectories")
    _area(ax2, rec)
    ax2.set_title("X-Y projection")
    if uavs or survivors:
        ax2.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    fig.suptitle(_title(rec, "UAV and survivor trajectories"))
    return fig


def positions_vs_time(rec: Recording) -> Figure:
    """x, y and z of every UAV and survivor against sim time (Figs 8, 10, 12)."""
    uavs, survivors = uav_tracks(rec), survivor_tracks(rec)
    col = _colours(rec)
    fig = Figure(figsize=(11, 9), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    for k, (ax, name) in enumerate(zip(axes, ("x east", "y north", "z up"), strict=True)):
        for agents, ls in ((uavs, "-"), (survivors, "--")):
            for aid, a in agents.items():
                ax.plot(a[:, 0], a[:, k + 1], ls=ls, color=col[aid], label=aid)
        ax.set_ylabel(f"{name} (m)")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("sim time (s)")
    if uavs or survivors:
        axes[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    fig.suptitle(_title(rec, "Variation in position"))
    return fig


def partition_map(rec: Recording, version: str | None = None) -> Figure:
    """The partition as published (one Polygon per cell), homes, observers, LKPs and finds.

    `version` picks a partition version (default: the initial one); see
    `partition_versions`. Observers with a sight radius get a Circle of that radius."""
    col = _colours(rec)
    fig = Figure(figsize=(8, 7.5), layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    polys = partition_polygons(rec, version)
    for uid, pts in polys.items():
        if len(pts) < 3:
            continue
        c = col.get(uid, "grey")
        ax.add_patch(
            Polygon(pts, closed=True, facecolor=c, edgecolor=c, alpha=0.3, lw=1.5, label=uid)
        )
    hs = homes(rec)
    if hs:
        hx, hy = zip(*hs.values(), strict=True)
        (line,) = ax.plot(hx, hy, "ks", ms=7, label="UAV home")
        line.set_gid("homes")
        for uid, (x, y) in hs.items():
            ax.annotate(uid, (x, y), textcoords="offset points", xytext=(5, 5), fontsize=8)
    sc = _scenario(rec)
    observers = sc.observers if sc is not None else []
    if observers:
        ox = [o.position[0] for o in observers]
        oy = [o.position[1] for o in observers]
        (line,) = ax.plot(ox, oy, "r^", ms=7, label="observer")
        line.set_gid("observers")
        for o in observers:
            if o.radius > 0:
                ax.add_patch(
                    Circle(o.position, o.radius, fill=False, edgecolor="red", ls=":", lw=1.0)
                )
    lkps = distinct_alerts(rec)
    if lkps:
        lx = [a.lkp[0] for a in lkps]
        ly = [a.lkp[1] for a in lkps]
        (line,) = ax.plot(lx, ly, "mX", ms=9, label="LKP (alert)")
        line.set_gid("lkp")
        span = sc.environment.width if sc is not None else max(lx + ly + [1.0])
        for a in lkps:
            tip = (
                a.lkp[0] + 0.06 * span * np.cos(a.heading),
                a.lkp[1] + 0.06 * span * np.sin(a.heading),
            )
            ax.annotate("", tip, a.lkp, arrowprops={"arrowstyle": "->", "color": "m", "lw": 1.2})
    found = finds(rec)
    if found:
        fx = [d.position[0] for d in found]
        fy = [d.position[1] for d in found]
        (line,) = ax.plot(fx, fy, "*", color="gold", mec="k", ms=14, label="find")
        line.set_gid("finds")
    _area(ax, rec)
    versions = partition_versions(rec)
    v = version if version is not None else (versions[0] if versions else "roster")
    ax.set_title(f"Partition {v} ({len(polys)} cells)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    fig.suptitle(_title(rec, "Partition of the area"))
    return fig


def distinct_alerts(rec: Recording) -> list[Alert]:
    seen: dict[tuple[str, Point], Alert] = {}
    for a in _msgs(rec, Alert):
        seen.setdefault((a.survivor, (float(a.lkp[0]), float(a.lkp[1]))), a)
    return list(seen.values())


@dataclass(frozen=True)
class WbeStart:
    """A UAV began WBE on an LKP: its `n`-th start, and the partition members then in force."""

    uav: str
    n: int
    t: float
    target: str | None
    lkp: Point
    heading: float
    members: tuple[str, ...]
    plan: Plan


def wbe_starts(rec: Recording) -> list[WbeStart]:
    """Every WBE start, from the Plan messages.

    A start is a `wbe` Plan with an LKP and heading whose UAV's previous plan was not a
    `wbe` plan for the same target and LKP. So a re-plan after a re-partition (same
    target, same LKP) is not a new start, and a re-aim at a fresher LKP is, as with
    the UAV's own `wbe_start` events. The partition in force is that UAV's latest
    Partition message at or before the plan (default: the whole roster)."""
    parts: dict[str, list[Partition]] = {}
    for p in _msgs(rec, Partition):
        parts.setdefault(p.uav, []).append(p)
    roster = tuple(homes(rec))
    prev: dict[str, Plan] = {}
    count: dict[str, int] = {}
    out: list[WbeStart] = []
    for plan in _msgs(rec, Plan):
        before = prev.get(plan.uav)
        prev[plan.uav] = plan
        if plan.mode != "wbe" or plan.lkp is None or plan.heading is None:
            continue
        if (
            before is not None
            and before.mode == "wbe"
            and before.target == plan.target
            and before.lkp == plan.lkp
        ):
            continue
        known = [p for p in parts.get(plan.uav, []) if p.t <= plan.t]
        members = tuple(known[-1].members) if known else roster
        count[plan.uav] = count.get(plan.uav, 0) + 1
        out.append(
            WbeStart(
                uav=plan.uav,
                n=count[plan.uav],
                t=plan.t,
                target=plan.target,
                lkp=(float(plan.lkp[0]), float(plan.lkp[1])),
                heading=float(plan.heading),
                members=members,
                plan=plan,
            )
        )
    return out


def own_cells(rec: Recording, start: WbeStart) -> frozenset[Cell] | None:
    """The cells `start.uav` owned under the partition in force (None: unknown, whole grid)."""
    grid = _grid(rec)
    hs = homes(rec)
    member_homes = {m: hs[m] for m in start.members if m in hs}
    if grid is None or start.uav not in member_homes:
        return None
    caps = _capabilities(rec, member_homes)
    return compute_partition(grid, member_homes, caps).cells_of(start.uav)


def wbe_map(rec: Recording, start: WbeStart) -> Figure:
    """Fig. 3 for one WBE start: `wbe.plan` over the UAV's own cells, drawn by `draw_wbe`."""
    grid = _grid(rec)
    if grid is None:
        raise ValueError("the recording holds no scenario, so the grid is unknown")
    p = wbe.plan(grid, start.lkp, start.heading, own_cells(rec, start))
    fig = draw_wbe(grid, p)
    poly = partition_polygons(rec, _version_of(rec, start)).get(start.uav, [])
    if len(poly) >= 3:
        for ax in fig.axes[:2]:
            ax.add_patch(Polygon(poly, closed=True, fill=False, edgecolor="white", lw=1.2))
    target = f" -> {start.target}" if start.target else ""
    fig.suptitle(
        f"{_mission(rec)}: {start.uav}{target}, WBE start {start.n} at t = {start.t:.2f} s, "
        f"LKP ({start.lkp[0]:.2f}, {start.lkp[1]:.2f}), "
        f"bearing {bearing_from_heading(start.heading):.0f} deg"
    )
    return fig


def _version_of(rec: Recording, start: WbeStart) -> str | None:
    known = [p for p in _msgs(rec, Partition) if p.uav == start.uav and p.t <= start.t]
    return known[-1].version if known else None


def wbe_maps(rec: Recording) -> list[Figure]:
    """One Fig. 3 per WBE start (see `wbe_starts`); none without a scenario."""
    if _grid(rec) is None:
        return []
    return [wbe_map(rec, s) for s in wbe_starts(rec)]


def coverage_series(
    rec: Recording, uav: str | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(t, fraction) of grid cells covered by everyone (or by `uav` alone) after each Coverage
    message, starting from (0, 0). Without a scenario the values are cell counts."""
    grid = _grid(rec)
    total = grid.nx * grid.ny if grid is not None else 1
    union: set[Cell] = set()
    ts, vals = [0.0], [0.0]
    # A polygon area counts each cell by its searchable part.
    weighed = grid is not None and grid.free is not None
    got = 0.0
    for c in _msgs(rec, Coverage):
        if uav is not None and c.uav != uav:
            continue
        cells = from_runs(c.runs)
        new = {x for x in cells if grid.contains(x)} if grid is not None else cells
        if weighed:
            assert grid is not None
            got += sum(grid.weight(x) for x in new - union)
        union |= new
        ts.append(c.t)
        vals.append(got / grid.searchable_cells() if weighed and grid else len(union) / total)
    return np.array(ts, dtype=float), np.array(vals, dtype=float)


def coverage_vs_time(rec: Recording) -> Figure:
    """Fraction of grid cells covered (union of every Coverage message) against sim time;
    the overall line has gid and label "all", one dashed line per UAV."""
    col = _colours(rec)
    fig = Figure(figsize=(9, 5), layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    t_end = _end_t(rec)
    t, f = coverage_series(rec)
    t, f = np.append(t, max(t_end, t[-1])), np.append(f, f[-1])
    (line,) = ax.plot(t, f, drawstyle="steps-post", color="k", lw=2.0, label="all")
    line.set_gid("all")
    for uid in sort_ids(list({c.uav for c in _msgs(rec, Coverage)})):
        tu, fu = coverage_series(rec, uid)
        tu, fu = np.append(tu, max(t_end, tu[-1])), np.append(fu, fu[-1])
        ax.plot(tu, fu, drawstyle="steps-post", ls="--", lw=1.0, color=col.get(uid), label=uid)
    fraction = _grid(rec) is not None
    ax.set_xlabel("sim time (s)")
    ax.set_ylabel("fraction of cells covered" if fraction else "cells covered")
    if fraction:
        ax.set_ylim(0, 1.02)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    final = f"{f[-1]:.1%}" if fraction else f"{f[-1]:.0f} cells"
    ax.set_title(f"Coverage: {final} at t = {t[-1]:.1f} s")
    fig.suptitle(_title(rec, "Area covered"))
    return fig


# --------------------------------------------------------------------------- output


def search_theory(rec: Recording) -> Accounting | None:
    """POD, POA and POS per initial UAV cell, from the plans in the recording (see
    `swarm.mission.search_theory`); None without a scenario."""
    sc = _scenario(rec)
    if sc is None:
        return None
    outcome = Outcome(sc)
    for p in _msgs(rec, Plan):
        outcome.take(p)
    return outcome.search_theory(_end_t(rec))


def poa_map(rec: Recording) -> Figure:
    """Each cell's probability of area at the end (uniform prior, Bayes after the passes
    flown), the initial cells (segments) outlined with their POD and POA after."""
    fig = Figure(figsize=(8, 7.5), layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    acc, grid = search_theory(rec), _grid(rec)
    if acc is None or grid is None:
        return fig
    im = ax.imshow(
        acc.poa_after.T,
        origin="lower",
        extent=(0.0, grid.nx * grid.cell, 0.0, grid.ny * grid.cell),
        cmap="viridis",
        vmin=0.0,
    )
    fig.colorbar(im, ax=ax, label="POA after (per cell)")
    polys = partition_polygons(rec, None)
    for pts in polys.values():
        if len(pts) >= 3:
            ax.add_patch(Polygon(pts, closed=True, fill=False, edgecolor="white", lw=1.2))
    for seg in acc.segments:
        pts = polys.get(seg.uav, [])
        if len(pts) < 3:
            continue
        # Inside the drawn area: the vertices' mean, clipped to the grid.
        x = min(max(float(np.mean([p[0] for p in pts])), 0.0), grid.width)
        y = min(max(float(np.mean([p[1] for p in pts])), 0.0), grid.height)
        ax.annotate(
            f"{seg.uav}\nPOD {seg.pod:.2f}\nPOA {seg.poa_before:.2f}→{seg.poa_after:.2f}",
            (x, y),
            ha="center",
            va="center",
            fontsize=8,
            bbox={"boxstyle": "round", "facecolor": "white", "alpha": 0.7, "lw": 0},
        )
    _area(ax, rec)
    ax.set_xlim(0.0, grid.width)
    ax.set_ylim(0.0, grid.height)
    ax.set_title(f"POA per cell at the end: cumulative POS {acc.pos:.3f}, pd {acc.pd:g} a pass")
    fig.suptitle(_title(rec, "Search-theory accounting"))
    return fig


def _mission(rec: Recording) -> str:
    sc = _scenario(rec)
    if sc is not None and sc.mission:
        return sc.mission
    return rec.metadata.get("scenario", {}).get("mission", "mission")


def _title(rec: Recording, what: str) -> str:
    return f"{_mission(rec)}: {what}"


def _figures(rec: Recording) -> Iterator[tuple[str, Figure]]:
    """(name suffix, figure), built one at a time so that each can be closed once saved."""
    yield "trajectories", trajectories_3d(rec)
    yield "positions", positions_vs_time(rec)
    versions = partition_versions(rec)
    yield "partition", partition_map(rec, versions[0] if versions else None)
    for k, v in enumerate(versions[1:], start=2):
        yield f"partition-{k}", partition_map(rec, v)
    if _grid(rec) is not None:
        for s in wbe_starts(rec):
            yield f"wbe-{s.uav}-{s.n}", wbe_map(rec, s)
    yield "coverage", coverage_vs_time(rec)
    if _grid(rec) is not None:
        yield "poa", poa_map(rec)


def write_report(rec: Recording, out_dir: Path, stem: str) -> list[Path]:
    """Save every figure as `<out_dir>/<stem>-<name>.png` and return the paths, in order:
    trajectories, positions, partition (later versions: partition-2, ...),
    wbe-<uav>-<n> per WBE start, coverage, poa (the POA per cell at the end)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    for name, fig in _figures(rec):
        path = out_dir / f"{stem}-{name}.png"
        save_figure(fig, path)
        paths.append(path)
    return paths
