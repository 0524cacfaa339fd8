"""`swarm agent survivor`: one survivor as a process; publishes its truth on change only.

Its track is a pure function of its last state (straight, stopping at the edge), so
it wakes only when that changes: at t = 0, when it turns and when it reaches the
boundary. The truth topic is durable: a late joiner or a healed link gets the last
state from the publisher's cache, not from a periodic repeat. Its path is
`swarm.survivor.tracks`' for the scenario, the one the in-process engines build.
"""

from __future__ import annotations

import math
import threading

from agents.common import AgentContext, Clock, Inbox, follow_start, run_loop
from swarm import codec
from swarm import survivor as sm


def main(ctx: AgentContext, stop: threading.Event) -> int:
    k = ctx.keys
    next(v for v in ctx.scenario.survivors if v.id == ctx.ident)  # an unknown id fails here
    clock = Clock(ctx.epoch, ctx.time_scale)
    with ctx.open() as node:
        follow_start(node, k, clock, Inbox.for_mission(ctx, clock))
        node.liveliness_token(k.alive("survivor", ctx.ident))
        if not clock.wait_ready(stop):
            return 0 if stop.is_set() else 1
        # Turns up to the mission's end: the Start's (`swarm launch --timeout` may
        # lengthen it) or the scenario's. A later horizon keeps the path before it.
        horizon = max(ctx.scenario.timeout, clock.t_end if math.isfinite(clock.t_end) else 0.0)
        path = sm.tracks(ctx.scenario, horizon)[ctx.ident]
        key = k.truth(ctx.ident)
        cache = k.cache_of(key)
        last = [-math.inf]

        def tick(t: float) -> float:
            if last[0] == -math.inf or sm.changed_between(path, last[0], t):
                node.publish(key, codec.encode(sm.state_at(ctx.ident, path, t)), cache=cache)
            last[0] = t
            return path.next_break(t)

        run_loop(stop, clock, ctx.rate, ctx.parent, tick)
    return 0
