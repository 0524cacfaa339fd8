"""`swarm agent router`: a Zenoh router that carries a mission's traffic.

Every other agent is a Zenoh client of the mission's routers, so this is what
relays their messages and holds their liveliness tokens; it expires a frozen
or cut client after that client's lease. With `--tls` it also enforces the
mission's access control on each client's first hop (see agents/network/secure.py).
It holds a token of its own, so the launcher and the recorder see it come and go.
"""

from __future__ import annotations

import threading

from agents.runtime.common import AgentContext, Clock, Inbox, follow_start, linger, orphan_done


def main(ctx: AgentContext, stop: threading.Event) -> int:
    """Route until stopped, or until the mission is over once the launcher is gone."""
    clock = Clock(ctx.epoch, ctx.time_scale)
    with ctx.open() as node:
        follow_start(node, ctx.keys, clock, Inbox.for_mission(ctx, clock))
        node.liveliness_token(ctx.keys.alive("router", ctx.ident))
        while not stop.wait(0.5):
            if orphan_done(ctx.parent, clock, linger(ctx)):
                break
    return 0
