"""Run a whole scenario in one process: the same state machines, an in-memory bus, virtual time.

Used by tests. Each UAV is a `swarm.team.peer.UavPeer`, the same object the UAV
process runs, on a virtual wall clock (sim time / time scale); each tick delivers
what was published in the previous one, so a message takes one tick to arrive,
as over a network. A killed UAV's liveliness token goes at once.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from schemas.messages import Event, FaultEvent, MembershipChange, Message
from schemas.scenario import Fault, Scenario
from swarm.evidence.notices import resume
from swarm.mission.outcome import Outcome
from swarm.mission.scenario import fault_overlap, timing
from swarm.sim.bus import Bus
from swarm.sim.result import SimResult
from swarm.space.motion import Track
from swarm.team.peer import HOVER_GAP_S, PeerTiming, UavPeer
from swarm.wire.keys import BY_TYPE
from swarm.world import observer as observer_sm
from swarm.world import survivor as survivor_sm


class _Durable:
    """Durable-key messages held for one side of a broken link, as zenoh-ext keeps them:
    each publisher's last `cache` per kind, fetched oldest first when the link is back."""

    def __init__(self) -> None:
        self._by: dict[str, dict[tuple[type, str], deque[Message]]] = {}

    def keep(self, uid: str, msgs: list[Message]) -> None:
        """Keep the durable part of msgs for uid."""
        by = self._by.setdefault(uid, {})
        for m in msgs:
            row = BY_TYPE.get(type(m))
            if row is not None and row.cache > 0:
                sender = getattr(m, row.sender or "", "")
                by.setdefault((type(m), sender), deque(maxlen=row.cache)).append(m)

    def take(self, uid: str) -> list[Message]:
        """What is held for uid, oldest first; it is held no longer."""
        by = self._by.pop(uid, {})
        return sorted((m for q in by.values() for m in q), key=lambda m: getattr(m, "t", 0.0))


@dataclass
class _Team:
    """The UAV peers and the faults they suffer, on virtual wall time.

    A kill takes a UAV's token away at once; a freeze or a cut takes it away after
    the link lease, as a router expiring the link would, and a cut UAV loses sight
    of everyone's tokens the same way. Nothing reaches or leaves a frozen, cut or
    dead UAV. A killed UAV with `respawn` comes back as a new peer that joins late.
    """

    scenario: Scenario
    peers: dict[str, UavPeer]
    faults: list[Fault]
    lease: float
    timing: PeerTiming
    seen: dict[tuple[str, str], bool] = field(default_factory=dict)
    respawn_at: dict[str, float] = field(default_factory=dict)
    fired: dict[int, float] = field(default_factory=dict)
    healed: set[int] = field(default_factory=set)
    # What a cut UAV published on durable keys; its peers recover it when the cut heals.
    cached: _Durable = field(default_factory=_Durable)
    # What a frozen or cut UAV missed on durable keys; it recovers that once it hears.
    missed: _Durable = field(default_factory=_Durable)

    def hold(self, uid: str, m: Message) -> None:
        """A cut UAV's message: kept if its key is durable, as its publisher's cache would."""
        self.cached.keep(uid, [m])

    def recovered(self, uid: str) -> list[Message]:
        """What the peers' subscribers fetch from a healed UAV's caches, oldest first."""
        return self.cached.take(uid)

    def miss(self, uid: str, msgs: list[Message]) -> None:
        """What a frozen or cut UAV does not hear; its subscribers recover the durable part."""
        self.missed.keep(uid, msgs)

    def inbox_of(self, uid: str, inbox: list[Message]) -> list[Message]:
        """What a UAV that hears hears now: what it missed first, if it was deaf."""
        return self.missed.take(uid) + inbox

    def status(self, uid: str, wall: float) -> tuple[str, float]:
        """("dead" | "frozen" | "cut" | "up", wall time the fault began)."""
        for k, f in enumerate(self.faults):
            since = self.fired.get(k)
            if f.agent != uid or since is None:
                continue
            if f.kind in ("freeze", "cut") and since <= wall < since + f.duration:
                return ("frozen" if f.kind == "freeze" else "cut"), since
        return ("dead", 0.0) if uid not in self.peers else ("up", 0.0)

    def fire(self, t: float, wall: float) -> list[Message]:
        """Start the faults due by sim time t; respawn the UAVs whose delay is over. Says
        each, as the launcher's fault notices and respawn Events do (`agents.launch.faults`)."""
        said: list[Message] = []
        for k, f in enumerate(self.faults):
            since = self.fired.get(k)
            ends = since is not None and f.kind in ("freeze", "cut") and k not in self.healed
            if ends and since is not None and wall >= since + f.duration:
                self.healed.add(k)
                said.append(resume(t, f.agent or "", f.kind))
                if f.kind == "cut" and f.agent is not None:
                    said += self.recovered(f.agent)
                if f.kind == "freeze" and f.agent in self.peers:
                    self.peers[f.agent].continued(wall)  # as the process's SIGCONT tells it
            if k in self.fired or t < f.t or f.agent not in self.peers:
                continue
            self.fired[k] = wall
            said.append(FaultEvent(t=t, action=f.kind, agent=f.agent, duration=f.duration))
            if f.kind == "kill":
                del self.peers[f.agent]
                spec = next(u for u in self.scenario.uavs if u.id == f.agent)
                if spec.respawn:
                    self.respawn_at[f.agent] = wall + spec.respawn_delay
        for uid, when in list(self.respawn_at.items()):
            if wall >= when:
                del self.respawn_at[uid]
                said.append(Event(agent="launcher", t=t, kind="respawn", detail=uid))
                self.peers[uid] = UavPeer.for_scenario(self.scenario, uid, self.timing, 0.0, wall)
        return said

    def tokens(self, wall: float) -> None:
        """Tell each running peer of the tokens it can see change."""
        for o, peer in self.peers.items():
            mine, since = self.status(o, wall)
            if mine == "frozen":
                continue
            for u in self.scenario.uavs:
                if u.id == o:
                    continue
                state, began = self.status(u.id, wall)
                gone = state == "dead" or (
                    state in ("frozen", "cut") and wall >= began + self.lease
                )
                blind = mine == "cut" and wall >= since + self.lease
                # A cut UAV cannot bring back a token it has lost (to a freeze before).
                held = state != "cut" or self.seen.get((o, u.id), True)
                up = not (gone or blind) and held
                if self.seen.get((o, u.id), True) != up:
                    self.seen[(o, u.id)] = up
                    peer.token(u.id, up, wall)


def run(
    scenario: Scenario,
    dt: float = 0.25,
    t_max: float | None = None,
    kills: Mapping[str, float] | None = None,
    keep_log: bool = False,
    faults: Sequence[Fault] = (),
) -> SimResult:
    """Run `scenario` until all are found, all UAVs are done, or timeout; ticks of `dt` sim s.

    `kills` (UAV -> sim time) and `faults` (kill, freeze, cut; durations in wall seconds)
    come on top of the scenario's own `[[faults]]`.
    """
    env = scenario.environment
    t_max = scenario.timeout if t_max is None else t_max
    bus = Bus(log=[] if keep_log else None)
    paths = survivor_sm.tracks(scenario, t_max)
    observers = [
        observer_sm.init(o, env.width, env.height, seed=scenario.seed + k)
        for k, o in enumerate(scenario.observers)
    ]
    team = _team(scenario, kills or {}, faults)
    outcome = Outcome(scenario)
    res = SimResult(0.0, "timeout", outcome.found, {}, {}, outcome, log=bus.log)
    _start(team, bus, res, paths)
    # Virtual wall time runs at the scenario's time scale, as in a launched mission.
    scale = scenario.time_scale
    t = 0.0
    last_truth = 0.0
    while t < t_max:
        t_next = min(t + dt, t_max)
        wall = t_next / scale
        inbox = bus.deliver(t_next)
        last_truth = _world(bus, paths, observers, outcome, (t, t_next), last_truth)
        _turns(team, bus, res, inbox, t_next, wall)
        t = res.t_end = t_next
        reason = outcome.end_reason(t, t_max, team.peers)
        if reason is not None:
            res.end_reason = reason
            break
    # States change in place; only a respawn brings a new one. A killed UAV's stays.
    res.uavs.update({u: p.state for u, p in team.peers.items() if p.state is not None})
    res.alerted = {sid: a.t_seen for sid, a in outcome.alerts.items()}
    return res


def _team(scenario: Scenario, kills: Mapping[str, float], faults: Sequence[Fault]) -> _Team:
    """Every UAV's peer at home, and every fault it will suffer: the scenario's own,
    `faults` and `kills`, in time order. ValueError if two faults of a UAV overlap."""
    peer_timing = sim_timing(scenario)
    extra = [Fault(kind="kill", agent=u, t=tk) for u, tk in kills.items()]
    overlap = fault_overlap([*scenario.faults, *faults], scenario.time_scale)
    if overlap is not None:
        raise ValueError(overlap)
    return _Team(
        scenario,
        {u.id: UavPeer.for_scenario(scenario, u.id, peer_timing, 0.0, 0.0) for u in scenario.uavs},
        sorted([*scenario.faults, *faults, *extra], key=lambda f: f.t),
        timing(scenario).link_lease_s,
        peer_timing,
    )


def _start(team: _Team, bus: Bus, res: SimResult, paths: Mapping[str, Track]) -> None:
    """Time 0: every peer joins the whole team, and each survivor says where it is."""
    for peer in team.peers.values():
        for m in peer.join(0.0, 0.0, team.peers, []) or []:
            _record(res, m)
            bus.publish(0.0, m)
    res.uavs.update({u: p.state for u, p in team.peers.items() if p.state is not None})
    for sid, path in paths.items():
        bus.publish(0.0, survivor_sm.state_at(sid, path, 0.0))


def _world(
    bus: Bus,
    paths: Mapping[str, Track],
    observers: Sequence[observer_sm.ObserverState],
    outcome: Outcome,
    tick: tuple[float, float],
    last_truth: float,
) -> float:
    """The world's part of the tick (t, t_next]: each survivor's truth when it turns, and
    every sim second; the observers' alerts. Returns when the truth was last all sent."""
    t, t_next = tick
    for sid, path in paths.items():
        if survivor_sm.changed_between(path, t, t_next) or t_next - last_truth >= 1.0:
            bus.publish(t_next, survivor_sm.state_at(sid, path, t_next))
    if t_next - last_truth >= 1.0:
        last_truth = t_next
    for obs in observers:
        _, alerts = observer_sm.step(obs, paths, t_next)
        for a in alerts:
            outcome.take(a)
            bus.publish(t_next, a)
    return last_truth


def _turns(
    team: _Team, bus: Bus, res: SimResult, inbox: list[Message], t: float, wall: float
) -> None:
    """The team's part of the tick to `t`: faults due fire, tokens change, and each peer
    hears `inbox` (unless it is deaf) and speaks (to the bus, or to its cache if cut)."""
    for e in team.fire(t, wall):
        bus.publish(t, e)
    team.tokens(wall)
    for uid in sorted(team.peers):
        state = team.status(uid, wall)[0]
        if state in ("frozen", "cut"):
            team.miss(uid, inbox)
            heard = inbox
        else:
            heard = team.inbox_of(uid, inbox)
        for m in _step(team, uid, state, wall, t, heard):
            _record(res, m)  # a cut UAV's own log still has it
            if state != "cut":
                bus.publish(t, m)
            else:
                team.hold(uid, m)


def _step(
    team: _Team, uid: str, state: str, wall: float, t: float, inbox: list[Message]
) -> list[Message]:
    """One peer's turn in `state` (its `_Team.status`): join (a respawn asks the peers it
    can reach), or hear and tick. What a cut UAV says reaches nobody; the caller keeps it
    off the bus.
    """
    peer = team.peers[uid]
    if state == "frozen":
        return []
    cut = state == "cut"
    if not peer.joined:
        up = [u for u in team.peers if u != uid and team.status(u, wall)[0] == "up"]
        reach = [] if cut else up
        known = [s for u in reach if (s := team.peers[u].mission_state()) is not None]
        return peer.join(wall, t, [uid, *reach], known) or []
    if not cut:  # nothing from a frozen, cut or dead UAV is on the bus
        for m in inbox:
            peer.receive(m, wall)
    return peer.tick(wall, t)


def _record(res: SimResult, m: Message) -> None:
    assert res.outcome is not None
    res.outcome.take(m)
    if isinstance(m, Event):
        res.events.append(m)
    elif isinstance(m, MembershipChange):
        res.changes.append(m)


def sim_timing(scenario: Scenario) -> PeerTiming:
    """Peers in one process: heartbeats as over the network, coverage every step, no poses.

    The bus loses nothing, so the periodic full coverage resend is left out.
    """
    return PeerTiming(
        membership_timeout_s=timing(scenario).membership_timeout_s,
        pose_period_s=math.inf,
        coverage_period_s=0.0,
        coverage_resend_s=math.inf,
        hover_gap_s=HOVER_GAP_S,
    )


def time_to_find(result: SimResult, survivor: str) -> float:
    d = result.found.get(survivor)
    return d.t_seen if d is not None else math.inf
