"""Every alert acted on: an owner of the alert's cell, once free, searches for it in time."""

from __future__ import annotations

import math
from bisect import bisect_right
from collections import defaultdict
from dataclasses import dataclass

from schemas.messages import Alert, Plan
from swarm.evidence.verify.common import Facts, Result, Violation, ev, pt
from swarm.space.grid import Cell

SEARCHING = ("wbe", "pmap")
FREE = ("lawnmower", "resume", "done")
"""Modes in which a UAV takes up an alert in its cell at once (`swarm.uav`)."""


@dataclass(frozen=True)
class _Context:
    """What every sighting is judged against, gathered once from the history."""

    # The first time each survivor was found.
    found_t: dict[str, float]
    # Every search plan with a target, by sim time.
    searches: list[Plan]
    # The sightings of each survivor.
    by_survivor: dict[str, list[Alert]]
    # When a plan, partition, fault or leave may have changed who is a free owner.
    moments: list[float]


def check_alerts(f: Facts) -> Result:
    """After each sighting reported, a UAV owning its LKP's cell starts a search for that
    survivor within `alert_s` of the first moment such an owner is up and free (`FREE`);
    if the owner is lost, the new owner does. A find, a search already on, or a fresher
    sighting of the same survivor meanwhile also satisfies it."""
    if f.scenario.strategy != "wbe":
        f.notes.append(
            f"alert: not judged under strategy {f.scenario.strategy!r} "
            "(only WBE promises a search per alert)"
        )
        return 0, [], 0
    out: list[Violation] = []
    skipped = 0
    sightings = _sightings(f)
    ctx = _context(f, sightings)
    for a in sightings:
        found, unjudged = _judge(f, ctx, a)
        if unjudged:
            skipped += 1
        elif found is not None:
            out.append(found)
    return len(sightings), out, skipped


def _sightings(f: Facts) -> list[Alert]:
    """The first alert heard of each sighting (survivor and t_seen), in order heard."""
    sightings: dict[tuple[str, float], Alert] = {}
    for a in sorted(f.alerts, key=lambda a: a.t):
        sightings.setdefault((a.survivor, a.t_seen), a)
    return list(sightings.values())


def _context(f: Facts, sightings: list[Alert]) -> _Context:
    """First finds, search plans, sightings by survivor and the moments of change."""
    found_t: dict[str, float] = {}
    for d in f.detections:
        found_t[d.survivor] = min(found_t.get(d.survivor, math.inf), d.t_seen)
    searches = sorted(
        (p for ps in f.plans.values() for p in ps if p.mode in SEARCHING and p.target is not None),
        key=lambda p: p.t,
    )
    by_survivor: dict[str, list[Alert]] = defaultdict(list)
    for a in sightings:
        by_survivor[a.survivor].append(a)
    moments = sorted(
        {p.t for ps in f.plans.values() for p in ps}
        | {p.t for ps in f.partitions.values() for p in ps}
        | {t for x in f.faults for t in (x.t0, x.t1) if math.isfinite(t)}
        | {lv.t for lv in f.leaves.values()}
    )
    return _Context(found_t, searches, by_survivor, moments)


def _judge(f: Facts, ctx: _Context, a: Alert) -> tuple[Violation | None, bool]:
    """One sighting: its violation (or None), and whether it could not be judged (no
    owner was ever up and free)."""
    sid = a.survivor
    if ctx.found_t.get(sid, math.inf) <= a.t:
        return None, False
    if any(_searching(f, u, sid, a.t) for u in f.specs):
        return None, False
    cell = f.grid.cell_of(*a.lkp)
    free, taken = _free_owner_from(f, a, cell, ctx.moments)
    if taken:
        return None, False
    if free is None:
        return None, True
    return _acted_on(f, ctx, a, cell, free)


def _free_owner_from(
    f: Facts, a: Alert, cell: Cell, moments: list[float]
) -> tuple[tuple[float, str] | None, bool]:
    """The first moment from the alert on that an owner of `cell` is up and free, and who
    (or None); and whether a search took the alert up first. An owner lost before its
    deadline hands the alert on: the search for a free owner goes on from then."""
    b = f.bounds
    sid = a.survivor
    start = bisect_right(moments, a.t)
    free: tuple[float, str] | None = None
    ts = [a.t, *moments[start:]]
    k = 0
    while k < len(ts):
        t = ts[k]
        k += 1
        if t > a.t and any(_searching(f, u, sid, t) for u in f.specs):
            return None, True  # taken up by an owner once it was done with another
        owner = next((u for u in f.specs if _free_owner(f, u, cell, t)), None)
        if owner is None:
            continue
        free = (t, owner)
        # An owner lost before its deadline hands the alert on: look again from then.
        lost = next(
            (
                j
                for j in range(k, len(ts))
                if ts[j] <= t + b.alert_s
                and not _searching(f, owner, sid, ts[j])
                and not _free_owner(f, owner, cell, ts[j])
            ),
            None,
        )
        if lost is None:
            break
        free, k = None, lost
    return free, False


def _acted_on(
    f: Facts, ctx: _Context, a: Alert, cell: Cell, free: tuple[float, str]
) -> tuple[Violation | None, bool]:
    """A search for the survivor by `alert_s` after its owner was free, or a find or a
    fresher sighting by then; not judged if the history ends before that deadline."""
    sid = a.survivor
    deadline = free[0] + f.bounds.alert_s
    if ctx.found_t.get(sid, math.inf) <= deadline:
        return None, False
    acted = next(
        (p.t for p in ctx.searches if p.target == sid and a.t_seen <= p.t <= deadline), None
    )
    if acted is not None:
        f.note("alert_reaction_s", acted - free[0])
        return None, False
    if any(x.t_seen > a.t_seen and x.t <= deadline for x in ctx.by_survivor[sid]):
        return None, False
    if deadline > f.t_end:  # nothing yet, but the history ends before the bound
        return None, True
    owner_plan = f.lives[free[1]].plan_at(free[0])
    return Violation(
        "alert",
        free[1],
        deadline,
        f"alert for {sid} (LKP {pt(a.lkp)}, cell {cell[0]},{cell[1]}, "
        f"seen t={a.t_seen:.2f}) "
        f"in its cell since t={free[0]:.2f}, "
        f"free ({owner_plan.mode if owner_plan else '-'}), "
        f"and no search for it by t={deadline:.2f}",
        [ev(a)] + ([ev(owner_plan)] if owner_plan is not None else []),
    ), False


def _searching(f: Facts, uav: str, sid: str, t: float) -> bool:
    """`uav` is up at t and searching for `sid`."""
    plan = f.lives[uav].plan_at(t)
    return plan is not None and plan.mode in SEARCHING and plan.target == sid and not f.down(uav, t)


def _free_owner(f: Facts, uav: str, cell: Cell, t: float) -> bool:
    """`uav` is up at t, has not left, flies a FREE mode and owns `cell` in its partition."""
    if f.down(uav, t) or f.left_by(uav, t):
        return False
    plan = f.lives[uav].plan_at(t)
    if plan is None or plan.mode not in FREE:
        return False
    members = f.members_at(uav, t)
    return members is not None and f.answers(uav, members, cell)
