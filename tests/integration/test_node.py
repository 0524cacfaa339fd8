"""Multi-process integration tests for agents.runtime.node over real zenoh sessions on loopback.

Each peer is a fresh interpreter running tests/integration/node_peer.py (never a
fork of a process holding a session).  Conditions are awaited by polling the
peers' JSON event streams with generous deadlines; latencies are measured with
time.monotonic(), which is system-wide on Linux and so comparable across
processes.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import msgspec
import pytest

from agents.runtime.node import Node, free_port, make_config

REPO = Path(__file__).resolve().parents[2]
WAIT = 15.0  # generous wall timeout for anything that should take < 1 s

Event = dict[str, Any]


class Peer:
    """A node_peer child process and the events it has printed so far."""

    def __init__(self, name: str, listen: int, connect: list[int], lease: float = 1.0) -> None:
        self.name = name
        self.port = listen
        env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED="1")
        env.pop("ZENOH_CONFIG", None)
        cmd = [
            sys.executable,
            "-m",
            "tests.integration.node_peer",
            "--name",
            name,
            "--listen",
            str(listen),
            "--lease",
            str(lease),
        ]
        if connect:
            cmd += ["--connect", *map(str, connect)]
        self.proc = subprocess.Popen(
            cmd,
            cwd=REPO,
            env=env,
            text=True,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        self.events: list[Event] = []
        self._cv = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self.stderr: list[str] = []
        threading.Thread(target=self._read_err, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            try:
                ev = json.loads(line)
            except ValueError:
                continue
            with self._cv:
                self.events.append(ev)
                self._cv.notify_all()

    def _read_err(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.stderr.append(line)

    def send(self, **cmd: Any) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps(cmd) + "\n")
        self.proc.stdin.flush()

    def wait_for(self, pred: Callable[[Event], bool], timeout: float = WAIT) -> Event | None:
        """First event (already seen or future) matching ``pred``, or None on timeout."""
        deadline = time.monotonic() + timeout
        with self._cv:
            while True:
                for ev in self.events:
                    if pred(ev):
                        return ev
                left = deadline - time.monotonic()
                if left <= 0 or (self.proc.poll() is not None and not self._reader.is_alive()):
                    return None
                self._cv.wait(min(left, 0.1))

    def alive_set(self) -> set[str]:
        """Peer names whose token this peer currently believes alive."""
        state: dict[str, bool] = {}
        with self._cv:
            for ev in self.events:
                if ev["ev"] == "alive":
                    state[ev["key"].rsplit("/", 1)[-1]] = ev["alive"]
        return {k for k, v in state.items() if v}

    def wait_alive(self, names: set[str], timeout: float = WAIT) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.alive_set() == names:
                return True
            with self._cv:
                self._cv.wait(0.1)
        return False

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(10)

    def diag(self) -> str:
        return f"{self.name}: rc={self.proc.poll()} stderr={''.join(self.stderr)[-2000:]!r}"


def deliver(src: Peer, dst: Peer, tag: str, timeout: float = WAIT) -> float:
    """Publish from ``src`` until ``dst`` receives it; return seconds for first success.

    Re-publishing (rather than a single put after a sleep) makes this independent
    of declaration-propagation timing.
    """
    key = f"sartest/msg/{src.name}"
    t0 = time.monotonic()
    deadline = t0 + timeout
    i = 0
    while time.monotonic() < deadline:
        data = f"{tag}-{i}"
        src.send(op="pub", key=key, data=data)
        if dst.wait_for(lambda e: e["ev"] == "msg" and e["data"] == data, 0.2):  # noqa: B023
            return time.monotonic() - t0
        i += 1
    raise AssertionError(
        f"{tag}: {src.name} -> {dst.name} not delivered\n{src.diag()}\n{dst.diag()}"
    )


@pytest.fixture
def spawn() -> Iterator[Callable[..., Peer]]:
    peers: list[Peer] = []

    def _spawn(
        name: str, listen: int, connect: list[int] | None = None, lease: float = 1.0
    ) -> Peer:
        p = Peer(name, listen, connect or [], lease)
        peers.append(p)
        ready = p.wait_for(lambda e: e["ev"] == "ready")
        assert ready is not None, p.diag()
        return p

    yield _spawn
    for p in peers:
        if p.proc.poll() is None:
            p.proc.send_signal(signal.SIGCONT)  # in case a test froze it
        p.kill()


def test_mesh_pubsub_liveliness_kill_and_sigterm(spawn: Callable[..., Peer]) -> None:
    pa, pb, pc = free_port(), free_port(), free_port()
    a = spawn("A", pa)
    b = spawn("B", pb, [pa])
    c = spawn("C", pc, [pa, pb])
    everyone = {"A", "B", "C"}

    # (2) every peer sees every token (history=True also reports its own / older ones)
    for p in (a, b, c):
        assert p.wait_alive(everyone), f"{p.name} saw {p.alive_set()}\n{p.diag()}"

    # (1) C -> A, plus the other direction and a query round-trip
    deliver(c, a, "c2a")
    deliver(a, c, "a2c")
    c.send(op="get", key="sartest/q/*")
    got = c.wait_for(lambda e: e["ev"] == "got")
    assert got is not None
    assert sorted(v for _, v in got["replies"]) == ["A", "B", "C"]

    # (3) SIGKILL A: its token disappears at B and C, and B <-> C keep working
    t_kill = time.monotonic()
    a.proc.send_signal(signal.SIGKILL)
    lost = {}
    for p in (b, c):
        ev = p.wait_for(
            lambda e: e["ev"] == "alive" and e["key"] == "sartest/alive/A" and not e["alive"]
        )
        assert ev is not None, f"{p.name} never saw A's token deleted\n{p.diag()}"
        lost[p.name] = ev["t"] - t_kill
    print(
        "\n[measure] SIGKILL -> token-deleted latency: "
        + ", ".join(f"{k}={v * 1000:.0f} ms" for k, v in lost.items())
    )
    assert max(lost.values()) < 2.0, lost
    assert b.alive_set() == {"B", "C"} and c.alive_set() == {"B", "C"}
    deliver(b, c, "b2c-after-kill")
    deliver(c, b, "c2b-after-kill")

    # (4) SIGTERM exits cleanly and quickly
    t0 = time.monotonic()
    b.proc.send_signal(signal.SIGTERM)
    rc = b.proc.wait(timeout=WAIT)
    dt = time.monotonic() - t0
    print(f"[measure] SIGTERM -> exit: {dt * 1000:.0f} ms, rc={rc}")
    assert rc == 0, b.diag()
    assert dt < 2.0
    bye = b.wait_for(lambda e: e["ev"] == "bye", 1.0)
    assert bye is not None and bye["clean"] and bye["errors"] == 0, bye
    # a graceful close removes B's token too
    assert (
        c.wait_for(
            lambda e: e["ev"] == "alive" and e["key"] == "sartest/alive/B" and not e["alive"]
        )
        is not None
    )


def test_routers_relay_c_reaches_a_through_b_only(spawn: Callable[..., Peer]) -> None:
    """Whoever listens is a router: C dials only B, and B relays between C and A."""
    pa, pb, pc = free_port(), free_port(), free_port()
    a = spawn("A", pa)
    b = spawn("B", pb, [pa])
    c = spawn("C", pc, [pb])
    t = deliver(c, a, "relay-c2a")
    print(f"\n[measure] routed: C (dialled only B) -> A delivered after {t * 1000:.0f} ms")
    a_zid = a.wait_for(lambda e: e["ev"] == "ready")
    b_zid = b.wait_for(lambda e: e["ev"] == "ready")
    assert a_zid is not None and b_zid is not None
    c.send(op="peers")
    peers = c.wait_for(lambda e: e["ev"] == "peers")
    # No gossip: C links to B, never to A itself.
    assert peers is not None and b_zid["zid"] in peers["zids"], peers
    assert a_zid["zid"] not in peers["zids"], peers
    assert c.wait_alive({"A", "B", "C"})


def test_frozen_peer_detected_by_lease(spawn: Callable[..., Peer]) -> None:
    """SIGSTOP (socket stays open) is only detectable through the link lease (1 s)."""
    pa, pb = free_port(), free_port()
    a = spawn("A", pa)
    b = spawn("B", pb, [pa])
    assert b.wait_alive({"A", "B"})
    t0 = time.monotonic()
    a.proc.send_signal(signal.SIGSTOP)
    ev = b.wait_for(
        lambda e: e["ev"] == "alive" and e["key"] == "sartest/alive/A" and not e["alive"]
    )
    assert ev is not None, b.diag()
    dt = ev["t"] - t0
    print(f"\n[measure] SIGSTOP -> token-deleted latency (lease 1 s): {dt * 1000:.0f} ms")
    assert dt < 3.0


def test_in_process_api_and_error_counting() -> None:
    """Two Nodes in this process: handler errors are counted, ring drains, close is idempotent."""
    pa, pb = free_port(), free_port()
    hook_calls: list[str] = []
    with (
        Node(
            make_config([f"tcp/127.0.0.1:{pa}"], []),
            on_error=lambda where, exc: hook_calls.append(where),
        ) as n1,
        Node(make_config([f"tcp/127.0.0.1:{pb}"], [f"tcp/127.0.0.1:{pa}"])) as n2,
    ):
        got: list[tuple[str, bytes]] = []

        def bad(k: str, p: bytes) -> None:
            got.append((k, p))
            raise ValueError("boom")

        n1.subscribe("t/x/**", bad)
        ring = n1.subscribe_ring("t/x/**", capacity=4)
        n1.queryable("t/q", lambda k, p: b"pong:" + (p or b""))
        n1.queryable("t/fail", lambda k, p: 1 / 0)  # type: ignore[arg-type,return-value]

        deadline = time.monotonic() + WAIT
        while not got and time.monotonic() < deadline:
            n2.publish("t/x/1", b"hello")
            time.sleep(0.05)
        assert got and got[0] == ("t/x/1", b"hello")
        assert n1.errors >= 1 and hook_calls and hook_calls[0] == "subscribe:t/x/**"

        for i in range(10):
            n2.publish("t/x/2", str(i).encode())
        deadline = time.monotonic() + WAIT
        items: list[tuple[str, bytes]] = []
        while time.monotonic() < deadline:
            items = ring.drain()
            if items and items[-1] == ("t/x/2", b"9"):
                break
            time.sleep(0.05)
        assert items and items[-1] == ("t/x/2", b"9")
        assert len(items) <= 4  # ring keeps only the newest
        assert ring.drain() == []

        assert n2.get("t/q", b"ping", timeout_s=5.0) == [("t/q", b"pong:ping")]
        errs_before = n1.errors
        assert n2.get("t/fail", timeout_s=5.0) == []
        assert n1.errors == errs_before + 1

        n1.liveliness_token("t/alive/n1")
        seen: list[tuple[str, bool]] = []
        n2.watch_liveliness("t/alive/*", lambda k, a: seen.append((k, a)))
        deadline = time.monotonic() + WAIT
        while ("t/alive/n1", True) not in seen and time.monotonic() < deadline:
            time.sleep(0.05)
        assert ("t/alive/n1", True) in seen
        assert n2.alive("t/alive/*") == ["t/alive/n1"]

        assert n1.close() is True
        assert n1.close() is True  # idempotent
        with pytest.raises(RuntimeError):
            n1.publish("t/x/3", b"late")
        deadline = time.monotonic() + WAIT
        while ("t/alive/n1", False) not in seen and time.monotonic() < deadline:
            time.sleep(0.05)
        assert ("t/alive/n1", False) in seen


def test_fifo_channel_and_tap_keep_every_message_in_order_without_callbacks() -> None:
    """A FIFO channel loses nothing and keeps order; `recv` blocks with the GIL released
    and ends with ChannelClosed once undeclared. The tap hands over best-effort and
    durable messages once each, and liveliness changes as encoded Liveliness."""
    from agents.runtime.common import Tap
    from agents.runtime.node import ChannelClosed
    from schemas.messages import Event, Liveliness, Pose
    from swarm.wire import codec
    from swarm.wire.keys import Keys

    pa, pb = free_port(), free_port()
    k = Keys("tapm")
    with (
        Node(make_config([f"tcp/127.0.0.1:{pa}"], [])) as n1,
        Node(make_config([f"tcp/127.0.0.1:{pb}"], [f"tcp/127.0.0.1:{pa}"])) as n2,
    ):
        fifo = n1.subscribe_channel("t/f/**", capacity=1000)
        tap = Tap(n1, k)
        deadline = time.monotonic() + WAIT
        while not fifo.drain() and time.monotonic() < deadline:  # wait for the route
            n2.publish("t/f/probe", b"")
            time.sleep(0.05)
        for i in range(500):
            n2.publish("t/f/x", str(i).encode())
        got: list[bytes] = []
        deadline = time.monotonic() + WAIT
        while len(got) < 500 and time.monotonic() < deadline:
            got += [p for key, p in fifo.drain() if key == "t/f/x"]
            time.sleep(0.01)
        assert got == [str(i).encode() for i in range(500)]

        pose = Pose(uav="uav1", t=1.0, x=1.0, y=2.0, z=3.0, yaw=0.0, mode="lawnmower")
        event = Event(agent="uav1", t=1.0, kind="mode", detail="d")
        n2.liveliness_token(k.alive("uav", "uav1"))
        n2.publish(k.for_message(event), codec.encode(event), cache=k.cache_of(k.event("uav1")))
        deadline = time.monotonic() + WAIT
        seen: list[tuple[str, bytes, int]] = []
        while time.monotonic() < deadline:
            n2.publish(k.for_message(pose), codec.encode(pose))
            while tap.queue:
                seen.append(tap.queue.popleft())
            keys = {key for key, _, _ in seen}
            if {k.for_message(pose), k.event("uav1"), k.alive("uav", "uav1")} <= keys:
                break
            time.sleep(0.05)
        keys = [key for key, _, _ in seen]
        assert keys.count(k.event("uav1")) == 1  # durable: through its own subscriber only
        assert k.for_message(pose) in keys
        alive = [codec.decode_as(Liveliness, d) for key, d, _ in seen if k.is_alive(key)]
        assert alive and alive[0] is not None and alive[0].alive
        assert all(ns > 0 for _, _, ns in seen)

        # A pump that meets an error counts it and goes on.
        class Boom:
            def cache_of(self, key: str) -> int:
                if key.endswith("/boom"):
                    raise ValueError("boom")
                return k.cache_of(key)

        tap._keys = Boom()  # type: ignore[assignment]
        errors = n1.errors
        n2.publish(k.all.replace("**", "boom"), b"x")
        late = msgspec.structs.replace(pose, t=2.0)
        deadline = time.monotonic() + WAIT
        while time.monotonic() < deadline:
            n2.publish(k.for_message(late), codec.encode(late))
            if any(d == codec.encode(late) for _, d, _ in list(tap.queue)):
                break
            time.sleep(0.05)
        assert n1.errors > errors
        assert any(d == codec.encode(late) for _, d, _ in list(tap.queue))
        started = time.monotonic()
        tap.close()
        assert time.monotonic() - started < 2.0

        waiter: list[BaseException] = []

        def wait_in_recv() -> None:
            try:
                fifo.recv()
            except ChannelClosed as exc:
                waiter.append(exc)

        th = threading.Thread(target=wait_in_recv)
        th.start()
        time.sleep(0.1)
        fifo.undeclare()
        th.join(WAIT)
        assert not th.is_alive() and waiter
