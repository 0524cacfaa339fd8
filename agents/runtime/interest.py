"""The shell side of interest management: subscriptions that follow what an agent watches.

The pure core says what it must hear (`swarm.team.interest.Hearing`: `watched`,
`coverage_from`, `ask_due`); this declares and undeclares the matching Zenoh
subscribers, so that the routers filter the traffic before any Python runs, and asks
the team for its coverage of our cells when they grow (that of UAVs we do not follow).
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any

import msgspec

from agents.runtime.node import Node
from swarm.wire.keys import Box, Keys

if TYPE_CHECKING:  # an observer imports this module too, and needs none of the UAV's
    from swarm.team.peer import UavPeer
    from swarm.uav import CellBox

# How long the peers have to answer a team-state query, wall s; the answers come in
# through the inbox, so nothing waits for them.
ASK_TIMEOUT_S = 2.0


class Watch:
    """Durable subscriptions to a set of key expressions that changes: the new ones are
    declared first, then the old ones undeclared."""

    def __init__(self, node: Node, handler: Callable[[str, bytes], None]) -> None:
        self.node, self.handler = node, handler
        self.subs: dict[str, Any] = {}

    def follow(self, exprs: Iterable[str]) -> bool:
        """Subscribe to exactly `exprs`; True if that changed anything."""
        want = list(dict.fromkeys(exprs))
        if set(want) == set(self.subs):
            return False
        for expr in want:
            if expr not in self.subs:
                self.subs[expr] = self.node.subscribe(expr, self.handler, durable=True)
        for expr in [e for e in self.subs if e not in want]:
            self.node.unsubscribe(self.subs.pop(expr))
        return True


def watch_regions(node: Node, keys: Keys, box: Box, handler: Callable[[str, bytes], None]) -> None:
    """Hear every survivor's truth from the regions a fixed box touches (an observer)."""
    Watch(node, handler).follow(keys.truth_in(r) for r in keys.regions(box))


class UavInterest:
    """What a UAV process subscribes to beyond its fixed topics: the truth and the alerts
    of the regions its cells and plan reach, and the coverage of its neighbours."""

    def __init__(
        self,
        node: Node,
        keys: Keys,
        peer: UavPeer,
        lock: threading.Lock,
        handler: Callable[[str, bytes], None],
    ) -> None:
        self.node, self.keys, self.peer, self.lock, self.handler = node, keys, peer, lock, handler
        self.truth, self.coverage = Watch(node, handler), Watch(node, handler)
        self._box: Box | None = None
        self._peers: frozenset[str] | None | bool = False  # False: not yet followed
        self._seen_peer: UavPeer | None = None
        self._seen_steps = -1

    def update(self) -> None:
        """Follow what the peer watches now; ask the team after it changed."""
        k = self.keys
        # Nothing it watches changes but with a full step (a pose-only tick is most ticks).
        if self.peer is self._seen_peer and self.peer.steps == self._seen_steps:
            return
        self._seen_peer, self._seen_steps = self.peer, self.peer.steps
        with self.lock:
            hearing = self.peer.hearing
            box, peers, ask = hearing.watched(), hearing.coverage_from(), hearing.ask_due()
        if box is not None and box is not self._box:
            self._box = box
            regions = k.regions(box)
            # Alerts by their LKP's region: pmap's clouds take every alert (see
            # agents/process/uav.py).
            kinds = ("truth",) if peers is None else ("truth", "alert")
            self.truth.follow(k.in_region(kind, r) for kind in kinds for r in regions)
            with self.lock:
                self.peer.hearing.hears_only(k.regions_box(box))
        if box is not None and peers is not self._peers:
            self._peers = peers
            self.coverage.follow(
                [k.pattern("coverage")] if peers is None else [k.coverage(p) for p in sorted(peers)]
            )
        if ask and peers is not None:
            with self.lock:
                box = self.peer.hearing.ask_box()
            if box is not None:
                query = encode_box(box)
                self.node.get_async(k.pattern("state"), self.handler, ASK_TIMEOUT_S, query)


def encode_box(box: CellBox) -> bytes:
    """A team-state query's payload: the cells whose coverage it asks for."""
    return msgspec.json.encode(box)


def decode_box(payload: bytes | None) -> CellBox | None:
    """The cells a team-state query asks about; None: everything (a (re)starting UAV's
    query has no payload, and one we cannot read gets the whole state too)."""
    if not payload:
        return None
    try:
        return msgspec.json.decode(payload, type=tuple[int, int, int, int])
    except msgspec.ValidationError:
        return None
