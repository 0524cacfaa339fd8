"""`swarm view` and `swarm agent viewer`: a running mission, live, over the Foxglove WebSocket.

A Zenoh client that only listens, like the recorder, and serves what the
recording holds: every raw key as it is (named after its message type, with
that type's JSON Schema) and the derived channels of `swarm.view.derived`. Log times
are sim time in ns (a raw message at its sender's `t`, like the recording's
publish_time), and the server broadcasts the sim clock. A viewer that subscribes
gets the whole scene, the survivor table and the latest message of each raw key
at once. A `Tap` (zenoh's channels) and the server's listener only queue; the loop here
encodes and logs. foxglove-sdk keeps a bounded backlog per client and drops its
oldest messages, so a slow or vanished viewer holds up neither this loop nor,
since the viewer only listens, the mission.
"""

from __future__ import annotations

import sys
import threading
import time
from collections import deque
from dataclasses import dataclass

import foxglove
import zenoh
from foxglove.websocket import Capability, ChannelView, Client, ServerListener

from agents.runtime.common import (
    AgentContext,
    Clock,
    ErrorReporter,
    Inbox,
    Tap,
    follow_start,
    orphan_done,
)
from agents.runtime.node import Node, make_config
from schemas.messages import Liveliness
from swarm.view.derived import Derived, Out, schema_bytes
from swarm.wire.keys import Keys

LOOP_PERIOD = 0.05
# The server calls on_subscribe before the subscription takes effect, so what a join is
# owed goes out this long after it; the clock goes to clients this often (it shares a
# client's control queue, and a full one disconnects the client).
JOIN_DELAY_S = 0.1
TIME_PERIOD_S = 0.25
# Messages a client may fall behind by before the oldest are dropped (foxglove-sdk's knob).
BACKLOG = 512
DEFAULT_PORT = 8765


class ViewError(Exception):
    """The live view cannot start: no mission answered, or its port is taken."""


@dataclass(frozen=True)
class Address:
    """Where the WebSocket server listens."""

    host: str
    port: int

    @classmethod
    def parse(cls, text: str) -> Address:
        """`PORT` or `HOST:PORT` (port 0: any free one)."""
        host, _, port = text.rpartition(":")
        if not port.isdigit() or not 0 <= int(port) <= 65535:
            raise ValueError(f"{text!r} is not [HOST:]PORT")
        return cls(host.strip("[]") or "127.0.0.1", int(port))


class _Joins(ServerListener):
    """Notes the topics viewers subscribe to, and when (called on the server's threads)."""

    def __init__(self) -> None:
        self.topics: deque[tuple[float, str]] = deque()

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self.topics.append((time.monotonic(), channel.topic))

    def due(self, now: float) -> set[str]:
        """The topics subscribed to at least JOIN_DELAY_S ago, taken off the queue."""
        out = set()
        while self.topics and self.topics[0][0] <= now - JOIN_DELAY_S:
            out.add(self.topics.popleft()[1])
        return out


def fetch_scenario(connect: list[str], mission: str, lease_s: float, timeout_s: float) -> bytes:
    """The scenario TOML of a running mission, from its launcher or recorder."""
    keys = Keys(mission)
    config = make_config([], connect, lease_s, mode="client", connect_timeout_s=timeout_s)
    deadline = time.monotonic() + timeout_s
    why = f"no mission {mission!r} answered at {', '.join(connect)} in {timeout_s:g} s"
    try:
        node = Node(config)
    except zenoh.ZError:
        # A client's open fails once no router answered within the connect timeout.
        raise ViewError(f"{why} (no router there)") from None
    with node:
        while time.monotonic() < deadline:
            got = node.get(keys.scenario, timeout_s=min(1.0, timeout_s))
            if got:
                return got[0][1]
            time.sleep(0.2)
    raise ViewError(why)


def main(ctx: AgentContext, stop: threading.Event, at: Address) -> int:
    """Serve the mission until stopped (or, started by a launcher, until it ends)."""
    k = ctx.keys
    clock = Clock(ctx.epoch, ctx.time_scale)
    inbox = Inbox.for_mission(ctx, clock)
    derived = Derived(ctx.scenario, k)
    fox = foxglove.Context()
    joins = _Joins()
    try:
        server = foxglove.start_server(
            name=f"sar-swarm {k.mission}",
            host=at.host,
            port=at.port,
            capabilities=[Capability.Time],
            server_listener=joins,
            context=fox,
            message_backlog_size=BACKLOG,
        )
    except RuntimeError as exc:
        raise ViewError(f"cannot serve on {at.host}:{at.port}: {exc}") from None
    channels: dict[str, foxglove.Channel] = {}
    # Raw key -> (schema, bytes, log ns) of its latest message, for viewers that join.
    latest: dict[str, tuple[str, bytes, int]] = {}

    def log(topic: str, schema: str, data: bytes, ns: int) -> None:
        ch = channels.get(topic)
        if ch is None:
            spec = foxglove.Schema(name=schema, encoding="jsonschema", data=schema_bytes(schema))
            ch = foxglove.Channel(
                topic,
                schema=spec,
                message_encoding="json",
                context=fox,
            )
            channels[topic] = ch
        ch.log(data, log_time=max(ns, 0))

    def put(outs: list[Out], ns: int) -> None:
        for o in outs:
            log(o.topic, o.schema, o.data, ns)

    print(f"viewer: ws://{at.host}:{server.port} serves mission {k.mission}", file=sys.stderr)
    sys.stderr.flush()
    with ctx.open() as node:
        follow_start(node, k, clock, inbox)

        tap = Tap(node, k)
        node.liveliness_token(k.alive("viewer", ctx.ident))
        errors = ErrorReporter(node, k, ctx.ident, inbox)
        # The derived channels exist before anything is said, so a viewer sees them at once.
        put(derived.current(0.0, 0), 0)
        next_time = 0.0
        while not stop.is_set() and not orphan_done(ctx.parent, clock, 0.0):
            t = max(clock.now(), 0.0) if clock.epoch is not None else 0.0
            now_ns = int(t * 1e9)
            for key, msg, data, _ in tap.messages(clock, inbox):
                alive = isinstance(msg, Liveliness)
                ns = now_ns if alive else int(getattr(msg, "t", 0.0) * 1e9)
                latest[key] = (type(msg).__name__, data, ns)
                log(key, *latest[key])
                put(derived.take(msg, now_ns), now_ns)
            wall = time.monotonic()
            topics = joins.due(wall)
            if topics:
                put(derived.current(t, now_ns), now_ns)
                for topic in topics & latest.keys():
                    log(topic, *latest[topic])
            if not joins.topics:  # a join's snapshot comes first: the deltas wait for it
                put(derived.tick(wall, t, now_ns), now_ns)
            if wall >= next_time:
                next_time = wall + TIME_PERIOD_S
                server.broadcast_time(now_ns)
            errors.tick(t)
            stop.wait(LOOP_PERIOD)
    server.stop()
    print(f"viewer: stopped, {inbox.error_total()} dropped {dict(inbox.counts())}", file=sys.stderr)
    return 0
