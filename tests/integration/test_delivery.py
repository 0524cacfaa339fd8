"""Nothing published is lost to timing: an alert reaches a UAV that was not there to hear it.

Real processes: two `swarm agent router`s and one `swarm agent uav` (uav1 of the
3-UAV paper scenario, alone, so it owns the whole area), plus this test as two
Zenoh clients (one publishes as obs1, one watches). The alert is published once,
through an advanced publisher with a cache, as the observer agent does. Judged
by what the watcher sees: a Plan from uav1 for the alert's LKP.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Iterator

import pytest

from agents.runtime.node import Node, free_port, make_config
from schemas.messages import Alert, Plan, Start
from swarm.wire import codec
from swarm.wire.keys import Keys

from .conftest import LAUNCH, ROOT, swarm_cmd

SCENARIO = LAUNCH / "paper_3uav.toml"
LKP = (12.0, 8.0)


class Mesh:
    """Two routers, and the UAV's agent process once started."""

    def __init__(self, mission: str) -> None:
        self.mission, self.keys = mission, Keys(mission)
        self.eps = [f"tcp/127.0.0.1:{free_port()}" for _ in range(2)]
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        for k, ep in enumerate(self.eps):
            self.start(f"router{k + 1}", "router", "--listen", ep, *self.dial(self.eps[:k]))
        self.plans: list[tuple[float, Plan]] = []
        self.tokens: list[tuple[float, bool]] = []
        self.lock = threading.Lock()
        # The watcher and the publisher use the second router only: it is never killed.
        self.watch = Node(make_config([], [self.eps[1]]))
        self.watch.subscribe(self.keys.plan("uav1"), self._plan)
        self.watch.watch_liveliness(self.keys.alive("uav", "uav1"), self._token)
        self.pub = Node(make_config([], [self.eps[1]]))

    @staticmethod
    def dial(eps: list[str]) -> list[str]:
        return [a for ep in eps for a in ("--connect", ep)]

    def start(self, ident: str, kind: str, *args: str) -> None:
        cmd = swarm_cmd("agent", kind, "--scenario", str(SCENARIO), "--id", ident)
        cmd += ["--mission", self.mission, "--parent", str(os.getpid()), *args]
        self.procs[ident] = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL)

    def uav(self, epoch: float) -> None:
        self.start("uav1", "uav", "--epoch", repr(epoch), *self.dial(self.eps))

    def _plan(self, key: str, payload: bytes) -> None:
        with self.lock:
            self.plans.append((time.time(), codec.decode_as(Plan, payload)))

    def _token(self, key: str, up: bool) -> None:
        with self.lock:
            self.tokens.append((time.time(), up))

    def alert(self, epoch: float) -> float:
        """Publish obs1's alert once, as its agent does; the wall time it went out."""
        t = time.time() - epoch
        alert = Alert(
            observer="obs1", t=t, survivor="s1", lkp=LKP, heading=0.5, speed=0.3, t_seen=t
        )
        key = self.keys.alert("obs1")
        self.pub.publish(key, codec.encode(alert), cache=self.keys.cache_of(key))
        return time.time()

    def wait(self, what: str, cond: Callable[[], bool], timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if cond():
                return
            time.sleep(0.02)
        raise AssertionError(f"timed out waiting for {what}: tokens {self.tokens}")

    def linked(self) -> bool:
        with self.lock:
            return any(up for _, up in self.tokens)

    def planned_for_lkp(self) -> float | None:
        with self.lock:
            return next((w for w, p in self.plans if p.lkp is not None and p.lkp == LKP), None)

    def close(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in self.procs.values():
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
        self.watch.close()
        self.pub.close()


@pytest.fixture
def mesh() -> Iterator[Mesh]:
    m = Mesh(f"deliver_{os.getpid()}_{time.monotonic_ns() % 100000}")
    yield m
    m.close()


def start_clock(m: Mesh, epoch: float) -> None:
    start = Start(t=0.0, epoch=epoch, time_scale=1.0)
    m.pub.publish(m.keys.start, codec.encode(start))


def test_a_uav_started_after_the_alert_still_gets_it(mesh: Mesh) -> None:
    epoch = time.time()
    start_clock(mesh, epoch)
    sent = mesh.alert(epoch)
    time.sleep(1.0)  # the alert is out, and no UAV is there to hear it
    mesh.uav(epoch)
    mesh.wait("uav1's token", mesh.linked)
    linked = next(w for w, up in mesh.tokens if up)
    mesh.wait("a plan for the alert's LKP", lambda: mesh.planned_for_lkp() is not None)
    planned = mesh.planned_for_lkp()
    assert planned is not None
    print(
        f"\n[late UAV] alert out {linked - sent:.2f}s before uav1's link came up; plan for its "
        f"LKP {planned - linked:.2f}s after link-up (a late joiner first waits up to 5 s for "
        f"peers' state)"
    )


def test_a_uav_whose_router_dies_as_the_alert_goes_out_still_gets_it(mesh: Mesh) -> None:
    epoch = time.time() + 2.0
    mesh.uav(epoch)  # born before the epoch: a member from the start, on router1 first
    mesh.wait("uav1's token", mesh.linked)
    start_clock(mesh, epoch)
    time.sleep(max(0.0, epoch + 1.0 - time.time()))  # flying its sweep
    assert mesh.planned_for_lkp() is None
    mesh.procs["router1"].kill()
    sent = mesh.alert(epoch)  # while uav1 has no router
    mesh.wait("a plan for the alert's LKP", lambda: mesh.planned_for_lkp() is not None)
    planned = mesh.planned_for_lkp()
    assert planned is not None
    with mesh.lock:
        back = [w for w, up in mesh.tokens if up and w > sent - 1.0]
    relinked = back[0] if back else None
    print(
        f"\n[router dies] alert out during uav1's failover; plan for its LKP "
        f"{planned - sent:.2f}s after the alert"
        + (f", {planned - relinked:.2f}s after uav1's token came back" if relinked else "")
    )
