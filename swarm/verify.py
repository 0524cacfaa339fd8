"""The checker behind `swarm verify`: could this history have happened under the swarm's promises?

A history (`swarm.history`) is what an independent observer heard: every message
with its key, its exact bytes and its receive time (a recording, or a `swarm.sim`
run's bus log). The checks are pure: they take the history, the scenario and the bounds, and
return violations, each naming the promise, the agent, the sim time and the
messages that prove it. What happened to the network comes from the launcher's
fault Events (kill, freeze, cut, split, their heals, respawns) and from `Leave`
messages; everything else the checks derive themselves, from the physics (plans
are pure functions of time) and the partition (a pure function of its members).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections import Counter, defaultdict
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import msgspec

from schemas.messages import (
    Alert,
    Message,
    SurvivorState,
)
from schemas.scenario import Scenario
from swarm.coverage import from_runs, swept_cells
from swarm.grid import Cell, uav_radius
from swarm.history import History, Refused, Seen, history_of
from swarm.keys import Keys
from swarm.motion import Track, bounded_linear_track, first_contact
from swarm.outcome import Outcome
from swarm.partition import sort_ids, version_of
from swarm.peer import FAILOVER_GRACE_S, PeerTiming
from swarm.scenario import timing

PROMISES: dict[str, str] = {
    "motion": "physically possible motion",
    "detection": "honest detections",
    "coverage": "honest coverage",
    "alert": "every alert acted on",
    "loss": "no false loss",
    "convergence": "convergence",
    "nothing_lost": "nothing lost",
    "records": "clean records",
}
"""Every promise checked, by the name a violation carries."""

SEARCHING = ("wbe", "pmap")
FREE = ("lawnmower", "resume", "done")
"""Modes in which a UAV takes up an alert in its cell at once (`swarm.uav`)."""


class BoundsError(ValueError):
    """A `--bounds` override that names no bound or holds no number."""


class Bounds(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """How much slack each promise allows. Times are sim seconds, lengths metres."""

    time_scale: float
    # A mover may exceed its speed by this fraction, plus `position_m` per step.
    speed_tolerance: float = 0.01
    # Metres of slack on every position and distance (rounding, float noise).
    position_m: float = 0.05
    # From the moment an owner of an alert's LKP is free (and up) to its search.
    alert_s: float
    # From a membership change to every live UAV flying the new partition.
    convergence_s: float
    # After a freeze, cut or split heals: how long its losses may still be reported.
    loss_s: float
    # A freeze or kill takes effect a moment after the launcher announces it.
    stop_s: float
    # A UAV hears a survivor's new state (its first, or a turn) within this.
    hear_s: float

    @classmethod
    def for_scenario(cls, scenario: Scenario, time_scale: float, tick_s: float = 0.0) -> Bounds:
        """Bounds from the scenario's lease, membership timeout and the UAVs' periods.

        Wall seconds at `time_scale`: an alert is taken up within a second of wall time
        (delivery plus a tick); a membership change settles within a heartbeat, a
        router's failover grace and four leases (a frozen UAV's router must expire its
        link first); a fault stops a UAV, and a message reaches it, within two pose
        periods (or, in `swarm.sim`, one tick of `tick_s` sim s, when that is longer).
        """
        tm = timing(scenario)
        lease = max(tm.link_lease_s, tm.membership_timeout_s)
        peer = PeerTiming.for_scenario(scenario)
        return cls(
            time_scale=time_scale,
            alert_s=1.0 * time_scale,
            convergence_s=(peer.heartbeat_period_s + FAILOVER_GRACE_S + 4 * lease) * time_scale,
            loss_s=(peer.heartbeat_period_s + 2 * lease) * time_scale,
            stop_s=max(2 * peer.pose_period_s * time_scale, tick_s),
            hear_s=max(2 * peer.pose_period_s * time_scale, tick_s),
        )

    def override(self, changes: Mapping[str, str]) -> Bounds:
        """These bounds with `name=value` pairs replaced; BoundsError names a bad one."""
        known = set(self.__struct_fields__)
        values: dict[str, float] = {}
        for name, text in changes.items():
            if name not in known:
                raise BoundsError(
                    f"--bounds: no bound {name!r} (known: {', '.join(sorted(known))})"
                )
            try:
                v = float(text)
            except ValueError:
                raise BoundsError(f"--bounds: {name}={text!r} is not a number") from None
            if not math.isfinite(v) or v < 0 or (name == "time_scale" and v == 0):
                raise BoundsError(f"--bounds: {name}={text!r} must be finite and >= 0")
            values[name] = v
        return msgspec.structs.replace(self, **values)


class Violation(msgspec.Struct, frozen=True):
    """One broken promise: by whom, when (sim s), what, and the messages that show it."""

    promise: str
    agent: str
    t: float
    detail: str
    evidence: list[dict[str, Any]] = []

    def line(self) -> str:
        """The violation on one line, its evidence named by kind, sender and sim time."""
        shown = ", ".join(_named(e) for e in self.evidence)
        tail = f" [evidence: {shown}]" if shown else ""
        return f"{self.promise}: {self.agent} t={self.t:.2f}: {self.detail}{tail}"


def _named(doc: dict[str, Any]) -> str:
    """`pose uav1 t=10.50` for a message as builtins."""
    who = next((doc[k] for k in ("uav", "agent", "observer", "survivor") if k in doc), "")
    t = doc.get("t")
    return " ".join(str(x) for x in (doc.get("type", "?"), who) if x) + (
        f" t={t:.2f}" if isinstance(t, float | int) else ""
    )


class Verdict(msgspec.Struct):
    """What the checker found: violations, how much each promise judged, and the bounds."""

    bounds: Bounds
    checked: dict[str, int]
    violations: list[Violation]
    # Cases a promise could not judge (the recording ended first, a change came sooner).
    unjudged: dict[str, int]
    # Payloads the agents refused on the bus, per agent (their Dropped reports).
    refused: dict[str, int]
    # Survivors alerted but not found, and why that breaks no promise.
    misses: dict[str, str]
    faults: list[str]
    # The closest each promise came to its bound (speed ratio, metres, sim seconds).
    worst: dict[str, float] = {}
    notes: list[str] = []

    @property
    def ok(self) -> bool:
        return not self.violations

    def doc(self) -> dict[str, Any]:
        out: dict[str, Any] = msgspec.to_builtins(self)
        out["ok"] = self.ok
        out["promises"] = PROMISES
        out["violations_by_promise"] = dict(Counter(v.promise for v in self.violations))
        return out


def check_log(log: Iterable[tuple[float, Message]], scenario: Scenario, tick_s: float) -> Verdict:
    """Check a `swarm.sim` run's bus log (`keep_log=True`), ticked every `tick_s` sim s."""
    keys = Keys(scenario.mission or "mission")
    bounds = Bounds.for_scenario(scenario, scenario.time_scale, tick_s)
    return check(history_of(log, keys), scenario, bounds, keys)


def _ev(msg: Message) -> dict[str, Any]:
    out: dict[str, Any] = msgspec.to_builtins(msg)
    return out


class _Facts(History):
    """The history, the bounds it is judged by, and what the checks noticed on the way."""

    def __init__(self, scenario: Scenario, keys: Keys, bounds: Bounds) -> None:
        super().__init__(scenario, keys, bounds.time_scale, bounds.stop_s, bounds.hear_s)
        self.bounds = bounds
        # The closest each promise came to its bound, for the verdict's `worst`.
        self.worst: dict[str, float] = {}
        self.notes: list[str] = []

    def note(self, measure: str, value: float) -> None:
        if value > self.worst.get(measure, -math.inf):
            self.worst[measure] = value


def check(
    seen: Sequence[Seen], scenario: Scenario, bounds: Bounds, keys: Keys | None = None
) -> Verdict:
    """Check a history against every promise."""
    keys = keys or Keys(scenario.mission or "mission")
    facts = _Facts(scenario, keys, bounds)
    bad_records = _records(facts.read(seen), facts)
    facts.settle()
    checked: dict[str, int] = {}
    unjudged: Counter[str] = Counter()
    violations: list[Violation] = []
    misses: dict[str, str] = {}
    for name, fn in (
        ("motion", _motion),
        ("detection", _detections),
        ("coverage", _coverage),
        ("alert", _alerts),
        ("loss", _losses),
        ("convergence", _convergence),
    ):
        n, found, skipped = fn(facts)
        checked[name] = n
        violations += found
        if skipped:
            unjudged[name] += skipped
    n, found, misses = _nothing_lost(facts)
    checked["nothing_lost"] = n
    violations += found
    checked["records"] = len(seen)
    violations += bad_records
    violations.sort(key=lambda v: (v.t, v.promise, v.agent))
    refused = {a: d.total for a, d in sorted(facts.dropped.items()) if d.total}
    faults = [f"{f.event.detail} @ t={f.t0:.2f}" for f in facts.faults if f.event is not None]
    worst = {k: round(v, 4) for k, v in sorted(facts.worst.items())}
    return Verdict(
        bounds, checked, violations, dict(unjudged), refused, misses, faults, worst, facts.notes
    )


Result = tuple[int, list[Violation], int]


def _records(refused: Sequence[Refused], facts: _Facts) -> list[Violation]:
    """A violation per key and reason of the records that did not decode as their key's
    type from a sender of the roster."""
    out = []
    for r in refused:
        agent = (facts.keys.parse(r.key) or ("", r.key, ""))[1]
        out.append(
            Violation(
                "records",
                agent,
                0.0,
                f"{r.count} record(s) on {r.key} refused ({r.reason}): {r.why}",
            )
        )
    return out


def _motion(f: _Facts) -> Result:
    """Consecutive poses within a UAV's speed (a respawn starts again at home); survivors
    within theirs, and inside the area."""
    b = f.bounds
    out: list[Violation] = []
    n = 0
    env = f.scenario.environment
    for uid, poses in f.poses.items():
        spec = f.specs.get(uid)
        if spec is None:
            continue
        vmax = spec.speed * (1 + b.speed_tolerance)
        kills = [x for x in f.faults if x.agent == uid and x.kind == "kill"]
        for p, q in zip(poses, poses[1:], strict=False):
            n += 1
            dt = q.t - p.t
            d = math.hypot(q.x - p.x, q.y - p.y)
            if dt >= 0.1:
                f.note("uav_speed_ratio", d / (spec.speed * dt))
            reborn = next((k for k in kills if p.t <= k.t1 <= q.t), None)
            if reborn is not None:
                home = math.hypot(q.x - spec.home[0], q.y - spec.home[1])
                if home > vmax * (q.t - reborn.t1) + b.position_m:
                    out.append(
                        Violation(
                            "motion",
                            uid,
                            q.t,
                            f"respawned {home:.2f} m from home {spec.home}",
                            [_ev(p), _ev(q)],
                        )
                    )
                continue
            if d > vmax * dt + b.position_m:
                speed = d / dt if dt > 0 else math.inf
                out.append(
                    Violation(
                        "motion",
                        uid,
                        q.t,
                        f"moved {d:.2f} m in {dt:.3f} s "
                        f"({speed:.2f} m/s > speed {spec.speed:g} m/s)",
                        [_ev(p), _ev(q)],
                    )
                )
        for q in poses:
            if not _inside(q.x, q.y, env.width, env.height, b.position_m):
                n += 1
                out.append(
                    Violation(
                        "motion", uid, q.t, f"outside the area at ({q.x:.2f}, {q.y:.2f})", [_ev(q)]
                    )
                )
    for sid, states in f.truth.items():
        if sid not in f.speeds:
            continue
        vmax = f.speeds[sid] * (1 + b.speed_tolerance)
        for s in states:
            n += 1
            v = math.hypot(*s.velocity)
            if v > vmax + 1e-9:
                out.append(
                    Violation(
                        "motion",
                        sid,
                        s.t,
                        f"velocity {v:.3f} m/s > speed {f.speeds[sid]:g}",
                        [_ev(s)],
                    )
                )
            if not _inside(*s.position, env.width, env.height, b.position_m):
                out.append(
                    Violation(
                        "motion", sid, s.t, f"outside the area at {_pt(s.position)}", [_ev(s)]
                    )
                )
        for s0, s1 in zip(states, states[1:], strict=False):
            n += 1
            dt = s1.t - s0.t
            d = math.dist(s0.position, s1.position)
            if d > vmax * dt + b.position_m:
                out.append(
                    Violation(
                        "motion",
                        sid,
                        s1.t,
                        f"moved {d:.2f} m in {dt:.3f} s (speed {f.speeds[sid]:g} m/s)",
                        [_ev(s0), _ev(s1)],
                    )
                )
    return n, out, 0


def _inside(x: float, y: float, w: float, h: float, tol: float) -> bool:
    return -tol <= x <= w + tol and -tol <= y <= h + tol


def _pt(p: Sequence[float] | None) -> str:
    return "-" if p is None else f"({p[0]:.2f}, {p[1]:.2f})"


def _detections(f: _Facts) -> Result:
    """At t_seen the survivor was where the UAV says, and inside the UAV's footprint."""
    b = f.bounds
    out: list[Violation] = []
    unknown = 0
    seen: set[tuple[str, str, float]] = set()
    for d in f.detections:
        if (d.uav, d.survivor, d.t_seen) in seen:
            continue
        seen.add((d.uav, d.survivor, d.t_seen))
        spec = f.specs.get(d.uav)
        if spec is None:
            continue
        radius = uav_radius(spec)
        truth = f.truth_at(d.survivor, d.t_seen, d.uav)
        life = f.lives.get(d.uav)
        me = life.at(d.t_seen) if life is not None else None
        ev = [_ev(d)]
        if not truth:
            out.append(
                Violation("detection", d.uav, d.t_seen, f"{d.survivor}: no truth of it by then", ev)
            )
            continue
        off = min(math.dist(d.position, p) for p in truth)
        f.note("detection_position_error_m", off)
        if off > b.position_m:
            out.append(
                Violation(
                    "detection",
                    d.uav,
                    d.t_seen,
                    f"{d.survivor} reported at {_pt(d.position)}, "
                    f"{off:.2f} m from where it was {_pt(truth[0])}",
                    ev,
                )
            )
            continue
        if me is None and _reach_unheard(f, d.uav, truth[0], d.t_seen):
            unknown += 1
            continue
        if me is None:
            out.append(
                Violation(
                    "detection",
                    d.uav,
                    d.t_seen,
                    f"{d.survivor}: the UAV had no plan in force (dead or not started)",
                    ev,
                )
            )
            continue
        gap = min(math.dist(me, p) for p in truth)
        if gap > radius + b.position_m and _reach_unheard(f, d.uav, truth[0], d.t_seen):
            unknown += 1
            continue
        f.note("detection_beyond_footprint_m", gap - radius)
        if gap > radius + b.position_m:
            plan = life.plan_at(d.t_seen) if life is not None else None
            out.append(
                Violation(
                    "detection",
                    d.uav,
                    d.t_seen,
                    f"{d.survivor} was {gap:.2f} m from the UAV at {_pt(me)} "
                    f"(footprint radius {radius:.2f} m)",
                    ev + ([_ev(plan)] if plan is not None else []),
                )
            )
    return len(seen), out, unknown


_CHUNK_S = 5.0


def _swept(f: _Facts, uid: str) -> dict[Cell, float]:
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


def _coverage(f: _Facts) -> Result:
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
            blind = [x for x in never if _reach_unheard(f, uid, f.grid.center(x), c.t)]
            unknown += len(blind)
            never = [x for x in never if x not in blind]
            early = sorted(x for x in cells if x in swept and swept[x] > c.t + b.stop_s)
            # Swept later by the plan heard, but maybe sooner by one made while unheard.
            blind = [x for x in early if _reach_unheard(f, uid, f.grid.center(x), c.t)]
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
                        [_ev(c)],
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
                        [_ev(c)],
                    )
                )
    return n, out, unknown


def _reach_unheard(f: _Facts, uid: str, p: tuple[float, float], t: float) -> bool:
    """The UAV went unheard (`Flight.unheard`) before t, and p lay within its footprint's
    reach of where it was last heard (or of home, if never heard before): for all the
    history shows, its footprint was at p."""
    life = f.lives[uid]
    spec = f.specs[uid]
    for a, z in life.unheard:
        if a > t:
            continue
        here = life.at(a)
        if here is None and life.plan_at(a) is None:
            here = spec.home
        if here is None:
            continue
        reach = spec.speed * (min(z, t) - a + f.bounds.stop_s) + uav_radius(spec) + f.grid.cell
        if math.dist(here, p) <= reach:
            return True
    return False


def _cells(cells: Sequence[Cell]) -> str:
    shown = " ".join(f"{i},{j}" for i, j in cells[:8])
    return shown + (f" ... (+{len(cells) - 8})" if len(cells) > 8 else "")


def _alerts(f: _Facts) -> Result:
    """After each sighting reported, a UAV owning its LKP's cell starts a search for that
    survivor within `alert_s` of the first moment such an owner is up and free (`FREE`);
    if the owner is lost, the new owner does. A find, a search already on, or a fresher
    sighting of the same survivor meanwhile also satisfies it."""
    b = f.bounds
    if f.scenario.strategy != "wbe":
        f.notes.append(
            f"alert: not judged under strategy {f.scenario.strategy!r} "
            "(only WBE promises a search per alert)"
        )
        return 0, [], 0
    out: list[Violation] = []
    skipped = 0
    found_t: dict[str, float] = {}
    for d in f.detections:
        found_t[d.survivor] = min(found_t.get(d.survivor, math.inf), d.t_seen)
    searches = sorted(
        (p for ps in f.plans.values() for p in ps if p.mode in SEARCHING and p.target is not None),
        key=lambda p: p.t,
    )
    sightings: dict[tuple[str, float], Alert] = {}
    for a in sorted(f.alerts, key=lambda a: a.t):
        sightings.setdefault((a.survivor, a.t_seen), a)
    by_survivor: dict[str, list[Alert]] = defaultdict(list)
    for a in sightings.values():
        by_survivor[a.survivor].append(a)
    moments = sorted(
        {p.t for ps in f.plans.values() for p in ps}
        | {p.t for ps in f.partitions.values() for p in ps}
        | {t for x in f.faults for t in (x.t0, x.t1) if math.isfinite(t)}
        | {lv.t for lv in f.leaves.values()}
    )
    n = 0
    for a in sightings.values():
        sid = a.survivor
        n += 1
        if found_t.get(sid, math.inf) <= a.t:
            continue
        if any(_searching(f, u, sid, a.t) for u in f.specs):
            continue
        cell = f.grid.cell_of(*a.lkp)
        start = bisect_right(moments, a.t)
        free: tuple[float, str] | None = None
        taken = False
        ts = [a.t, *moments[start:]]
        k = 0
        while k < len(ts):
            t = ts[k]
            k += 1
            if t > a.t and any(_searching(f, u, sid, t) for u in f.specs):
                taken = True  # taken up by an owner once it was done with another
                break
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
        if taken:
            continue
        if free is None:
            skipped += 1
            continue
        deadline = free[0] + b.alert_s
        if found_t.get(sid, math.inf) <= deadline:
            continue
        acted = next(
            (p.t for p in searches if p.target == sid and a.t_seen <= p.t <= deadline), None
        )
        if acted is not None:
            f.note("alert_reaction_s", acted - free[0])
            continue
        if any(x.t_seen > a.t_seen and x.t <= deadline for x in by_survivor[sid]):
            continue
        if deadline > f.t_end:  # nothing yet, but the history ends before the bound
            skipped += 1
            continue
        owner_plan = f.lives[free[1]].plan_at(free[0])
        out.append(
            Violation(
                "alert",
                free[1],
                deadline,
                f"alert for {sid} (LKP {_pt(a.lkp)}, cell {cell[0]},{cell[1]}, "
                f"seen t={a.t_seen:.2f}) "
                f"in its cell since t={free[0]:.2f}, "
                f"free ({owner_plan.mode if owner_plan else '-'}), "
                f"and no search for it by t={deadline:.2f}",
                [_ev(a)] + ([_ev(owner_plan)] if owner_plan is not None else []),
            )
        )
    return n, out, skipped


def _searching(f: _Facts, uav: str, sid: str, t: float) -> bool:
    plan = f.lives[uav].plan_at(t)
    return plan is not None and plan.mode in SEARCHING and plan.target == sid and not f.down(uav, t)


def _free_owner(f: _Facts, uav: str, cell: Cell, t: float) -> bool:
    """`uav` is up at t, has not left, flies a FREE mode and owns `cell` in its partition."""
    if f.down(uav, t) or f.left_by(uav, t):
        return False
    plan = f.lives[uav].plan_at(t)
    if plan is None or plan.mode not in FREE:
        return False
    members = f.members_at(uav, t)
    return members is not None and cell in f.own_cells(uav, members)


def _losses(f: _Facts) -> Result:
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
                Violation("loss", e.agent, e.t, f"lost {x} with no fault to explain it", [_ev(e)])
            )
    return n, out, 0


def _field(detail: str, name: str) -> list[str]:
    for tok in detail.split():
        if tok.startswith(name + "="):
            return [s for s in tok[len(name) + 1 :].split(",") if s]
    return []


def _explained(f: _Facts, who: str, x: str, t: float, b: Bounds) -> bool:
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


def _changes(f: _Facts) -> list[tuple[float, str]]:
    """Sim times at which who is up, or who can hear whom, changed (and why)."""
    out = [(0.0, "start")]
    for x in f.faults:
        if x.agent is not None and x.agent not in f.specs:
            continue
        out.append((x.t0, f"{x.kind} {x.agent or ''}".strip()))
        if math.isfinite(x.t1):
            out.append((x.t1, f"end of {x.kind} {x.agent or ''}".strip()))
    for lv in f.leaves.values():
        out.append((lv.t, f"leave {lv.uav}"))
    return sorted(out)


def _groups_at(f: _Facts, t: float) -> list[tuple[str, ...]] | None:
    """The UAVs up at t (not killed, frozen or cut), by who can hear whom; None while a
    split lasts whose sides the launcher did not name by UAV."""
    up = [u for u in f.specs if not f.down(u, t)]
    split = next((x for x in f.faults if x.kind == "split" and x.t0 <= t < x.t1), None)
    if split is not None and not split.groups:
        return None
    if split is None:
        return [tuple(up)] if up else []
    return [tuple(u for u in up if u in g) for g in split.groups if any(u in g for u in up)]


def _convergence(f: _Facts) -> Result:
    """After each change, every UAV up (and not leaving) flies the partition of exactly its
    group within `convergence_s`, and keeps it until the next change; the group's
    partitions of that version, if all heard, own every cell between them."""
    b = f.bounds
    out: list[Violation] = []
    skipped = 0
    n = 0
    changes = _changes(f)
    said: dict[str, list[tuple[float, str, Message]]] = defaultdict(list)
    for uid in f.specs:
        said[uid] = sorted(
            [(p.t, p.version, p) for p in f.partitions.get(uid, [])]
            + [(h.t, h.partition_version, h) for h in f.beats.get(uid, [])],
            key=lambda x: x[0],
        )
    total = f.grid.nx * f.grid.ny
    for k, (t0, cause) in enumerate(changes):
        t_next = changes[k + 1][0] if k + 1 < len(changes) else math.inf
        # Who is up once the fault took effect, but before the next change does.
        at = t0 + min(b.stop_s, (t_next - t0) / 2) if cause != "start" else t0
        groups = _groups_at(f, at)
        if groups is None:
            skipped += 1
            continue
        for group in groups:
            staying = [u for u in group if not f.left_by(u, at)]
            if not staying:
                continue
            want = version_of(sort_ids(staying))
            for u in staying:
                if f.left_by(u, t_next) and t_next < t0 + b.convergence_s:
                    continue
                n += 1
                heard = [(t, v, m) for t, v, m in said[u] if t0 <= t < t_next]
                adopted = next((t for t, v, _ in heard if v == want), None)
                if adopted is not None and cause != "start":
                    f.note("convergence_s", adopted - t0)
                if adopted is None or adopted > t0 + b.convergence_s:
                    # Heard of by nobody by the deadline while unheard (split from the
                    # recorder's side, its cached partitions not recovered): not known.
                    deadline = t0 + b.convergence_s
                    blind = f.lives[u].unheard_at(deadline) and all(x[0] > deadline for x in heard)
                    if t_next < deadline or deadline > f.t_end or blind:
                        skipped += 1
                        continue
                    last = heard[-1][2] if heard else None
                    out.append(
                        Violation(
                            "convergence",
                            u,
                            t0 + b.convergence_s,
                            f"after {cause} at t={t0:.2f}: not on the partition of "
                            f"{','.join(sort_ids(staying))} "
                            f"within {b.convergence_s:g} s"
                            + (f" (adopted t={adopted:.2f})" if adopted is not None else "")
                            + (f"; heard {_versions(heard)}" if heard else "; heard nothing"),
                            [_ev(last)] if last is not None else [],
                        )
                    )
                    continue
                strayed = next(((t, v, m) for t, v, m in heard if t > adopted and v != want), None)
                if strayed is not None:
                    out.append(
                        Violation(
                            "convergence",
                            u,
                            strayed[0],
                            f"after {cause} at t={t0:.2f}: agreed at t={adopted:.2f}, "
                            f"then flew {strayed[1]} "
                            f"before any change",
                            [_ev(strayed[2])],
                        )
                    )
            parts = {
                u: p
                for u in staying
                for p in f.partitions.get(u, [])
                if p.version == want and p.t < t_next
            }
            if len(parts) == len(staying) and staying:
                cells = sum(p.cells for p in parts.values())
                n += 1
                if cells and cells != total:
                    out.append(
                        Violation(
                            "convergence",
                            staying[0],
                            max(p.t for p in parts.values()),
                            f"the partition of {','.join(sort_ids(staying))} "
                            f"owns {cells} of {total} cells",
                            [_ev(p) for p in parts.values()],
                        )
                    )
    return n, out, skipped


def _versions(heard: Sequence[tuple[float, str, Message]]) -> str:
    runs: list[tuple[str, float]] = []
    for t, v, _ in heard:
        if not runs or runs[-1][0] != v:
            runs.append((v, t))
    return ", ".join(f"{v} from t={t:.2f}" for v, t in runs[:6])


def _nothing_lost(f: _Facts) -> tuple[int, list[Violation], dict[str, str]]:
    """Every detection is in the outcome; no survivor passed under a flying UAV's footprint
    (not cut off, told of the survivor) without being found; each alerted survivor not
    found gets the reason that breaks no promise."""
    b = f.bounds
    out: list[Violation] = []
    outcome = Outcome(f.scenario)
    for m in f.messages:
        outcome.take(m)
    n = 0
    for d in f.detections:
        n += 1
        got = outcome.found.get(d.survivor)
        if got is None or got.t_seen > d.t_seen:
            out.append(
                Violation(
                    "nothing_lost",
                    d.uav,
                    d.t_seen,
                    f"detection of {d.survivor} not in the outcome",
                    [_ev(d)],
                )
            )
    env = f.scenario.environment
    misses: dict[str, str] = {}
    alerted = {a.survivor: a for a in sorted(f.alerts, key=lambda a: -a.t_seen)}
    for sid, states in f.truth.items():
        if not states:
            continue
        t_found = outcome.found[sid].t_seen if sid in outcome.found else f.t_end
        pieces = _survivor_pieces(states, env.width, env.height, t_found, b.position_m)
        contact = None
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
            n += 1
        if contact is not None:
            tc, uid, plan = contact
            ev = [_ev(plan)] if plan is not None else []
            out.append(
                Violation(
                    "nothing_lost",
                    uid,
                    tc,
                    f"{sid} was inside its footprint at t={tc:.2f} and it reported no find"
                    + (
                        f" (first found t={outcome.found[sid].t_seen:.2f})"
                        if sid in outcome.found
                        else ""
                    ),
                    ev,
                )
            )
        elif sid in alerted and sid not in outcome.found:
            misses[sid] = _why_missed(f, alerted[sid], pieces[-1][2].at(f.t_end))
    return n, out, misses


def _why_missed(f: _Facts, alert: Alert, last: tuple[float, float]) -> str:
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
    where = f"last at {_pt(last)}, cell {cell[0]},{cell[1]}"
    if when:
        return (
            f"{head}: it walked out of the searched cells ({where}, covered at t={min(when):.2f})"
        )
    return f"{head}: every UAV was done and its cell was never covered ({where})"


def _up(f: _Facts, uid: str, a: float, z: float) -> list[tuple[float, float]]:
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
) -> list[tuple[float, float, Track]]:
    """The survivor's true path as (t0, t1, track) pieces, a new one only where its state
    stops matching the last one's dead reckoning."""
    out: list[tuple[float, float, Track]] = []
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


def report_lines(verdict: Verdict) -> list[str]:
    """The verdict for a terminal: a line per violation, then what was judged."""
    lines = [v.line() for v in verdict.violations]
    bd = verdict.bounds
    lines.append(
        "verdict: "
        + ("OK, every promise holds" if verdict.ok else f"{len(verdict.violations)} violation(s)")
        + " | judged "
        + ", ".join(f"{k} {v}" for k, v in verdict.checked.items())
    )
    if verdict.unjudged:
        lines.append(
            "  not judged (the recording ended first, a change came before the bound, "
            "or the UAV was unheard): " + ", ".join(f"{k} {v}" for k, v in verdict.unjudged.items())
        )
    lines.append(
        f"  bounds: speed +{100 * bd.speed_tolerance:g}% +{bd.position_m:g} m, "
        f"alert {bd.alert_s:g} s, convergence {bd.convergence_s:g} s, "
        f"loss {bd.loss_s:g} s after a heal, stop {bd.stop_s:g} s, hear {bd.hear_s:g} s "
        f"(sim s at time scale {bd.time_scale:g})"
    )
    for sid, why in verdict.misses.items():
        lines.append(f"  {sid} not found: {why}")
    if verdict.worst:
        lines.append(
            "  closest to a bound: " + ", ".join(f"{k} {v:g}" for k, v in verdict.worst.items())
        )
    for note in verdict.notes:
        lines.append(f"  {note}")
    if verdict.refused:
        lines.append(
            "  refused on the bus: " + ", ".join(f"{a} {n}" for a, n in verdict.refused.items())
        )
    return lines
