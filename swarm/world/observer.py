"""A ground observer: alerts at first sight of a survivor, then at most once per interval.

Sight uses the first contact of the survivor's path with the observer's radius
over each step, so no pass is missed. Scheduled alerts from the scenario report
the survivor's true state at their time, reproducing the paper's "observer
alerts UAV k". Optional noise is seeded and lives in the state (the standard
library's generator: an observer process loads no numpy).
"""

from __future__ import annotations

import math
import random
from collections.abc import Mapping
from dataclasses import dataclass, field

import msgspec

from schemas.messages import Alert
from schemas.scenario import ObserverSpec
from swarm.space.compass import heading_from_bearing
from swarm.space.motion import Track, first_contact, stationary


@dataclass
class ObserverState:
    """What an observer remembers between steps."""

    spec: ObserverSpec
    width: float
    height: float
    t: float = 0.0
    last_alert: dict[str, float] = field(default_factory=dict)
    in_view: set[str] = field(default_factory=set)
    next_scheduled: int = 0
    rng: random.Random = field(default_factory=lambda: random.Random(0))


def init(
    spec: ObserverSpec, width: float, height: float, t0: float = 0.0, seed: int = 0
) -> ObserverState:
    sched = sorted(spec.alerts, key=lambda a: a.t)
    return ObserverState(
        msgspec.structs.replace(spec, alerts=sched),
        width,
        height,
        t=t0,
        rng=random.Random(seed),
    )


def _alert(
    state: ObserverState,
    survivor: str,
    path: Track,
    t_seen: float,
    t_now: float,
    bearing_deg: float | None = None,
) -> Alert:
    x, y = path.at(t_seen)
    vx, vy = path.velocity(t_seen)
    if vx == 0.0 and vy == 0.0:
        vx, vy = path.velocity(float(path.times[0]))
    heading = math.atan2(vy, vx) if bearing_deg is None else heading_from_bearing(bearing_deg)
    speed = math.hypot(*path.velocity(t_seen))
    spec = state.spec
    if spec.noise_m > 0:
        x += state.rng.gauss(0.0, spec.noise_m)
        y += state.rng.gauss(0.0, spec.noise_m)
    if spec.noise_deg > 0:
        heading += math.radians(state.rng.gauss(0.0, spec.noise_deg))
        heading = math.atan2(math.sin(heading), math.cos(heading))
    lkp = (min(max(x, 0.0), state.width), min(max(y, 0.0), state.height))
    state.last_alert[survivor] = t_now
    return Alert(
        observer=spec.id,
        t=t_now,
        survivor=survivor,
        lkp=lkp,
        heading=heading,
        speed=speed,
        t_seen=t_seen,
    )


def step(
    state: ObserverState, survivors: Mapping[str, Track], t: float, interval: float = 1.0
) -> tuple[ObserverState, list[Alert]]:
    """Advance to t; return the alerts raised in (state.t, t]."""
    out: list[Alert] = []
    spec = state.spec
    alerts = spec.alerts
    while state.next_scheduled < len(alerts) and alerts[state.next_scheduled].t <= t:
        sched = alerts[state.next_scheduled]
        path = survivors.get(sched.survivor)
        if path is None:
            break  # not heard from that survivor yet: report once its truth arrives
        state.next_scheduled += 1
        out.append(_alert(state, sched.survivor, path, sched.t, t, sched.bearing_deg))
    if spec.radius > 0:
        me = stationary(spec.position)
        for sid, path in survivors.items():
            x, y = path.at(t)
            visible_now = math.hypot(x - spec.position[0], y - spec.position[1]) <= spec.radius
            if sid not in state.in_view:
                t_seen = first_contact(path, me, state.t, t, spec.radius)
                if t_seen is None and visible_now:
                    t_seen = t  # on the circle at t: rounding put the root a hair past it
                if t_seen is not None:
                    out.append(_alert(state, sid, path, t_seen, t))
            elif visible_now and t - state.last_alert.get(sid, -math.inf) >= interval:
                out.append(_alert(state, sid, path, t, t))
            if visible_now:
                state.in_view.add(sid)
            else:
                state.in_view.discard(sid)
    state.t = t
    return state, out


def next_event(
    state: ObserverState,
    survivors: Mapping[str, Track],
    horizon: float = math.inf,
    interval: float = 1.0,
) -> float:
    """The earliest time from `state.t` on at which `step` would do something, or inf.

    That is a scheduled alert, a survivor entering the view circle (looked for up to
    `horizon`), or the next repeat for one in view; the event-driven engine jumps
    straight there and an observer process sleeps until then. A scheduled alert about
    a survivor not heard from yet waits for its truth, which changes `survivors`.
    """
    best = math.inf
    spec = state.spec
    if state.next_scheduled < len(spec.alerts):
        sched = spec.alerts[state.next_scheduled]
        if sched.survivor in survivors:
            best = max(sched.t, state.t)
    if spec.radius > 0:
        me = stationary(spec.position)
        for sid, path in survivors.items():
            if sid in state.in_view:
                best = min(best, state.last_alert.get(sid, state.t) + interval)
            elif best > state.t:
                tc = first_contact(path, me, state.t, min(horizon, best), spec.radius)
                if tc is not None:
                    best = min(best, tc)
    return best
