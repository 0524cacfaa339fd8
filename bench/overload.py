"""Overload: 150 UAVs (1.5 times the 100 that hold), then the load drops, and does it recover?

One `swarm launch` of bench/scale.py's generated scenario at `--uavs` (150 survivors,
30 observers, time scale 1, run to its timeout). At `--shed-at` wall seconds after the
epoch the launcher kills `--shed` of the UAVs (every third one, so that the rest of the
team spreads over the whole area), which takes their share of the two cores off the
machine. The recording is then judged in two windows, the loaded one (from
`--settle` s after the epoch to the shed) and the relieved one (from `--settle` s after
the shed to the end), for the UAVs that flew through the whole window:

- heartbeats missed against their 1 Hz schedule, and the worst gap;
- the slowest UAV's pose rate at the recorder;
- false losses (`bench/losses.py`): a loss nobody's fault explains of a UAV heard later;
- the machine's busy CPU (from /proc/stat), of its 2 cores.

Before the shed it also gives the alert reaction (as bench/scale.py) and the set-up time.
"What breaks first" is the first of these to go wrong in the loaded window; "recovers"
means that in the relieved window no heartbeat is missed, every pose rate is 9.5 Hz or
more and no loss is false.

    .venv/bin/python -m bench.overload [--uavs 150] [--shed 50] [--shed-at 150] [--seconds 300]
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

from bench import losses
from bench.procstat import machine_ticks
from bench.results_file import ROOT, stamp, write
from bench.scale import HEARTBEAT_HZ, TIME_SCALE, reaction_ms, scenario
from mcapio import recording as fmt
from schemas.messages import Heartbeat, MembershipChange, Pose


class MachineCpu(threading.Thread):
    """The machine's busy fraction of all its cores, sampled from /proc/stat each second."""

    def __init__(self) -> None:
        super().__init__(daemon=True)
        self.stop = threading.Event()
        self.samples: list[tuple[float, float]] = []  # (wall, busy % of all cores)

    def run(self) -> None:
        busy0, total0 = machine_ticks()
        while not self.stop.wait(1.0):
            busy, total = machine_ticks()
            if total > total0:
                self.samples.append((time.time(), 100.0 * (busy - busy0) / (total - total0)))
            busy0, total0 = busy, total

    def mean(self, a: float, b: float) -> float | None:
        xs = [v for w, v in self.samples if a <= w < b]
        return round(float(np.mean(xs)), 1) if xs else None


def window(
    msgs: list[Any], log_ns: list[int], a: float, b: float, uavs: set[str]
) -> dict[str, Any]:
    """Heartbeats, poses and false losses of `uavs` between sim times a and b."""
    beats: dict[str, list[float]] = defaultdict(list)
    poses: dict[str, list[int]] = defaultdict(list)
    for m, ns in zip(msgs, log_ns, strict=True):
        if isinstance(m, Heartbeat) and m.uav in uavs and a <= m.t < b:
            beats[m.uav].append(m.t)
        elif isinstance(m, Pose) and m.uav in uavs and a <= m.t < b:
            poses[m.uav].append(ns)
    missed = 0
    expected = 0
    worst = 0.0
    for u in uavs:
        ts = np.array(sorted(beats.get(u, [])))
        # From the window's start to its end: a UAV silent throughout misses them all.
        edges = np.concatenate([[a], ts, [b]])
        gaps = np.diff(edges)
        worst = max(worst, float(gaps[1:-1].max()) if len(ts) > 1 else b - a)
        missed += int(np.maximum(np.round(gaps * HEARTBEAT_HZ) - 1, 0).sum())
        expected += int(round((b - a) * HEARTBEAT_HZ))
    rates = [
        (len(v) - 1) / ((v[-1] - v[0]) / 1e9)
        for u, v in poses.items()
        if len(v) > 2 and v[-1] > v[0]
    ]
    rates += [0.0] * len(uavs - set(poses))
    judged = [m for m in msgs if not (isinstance(m, MembershipChange) and not a <= m.t < b)]
    lo = losses.judge(judged)
    return {
        "from_t": round(a, 1),
        "to_t": round(b, 1),
        "uavs": len(uavs),
        "missed_heartbeats": missed,
        "missed_pct": round(100.0 * missed / expected, 2) if expected else None,
        "worst_heartbeat_gap_s": round(worst, 3),
        "slowest_pose_hz": round(min(rates), 2) if rates else None,
        "losses": lo.total,
        "false_losses": lo.false_or_none(),
        "unknown_losses": lo.unknown,
        "false_examples": lo.false_examples,
    }


def healthy(w: dict[str, Any]) -> bool:
    return (
        w["missed_heartbeats"] == 0
        and w["slowest_pose_hz"] is not None
        and w["slowest_pose_hz"] >= 9.5
        and w["false_losses"] == 0
    )


def first_broken(w: dict[str, Any]) -> list[str]:
    """What is wrong in a window, in the order a user would notice it."""
    out = []
    if w["slowest_pose_hz"] is None or w["slowest_pose_hz"] < 9.5:
        out.append(f"poses: the slowest UAV's at {w['slowest_pose_hz']} Hz")
    if w["missed_heartbeats"]:
        out.append(
            f"heartbeats: {w['missed_pct']} % missed, worst gap {w['worst_heartbeat_gap_s']} s"
        )
    if w["false_losses"]:
        out.append(f"false losses: {w['false_losses']}")
    return out


def main(a: argparse.Namespace) -> dict[str, Any]:
    n = a.uavs
    shed = {f"uav{k}" for k in range(3, n + 1, 3)}
    shed = set(sorted(shed, key=lambda u: int(u[3:]))[: a.shed])
    kept = {f"uav{k}" for k in range(1, n + 1)} - shed
    print(
        f"overload: {n} UAVs, killing {len(shed)} at t={a.shed_at:g} s, seed {a.seed}", flush=True
    )
    with tempfile.TemporaryDirectory() as tmp_:
        tmp = Path(tmp_)
        path = tmp / f"overload_{n}.toml"
        path.write_text(scenario(n, a.seed, a.observers, stop_early=False))
        summary = tmp / "summary.json"
        kills = [x for u in sorted(shed) for x in ("--kill", f"{u}@{a.shed_at:g}")]
        cpu = MachineCpu()
        cpu.start()
        proc = subprocess.run(
            [sys.executable, "-m", "swarm_cli", "launch", str(path)]
            + ["--mission", f"bench_overload_{os.getpid()}", "--time-scale", repr(TIME_SCALE)]
            + ["--timeout", repr(a.seconds), "--out", str(tmp / "runs"), "--summary", str(summary)]
            + ["--no-report", *kills],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=a.seconds + 1800,
        )
        cpu.stop.set()
        if not summary.exists():
            raise SystemExit(f"overload: launch failed: {proc.stderr.strip()[-300:]}")
        doc = json.loads(summary.read_text())
        with Path(doc["recording"]).open("rb") as f:
            rec = fmt.read(f)
    data = [r for r in rec.records if not isinstance(r.message, dict)]
    msgs = [r.message for r in data]
    ns = [r.log_ns for r in data]
    # Sim time at ts 1 is wall seconds since the epoch; the recorder's log times are wall.
    starts = [m for m in msgs if isinstance(m, Heartbeat)]
    epoch_wall = None
    if starts:
        first = next(r for r in data if isinstance(r.message, Heartbeat))
        epoch_wall = first.log_ns / 1e9 - first.message.t / TIME_SCALE
    loaded = window(msgs, ns, a.settle, a.shed_at, kept | shed)
    relieved = window(msgs, ns, a.shed_at + a.settle, a.seconds, kept)
    react, queued = reaction_ms(data)
    out: dict[str, Any] = {
        "benchmark": "overload",
        **stamp(vars(a)),
        "uavs": n,
        "shed": len(shed),
        "all_up_s": doc.get("setup_s"),
        "end_reason": doc["end_reason"],
        "reaction_p50_ms": round(float(np.percentile(react, 50)), 1) if react else None,
        "reaction_p99_ms": round(float(np.percentile(react, 99)), 1) if react else None,
        "queued_alerts": len(queued),
        "alerted": sum(1 for s in doc["survivors"] if s["alerted"]),
        "alerted_found": sum(1 for s in doc["survivors"] if s["alerted"] and s["found"]),
        "loaded": loaded,
        "relieved": relieved,
        "machine_busy_pct": {
            "loaded": cpu.mean(epoch_wall + a.settle, epoch_wall + a.shed_at)
            if epoch_wall
            else None,
            "relieved": (
                cpu.mean(epoch_wall + a.shed_at + a.settle, epoch_wall + a.seconds)
                if epoch_wall
                else None
            ),
        },
        "breaks_first": first_broken(loaded),
        "recovers": healthy(relieved),
    }
    for name in ("loaded", "relieved"):
        w = out[name]
        print(
            f"  {name:>8} t={w['from_t']:g}..{w['to_t']:g}: {w['uavs']} UAVs, machine"
            f" {out['machine_busy_pct'][name]} % busy, heartbeats missed {w['missed_pct']} %"
            f" (worst gap {w['worst_heartbeat_gap_s']} s), slowest poses {w['slowest_pose_hz']} Hz,"
            f" false losses {losses.cell(w['false_losses'], w['unknown_losses'])} of {w['losses']}"
        )
    print(
        f"  set-up {out['all_up_s']} s; reaction p50/p99 {out['reaction_p50_ms']}/"
        f"{out['reaction_p99_ms']} ms ({out['queued_alerts']} queued); found"
        f" {out['alerted_found']}/{out['alerted']} alerted"
    )
    print(f"  breaks first: {'; '.join(out['breaks_first']) or 'nothing'}")
    print(f"  recovers when the load drops: {'yes' if out['recovers'] else 'no'}")
    write(out, a.out if a.out.is_absolute() else ROOT / a.out)
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(
        prog="python -m bench.overload",
        description=__doc__,
        formatter_class=argparse.RawTextHelpFormatter,
    )
    ap.add_argument("--uavs", type=int, default=150)
    ap.add_argument("--shed", type=int, default=50, help="UAVs killed to drop the load")
    ap.add_argument("--shed-at", type=float, default=150.0, help="sim s (= wall s) of the kills")
    ap.add_argument("--seconds", type=float, default=300.0, help="sim s (= wall s) in all")
    ap.add_argument("--settle", type=float, default=20.0, help="s skipped at a window's start")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--observers", type=int, default=30)
    ap.add_argument("--out", type=Path, default=Path("bench/results/overload.json"))
    main(ap.parse_args())
