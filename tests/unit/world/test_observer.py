"""The ground observer: first sight, repeats at most once per interval, scheduled alerts, and
`next_event`, the time an event-driven runner (or a sleeping process) wakes it at."""

from __future__ import annotations

import math

import pytest

from schemas.messages import Alert
from schemas.scenario import ObserverSpec, ScheduledAlert
from swarm.space.motion import Track, bounded_linear_track, stationary
from swarm.world import observer as sm

W = H = 40.0
# East at 1 m/s along y = 20 from x = 10: enters the circle of radius 5 around (20, 20) at
# t = 5, leaves it at t = 15, and stops at the east edge at t = 30.
WALKER = bounded_linear_track((10.0, 20.0), (1.0, 0.0), 0.0, W, H)


def observer(radius: float = 5.0, alerts: tuple[ScheduledAlert, ...] = ()) -> sm.ObserverState:
    spec = ObserverSpec(id="obs1", position=(20.0, 20.0), radius=radius, alerts=list(alerts))
    return sm.init(spec, W, H)


def by_events(
    state: sm.ObserverState, tracks: dict[str, Track], t_end: float, extra: tuple[float, ...] = ()
) -> list[Alert]:
    """Step only at `next_event` times (and at `extra` ones) up to t_end, as a sleeper does."""
    out: list[Alert] = []
    t = state.t
    while t < t_end:
        due = sm.next_event(state, tracks)
        t = min([t_end, *(x for x in extra if x > t), max(due, math.nextafter(t, math.inf))])
        out += sm.step(state, tracks, t)[1]
    return out


def test_first_sight_then_once_per_interval_while_in_view() -> None:
    s = observer()
    alerts = by_events(s, {"s1": WALKER}, 40.0)
    assert alerts[0].t_seen == pytest.approx(5.0) and alerts[0].t == pytest.approx(5.0)
    assert alerts[0].lkp == pytest.approx((15.0, 20.0))
    assert alerts[0].heading == pytest.approx(0.0) and alerts[0].speed == pytest.approx(1.0)
    times = [a.t for a in alerts]
    assert times == pytest.approx([5.0 + k for k in range(11)])  # in view until t = 15


def test_a_step_that_ends_on_the_circle_alerts() -> None:
    """The contact root of [4.9, 5.0] rounds a hair past 5.0; the survivor is on the circle
    at 5.0 all the same, so that is first sight (not a silent entry, repeated a step later)."""
    s = observer()
    assert sm.step(s, {"s1": WALKER}, 4.9)[1] == []
    (a,) = sm.step(s, {"s1": WALKER}, 5.0)[1]
    assert (a.t, a.t_seen) == (5.0, 5.0)


def test_next_event_is_the_next_thing_step_does() -> None:
    s = observer()
    tracks = {"s1": WALKER}
    assert sm.next_event(s, tracks) == pytest.approx(5.0)  # first contact
    sm.step(s, tracks, 5.0)
    assert sm.next_event(s, tracks) == pytest.approx(6.0)  # repeat, interval 1 s
    assert sm.next_event(s, tracks, interval=2.5) == pytest.approx(7.5)
    sm.step(s, tracks, 15.5)  # it left at 15: in a straight line it never comes back
    assert sm.next_event(s, tracks) == math.inf
    # Nobody in sight, none scheduled: nothing to wake for, whoever walks where.
    assert sm.next_event(observer(radius=0.0), tracks) == math.inf
    assert sm.next_event(observer(), {"s1": stationary((1.0, 1.0))}) == math.inf


def test_a_scheduled_alert_waits_for_its_survivors_truth() -> None:
    s = observer(radius=0.0, alerts=(ScheduledAlert(survivor="s1", t=3.0, bearing_deg=90.0),))
    assert sm.next_event(s, {}) == math.inf  # not heard from s1: its truth will wake us
    assert sm.step(s, {}, 4.0)[1] == []
    assert sm.next_event(s, {"s1": WALKER}) == 4.0  # overdue: at once
    (a,) = sm.step(s, {"s1": WALKER}, 4.0)[1]
    assert (a.t, a.t_seen, a.lkp) == (4.0, 3.0, pytest.approx((13.0, 20.0)))
    assert a.heading == pytest.approx(0.0)  # bearing 90 = east
    assert sm.next_event(s, {"s1": WALKER}) == math.inf
    later = observer(radius=0.0, alerts=(ScheduledAlert(survivor="s1", t=3.0),))
    assert sm.next_event(later, {"s1": WALKER}) == 3.0


def test_waking_only_at_next_event_misses_nothing() -> None:
    """Stepping at the event times alone gives exactly the alerts of also stepping at every
    0.1 s in between: a sleeping observer loses nothing, not even rounding."""
    sched = (ScheduledAlert(survivor="s2", t=2.25), ScheduledAlert(survivor="s1", t=9.0))
    tracks = {
        "s1": WALKER,
        "s2": bounded_linear_track((20.0, 31.0), (0.3, -0.8), 1.0, W, H),  # crosses, slower
        "s3": bounded_linear_track((0.0, 0.0), (0.5, 0.1), 0.0, W, H),  # never comes near
    }
    sleeper = by_events(observer(alerts=sched), tracks, 40.0)
    ticker = by_events(observer(alerts=sched), tracks, 40.0, tuple(k / 10 for k in range(400)))
    assert sleeper == ticker
    assert {a.survivor for a in sleeper} == {"s1", "s2"}
    assert len(sleeper) == 20
