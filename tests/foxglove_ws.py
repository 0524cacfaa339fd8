"""A small Foxglove WebSocket client for tests of `swarm view` and `swarm launch --view`.

foxglove-sdk 0.30 speaks the classic Foxglove WebSocket protocol but only accepts the
subprotocol `foxglove.sdk.v1` (it answers `foxglove.websocket.v1` with HTTP 400). The
server sends JSON text frames (`serverInfo`, `advertise`, `unadvertise`, `status`...) and
binary frames: 0x01 + uint32 LE subscription id + uint64 LE log time (ns) + payload for
a message, 0x02 + uint64 LE for the server's time. The client sends `subscribe` and
`unsubscribe` as JSON.

Everything is read on the caller's thread (`websockets.sync`), each wait with a deadline:
`wait_for` reads until a predicate over what came in holds. Messages received meanwhile
are kept in `messages`, in arrival order (unless `keep=False`), and counted by topic.
Also the one client of bench/scene.py, which subscribes to everything (`subscribe_all`).
"""

from __future__ import annotations

import contextlib
import json
import socket
import struct
import time
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect
from websockets.typing import Subprotocol

SUBPROTOCOL = "foxglove.sdk.v1"
OP_MESSAGE_DATA = 0x01
OP_TIME = 0x02
_MESSAGE_HEAD = struct.Struct("<BIQ")
_TIME = struct.Struct("<BQ")


class ProtocolError(AssertionError):
    """The server said something the protocol does not allow."""


@dataclass(frozen=True)
class Channel:
    """One advertised channel."""

    id: int
    topic: str
    encoding: str
    schema_name: str
    schema: str
    schema_encoding: str

    @classmethod
    def of(cls, doc: dict[str, Any]) -> Channel:
        """The channel of one entry of an advertise's `channels`."""
        return cls(
            id=int(doc["id"]),
            topic=str(doc["topic"]),
            encoding=str(doc["encoding"]),
            schema_name=str(doc["schemaName"]),
            schema=str(doc["schema"]),
            schema_encoding=str(doc.get("schemaEncoding", "")),
        )

    def schema_json(self) -> dict[str, Any]:
        """The schema, parsed (a JSON Schema for jsonschema-encoded channels)."""
        doc: dict[str, Any] = json.loads(self.schema)
        return doc


@dataclass(frozen=True)
class Received:
    """One message off a subscription."""

    topic: str
    channel_id: int
    subscription_id: int
    log_time_ns: int
    payload: bytes
    # time.monotonic() when it was read
    wall: float

    def json(self) -> Any:
        """The payload, parsed as JSON."""
        return json.loads(self.payload)


class FoxgloveClient:
    """One connection to a Foxglove WebSocket server."""

    def __init__(
        self,
        ws: ClientConnection,
        sock: socket.socket,
        stack: contextlib.ExitStack,
        keep: bool = True,
    ) -> None:
        self.ws = ws
        self.sock = sock
        self._stack = stack
        self.server_info: dict[str, Any] | None = None
        self.channels: dict[int, Channel] = {}
        # Every message received, if `keep` (a long watch counts them only).
        self.keep = keep
        self.messages: list[Received] = []
        self.statuses: list[dict[str, Any]] = []
        self.server_time_ns: int | None = None
        # Message Data frames and their bytes (whole frames, headers included), by topic.
        self.frames: Counter[str] = Counter()
        self.frame_bytes: Counter[str] = Counter()
        # Their payloads' bytes (headers not included), by topic.
        self.payload_bytes: Counter[str] = Counter()
        # time.monotonic() when the first and the last Message Data frame were read.
        self.first_wall: float | None = None
        self.last_wall: float | None = None
        self.subscriptions: dict[int, int] = {}  # subscription id -> channel id
        self._next_sub = 1
        self._subscribe_all = False  # each channel as it is advertised (subscribe_all)
        self.closed = False

    @classmethod
    def connect(
        cls,
        url: str,
        timeout_s: float,
        *,
        max_queue: int | None = 16,
        rcvbuf: int | None = None,
        ping: bool = True,
        keep: bool = True,
    ) -> FoxgloveClient:
        """Connect to `url` (ws://HOST:PORT), trying again while the port refuses (the
        server is not up yet) until `timeout_s` has passed; then read serverInfo.

        `rcvbuf` sets SO_RCVBUF before the TCP handshake (so the advertised window is
        small from the start); `max_queue` is websockets' frame queue, past which its
        reader thread stops reading the socket; `ping=False` sends no keepalive pings (a
        client that never reads would otherwise close itself when no pong is read);
        `keep=False` keeps no messages, only their counts.
        """
        host, _, port = url.removeprefix("ws://").rstrip("/").rpartition(":")
        deadline = time.monotonic() + timeout_s
        while True:
            sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            if rcvbuf is not None:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
            sock.settimeout(max(deadline - time.monotonic(), 0.1))
            try:
                sock.connect((host, int(port)))
                break
            except ConnectionRefusedError:
                sock.close()
                if time.monotonic() >= deadline:
                    raise
                # Nothing to wait on in another process's port: poll it.
                time.sleep(0.1)
            except BaseException:
                sock.close()
                raise
        sock.settimeout(None)
        # As a context manager (websockets 17.1 deprecates a bare connect()): the stack
        # exits it on close.
        stack = contextlib.ExitStack()
        stack.callback(sock.close)
        try:
            ws = stack.enter_context(
                connect(
                    url,
                    sock=sock,
                    subprotocols=[Subprotocol(SUBPROTOCOL)],
                    max_size=None,
                    max_queue=max_queue,
                    open_timeout=max(deadline - time.monotonic(), 1.0),
                    ping_interval=20.0 if ping else None,
                    compression=None,
                )
            )
            if ws.subprotocol != SUBPROTOCOL:
                raise ProtocolError(f"server chose subprotocol {ws.subprotocol!r}")
            client = cls(ws, sock, stack, keep)
            left = max(deadline - time.monotonic(), 5.0)
            client.wait_for(lambda c: c.server_info is not None, left)
        except BaseException:
            stack.close()
            raise
        return client

    # -- reading ---------------------------------------------------------------------

    def _take(self, frame: str | bytes) -> None:
        if isinstance(frame, str):
            doc = json.loads(frame)
            op = doc.get("op")
            if op == "serverInfo":
                if self.server_info is not None:
                    raise ProtocolError("a second serverInfo")
                self.server_info = doc
            elif op == "advertise":
                for ch in doc["channels"]:
                    c = Channel.of(ch)
                    self.channels[c.id] = c
                if self._subscribe_all:
                    self._subscribe_new()
            elif op == "unadvertise":
                for cid in doc["channelIds"]:
                    self.channels.pop(int(cid), None)
            elif op == "status":
                self.statuses.append(doc)
            return
        if not frame:
            raise ProtocolError("empty binary frame")
        if frame[0] == OP_MESSAGE_DATA:
            _, sub, log_ns = _MESSAGE_HEAD.unpack_from(frame)
            if sub not in self.subscriptions:
                raise ProtocolError(f"message for unknown subscription {sub}")
            cid = self.subscriptions[sub]
            ch = self.channels.get(cid)
            if ch is None:
                raise ProtocolError(f"message on channel {cid}, which is not advertised")
            wall = time.monotonic()
            self.frames[ch.topic] += 1
            self.frame_bytes[ch.topic] += len(frame)
            self.payload_bytes[ch.topic] += len(frame) - _MESSAGE_HEAD.size
            if self.first_wall is None:
                self.first_wall = wall
            self.last_wall = wall
            if self.keep:
                payload = bytes(frame[_MESSAGE_HEAD.size :])
                self.messages.append(Received(ch.topic, cid, sub, log_ns, payload, wall))
        elif frame[0] == OP_TIME:
            (_, self.server_time_ns) = _TIME.unpack_from(frame)

    def wait_for(self, done: Callable[[FoxgloveClient], bool], timeout_s: float) -> None:
        """Read frames until `done(self)` holds; AssertionError if it does not in time.

        `done` is asked after each frame and at least every 0.5 s (so it may watch
        something else than the frames, e.g. a threading.Event); `timeout_s` may be
        math.inf. ConnectionClosed if the server closes the connection.
        """
        deadline = time.monotonic() + timeout_s
        while not done(self):
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"not done in {timeout_s:g} s: {self.describe()}")
            try:
                frame = self.ws.recv(timeout=min(left, 0.5))
            except TimeoutError:
                continue
            self._take(frame)

    def describe(self) -> str:
        """A line on what came in, for failure messages."""
        topics = sorted(c.topic for c in self.channels.values())
        return (
            f"serverInfo={self.server_info is not None}, {len(topics)} channels "
            f"{topics[:12]}..., {len(self.messages)} messages"
        )

    # -- channels ----------------------------------------------------------------------

    def topics(self) -> dict[str, Channel]:
        """The advertised channels, by topic."""
        return {c.topic: c for c in self.channels.values()}

    def channel(self, topic: str) -> Channel:
        """The channel of `topic`; AssertionError if it is not advertised."""
        got = self.topics().get(topic)
        if got is None:
            raise AssertionError(f"{topic!r} is not advertised: {self.describe()}")
        return got

    def wait_topics(self, topics: Iterable[str], timeout_s: float) -> None:
        """Read frames until every one of `topics` is advertised."""
        want = set(topics)
        self.wait_for(lambda c: want <= set(c.topics()), timeout_s)

    # -- subscriptions -------------------------------------------------------------------

    def subscribe(self, topics: Iterable[str]) -> dict[str, int]:
        """Subscribe to each topic's channel; topic -> subscription id."""
        return self._subscribe([self.channel(topic) for topic in topics])

    def subscribe_all(self) -> dict[str, int]:
        """Subscribe to every channel advertised and not yet subscribed to, and from now
        on to each channel as it is advertised; topic -> subscription id of those now."""
        self._subscribe_all = True
        return self._subscribe_new()

    def _subscribe_new(self) -> dict[str, int]:
        have = set(self.subscriptions.values())
        new = [c for c in self.channels.values() if c.id not in have]
        return self._subscribe(new) if new else {}

    def _subscribe(self, channels: list[Channel]) -> dict[str, int]:
        subs: list[dict[str, int]] = []
        out: dict[str, int] = {}
        for ch in channels:
            sid = self._next_sub
            self._next_sub += 1
            self.subscriptions[sid] = ch.id
            subs.append({"id": sid, "channelId": ch.id})
            out[ch.topic] = sid
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        return out

    def unsubscribe(self, subscription_ids: Iterable[int]) -> None:
        """Unsubscribe; what is already on its way still comes (and is counted)."""
        ids = list(subscription_ids)
        self.ws.send(json.dumps({"op": "unsubscribe", "subscriptionIds": ids}))

    def received(self, topic: str, since: int = 0) -> list[Received]:
        """Messages of one topic, from index `since` of `messages` on."""
        return [m for m in self.messages[since:] if m.topic == topic]

    # -- the end -------------------------------------------------------------------------

    def close(self) -> None:
        """Close with a close handshake."""
        if not self.closed:
            self.closed = True
            self._stack.close()

    def abort(self) -> None:
        """Vanish: reset the TCP connection (SO_LINGER 0), no close handshake."""
        if not self.closed:
            self.closed = True
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
            # SHUT_RD wakes websockets' reader thread (it reads EOF) and sends nothing;
            # close() then sends a RST (linger 0), as a killed process's socket would.
            self.sock.shutdown(socket.SHUT_RD)
            self.sock.close()
            # websockets' reader thread saw the socket go and ends.
            with contextlib.suppress(OSError, ConnectionClosed):
                self._stack.close()

    def __enter__(self) -> FoxgloveClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
