"""The agents' loop: a tick runs when it said it must, at once on a message, and never
spins, on the real clock (timings are generous: the machine may be busy)."""

from __future__ import annotations

import math
import os
import threading
import time

import pytest

from agents.runtime import common
from agents.runtime.common import Clock, run_loop
from schemas.messages import Start


def ticks(
    replies: list[float | None], rate: float | None = None, wake_after: float = 0.0
) -> list[float]:
    """Run the loop until `replies` runs out; a tick replies its sim time plus the next
    entry (None: inf). Return the wall times of the ticks, from the first."""
    stop, wake = threading.Event(), threading.Event()
    calls: list[float] = []

    def tick(t: float) -> float:
        calls.append(time.monotonic())
        if len(calls) > len(replies):
            stop.set()
            return math.inf
        if wake_after and len(calls) == 1:
            threading.Timer(wake_after, wake.set).start()
        r = replies[len(calls) - 1]
        return math.inf if r is None else t + r

    run_loop(stop, Clock(time.time(), 2.0), rate, 0, tick, wake)
    return [c - calls[0] for c in calls]


def test_a_tick_runs_when_it_is_due() -> None:
    # Time scale 2: 0.6 sim s ahead is 0.3 wall s.
    t = ticks([0.6, 0.2])
    assert 0.29 <= t[1] < 0.45 and 0.09 <= t[2] - t[1] < 0.25


def test_a_message_wakes_the_loop_at_once() -> None:
    t = ticks([None], wake_after=0.2)
    assert 0.19 <= t[1] < 0.35


def test_with_nothing_due_it_still_wakes_now_and_then(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(common, "MAX_SLEEP_S", 0.2)  # how soon an orphan notices
    t = ticks([None])
    assert 0.19 <= t[1] < 0.35


def test_a_tick_that_is_always_due_does_not_spin() -> None:
    t = ticks([0.0] * 5, rate=20.0)
    assert all(b - a >= 0.049 for a, b in zip(t, t[1:], strict=False))


def test_a_stop_ends_the_sleep_at_once() -> None:
    for wake in (None, threading.Event()):
        stop = threading.Event()
        threading.Timer(0.1, stop.set).start()
        t0 = time.monotonic()
        run_loop(stop, Clock(time.time(), 1.0), None, 0, lambda t: math.inf, wake)
        assert time.monotonic() - t0 < 0.5


def test_a_hand_started_agent_waits_for_the_start_and_stops_at_the_mission_end() -> None:
    """No --parent (started by hand, say on another host): no Start yet means wait, not
    stop; after it, run to the Start's t_end (plus the linger of routers and recorder)."""
    clock = Clock(None, 1.0)
    assert not common.orphan_done(0, clock)
    clock.on_start(Start(t=0.0, epoch=time.time() - 2.0, time_scale=1.0, t_end=60.0))
    assert not common.orphan_done(0, clock)  # t = 2 of 60
    clock.t_end = 1.0
    assert common.orphan_done(0, clock)
    assert not common.orphan_done(0, clock, linger_s=30.0)  # routers: until t = 31
    # With a launcher that is still there, never.
    assert not common.orphan_done(os.getppid(), clock)


def test_no_tick_once_the_mission_is_over(monkeypatch: pytest.MonkeyPatch) -> None:
    """The launcher's last Start moves `t_end` to the end: the loop stops acting at once
    (but goes on until stopped), so nobody judges peers that are being stopped."""
    monkeypatch.setattr(common, "MAX_SLEEP_S", 0.05)
    stop = threading.Event()
    clock = Clock(time.time(), 1.0)
    calls: list[float] = []

    def tick(t: float) -> float:
        calls.append(t)
        if len(calls) == 3:
            clock.on_start(Start(t=0.0, epoch=clock.epoch or 0.0, time_scale=1.0, t_end=t))
            threading.Timer(0.5, stop.set).start()
        return t + 0.01

    run_loop(stop, clock, None, 0, tick)
    assert len(calls) == 3, calls


def test_what_overtakes_the_start_is_held_back_until_the_epoch_is_known() -> None:
    from swarm.wire.keys import Keys

    k = Keys("m")
    clock = Clock(None, 1.0)
    assert common.held_back(clock, k, k.event("launcher"))
    # The Start itself, and the liveliness records made locally, never wait.
    assert not common.held_back(clock, k, k.start)
    assert not common.held_back(clock, k, k.alive("uav", "uav1"))
    assert clock.on_start(Start(t=0.0, epoch=time.time(), time_scale=1.0))
    assert not common.held_back(clock, k, k.event("launcher"))


def test_clock_at_maps_wall_to_sim_time() -> None:
    clock = Clock(1000.0, 10.0)
    assert clock.at(1000.0) == 0.0
    assert clock.at(1002.5) == 25.0
    assert clock.at(999.0) == -10.0
