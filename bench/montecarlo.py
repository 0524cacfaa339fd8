"""Monte-Carlo engine throughput: trials per second per core, and the 10,000-trial study.

Runs `swarm.tools.search` on the Table 1 setup (both strategies, the same draws):
once on one process to get trials per second per core, and once with one process
per core for the full study, whose wall time is the figure to beat (60 s for
10,000 trials of each strategy on 2 cores).

    .venv/bin/python bench/montecarlo.py [--trials 10000] [--single 500] [--jobs 2]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from results_file import stamp, write  # noqa: E402

from swarm.scenario import parse  # noqa: E402
from swarm.tools import search  # noqa: E402

SCENARIO = ROOT / "launch" / "montecarlo_600m.toml"


def timed(trials: int, jobs: int, seed: int) -> tuple[float, list[dict[str, Any]]]:
    base = parse(SCENARIO.read_bytes(), SCENARIO.stem)
    t0 = time.monotonic()
    results = search.run(
        base, trials, search.STRATEGIES, seed, jobs, search.Progress(sys.stderr, f"{jobs} jobs")
    )
    return time.monotonic() - t0, search.summarise(results, search.STRATEGIES)


def main(
    trials: int, single: int, jobs: int, seed: int, out: Path, args: dict[str, Any] | None = None
) -> dict[str, Any]:
    print(f"montecarlo: {trials} trials, seed {seed}", flush=True)
    one_wall, _ = timed(single, 1, seed)
    per_core = 2 * single / one_wall
    full_wall, rows = timed(trials, jobs, seed)
    doc = {
        "benchmark": "montecarlo",
        **stamp(args),
        "scenario": str(SCENARIO.relative_to(ROOT)),
        "seed": seed,
        "single_process": {"trials": single, "strategies": 2, "wall_s": round(one_wall, 2)},
        "trials_per_s_per_core": round(per_core, 1),
        "study": {
            "trials": trials,
            "strategies": 2,
            "jobs": jobs,
            "wall_s": round(full_wall, 2),
            "trials_per_s": round(2 * trials / full_wall, 1),
            "target_wall_s": 60.0,
        },
        "results": rows,
    }
    print(f"one process: {2 * single} trials in {one_wall:.1f} s = {per_core:.0f} trials/s/core")
    print(
        f"{jobs} processes: {2 * trials} trials in {full_wall:.1f} s "
        f"({2 * trials / full_wall:.0f} trials/s; target 60 s)"
    )
    print(search.table(rows))
    write(doc, out)
    return doc


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--trials", type=int, default=10000)
    ap.add_argument("--single", type=int, default=500)
    ap.add_argument("--jobs", type=int, default=search.default_jobs())
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "montecarlo.json")
    a = ap.parse_args()
    main(a.trials, a.single, a.jobs, a.seed, a.out, vars(a))
