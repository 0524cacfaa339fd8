"""Honest detections: the survivor was where the UAV says, and inside its footprint."""

from __future__ import annotations

import math

from schemas.messages import Detection
from swarm.evidence.verify.common import Facts, Result, Violation, ev, pt, reach_unheard
from swarm.space.grid import uav_radius


def check_detections(f: Facts) -> Result:
    """At t_seen the survivor was where the UAV says, and inside the UAV's footprint."""
    out: list[Violation] = []
    unknown = 0
    seen: set[tuple[str, str, float]] = set()
    for d in f.detections:
        if (d.uav, d.survivor, d.t_seen) in seen:
            continue
        seen.add((d.uav, d.survivor, d.t_seen))
        if d.uav not in f.specs:
            continue
        found, unjudged = _judge(f, d)
        if unjudged:
            unknown += 1
        elif found is not None:
            out.append(found)
    return len(seen), out, unknown


def _judge(f: Facts, d: Detection) -> tuple[Violation | None, bool]:
    """One detection: its violation (or None), and whether it could not be judged."""
    truth = f.truth_at(d.survivor, d.t_seen, d.uav)
    if not truth:
        why = f"{d.survivor}: no truth of it by then"
        return Violation("detection", d.uav, d.t_seen, why, [ev(d)]), False
    off = min(math.dist(d.position, p) for p in truth)
    f.note("detection_position_error_m", off)
    if off > f.bounds.position_m:
        why = (
            f"{d.survivor} reported at {pt(d.position)}, "
            f"{off:.2f} m from where it was {pt(truth[0])}"
        )
        return Violation("detection", d.uav, d.t_seen, why, [ev(d)]), False
    return _beyond_footprint(f, d, truth)


def _beyond_footprint(
    f: Facts, d: Detection, truth: list[tuple[float, float]]
) -> tuple[Violation | None, bool]:
    """The survivor (where it truly was) inside the UAV's footprint at t_seen; not judged
    where the UAV was unheard and could have reached it for all the history shows."""
    b = f.bounds
    radius = uav_radius(f.specs[d.uav])
    life = f.lives.get(d.uav)
    me = life.at(d.t_seen) if life is not None else None
    if me is None and reach_unheard(f, d.uav, truth[0], d.t_seen):
        return None, True
    if me is None:
        why = f"{d.survivor}: the UAV had no plan in force (dead or not started)"
        return Violation("detection", d.uav, d.t_seen, why, [ev(d)]), False
    gap = min(math.dist(me, p) for p in truth)
    if gap > radius + b.position_m and reach_unheard(f, d.uav, truth[0], d.t_seen):
        return None, True
    f.note("detection_beyond_footprint_m", gap - radius)
    if gap <= radius + b.position_m:
        return None, False
    plan = life.plan_at(d.t_seen) if life is not None else None
    why = f"{d.survivor} was {gap:.2f} m from the UAV at {pt(me)} (footprint radius {radius:.2f} m)"
    return Violation(
        "detection", d.uav, d.t_seen, why, [ev(d)] + ([ev(plan)] if plan is not None else [])
    ), False
