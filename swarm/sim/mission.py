"""Run a whole scenario in one process: the same state machines, an in-memory bus, virtual time.

Used by tests. Each UAV is a `swarm.peer.UavPeer`, the same object the UAV
process runs, on a virtual wall clock (sim time / time scale); each tick delivers
what was published in the previous one, so a message takes one tick to arrive,
as over a network. A killed UAV's liveliness token goes at once.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from schemas.messages import Detection, Event, Message
from schemas.scenario import Scenario
from swarm import observer as observer_sm
from swarm import survivor as survivor_sm
from swarm import uav as uav_sm
from swarm.motion import Track
from swarm.peer import PeerTiming, UavPeer
from swarm.sim.bus import Bus


@dataclass
class SimResult:
    """What happened: finds, end, and every UAV's final state."""

    t_end: float
    end_reason: str
    found: dict[str, Detection]
    alerted: dict[str, float]
    uavs: dict[str, uav_sm.UavState]
    events: list[Event] = field(default_factory=list)
    log: list[tuple[float, Message]] | None = None

    def coverage(self) -> float:
        """Fraction of grid cells covered by anyone (the union of every UAV's knowledge)."""
        arrays = [u.covered_at for u in self.uavs.values()]
        covered = np.zeros(arrays[0].shape, dtype=bool)
        for a in arrays:
            covered |= np.isfinite(a)
        return float(covered.mean())


def run(
    scenario: Scenario,
    dt: float = 0.25,
    t_max: float | None = None,
    kills: Mapping[str, float] | None = None,
    keep_log: bool = False,
) -> SimResult:
    """Run `scenario` until all are found, all UAVs are done, or timeout; ticks of `dt` sim s."""
    env = scenario.environment
    t_max = scenario.timeout if t_max is None else t_max
    kills = dict(kills or {})
    bus = Bus(log=[] if keep_log else None)
    paths: dict[str, Track] = {
        v.id: survivor_sm.track(v, env.width, env.height) for v in scenario.survivors
    }
    observers = [
        observer_sm.init(o, env.width, env.height, seed=scenario.seed + k)
        for k, o in enumerate(scenario.observers)
    ]
    # Virtual wall time runs at the scenario's time scale, as in a launched mission.
    scale = scenario.time_scale
    peers = start_peers(scenario, sim_timing(scenario))
    for peer in peers.values():
        for m in peer.join(0.0, 0.0, peers, []) or []:
            bus.publish(0.0, m)
    for sid, path in paths.items():
        bus.publish(0.0, survivor_sm.state_at(sid, path, 0.0))
    found: dict[str, Detection] = {}
    alerted: dict[str, float] = {}
    events: list[Event] = []
    alive = set(peers)
    states = {uid: p.state for uid, p in peers.items() if p.state is not None}
    t = 0.0
    end_reason = "timeout"
    last_truth = 0.0
    while t < t_max:
        t_next = min(t + dt, t_max)
        inbox = bus.deliver(t_next)
        for sid, path in paths.items():
            if survivor_sm.changed_between(path, t, t_next) or t_next - last_truth >= 1.0:
                bus.publish(t_next, survivor_sm.state_at(sid, path, t_next))
        if t_next - last_truth >= 1.0:
            last_truth = t_next
        for obs in observers:
            _, alerts = observer_sm.step(obs, paths, t_next)
            for a in alerts:
                alerted.setdefault(a.survivor, a.t_seen)
                bus.publish(t_next, a)
        dead = {u for u, tk in kills.items() if tk <= t_next and u in alive}
        alive -= dead
        wall = t_next / scale
        for uid in sorted(alive):
            peer = peers[uid]
            for d in dead:  # a killed process's token goes at once
                peer.token(d, False, wall)
            for m in inbox:
                peer.receive(m, wall)
            out = peer.tick(wall, t_next)
            for m in out:
                if isinstance(m, Detection):
                    found.setdefault(m.survivor, m)
                if isinstance(m, Event):
                    events.append(m)
                bus.publish(t_next, m)
        t = t_next
        if paths and len(found) == len(paths):
            end_reason = "all_found"
            break
        if all(states[u].mode == "done" for u in alive):
            end_reason = "coverage_complete"
            break
    return SimResult(t, end_reason, found, alerted, states, events, bus.log)


def sim_timing(scenario: Scenario) -> PeerTiming:
    """Peers in one process: heartbeats as over the network, coverage every step, no poses.

    The bus loses nothing, so the periodic full coverage resend is left out.
    """
    return PeerTiming(
        membership_timeout_s=scenario.heartbeat_timeout,
        pose_period_s=math.inf,
        coverage_period_s=0.0,
        coverage_resend_s=math.inf,
    )


def start_peers(scenario: Scenario, timing: PeerTiming) -> dict[str, UavPeer]:
    """One peer per UAV, with the epoch at virtual wall time 0."""
    roster = frozenset(u.id for u in scenario.uavs)
    return {
        u.id: UavPeer(uav_sm.UavConfig.from_scenario(scenario, u.id), roster, timing, 0.0, 0.0)
        for u in scenario.uavs
    }


def time_to_find(result: SimResult, survivor: str) -> float:
    d = result.found.get(survivor)
    return d.t_seen if d is not None else math.inf
