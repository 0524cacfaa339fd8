"""Scale: 5, 20, 50 and 100 UAVs, as many survivors and 30 observers, at time scale 10.

Each size is one `swarm launch` of a generated 600 m x 600 m scenario in which the
UAVs fly slowly enough (0.05 m/s) that the search outlasts the measurement. While it
runs, /proc is sampled for every agent process: CPU % and RSS per agent kind. From
the recording: messages per second, heartbeats missed against the 5 Hz schedule,
and false "lost" membership events (nothing is killed, so every loss is false).

    .venv/bin/python bench/scale.py [--sizes 5,20,50,100] [--seconds 60]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from results_file import stamp, write  # noqa: E402

from schemas.messages import Event, Heartbeat  # noqa: E402
from swarm.tools import recording as fmt  # noqa: E402

TIME_SCALE = 10.0
HEARTBEAT_HZ = 5.0
KINDS = ("uav", "survivor", "observer", "recorder")


def scenario(n: int, seed: int, observers: int = 30) -> str:
    rng = np.random.default_rng([seed, n])
    side = int(np.ceil(np.sqrt(n)))
    lines = [
        f'description = "scale benchmark: {n} UAVs, {n} survivors, {observers} observers"',
        'strategy = "wbe"',
        f"time_scale = {TIME_SCALE}",
        "timeout = 100000.0",
        f"seed = {seed}",
        "",
        "[environment]",
        "width = 600.0",
        "height = 600.0",
        "cell = 18.0",
    ]
    for k in range(n):
        x = 600.0 * (k % side + 0.5) / side
        y = 600.0 * (k // side + 0.5) / side
        lines += [
            "",
            "[[uavs]]",
            f'id = "uav{k + 1}"',
            f"home = [{x:.1f}, {y:.1f}]",
            "speed = 0.05",
            "altitude = 9.0",
            "footprint_m = 18.0",
            'after_find = "resume"',
        ]
    for k in range(n):
        lines += [
            "",
            "[[survivors]]",
            f'id = "s{k + 1}"',
            f"start = [{rng.uniform(0, 600):.1f}, {rng.uniform(0, 600):.1f}]",
            f"bearing_deg = {rng.uniform(0, 360):.1f}",
            "speed = 0.3",
        ]
    for k in range(observers):
        lines += [
            "",
            "[[observers]]",
            f'id = "obs{k + 1}"',
            f"position = [{rng.uniform(0, 600):.1f}, {rng.uniform(0, 600):.1f}]",
            "radius = 30.0",
        ]
    return "\n".join(lines) + "\n"


def _procs(mission: str) -> dict[int, str]:
    """PID -> agent kind of the mission's agent processes."""
    out: dict[int, str] = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"agent" in cmd and mission.encode() in cmd:
            k = cmd.index(b"agent")
            if k + 1 < len(cmd):
                out[int(d.name)] = cmd[k + 1].decode()
    return out


def _sample(pid: int) -> tuple[float, float] | None:
    """(cpu seconds, RSS MB) of a process, or None if it is gone."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    cpu = (int(stat[11]) + int(stat[12])) / os.sysconf("SC_CLK_TCK")
    rss = next(
        (int(ln.split()[1]) / 1024 for ln in status.splitlines() if ln.startswith("VmRSS")), 0
    )
    return cpu, rss


class Sampler(threading.Thread):
    """CPU % and RSS per agent kind over the steady part of the run."""

    def __init__(self, mission: str, period: float = 5.0) -> None:
        super().__init__(daemon=True)
        self.mission, self.period = mission, period
        self.stop = threading.Event()
        self.first: dict[int, tuple[float, float]] = {}
        self.last: dict[int, tuple[float, float]] = {}
        self.kinds: dict[int, str] = {}
        self.rss: dict[str, list[float]] = defaultdict(list)

    def run(self) -> None:
        while not self.stop.wait(self.period):
            now = time.monotonic()
            for pid, kind in _procs(self.mission).items():
                s = _sample(pid)
                if s is None:
                    continue
                self.kinds[pid] = kind
                self.first.setdefault(pid, (now, s[0]))
                self.last[pid] = (now, s[0])
                self.rss[kind].append(s[1])

    def summary(self) -> dict[str, dict[str, float]]:
        out: dict[str, dict[str, float]] = {}
        for kind in KINDS:
            pids = [p for p, k in self.kinds.items() if k == kind and p in self.first]
            pcts = [
                100 * (self.last[p][1] - self.first[p][1]) / (self.last[p][0] - self.first[p][0])
                for p in pids
                if self.last[p][0] > self.first[p][0]
            ]
            rss = self.rss.get(kind, [])
            if pids:
                out[kind] = {
                    "processes": len(pids),
                    "cpu_pct_mean": round(float(np.mean(pcts)), 2) if pcts else 0.0,
                    "cpu_pct_total": round(float(np.sum(pcts)), 1) if pcts else 0.0,
                    "rss_mb_mean": round(float(np.mean(rss)), 1) if rss else 0.0,
                    "rss_mb_max": round(float(np.max(rss)), 1) if rss else 0.0,
                }
        return out


def one(n: int, seconds: float, seed: int, tmp: Path, observers: int = 30) -> dict[str, Any]:
    path = tmp / f"scale_{n}.toml"
    path.write_text(scenario(n, seed, observers))
    mission = f"bench_scale_{n}_{os.getpid()}"
    summary = tmp / f"scale_{n}.json"
    sampler = Sampler(mission)
    sampler.start()
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "swarm.cli", "launch", str(path), "--mission", mission]
        + ["--time-scale", repr(TIME_SCALE), "--timeout", repr(seconds * TIME_SCALE)]
        + ["--out", str(tmp / "runs"), "--summary", str(summary), "--no-report"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=seconds + 1800,
    )
    wall = time.monotonic() - t0
    sampler.stop.set()
    sampler.join(timeout=10)
    if proc.returncode != 0 or not summary.exists():
        why = (proc.stderr.strip().splitlines() or ["launch failed"])[-1][:300]
        print(f"{n:>4} UAVs: FAILED: {why}", flush=True)
        return {"uavs": n, "agents": 2 * n + observers + 1, "error": why, "per_kind": {}}
    doc = json.loads(summary.read_text())
    with Path(doc["recording"]).open("rb") as f:
        rec = fmt.read(f)
    data = [r for r in rec.records if r.schema != "foxglove.SceneUpdate"]
    beats: dict[str, list[int]] = defaultdict(list)
    lost = 0
    for r in data:
        m = r.message
        if isinstance(m, Heartbeat):
            beats[m.uav].append(r.log_ns)
        elif isinstance(m, Event) and m.kind == "membership":
            fields = dict(tok.split("=", 1) for tok in m.detail.split() if "=" in tok)
            lost += bool(fields.get("lost"))
    span = (data[-1].log_ns - data[0].log_ns) / 1e9 if len(data) > 1 else 0.0
    missed = 0
    worst_gap = 0.0
    for ns in beats.values():
        if len(ns) > 1:
            gaps = np.diff(np.array(ns)) / 1e9
            worst_gap = max(worst_gap, float(gaps.max()))
            missed += int(np.maximum(np.round(gaps * HEARTBEAT_HZ) - 1, 0).sum())
    expected = sum(len(v) for v in beats.values()) + missed
    row = {
        "uavs": n,
        "agents": 2 * n + observers + 1,
        "mission_wall_s": round(doc["wall_time"], 1),
        "launch_wall_s": round(wall, 1),
        "messages": len(data),
        "messages_per_s": round(len(data) / span, 1) if span else 0.0,
        "heartbeats": sum(len(v) for v in beats.values()),
        "missed_heartbeats": missed,
        "missed_pct": round(100 * missed / expected, 2) if expected else 0.0,
        "worst_heartbeat_gap_s": round(worst_gap, 3),
        "false_losses": lost,
        "dropped": sum(c.get("total", 0) for c in (doc.get("dropped") or {}).values()),
        "per_kind": sampler.summary(),
        "end_reason": doc["end_reason"],
    }
    print(
        f"{n:>4} UAVs: {row['messages_per_s']:>8.0f} msg/s, missed hb {row['missed_pct']:.2f}%, "
        f"worst gap {worst_gap:.2f}s, false losses {lost}, "
        + ", ".join(
            f"{k} {v['cpu_pct_mean']:.1f}% {v['rss_mb_mean']:.0f}MB"
            for k, v in row["per_kind"].items()
        ),
        flush=True,
    )
    return row


def main(
    sizes: list[int], seconds: float, seed: int, out: Path, observers: int = 30
) -> dict[str, Any]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            rows.append(one(n, seconds, seed, Path(tmp), observers))
    doc = {
        "benchmark": "scale",
        **stamp(),
        "time_scale": TIME_SCALE,
        "seconds": seconds,
        "observers": observers,
        "rows": rows,
    }
    print(
        f"\n{'UAVs':>5}{'agents':>8}{'msg/s':>9}{'missed hb':>11}{'false lost':>11}"
        f"{'uav cpu%':>9}{'uav MB':>8}{'rec cpu%':>9}{'rec MB':>8}"
    )
    for r in rows:
        if "error" in r:
            print(f"{r['uavs']:>5}{r['agents']:>8}  failed: {r['error'][:60]}")
            continue
        u = r["per_kind"].get("uav", {})
        c = r["per_kind"].get("recorder", {})
        print(
            f"{r['uavs']:>5}{r['agents']:>8}{r['messages_per_s']:>9.0f}"
            f"{r['missed_pct']:>10.2f}%{r['false_losses']:>11}"
            f"{u.get('cpu_pct_mean', 0):>9.1f}{u.get('rss_mb_mean', 0):>8.0f}"
            f"{c.get('cpu_pct_mean', 0):>9.1f}{c.get('rss_mb_mean', 0):>8.0f}"
        )
    write(doc, out)
    return doc


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--sizes", default="5,20,50,100")
    ap.add_argument("--seconds", type=float, default=60.0, help="wall seconds per size")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--observers", type=int, default=30)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "scale.json")
    a = ap.parse_args()
    main([int(x) for x in a.sizes.split(",")], a.seconds, a.seed, a.out, a.observers)
