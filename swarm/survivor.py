"""A survivor's motion: straight at its bearing and speed, stopping at the area's boundary."""

from __future__ import annotations

import math

from schemas.messages import SurvivorState
from schemas.scenario import SurvivorSpec
from swarm.motion import Track, bounded_linear_track


def velocity(bearing_deg: float, speed: float) -> tuple[float, float]:
    """ENU velocity for a compass bearing (0 = north, 90 = east)."""
    b = math.radians(bearing_deg)
    return (speed * math.sin(b), speed * math.cos(b))


def track(spec: SurvivorSpec, width: float, height: float, t0: float = 0.0) -> Track:
    """The survivor's whole path from `t0`."""
    return bounded_linear_track(
        spec.start, velocity(spec.bearing_deg, spec.speed), t0, width, height
    )


def track_from_state(state: SurvivorState, width: float, height: float) -> Track:
    """Dead-reckon a survivor from its last published state, as receivers do."""
    return bounded_linear_track(state.position, state.velocity, state.t, width, height)


def state_at(survivor_id: str, path: Track, t: float) -> SurvivorState:
    """The message a survivor publishes at time t."""
    x, y = path.at(t)
    return SurvivorState(survivor=survivor_id, t=t, position=(x, y), velocity=path.velocity(t))


def changed_between(path: Track, t0: float, t1: float) -> bool:
    """Whether the survivor's velocity changed in (t0, t1], e.g. it reached the boundary."""
    return path.next_break(t0) <= t1
