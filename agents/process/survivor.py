"""`swarm agent survivor`: one survivor as a process; publishes its truth on change only.

Its track is a pure function of its last state (straight, stopping at the edge), so
it wakes only when that changes: at t = 0 (said as soon as the Start is known, before
the epoch), when it turns and when it reaches the
boundary; and when it walks into a new truth region (`swarm.wire.keys.Keys.region_of`), whose
watchers then hear of it. The truth topic is durable: a late joiner or a healed link gets the last
state from the publisher's cache, not from a periodic repeat. Its path is
`swarm.world.survivor.tracks`' for the scenario, the one the in-process engines build.
"""

from __future__ import annotations

import math
import threading
from bisect import bisect_right

from agents.runtime.common import AgentContext, Clock, Inbox, follow_start, run_loop
from swarm.wire import codec
from swarm.wire.keys import BY_KIND
from swarm.world import survivor as sm

CROSS_NUDGE_S = 1e-3


def main(ctx: AgentContext, stop: threading.Event) -> int:
    k = ctx.keys
    next(v for v in ctx.scenario.survivors if v.id == ctx.ident)  # an unknown id fails here
    clock = Clock(ctx.epoch, ctx.time_scale)
    with ctx.open() as node:
        follow_start(node, k, clock, Inbox.for_mission(ctx, clock))
        # Publishers of the regions it will walk through, declared before our token: the
        # watchers know them before the mission starts, and no first sample waits for one.
        planned = sm.tracks(ctx.scenario)[ctx.ident]
        for t_at in [0.0, *(t + CROSS_NUDGE_S for t in sm.region_crossings(planned, k.region_m))]:
            region = k.region_of(*planned.at(t_at))
            node.declare(k.truth(ctx.ident, region), cache=BY_KIND["truth"].cache)
        node.liveliness_token(k.alive("survivor", ctx.ident))
        if not clock.wait_ready(stop, ctx.parent):
            return 0 if stop.is_set() else 1
        # Turns up to the mission's end: the Start's (`swarm launch --timeout` may
        # lengthen it) or the scenario's. A later horizon keeps the path before it.
        horizon = max(ctx.scenario.timeout, clock.t_end if math.isfinite(clock.t_end) else 0.0)
        if horizon > ctx.scenario.timeout:
            planned = sm.tracks(ctx.scenario, horizon)[ctx.ident]
        path = planned
        # A new region is news too: its watchers hear of us once we are in it.
        crossings = sm.region_crossings(path, k.region_m)
        cache = BY_KIND["truth"].cache
        last: dict[str, float | str] = {"t": -math.inf, "region": ""}

        def tick(t: float) -> float:
            state = sm.state_at(ctx.ident, path, t)
            region = k.region_of(*state.position)
            t_last = float(last["t"])
            if region != last["region"] or sm.changed_between(path, t_last, t) or t_last < 0:
                node.publish(k.truth(ctx.ident, region), codec.encode(state), cache=cache)
                last["region"] = region
            last["t"] = t
            # Just past the crossing, so that the state is inside the region it names.
            ahead = bisect_right(crossings, t)
            cross = crossings[ahead] + CROSS_NUDGE_S if ahead < len(crossings) else math.inf
            return min(path.next_break(t), cross)

        # Where it starts is known before the epoch: say it now, so that every UAV tracks
        # it from t = 0 however busy the machine is when 200 processes wake at the epoch.
        if clock.wall_until(0.0) > 0:
            tick(0.0)
        run_loop(stop, clock, ctx.rate, ctx.parent, tick)
    return 0
