"""Who is alive: liveliness tokens plus heartbeats, judged on wall time passed in.

A peer is alive while its token exists and its last heartbeat is younger than
the timeout. Until a peer has been heard at all it gets a grace period from
our own start, so the mission does not begin by partitioning among one UAV.
With `timeout=None` tokens alone decide (the routers hold the tokens and
expire a frozen or cut client after its lease, so no heartbeat is needed to
notice a death). A token must stay gone for `token_grace` before it counts,
time enough to hear whether a router's token went with it: when a router
dies, its clients' tokens vanish too and come back through the other router
milliseconds later, so a token lost together with a router's gets
`failover_grace` instead. While our own link to the routers is down we judge
nobody; once it is back, tokens get the grace again from then.
Pure: the caller supplies every wall time.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field


@dataclass
class Membership:
    """The alive set of one UAV's view of the team (itself always included)."""

    me: str
    roster: frozenset[str]
    timeout: float | None
    started: float
    grace: float = 3.0
    tokens: dict[str, bool] = field(default_factory=dict)
    token_gone: dict[str, float] = field(default_factory=dict)
    last_beat: dict[str, float] = field(default_factory=dict)
    current: frozenset[str] = field(default_factory=frozenset)
    tokens_ignored_until: float = -1e300
    trusted: frozenset[str] = field(default_factory=frozenset)
    token_grace: float = 0.0
    failover_grace: float = 0.0
    link_up: bool = True
    link_up_at: float = -1e300
    routers_gone: list[float] = field(default_factory=list)
    # Judged by tokens alone, the alive set changes only with a token, a router or our
    # link, or while a vanished token's grace runs: `update` skips the roster otherwise
    # (100 UAVs ticking at 10 Hz would each walk it 1,000 times a second).
    _dirty: bool = True
    _pending: bool = True
    # Token changes heard on zenoh's threads, taken in at the next judgement.
    queued: list[tuple[str, bool, float]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._everyone = self.roster | {self.me}
        if not self.current:
            self.current = self._everyone

    def token(self, peer: str, alive: bool, wall: float | None = None) -> None:
        """A liveliness token of `peer` appeared (True) or vanished (False) at `wall`."""
        if peer in self.roster:
            self._dirty = True
            back = alive and self.tokens.get(peer) is False
            self.tokens[peer] = alive
            if not alive:
                self.token_gone[peer] = float("inf") if wall is None else wall
            elif back and wall is not None:
                # A token back (a respawn) is as fresh as a heartbeat: the last one heard
                # may be its former life's, older than the timeout.
                self.heartbeat(peer, wall)

    def queue(self, peer: str, alive: bool, wall: float) -> None:
        """A token change to take in at the next `take_queued` (or `judge`)."""
        self.queued.append((peer, alive, wall))

    def take_queued(self) -> None:
        """Take in every queued token change, in order."""
        for peer, alive, wall in self.queued:
            self.token(peer, alive, wall)
        self.queued.clear()

    def begin(self, holders: Iterable[str], wall: float) -> frozenset[str]:
        """At joining: every queued token change, then who holds a token now (the others
        hold none); the members from then on."""
        self.take_queued()  # a query can time out: what the watch reported counts too
        for peer in holders:
            self.token(peer, True)
        for peer in self.roster - {self.me}:
            self.tokens.setdefault(peer, False)
        self.current = self.alive(wall)
        return self.current

    def judge(
        self, wall: float, last: float, beats: Iterable[tuple[str, float]]
    ) -> tuple[frozenset[str] | None, list[str], list[str]]:
        """`update` at `wall` with the heartbeats `(uav, received)` and queued tokens since
        our last judgement at `last` (a gap over the timeout: we slept, see `woke`)."""
        if self.timeout is not None and wall - last > self.timeout:
            self.woke(wall)
        for peer, received in beats:
            self.heartbeat(peer, received)
        self.take_queued()
        return self.update(wall)

    def router_gone(self, wall: float) -> None:
        """A router's token vanished at `wall`: its clients are moving to another router."""
        self.routers_gone = [w for w in self.routers_gone if wall - w < 60.0] + [wall]
        self._dirty = True

    def link(self, up: bool, wall: float) -> None:
        """Our own link to the routers went down (False) or came back (True) at `wall`."""
        if up and not self.link_up:
            self.link_up_at = wall
        if up != self.link_up:
            self._dirty = True
        self.link_up = up

    def heartbeat(self, peer: str, wall: float) -> None:
        if peer in self.roster:
            prev = self.last_beat.get(peer, -1e300)
            self.last_beat[peer] = max(prev, wall)

    def is_alive(self, peer: str, wall: float) -> bool:
        if peer == self.me:
            return True
        if not self.link_up:
            return peer in self.current
        if self.timeout is None:
            return self.tokens.get(peer, False) or self._flapping(peer, wall)
        beat = self.last_beat.get(peer)
        # A vanished token means lost (after the grace), unless the peer has been heard
        # since: a token can go missing on one broken link while its heartbeats get through.
        gone = (
            self.tokens.get(peer) is False
            and not self._flapping(peer, wall)
            and (beat is None or beat <= self.token_gone.get(peer, self.started))
        )
        if gone and not (peer in self.trusted and wall < self.tokens_ignored_until):
            return False
        if beat is None:
            return wall - self.started < self.grace
        return wall - beat <= self.timeout

    def _flapping(self, peer: str, wall: float) -> bool:
        """A token of a peer we had that vanished less than the grace ago (or since our
        link came back): it may only be moving to another router."""
        if peer not in self.current:
            return False
        gone = self.token_gone.get(peer, -1e300)
        with_router = any(abs(w - gone) <= self.token_grace for w in self.routers_gone)
        grace = max(self.failover_grace, self.token_grace) if with_router else self.token_grace
        return wall - max(gone, self.link_up_at) < grace

    def woke(self, wall: float) -> None:
        """We were frozen or starved: our own links timed out, not the peers. Judge them by
        heartbeats alone for a while, starting afresh."""
        if self.timeout is None:
            return
        self.trusted = self.current
        for peer in self.last_beat:
            if peer in self.trusted:
                self.last_beat[peer] = wall
        self.tokens_ignored_until = wall + 2 * self.timeout

    @property
    def settled(self) -> bool:
        """Judged by tokens alone, with nothing that could change the alive set."""
        return self.timeout is None and not self._dirty and not self._pending

    def alive(self, wall: float) -> frozenset[str]:
        return frozenset(p for p in self._everyone if self.is_alive(p, wall))

    def update(self, wall: float) -> tuple[frozenset[str] | None, list[str], list[str]]:
        """(new alive set or None if unchanged, peers lost, peers back) as of `wall`."""
        if self.timeout is None and not self._dirty and not self._pending:
            return None, [], []
        now = self.alive(wall)
        self._dirty = False
        # Still counted while its token's grace runs: judge again at every update.
        self._pending = any(self.tokens.get(p) is False for p in now if p != self.me)
        if now == self.current:
            return None, [], []
        lost = sorted(self.current - now)
        back = sorted(now - self.current)
        self.current = now
        return now, lost, back
