"""No false loss: every member a UAV says it lost, a fault or a Leave explains."""

from __future__ import annotations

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
    lv = f.leaves.get(x)
    if lv is not None and lv.t <= t:
        return True
    for flt in f.faults:
        if (
            flt.kind in ("kill", "freeze", "cut")
            and flt.agent in (x, who)
            and flt.covers(t, b.loss_s, b.stop_s)
        ):
            return True
        if flt.kind == "split" and flt.covers(t, b.loss_s, b.stop_s):
            if not flt.groups:
                return True
            side = {u: k for k, g in enumerate(flt.groups) for u in g}
            if side.get(x) != side.get(who):
                return True
    return False
