"""`swarm bench search`: a Monte-Carlo study of time-to-find: WBE, lawnmower and pmap.

Every trial redraws what the scenario's `[montecarlo]` table says may vary:
each survivor's start (uniform in the area), bearing (uniform) and speed (one
of `survivor_speeds`), and `observers` observers at uniform positions with
`observer_radius`. Trial k uses the same draw for every strategy (seeded by
(seed, k)), so the strategies are compared on identical situations. Trials run
on the event-driven engine (`swarm.sim.events`), spread over `--jobs` processes.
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

from schemas.scenario import ObserverSpec, Scenario, SurvivorSpec
from swarm.sim import events
from swarm.uav import Starts

STRATEGIES = ("wbe", "lawnmower", "pmap")
CHUNK = 50


@dataclass(frozen=True)
class TrialResult:
    """One trial of one strategy; `time` is inf when nobody was found in the flight time."""

    trial: int
    strategy: str
    speed: float
    time: float
    distance: float
    decisions: int
    plan_s: float
    events: int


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
    return msgspec.structs.replace(
        base,
        survivors=survivors,
        observers=observers,
        strategy=strategy,
        seed=int(rng.integers(2**31)),
        faults=[],
    )


# The trials of a study start alike: each process remembers their starts.
_STARTS = Starts()


def run_trial(base: Scenario, seed: int, trial: int, strategy: str) -> TrialResult:
    sc = draw(base, seed, trial, strategy)
    # Only finds are kept: no Coverage to say, so none is swept for it.
    r = events.run(
        sc, t_max=flight_time(base), timer=time.perf_counter, coverage=False, starts=_STARTS
    )
    t = min((r.time_to_find(v.id) for v in sc.survivors), default=math.inf)
    return TrialResult(
        trial,
        strategy,
        sc.survivors[0].speed if sc.survivors else 0.0,
        t,
        sum(r.distance.values()),
        r.decisions,
        r.plan_s,
        r.steps,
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
    return float(np.percentile(xs, q)) if xs else math.inf


def summarise(results: list[TrialResult], strategies: Sequence[str]) -> list[dict[str, Any]]:
    """One row per strategy; times are over the trials that found the survivor."""
    rows: list[dict[str, Any]] = []
    for s in strategies:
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
    by = {s: {r.trial: r.time for r in results if r.strategy == s} for s in strategies}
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


def cdf_png(
    results: list[TrialResult], strategies: Sequence[str], horizon: float, out: Path
) -> Path:
    """The fraction of trials found by time t, one line per strategy."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for s in strategies:
        ts = sorted(r.time for r in results if r.strategy == s)
        n = len(ts)
        xs = [0.0] + [t for t in ts if math.isfinite(t)]
        ys = [0.0] + [(k + 1) / n for k in range(len(xs) - 1)]
        xs.append(horizon)
        ys.append(ys[-1])
        ax.step(xs, ys, where="post", label=f"{s} (n={n})")
    ax.set_xlabel("time to find, s")
    ax.set_ylabel("fraction of trials found")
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
) -> tuple[list[dict[str, Any]], list[TrialResult], float]:
    """Run the study; return the rows, every trial and the wall time."""
    t0 = time.monotonic()
    results = run(base, trials, strategies, seed, jobs, Progress(sys.stderr, "search"))
    return summarise(results, strategies), results, time.monotonic() - t0
