"""The three search studies, wbe, lawnmower and pmap on the same draws: Table 1's setup,
noisy observers (10 m, 30 deg) and turning survivors (30 deg every 10 s).

Writes bench/results/search_studies.json (every row of `swarm bench search` per study, the
CDF of time-to-find at fixed times, and a bound on any planner's answer to an alert),
bench/results/search_studies.md (the tables) and bench/results/search_studies.png (the
CDFs side by side).

The bound: in an alerted Table 1 trial, no planner can reach the survivor sooner than a
UAV that knew its whole path and flew straight to meet it from where WBE's UAV was when
the alert came. Its median next to WBE's says how much an answer to the alert can gain.

    .venv/bin/python -m bench.search_studies [--trials 10000] [--jobs 2] [--bound 2000]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np

from bench.results_file import stamp, write
from swarm.mission.scenario import parse
from swarm.planners import lawnmower
from swarm.sim import events
from swarm.space.grid import grid_of, uav_radius
from swarm.space.motion import plan_track
from swarm.tools import search
from swarm.uav import Starts
from swarm.world import survivor as survivor_sm

ROOT = Path(__file__).resolve().parents[1]

STUDIES = {
    "table1": "launch/montecarlo_600m.toml",
    "noisy": "launch/montecarlo_600m_noisy.toml",
    "turning": "launch/montecarlo_600m_turning.toml",
}
TIMES = (30, 60, 90, 120, 180, 300, 600, 1200, 1800)


def cdf(results: list[search.TrialResult], strategy: str) -> dict[str, float]:
    ts = np.array([r.time for r in results if r.strategy == strategy])
    return {str(t): round(float((ts <= t).mean()), 4) for t in TIMES}


def bound(trials: int, seed: int) -> dict[str, Any]:
    """Medians after the alert: WBE's, and a clairvoyant intercept from the same spot.

    Before its first alert a WBE UAV flies the start's lawnmower, so where it is at the
    alert is that track at the alert's time."""
    base = parse((ROOT / STUDIES["table1"]).read_bytes(), "table1")
    grid, spec = grid_of(base), base.uavs[0]
    order = lawnmower.plan(grid, grid.cells(), spec.home)
    sweep = plan_track(spec.home, 0.0, [grid.center(c) for c in order], spec.speed)
    r = uav_radius(spec)
    taus = np.arange(0.0, 600.0, 0.05)
    rows = []
    starts = Starts()
    for k in range(trials):
        sc = search.draw(base, seed, k, "wbe")
        res = events.run(sc, t_max=search.flight_time(base), starts=starts)
        ta = res.alerted.get(sc.survivors[0].id, math.inf)
        if not math.isfinite(ta):
            continue
        path = survivor_sm.track(sc.survivors[0], grid.width, grid.height)
        here = np.array(sweep.at(ta))
        gap = np.hypot(*(path.at_many(ta + taus) - here).T) - r
        meet = taus[np.argmax(gap <= spec.speed * taus)]
        rows.append((float(meet), res.time_to_find(sc.survivors[0].id) - ta))
    a = np.array(rows)
    return {
        "trials": trials,
        "alerted": len(rows),
        "median_after_alert_s": {
            "clairvoyant": round(float(np.median(a[:, 0])), 2),
            "wbe": round(float(np.median(a[:, 1])), 2),
        },
        "mean_after_alert_s": {
            "clairvoyant": round(float(np.mean(a[:, 0])), 2),
            "wbe": round(float(np.mean(a[np.isfinite(a[:, 1]), 1])), 2),
        },
    }


def figure(studies: dict[str, list[search.TrialResult]], horizon: float, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(studies), figsize=(5 * len(studies), 4), sharey=True)
    for ax, (name, results) in zip(np.atleast_1d(axes), studies.items(), strict=True):
        for s in search.STRATEGIES:
            ts = sorted(r.time for r in results if r.strategy == s)
            n = len(ts)
            xs = [0.0] + [t for t in ts if math.isfinite(t)] + [horizon]
            ys = [0.0] + [(k + 1) / n for k in range(len(xs) - 2)]
            ys.append(ys[-1])
            ax.step(xs, ys, where="post", label=s)
        ax.set_xscale("symlog", linthresh=60)
        ax.set_xlim(0, horizon)
        ax.set_ylim(0, 1)
        ax.set_title(name)
        ax.set_xlabel("time to find, s")
        ax.grid(True, alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel("fraction of trials found")
    np.atleast_1d(axes)[0].legend(loc="upper left")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)


def markdown(doc: dict[str, Any]) -> str:
    lines = [
        f"# Search studies ({doc['trials']} trials each, seed {doc['seed']}, "
        f"commit {str(doc.get('commit'))[:10]})",
        "",
    ]
    for name, st in doc["studies"].items():
        lines += [f"## {name} (`{st['scenario']}`, {st['wall_s']} s on {doc['jobs']} jobs)", ""]
        lines.append(
            "| strategy | found | median s (found) | median s (all) | paired median vs WBE | "
            + " | ".join(f"by {t} s" for t in TIMES)
            + " |"
        )
        lines.append("|---" * (5 + len(TIMES)) + "|")
        for r in st["results"]:
            c = st["cdf"][r["strategy"]]
            paired = r["paired_median_vs_wbe"]
            lines.append(
                f"| {r['strategy']} | {100 * r['found_fraction']:.1f} % | {r['median_time']} | "
                f"{r['median_all']} | {'-' if paired is None else paired} | "
                + " | ".join(f"{c[str(t)]:.3f}" for t in TIMES)
                + " |"
            )
        lines.append("")
    b = doc.get("bound")
    if b:
        lines += [
            f"## Bound on an answer to an alert (Table 1, {b['alerted']} alerted of "
            f"{b['trials']} trials)",
            "",
            "| after the alert | clairvoyant intercept | WBE |",
            "|---|---|---|",
            f"| median s | {b['median_after_alert_s']['clairvoyant']} | "
            f"{b['median_after_alert_s']['wbe']} |",
            f"| mean s | {b['mean_after_alert_s']['clairvoyant']} | "
            f"{b['mean_after_alert_s']['wbe']} |",
            "",
        ]
    return "\n".join(lines)


def main(
    trials: int, jobs: int, seed: int, bound_trials: int, out: Path, args: dict[str, Any]
) -> None:
    doc: dict[str, Any] = {"benchmark": "search_studies", **stamp(args), "trials": trials,
                           "seed": seed, "jobs": jobs, "studies": {}}  # fmt: skip
    kept: dict[str, list[search.TrialResult]] = {}
    horizon = 0.0
    for name, path in STUDIES.items():
        base = parse((ROOT / path).read_bytes(), name)
        horizon = search.flight_time(base)
        rows, _, results, wall = search.main(base, trials, search.STRATEGIES, seed, jobs)
        print(f"{name}: {trials} trials x {len(search.STRATEGIES)} in {wall:.1f} s", flush=True)
        print(search.table(rows), flush=True)
        kept[name] = results
        doc["studies"][name] = {
            "scenario": path,
            "wall_s": round(wall, 2),
            "results": rows,
            "cdf": {s: cdf(results, s) for s in search.STRATEGIES},
        }
    if bound_trials:
        doc["bound"] = bound(bound_trials, seed)
        print(f"bound: {doc['bound']}", flush=True)
    figure(kept, horizon, out.with_suffix(".png"))
    write(doc, out)
    out.with_suffix(".md").write_text(markdown(doc) + "\n")
    print(f"wrote {out}, {out.with_suffix('.md')} and {out.with_suffix('.png')}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(
        prog="python -m bench.search_studies",
        description=__doc__,
        formatter_class=argparse.RawTextHelpFormatter,
    )
    ap.add_argument("--trials", type=int, default=10000)
    ap.add_argument("--jobs", type=int, default=search.default_jobs())
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--bound", type=int, default=2000, help="Table 1 trials for the bound")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "search_studies.json")
    a = ap.parse_args()
    main(a.trials, a.jobs, a.seed, a.bound, a.out, vars(a))
