"""Monte-Carlo engine throughput: trials per second per core, and the 10,000-trial study.

Runs `swarm.tools.search` on the Table 1 setup (every strategy on the same draws; by
default all of `search.STRATEGIES`): each strategy alone on one process, for its time
per trial and the trials per second per core, then one process per core for the full
study, whose wall time is the figure to beat (60 s for 10,000 trials of each of three
strategies on 2 cores).

    .venv/bin/python -m bench.montecarlo [--trials 10000] [--single 500] [--jobs 2]
        [--strategies wbe,lawnmower,...]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from bench.results_file import stamp, write
from swarm.mission.scenario import parse
from swarm.tools import search

ROOT = Path(__file__).resolve().parents[1]

SCENARIO = ROOT / "launch" / "montecarlo_600m.toml"
TARGET_WALL_S = 60.0


def timed(
    trials: int, jobs: int, seed: int, strategies: Sequence[str]
) -> tuple[float, list[dict[str, Any]]]:
    base = parse(SCENARIO.read_bytes(), SCENARIO.stem)
    label = f"{jobs} jobs {','.join(strategies)}"
    t0 = time.monotonic()
    results = search.run(base, trials, strategies, seed, jobs, search.Progress(sys.stderr, label))
    return time.monotonic() - t0, search.summarise(results, strategies)


def main(
    trials: int,
    single: int,
    jobs: int,
    seed: int,
    out: Path,
    strategies: Sequence[str] = search.STRATEGIES,
    args: dict[str, Any] | None = None,
) -> dict[str, Any]:
    n = len(strategies)
    print(f"montecarlo: {trials} trials x {n} strategies ({', '.join(strategies)}), seed {seed}")
    # One process, one strategy at a time: each one's cost per trial.
    walls = {s: timed(single, 1, seed, [s])[0] for s in strategies}
    one_wall = sum(walls.values())
    per_core = n * single / one_wall
    full_wall, rows = timed(trials, jobs, seed, strategies)
    doc = {
        "benchmark": "montecarlo",
        **stamp(args),
        "scenario": str(SCENARIO.relative_to(ROOT)),
        "seed": seed,
        "strategies": list(strategies),
        "single_process": {
            "trials": single,
            "strategies": n,
            "wall_s": round(one_wall, 2),
            "ms_per_trial": {s: round(1000 * w / single, 2) for s, w in walls.items()},
        },
        "trials_per_s_per_core": round(per_core, 1),
        "study": {
            "trials": trials,
            "strategies": n,
            "jobs": jobs,
            "wall_s": round(full_wall, 2),
            "trials_per_s": round(n * trials / full_wall, 1),
            "target_wall_s": TARGET_WALL_S,
        },
        "results": rows,
    }
    each = ", ".join(f"{s} {1000 * w / single:.2f} ms" for s, w in walls.items())
    print(
        f"one process: {n * single} trials in {one_wall:.1f} s = {per_core:.0f} trials/s/core"
        f" ({each} per trial)"
    )
    print(
        f"{jobs} processes: {n * trials} trials in {full_wall:.1f} s "
        f"({n * trials / full_wall:.0f} trials/s; target {TARGET_WALL_S:.0f} s)"
    )
    print(search.table(rows))
    write(doc, out)
    return doc


def strategy_list(text: str) -> list[str]:
    names = [s.strip() for s in text.split(",") if s.strip()]
    bad = [s for s in names if s not in search.STRATEGIES]
    if bad or not names:
        known = ", ".join(search.STRATEGIES)
        raise argparse.ArgumentTypeError(f"unknown {', '.join(bad) or '(none)'} ({known})")
    return names


if __name__ == "__main__":
    ap = argparse.ArgumentParser(
        prog="python -m bench.montecarlo",
        description=__doc__,
        formatter_class=argparse.RawTextHelpFormatter,
    )
    ap.add_argument("--trials", type=int, default=10000)
    ap.add_argument("--single", type=int, default=500)
    ap.add_argument("--jobs", type=int, default=search.default_jobs())
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument(
        "--strategies",
        type=strategy_list,
        default=list(search.STRATEGIES),
        help="comma-separated (default: all of search.STRATEGIES)",
    )
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "montecarlo.json")
    a = ap.parse_args()
    main(a.trials, a.single, a.jobs, a.seed, a.out, a.strategies, vars(a))
