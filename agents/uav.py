"""`swarm agent uav`: one UAV as a process, a thin shell around `swarm.peer.UavPeer`.

It decodes what the bus brings, feeds the peer, and publishes what the peer
returns; membership, coverage gossip and rejoin are the peer's decisions.
"""

from __future__ import annotations

import signal
import threading
import time

from agents.common import (
    MAX_RATE,
    AgentContext,
    Clock,
    ErrorReporter,
    Inbox,
    ask_team,
    declare_publishers,
    follow_start,
    publish,
    run_loop,
    subscribe,
)
from agents.interest import UavInterest, decode_box
from schemas.messages import Alert, Coverage, Detection, Leave
from swarm import codec
from swarm.peer import PeerTiming, UavPeer

# How soon a late joiner that has no answer from its peers yet asks them again, wall s.
JOIN_RETRY_S = 0.1


def main(ctx: AgentContext, stop: threading.Event) -> int:
    """Fly one UAV until stopped."""
    born = time.time()
    k, sc = ctx.keys, ctx.scenario
    clock = Clock(ctx.epoch, ctx.time_scale)
    inbox = Inbox.for_mission(ctx, clock)
    inbox.wake_on = (Alert, Detection, Leave)  # decide at once rather than at the next tick
    lock = threading.Lock()
    with ctx.open() as node:
        follow_start(node, k, clock, inbox)
        # No heartbeats: behind routers, tokens tell deaths (see PeerTiming.for_scenario), and
        # 100 UAVs hearing each other's beats would cost 10,000 deliveries a second.
        # Truth, alerts and coverage follow what the UAV watches (agents/interest.py); pmap
        # applies every alert and the peers' flights to its clouds: no two search one mass.
        kinds = ("detection", "leave", *(("alert", "plan") if sc.strategy == "pmap" else ()))
        subscribe(node, k, kinds, inbox.push)
        # Watch the team from the start: when the Start comes we know it already (a
        # query at the Start, with 100 UAVs on 2 cores, can come back short).
        peer: UavPeer | None = None
        early: list[tuple[str, bool, float]] = []

        def on_token(key: str, up: bool) -> None:
            change = (key.rsplit("/", 1)[-1], up, time.time())
            with lock:
                if peer is None:
                    early.append(change)
                else:
                    peer.token(*change)
            inbox.wake.set()

        node.watch_liveliness(k.alive_all("uav"), on_token)  # current tokens come too
        # What it watches of the team's first partition, subscribed before the token: the
        # Start waits for every token, so every router knows these subscribers by then and
        # no first truth or alert is filtered out at its source.
        interest = UavInterest(node, k, UavPeer.provisional(sc, ctx.ident), lock, inbox.push)
        interest.update()
        declare_publishers(node, k, "uav", ctx.ident)
        node.liveliness_token(k.alive("uav", ctx.ident))
        errors = ErrorReporter(node, k, ctx.ident, inbox)
        if not clock.wait_ready(stop, ctx.parent) or clock.epoch is None:
            return 0 if stop.is_set() else 1
        # Outputs due within one tick gap of each other go out in one tick; else the loop's
        # gap would hold the later one off by the gap, again and again.
        coalesce = 1.0 / (ctx.rate or MAX_RATE)
        timing = PeerTiming.for_scenario(sc)
        with lock:
            # Born before the epoch: one of the team, not a late joiner (however slow the
            # machine is to get us going).
            peer = UavPeer.for_scenario(sc, ctx.ident, timing, clock.epoch, born)
            for change in early:
                peer.token(*change)
            interest.peer = peer

        def serve_state(key: str, payload: bytes | None) -> bytes | None:
            box = decode_box(payload)
            with lock:
                state = peer.mission_state(box)
            return None if state is None else codec.encode(state)

        def on_router(key: str, up: bool) -> None:
            if not up:
                with lock:
                    peer.router_gone(time.time())

        node.watch_liveliness(k.alive_all("router"), on_router)
        node.queryable(k.state(ctx.ident), serve_state)
        # An empty Coverage on the first tick (from the epoch on, when every receiver has
        # the clock): every receiver then knows our coverage publisher and its sequence
        # before any split. A publisher first heard of after a split heals has its history
        # fetched while its live samples arrive, and a live one that wins the race hides the
        # older ones (seen: a side's split-time coverage never recorded).
        hello = [True]
        # A SIGCONT ends a stop (a freeze): the UAV hovered, however short it was. Only a
        # flag is set in the handler; the next tick tells the peer.
        continued = [False]

        def on_cont(signum: int, frame: object) -> None:
            continued[0] = True

        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGCONT, on_cont)

        def join(t: float) -> bool:
            """Ask the team and join (publishing the first plan); False: ask again later."""
            # Not under the lock: our own queryable answers this query too. Before the epoch
            # nobody knows anything yet: only who is up.
            holders, known = ask_team(node, k, ctx.ident, inbox, states=t > 0.0)
            wall = time.time()
            t = max(t, clock.at(wall))  # the query takes a while
            with lock:
                out = peer.join(wall, t, holders, known)
            if out is not None:
                publish(node, k, out)
                interest.update()
            return out is not None

        # Born before the epoch: join now, so that the plan is out and flown from t = 0
        # (a query in the first tick would hold the start off by its round trip).
        if clock.wall_until(0.0) > 0:
            join(0.0)

        def tick(t: float) -> float:
            """Step the peer; the next sim time it has something to do."""
            if not peer.joined and not join(t):
                # A late joiner waits for a peer's state: ask again.
                return t + JOIN_RETRY_S * clock.time_scale
            if hello:
                hello.clear()
                publish(node, k, [Coverage(uav=ctx.ident, t=t, runs=[])])
            for _, msg, received in inbox.drain_stamped():
                peer.receive(msg, received)
            wall = time.time()
            # Sim time after the drain: nothing heard was stamped later than what we say.
            t = max(t, clock.at(wall))
            with lock:
                if continued[0]:
                    continued[0] = False
                    peer.continued()
                quiet = peer.quiet(wall, t)
            # A pose-only tick judges nobody: no link state is wanted. Zenoh is asked
            # outside the lock, which its callbacks take.
            linked = None if quiet else bool(node.routers())
            with lock:
                if linked is None and not peer.quiet(wall, t):  # a token came meanwhile
                    linked = bool(node.routers())
                if linked is not None:
                    peer.link(linked, wall)
                out = peer.tick(wall, t)
                due_wall, due = peer.next_due_wall(coalesce), peer.next_wakeup()
            publish(node, k, out)
            interest.update()
            errors.tick(t)
            return min(due, t + (due_wall - wall) * clock.time_scale)

        run_loop(stop, clock, ctx.rate, ctx.parent, tick, inbox.wake)
        with lock:
            last = peer.flush()
        publish(node, k, last)
    return 0
