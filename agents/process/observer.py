"""`swarm agent observer`: a ground observer as a process; alerts on sight and on schedule.

It wakes when a survivor's truth arrives and when its next alert can be due (a
scheduled one, a repeat for a survivor in view, the first contact of a known
survivor's path with its view circle); it sleeps otherwise.
"""

from __future__ import annotations

import threading

from agents.runtime.common import (
    AgentContext,
    Clock,
    ErrorReporter,
    Inbox,
    declare_publishers,
    follow_start,
    publish,
    run_loop,
)
from agents.runtime.interest import watch_regions
from schemas.messages import SurvivorState
from swarm.space.motion import Track
from swarm.world import observer as sm
from swarm.world.survivor import track_from_state
from swarm.world.survivor import tracks as survivor_tracks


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
        (x, y), r = spec.position, spec.radius
        view = k.regions((x - r, y - r, x + r, y + r)) if r > 0 else []
        if r > 0:
            watch_regions(node, k, (x - r, y - r, x + r, y + r), inbox.push)
        for sid in sorted({a.survivor for a in spec.alerts}):
            node.subscribe(k.truth_of(sid), inbox.push, durable=True)
        declare_publishers(node, k, "observer", ctx.ident)
        # Alerts go out in their LKP's region: declare where they will be, before the Start.
        paths = survivor_tracks(ctx.scenario)
        lkps = [paths[a.survivor].at(a.t) for a in spec.alerts if a.survivor in paths]
        for region in dict.fromkeys([*view, *(k.region_of(*p) for p in lkps)]):
            node.declare(k.alert(ctx.ident, region), cache=k.cache_of(k.alert(ctx.ident)))
        node.liveliness_token(k.alive("observer", ctx.ident))
        errors = ErrorReporter(node, k, ctx.ident, inbox)
        if not clock.wait_ready(stop, ctx.parent):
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
