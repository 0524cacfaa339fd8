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
    for e in sorted((e for e in f.events if e.kind == "membership"), key=lambda e: e.t):
        lost = _field(e.detail, "lost")
        for x in lost:
            n += 1
            if _explained(f, e.agent, x, e.t, b):
                continue
            out.append(
                Violation("loss", e.agent, e.t, f"lost {x} with no fault to explain it", [ev(e)])
            )
    return n, out, 0


def _field(detail: str, name: str) -> list[str]:
    """The comma-separated ids of `name=a,b` in an Event's detail (none if absent)."""
    for tok in detail.split():
        if tok.startswith(name + "="):
            return [s for s in tok[len(name) + 1 :].split(",") if s]
    return []


def _explained(f: Facts, who: str, x: str, t: float, b: Bounds) -> bool:
    """`who` losing `x` at t is explained by x's Leave, a kill, freeze or cut of either,
    or a split between them (or one with unnamed sides)."""
    left = {u: lv.t for u, lv in f.leaves.items()}
    return loss_explained(f.faults, left, who, x, t, b.loss_s, b.stop_s)
