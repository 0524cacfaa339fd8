"""Idle cost of agent processes: resident memory and CPU of one UAV, survivor and observer.

Launches a small mission at time scale 1 (no recorder, no figures): the paper's
10 m x 10 m physical test with the UAV slowed to 1 cm/s, so that it searches
but finds nobody for the whole run. After a warm-up it reads each agent's
/proc/PID/stat (user + system CPU) and /proc/PID/status (VmRSS) over a window:
CPU is a percentage of one core, RSS the largest sample. `--env KEY=VALUE` is
set in the launch's environment, so every process of the mission inherits it
(e.g. ZENOH_RUNTIME).

    .venv/bin/python -m bench.agents_idle [--warmup 8] [--window 20] [--env K=V]
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bench.procstat import agent_processes, cpu_seconds, memory_mb, threads
from bench.results_file import stamp, write

ROOT = Path(__file__).resolve().parents[1]
KINDS = ("uav", "survivor", "observer")


@dataclass
class Agent:
    """One measured agent process."""

    kind: str
    ident: str
    pid: int


def children(parent: int) -> list[Agent]:
    """The `swarm agent uav|survivor|observer` processes started by `parent`."""
    out = [
        Agent(a.kind, a.ident, a.pid)
        for a in agent_processes(parent=parent)
        if a.kind in KINDS and a.ident is not None
    ]
    return sorted(out, key=lambda a: (KINDS.index(a.kind), a.ident))


def measure(agents: list[Agent], window: float) -> list[dict[str, Any]]:
    """CPU % of one core over `window` wall seconds and the memory at the largest RSS seen."""
    t0 = time.monotonic()
    cpu0 = {a.pid: cpu_seconds(a.pid) for a in agents}
    mem = {a.pid: memory_mb(a.pid) for a in agents}
    while time.monotonic() - t0 < window:
        time.sleep(min(1.0, max(0.0, window - (time.monotonic() - t0))))
        for a in agents:
            now = memory_mb(a.pid)
            if now["rss_mb"] > mem[a.pid]["rss_mb"]:
                mem[a.pid] = now
    wall = time.monotonic() - t0
    return [
        {
            "kind": a.kind,
            "id": a.ident,
            **{k: round(v, 1) for k, v in mem[a.pid].items()},
            "cpu_pct": round(100.0 * (cpu_seconds(a.pid) - cpu0[a.pid]) / wall, 3),
            "threads": threads(a.pid),
        }
        for a in agents
    ]


def scenario_text(path: Path) -> str:
    """The scenario with its UAVs slowed so that the mission does not end while we measure."""
    return re.sub(r"(?m)^speed = [0-9.]+$", "speed = 0.01", path.read_text(), count=1)


def main(
    scenario: Path,
    warmup: float,
    window: float,
    env: dict[str, str],
    out: Path | None,
    args: dict[str, Any] | None = None,
) -> dict[str, Any]:
    timeout = warmup + window + 30.0  # sim s = wall s at time scale 1; we stop it first
    with tempfile.TemporaryDirectory() as tmp:
        slow = Path(tmp) / scenario.name
        slow.write_text(scenario_text(scenario))
        cmd = [sys.executable, "-m", "swarm_cli", "launch", str(slow), "--time-scale", "1"]
        cmd += ["--timeout", str(timeout), "--out", tmp, "--no-record", "--no-report"]
        launch = subprocess.Popen(
            cmd,
            cwd=ROOT,
            env={**os.environ, **env},
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            deadline = time.monotonic() + 60.0
            agents: list[Agent] = []
            while time.monotonic() < deadline and launch.poll() is None:
                agents = children(launch.pid)
                if {a.kind for a in agents} == set(KINDS):
                    break
                time.sleep(0.2)
            else:
                raise SystemExit(f"launch of {scenario} did not start one agent of each kind")
            time.sleep(warmup)
            rows = measure(agents, window)
        finally:
            launch.send_signal(signal.SIGINT)
            try:
                launch.wait(20.0)
            except subprocess.TimeoutExpired:
                launch.kill()
    result = {
        "benchmark": "agents_idle",
        **stamp(args),
        "scenario": str(scenario.relative_to(ROOT) if scenario.is_relative_to(ROOT) else scenario),
        "warmup_s": warmup,
        "window_s": window,
        "env": env,
        "agents": rows,
    }
    if out is not None:
        write(result, out)
    extra = " ".join(f"{k}={v}" for k, v in env.items())
    print(f"agents over {window:.0f} s wall after {warmup:.0f} s, time scale 1 {extra}".rstrip())
    print(f"{'kind':<10}{'id':<6}{'RSS MB':>8}{'anon':>7}{'file':>7}{'CPU %':>8}{'threads':>9}")
    for r in rows:
        mem = f"{r['rss_mb']:>8.1f}{r['anon_mb']:>7.1f}{r['file_mb']:>7.1f}"
        print(f"{r['kind']:<10}{r['id']:<6}{mem}{r['cpu_pct']:>8.2f}{r['threads']:>9}")
    return result


if __name__ == "__main__":
    ap = argparse.ArgumentParser(
        prog="python -m bench.agents_idle", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--scenario", type=Path, default=ROOT / "launch" / "physical_10m.toml")
    ap.add_argument("--warmup", type=float, default=8.0, help="wall s before measuring")
    ap.add_argument("--window", type=float, default=20.0, help="wall s measured")
    ap.add_argument("--env", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "agents_idle.json")
    ap.add_argument("--no-write", action="store_true", help="print only")
    a = ap.parse_args()
    pairs = dict(e.split("=", 1) for e in a.env)
    main(a.scenario.resolve(), a.warmup, a.window, pairs, None if a.no_write else a.out, vars(a))
