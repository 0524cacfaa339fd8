"""Honest coverage: every cell a UAV claims, its footprint swept while it flew, in time."""

from __future__ import annotations

import math
from collections.abc import Sequence

from swarm.evidence.verify.common import Facts, Result, Violation, ev, reach_unheard
from swarm.space.coverage import from_runs, swept_cells
from swarm.space.grid import Cell, uav_radius

_CHUNK_S = 5.0


def check_coverage(f: Facts) -> Result:
    """Every cell a UAV claims, its footprint swept while flying (not frozen, not dead),
    no later than it claims it."""
    b = f.bounds
    out: list[Violation] = []
    n = 0
    unknown = 0
    for uid, covs in f.coverage.items():
        if uid not in f.specs:
            continue
        swept = _swept(f, uid)
        claimed: set[Cell] = set()
        for c in covs:
            cells = {x for x in from_runs(c.runs) if f.grid.contains(x)} - claimed
            claimed |= cells
            n += len(cells)
            never = sorted(x for x in cells if x not in swept)
            # Plans made while unheard may be lost: what it swept then is not known.
            blind = [x for x in never if reach_unheard(f, uid, f.grid.center(x), c.t)]
            unknown += len(blind)
            never = [x for x in never if x not in blind]
            early = sorted(x for x in cells if x in swept and swept[x] > c.t + b.stop_s)
            # Swept later by the plan heard, but maybe sooner by one made while unheard.
            blind = [x for x in early if reach_unheard(f, uid, f.grid.center(x), c.t)]
            unknown += len(blind)
            early = [x for x in early if x not in blind]
            if never:
                out.append(
                    Violation(
                        "coverage",
                        uid,
                        c.t,
                        f"claims {len(never)} cell(s) its track never swept while flying: "
                        f"{_cells(never)}",
                        [ev(c)],
                    )
                )
            if early:
                out.append(
                    Violation(
                        "coverage",
                        uid,
                        c.t,
                        f"claims {len(early)} cell(s) before it swept them "
                        f"(from t={min(swept[x] for x in early):.2f}): {_cells(early)}",
                        [ev(c)],
                    )
                )
    return n, out, unknown


def _swept(f: Facts, uid: str) -> dict[Cell, float]:
    """Each cell the UAV's footprint (`position_m` wider) swept while it flew, with the
    earliest sim time it may have been swept (the start of the stretch of flight that
    swept it). Each stretch reaches back as far as it takes to fly a cell's diagonal and
    the footprint's diameter, so that no cell falls between two stretches."""
    spec = f.specs[uid]
    radius = uav_radius(spec) + f.bounds.position_m
    back = (2 * radius + f.grid.cell * math.sqrt(2.0)) / spec.speed
    first: dict[Cell, float] = {}
    for a, b, tr in f.lives[uid].flying(f.t_end + _CHUNK_S):
        if not math.isfinite(b):
            b = max(a, tr.t_end)
        # The breaks of the track, in stretches of at most _CHUNK_S.
        cuts = sorted({a, b, *tr.inside(a, b)})
        stretch: list[float] = [cuts[0]]
        for t in cuts[1:]:
            while t - stretch[-1] > _CHUNK_S:
                stretch.append(stretch[-1] + _CHUNK_S)
            stretch.append(t)
        for u, v in zip(stretch, stretch[1:], strict=False):
            if v <= u:
                continue
            u = max(a, u - back)
            for c in swept_cells(f.grid, tr.path_between(u, v), radius):
                if c not in first or u < first[c]:
                    first[c] = u
    return first


def _cells(cells: Sequence[Cell]) -> str:
    """Cells as `i,j`, the first eight, and how many more."""
    shown = " ".join(f"{i},{j}" for i, j in cells[:8])
    return shown + (f" ... (+{len(cells) - 8})" if len(cells) > 8 else "")
