"""A mission's history as an independent observer heard it, and what it shows.

Every message with its key, exact bytes and receive time (a recording, or a
`swarm.sim` run's bus log), sorted by kind, agent and sim time; the faults the
launcher announced; each UAV's flight as its plans tell it (a UAV's position is a
pure function of its plan and t), stopped by freezes and kills and unknown while
it went unheard; who owned which cells (the partition is a pure function of its
members). `swarm.evidence.verify` judges the promises on it. Pure: no clock, no I/O.
"""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right
from collections import Counter, defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from schemas.messages import (
    Alert,
    Coverage,
    Detection,
    Dropped,
    Event,
    FaultEvent,
    Heartbeat,
    Leave,
    Liveliness,
    MembershipChange,
    Message,
    Partition,
    Plan,
    Pose,
    SurvivorState,
)
from schemas.scenario import Scenario
from swarm.evidence.notices import legacy
from swarm.planners.partition import Partition as CellPartition
from swarm.planners.partition import capability_of, compute, sort_ids
from swarm.space.grid import Cell, Grid, grid_of
from swarm.space.motion import Track, bounded_linear_track, stationary, track_of
from swarm.wire import codec
from swarm.wire.keys import Keys
from swarm.wire.validate import Limits, Rejected, Validator


@dataclass(frozen=True)
class Refused:
    """Records of one key refused for one reason: how many, and why the first was."""

    reason: str
    key: str
    count: int
    why: str


@dataclass(frozen=True)
class Seen:
    """One message of the history as heard: its key, exact bytes and receive wall time (ns)."""

    key: str
    data: bytes
    log_ns: int = 0


def history_of(log: Iterable[tuple[float, Message]], keys: Keys, wall0_ns: int = 0) -> list[Seen]:
    """A `swarm.sim` bus log as a history: each message on its key, received at its sim t."""
    return [
        Seen(keys.for_message(m), codec.encode(m), wall0_ns + int(round(t * 1e9))) for t, m in log
    ]


@dataclass(frozen=True)
class Fault:
    """A fault as the launcher announced it: what, to whom, from when until its heal."""

    kind: str
    agent: str | None
    t0: float
    t1: float
    # Split: the UAVs on each side (when the launcher named them).
    groups: tuple[tuple[str, ...], ...] = ()
    notice: FaultEvent | None = None

    def covers(self, t: float, after: float = 0.0, before: float = 0.0) -> bool:
        return self.t0 - before <= t <= self.t1 + after


NOTICE_S = 0.5
"""Wall seconds the launcher may take to notice that an agent died by itself."""


def parse_faults(
    notices: Sequence[FaultEvent], events: Sequence[Event], time_scale: float
) -> list[Fault]:
    """The launcher's fault notices as timed faults, each until what ended it: its heal,
    or (a kill) the launcher's respawn Event."""
    ordered = sorted(notices, key=lambda n: n.t)
    respawns = sorted(
        (e for e in events if e.agent == "launcher" and e.kind == "respawn"), key=lambda e: e.t
    )
    out: list[Fault] = []
    for k, n in enumerate(ordered):
        later = ordered[k + 1 :]
        if n.action in ("kill", "died") and n.agent is not None:
            # "died": a UAV that died by itself and will respawn, noticed within a tick.
            agent = n.agent
            back = next((e.t for e in respawns if e.t >= n.t and e.detail == agent), math.inf)
            t0 = n.t if n.action == "kill" else max(0.0, n.t - NOTICE_S * time_scale)
            out.append(Fault("kill", agent, t0, back, (), n))
        elif n.action in ("freeze", "cut") and n.agent is not None:
            # Older recordings end either with a resume that does not say which.
            back = next(
                (
                    x.t
                    for x in later
                    if x.action == "resume" and x.agent == n.agent and x.ends in (n.action, None)
                ),
                math.inf,
            )
            out.append(Fault(n.action, n.agent, n.t, back, (), n))
        elif n.action == "split":
            back = next((x.t for x in later if x.action == "heal"), math.inf)
            out.append(Fault("split", None, n.t, back, tuple(tuple(g) for g in n.uavs), n))
    return out


def loss_explained(
    faults: Sequence[Fault],
    left: Mapping[str, float],
    who: str,
    lost: str,
    t: float,
    after: float,
    before: float = 0.0,
) -> bool:
    """Whether `who` losing `lost` at sim time t is explained: `lost` said Leave (at
    `left[lost]`) by then, or a kill, freeze or cut of either, or a split between them
    (or one with unnamed sides), covered t, from `before` its start to `after` its end.
    A router kill explains none: every client fails over to another router."""
    if left.get(lost, math.inf) <= t:
        return True
    for f in faults:
        if not f.covers(t, after, before):
            continue
        if f.kind in ("kill", "freeze", "cut") and f.agent in (lost, who):
            return True
        if f.kind == "split":
            side = {u: k for k, g in enumerate(f.groups) for u in g}
            if not f.groups or side.get(lost) != side.get(who):
                return True
    return False


class Flight:
    """One UAV's flight as the evidence tells it: pieces (t0, t1, track, moving).

    Plans are in force from their `t` until the next one. A freeze stops the UAV from
    its last pose (plus `stop_s`) until its first plan after the resume (the hover); a
    kill from then until its first plan after the respawn, and it is nowhere meanwhile.
    """

    def __init__(
        self, plans: list[Plan], poses: list[Pose], faults: list[Fault], stop_s: float
    ) -> None:
        self.plans = plans
        self.starts = [p.t for p in plans]
        pieces: list[tuple[float, float, Track, bool]] = []
        for k, p in enumerate(plans):
            t1 = plans[k + 1].t if k + 1 < len(plans) else math.inf
            if t1 > p.t:
                pieces.append((p.t, t1, track_of(p), True))
        pose_ts = [q.t for q in poses]
        self.stops: list[tuple[float, float, bool]] = []  # (from, to, dead)
        # While cut off or split from the recorder's side, the UAV was not heard: plans it
        # made then may be lost (the publisher caches the last few), so its track then is
        # not known. A cut's whole span, and any gap in its poses during a cut or split,
        # including one before its first pose (split before it joined) or after its last.
        self.unheard: list[tuple[float, float]] = []
        edges = [-math.inf, *pose_ts, math.inf]
        gaps = [(a, b) for a, b in zip(edges, edges[1:], strict=False) if b - a > stop_s]
        for f in faults:
            if f.kind in ("cut", "split"):
                self.unheard += [
                    (a if math.isfinite(a) else f.t0 - stop_s, b)
                    for a, b in gaps
                    if a < f.t1 and b > f.t0
                ]
                if f.kind == "cut":
                    self.unheard.append((f.t0, f.t1))
                continue
            if f.kind not in ("freeze", "kill"):
                continue
            k0 = bisect_right(pose_ts, f.t1) - 1
            last = pose_ts[k0] if k0 >= 0 and pose_ts[k0] >= f.t0 else f.t0
            stop = min(max(last, f.t0) + stop_s, f.t1)
            nxt = next((p.t for p in plans if p.t >= f.t1), math.inf)
            self.stops.append((stop, nxt, f.kind == "kill"))
        self.pieces = _cut_out(pieces, self.stops)
        # A (re)joining UAV flies from its first plan but hears nothing until its first
        # tick, which its first pose marks: (plan, first pose after it).
        lives = [plans[0].t] if plans else []
        lives += [t for _, t, dead in self.stops if dead and math.isfinite(t)]
        self.joining = [
            (p, pose_ts[k] if k < len(pose_ts) else math.inf)
            for p in lives
            for k in [bisect_left(pose_ts, p)]
        ]

    def at(self, t: float) -> tuple[float, float] | None:
        """Where the UAV was at t (None: before its first plan, or dead)."""
        for a, b, tr, _ in self.pieces:
            if a <= t < b or (t == b and b == math.inf):
                return tr.at(t)
        return None

    def flying(self, t_end: float) -> Iterable[tuple[float, float, Track]]:
        """The pieces in which the UAV moved on its plan, clipped to t_end."""
        for a, b, tr, moving in self.pieces:
            b = min(b, t_end)
            if moving and b > a:
                yield a, b, tr

    def plan_at(self, t: float) -> Plan | None:
        k = bisect_right(self.starts, t) - 1
        return self.plans[k] if k >= 0 else None

    def unheard_at(self, t: float) -> bool:
        return any(a <= t < b for a, b in self.unheard)


def _cut_out(
    pieces: list[tuple[float, float, Track, bool]], stops: list[tuple[float, float, bool]]
) -> list[tuple[float, float, Track, bool]]:
    """Pieces with each stop [a, b) made a hold where the UAV stood (or a gap if it died)."""
    for a, b, dead in sorted(stops):
        if b <= a:
            continue
        out: list[tuple[float, float, Track, bool]] = []
        here: tuple[float, float] | None = None
        for p0, p1, tr, moving in pieces:
            if p0 <= a < p1:
                here = tr.at(a)
            if p1 <= a or p0 >= b:
                out.append((p0, p1, tr, moving))
                continue
            if p0 < a:
                out.append((p0, a, tr, moving))
            if p1 > b:
                out.append((b, p1, tr, moving))
        if not dead and here is not None:
            out.append((a, b, stationary(here), False))
        pieces = sorted(out, key=lambda p: p[0])
    return pieces


@dataclass
class History:
    """A history sorted by kind, agent and sim time, and what is derived from it once: the
    faults, each UAV's flight, who owned what. `stop_s`: a fault stops a UAV within it
    of its announcement; `hear_s`: a UAV hears a message within it."""

    scenario: Scenario
    keys: Keys
    time_scale: float
    stop_s: float
    hear_s: float
    grid: Grid = field(init=False)
    poses: dict[str, list[Pose]] = field(default_factory=lambda: defaultdict(list))
    plans: dict[str, list[Plan]] = field(default_factory=lambda: defaultdict(list))
    partitions: dict[str, list[Partition]] = field(default_factory=lambda: defaultdict(list))
    beats: dict[str, list[Heartbeat]] = field(default_factory=lambda: defaultdict(list))
    coverage: dict[str, list[Coverage]] = field(default_factory=lambda: defaultdict(list))
    truth: dict[str, list[SurvivorState]] = field(default_factory=lambda: defaultdict(list))
    detections: list[Detection] = field(default_factory=list)
    alerts: list[Alert] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    # The launcher's fault notices (typed, or read from an older recording's Events).
    notices: list[FaultEvent] = field(default_factory=list)
    # Every UAV's membership changes (typed, or read from an older recording's Events).
    changes: list[MembershipChange] = field(default_factory=list)
    leaves: dict[str, Leave] = field(default_factory=dict)
    dropped: dict[str, Dropped] = field(default_factory=dict)
    messages: list[Message] = field(default_factory=list)
    t_end: float = 0.0
    faults: list[Fault] = field(default_factory=list)
    lives: dict[str, Flight] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.grid = grid_of(self.scenario)
        self.specs = {u.id: u for u in self.scenario.uavs}
        self.speeds = {v.id: v.speed for v in self.scenario.survivors}
        self.caps = {u.id: capability_of(u) for u in self.scenario.uavs}
        self._own: dict[tuple[tuple[str, ...], str], frozenset[Cell]] = {}
        self._parts: dict[tuple[str, ...], CellPartition | None] = {}
        self._part_times: dict[str, list[float]] = {}
        self._truth_times: dict[str, list[float]] = {}

    def take(self, msg: Message) -> None:
        self.messages.append(msg)
        t = getattr(msg, "t", 0.0)
        if not isinstance(msg, Liveliness):
            self.t_end = max(self.t_end, t)
        match msg:
            case Pose():
                self.poses[msg.uav].append(msg)
            case Plan():
                self.plans[msg.uav].append(msg)
            case Partition():
                self.partitions[msg.uav].append(msg)
            case Heartbeat():
                self.beats[msg.uav].append(msg)
            case Coverage():
                self.coverage[msg.uav].append(msg)
            case SurvivorState():
                self.truth[msg.survivor].append(msg)
            case Detection():
                self.detections.append(msg)
            case Alert():
                self.alerts.append(msg)
            case Event():
                self.events.append(msg)
                match legacy(msg):  # what an older recording said in words
                    case FaultEvent() as notice:
                        self.notices.append(notice)
                    case MembershipChange() as change:
                        self.changes.append(change)
            case FaultEvent():
                self.notices.append(msg)
            case MembershipChange():
                self.changes.append(msg)
            case Leave():
                if msg.uav not in self.leaves or msg.t < self.leaves[msg.uav].t:
                    self.leaves[msg.uav] = msg
            case Dropped():
                self.dropped[msg.agent] = msg
            case _:
                pass

    def read(self, seen: Sequence[Seen]) -> list[Refused]:
        """Take every payload that decodes as its key's type from a sender of the roster;
        the others, counted per reason and key."""
        validator = Validator(
            self.scenario, self.keys, Limits(stale_s=math.inf, future_s=math.inf, margin_m=math.inf)
        )
        bad: Counter[tuple[str, str]] = Counter()
        first: dict[tuple[str, str], str] = {}
        for s in seen:
            if self.keys.is_alive(s.key):
                try:
                    self.take(codec.decode_as(Liveliness, s.data))
                except codec.DecodeError as exc:
                    bad[("decode", s.key)] += 1
                    first.setdefault(("decode", s.key), str(exc)[:80])
                continue
            try:
                msg = validator.check(s.key, s.data, math.inf)
            except Rejected as exc:
                if exc.reason == "replay":
                    # Out of order in the file, not a bad message: stored as received.
                    msg = codec.decode(s.data)
                else:
                    k = (exc.reason, s.key)
                    bad[k] += 1
                    first.setdefault(k, str(exc)[:120])
                    continue
            self.take(msg)
        return [
            Refused(reason, key, n, first[(reason, key)])
            for (reason, key), n in sorted(bad.items())
        ]

    def settle(self) -> None:
        """Sort everything by sim time and derive the faults and each UAV's flight."""
        for by in (self.poses, self.plans, self.partitions, self.beats, self.coverage, self.truth):
            for k in by:
                by[k] = _dedup(sorted(by[k], key=lambda m: m.t))
        self.faults = parse_faults(self.notices, self.events, self.time_scale)
        for uid in self.specs:
            mine = [f for f in self.faults if f.agent == uid or f.kind == "split"]
            self.lives[uid] = Flight(
                self.plans.get(uid, []), self.poses.get(uid, []), mine, self.stop_s
            )

    def answers(self, uav: str, members: Sequence[str], cell: Cell) -> bool:
        """Whether an alert in `cell` is `uav`'s among `members`, as the UAV judges it
        (`swarm.uav.machine.answers_at`): an own cell, or an unsearchable one of its region."""
        own = self.own_cells(uav, members)
        if cell in own:
            return True
        grid = self.grid
        if grid.free is None or not own or grid.searchable[cell]:
            return False
        part = self._partition(members)
        return part is not None and part.owner_of(cell) == uav

    def _partition(self, members: Sequence[str]) -> CellPartition | None:
        """The partition among `members` (as a UAV computes it), remembered per member set."""
        key = tuple(sort_ids(list(members)))
        if key not in self._parts:
            homes = {m: self.specs[m].home for m in key if m in self.specs}
            caps = {m: self.caps[m] for m in homes}
            self._parts[key] = compute(self.grid, homes, caps) if homes else None
        return self._parts[key]

    def own_cells(self, uav: str, members: Sequence[str]) -> frozenset[Cell]:
        """The cells `uav` owns in the partition among `members` (as it computes it)."""
        key = (tuple(sort_ids(list(members))), uav)
        cells = self._own.get(key)
        if cells is None:
            part = self._partition(members)
            cells = frozenset() if part is None else part.cells_of(uav)
            self._own[key] = cells
        return cells

    def members_at(self, uav: str, t: float) -> list[str] | None:
        """The members of `uav`'s latest partition sent by t."""
        parts = self.partitions.get(uav, [])
        times = self._part_times.get(uav)
        if times is None:
            times = self._part_times[uav] = [p.t for p in parts]
        k = bisect_right(times, t) - 1
        return list(parts[k].members) if k >= 0 else None

    def down(self, uav: str, t: float) -> bool:
        """Killed (and not yet back), frozen or cut off at t, by the launcher's word."""
        return any(
            f.agent == uav and f.kind in ("kill", "freeze", "cut") and f.t0 <= t < f.t1
            for f in self.faults
        )

    def left_by(self, uav: str, t: float) -> bool:
        lv = self.leaves.get(uav)
        return lv is not None and lv.t <= t

    def truth_at(self, sid: str, t: float, uav: str | None = None) -> list[tuple[float, float]]:
        """Where the survivor was at t by each state `uav` may have held as its newest then
        (newest first): every state of the last `hear_s`, and of any time since the UAV
        was deaf (frozen, cut off, unheard), and the newest before those."""
        states = self.truth.get(sid, [])
        times = self._truth_times.get(sid)
        if times is None:
            times = self._truth_times[sid] = [s.t for s in states]
        horizon = t - self.hear_s
        if uav is not None:
            for a, z in self.deaf(uav):
                if a <= t < z + self.hear_s:
                    # Deaf from a: the newest state it heard came a hear_s before.
                    horizon = min(horizon, a - self.hear_s)
        k = bisect_right(times, t) - 1
        env = self.scenario.environment
        out = []
        while k >= 0:
            s = states[k]
            out.append(
                bounded_linear_track(s.position, s.velocity, s.t, env.width, env.height).at(t)
            )
            if s.t <= horizon:
                break
            k -= 1
        return out

    def deaf(self, uav: str) -> list[tuple[float, float]]:
        """When `uav` could hear nothing: frozen, cut off, or not heard itself."""
        spans = [
            (x.t0, x.t1) for x in self.faults if x.agent == uav and x.kind in ("freeze", "cut")
        ]
        life = self.lives.get(uav)
        return spans + (life.unheard if life is not None else [])


def _dedup(msgs: list[Any]) -> list[Any]:
    out: list[Any] = []
    for m in msgs:
        if not out or out[-1] != m:
            out.append(m)
    return out
