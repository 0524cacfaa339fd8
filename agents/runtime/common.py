"""What every agent process shares: its flags, the mission clock, and a decoding inbox.

An agent learns the epoch either from `--epoch` or from the launcher's Start
message on `sar/<mission>/control/start`, then runs its pure state machine on
sim time t = (wall - epoch) * time_scale.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from agents.runtime.node import ChannelClosed, ChannelSubscription, Mode, Node, make_config
from agents.runtime.scenario_file import read_scenario
from schemas.messages import (
    Dropped,
    Event,
    Liveliness,
    MembershipChange,
    Message,
    MissionState,
    Start,
)
from schemas.scenario import Scenario
from swarm.evidence.notices import change_text
from swarm.mission.scenario import timing
from swarm.wire import codec
from swarm.wire.keys import BY_KIND, TOPICS, Keys, Role
from swarm.wire.validate import Limits, Rejected, Validator

# A Start whose epoch is this far from our wall clock is junk or a replay from another day.
START_SKEW_S = 3600.0
REPORT_PERIOD = 1.0
LINGER_S = 3.0
# The longest an agent sleeps between ticks: how soon it notices that its parent is gone.
MAX_SLEEP_S = 1.0
# How often an agent waiting for the Start looks at its stop flag and its launcher, wall
# s: 233 agents polling at 20 Hz through a 100-UAV set-up took a third of a core.
READY_POLL_S = 0.25
# Ticks per wall second that due times alone may ask for (--rate's default).
MAX_RATE = 50.0


def add_common_args(ap: argparse.ArgumentParser) -> None:
    """Flags every agent takes (and `swarm launch` passes on)."""
    ap.add_argument("--scenario", required=True, help="scenario TOML file")
    ap.add_argument("--id", help="this agent's id in the scenario (recorder: default recorder)")
    ap.add_argument("--mission", help="mission id (default: the scenario's)")
    ap.add_argument("--epoch", type=float, help="UNIX time of sim t = 0 (default: from launcher)")
    ap.add_argument("--time-scale", type=float, help="sim seconds per wall second")
    ap.add_argument("--listen", action="append", default=[], help="Zenoh locator to listen on")
    ap.add_argument("--connect", action="append", default=[], help="Zenoh locator to dial")
    ap.add_argument("--lease", type=float, default=None, help="link lease, s (default: scenario)")
    ap.add_argument("--parent", type=int, default=0, help="exit when this process is gone")
    ap.add_argument("--zid", default=None, help="Zenoh id, hex (default: random)")
    ap.add_argument(
        "--tls",
        type=Path,
        default=None,
        metavar="DIR",
        help="mutual TLS with ca.pem, ID.pem and ID.key from DIR (what launch --secure makes)",
    )
    ap.add_argument(
        "--rate",
        type=float,
        default=None,
        help=f"at most this many scheduled ticks per wall second (default {MAX_RATE:g}); "
        "a message that wakes the agent is handled at once",
    )


@dataclass
class AgentContext:
    """Parsed flags plus the scenario and key space of the mission."""

    scenario: Scenario
    keys: Keys
    ident: str
    # router, uav, survivor, observer, recorder or noise
    kind: str
    listen: list[str]
    connect: list[str]
    lease: float
    parent: int
    rate: float | None  # --rate; None: MAX_RATE
    epoch: float | None
    # The time scale until a Start says otherwise: after that only the Clock holds it.
    time_scale: float
    tls: Path | None = None
    zid: str | None = None

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> AgentContext:
        sc = read_scenario(Path(args.scenario))
        mission = args.mission or sc.mission or "mission"
        return cls(
            scenario=sc,
            keys=Keys.for_area(mission, sc.environment.width, sc.environment.height),
            ident=args.id,
            kind=args.kind,
            listen=list(args.listen),
            connect=list(args.connect),
            lease=args.lease if args.lease is not None else timing(sc).link_lease_s,
            parent=args.parent,
            rate=args.rate,
            epoch=args.epoch,
            time_scale=args.time_scale or sc.time_scale,
            tls=args.tls,
            zid=args.zid,
        )

    def open(self) -> Node:
        """A router session for a router, a client of the routers for everyone else."""
        mode: Mode = "router" if self.kind == "router" else "client"
        tls: dict[str, Any] | None = None
        acl: dict[str, Any] | None = None
        if self.tls is not None:
            from agents.network import secure  # only --secure runs need cryptography loaded

            tls = secure.tls_settings(secure.TlsFiles.in_dir(self.tls, self.ident))
            # The routers are every client's first hop: access control lives there.
            if mode == "router":
                acl = secure.acl(self.scenario, self.keys)
        config = make_config(
            self.listen,
            self.connect,
            lease_s=self.lease,
            mode=mode,
            tls=tls,
            access_control=acl,
            zid=self.zid,
        )
        return Node(config)


# Messages an inbox keeps back while its epoch is unknown (more are counted as `early`).
EARLY_KEEP = 10_000


@dataclass
class Inbox:
    """Collects checked messages from zenoh callbacks; bad payloads are counted per reason.

    Every payload goes through the mission's Validator (size, type for the key,
    sender, finite numbers, in-area positions, time window, replays) at the
    receiver's sim time; nothing a sender does can raise out of `push`.
    """

    validator: Validator
    now: Callable[[], float | None] = lambda: None
    items: deque[tuple[str, Message, float]] = field(default_factory=deque)
    errors: Counter[str] = field(default_factory=Counter)
    lock: threading.Lock = field(default_factory=threading.Lock)
    check_lock: threading.Lock = field(default_factory=threading.Lock)
    wake: threading.Event = field(default_factory=threading.Event)
    wake_on: tuple[type, ...] = ()
    # What came before our Start did (a survivor says where it starts before the epoch):
    # checked once the clock is known, not refused.
    early: deque[tuple[str, bytes]] = field(default_factory=deque)
    hold_early: bool = False

    @classmethod
    def for_mission(cls, ctx: AgentContext, clock: Clock | None = None) -> Inbox:
        scale = ctx.time_scale if clock is None else clock.time_scale
        limits = Limits.for_scenario(ctx.scenario, scale)
        now: Callable[[], float | None] = (
            (lambda: None) if clock is None else (lambda: clock.now_or_none())
        )
        return cls(Validator(ctx.scenario, ctx.keys, limits), now, hold_early=clock is not None)

    def retime(self, time_scale: float) -> None:
        """The mission's time scale is known (from Start): size the time windows for it,
        and take in what came before it."""
        v = self.validator
        v.limits = Limits.for_scenario(v.scenario, time_scale)
        with self.lock:
            held = list(self.early)
            self.early.clear()
        for key, payload in held:
            self.push(key, payload)

    def accept(self, key: str, payload: bytes) -> Message | None:
        """The checked message, or None after counting why it was dropped."""
        try:
            with self.check_lock:
                return self.validator.check(key, payload, self.now())
        except Rejected as exc:
            self.count(exc.reason)
        except Exception:  # a validator bug must not take the agent down either
            self.count("internal")
        return None

    def push(self, key: str, payload: bytes) -> None:
        if self.hold_early and self.now() is None:
            with self.lock:
                if self.now() is None:  # again under the lock: `retime` drains under it
                    if len(self.early) < EARLY_KEEP:
                        self.early.append((key, payload))
                    else:
                        self.errors["early"] += 1
                    return
        msg = self.accept(key, payload)
        if msg is not None:
            self.items.append((key, msg, time.time()))
            if isinstance(msg, self.wake_on):
                self.wake.set()

    def drain(self) -> list[tuple[str, Message]]:
        return [(key, msg) for key, msg, _ in self.drain_stamped()]

    def drain_stamped(self) -> list[tuple[str, Message, float]]:
        """Messages with their receive wall time."""
        out: list[tuple[str, Message, float]] = []
        while self.items:
            out.append(self.items.popleft())
        return out

    def count(self, reason: str) -> None:
        with self.lock:
            self.errors[reason] += 1

    def counts(self) -> Counter[str]:
        with self.lock:
            return Counter(self.errors)

    def error_total(self) -> int:
        with self.lock:
            return sum(self.errors.values())


class Clock:
    """Mission time from the wall clock: the one place agents read time."""

    def __init__(self, epoch: float | None, time_scale: float, t_end: float = math.inf) -> None:
        self.epoch = epoch
        self.time_scale = time_scale
        self.t_end = t_end
        self._ready = threading.Event()
        if epoch is not None:
            self._ready.set()

    def on_start(self, msg: Start) -> bool:
        """Take the first plausible Start; False if it was implausible (and ignored)."""
        if abs(msg.epoch - time.time()) > START_SKEW_S:
            return False
        if self.epoch is None:
            self.epoch = msg.epoch
            self.time_scale = msg.time_scale
            self._ready.set()
        if msg.t_end is not None:
            self.t_end = msg.t_end
        return True

    def wait_ready(self, stop: threading.Event, parent: int = 0, timeout: float = 120.0) -> bool:
        """Wait for the epoch. An agent a launcher started waits as long as the launcher
        lives (its set-up deadline grows with the team: 150 UAVs take over 120 s); one
        started by hand, `timeout` wall seconds."""
        deadline = time.monotonic() + timeout
        while not stop.is_set():
            if self._ready.wait(READY_POLL_S):
                return True
            if parent_gone(parent) or (parent <= 0 and time.monotonic() >= deadline):
                return False
        return False

    def now(self) -> float:
        return self.at(time.time())

    def at(self, wall: float) -> float:
        """Sim time at a wall time (s since the Unix epoch)."""
        assert self.epoch is not None
        return (wall - self.epoch) * self.time_scale

    def now_or_none(self) -> float | None:
        """Sim time, or None before the epoch is known (receivers then skip time checks)."""
        return None if self.epoch is None else max(self.now(), 0.0)

    def wall_until(self, t_sim: float) -> float:
        """Wall seconds from now until sim time t_sim."""
        assert self.epoch is not None
        return self.epoch + t_sim / self.time_scale - time.time()


def follow_start(node: Node, keys: Keys, clock: Clock, inbox: Inbox) -> None:
    """Take the epoch from the launcher's Start message unless `--epoch` gave it."""

    def on_start(key: str, payload: bytes) -> None:
        msg = inbox.accept(key, payload)
        if isinstance(msg, Start):
            if clock.on_start(msg):
                inbox.retime(clock.time_scale)
            else:
                inbox.count("stale")

    # Durable: an agent that comes up after the Start (a respawn, one started by hand)
    # gets it from the launcher's cache; the launcher says it only once.
    node.subscribe(keys.start, on_start, durable=True)


class ErrorReporter:
    """Publishes a `Dropped` report with per-reason counts when they change, at most 1/s."""

    def __init__(self, node: Node, keys: Keys, ident: str, inbox: Inbox) -> None:
        self.node, self.keys, self.ident, self.inbox = node, keys, ident, inbox
        self.reported = 0
        self.last = -1e9

    def counts(self) -> Counter[str]:
        counts = self.inbox.counts()
        if self.node.errors:
            counts["callback"] = self.node.errors
        return counts

    def tick(self, t: float) -> None:
        total = self.inbox.error_total() + self.node.errors
        now = time.monotonic()
        if total != self.reported and now - self.last >= REPORT_PERIOD:
            self.reported, self.last = total, now
            ev = Dropped(
                agent=self.ident, t=max(t, 0.0), counts=dict(sorted(self.counts().items()))
            )
            self.node.publish(self.keys.dropped(self.ident), codec.encode(ev))


def parent_gone(parent: int) -> bool:
    return parent > 0 and os.getppid() != parent


def orphan_done(parent: int, clock: Clock, linger_s: float = 0.0) -> bool:
    """Whether an agent whose launcher is gone, or that no launcher started, should stop now.

    Before the mission starts there is nothing to finish: an orphan stops, while an agent
    started by hand (no `--parent`, say on another host) waits for the Start. Once it
    runs, either carries on to the mission's end (the Start's `t_end`), plus `linger_s`
    wall seconds for routers and the recorder, so losing the launcher loses nothing and
    a hand-started agent stops on its own when the mission is over.
    """
    if parent > 0 and not parent_gone(parent):
        return False
    if clock.epoch is None:
        return parent > 0
    return clock.now() >= clock.t_end + linger_s * clock.time_scale


def linger(ctx: AgentContext) -> float:
    """Wall seconds an orphan outlives the mission's end: routers and the recorder hear
    the others' last words."""
    return LINGER_S if ctx.kind in ("router", "recorder") else 0.0


def publish(node: Node, keys: Keys, msgs: Iterable[Message], log: TextIO = sys.stderr) -> None:
    """Publish each message on its key (durable topics cached, see `swarm.wire.keys.TOPICS`);
    Events and membership changes also go to the agent's log."""
    for m in msgs:
        if isinstance(m, Event):
            print(f"t={m.t:.1f} {m.kind} {m.detail}", file=log, flush=True)
        elif isinstance(m, MembershipChange):
            print(f"t={m.t:.1f} membership {change_text(m)}", file=log, flush=True)
        key = keys.for_message(m)
        node.publish(key, codec.encode(m), cache=keys.cache_of(key))


def declare_publishers(node: Node, keys: Keys, role: Role, ident: str) -> None:
    """Declare every publisher of a sender now (call it before the liveliness token): its
    subscribers and late-publisher watchers know them before the Start, so the first
    alert or plan does not wait for a declaration."""
    for key in keys.sent_by(role, ident):
        # A regional topic's publishers come with their regions; `state` is a queryable.
        if "*" not in key and key != keys.state(ident):
            node.declare(key, cache=keys.cache_of(key))


def subscribe(
    node: Node, keys: Keys, kinds: Iterable[str], handler: Callable[[str, bytes], None]
) -> None:
    """Subscribe `handler` to each topic from every sender; durable topics get history
    and recovery, so nothing published before our link came up is missed."""
    for kind in kinds:
        node.subscribe(keys.pattern(kind), handler, durable=BY_KIND[kind].durable)


EARLY_HOLD = 10_000
"""How many messages the recorder and the viewer keep back while the epoch is unknown."""


def held_back(clock: Clock, keys: Keys, key: str) -> bool:
    """Whether a message on `key` must wait for the epoch: a receiver that keeps everything
    (the recorder, the viewer) holds what overtook the Start instead of refusing it."""
    return clock.epoch is None and key != keys.start and not keys.is_alive(key)


TAP_CAPACITY = 100_000
"""Samples each of a tap's zenoh channels holds before its link has to wait."""
BATCH = 100
"""Samples a tap's thread moves at once, each stamped as it is taken."""


def _stamped(item: tuple[str, Any]) -> tuple[str, Any, int]:
    return (*item, time.time_ns())


class Tap:
    """Every message of the mission, as `(key, bytes, receive time ns)` in `queue`
    (durable topics with their history, each once), and every liveliness change as an
    encoded Liveliness on the token's key: what the recorder and the live view see.

    Zenoh's threads put samples into zenoh's own FIFO channels, and a thread of ours per
    channel moves them to `queue` in batches. With a Python callback instead, zenoh's
    receive thread waits for the GIL on every sample; a receiver that is busy or
    descheduled then stops reading its link, its router's queue to it fills, and the
    router stalls the senders of whatever it cannot drop (seen at 100 UAVs: the
    recorder heard 75 messages a second, and the routers let healthy clients' leases
    run out).
    """

    def __init__(self, node: Node, keys: Keys, capacity: int = TAP_CAPACITY) -> None:
        self.queue: deque[tuple[str, bytes, int]] = deque()
        self._node, self._keys = node, keys
        self._pumps: list[tuple[ChannelSubscription[Any], Callable[[Any], Any] | None]] = [
            (node.subscribe_channel(keys.all, capacity), self._best_effort),
            *(
                (node.subscribe_channel(keys.pattern(t.kind), capacity, durable=True), None)
                for t in TOPICS
                if t.durable
            ),
            (node.watch_liveliness_channel(keys.all_alive, capacity), self._presence),
        ]
        self._threads = [self._pump(sub, keep) for sub, keep in self._pumps]
        self._held: deque[tuple[str, bytes, int]] = deque(maxlen=EARLY_HOLD)

    def messages(
        self, clock: Clock, inbox: Inbox
    ) -> Iterator[tuple[str, Message | Liveliness, bytes, int]]:
        """What is queued, as `(key, message, bytes, receive time ns)`: checked by `inbox`
        (what it refuses it counts, and is not yielded), liveliness as `Liveliness`. What
        overtook the Start waits for the clock (`held_back`), up to EARLY_HOLD samples:
        the one drain of the recorder and the live view."""
        if self._held and clock.epoch is not None:
            self.queue.extendleft(reversed(self._held))
            self._held.clear()
        while self.queue:
            key, data, ns = self.queue.popleft()
            if held_back(clock, self._keys, key):
                self._held.append((key, data, ns))
                continue
            # Liveliness records are made by the pumps; everything else came off the bus.
            alive = self._keys.is_alive(key)
            msg = codec.decode_as(Liveliness, data) if alive else inbox.accept(key, data)
            if msg is not None:
                yield key, msg, data, ns

    def close(self, timeout_s: float = 0.5) -> None:
        """Stop listening, and queue what the channels still hold (call before the last
        drain: nothing heard is left behind)."""
        for sub, _ in self._pumps:
            sub.undeclare()
        deadline = time.monotonic() + timeout_s
        for th in self._threads:
            th.join(max(0.0, deadline - time.monotonic()))
        for sub, keep in self._pumps:  # what a pump still waiting on its channel left
            self._take([_stamped(item) for item in sub.drain()], keep)

    def _best_effort(self, item: tuple[str, bytes, int]) -> tuple[str, bytes, int] | None:
        # Durable topics come through their own subscribers, with their history.
        return None if self._keys.cache_of(item[0]) else item

    @staticmethod
    def _presence(item: tuple[str, bool, int]) -> tuple[str, bytes, int]:
        key, alive, ns = item
        return key, codec.encode(Liveliness(t=ns / 1e9, key=key, alive=alive)), ns

    def _take(self, items: list[Any], keep: Callable[[Any], Any] | None) -> None:
        kept = items if keep is None else [k for k in map(keep, items) if k is not None]
        self.queue.extend(kept)

    def _pump(
        self, sub: ChannelSubscription[Any], keep: Callable[[Any], Any] | None
    ) -> threading.Thread:
        def run() -> None:
            while True:
                try:
                    items = [_stamped(sub.recv())]
                    while len(items) < BATCH and (item := sub.try_recv()) is not None:
                        items.append(_stamped(item))
                    self._take(items, keep)
                except ChannelClosed:
                    return
                except Exception as exc:  # a dead pump would let its channel fill for good
                    self._node.report("tap", exc)

        th = threading.Thread(target=run, name="tap", daemon=True)
        th.start()
        return th


def ask_team(
    node: Node, keys: Keys, ident: str, inbox: Inbox, timeout_s: float = 1.0, states: bool = True
) -> tuple[list[str], list[MissionState]]:
    """Who holds a UAV token now, and (with `states`) what the other UAVs know of the
    mission (checked)."""
    holders = node.alive(keys.alive_all("uav"), timeout_s=timeout_s)
    got = node.get(keys.pattern("state"), timeout_s=timeout_s) if states else []
    msgs = [inbox.accept(key, data) for key, data in got if key != keys.state(ident)]
    known = [m for m in msgs if isinstance(m, MissionState)]
    return [h.rsplit("/", 1)[-1] for h in holders], known


def run_loop(
    stop: threading.Event,
    clock: Clock,
    rate: float | None,
    parent: int,
    tick: Callable[[float], float],
    wake: threading.Event | None = None,
) -> None:
    """Call `tick(t_sim)` from the epoch until stopped (or orphaned), only when there is
    something to do, and never after the mission's end (the Start's `t_end`).

    `tick` returns the sim time at which it must run next (inf: only when woken). The
    loop sleeps until then, until `wake` is set (a message to handle: at once), or at
    most MAX_SLEEP_S; ticks for due times alone come at most `rate` per wall second
    (None: MAX_RATE), so a due time that is always now cannot spin.
    """
    gap = 1.0 / (rate or MAX_RATE)
    if wake is not None:
        _relay(stop, wake)
    wait = clock.wall_until(0.0)
    if wait > 0:
        stop.wait(wait)
    while not stop.is_set() and not orphan_done(parent, clock):
        if clock.now() >= clock.t_end:
            # The mission is over (its timeout, or the launcher said it settled): nothing is
            # left to do or say, and judging peers that are being stopped would be wrong.
            stop.wait(MAX_SLEEP_S)
            continue
        started = time.monotonic()
        if wake is not None:
            wake.clear()  # before the tick: whatever arrives from now on wakes the next one
        due = tick(max(clock.now(), 0.0))
        delay = MAX_SLEEP_S if due == math.inf else min(MAX_SLEEP_S, clock.wall_until(due))
        delay = max(delay, gap - (time.monotonic() - started))
        (stop if wake is None else wake).wait(delay)


def _relay(stop: threading.Event, wake: threading.Event) -> None:
    """Set `wake` once `stop` is set, so that a stop ends the sleep at once too."""

    def relay() -> None:
        stop.wait()
        wake.set()

    threading.Thread(target=relay, name="stop-relay", daemon=True).start()
