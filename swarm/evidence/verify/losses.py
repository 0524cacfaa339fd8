"""No false loss: every member a UAV says it lost, a fault or a Leave explains."""

from __future__ import annotations

from swarm.evidence.history import loss_explained
from swarm.evidence.verify.common import Facts, Result, Violation, ev


def check_losses(f: Facts) -> Result:
    """Every "lost=X" a UAV says is explained by a fault of X or of itself (kill, freeze,
    cut: from its announcement until `loss_s` after it heals), a split between the two,
    or X's Leave. (A router kill explains none: every client lists every router and
    fails over within `FAILOVER_GRACE_S`.)"""
    b = f.bounds
    left = {u: lv.t for u, lv in f.leaves.items()}
    out: list[Violation] = []
    n = 0
    for c in sorted(f.changes, key=lambda c: c.t):
        for x in c.lost:
            n += 1
            if loss_explained(f.faults, left, c.uav, x, c.t, b.loss_s, b.stop_s):
                continue
            out.append(
                Violation("loss", c.uav, c.t, f"lost {x} with no fault to explain it", [ev(c)])
            )
    return n, out, 0
