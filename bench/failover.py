"""Failover benchmark: how fast the swarm notices a lost UAV and agrees on the new partition.

One `swarm launch` of the 5-UAV paper mission (slowed so it does not end on its
own) with every UAV on `respawn = true`: a random UAV is SIGKILLed every few
seconds and respawned 1 s later, then a random UAV is frozen for 2 s, again and
again. From the launch summary's `convergence` list it reports, per fault kind,
the wall time from the fault until every remaining UAV published the partition
of exactly the remaining set (median, p90, max), and the same for recoveries.

    .venv/bin/python bench/failover.py [--kills 20] [--freezes 10] [--seed 1]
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

from results_file import stamp, write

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


def _fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:.3f}"


def main(kills: int, freezes: int, seed: int, out: Path) -> dict[str, object]:
    rng = random.Random(seed)
    uavs = [f"uav{k}" for k in range(1, 6)]
    args: list[str] = []
    t = 5.0
    for _ in range(kills):
        args += ["--kill", f"{rng.choice(uavs)}@{t:.1f}"]
        t += KILL_EVERY
    for _ in range(freezes):
        args += ["--freeze", f"{rng.choice(uavs)}@{t:.1f}+{FREEZE_FOR}"]
        t += FREEZE_EVERY
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "failover.toml"
        path.write_text(scenario_text(t + 3.0))
        summary = Path(tmp) / "s.json"
        t0 = time.monotonic()
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "swarm.cli",
                "launch",
                str(path),
                "--out",
                tmp,
                "--summary",
                str(summary),
                "--no-report",
                "--no-record",
                *args,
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
        kind = c["cause"].split()[0]
        if kind not in by:
            continue
        if c["converged_s"] is None:
            unconverged[kind] += 1
        else:
            by[kind].append(c["converged_s"])
    result = {
        **stamp(),
        "seed": seed,
        "wall_s": round(wall, 1),
        "launch_exit": proc.returncode,
        "heartbeat_timeout_s": 1.0,
        "results": {k: {**stats(v), "unconverged": unconverged[k]} for k, v in by.items()},
        "convergence": doc["convergence"],
    }
    write(result, out)
    print(
        f"failover on {result['machine']}, seed {seed}, {wall:.0f} s wall "
        "(wall seconds from the fault until all UAVs that are up agree)"
    )
    print(f"{'event':<10}{'n':>4}{'median':>9}{'p90':>9}{'max':>9}{'unconverged':>13}")
    for k, r in result["results"].items():  # type: ignore[union-attr]
        print(
            f"{k:<10}{r['n']:>4}{_fmt(r['median']):>9}{_fmt(r['p90']):>9}{_fmt(r['max']):>9}"
            f"{r['unconverged']:>13}"
        )
    return result


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--kills", type=int, default=20)
    ap.add_argument("--freezes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "failover.json")
    a = ap.parse_args()
    main(a.kills, a.freezes, a.seed, a.out)
