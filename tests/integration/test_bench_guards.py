"""Regression guards on the benchmarks' claims, at toy sizes, in `make test`.

Each runs a bench script (or `swarm bench search`) small and checks what the
docs/performance.md claims at full size: every fault re-partitions, no
false loss, WBE finds sooner than the lawnmower. They judge outcomes and sim
times only, never wall-clock speed, and each is seeded: the seed is printed (and
named in every failure); BENCH_GUARD_SEED=N reruns them with another seed.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

from tests.integration.conftest import ROOT, swarm_cmd


def seed(default: int) -> int:
    s = int(os.environ.get("BENCH_GUARD_SEED", default))
    print(f"seed {s} (BENCH_GUARD_SEED={s} reruns it)")
    return s


def bench(module: str, out: Path, *args: str, timeout: float = 240.0) -> dict[str, Any]:
    """Run `python -m bench.MODULE` from the repository root writing its JSON to `out`;
    that JSON."""
    proc = subprocess.run(
        [sys.executable, "-m", f"bench.{module}", *args, "--out", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    print(proc.stdout)
    assert proc.returncode == 0, f"bench.{module} failed:\n{proc.stdout}\n{proc.stderr}"
    doc: dict[str, Any] = json.loads(out.read_text())
    return doc


def test_guard_every_fault_converges(tmp_path: Path) -> None:
    """`python -m bench.failover`, 2 kills and 1 freeze of the 5-UAV mission: after each kill, its
    respawn, the freeze and its resume, every UAV that is up came to use the partition of
    exactly those up (the launch saw it happen; how fast is not judged)."""
    s = seed(1)
    kills, freezes = 2, 1
    doc = bench(
        "failover",
        tmp_path / "failover.json",
        *("--kills", str(kills), "--freezes", str(freezes), "--seed", str(s)),
    )
    assert doc["args"] == {
        "kills": kills,
        "freezes": freezes,
        "seed": s,
        "out": str(tmp_path / "failover.json"),
    }
    assert doc["faults_fired"] == kills + freezes, f"seed {s}: {doc['convergence']}"
    asked = {"kill": kills, "respawn": kills, "freeze": freezes, "resume": freezes}
    for kind, n in asked.items():
        r = doc["results"][kind]
        assert r["asked"] == n
        assert r["unconverged"] == 0 and r["missing"] == 0 and r["n"] == n, (
            f"seed {s}: {kind}: {r['n']} of {n} converged, {r['unconverged']} never did, "
            f"{r['missing']} not reported: {doc['convergence']}"
        )


def test_guard_no_false_losses(tmp_path: Path) -> None:
    """`python -m bench.scale`, 5 UAVs for 15 s at time scale 1 with nothing killed: no UAV's
    membership ever lost a UAV that the recording shows alive, and the recording heard the
    UAVs up to the end (so that the zero is a measurement)."""
    s = seed(7)
    doc = bench(
        "scale",
        tmp_path / "scale.json",
        *("--sizes", "5", "--seconds", "15", "--observers", "5", "--seed", str(s)),
    )
    (row,) = doc["rows"]
    assert "error" not in row, f"seed {s}: {row.get('error')}"
    assert row["heartbeats"] > 0 and row["uavs_heard_until"] is not None
    assert row["false_losses"] is not None, f"seed {s}: the recording could not tell: {row}"
    assert row["false_losses"] == 0, f"seed {s}: false losses {row['false_loss_examples']}"
    # Nothing is killed: a UAV lost and never heard again died on its own.
    assert row["unknown_losses"] == 0 and row["losses"] == 0, (
        f"seed {s}: {row['losses']} losses, {row['unknown_losses']} of UAVs never heard again"
    )


def test_guard_wbe_finds_sooner_than_lawnmower(tmp_path: Path) -> None:
    """`swarm bench search`, 48 trials of the Table 1 setup (both strategies see the same
    draws): WBE's median sim time to find is below the lawnmower's, and it finds at least
    as many survivors (so that a lower median is not bought by finding fewer)."""
    s = seed(2026)
    trials = 48
    proc = subprocess.run(
        swarm_cmd(
            "bench",
            "search",
            *("--scenario", "launch/montecarlo_600m.toml", "--trials", str(trials)),
            *("--strategies", "wbe,lawnmower", "--seed", str(s), "--jobs", "1", "--json"),
        ),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    rows = {r["strategy"]: r for r in json.loads(proc.stdout)["results"]}
    wbe, lm = rows["wbe"], rows["lawnmower"]
    print({k: (r["found_fraction"], r["median_time"]) for k, r in rows.items()})
    assert wbe["trials"] == lm["trials"] == trials
    assert wbe["found_fraction"] > 0 and lm["found_fraction"] > 0, f"seed {s}: {rows}"
    assert wbe["found_fraction"] >= lm["found_fraction"], (
        f"seed {s}: WBE found {wbe['found_fraction']:.0%}, lawnmower {lm['found_fraction']:.0%}"
    )
    assert wbe["median_time"] < lm["median_time"], (
        f"seed {s}: median sim s to find: WBE {wbe['median_time']}, lawnmower {lm['median_time']}"
    )
