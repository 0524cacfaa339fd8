"""Table 2's speed dependence: which assumption would make our T_W depend on the survivor's speed.

The paper's T_W (WBE time to find) falls from 173 s to 63 s (18 x 18 m) and from 213 s to
66 s (20 x 20 m) when the survivor slows from 0.6 to 0.3 m/s. Ours (`launch/table2_*.toml`)
is 204 s and 247 s at both speeds: the survivor reaches the area's corner and stops there
before the UAV gets to it. Each setup below varies one assumption of those files over a
sweep and runs the four Table 2 cases (both sizes, both speeds) on the event-driven engine
(`swarm.sim.events`). T_W is counted from t = 0 (where the setup moves the alert, the time
from the alert is kept too). Writes `bench/results/table2_speed.json` and prints, per setup,
the sweep point nearest the paper.

Two setups need survivor motions that no scenario option expresses: a survivor that waits at
its start until `walk_at` (for an alert that comes later, or a walk that starts after the
alert), and one that walks on past the area's edge. The script swaps `swarm.world.survivor.track`
and the `bounded_linear_track` it and `track_from_state` use for those runs, so the truth the
engine publishes and every UAV's dead reckoning agree. No scenario option was added for them:
neither reproduces the paper's numbers.

    .venv/bin/python -m bench.table2_speed [--out bench/results]
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from unittest import mock

import msgspec

from bench.results_file import show, stamp, write
from schemas.scenario import Scenario, SurvivorSpec
from swarm.mission.scenario import parse
from swarm.sim import events, mission
from swarm.space.motion import Track, bounded_linear_track
from swarm.world import survivor as survivor_sm

ROOT = Path(__file__).resolve().parents[1]

# (size m, survivor speed m/s) -> the paper's T_W, s (Table 2, .tex lines 138-141)
PAPER = {(18, 0.6): 173.0, (20, 0.6): 213.0, (18, 0.3): 63.0, (20, 0.3): 66.0}
CASES = list(PAPER)
# The UAV speed of the launch files, and the one at which our T_W matches the paper's
# 0.6 m/s column (found by the `uav_speed` sweep: the survivor waits at the corner there).
LAUNCH_UAV_SPEED = 0.5
UAV_SPEEDS = (LAUNCH_UAV_SPEED, 0.59)
# "Reproduces": every case within 15 % of the paper and T_W(0.6) / T_W(0.3) > 2 at both sizes.
TOLERANCE = 0.15
BEARING = 135.0  # south-east, the launch files' and the paper's Fig. 3 heading
SQRT2 = math.sqrt(2.0)


def key(case: tuple[int, float]) -> str:
    return f"{case[0]}m/{case[1]}"


def base(case: tuple[int, float]) -> Scenario:
    size, speed = case
    stem = f"table2_{size}m_v0{round(speed * 10)}"
    return parse((ROOT / "launch" / f"{stem}.toml").read_bytes(), stem)


def lkp(sc: Scenario) -> tuple[float, float]:
    return sc.survivors[0].start


# ----------------------------------------------------------------- survivor motions


def _walk_later(walk_at: float) -> Callable[..., Track]:
    """`survivor.track` for a survivor that stands at its start until `walk_at`, then walks."""

    def track(
        spec: SurvivorSpec, width: float, height: float, t0: float = 0.0, **_: object
    ) -> Track:  # the Table 2 survivors walk straight: no seed or horizon needed
        v = survivor_sm.velocity(spec.bearing_deg, spec.speed)
        walk = survivor_sm.bounded_linear_track(spec.start, v, t0 + walk_at, width, height)
        if walk_at <= 0.0:
            return walk
        # A breakpoint at the walk's start, so the engine publishes the new velocity then.
        return Track((t0, *walk.times), (walk.points[0], *walk.points))

    return track


def _unbounded(
    start: tuple[float, float],
    velocity: tuple[float, float],
    t0: float,
    width: float,
    height: float,
) -> Track:
    """`bounded_linear_track` without the boundary: the survivor walks on out of the area."""
    far = 1e6
    x, y = start
    if velocity == (0.0, 0.0):
        return Track((float(t0),), ((float(x), float(y)),))
    end = (x + velocity[0] * far, y + velocity[1] * far)
    return Track((float(t0), t0 + far), ((float(x), float(y)), end))


@contextmanager
def motion(walk_at: float = 0.0, stop_at_edge: bool = True) -> Iterator[None]:
    """Run the engine with a survivor that waits until `walk_at` and/or ignores the edge."""
    with (
        mock.patch.object(survivor_sm, "track", _walk_later(walk_at)),
        mock.patch.object(
            survivor_sm,
            "bounded_linear_track",
            bounded_linear_track if stop_at_edge else _unbounded,
        ),
    ):
        yield


# ----------------------------------------------------------------- one setup point


@dataclass(frozen=True)
class Variant:
    """How one sweep point changes a Table 2 case."""

    uav_speed: float | None = None
    home_fraction: float | None = None  # of the way from (0, 0) to the LKP
    home: tuple[float, float] | None = None
    radius: float | None = None  # ground detection radius, m (default h tan(FOV/2) = 0.83)
    survivor_speed_factor: float = 1.0
    survivor_start: tuple[float, float] | None = None  # the LKP too: the observer stands there
    alert_t: float = 0.0
    walk_at: float = 0.0  # the survivor waits at its start until then
    stop_at_edge: bool = True


def scenario_for(case: tuple[int, float], var: Variant) -> Scenario:
    sc = base(case)
    uav = sc.uavs[0]
    changes: dict[str, Any] = {}
    if var.uav_speed is not None:
        changes["speed"] = var.uav_speed
    if var.home_fraction is not None:
        cx, cy = lkp(sc)
        changes["home"] = (cx * var.home_fraction, cy * var.home_fraction)
    if var.home is not None:
        changes["home"] = var.home
    if var.radius is not None:
        changes["footprint_m"] = var.radius * SQRT2  # the square whose outer circle it is
    surv = msgspec.structs.replace(
        sc.survivors[0], speed=sc.survivors[0].speed * var.survivor_speed_factor
    )
    obs = sc.observers[0]
    if var.survivor_start is not None:
        surv = msgspec.structs.replace(surv, start=var.survivor_start)
        obs = msgspec.structs.replace(obs, position=var.survivor_start)
    # The bearing is given: a survivor still waiting for its walk has no velocity to read it from.
    alert = msgspec.structs.replace(obs.alerts[0], t=var.alert_t, bearing_deg=BEARING)
    return msgspec.structs.replace(
        sc,
        uavs=[msgspec.structs.replace(uav, **changes)],
        survivors=[surv],
        observers=[msgspec.structs.replace(obs, alerts=[alert])],
    )


def _fin(t: float) -> float | None:
    return round(t, 1) if math.isfinite(t) else None


def run_point(var: Variant) -> dict[str, Any]:
    """T_W of the four cases for one sweep point, and how near the paper it comes."""
    tw: dict[str, float | None] = {}
    from_alert: dict[str, float | None] = {}
    with motion(var.walk_at, var.stop_at_edge):
        for case in CASES:
            t = events.run(scenario_for(case, var)).time_to_find("s1")
            tw[key(case)] = _fin(t)
            from_alert[key(case)] = _fin(t - var.alert_t)
    return {"T_W": tw, "T_W_from_alert": from_alert if var.alert_t > 0 else None, **judge(tw)}


def judge(tw: dict[str, float | None]) -> dict[str, Any]:
    """Per size T_W(0.6)/T_W(0.3); the worst |ln(ours/paper)|; whether it reproduces."""
    ratio = {}
    for size in (18, 20):
        fast, slow = tw[key((size, 0.6))], tw[key((size, 0.3))]
        ratio[f"{size}m"] = round(fast / slow, 2) if fast is not None and slow else None
    logs = [
        abs(math.log(t / PAPER[c])) if t is not None and t > 0 else math.inf
        for c in CASES
        for t in [tw[key(c)]]
    ]
    worst = max(logs)
    reproduces = worst <= math.log(1.0 + TOLERANCE) and all(
        r is not None and r > 2.0 for r in ratio.values()
    )
    return {
        "speed_ratio": ratio,
        "worst_log_error": round(worst, 3) if math.isfinite(worst) else None,
        "reproduces": reproduces,
    }


# ----------------------------------------------------------------- the setups


def _sweep(
    name: str,
    varies: str,
    values: list[Any],
    make: Callable[[Any, float], Variant],
    speeds: tuple[float, ...] = UAV_SPEEDS,
    note: str = "",
    keep_points: bool = True,
) -> dict[str, Any]:
    """One setup: `make(value, uav_speed)` for every value, at each UAV speed in `speeds`."""
    points = []
    for u in speeds:
        for v in values:
            var = make(v, u)
            speed = var.uav_speed if var.uav_speed is not None else LAUNCH_UAV_SPEED
            points.append({"uav_speed": speed, varies: v, **run_point(var)})
    return {"setup": name, "varies": varies, "note": note, "points": points, "keep": keep_points}


def setups() -> list[dict[str, Any]]:
    out = [
        _sweep(
            "baseline",
            "none",
            [None],
            lambda _v, u: Variant(uav_speed=u),
            note="launch/table2_*.toml as they are (0.5 m/s), and at 0.59 m/s",
        ),
        _sweep(
            "uav_speed",
            "uav_speed_m_s",
            [0.4, 0.5, 0.55, 0.59, 0.65, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.5, 3.0],
            lambda v, _u: Variant(uav_speed=v),
            speeds=(LAUNCH_UAV_SPEED,),
            note="the UAV's constant speed",
        ),
        _sweep(
            "uav_start",
            "home_fraction_to_lkp",
            [0.0, 0.25, 0.5, 0.75, 0.85, 0.9, 0.95],
            lambda v, u: Variant(uav_speed=u, home_fraction=v),
            note="UAV home on the line from (0, 0) to the LKP (0: the launch files, 1: the LKP)",
        ),
        _sweep(
            "uav_start_lattice",
            "home",
            [(float(x), float(y)) for x in range(0, 19, 3) for y in range(0, 19, 3)],
            lambda v, u: Variant(uav_speed=u, home=v),
            note="UAV home anywhere on a 3 m lattice over the area",
            keep_points=False,
        ),
        _sweep(
            "survivor_start_lattice",
            "start",
            [(float(x), float(y)) for x in range(0, 19, 3) for y in range(0, 19, 3)],
            lambda v, u: Variant(uav_speed=u, survivor_start=v),
            note="the survivor (and the observer, so the LKP) anywhere on a 3 m lattice, "
            "heading south-east; the UAV at (0, 0)",
            keep_points=False,
        ),
        _sweep(
            "alert_time",
            "alert_t_s",
            [0.0, 20.0, 40.0, 60.0, 80.0, 100.0, 120.0, 160.0, 200.0, 240.0, 280.0],
            lambda v, u: Variant(uav_speed=u, alert_t=v, walk_at=v),
            note="the UAV sweeps (lawnmower) from t = 0; the survivor waits at the LKP until the "
            "alert at t, then walks (the paper's Fig. 1 story, .tex line 70)",
        ),
        _sweep(
            "alert_time_walking",
            "alert_t_s",
            [0.0, 10.0, 20.0, 30.0, 40.0, 60.0, 100.0, 200.0],
            lambda v, u: Variant(uav_speed=u, alert_t=v),
            note="the UAV sweeps from t = 0; the survivor walks from t = 0 and the alert at t "
            "reports where it is then",
        ),
        _sweep(
            "walk_delay",
            "walk_at_s",
            [0.0, 5.0, 10.0, 15.0, 18.0, 20.0, 22.0, 24.0, 26.0, 28.0, 30.0],
            lambda v, u: Variant(uav_speed=u, walk_at=v),
            note="alert at t = 0; the survivor starts walking at t (the UAV reaches the LKP at "
            "25.5 / 28.3 s at 0.5 m/s, 21.6 / 24.0 s at 0.59 m/s)",
        ),
        _sweep(
            "edge",
            "at_edge",
            ["stop", "walk_on"],
            lambda v, u: Variant(uav_speed=u, stop_at_edge=v == "stop"),
            note="the survivor stops at the area's edge (ours) or walks on out of it",
        ),
        _sweep(
            "detection_radius",
            "radius_m",
            [0.83, 1.0, 1.5, 2.0, 3.0, 4.0],
            lambda v, u: Variant(uav_speed=u, radius=v),
            note="ground detection radius (ours: 2 m x tan 22.5 deg = 0.83 m)",
        ),
        _sweep(
            "uav_speed_and_radius",
            "uav_speed_m_s_radius_m",
            [(u, r) for r in (2.0, 4.0) for u in (0.4, 0.5, 0.59, 0.75, 1.0, 1.25, 1.5, 2.0)],
            lambda v, _u: Variant(uav_speed=v[0], radius=v[1]),
            speeds=(LAUNCH_UAV_SPEED,),
            note="the UAV's speed and its detection radius together",
        ),
        _sweep(
            "survivor_speed_factor",
            "factor",
            [1.0, 0.5, 0.4, *(round(0.37 - 0.005 * k, 3) for k in range(9)), 0.3, 0.25, 0.2],
            lambda v, u: Variant(uav_speed=u, survivor_speed_factor=v),
            speeds=(0.59,),
            note="not a paper assumption: how slow both survivors would have to walk for the "
            "0.3 m/s one to be caught on its way",
        ),
        _sweep(
            "repo_defaults",
            "uav_speed_m_s",
            [0.5, 0.59, 0.75, 1.0, 1.25, 1.5, 2.0],
            lambda v, _u: Variant(uav_speed=v, radius=4.0, survivor_speed_factor=SQRT2),
            speeds=(LAUNCH_UAV_SPEED,),
            note="what a stored version of the authors' code does (not the paper): detection "
            "within 4 m, and the survivor stepping its speed along x and along y each second "
            "(sqrt 2 faster on a diagonal); it also waits until the alert, as here at t = 0",
        ),
    ]
    out.append(speed_plus_offset(out[1]))
    return out


def speed_plus_offset(speed_setup: dict[str, Any]) -> dict[str, Any]:
    """The `uav_speed` points plus the one constant c (take-off, a sweep before the alert)
    that brings all four nearest the paper: c minimises the worst |ln(ours/paper)|."""
    points = []
    for p in speed_setup["points"]:
        tw = p["T_W"]
        if any(v is None for v in tw.values()):
            continue
        shifts = [0.5 * k for k in range(601)]

        def worst(c: float, tw: dict[str, float] = tw) -> float:
            return max(abs(math.log((tw[key(k)] + c) / PAPER[k])) for k in CASES)

        c = min(shifts, key=worst)
        shifted = {key(k): round(tw[key(k)] + c, 1) for k in CASES}
        points.append(
            {
                "uav_speed_m_s": p["uav_speed_m_s"],
                "offset_s": round(c, 1),
                "T_W": shifted,
                **judge(shifted),
            }
        )
    return {
        "setup": "uav_speed_plus_offset",
        "varies": "uav_speed_m_s",
        "note": "each uav_speed point plus the one constant c (0 to 300 s in 0.5 s steps: "
        "take-off, or a sweep before the alert) that brings all four cases nearest the paper",
        "points": points,
        "keep": True,
    }


def _rank(p: dict[str, Any]) -> tuple[int, float]:
    err = p["worst_log_error"]
    return (0 if p["reproduces"] else 1, math.inf if err is None else err)


def best(setup: dict[str, Any]) -> dict[str, Any]:
    """The sweep point nearest the paper (a reproducing one first)."""
    return min(setup["points"], key=_rank)


def depends(p: dict[str, Any]) -> bool:
    """T_W depends on the survivor's speed as the paper's does: T_W(0.6) / T_W(0.3) > 1.5."""
    return all(r is not None and r > 1.5 for r in p["speed_ratio"].values())


def best_dependent(setup: dict[str, Any]) -> dict[str, Any] | None:
    """The point nearest the paper among those whose T_W depends on the speed, if any."""
    points = [p for p in setup["points"] if depends(p)]
    return min(points, key=_rank) if points else None


def _label(setup: dict[str, Any], p: dict[str, Any]) -> str:
    """What the point set: the swept value, the UAV speed, the offset."""
    parts = [] if setup["varies"] == "none" else [f"{p[setup['varies']]}"]
    if not setup["varies"].startswith("uav_speed"):
        parts.append(f"u={p['uav_speed']}")
    if "offset_s" in p:
        parts.append(f"c={p['offset_s']}")
    return ", ".join(parts)


def table(doc: dict[str, Any], which: str) -> str:
    """One line per setup: its `doc[which]` point (best, or best_speed_dependent)."""
    cols = [key(c) for c in CASES]
    head = f"{'setup (best point)':<52}" + "".join(f"{c:>10}" for c in cols) + "  ratio 18/20  ok"
    ratios = f"{PAPER[(18, 0.6)] / PAPER[(18, 0.3)]:.2f}/{PAPER[(20, 0.6)] / PAPER[(20, 0.3)]:.2f}"
    paper = f"{'paper':<52}" + "".join(f"{PAPER[c]:>10.0f}" for c in CASES) + f"  {ratios}"
    lines = [head, paper]
    for s in doc["setups"]:
        p = doc[which][s["setup"]]
        if p is None:
            lines.append(f"{s['setup'] + ': no point':<52}" + f"{'-':>10}" * len(cols))
            continue
        r = p["speed_ratio"]
        name = f"{s['setup']} ({_label(s, p)})"[:51]
        lines.append(
            f"{name:<52}"
            + "".join(f"{show(p['T_W'][c], '.1f'):>10}" for c in cols)
            + f"  {show(r['18m'], '.2f')}/{show(r['20m'], '.2f')}"
            + ("  yes" if p["reproduces"] else "  no")
        )
    return "\n".join(lines)


def cross_check() -> list[dict[str, Any]]:
    """Two points on the tick engine too (`swarm.sim.mission`, 0.25 s ticks): both must agree."""
    rows = []
    for var in (Variant(uav_speed=0.59), Variant(uav_speed=2.0)):
        for case in CASES:
            sc = scenario_for(case, var)
            d = mission.run(sc, dt=0.25).found.get("s1")
            rows.append(
                {
                    "uav_speed": var.uav_speed,
                    "case": key(case),
                    "events_T_W": _fin(events.run(sc).time_to_find("s1")),
                    "mission_T_W": None if d is None else round(d.t_seen, 1),
                }
            )
    return rows


def where_at_paper_times(uav_speed: float = 0.59) -> list[dict[str, Any]]:
    """Where the UAV is at the paper's 0.3 m/s T_W (63 s, 66 s), flying the speed that fits
    the 0.6 m/s column: the survivor walks out of the area, so nothing ends the WBE run."""
    rows = []
    for size in (18, 20):
        t = PAPER[(size, 0.3)]
        with motion(stop_at_edge=False):
            sc = scenario_for((size, 0.6), Variant(uav_speed=uav_speed, stop_at_edge=False))
            st = events.run(sc, t_max=t).uavs["uav1"]
        x, y = st.track.at(t)
        cx, cy = lkp(sc)
        (i, j), (li, lj) = (int(x), int(y)), (int(cx), int(cy))  # 1 m cells
        rows.append(
            {
                "size": size,
                "t": t,
                "uav_speed": uav_speed,
                "mode": st.mode,
                "position": [round(x, 2), round(y, 2)],
                "from_lkp_m": round(math.hypot(x - cx, y - cy), 2),
                "ring": max(abs(i - li), abs(j - lj)),
            }
        )
    return rows


def lawnmower_times() -> dict[str, dict[str, float | None]]:
    """T_L (the same cases with `strategy = "lawnmower"`) at the two UAV speeds."""
    out = {}
    for u in UAV_SPEEDS:
        out[str(u)] = {
            key(c): _fin(
                events.run(
                    msgspec.structs.replace(
                        scenario_for(c, Variant(uav_speed=u)), strategy="lawnmower"
                    )
                ).time_to_find("s1")
            )
            for c in CASES
        }
    return out


def main(out_dir: Path, args: dict[str, Any] | None = None) -> dict[str, Any]:
    t0 = time.monotonic()
    all_setups = setups()
    wall = time.monotonic() - t0
    engines = cross_check()
    where = where_at_paper_times()
    t_l = lawnmower_times()
    runs = sum(len(s["points"]) for s in all_setups if s["setup"] != "uav_speed_plus_offset")
    doc: dict[str, Any] = {
        "benchmark": "table2_speed",
        **stamp(args),
        "engine": "swarm.sim.events",
        "paper_T_W": {key(c): v for c, v in PAPER.items()},
        "tolerance": TOLERANCE,
        "runs": runs * len(CASES),
        "wall_s": round(wall, 2),
        "setups": all_setups,
        "best": {s["setup"]: best(s) for s in all_setups},
        "best_speed_dependent": {s["setup"]: best_dependent(s) for s in all_setups},
        "engines_agree": engines,
        "uav_at_paper_slow_T_W": where,
        "T_L": t_l,
        "paper_T_L": {"18m/0.6": 624.0, "20m/0.6": 669.0, "18m/0.3": 600.0, "20m/0.3": 663.0},
        "reproducing": [
            {"setup": s["setup"], **p} for s in all_setups for p in s["points"] if p["reproduces"]
        ],
    }
    for s in all_setups:  # the lattices: only how many points, and their best (above)
        if not s.pop("keep"):
            s["points_run"] = len(s["points"])
            s["points_speed_dependent"] = sum(depends(p) for p in s.pop("points"))
    print("T_W, s: the sweep point nearest the paper (worst |ln(ours/paper)| of the four)")
    print(table(doc, "best"))
    print("\nthe same among the points whose T_W(0.6) / T_W(0.3) > 1.5 at both sizes")
    print(table(doc, "best_speed_dependent"))
    print(f"{doc['runs']} runs in {wall:.1f} s; reproducing points: {len(doc['reproducing'])}")
    gap = max(abs(r["events_T_W"] - r["mission_T_W"]) for r in engines)
    print(f"tick engine vs event engine on {len(engines)} runs: at most {gap:.1f} s apart")
    for w in where:
        print(
            f"at the paper's {w['size']} m / 0.3 m/s T_W ({w['t']:.0f} s) a {w['uav_speed']} m/s "
            f"UAV flies WBE ring {w['ring']}, {w['from_lkp_m']} m from the LKP"
        )
    write(doc, out_dir / "table2_speed.json")
    return doc


if __name__ == "__main__":
    ap = argparse.ArgumentParser(
        prog="python -m bench.table2_speed",
        description=__doc__,
        formatter_class=argparse.RawTextHelpFormatter,
    )
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    a = ap.parse_args()
    main(a.out, vars(a))
