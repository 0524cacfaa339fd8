"""`swarm agent survivor`: one survivor as a process; publishes its truth on change and at 1 Hz.

It wakes only to publish: when its velocity changes (it turns or reaches the boundary)
and once per sim second or wall second, whichever comes first. Its path is
`swarm.survivor.tracks`' for the scenario, the one the in-process engines build.
"""

from __future__ import annotations

import math
import threading

from agents.common import AgentContext, Clock, Inbox, follow_start, run_loop
from swarm import codec
from swarm import survivor as sm

TRUTH_PERIOD = 1.0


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
        # 1 Hz wall, but at least once per sim second, so a lost message costs little.
        period = min(1.0, TRUTH_PERIOD * clock.time_scale)
        last = {"t": -1e9, "t_pub": -1e9}

        def tick(t: float) -> float:
            if t - last["t_pub"] >= period or sm.changed_between(path, last["t"], t):
                last["t_pub"] = t
                node.publish(k.truth(ctx.ident), codec.encode(sm.state_at(ctx.ident, path, t)))
            last["t"] = t
            return min(last["t_pub"] + period, path.next_break(t))

        run_loop(stop, clock, ctx.rate, ctx.parent, tick)
    return 0
