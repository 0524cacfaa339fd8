"""Compass bearings (0 = north, 90 = east, as scenarios and observers give them) and ENU
headings (radians counter-clockwise from +x, as messages carry them)."""

from __future__ import annotations

import math


def heading_from_bearing(bearing_deg: float) -> float:
    """Compass bearing (0 = north, 90 = east) to ENU heading (radians CCW from +x)."""
    return math.atan2(math.cos(math.radians(bearing_deg)), math.sin(math.radians(bearing_deg)))


def bearing_from_heading(heading: float) -> float:
    """ENU heading (radians CCW from +x) to compass bearing in [0, 360)."""
    return (90.0 - math.degrees(heading)) % 360.0
