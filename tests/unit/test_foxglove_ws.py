"""The tests' (and bench/scene.py's) Foxglove WebSocket client: its frames, without a server."""

from __future__ import annotations

import contextlib
import json
import socket
import struct
from typing import Any, cast

from websockets.sync.client import ClientConnection

from tests.foxglove_ws import OP_MESSAGE_DATA, OP_TIME, FoxgloveClient


class FakeWs:
    """What the client reads from and sends on: frames queued, sends kept."""

    def __init__(self, frames: list[str | bytes]) -> None:
        self.frames = frames
        self.sent: list[dict[str, Any]] = []

    def recv(self, timeout: float) -> str | bytes:
        if not self.frames:
            raise TimeoutError
        return self.frames.pop(0)

    def send(self, text: str) -> None:
        self.sent.append(json.loads(text))


def advertise(*channels: tuple[int, str]) -> str:
    docs = [
        {"id": cid, "topic": t, "encoding": "json", "schemaName": "X", "schema": "{}"}
        for cid, t in channels
    ]
    return json.dumps({"op": "advertise", "channels": docs})


def message(sub: int, log_ns: int, payload: bytes) -> bytes:
    return struct.pack("<BIQ", OP_MESSAGE_DATA, sub, log_ns) + payload


def client(ws: FakeWs, keep: bool = True) -> FoxgloveClient:
    c = FoxgloveClient(
        cast(ClientConnection, ws), cast(socket.socket, None), contextlib.ExitStack(), keep
    )
    c.server_info = {"op": "serverInfo"}
    return c


def test_subscribe_all_follows_advertise_and_counts_payload_bytes() -> None:
    ws = FakeWs([advertise((7, "/a"))])
    c = client(ws, keep=False)
    c.wait_for(lambda c: bool(c.channels), 1.0)
    assert c.subscribe_all() == {"/a": 1}
    ws.frames += [message(1, 5, b"abc"), advertise((7, "/a"), (9, "/b"))]
    c.wait_for(lambda c: len(c.subscriptions) == 2, 1.0)
    # One subscribe per advertise, each for the channels not yet subscribed to.
    assert [s["subscriptions"] for s in ws.sent] == [
        [{"id": 1, "channelId": 7}],
        [{"id": 2, "channelId": 9}],
    ]
    ws.frames += [message(2, 6, b"hello"), message(1, 8, b""), struct.pack("<BQ", OP_TIME, 42)]
    c.wait_for(lambda c: c.server_time_ns is not None, 1.0)
    assert c.frames == {"/a": 2, "/b": 1}
    assert c.payload_bytes == {"/a": 3, "/b": 5}
    assert c.frame_bytes == {"/a": 3 + 2 * 13, "/b": 5 + 13}
    assert c.server_time_ns == 42
    assert c.messages == []  # keep=False
    assert c.first_wall is not None and c.last_wall is not None
    assert c.first_wall <= c.last_wall


def test_messages_kept_in_order_with_their_header() -> None:
    ws = FakeWs([advertise((3, "/s"))])
    c = client(ws)
    c.wait_topics(["/s"], 1.0)
    sid = c.subscribe(["/s"])["/s"]
    ws.frames += [message(sid, 10, b'{"k": 1}'), message(sid, 11, b'{"k": 2}')]
    c.wait_for(lambda c: len(c.messages) == 2, 1.0)
    assert [(m.topic, m.channel_id, m.log_time_ns, m.json()) for m in c.messages] == [
        ("/s", 3, 10, {"k": 1}),
        ("/s", 3, 11, {"k": 2}),
    ]
