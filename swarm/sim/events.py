"""Event-driven in-process runner: the same state machines, jumping from event to event.

Between events nothing needs deciding: a UAV flies its plan and `swarm.uav.step`
finds detections analytically (first contact of footprint and survivor path),
so the runner only stops when something can change a decision: a plan ends, an
observer raises an alert, a survivor's velocity changes, or a find must reach
the other UAVs. A 30-minute trial then costs a few hundred steps instead of the
7,200 ticks of `swarm.sim.mission`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from schemas.messages import Alert, Detection, Message, Plan
from schemas.scenario import Scenario
from swarm import observer as observer_sm
from swarm import survivor as survivor_sm
from swarm import uav as uav_sm
from swarm.motion import Track

# A find reaches the other UAVs this long after it (sim s), as over a network.
LATENCY = 0.05


@dataclass
class Trial:
    """One run: when each survivor was found, how far each UAV flew, and what it cost."""

    t_end: float
    end_reason: str
    found: dict[str, Detection]
    alerted: dict[str, float]
    distance: dict[str, float]
    events: int = 0
    decisions: int = 0
    plan_s: float = 0.0
    uavs: dict[str, uav_sm.UavState] = field(default_factory=dict)

    def time_to_find(self, survivor: str) -> float:
        """Sim seconds until `survivor` was first seen, or inf."""
        d = self.found.get(survivor)
        return math.inf if d is None else d.t_seen


def _truth_times(paths: dict[str, Track]) -> list[tuple[float, str]]:
    """When each survivor's velocity changes (it reaches the boundary), in order."""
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


def run(
    scenario: Scenario,
    t_max: float | None = None,
    timer: Callable[[], float] | None = None,
    stop_when_found: bool = True,
    lazy: bool = True,
) -> Trial:
    """Run `scenario` from t = 0 to the end; `timer` (e.g. perf_counter) times the decisions.

    `lazy` skips steps that could only fly (the default); without it every UAV steps
    at every event, which must give the same finds (a test holds the two together).
    """
    env = scenario.environment
    t_max = scenario.timeout if t_max is None else t_max
    paths = {v.id: survivor_sm.track(v, env.width, env.height) for v in scenario.survivors}
    # An observer with no scheduled alert that no survivor ever comes near cannot act:
    # leave it out (exact, and most of a Monte-Carlo trial's observers are such).
    specs = scenario.observers if scenario.strategy == "wbe" else []
    near = _near(
        np.array([o.position for o in specs], dtype=np.float64).reshape(-1, 2),
        np.array([o.radius for o in specs], dtype=np.float64),
        paths.values(),
        t_max,
    )
    # Only a WBE UAV acts on alerts: a lawnmower team's search is the same without them.
    listens = scenario.strategy == "wbe"
    observers = [
        observer_sm.init(o, env.width, env.height, seed=scenario.seed + k)
        for k, o in enumerate(specs)
        if listens and (o.alerts or (o.radius > 0 and near[k]))
    ]
    uavs: dict[str, uav_sm.UavState] = {}
    found: dict[str, Detection] = {}
    alerted: dict[str, float] = {}
    trial = Trial(0.0, "timeout", found, alerted, {}, uavs=uavs)
    outbox: list[Message] = []

    def take(uid: str, out: list[Message]) -> None:
        for m in out:
            if isinstance(m, Detection):
                found.setdefault(m.survivor, m)
                if len(scenario.uavs) > 1:
                    outbox.append(m)

    for u in scenario.uavs:
        t0 = timer() if timer else 0.0
        state, out = uav_sm.init(uav_sm.UavConfig.from_scenario(scenario, u.id), 0.0)
        if timer:
            trial.plan_s += timer() - t0
            trial.decisions += 1
        uavs[u.id] = state
        take(u.id, out)
    inbox: list[Message] = [survivor_sm.state_at(sid, p, 0.0) for sid, p in paths.items()]
    changes = _truth_times(paths)
    due = [0.0] * len(observers)
    t = 0.0
    while True:
        trial.events += 1
        while changes and changes[0][0] <= t:
            _, sid = changes.pop(0)
            inbox.append(survivor_sm.state_at(sid, paths[sid], t))
        for k, obs in enumerate(observers):
            # One that is not due would do nothing: its next contact is later by definition.
            if due[k] > t:
                continue
            _, alerts = observer_sm.step(obs, paths, t)
            due[k] = observer_sm.next_event(obs, paths, t_max)
            for a in alerts:
                alerted.setdefault(a.survivor, a.t_seen)
            inbox.extend(alerts)
        delivered, inbox = inbox + outbox, []
        outbox.clear()
        for uid, state in uavs.items():
            # A lawnmower UAV ignores alerts; with nothing else for it and nothing due by
            # itself, a step would only fly, which its next step does just as exactly.
            msgs = (
                delivered
                if state.cfg.strategy == "wbe"
                else [m for m in delivered if not isinstance(m, Alert)]
            )
            if lazy and not msgs and uav_sm.next_wakeup(state) > t and t < t_max:
                continue
            t0 = timer() if timer else 0.0
            _, out = uav_sm.step(state, uav_sm.Inputs(messages=msgs), t)
            if timer and any(isinstance(m, Plan) for m in out):
                trial.plan_s += timer() - t0
                trial.decisions += 1
            take(uid, out)
        if paths and len(found) == len(paths) and stop_when_found:
            trial.end_reason = "all_found"
            break
        if all(s.mode == "done" for s in uavs.values()):
            trial.end_reason = "coverage_complete"
            break
        if t >= t_max:
            break
        nxt = min(
            [t_max]
            + [uav_sm.next_wakeup(s) for s in uavs.values()]
            + due
            + ([changes[0][0]] if changes else [])
            + ([t + LATENCY] if outbox else [])
        )
        t = max(nxt, math.nextafter(t, math.inf))
    trial.t_end = t
    for state in uavs.values():
        if state.t < t:  # skipped steps: fly the rest of the way
            uav_sm.step(state, uav_sm.Inputs(), t)
    trial.distance = {uid: s.distance for uid, s in uavs.items()}
    return trial
