"""Failover benchmark: how fast the swarm notices a lost UAV and agrees on the new partition.

One `swarm launch` of the 5-UAV paper mission (slowed so it does not end on its
own) with every UAV on `respawn = true`: a random UAV is SIGKILLed every few
seconds and respawned 1 s later, then a random UAV is frozen for 2 s, again and
again. From the launch summary's `convergence` list it reports, per fault kind,
the wall time from the fault until every remaining UAV published the partition
of exactly the remaining set (median, p90, max), and the same for recoveries:
`n` converged, `unconverged` measured but never agreed on, and `missing` the
faults (and recoveries) asked for that the launch never reported at all (the
mission ended first, or the fault never fired). Times that nothing measured are
null in the JSON and "no data" in the table.

    .venv/bin/python -m bench.failover [--kills 20] [--freezes 10] [--seed 1]
"""

from __future__ import annotations

import argparse
import json
import random
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench.results_file import show, stamp, write
from swarm.mission.scenario import parse, timing
from swarm.team.peer import FAILOVER_GRACE_S, TOKEN_GRACE_S

ROOT = Path(__file__).resolve().parents[1]

KILL_EVERY = 4.0  # sim s = wall s at time scale 1
FREEZE_EVERY = 6.0
FREEZE_FOR = 2.0


def scenario_text(timeout: float) -> str:
    text = (ROOT / "launch" / "paper_5uav.toml").read_text()
    text = text.replace(
        'after_find = "return"', 'after_find = "resume"\nrespawn = true\nrespawn_delay = 1.0'
    )
    text = text.replace("speed = 1.5", "speed = 0.1")  # a sweep that outlasts the faults
    text = text.replace("timeout = 300.0", f"timeout = {timeout}")
    return text.replace("time_scale = 10.0", "time_scale = 1.0")


def stats(xs: list[float]) -> dict[str, float | int | None]:
    if not xs:
        return {"n": 0, "median": None, "p90": None, "max": None}
    xs = sorted(xs)
    return {
        "n": len(xs),
        "median": round(statistics.median(xs), 4),
        "p90": round(xs[min(len(xs) - 1, int(0.9 * len(xs)))], 4),
        "max": round(xs[-1], 4),
    }


def main(
    kills: int, freezes: int, seed: int, out: Path, args: dict[str, Any] | None = None
) -> dict[str, Any]:
    print(f"failover: {kills} kills, {freezes} freezes, seed {seed}", flush=True)
    rng = random.Random(seed)
    uavs = [f"uav{k}" for k in range(1, 6)]
    faults: list[str] = []
    t = 5.0
    for _ in range(kills):
        faults += ["--kill", f"{rng.choice(uavs)}@{t:.1f}"]
        t += KILL_EVERY
    for _ in range(freezes):
        faults += ["--freeze", f"{rng.choice(uavs)}@{t:.1f}+{FREEZE_FOR}"]
        t += FREEZE_EVERY
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "failover.toml"
        text = scenario_text(t + 3.0)
        path.write_text(text)
        lease = timing(parse(text.encode(), "failover")).link_lease_s
        summary = Path(tmp) / "s.json"
        t0 = time.monotonic()
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "swarm_cli",
                "launch",
                str(path),
                "--out",
                tmp,
                "--summary",
                str(summary),
                "--no-report",
                "--no-record",
                *faults,
            ],
            cwd=ROOT,
            capture_output=True,
            text=True,
        )
        wall = time.monotonic() - t0
        if not summary.exists():
            raise SystemExit(f"launch failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
        doc = json.loads(summary.read_text())
    by: dict[str, list[float]] = {"kill": [], "respawn": [], "freeze": [], "resume": []}
    unconverged: dict[str, int] = {k: 0 for k in by}
    for c in doc["convergence"]:
        # Changes in one launcher tick share a target: "respawn uav2; kill uav4".
        for kind in {part.split()[0] for part in c["cause"].split("; ") if part.strip()}:
            if kind not in by:
                continue
            if c["converged_s"] is None:
                unconverged[kind] += 1
            else:
                by[kind].append(c["converged_s"])
    # Every kill is followed by a respawn, every freeze by a resume.
    asked = {"kill": kills, "respawn": kills, "freeze": freezes, "resume": freezes}
    results = {
        k: {
            **stats(v),
            "unconverged": unconverged[k],
            "asked": asked[k],
            "missing": max(0, asked[k] - len(v) - unconverged[k]),
        }
        for k, v in by.items()
    }
    result = {
        "benchmark": "failover",
        **stamp(args),
        "seed": seed,
        "wall_s": round(wall, 1),
        "launch_exit": proc.returncode,
        "end_reason": doc["end_reason"],
        # What decides how soon a loss shows: the router's lease of a client, the grace.
        "link_lease_s": lease,
        "token_grace_s": TOKEN_GRACE_S,
        "failover_grace_s": FAILOVER_GRACE_S,
        "faults_fired": len(doc.get("faults") or []),
        "results": results,
        "convergence": doc["convergence"],
    }
    write(result, out)
    print(
        f"failover on {result['machine']}, seed {seed}, {wall:.0f} s wall "
        "(wall seconds from the fault until all UAVs that are up agree)"
    )
    print(
        f"{'event':<10}{'n':>4}{'median':>9}{'p90':>9}{'max':>9}{'unconverged':>13}{'missing':>9}"
    )
    for k, r in results.items():
        print(
            f"{k:<10}{r['n']:>4}{show(r['median'], '.3f'):>9}{show(r['p90'], '.3f'):>9}"
            f"{show(r['max'], '.3f'):>9}{r['unconverged']:>13}{r['missing']:>9}"
        )
    return result


if __name__ == "__main__":
    ap = argparse.ArgumentParser(
        prog="python -m bench.failover", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--kills", type=int, default=20)
    ap.add_argument("--freezes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "failover.json")
    a = ap.parse_args()
    main(a.kills, a.freezes, a.seed, a.out, vars(a))
