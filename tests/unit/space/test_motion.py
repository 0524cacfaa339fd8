"""Computed motion: tracks as pure functions of t, analytic closest approach and first contact."""

from __future__ import annotations

import math
from itertools import pairwise

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import given, settings

from swarm.space import motion
from swarm.space.motion import (
    Track,
    bounded_linear_track,
    closest_approach,
    first_contact,
    plan_track,
    stationary,
)

coord = st.floats(-50.0, 50.0, allow_nan=False)
point = st.tuples(coord, coord)


# --------------------------------------------------------------------------- plan_track


@settings(derandomize=True, max_examples=300, deadline=None)
@given(
    point,
    st.floats(-100.0, 100.0, allow_nan=False),
    st.lists(point, min_size=0, max_size=8),
    st.floats(0.05, 20.0, allow_nan=False),
)
def test_plan_track_reaches_each_waypoint_on_time(start, t_start, waypoints, speed):
    tr = plan_track(start, t_start, waypoints, speed)
    assert np.all(np.diff(tr.times) > 0)
    assert tr.at(t_start) == pytest.approx(start, abs=1e-9)
    assert tr.at(t_start - 5.0) == pytest.approx(start, abs=1e-9)  # before: at the start
    dist = 0.0
    prev = start
    for wp in waypoints:
        dist += math.dist(prev, wp)
        prev = wp
        t = t_start + dist / speed
        assert tr.at(t) == pytest.approx(wp, abs=1e-6)
    assert tr.t_end == pytest.approx(t_start + dist / speed, rel=1e-9, abs=1e-9)
    end = waypoints[-1] if waypoints else start
    assert tr.at(tr.t_end + 100.0) == pytest.approx(end, abs=1e-9)  # then hold
    # constant speed: between breakpoints the track moves at `speed`
    if len(tr.times) > 1:
        k = len(tr.times) // 2
        tm = 0.5 * (tr.times[k - 1] + tr.times[k])
        assert math.hypot(*tr.velocity(tm)) == pytest.approx(speed, rel=1e-6)


def test_plan_track_explicit():
    tr = plan_track((0.0, 0.0), 10.0, [(3.0, 4.0), (3.0, 4.0), (3.0, 0.0)], 2.0)
    assert tr.at(10.0 + 2.5) == pytest.approx((3.0, 4.0))
    assert tr.at(10.0 + 1.25) == pytest.approx((1.5, 2.0))
    assert tr.at(10.0 + 4.5) == pytest.approx((3.0, 0.0))
    assert tr.t_end == pytest.approx(14.5)
    assert tr.velocity(11.0) == pytest.approx((1.2, 1.6))
    assert tr.velocity(20.0) == (0.0, 0.0)
    assert tr.heading(13.0) == pytest.approx(-math.pi / 2)
    assert tr.heading(30.0) == pytest.approx(-math.pi / 2)  # stopped: last direction


# --------------------------------------------------------------------------- bounded_linear_track


@settings(derandomize=True, max_examples=400, deadline=None)
@given(
    st.floats(1.0, 100.0, allow_nan=False),
    st.floats(1.0, 100.0, allow_nan=False),
    st.floats(0.0, 1.0),
    st.floats(0.0, 1.0),
    st.floats(0.0, 360.0, exclude_max=True),
    st.one_of(st.just(0.0), st.floats(1e-6, 5.0)),  # not subnormal: t_hit would overflow
    st.floats(-10.0, 10.0),
)
def test_bounded_linear_track_stops_at_boundary(w, h, fx, fy, angle, speed, t0):
    start = (fx * w, fy * h)
    v = (speed * math.cos(math.radians(angle)), speed * math.sin(math.radians(angle)))
    tr = bounded_linear_track(start, v, t0, w, h)
    assert tr.at(t0) == pytest.approx(start, abs=1e-9)
    end = tr.at(tr.t_end + 1.0)
    x, y = end
    assert -1e-9 <= x <= w + 1e-9 and -1e-9 <= y <= h + 1e-9
    if speed == 0.0:
        assert end == pytest.approx(start, abs=1e-12)
        return
    # straight-line motion until the stop, and the stop is on the boundary (or it started there
    # heading out)
    on_edge = min(abs(x), abs(x - w), abs(y), abs(y - h)) <= 1e-6 * max(w, h)
    assert on_edge
    t_stop = tr.t_end
    for s in np.linspace(0.0, 1.0, 11):
        t = t0 + s * (t_stop - t0)
        assert tr.at(t) == pytest.approx(
            (start[0] + v[0] * (t - t0), start[1] + v[1] * (t - t0)), abs=1e-6
        )
        px, py = tr.at(t)
        assert -1e-9 <= px <= w + 1e-9 and -1e-9 <= py <= h + 1e-9
    # stays stopped
    assert tr.at(t_stop + 10.0) == pytest.approx(end, abs=1e-9)


def test_bounded_linear_track_explicit():
    tr = bounded_linear_track((5.0, 5.0), (1.0, 0.5), 2.0, 10.0, 20.0)
    assert tr.t_end == pytest.approx(7.0)
    assert tr.at(100.0) == pytest.approx((10.0, 7.5))
    tr = bounded_linear_track((5.0, 5.0), (0.0, -2.0), 0.0, 10.0, 20.0)
    assert tr.at(100.0) == pytest.approx((5.0, 0.0))
    tr = bounded_linear_track((0.0, 5.0), (-1.0, 0.0), 0.0, 10.0, 20.0)  # on the edge, heading out
    assert tr.at(100.0) == pytest.approx((0.0, 5.0))


# --------------------------------------------------------------------------- contact


@st.composite
def track(draw: st.DrawFn) -> Track:
    kind = draw(st.sampled_from(["plan", "raw", "still"]))
    if kind == "still":
        return stationary(draw(point))
    if kind == "plan":
        return plan_track(
            draw(point),
            draw(st.floats(-5.0, 5.0)),
            draw(st.lists(point, min_size=1, max_size=5)),
            draw(st.floats(0.5, 30.0)),
        )
    n = draw(st.integers(1, 6))
    gaps = draw(st.lists(st.floats(0.01, 5.0), min_size=n - 1, max_size=n - 1))
    t_first = draw(st.floats(-5.0, 5.0))
    times = t_first + np.concatenate([[0.0], np.cumsum(gaps)])
    pts = draw(st.lists(point, min_size=n, max_size=n))
    return Track(tuple(times.tolist()), tuple(pts))


contact_case = st.tuples(
    track(),
    track(),
    st.floats(-6.0, 10.0),
    st.floats(0.0, 15.0),
    st.floats(0.01, 30.0),
)

N_SAMPLES = 2000


def _dist(a: Track, b: Track, ts: np.ndarray) -> np.ndarray:
    return np.hypot(*(a.at_many(ts) - b.at_many(ts)).T)


@settings(derandomize=True, max_examples=500, deadline=None)
@given(contact_case)
def test_contact_never_misses_what_sampling_finds(case):
    a, b, t0, length, r = case
    t1 = t0 + length
    ts = np.linspace(t0, t1, N_SAMPLES)
    d = _dist(a, b, ts)

    tc, dc = closest_approach(a, b, t0, t1)
    assert t0 - 1e-9 <= tc <= t1 + 1e-9
    assert dc <= d.min() + 1e-9
    # and the reported distance is real
    assert _dist(a, b, np.array([tc]))[0] == pytest.approx(dc, abs=1e-6)

    fc = first_contact(a, b, t0, t1, r)
    hits = np.nonzero(d <= r)[0]
    if len(hits):
        assert fc is not None, f"sampling found d={d[hits[0]]} <= {r} at t={ts[hits[0]]}"
        assert fc <= ts[hits[0]] + 1e-9
    if fc is not None:
        assert t0 - 1e-9 <= fc <= t1 + 1e-9
        assert _dist(a, b, np.array([fc]))[0] <= r + 1e-6
        assert dc <= r + 1e-6
    else:
        assert dc > r - 1e-6


@settings(derandomize=True, max_examples=400, deadline=None)
@given(contact_case, st.lists(st.floats(0.001, 1.0), min_size=1, max_size=12))
def test_first_contact_same_for_any_step_size(case, steps):
    """Checking consecutive sub-intervals of arbitrary sizes finds the same first contact."""
    a, b, t0, length, r = case
    t1 = t0 + length
    whole = first_contact(a, b, t0, t1, r)
    cuts = np.cumsum(steps) / sum(steps)
    bounds = [t0] + [t0 + float(c) * length for c in cuts[:-1]] + [t1]
    stepped = None
    for lo, hi in pairwise(bounds):
        stepped = first_contact(a, b, lo, hi, r)
        if stepped is not None:
            break
    if whole is None:
        assert stepped is None
    else:
        assert stepped is not None
        assert stepped == pytest.approx(whole, abs=1e-6)


def test_contact_explicit_crossing_between_ticks():
    """Two fast tracks cross between the ends of the interval: found, at the right time."""
    a = plan_track((-100.0, 0.0), 0.0, [(100.0, 0.0)], 100.0)  # crosses x=0 at t=1
    b = stationary((0.0, 0.5))
    # the endpoints are 100 m away; sampling the ends only would miss it
    assert first_contact(a, b, 0.0, 2.0, 1.0) == pytest.approx(1.0 - math.sqrt(0.75) / 100.0)
    t, d = closest_approach(a, b, 0.0, 2.0)
    assert t == pytest.approx(1.0)
    assert d == pytest.approx(0.5)
    assert first_contact(a, b, 0.0, 2.0, 0.4) is None
    # already in contact at t0
    assert first_contact(a, b, 1.0, 2.0, 1.0) == 1.0
    # empty and point intervals
    assert first_contact(a, b, 2.0, 1.0, 1.0) is None
    assert first_contact(a, b, 1.0, 1.0, 1.0) == 1.0
    assert first_contact(a, b, 0.0, 0.0, 1.0) is None


@settings(derandomize=True, max_examples=300, deadline=None)
@given(
    st.lists(point, min_size=20, max_size=400),
    point,
    st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0)),
    st.floats(0.0, 50.0),
    st.floats(0.0, 400.0),
    st.floats(0.1, 8.0),
)
def test_first_contact_in_chunks_is_one_pass(waypoints, start, velocity, t0, length, r):
    """A long plan is searched for contact in growing chunks of its legs: the same pieces,
    so the very same first contact (or none) as one pass over them all."""
    a = plan_track(waypoints[0], 0.0, waypoints[1:], 7.0)
    b = bounded_linear_track(start, velocity, 3.0, 50.0, 50.0)
    t1 = t0 + length
    assert motion._first_contact_chunks(a, b, t0, t1, r * r) == motion._first_contact_many(
        a, b, t0, t1, r * r
    )
