"""`swarm agent uav`: one UAV as a process, a thin shell around `swarm.team.peer.UavPeer`.

It decodes what the bus brings, feeds the peer, and publishes what the peer
returns; membership, coverage gossip and rejoin are the peer's decisions. What
happens on each tick and callback is `agents/process/uav_shell.py`'s.
"""

from __future__ import annotations

import threading
import time

from agents.process.uav_shell import UavShell
from agents.runtime.common import AgentContext, Clock, Inbox, follow_start, run_loop, subscribe
from schemas.messages import Alert, Detection, Leave
from swarm.uav import search_of


def main(ctx: AgentContext, stop: threading.Event) -> int:
    """Fly one UAV until stopped."""
    born = time.time()
    k, sc = ctx.keys, ctx.scenario
    clock = Clock(ctx.epoch, ctx.time_scale)
    inbox = Inbox.for_mission(ctx, clock)
    inbox.wake_on = (Alert, Detection, Leave)  # decide at once rather than at the next tick
    with ctx.open() as node:
        follow_start(node, k, clock, inbox)
        # No heartbeats: behind routers, tokens tell deaths (see PeerTiming.for_scenario), and
        # 100 UAVs hearing each other's beats would cost 10,000 deliveries a second.
        # Truth, alerts and coverage follow what the UAV watches (agents/runtime/interest.py); pmap
        # applies every alert and the peers' flights to its clouds: no two search one mass.
        team = search_of(sc.strategy).hears_team
        kinds = ("detection", "leave", *(("alert", "plan") if team else ()))
        subscribe(node, k, kinds, inbox.push)
        shell = UavShell(ctx, node, clock, inbox)
        if not clock.wait_ready(stop, ctx.parent) or clock.epoch is None:
            return 0 if stop.is_set() else 1
        shell.begin(clock.epoch, born)
        run_loop(stop, clock, ctx.rate, ctx.parent, shell.tick, inbox.wake)
        shell.finish()
    return 0
