"""`swarm bench search`: a Monte-Carlo study of time-to-find: WBE, lawnmower and pmap.

Every trial redraws what the scenario's `[montecarlo]` table says may vary:
each survivor's start (uniform in the area), bearing (uniform) and speed (one
of `survivor_speeds`), `observers` observers at uniform positions with
`observer_radius`, and the UAVs' homes if `homes = "uniform"`. Trial k uses the
same draw for every strategy (seeded by (seed, k)), so the strategies are
compared on identical situations. Trials run on the event-driven engine
(`swarm.sim.events`), spread over `--jobs` processes.

Two references run on the same draws (`swarm.planners.oracle`): `bound`, the
earliest any UAV could meet each survivor flying straight from home knowing its
path (no strategy can be sooner), and `oracle`, a team that knows every path and
takes the soonest intercept greedily (a reference, not an optimum).
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any, TextIO

import msgspec
import numpy as np
from numpy.typing import NDArray

from schemas.scenario import DetectionModel, ObserverSpec, Scenario, SurvivorSpec
from swarm.mission.scenario import MIN_HOME_SEPARATION
from swarm.sim import events
from swarm.space.grid import grid_of
from swarm.uav import Starts, camera
from swarm.world import survivor as survivor_sm

# The UAVs' strategies, and the references a study may run beside them.
STRATEGIES = ("wbe", "lawnmower", "pmap")
ORACLE, BOUND = "oracle", "bound"
KNOWN = (*STRATEGIES, ORACLE, BOUND)
# The times (s) a team study reports the fraction of survivors found by.
FOUND_BY = (60, 120, 300, 600, 1200)
CHUNK = 50


@dataclass(frozen=True)
class TrialResult:
    """One trial of one strategy: when each survivor was found (inf: not in the flight time)."""

    trial: int
    strategy: str
    speed: float
    times: tuple[float, ...]
    distance: float
    decisions: int
    plan_s: float
    events: int

    @property
    def time(self) -> float:
        """The first find (a single-survivor study's time to find)."""
        return min(self.times, default=math.inf)

    @property
    def all_time(self) -> float:
        """When the last survivor was found (inf unless every one was)."""
        return max(self.times, default=math.inf)


def flight_time(scenario: Scenario) -> float:
    """The mission's horizon: the scenario timeout or the longest endurance, whichever is less."""
    return min(scenario.timeout, max(u.endurance for u in scenario.uavs))


def draw(base: Scenario, seed: int, trial: int, strategy: str) -> Scenario:
    """Trial `trial`'s situation, the same for every strategy.

    Each survivor gets a uniform start and bearing and one of `survivor_speeds`, and
    `survivor_turn_deg` and `survivor_turn_every` where the table gives them (its turns
    then come from the drawn scenario's seed, see `swarm.world.survivor.track`); each observer
    a uniform position, `observer_radius`, `observer_noise_m` and `observer_noise_deg`.
    The random numbers drawn do not depend on the noise and turn settings: with them
    at their defaults, a draw is what it was before they existed.
    """
    mc = base.montecarlo
    if mc is None:
        raise ValueError("the scenario has no [montecarlo] table")
    rng = np.random.default_rng([seed, trial])
    w, h = base.environment.width, base.environment.height
    turns: dict[str, float] = {}
    if mc.survivor_turn_deg is not None:
        turns["turn_deg"] = mc.survivor_turn_deg
    if mc.survivor_turn_every is not None:
        turns["turn_every"] = mc.survivor_turn_every
    survivors = [
        msgspec.structs.replace(
            v,
            start=(float(rng.uniform(0, w)), float(rng.uniform(0, h))),
            bearing_deg=float(rng.uniform(0, 360)),
            speed=float(mc.survivor_speeds[int(rng.integers(len(mc.survivor_speeds)))]),
            **turns,
        )
        for v in (base.survivors or [SurvivorSpec(id="s1", start=(0, 0), bearing_deg=0, speed=0)])
    ]
    # x, y, x, y, ...: the draws one uniform(0, w) and one uniform(0, h) at a time would give.
    xy = rng.uniform(0.0, np.tile([w, h], mc.observers)).tolist()
    observers = [
        ObserverSpec(
            id=f"obs{k + 1}",
            position=(x, y),
            radius=mc.observer_radius,
            noise_m=mc.observer_noise_m,
            noise_deg=mc.observer_noise_deg,
        )
        for k, (x, y) in enumerate(zip(xy[0::2], xy[1::2], strict=True))
    ]
    trial_seed = int(rng.integers(2**31))
    uavs = base.uavs
    if mc.homes == "uniform":
        uavs = [
            msgspec.structs.replace(u, home=p)
            for u, p in zip(uavs, _homes(rng, len(uavs), w, h), strict=True)
        ]
    return msgspec.structs.replace(
        base,
        uavs=uavs,
        survivors=survivors,
        observers=observers,
        strategy=strategy,
        seed=trial_seed,
        faults=[],
    )


def _homes(rng: np.random.Generator, n: int, w: float, h: float) -> list[tuple[float, float]]:
    """n uniform homes in [0, w] x [0, h], redrawn until they are far enough apart."""
    while True:
        xy = rng.uniform(0.0, [w, h], size=(n, 2))
        gaps = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
        if n < 2 or gaps[np.triu_indices(n, 1)].min() >= MIN_HOME_SEPARATION:
            return [(float(x), float(y)) for x, y in xy]


def with_reserve(base: Scenario, reserve: float) -> Scenario:
    """`base` with every UAV keeping back `reserve` of its flight time."""
    uavs = [msgspec.structs.replace(u, reserve=reserve) for u in base.uavs]
    return msgspec.structs.replace(base, uavs=uavs)


def with_pd(base: Scenario, pd: float) -> Scenario:
    """`base` with a camera that detects on a pass with probability `pd`."""
    return msgspec.structs.replace(base, detection=DetectionModel(pd=pd))


def pass_pd(base: Scenario) -> float:
    """The study's chance that one pass detects (1: a camera that never misses)."""
    return camera.pass_pd(base.detection, grid_of(base).cell)


def reserves(base: Scenario) -> list[float]:
    """The reserves the study's UAVs keep back (fractions of their flight time)."""
    return sorted({u.reserve for u in base.uavs})


# The trials of a study start alike: each process remembers their starts.
_STARTS = Starts()


def run_trial(base: Scenario, seed: int, trial: int, strategy: str) -> TrialResult:
    """Trial `trial` of `strategy`: a UAV strategy, or one of the references."""
    if strategy in (ORACLE, BOUND):
        return _reference(base, seed, trial, strategy)
    sc = draw(base, seed, trial, strategy)
    # Only finds are kept: no Coverage to say, so none is swept for it.
    r = events.run(
        sc, t_max=flight_time(base), timer=time.perf_counter, coverage=False, starts=_STARTS
    )
    return TrialResult(
        trial,
        strategy,
        sc.survivors[0].speed if sc.survivors else 0.0,
        tuple(r.time_to_find(v.id) for v in sc.survivors),
        sum(r.distance.values()),
        r.decisions,
        r.plan_s,
        r.steps,
    )


def _reference(base: Scenario, seed: int, trial: int, which: str) -> TrialResult:
    """The bound or the oracle team on trial `trial`'s draw (they know every true path)."""
    from swarm.planners import oracle
    from swarm.space.grid import uav_radius

    sc = draw(base, seed, trial, "wbe")
    horizon = flight_time(base)
    paths = survivor_sm.tracks(sc, horizon)
    if which == BOUND:
        met = oracle.bound([(u.home, u.speed, uav_radius(u)) for u in sc.uavs], paths, horizon)
        distance = math.nan
    else:
        team = [
            oracle.OracleUav(u.home, u.speed, uav_radius(u), u.endurance * (1.0 - u.reserve))
            for u in sc.uavs
        ]
        res = oracle.oracle(team, paths, horizon)
        met, distance = res.found, sum(res.distance)
    return TrialResult(
        trial,
        which,
        sc.survivors[0].speed if sc.survivors else 0.0,
        tuple(met.get(v.id, math.inf) for v in sc.survivors),
        distance,
        0,
        0.0,
        0,
    )


def _chunk(
    base: Scenario, seed: int, trials: list[int], strategies: Sequence[str]
) -> list[TrialResult]:
    return [run_trial(base, seed, k, s) for k in trials for s in strategies]


def run(
    base: Scenario,
    trials: int,
    strategies: Sequence[str],
    seed: int,
    jobs: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> list[TrialResult]:
    """Every trial of every strategy; `progress(done, total)` after each chunk."""
    chunks = [list(range(k, min(k + CHUNK, trials))) for k in range(0, trials, CHUNK)]
    total = trials * len(strategies)
    out: list[TrialResult] = []
    if jobs <= 1:
        for c in chunks:
            out += _chunk(base, seed, c, strategies)
            if progress:
                progress(len(out), total)
        return out
    # Spawn, not fork: the parent may hold a zenoh session (never fork one).
    with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn")) as pool:
        for res in pool.map(
            _chunk, *zip(*[(base, seed, c, strategies) for c in chunks], strict=True)
        ):
            out += res
            if progress:
                progress(len(out), total)
    return out


def _pct(xs: list[float], q: float) -> float:
    """The q-th percentile; inf where it falls among (or beside) the infinite values."""
    if not xs:
        return math.inf
    with np.errstate(invalid="ignore"):
        v = float(np.percentile(xs, q))
    return math.inf if math.isnan(v) else v


def summarise(results: list[TrialResult], strategies: Sequence[str]) -> list[dict[str, Any]]:
    """One row per strategy; times are over the trials that found the survivor."""
    rows: list[dict[str, Any]] = []
    for s in [x for x in strategies if x != BOUND]:
        rs = [r for r in results if r.strategy == s]
        times = [r.time for r in rs if math.isfinite(r.time)]
        decisions = sum(r.decisions for r in rs)
        rows.append(
            {
                "strategy": s,
                "trials": len(rs),
                "found_fraction": round(len(times) / len(rs), 4) if rs else 0.0,
                "median_time": round(_pct(times, 50), 2),
                "p90_time": round(_pct(times, 90), 2),
                "mean_time": round(float(np.mean(times)), 2) if times else math.inf,
                "mean_distance": round(float(np.mean([r.distance for r in rs])), 1) if rs else 0.0,
                "planning_ms": round(1000 * sum(r.plan_s for r in rs) / max(decisions, 1), 3),
                "events_per_trial": round(float(np.mean([r.events for r in rs])), 1) if rs else 0.0,
            }
        )
    lm = [float(r["median_time"]) for r in rows if r["strategy"] == "lawnmower"]
    for r in rows:
        ok = lm and math.isfinite(lm[0]) and lm[0] > 0
        r["median_vs_lawnmower"] = round(float(r["median_time"]) / lm[0], 3) if ok else None
    by = {
        s: {r.trial: r.time for r in results if r.strategy == s} for s in strategies if s != BOUND
    }
    for r in rows:
        # Over every trial, the unfound as never: the time by which half were found.
        everyone = sorted(by[r["strategy"]].values())
        r["median_all"] = round(_pct(everyone, 50), 2) if everyone else math.inf
        # On the trials both this and WBE found, like for like.
        both = [k for k, t in by[r["strategy"]].items() if math.isfinite(t)]
        both = [k for k in both if math.isfinite(by.get("wbe", {}).get(k, math.inf))]
        mine = _pct([by[r["strategy"]][k] for k in both], 50)
        theirs = _pct([by["wbe"][k] for k in both], 50) if both else math.inf
        r["paired_median_vs_wbe"] = (
            round(mine / theirs, 3) if both and "wbe" in by and theirs > 0 else None
        )
    return rows


def table(rows: list[dict[str, Any]]) -> str:
    head = (
        f"{'strategy':<11}{'trials':>7}{'found':>8}{'median s':>10}{'all s':>8}{'p90 s':>9}"
        f"{'mean s':>9}{'dist m':>9}{'plan ms':>9}{'vs LM':>7}{'vs WBE':>8}"
    )
    lines = [head]
    for r in rows:
        ratio = "-" if r["median_vs_lawnmower"] is None else f"{r['median_vs_lawnmower']:.2f}"
        paired = r.get("paired_median_vs_wbe")
        vs_wbe = "-" if paired is None else f"{paired:.2f}"
        lines.append(
            f"{r['strategy']:<11}{r['trials']:>7}{100 * r['found_fraction']:>7.1f}%"
            f"{r['median_time']:>10.1f}{r.get('median_all', math.inf):>8.1f}"
            f"{r['p90_time']:>9.1f}{r['mean_time']:>9.1f}"
            f"{r['mean_distance']:>9.0f}{r['planning_ms']:>9.2f}{ratio:>7}{vs_wbe:>8}"
        )
    lines.append(
        "median s: over the trials found; all s: over every trial (half found by then); "
        "vs WBE: median on the trials both found"
    )
    return "\n".join(lines)


def _times(results: list[TrialResult], strategy: str) -> NDArray[np.float64]:
    """Trials x survivors: when each survivor was found by `strategy` (inf: never)."""
    rs = sorted((r for r in results if r.strategy == strategy), key=lambda r: r.trial)
    return np.array([r.times for r in rs], dtype=np.float64).reshape(len(rs), -1)


def _ratio(a: float, b: float) -> float | None:
    return round(a / b, 3) if math.isfinite(a) and math.isfinite(b) and b > 0 else None


def _paired(a: NDArray[np.float64], b: NDArray[np.float64]) -> dict[str, float]:
    """The mean of per-trial differences a - b and its 95 % confidence half-width."""
    d = a - b
    half = 1.96 * float(d.std(ddof=1)) / math.sqrt(len(d)) if len(d) > 1 else math.inf
    return {"mean": round(float(d.mean()), 4), "ci95": round(half, 4)}


def team_summary(
    results: list[TrialResult], strategies: Sequence[str], horizon: float
) -> dict[str, Any]:
    """Per strategy, over every survivor of every trial: found-by fractions, time to find
    all, distance, mean time to find (the unfound at `horizon`), the same over the survivors
    every strategy found, paired differences against WBE, and ratios to the references."""
    names = [s for s in strategies if any(r.strategy == s for r in results)]
    times = {s: _times(results, s) for s in names}
    trials, survivors = next(iter(times.values())).shape if times else (0, 0)
    real = [s for s in names if s != BOUND]
    common = np.ones((trials, survivors), dtype=bool)
    for s in real:
        common &= np.isfinite(times[s])
    rows: list[dict[str, Any]] = []
    for s in names:
        t = times[s]
        last = t.max(axis=1) if survivors else np.full(trials, math.inf)
        dist = [r.distance for r in results if r.strategy == s]
        rows.append(
            {
                "strategy": s,
                "trials": trials,
                "survivors": trials * survivors,
                "found_by": {str(x): round(float((t <= x).mean()), 4) for x in FOUND_BY},
                "found": round(float(np.isfinite(t).mean()), 4),
                "all_found": round(float(np.isfinite(last).mean()), 4),
                "median_all_found_s": round(_pct(last.tolist(), 50), 2),
                "mean_time_s": round(float(np.minimum(t, horizon).mean()), 2),
                "mean_time_common_s": (
                    round(float(t[common].mean()), 2) if common.any() else math.inf
                ),
                "mean_distance": round(float(np.mean(dist)), 1) if s != BOUND else None,
            }
        )
    by = {r["strategy"]: r for r in rows}
    for r in rows:
        s = r["strategy"]
        if "wbe" in times:
            w = times["wbe"]
            r["vs_wbe"] = {
                "mean_time": _ratio(r["mean_time_s"], by["wbe"]["mean_time_s"]),
                "found_by_diff": {
                    str(x): _paired((times[s] <= x).mean(axis=1), (w <= x).mean(axis=1))
                    for x in FOUND_BY
                },
            }
        for ref in (BOUND, ORACLE):
            if ref in by and ref != s:
                r[f"vs_{ref}"] = {
                    "mean_time": _ratio(r["mean_time_s"], by[ref]["mean_time_s"]),
                    "found_by": {
                        str(x): _ratio(r["found_by"][str(x)], by[ref]["found_by"][str(x)])
                        for x in FOUND_BY
                    },
                }
    return {"horizon_s": horizon, "trials": trials, "survivors_per_trial": survivors, "rows": rows}


def _cell(x: float | None, fmt: str) -> str:
    return "-" if x is None or not math.isfinite(x) else format(x, fmt)


def team_table(summary: dict[str, Any]) -> str:
    """The team study's tables: what each strategy found when, and its ratios."""
    rows = summary["rows"]
    by = "".join(f"{'by ' + str(x):>8}" for x in FOUND_BY)
    lines = [
        f"{'strategy':<11}{by}{'all':>7}{'mean s':>8}{'common':>8}{'dist m':>8}{'vs WBE':>8}",
    ]
    for r in rows:
        fb = "".join(f"{100 * r['found_by'][str(x)]:>7.1f}%" for x in FOUND_BY)
        vs = r.get("vs_wbe", {}).get("mean_time")
        lines.append(
            f"{r['strategy']:<11}{fb}{100 * r['all_found']:>6.1f}%{r['mean_time_s']:>8.1f}"
            f"{_cell(r['mean_time_common_s'], '.1f'):>8}{_cell(r['mean_distance'], '.0f'):>8}"
            f"{_cell(vs, '.2f'):>8}"
        )
    h = summary["horizon_s"]
    lines.append(
        f"by T: survivors found by T s; all: trials with every survivor found; mean s: mean "
        f"time to find a survivor, an unfound one counted at the horizon ({h:g} s); common: "
        "the same over the survivors every strategy found; vs WBE: ratio of mean s"
    )
    refs = [x for x in (BOUND, ORACLE) if any(f"vs_{x}" in r for r in rows)]
    for ref in refs:
        lines.append("")
        head = "".join(f"{'by ' + str(x):>8}" for x in FOUND_BY)
        lines.append(f"{'vs ' + ref:<11}{'mean s':>8}{head}")
        for r in rows:
            v = r.get(f"vs_{ref}")
            if v is None:
                continue
            fb = "".join(f"{_cell(v['found_by'][str(x)], '.2f'):>8}" for x in FOUND_BY)
            lines.append(f"{r['strategy']:<11}{_cell(v['mean_time'], '.2f'):>8}{fb}")
    if any("vs_wbe" in r for r in rows):
        lines.append("")
        lines.append(
            "paired against WBE on the same draws: points of survivors found by T, ±95 % CI"
        )
        for r in rows:
            if r["strategy"] == "wbe" or "vs_wbe" not in r:
                continue
            d = r["vs_wbe"]["found_by_diff"]
            cells = "".join(
                f"{100 * d[str(x)]['mean']:>+7.1f}±{100 * d[str(x)]['ci95']:<4.1f}"
                for x in FOUND_BY
            )
            lines.append(f"{r['strategy']:<11}{cells}")
    return "\n".join(lines)


def cdf_png(
    results: list[TrialResult], strategies: Sequence[str], horizon: float, out: Path
) -> Path:
    """The fraction of survivors found by time t, one line per strategy (a reference dashed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for s in strategies:
        ts = sorted(t for r in results if r.strategy == s for t in r.times)
        n = len(ts)
        if not n:
            continue
        xs = [0.0] + [t for t in ts if math.isfinite(t)]
        ys = [0.0] + [(k + 1) / n for k in range(len(xs) - 1)]
        xs.append(horizon)
        ys.append(ys[-1])
        style = "--" if s in (BOUND, ORACLE) else "-"
        ax.step(xs, ys, style, where="post", label=f"{s} (n={n})")
    ax.set_xlabel("time to find, s")
    ax.set_ylabel("fraction of survivors found")
    ax.set_xlim(0, horizon)
    ax.set_ylim(0, 1)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return out


class Progress:
    """A progress bar on a TTY, a line every 10% otherwise."""

    def __init__(self, stream: TextIO, label: str) -> None:
        self.stream, self.label = stream, label
        self.t0 = time.monotonic()
        self.tty = stream.isatty()
        self.shown = -1

    def __call__(self, done: int, total: int) -> None:
        frac = done / total if total else 1.0
        secs = time.monotonic() - self.t0
        if self.tty:
            bar = "#" * int(30 * frac)
            self.stream.write(f"\r{self.label} [{bar:<30}] {done}/{total} {secs:5.1f}s")
            if done >= total:
                self.stream.write("\n")
            self.stream.flush()
        elif int(10 * frac) > self.shown:
            self.shown = int(10 * frac)
            print(f"{self.label}: {done}/{total} trials, {secs:.1f}s", file=self.stream, flush=True)


def default_jobs() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1)


def main(
    base: Scenario,
    trials: int,
    strategies: Sequence[str],
    seed: int,
    jobs: int,
) -> tuple[list[dict[str, Any]], dict[str, Any], list[TrialResult], float]:
    """Run the study and the bound beside it; return the single-survivor rows (the first
    find), the team summary, every trial and the wall time."""
    t0 = time.monotonic()
    names = [*strategies, *([BOUND] if BOUND not in strategies else [])]
    results = run(base, trials, names, seed, jobs, Progress(sys.stderr, "search"))
    wall = time.monotonic() - t0
    team = team_summary(results, names, flight_time(base))
    return summarise(results, strategies), team, results, wall
