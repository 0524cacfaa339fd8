"""`swarm agent observer`: a ground observer as a process; alerts on sight and on schedule.

It wakes when a survivor's truth arrives and when its next alert can be due (a
scheduled one, a repeat for a survivor in view, the first contact of a known
survivor's path with its view circle); it sleeps otherwise.
"""

from __future__ import annotations

import threading

from agents.common import (
    AgentContext,
    Clock,
    ErrorReporter,
    Inbox,
    RegionWatch,
    follow_start,
    publish,
    run_loop,
)
from schemas.messages import SurvivorState
from swarm import observer as sm
from swarm.motion import Track
from swarm.survivor import track_from_state


def main(ctx: AgentContext, stop: threading.Event) -> int:
    k = ctx.keys
    env = ctx.scenario.environment
    spec = next(o for o in ctx.scenario.observers if o.id == ctx.ident)
    index = [o.id for o in ctx.scenario.observers].index(ctx.ident)
    clock = Clock(ctx.epoch, ctx.time_scale)
    inbox = Inbox.for_mission(ctx, clock)
    inbox.wake_on = (SurvivorState,)
    with ctx.open() as node:
        follow_start(node, k, clock, inbox)
        # Only the survivors it can see (the regions of its view) or must report (by id).
        if spec.radius > 0:
            (x, y), r = spec.position, spec.radius
            RegionWatch(node, k, inbox.push).follow((x - r, y - r, x + r, y + r))
        for sid in sorted({a.survivor for a in spec.alerts}):
            node.subscribe(k.truth_of(sid), inbox.push, durable=True)
        node.liveliness_token(k.alive("observer", ctx.ident))
        errors = ErrorReporter(node, k, ctx.ident, inbox)
        if not clock.wait_ready(stop):
            return 0 if stop.is_set() else 1
        state = sm.init(spec, env.width, env.height, seed=ctx.scenario.seed + index)
        tracks: dict[str, Track] = {}

        def tick(t: float) -> float:
            for _, msg in inbox.drain():
                old = tracks.get(msg.survivor) if isinstance(msg, SurvivorState) else None
                # A cached state may come after a newer one: keep the newest.
                if isinstance(msg, SurvivorState) and (old is None or msg.t >= old.times[0]):
                    tracks[msg.survivor] = track_from_state(msg, env.width, env.height)
            _, alerts = sm.step(state, tracks, t)
            publish(node, k, alerts)
            errors.tick(t)
            return sm.next_event(state, tracks)

        run_loop(stop, clock, ctx.rate, ctx.parent, tick, inbox.wake)
    return 0
