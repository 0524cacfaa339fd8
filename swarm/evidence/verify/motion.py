"""Physically possible motion: no UAV or survivor faster than its speed, or off the area."""

from __future__ import annotations

import math
from collections.abc import Sequence

from schemas.messages import Pose, SurvivorState
from schemas.scenario import UavSpec
from swarm.evidence.verify.common import Facts, Result, Violation, ev, pt


def check_motion(f: Facts) -> Result:
    """Consecutive poses within a UAV's speed (a respawn starts again at home); survivors
    within theirs, and inside the area."""
    out: list[Violation] = []
    n = 0
    for uid, poses in f.poses.items():
        spec = f.specs.get(uid)
        if spec is None:
            continue
        k, found = _uav_steps(f, uid, spec, poses)
        n += k
        out += found
        k, found = _uav_outside(f, uid, poses)
        n += k
        out += found
    for sid, states in f.truth.items():
        if sid not in f.speeds:
            continue
        k, found = _survivor_motion(f, sid, states)
        n += k
        out += found
    return n, out, 0


def _uav_steps(
    f: Facts, uid: str, spec: UavSpec, poses: Sequence[Pose]
) -> tuple[int, list[Violation]]:
    """Each step between consecutive poses within the UAV's speed; a step over a kill's
    respawn is judged from home instead (the UAV starts again there)."""
    b = f.bounds
    out: list[Violation] = []
    n = 0
    vmax = spec.speed * (1 + b.speed_tolerance)
    kills = [x for x in f.faults if x.agent == uid and x.kind == "kill"]
    for p, q in zip(poses, poses[1:], strict=False):
        n += 1
        dt = q.t - p.t
        d = math.hypot(q.x - p.x, q.y - p.y)
        if dt >= 0.1:
            f.note("uav_speed_ratio", d / (spec.speed * dt))
        reborn = next((k for k in kills if p.t <= k.t1 <= q.t), None)
        if reborn is not None:
            home = math.hypot(q.x - spec.home[0], q.y - spec.home[1])
            if home > vmax * (q.t - reborn.t1) + b.position_m:
                out.append(
                    Violation(
                        "motion",
                        uid,
                        q.t,
                        f"respawned {home:.2f} m from home {spec.home}",
                        [ev(p), ev(q)],
                    )
                )
            continue
        if d > vmax * dt + b.position_m:
            speed = d / dt if dt > 0 else math.inf
            why = f"moved {d:.2f} m in {dt:.3f} s ({speed:.2f} m/s > speed {spec.speed:g} m/s)"
            out.append(Violation("motion", uid, q.t, why, [ev(p), ev(q)]))
    return n, out


def _uav_outside(f: Facts, uid: str, poses: Sequence[Pose]) -> tuple[int, list[Violation]]:
    """Each pose outside the area (only those count as judged cases)."""
    env = f.scenario.environment
    tol = f.bounds.position_m
    out = [
        Violation("motion", uid, q.t, f"outside the area at ({q.x:.2f}, {q.y:.2f})", [ev(q)])
        for q in poses
        if not _inside(q.x, q.y, env.width, env.height, tol)
    ]
    return len(out), out


def _survivor_motion(
    f: Facts, sid: str, states: Sequence[SurvivorState]
) -> tuple[int, list[Violation]]:
    """Each state of a survivor within its speed and inside the area, and each step between
    two states within its speed."""
    b = f.bounds
    env = f.scenario.environment
    speed = f.speeds[sid]
    vmax = speed * (1 + b.speed_tolerance)
    out: list[Violation] = []
    n = 0
    for s in states:
        n += 1
        v = math.hypot(*s.velocity)
        if v > vmax + 1e-9:
            out.append(
                Violation("motion", sid, s.t, f"velocity {v:.3f} m/s > speed {speed:g}", [ev(s)])
            )
        if not _inside(*s.position, env.width, env.height, b.position_m):
            out.append(
                Violation("motion", sid, s.t, f"outside the area at {pt(s.position)}", [ev(s)])
            )
    for s0, s1 in zip(states, states[1:], strict=False):
        n += 1
        dt = s1.t - s0.t
        d = math.dist(s0.position, s1.position)
        if d > vmax * dt + b.position_m:
            out.append(
                Violation(
                    "motion",
                    sid,
                    s1.t,
                    f"moved {d:.2f} m in {dt:.3f} s (speed {speed:g} m/s)",
                    [ev(s0), ev(s1)],
                )
            )
    return n, out


def _inside(x: float, y: float, w: float, h: float, tol: float) -> bool:
    """(x, y) inside the w x h area, `tol` metres of slack on every side."""
    return -tol <= x <= w + tol and -tol <= y <= h + tol
