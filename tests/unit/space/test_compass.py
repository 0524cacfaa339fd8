"""Compass bearings and ENU headings: the axes and both round trips."""

from __future__ import annotations

import math

import hypothesis.strategies as st
import pytest
from hypothesis import given, settings

from swarm.space import compass


def test_bearing_axes():
    h0 = compass.heading_from_bearing(0.0)
    assert (math.cos(h0), math.sin(h0)) == pytest.approx((0.0, 1.0), abs=1e-12)  # north = +y
    h90 = compass.heading_from_bearing(90.0)
    assert (math.cos(h90), math.sin(h90)) == pytest.approx((1.0, 0.0), abs=1e-12)  # east = +x
    h180 = compass.heading_from_bearing(180.0)
    assert (math.cos(h180), math.sin(h180)) == pytest.approx((0.0, -1.0), abs=1e-12)
    h270 = compass.heading_from_bearing(270.0)
    assert (math.cos(h270), math.sin(h270)) == pytest.approx((-1.0, 0.0), abs=1e-12)
    assert compass.bearing_from_heading(math.pi / 2) == pytest.approx(0.0)
    assert compass.bearing_from_heading(0.0) == pytest.approx(90.0)
    assert compass.bearing_from_heading(math.pi) == pytest.approx(270.0)
    assert compass.bearing_from_heading(-math.pi / 2) == pytest.approx(180.0)
    assert compass.bearing_from_heading(math.radians(-45.0)) == pytest.approx(135.0)  # south-east


def _circ_deg(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


@settings(derandomize=True, max_examples=500)
@given(st.floats(0.0, 360.0, exclude_max=True, allow_nan=False))
def test_bearing_round_trip(b):
    h = compass.heading_from_bearing(b)
    assert -math.pi <= h <= math.pi
    back = compass.bearing_from_heading(h)
    assert 0.0 <= back < 360.0
    assert _circ_deg(back, b) <= 1e-9


@settings(derandomize=True, max_examples=500)
@given(st.floats(-20.0, 20.0, allow_nan=False))
def test_heading_round_trip(h):
    b = compass.bearing_from_heading(h)
    assert 0.0 <= b < 360.0
    h2 = compass.heading_from_bearing(b)
    d = (h2 - h + math.pi) % (2 * math.pi) - math.pi
    assert abs(d) <= 1e-9
