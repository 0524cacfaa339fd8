"""Every benchmark runs from the command line, at toy sizes: structure only, never speed.

Each is run as `python -m bench.NAME` from the repository root; bench.failover runs in
tests/integration/test_bench_guards.py, with its claims.
"""

from __future__ import annotations

import json
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from swarm.tools import search
from tests.integration.conftest import ROOT, swarm_cmd


def bench(module: str, *args: str, timeout: float = 300.0) -> subprocess.CompletedProcess[str]:
    """Run `python -m bench.MODULE ARGS` from the repository root."""
    proc = subprocess.run(
        [sys.executable, "-m", f"bench.{module}", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert proc.returncode == 0, f"bench.{module} failed:\n{proc.stdout}\n{proc.stderr}"
    return proc


HEAD = subprocess.run(
    ["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=False
).stdout.strip()


def load(path: Path, **args: Any) -> dict[str, Any]:
    """A bench JSON: stamped with the commit it ran at and every argument as parsed."""
    doc: dict[str, Any] = json.loads(path.read_text())
    assert doc["when"] and doc["machine"]["cpus"] >= 1
    assert doc["command"] == shlex.join(["python", "-m", f"bench.{doc['benchmark']}", *doc["argv"]])
    if HEAD:
        assert doc["commit"] == HEAD and doc["dirty"] == bool(doc["dirty_files"])
    assert doc["args"]["out"] == str(path if "out" not in args else args.pop("out"))
    for k, v in args.items():
        assert doc["args"][k] == v, (k, doc["args"])
    return doc


def bench_search(*argv: str, timeout: float = 300.0) -> subprocess.CompletedProcess[str]:
    """Run `swarm bench search ARGV` from the repository root, to its end."""
    return subprocess.run(
        swarm_cmd("bench", "search", *argv),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_bench_search_json_and_png(tmp_path: Path) -> None:
    png = tmp_path / "cdf.png"
    proc = bench_search(
        "--scenario",
        "launch/montecarlo_600m.toml",
        "--trials",
        "6",
        "--strategies",
        "wbe,lawnmower",
        "--seed",
        "3",
        "--jobs",
        "2",
        "--json",
        "--png",
        str(png),
    )
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    rows = doc["results"]
    assert [r["strategy"] for r in rows] == ["wbe", "lawnmower"]
    for r in rows:
        assert r["trials"] == 6
        for k in ("found_fraction", "median_time", "p90_time", "mean_time", "planning_ms"):
            assert k in r
    assert png.stat().st_size > 1000
    assert "search:" in proc.stderr  # the progress report


def test_bench_search_team_study_reports_the_references() -> None:
    """A team study's JSON: every survivor counted per strategy, beside the bound and the
    oracle, and the reserve it ran with."""
    proc = bench_search(
        *("--scenario", "launch/montecarlo_team5.toml", "--trials", "3", "--seed", "4"),
        *("--strategies", "wbe,oracle", "--reserve", "0", "--jobs", "1", "--json"),
    )
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["reserve"] == [0.0] and doc["uavs"] == 5 and doc["homes"] == "file"
    team = doc["team"]
    assert team["survivors_per_trial"] == 5 and team["trials"] == 3
    rows = {r["strategy"]: r for r in team["rows"]}
    assert list(rows) == ["wbe", "oracle", "bound"]
    assert rows["wbe"]["survivors"] == 15
    assert set(rows["wbe"]["found_by"]) == {str(t) for t in search.FOUND_BY}
    assert rows["wbe"]["vs_bound"]["mean_time"] >= 1.0
    assert "vs_oracle" in rows["wbe"] and "vs_wbe" in rows["oracle"]


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["--scenario", "launch/paper_5uav.toml"], "no [montecarlo] table"),
        (["--scenario", "launch/montecarlo_600m.toml", "--strategies", "greedy"], "--strategies"),
        (["--scenario", "launch/montecarlo_600m.toml", "--trials", "0"], "--trials"),
        (["--scenario", "launch/montecarlo_600m.toml", "--reserve", "1.5"], "--reserve"),
    ],
)
def test_bench_search_bad_input_exits_2(argv: list[str], fragment: str) -> None:
    proc = bench_search(*argv, timeout=60)
    assert proc.returncode == 2
    assert fragment in proc.stderr


def test_team_studies_script(tmp_path: Path) -> None:
    out = tmp_path / "team.json"
    bench("team_studies", "--trials", "2", "--big-trials", "1", "--jobs", "1", "--out", str(out))
    doc = load(out, trials=2, big_trials=1, jobs=1, seed=2026)
    names = [st["name"] for st in doc["studies"]]
    assert len(names) == 7 and "Table 1, reserve 0.1" in names
    for st in doc["studies"]:
        rows = [r["strategy"] for r in st["team"]["rows"]]
        assert rows == ["wbe", "lawnmower", "pmap", "oracle", "bound"], st["name"]
    pds = {st["name"]: st["pd"] for st in doc["studies"]}
    assert pds["5 UAVs, 5 survivors, pd 0.5"] == 0.5 and pds["5 UAVs, 5 survivors"] == 1.0
    md = out.with_suffix(".md").read_text()
    assert all(f"## {n}" in md for n in names)


def test_paper_and_montecarlo_scripts(tmp_path: Path) -> None:
    bench("paper", "--trials", "4", "--jobs", "1", "--out", str(tmp_path))
    doc = load(tmp_path / "paper.json", out=tmp_path, trials=4, jobs=1, seed=2026)
    assert [r["case"] for r in doc["table2"]][:4] == [
        "table2_18m_v06",
        "table2_20m_v06",
        "table2_18m_v03",
        "table2_20m_v03",
    ]
    assert {"T_L", "T_W", "paper_T_L", "paper_T_W"} <= set(doc["table2"][0])
    md = (tmp_path / "paper.md").read_text()
    for r in doc["table2"]:  # our times beside the paper's, as the JSON has them
        assert r["T_L"] is not None and r["T_W"] is not None, r
        row = f"| {r['label']} | {r['T_L']:.0f} | {r['paper_T_L']:.0f} | {r['T_W']:.0f} | "
        assert row in md, row
    out = tmp_path / "mc.json"
    bench("montecarlo", "--trials", "4", "--single", "2", "--jobs", "1", "--out", str(out))
    every = list(search.STRATEGIES)  # the default
    doc = load(out, trials=4, single=2, jobs=1, strategies=every)
    assert doc["trials_per_s_per_core"] > 0
    assert [r["strategy"] for r in doc["results"]] == every
    assert list(doc["single_process"]["ms_per_trial"]) == every
    assert all(r["trials"] == 4 for r in doc["results"])
    bench(
        "montecarlo",
        "--trials",
        "2",
        "--single",
        "1",
        "--jobs",
        "1",
        "--out",
        str(out),
        "--strategies",
        "lawnmower",
    )
    doc = load(out, trials=2, strategies=["lawnmower"])
    assert [r["strategy"] for r in doc["results"]] == ["lawnmower"]
    assert doc["study"]["strategies"] == 1


def test_latency_and_recorder_scripts(tmp_path: Path) -> None:
    out = tmp_path / "lat.json"
    bench("latency", "--alerts", "10", "--out", str(out))
    doc = load(out, alerts=10)
    assert doc["alert_to_replan"]["n"] + doc["alert_to_replan"]["missed"] == 10
    assert doc["zenoh_round_trip"]["n"] > 0
    out = tmp_path / "rec.json"
    bench("recorder", "--rates", "200", "--seconds", "1", "--out", str(out))
    doc = load(out, rates="200", seconds=1.0)
    (step,) = doc["steps"]
    # 200 msg/s for a second is far below what the recorder keeps up with: nothing lost.
    assert step["sent"] > 0 and step["recorded"] == step["sent"], step
    assert doc["max_lossless_rate"] == step["rate"]


def test_scale_and_noise_scripts(tmp_path: Path) -> None:
    out = tmp_path / "scale.json"
    proc = bench("scale", "--sizes", "2", "--seconds", "4", "--observers", "2", "--out", str(out))
    doc = load(out, sizes="2", seconds=4.0, observers=2, seed=7)
    (row,) = doc["rows"]
    assert row["uavs"] == 2 and row["heartbeats"] > 0 and "uav" in row["per_kind"]
    assert row["per_kind"]["router"]["processes"] == 2 and row["all_up_s"] > 0
    assert row["per_kind"]["uav"]["processes"] == 2
    # Losses judged from the recording, which heard the UAVs: a count, not "no data".
    assert row["false_losses"] == 0 and row["losses"] == row["explained_losses"] == 0
    assert "nan" not in proc.stdout.lower()
    out = tmp_path / "noise.json"
    bench("noise", "--rates", "0,200", "--time-scale", "10", "--out", str(out))
    doc = load(out, rates="0,200", time_scale=10.0, seed=6)
    quiet, noisy = doc["rows"]
    assert quiet["sent"] == 0 and quiet["dropped_total"] == 0
    # The junk went out and the receivers refused it, for reasons the summary names.
    assert noisy["sent"] > 0 and noisy["dropped_total"] > 0 and noisy["dropped_by_reason"]
    for r in (quiet, noisy):
        assert r["found"] and r["heartbeats"] > 0 and r["false_losses"] == 0, r
