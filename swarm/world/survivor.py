"""A survivor's motion: straight at its bearing and speed, or a heading random walk, stopping
for good at the area's boundary; and the bounds of that motion a planner may assume."""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from schemas.messages import SurvivorState
from schemas.scenario import Scenario, SurvivorSpec
from swarm.space.motion import Point, Track, bounded_linear_track


def velocity(bearing_deg: float, speed: float) -> tuple[float, float]:
    """ENU velocity for a compass bearing (0 = north, 90 = east)."""
    b = math.radians(bearing_deg)
    return (speed * math.sin(b), speed * math.cos(b))


def walk_rng(seed: int, survivor_id: str) -> random.Random:
    """The generator of a survivor's turns: one per (scenario seed, survivor id), the same in
    every process (a string seed is hashed with SHA-512, not with Python's salted hash)."""
    return random.Random(f"survivor-walk/{seed}/{survivor_id}")


def track(
    spec: SurvivorSpec,
    width: float,
    height: float,
    t0: float = 0.0,
    *,
    seed: int = 0,
    horizon: float = math.inf,
) -> Track:
    """The survivor's whole path from `t0`.

    With `turn_deg` = 0 a straight line at `bearing_deg` to the boundary. Otherwise straight
    legs of `turn_every` s from `t0`; at each turn the bearing changes by a normal draw of
    std `turn_deg` from `walk_rng(seed, spec.id)`. Turns come up to `horizon` (sim time; the
    scenario's timeout is what every caller passes), after it the survivor walks straight
    on. It stops for good where it first reaches the boundary. A later horizon only adds
    turns after the earlier one: the path up to the earlier horizon is the same.
    """
    if spec.turn_deg == 0 or spec.speed == 0:
        return bounded_linear_track(
            spec.start, velocity(spec.bearing_deg, spec.speed), t0, width, height
        )
    if not math.isfinite(horizon):
        raise ValueError(f"survivor {spec.id!r} turns: its track needs a finite horizon")
    rng = walk_rng(seed, spec.id)
    times: list[float] = [float(t0)]
    points: list[Point] = [(float(spec.start[0]), float(spec.start[1]))]
    bearing = spec.bearing_deg
    k = 0
    while True:
        t, (x, y) = times[-1], points[-1]
        vx, vy = velocity(bearing, spec.speed)
        leg = bounded_linear_track((x, y), (vx, vy), t, width, height)
        k += 1
        t_turn = t0 + k * spec.turn_every
        if t_turn >= horizon or leg.t_end <= t_turn:  # no more turns, or the edge first
            if leg.t_end > t:
                times.append(leg.t_end)
                points.append(leg.points[-1])
            break
        dt = t_turn - t
        # Inside the area by construction; the clamp only keeps round-off from leaving it.
        times.append(t_turn)
        points.append((min(max(x + vx * dt, 0.0), width), min(max(y + vy * dt, 0.0), height)))
        bearing = (bearing + rng.gauss(0.0, spec.turn_deg)) % 360.0
    return Track(tuple(times), tuple(points))


def tracks(scenario: Scenario, horizon: float | None = None) -> dict[str, Track]:
    """Every survivor's path, as every process of the mission builds it: seeded by the
    scenario's seed, turning up to `horizon` (default: the scenario's timeout)."""
    env = scenario.environment
    h = scenario.timeout if horizon is None else horizon
    return {
        v.id: track(v, env.width, env.height, seed=scenario.seed, horizon=h)
        for v in scenario.survivors
    }


def track_from_state(state: SurvivorState, width: float, height: float) -> Track:
    """Dead-reckon a survivor from its last published state, as receivers do."""
    return bounded_linear_track(state.position, state.velocity, state.t, width, height)


def state_at(survivor_id: str, path: Track, t: float) -> SurvivorState:
    """The message a survivor publishes at time t."""
    x, y = path.at(t)
    return SurvivorState(survivor=survivor_id, t=t, position=(x, y), velocity=path.velocity(t))


def changed_between(path: Track, t0: float, t1: float) -> bool:
    """Whether the survivor's velocity changed in (t0, t1]: it turned or reached the boundary."""
    return path.next_break(t0) <= t1


def region_crossings(path: Track, side: float) -> list[float]:
    """When the survivor crosses a line of the truth regions' grid (`side` m apart; none
    for an infinite side), in order: it then says its state in the new region."""
    if not math.isfinite(side):
        return []
    out: list[float] = []
    ts, ps = path.times, path.points
    for k in range(len(ts) - 1):
        ta, tb, pa, pb = ts[k], ts[k + 1], ps[k], ps[k + 1]
        for a, b in ((pa[0], pb[0]), (pa[1], pb[1])):
            if a == b:
                continue
            lo, hi = sorted((math.floor(a / side), math.floor(b / side)))
            out += [ta + (n * side - a) / (b - a) * (tb - ta) for n in range(lo + 1, hi + 1)]
    return sorted(out)


# A survivor with every default: what a Monte-Carlo draw starts from when none is listed.
_DEFAULT = SurvivorSpec(id="s1", start=(0.0, 0.0), bearing_deg=0.0, speed=0.0)


@dataclass(frozen=True)
class SurvivorModel:
    """What a planner may assume of every survivor of a scenario, without its truth.

    `speed_max`, m/s: no survivor is faster (0 when there are none). `turn_deg`: the
    largest heading-change std per turn, deg (0: every survivor walks straight).
    `turn_every`: the shortest leg between turns, s, over the survivors that turn (the
    default leg, 10 s, when none does).
    """

    speed_max: float
    turn_deg: float
    turn_every: float


def model_of(scenario: Scenario) -> SurvivorModel:
    """The bounds of the scenario's survivor motion.

    Over the survivors listed and, with a `[montecarlo]` table, over what a trial may draw
    (every `survivor_speeds` entry, its turn settings), so that a Monte-Carlo trial's UAVs
    learn nothing of the drawn truth from it.
    """
    speeds = [v.speed for v in scenario.survivors]
    turns = [(v.turn_deg, v.turn_every) for v in scenario.survivors]
    mc = scenario.montecarlo
    if mc is not None:
        speeds += mc.survivor_speeds
        if mc.survivor_turn_deg is not None or mc.survivor_turn_every is not None:
            # What a draw gives every survivor: the table's settings where given.
            for v in scenario.survivors or [_DEFAULT]:
                turns.append(
                    (
                        v.turn_deg if mc.survivor_turn_deg is None else mc.survivor_turn_deg,
                        v.turn_every if mc.survivor_turn_every is None else mc.survivor_turn_every,
                    )
                )
    turning = [(d, e) for d, e in turns if d > 0]
    return SurvivorModel(
        speed_max=max(speeds, default=0.0),
        turn_deg=max((d for d, _ in turning), default=0.0),
        turn_every=min((e for _, e in turning), default=_DEFAULT.turn_every),
    )
