"""Nothing lost: every detection in the outcome, every survivor under a footprint found."""

from __future__ import annotations

import math

from schemas.messages import Alert, Plan, SurvivorState
from swarm.evidence.verify.common import Facts, Violation, ev, pt
from swarm.mission.outcome import Outcome
from swarm.space.coverage import from_runs
from swarm.space.grid import uav_radius
from swarm.space.motion import Track, bounded_linear_track, first_contact, passes
from swarm.uav import camera

Piece = tuple[float, float, Track]
"""A stretch [t0, t1) of a survivor's true path, and the track it followed."""

Contact = tuple[float, str, Plan | None]
"""When a survivor first came under a flying UAV's footprint, which UAV, and its plan."""


def check_nothing_lost(
    f: Facts,
) -> tuple[int, list[Violation], dict[str, str], dict[str, int]]:
    """Every detection is in the outcome; no survivor passed under a flying UAV's footprint
    (not cut off, told of the survivor) without being found; each alerted survivor not
    found gets the reason that breaks no promise.

    With a camera that can miss (pd < 1 a pass), a pass without a find is no violation:
    it is counted, per survivor, as a camera miss (the last value returned). That each
    find fell inside a pass is the detection promise's."""
    outcome = Outcome(f.scenario)
    for m in f.messages:
        outcome.take(m)
    out = _not_in_outcome(f, outcome)
    n = len(f.detections)
    env = f.scenario.environment
    pd = camera.pass_pd(f.scenario.detection, f.grid.cell)
    misses: dict[str, str] = {}
    camera_misses: dict[str, int] = {}
    alerted = {a.survivor: a for a in sorted(f.alerts, key=lambda a: -a.t_seen)}
    for sid, states in f.truth.items():
        if not states:
            continue
        t_found = outcome.found[sid].t_seen if sid in outcome.found else f.t_end
        pieces = _survivor_pieces(states, env.width, env.height, t_found, f.bounds.position_m)
        contact = _first_contact(f, pieces, t_found)
        n += len(f.specs)
        if contact is not None and pd < 1.0:
            camera_misses[sid] = _passes_before(f, pieces, t_found)
            if sid in alerted and sid not in outcome.found:
                misses[sid] = f"the camera missed it on {camera_misses[sid]} pass(es) (pd {pd:g})"
        elif contact is not None:
            out.append(_unreported(sid, contact, outcome))
        elif sid in alerted and sid not in outcome.found:
            misses[sid] = _why_missed(f, alerted[sid], pieces[-1][2].at(f.t_end))
    return n, out, misses, camera_misses


def _passes_before(f: Facts, pieces: list[Piece], t_found: float) -> int:
    """How many passes of flying UAVs' footprints over the survivor began before t_found
    (each stretch of a UAV's flight and of the survivor's path counted on its own)."""
    count = 0
    for uid, spec in f.specs.items():
        r = max(0.0, uav_radius(spec) - f.bounds.position_m)
        for a0, z0, tr in f.lives[uid].flying(t_found):
            for a, z in _up(f, uid, a0, z0):
                for s0, s1, st in pieces:
                    lo, hi = max(a, s0 + f.bounds.hear_s), min(z, s1)
                    if hi > lo:
                        begun, _ = passes(tr, st, lo, hi, r, inside=False)
                        count += sum(1 for tc in begun if tc < t_found)
    return count


def _not_in_outcome(f: Facts, outcome: Outcome) -> list[Violation]:
    """A violation per detection the outcome does not hold (or holds only a later one of)."""
    out: list[Violation] = []
    for d in f.detections:
        got = outcome.found.get(d.survivor)
        if got is None or got.t_seen > d.t_seen:
            out.append(
                Violation(
                    "nothing_lost",
                    d.uav,
                    d.t_seen,
                    f"detection of {d.survivor} not in the outcome",
                    [ev(d)],
                )
            )
    return out


def _first_contact(f: Facts, pieces: list[Piece], t_found: float) -> Contact | None:
    """The first moment before `t_found` the survivor was under the footprint of a UAV
    flying (up, heard, not done) and told of that stretch of its path; None if never."""
    b = f.bounds
    contact: Contact | None = None
    for uid in f.specs:
        spec = f.specs[uid]
        r = max(0.0, uav_radius(spec) - b.position_m)
        life = f.lives[uid]
        for a0, z0, tr in life.flying(t_found):
            for a, z in _up(f, uid, a0, z0):
                for s0, s1, st in pieces:
                    # Until it has heard of this stretch, the UAV sought the last one.
                    lo, hi = max(a, s0 + b.hear_s), min(z, s1)
                    if hi <= lo:
                        continue
                    tc = first_contact(tr, st, lo, hi, r)
                    if tc is None or tc >= t_found:
                        continue
                    plan = life.plan_at(tc)
                    if plan is not None and plan.mode == "done":
                        continue
                    if contact is None or tc < contact[0]:
                        contact = (tc, uid, plan)
    return contact


def _unreported(sid: str, contact: Contact, outcome: Outcome) -> Violation:
    """The violation of a survivor under a UAV's footprint that it did not report."""
    tc, uid, plan = contact
    return Violation(
        "nothing_lost",
        uid,
        tc,
        f"{sid} was inside its footprint at t={tc:.2f} and it reported no find"
        + (f" (first found t={outcome.found[sid].t_seen:.2f})" if sid in outcome.found else ""),
        [ev(plan)] if plan is not None else [],
    )


def _why_missed(f: Facts, alert: Alert, last: tuple[float, float]) -> str:
    """Why an alerted survivor never under a footprint breaks no promise: the search or
    the flight time ran out, or it walked where the search had been."""
    head = f"alerted at t={alert.t_seen:.2f}, never under a flying UAV's footprint since"
    left = sorted(f.leaves.values(), key=lambda lv: lv.t)
    searching = [
        u
        for u, life in f.lives.items()
        if (p := life.plan_at(f.t_end)) is not None and p.mode != "done" and not f.down(u, f.t_end)
    ]
    if searching:
        return (
            f"{head}: the history ends (t={f.t_end:.2f}) while {','.join(searching)} still searched"
        )
    if left:
        who = ", ".join(f"{lv.uav} at t={lv.t:.2f}" for lv in left)
        return f"{head}: flight time ran out ({who} left on a low battery)"
    cell = f.grid.cell_of(*last)
    when = [c.t for covs in f.coverage.values() for c in covs if cell in from_runs(c.runs)]
    where = f"last at {pt(last)}, cell {cell[0]},{cell[1]}"
    if when:
        return (
            f"{head}: it walked out of the searched cells ({where}, covered at t={min(when):.2f})"
        )
    return f"{head}: every UAV was done and its cell was never covered ({where})"


def _up(f: Facts, uid: str, a: float, z: float) -> list[tuple[float, float]]:
    """[a, z) less the times `uid` was down (killed, frozen, cut) by the launcher's word,
    from its last tick before (up to `hear_s` earlier) until it has heard the survivors
    again (`hear_s` after), or not heard (its track then is not known), or (re)joining
    and not yet listening (until its first tick)."""
    spans = [(a, z)]
    lag = f.bounds.hear_s
    life = f.lives[uid]
    down = [
        (x.t0 - lag, x.t1 + lag)
        for x in f.faults
        if x.agent == uid and x.kind in ("kill", "freeze", "cut")
    ]
    for t0, t1 in down + [(u, v + lag) for u, v in life.unheard] + life.joining:
        spans = [
            (lo, hi)
            for s0, s1 in spans
            for lo, hi in ((s0, min(s1, t0)), (max(s0, t1), s1))
            if hi > lo
        ]
    return spans


def _survivor_pieces(
    states: list[SurvivorState], w: float, h: float, t_end: float, tol: float
) -> list[Piece]:
    """The survivor's true path as (t0, t1, track) pieces, a new one only where its state
    stops matching the last one's dead reckoning."""
    out: list[Piece] = []
    start = states[0]
    tr = bounded_linear_track(start.position, start.velocity, start.t, w, h)
    t0 = start.t
    for s in states[1:]:
        if s.t >= t_end:
            break
        if (
            math.dist(tr.at(s.t), s.position) > tol
            or s.velocity != start.velocity
            and math.dist(tr.velocity(s.t), s.velocity) > 1e-9
        ):
            out.append((t0, s.t, tr))
            start, t0 = s, s.t
            tr = bounded_linear_track(s.position, s.velocity, s.t, w, h)
    out.append((t0, t_end, tr))
    return out
