"""The team studies: N UAVs and M survivors per trial, every strategy on the same draws,
beside the clairvoyant bound and the oracle team; Table 1 at reserve 0 and 0.1; and a
camera that misses (pd 1, 0.8 and 0.5 a pass) on the 5-UAV team.

Writes bench/results/team_studies.json (every study's team summary, see
`swarm.tools.search.team_summary`) and bench/results/team_studies.md (the tables).

    .venv/bin/python -m bench.team_studies [--trials 2000] [--big-trials 200] [--jobs 2]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from bench.results_file import stamp, write
from schemas.scenario import Scenario
from swarm.mission.scenario import parse
from swarm.tools import search

ROOT = Path(__file__).resolve().parents[1]
NAMES = [*search.STRATEGIES, search.ORACLE, search.BOUND]


def studies(big: int, trials: int) -> list[tuple[str, str, dict[str, float], int]]:
    """(name, scenario, overrides, trials) of every study."""
    return [
        ("Table 1, reserve 0 (the paper's reading)", "launch/montecarlo_600m.toml", {}, trials),
        ("Table 1, reserve 0.1", "launch/montecarlo_600m.toml", {"reserve": 0.1}, trials),
        ("5 UAVs, 5 survivors", "launch/montecarlo_team5.toml", {}, trials),
        ("5 UAVs, 5 survivors, pd 0.8", "launch/montecarlo_team5.toml", {"pd": 0.8}, trials),
        ("5 UAVs, 5 survivors, pd 0.5", "launch/montecarlo_team5.toml", {"pd": 0.5}, trials),
        ("mixed speeds (6 to 18 m/s), 5 survivors", "launch/montecarlo_mixed.toml", {}, trials),
        ("10 UAVs, 20 survivors, 1200 m", "launch/montecarlo_team10.toml", {}, big),
    ]


def _scenario(path: str, overrides: dict[str, float]) -> Scenario:
    base = parse((ROOT / path).read_bytes(), Path(path).stem)
    if "reserve" in overrides:
        base = search.with_reserve(base, overrides["reserve"])
    if "pd" in overrides:
        base = search.with_pd(base, overrides["pd"])
    return base


def markdown(doc: dict[str, Any]) -> str:
    lines = [
        f"# Team studies (seed {doc['seed']}, commit {str(doc.get('commit'))[:10]})",
        "",
        "Found by T: the fraction of all survivors found by T s. mean s: the mean time to",
        "find a survivor, an unfound one counted at the horizon (the flight time);",
        "common: the same over the survivors every strategy and the oracle found.",
        "/bound and /oracle: the ratio of mean s, and of the fraction found by 300 s.",
        "vs WBE by 300 s: points more survivors found by 300 s than WBE on the same",
        "draws, with its 95 % confidence interval.",
        "",
    ]
    for st in doc["studies"]:
        team = st["team"]
        lines += [
            f"## {st['name']}",
            "",
            f"`{st['scenario']}`, {team['trials']} trials x {team['survivors_per_trial']} "
            f"survivors, {st['uavs']} UAVs (homes: {st['homes']}), reserve "
            f"{', '.join(f'{r:g}' for r in st['reserve'])}, pd {st['pd']:g} a pass, "
            f"horizon {team['horizon_s']:g} s, {st['wall_s']} s on {doc['jobs']} jobs",
            "",
            "| strategy | "
            + " | ".join(f"by {t} s" for t in search.FOUND_BY)
            + " | all found | mean s | common | dist m | /bound mean | /bound 300 s"
            " | /oracle mean | /oracle 300 s | vs WBE by 300 s |",
            "|---" * (len(search.FOUND_BY) + 10) + "|",
        ]
        for r in team["rows"]:
            fb = " | ".join(f"{100 * r['found_by'][str(t)]:.1f} %" for t in search.FOUND_BY)
            b, o = r.get("vs_bound"), r.get("vs_oracle")
            d = r.get("vs_wbe", {}).get("found_by_diff", {}).get("300")
            cells = [
                f"{100 * r['all_found']:.1f} %",
                f"{r['mean_time_s']:.1f}",
                _num(r["mean_time_common_s"], ".1f"),
                _num(r["mean_distance"], ".0f"),
                _num(b and b["mean_time"], ".2f"),
                _num(b and b["found_by"]["300"], ".2f"),
                _num(o and o["mean_time"], ".2f"),
                _num(o and o["found_by"]["300"], ".2f"),
                "-" if d is None else f"{100 * d['mean']:+.1f} ± {100 * d['ci95']:.1f}",
            ]
            lines.append(f"| {r['strategy']} | {fb} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def _num(x: float | None, fmt: str) -> str:
    return "-" if x is None or x != x or x in (float("inf"), float("-inf")) else format(x, fmt)


def main(trials: int, big: int, jobs: int, seed: int, out: Path, args: dict[str, Any]) -> None:
    doc: dict[str, Any] = {"benchmark": "team_studies", **stamp(args), "seed": seed,
                           "jobs": jobs, "studies": []}  # fmt: skip
    for name, path, overrides, n in studies(big, trials):
        base = _scenario(path, overrides)
        t0 = time.monotonic()
        results = search.run(base, n, NAMES, seed, jobs, search.Progress(search.sys.stderr, name))
        wall = time.monotonic() - t0
        team = search.team_summary(results, NAMES, search.flight_time(base))
        assert base.montecarlo is not None
        doc["studies"].append(
            {
                "name": name,
                "scenario": path,
                "overrides": overrides,
                "uavs": len(base.uavs),
                "homes": base.montecarlo.homes,
                "reserve": search.reserves(base),
                "pd": round(search.pass_pd(base), 4),
                "wall_s": round(wall, 1),
                "team": team,
            }
        )
        print(f"{name}: {n} trials in {wall:.1f} s", flush=True)
        print(search.team_table(team), flush=True)
    write(doc, out)
    out.with_suffix(".md").write_text(markdown(doc) + "\n")
    print(f"wrote {out} and {out.with_suffix('.md')}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(
        prog="python -m bench.team_studies",
        description=__doc__,
        formatter_class=argparse.RawTextHelpFormatter,
    )
    ap.add_argument("--trials", type=int, default=2000)
    ap.add_argument("--big-trials", type=int, default=200, help="trials of the 10-UAV study")
    ap.add_argument("--jobs", type=int, default=search.default_jobs())
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "team_studies.json")
    a = ap.parse_args()
    main(a.trials, a.big_trials, a.jobs, a.seed, a.out, vars(a))
