"""No false loss: every member a UAV says it lost, a fault or a Leave explains."""

from __future__ import annotations

from swarm.history import loss_explained
from swarm.verify.common import Bounds, Facts, Result, Violation, ev


def check_losses(f: Facts) -> Result:
    """Every "lost=X" a UAV says is explained by a fault of X or of itself (kill, freeze,
    cut: from its announcement until `loss_s` after it heals), a split between the two,
    or X's Leave. (A router kill explains none: every client lists every router and
    fails over within `FAILOVER_GRACE_S`.)"""
    b = f.bounds
    out: list[Violation] = []
    n = 0
    for c in sorted(f.changes, key=lambda c: c.t):
        for x in c.lost:
            n += 1
            if _explained(f, c.uav, x, c.t, b):
                continue
            out.append(
                Violation("loss", c.uav, c.t, f"lost {x} with no fault to explain it", [ev(c)])
            )
    return n, out, 0


def _explained(f: Facts, who: str, x: str, t: float, b: Bounds) -> bool:
    """`who` losing `x` at t is explained by x's Leave, a kill, freeze or cut of either,
    or a split between them (or one with unnamed sides)."""
    left = {u: lv.t for u, lv in f.leaves.items()}
    return loss_explained(f.faults, left, who, x, t, b.loss_s, b.stop_s)
