"""Event-driven in-process runner: the same state machines, jumping from event to event.

Between events nothing needs deciding: a UAV flies its plan and `swarm.uav.step`
finds detections analytically (first contact of footprint and survivor path),
so the runner only stops when something can change a decision: a plan ends, an
observer raises an alert, a survivor's velocity changes (it turns or stops), or a find must reach
the other UAVs. A 30-minute trial then costs a few hundred steps instead of the
7,200 ticks of `swarm.sim.mission`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from functools import partial

import numpy as np
from numpy.typing import NDArray

from schemas.messages import Alert, Detection, Leave, Message, Plan
from schemas.scenario import Scenario
from swarm import uav as uav_sm
from swarm.mission.outcome import Outcome
from swarm.sim.result import SimResult
from swarm.space.motion import Track
from swarm.team.peer import PeerTiming, UavPeer
from swarm.uav import Search, search_of
from swarm.world import observer as observer_sm
from swarm.world import survivor as survivor_sm

# A find reaches the other UAVs this long after it (sim s), as over a network.
LATENCY = 0.05


def _truth_times(paths: dict[str, Track]) -> list[tuple[float, str]]:
    """When each survivor's velocity changes (it turns or reaches the boundary), in order."""
    return sorted((float(t), sid) for sid, p in paths.items() for t in p.times[1:])


def _near(
    where: NDArray[np.float64], radius: NDArray[np.float64], paths: Iterable[Track], t_max: float
) -> NDArray[np.bool_]:
    """Which of the points `where` (n x 2) some path passes within `radius` of by t_max.

    Generous by a micrometre: keeping an observer that never fires changes nothing.
    """
    near = np.zeros(len(where), dtype=bool)
    for p in paths:
        pts = p.path_between(0.0, t_max)
        a, d = pts[:-1], np.diff(pts, axis=0)
        dd = (d * d).sum(axis=1)
        rel = where[:, None, :] - a[None, :, :]
        u = np.clip((rel * d[None]).sum(axis=2) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
        gap = np.hypot(*(rel - u[:, :, None] * d[None]).transpose(2, 0, 1)).min(axis=1)
        near |= gap <= radius + 1e-6
    return near


def mc_timing(coverage: bool = True) -> PeerTiming:
    """Peers in a Monte-Carlo trial: nobody fails, so tokens alone decide who is alive, and
    only finds travel between UAVs (as before peers existed): no periodic output at all.

    Without `coverage` not even the Coverage said before "done" (it only tells the end
    reason `coverage_complete` from `all_idle`), so a UAV never sweeps what it flew for it."""
    inf = math.inf
    return PeerTiming(
        membership_timeout_s=None,
        pose_period_s=inf,
        heartbeat_period_s=inf,
        coverage_period_s=inf,
        coverage_resend_s=inf,
        say_coverage=coverage,
    )


@dataclass
class _Engine:
    """One trial in progress: the agents, what is in flight, and when things are due."""

    scenario: Scenario
    t_max: float
    timer: Callable[[], float] | None
    lazy: bool
    trial: SimResult
    paths: dict[str, Track]
    observers: list[observer_sm.ObserverState]
    peers: dict[str, UavPeer]
    inbox: list[Message] = field(default_factory=list)
    outbox: list[Message] = field(default_factory=list)
    changes: list[tuple[float, str]] = field(default_factory=list)
    due: list[float] = field(default_factory=list)
    outcome: Outcome = field(init=False)
    search: Search = field(init=False)

    def __post_init__(self) -> None:
        self.outcome = Outcome(self.scenario)
        self.trial.found = self.outcome.found
        self.search = search_of(self.scenario.strategy)

    def take(self, out: list[Message]) -> None:
        for m in out:
            self.outcome.take(m)
            # pmap's UAVs take their peers' sweeps out of their clouds: plans travel too.
            shared = isinstance(m, (Detection, Leave)) or (
                isinstance(m, Plan) and self.search.hears_team
            )
            if shared and len(self.peers) > 1:
                self.outbox.append(m)

    def timed(self, plan: Callable[[], list[Message]]) -> list[Message]:
        """Run one UAV decision, timing it if a timer was given and it made a plan."""
        t0 = self.timer() if self.timer else 0.0
        out = plan()
        if self.timer and any(isinstance(m, Plan) for m in out):
            self.trial.plan_s += self.timer() - t0
            self.trial.decisions += 1
        return out

    def start(self) -> None:
        ids = list(self.peers)
        for peer in self.peers.values():
            self.take(self.timed(partial(_join, peer, ids)))
        self.inbox = [survivor_sm.state_at(sid, p, 0.0) for sid, p in self.paths.items()]
        self.changes = _truth_times(self.paths)
        self.due = [0.0] * len(self.observers)

    def observe(self, t: float) -> None:
        """Survivors' velocity changes and the observers that are due, into the inbox."""
        while self.changes and self.changes[0][0] <= t:
            _, sid = self.changes.pop(0)
            self.inbox.append(survivor_sm.state_at(sid, self.paths[sid], t))
        for k, obs in enumerate(self.observers):
            # One that is not due would do nothing: its next contact is later by definition.
            if self.due[k] > t:
                continue
            _, alerts = observer_sm.step(obs, self.paths, t)
            self.due[k] = observer_sm.next_event(obs, self.paths, self.t_max)
            for a in alerts:
                self.outcome.take(a)
            self.inbox.extend(alerts)

    def step_uavs(self, t: float) -> None:
        delivered, self.inbox = self.inbox + self.outbox, []
        self.outbox.clear()
        for peer in self.peers.values():
            # A lawnmower UAV ignores alerts; with nothing else for it and nothing due by
            # itself, a step would only fly, which its next step does just as exactly.
            msgs = (
                delivered
                if self.search.answers_alerts
                else [m for m in delivered if not isinstance(m, Alert)]
            )
            if self.lazy and not msgs and peer.next_wakeup() > t and t < self.t_max:
                continue
            for m in msgs:
                peer.receive(m, t)
            self.take(self.timed(partial(peer.tick, t, t)))

    def next_time(self, t: float) -> float:
        nxt = min(
            [self.t_max]
            + [p.next_wakeup() for p in self.peers.values()]
            + self.due
            + ([self.changes[0][0]] if self.changes else [])
            + ([t + LATENCY] if self.outbox else [])
        )
        return max(nxt, math.nextafter(t, math.inf))


def run(
    scenario: Scenario,
    t_max: float | None = None,
    timer: Callable[[], float] | None = None,
    stop_when_found: bool = True,
    lazy: bool = True,
    coverage: bool = True,
    starts: uav_sm.Starts | None = None,
) -> SimResult:
    """Run `scenario` from t = 0 to the end; `timer` (e.g. perf_counter) times the decisions.

    `lazy` skips steps that could only fly (the default); without it every UAV steps
    at every event, which must give the same finds (a test holds the two together).
    Without `coverage` the UAVs say no Coverage (the same finds; `coverage_complete` ends
    show as `all_idle`), which spares sweeping for it what they flew. Virtual wall time
    equals sim time here.
    `starts`: the starts of the study this trial is one of (see `swarm.uav.Starts`).
    """
    t_max = scenario.timeout if t_max is None else t_max
    paths = survivor_sm.tracks(scenario, t_max)
    timing = mc_timing(coverage)
    peers = {
        u.id: UavPeer.for_scenario(scenario, u.id, timing, 0.0, 0.0, starts) for u in scenario.uavs
    }
    trial = SimResult(0.0, "timeout", {}, {}, {})
    eng = _Engine(
        scenario, t_max, timer, lazy, trial, paths, _observers(scenario, paths, t_max), peers
    )
    eng.start()
    trial.uavs = {uid: p.state for uid, p in peers.items() if p.state is not None}
    t = 0.0
    while True:
        trial.steps += 1
        eng.observe(t)
        eng.step_uavs(t)
        reason = eng.outcome.end_reason(t, t_max, peers, stop_when_found)
        if reason is not None:
            trial.end_reason = reason
            break
        t = eng.next_time(t)
    trial.t_end = t
    for peer in peers.values():
        if peer.state is not None and peer.state.t < t:  # skipped steps: fly the rest
            peer.tick(t, t)
    trial.alerted = {sid: a.t_seen for sid, a in eng.outcome.alerts.items()}
    trial.outcome = eng.outcome
    return trial


def _join(peer: UavPeer, team: list[str]) -> list[Message]:
    """A peer joins at t = 0 with the whole team's tokens up."""
    return peer.join(0.0, 0.0, team, []) or []


def _observers(
    scenario: Scenario, paths: dict[str, Track], t_max: float
) -> list[observer_sm.ObserverState]:
    """The observers that can act: an observer with no scheduled alert that no survivor ever
    comes near is left out (exact, and most of a Monte-Carlo trial's observers are such)."""
    env = scenario.environment
    # A lawnmower team's search is the same without alerts.
    specs = scenario.observers if search_of(scenario.strategy).answers_alerts else []
    if not specs:
        return []
    near = _near(
        np.array([o.position for o in specs], dtype=np.float64).reshape(-1, 2),
        np.array([o.radius for o in specs], dtype=np.float64),
        paths.values(),
        t_max,
    )
    return [
        observer_sm.init(o, env.width, env.height, seed=scenario.seed + k)
        for k, o in enumerate(specs)
        if o.alerts or (o.radius > 0 and near[k])
    ]
