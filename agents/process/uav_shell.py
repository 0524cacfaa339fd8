"""The UAV process's moving parts around `swarm.team.peer.UavPeer`: its callbacks, its join
and its tick.

Zenoh's callbacks (tokens, routers, state queries) and the main loop share the peer
under one lock; zenoh is asked and published to outside it, since its callbacks take it.
`agents/process/uav.py` wires this to a session; this holds what happens on each event.
"""

from __future__ import annotations

import signal
import threading
import time

from agents.runtime.common import (
    MAX_RATE,
    AgentContext,
    Clock,
    ErrorReporter,
    Inbox,
    ask_team,
    declare_publishers,
    publish,
)
from agents.runtime.interest import UavInterest, decode_box
from agents.runtime.node import Node
from schemas.messages import Coverage
from swarm.team.peer import PeerTiming, UavPeer, provisional
from swarm.uav import Starts
from swarm.wire import codec

# How soon a late joiner that has no answer from its peers yet asks them again, wall s.
JOIN_RETRY_S = 0.1


class UavShell:
    """One UAV between its session and its peer: created before the Start, so that the
    team's tokens and the first partition's subscriptions are in place by then."""

    def __init__(self, ctx: AgentContext, node: Node, clock: Clock, inbox: Inbox) -> None:
        self.ctx, self.node, self.clock, self.inbox = ctx, node, clock, inbox
        self.keys = k = ctx.keys
        self.lock = threading.Lock()
        self.peer: UavPeer | None = None
        self.early: list[tuple[str, bool, float]] = []
        # Watch the team from the start: when the Start comes we know it already (a
        # query at the Start, with 100 UAVs on 2 cores, can come back short).
        node.watch_liveliness(k.alive_all("uav"), self._on_token)  # current tokens come too
        # What it watches of the team's first partition, subscribed before the token: the
        # Start waits for every token, so every router knows these subscribers by then and
        # no first truth or alert is filtered out at its source.
        # The start made here is the one the join at the epoch copies: 100 UAVs making
        # theirs at once there (10 to 40 ms each) starved the machine at t = 0.
        self.starts = Starts(limit=1)
        stand_in = provisional(ctx.scenario, ctx.ident, self.starts)
        self.interest = UavInterest(node, k, stand_in, self.lock, inbox.push)
        self.interest.update()
        declare_publishers(node, k, "uav", ctx.ident)
        node.liveliness_token(k.alive("uav", ctx.ident))
        self.errors = ErrorReporter(node, k, ctx.ident, inbox)
        # Outputs due within one tick gap of each other go out in one tick; else the loop's
        # gap would hold the later one off by the gap, again and again.
        self.coalesce = 1.0 / (ctx.rate or MAX_RATE)
        # An empty Coverage on the first tick (from the epoch on, when every receiver has
        # the clock): every receiver then knows our coverage publisher and its sequence
        # before any split. A publisher first heard of after a split heals has its history
        # fetched while its live samples arrive, and a live one that wins the race hides the
        # older ones (seen: a side's split-time coverage never recorded).
        self.hello = True
        # A SIGCONT ends a stop (a freeze): the UAV hovered, however short it was. The
        # handler only notes when it ran; the next tick tells the peer.
        self.continued: float | None = None

    def begin(self, epoch: float, born: float) -> None:
        """The Start came: make the peer, answer state queries, and join if still early."""
        ctx, k, node = self.ctx, self.keys, self.node
        with self.lock:
            # Born before the epoch: one of the team, not a late joiner (however slow the
            # machine is to get us going).
            timing = PeerTiming.for_scenario(ctx.scenario)
            self.peer = peer = UavPeer.for_scenario(
                ctx.scenario, ctx.ident, timing, epoch, born, starts=self.starts
            )
            for change in self.early:
                peer.token(*change)
            self.interest.peer = peer
        node.watch_liveliness(k.alive_all("router"), self._on_router)
        node.queryable(k.state(ctx.ident), self._serve_state)
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGCONT, self._on_cont)
        # Born before the epoch: join now, so that the plan is out and flown from t = 0
        # (a query in the first tick would hold the start off by its round trip).
        if self.clock.wall_until(0.0) > 0:
            self._join(0.0)

    def _on_token(self, key: str, up: bool) -> None:
        change = (key.rsplit("/", 1)[-1], up, time.time())
        with self.lock:
            if self.peer is None:
                self.early.append(change)
            else:
                self.peer.token(*change)
        self.inbox.wake.set()

    def _on_router(self, key: str, up: bool) -> None:
        if not up and self.peer is not None:
            with self.lock:
                self.peer.router_gone(time.time())

    def _serve_state(self, key: str, payload: bytes | None) -> bytes | None:
        box = decode_box(payload)
        assert self.peer is not None
        with self.lock:
            state = self.peer.mission_state(box)
        return None if state is None else codec.encode(state)

    def _on_cont(self, signum: int, frame: object) -> None:
        self.continued = time.time()

    def _join(self, t: float) -> bool:
        """Ask the team and join (publishing the first plan); False: ask again later."""
        assert self.peer is not None
        # Not under the lock: our own queryable answers this query too. Before the epoch
        # nobody knows anything yet: only who is up.
        k, node = self.keys, self.node
        holders, known = ask_team(node, k, self.ctx.ident, self.inbox, states=t > 0.0)
        wall = time.time()
        t = max(t, self.clock.at(wall))  # the query takes a while
        with self.lock:
            out = self.peer.join(wall, t, holders, known)
        if out is not None:
            publish(node, k, out)
            self.interest.update()
        return out is not None

    def tick(self, t: float) -> float:
        """Step the peer; the next sim time it has something to do."""
        peer, node, k, clock = self.peer, self.node, self.keys, self.clock
        assert peer is not None
        if not peer.joined and not self._join(t):
            # A late joiner waits for a peer's state: ask again.
            return t + JOIN_RETRY_S * clock.time_scale
        if self.hello:
            self.hello = False
            publish(node, k, [Coverage(uav=self.ctx.ident, t=t, runs=[])])
        for _, msg, received in self.inbox.drain_stamped():
            peer.receive(msg, received)
        wall = time.time()
        # Sim time after the drain: nothing heard was stamped later than what we say.
        t = max(t, clock.at(wall))
        with self.lock:
            if self.continued is not None:
                peer.continued(self.continued)
                self.continued = None
            # Most ticks only say where we are: nothing to judge, no link state wanted.
            out = peer.tick_if_quiet(wall, t)
            if out is not None:
                due_wall, due = peer.next_due_wall(self.coalesce), peer.next_wakeup()
        if out is None:
            # Zenoh is asked outside the lock, which its callbacks take.
            linked = bool(node.routers())
            with self.lock:
                peer.link(linked, wall)
                out = peer.tick(wall, t)
                due_wall, due = peer.next_due_wall(self.coalesce), peer.next_wakeup()
        publish(node, k, out)
        self.interest.update()
        self.errors.tick(t)
        return min(due, t + (due_wall - wall) * clock.time_scale)

    def finish(self) -> None:
        """Say the coverage not yet sent."""
        assert self.peer is not None
        with self.lock:
            last = self.peer.flush()
        publish(self.node, self.keys, last)
