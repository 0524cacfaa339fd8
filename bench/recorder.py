"""Recorder throughput: the message rate it records with no loss, and its CPU per 1,000 msg/s.

One real recorder process (`swarm agent recorder`) records a 5-UAV mission while this
process publishes valid poses for uav1..uav5 at rising rates, a few seconds per
step. Each pose carries its step number in `z`, so the recording tells how many of
each step arrived. The recorder's CPU time comes from /proc, per step.

    .venv/bin/python -m bench.recorder [--rates 500,1000,2000,4000,8000] [--seconds 4]
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path
from typing import Any

from agents.runtime.node import Node, free_port, make_config
from bench.procstat import cpu_seconds, rss_mb
from bench.results_file import show, stamp, write
from mcapio import recording as fmt
from schemas.messages import Pose
from swarm.wire import codec
from swarm.wire.keys import Keys

ROOT = Path(__file__).resolve().parents[1]

SCENARIO = ROOT / "launch" / "paper_5uav.toml"
UAVS = ["uav1", "uav2", "uav3", "uav4", "uav5"]
TICK = 0.005


def main(
    rates: list[float], seconds: float, out: Path, args: dict[str, Any] | None = None
) -> dict[str, Any]:
    mission = f"bench_recorder_{os.getpid()}"
    keys = Keys(mission)
    ep = f"tcp/127.0.0.1:{free_port()}"
    epoch = time.time() + 1.0
    with tempfile.TemporaryDirectory() as tmp:
        mcap = Path(tmp) / "bench.mcap"
        log = (Path(tmp) / "recorder.log").open("wb")
        proc = subprocess.Popen(
            [sys.executable, "-m", "swarm_cli", "agent", "recorder", "--scenario", str(SCENARIO)]
            + ["--mission", mission, "--connect", ep, "--epoch", repr(epoch)]
            + ["--time-scale", "1.0", "--out", str(mcap), "--parent", str(os.getpid())],
            cwd=ROOT,
            stdout=log,
            stderr=subprocess.STDOUT,
        )
        steps: list[dict[str, Any]] = []
        try:
            # We are the router the recorder is a client of.
            with Node(make_config([ep], [], lease_s=1.0)) as node:
                deadline = time.monotonic() + 30
                while not node.alive(keys.alive("recorder", "recorder")) and (
                    time.monotonic() < deadline
                ):
                    time.sleep(0.05)
                while time.time() < epoch + 0.5:
                    time.sleep(0.05)
                for step, rate in enumerate(rates):
                    c0, w0 = cpu_seconds(proc.pid), time.monotonic()
                    sent = 0
                    while (elapsed := time.monotonic() - w0) < seconds:
                        due = int(rate * elapsed)
                        while sent < due:
                            uav = UAVS[sent % len(UAVS)]
                            t = time.time() - epoch
                            pose = Pose(
                                uav=uav, t=t, x=5.0, y=5.0, z=float(step), yaw=0.0, mode="wbe"
                            )
                            node.publish(keys.pose(uav), codec.encode(pose))
                            sent += 1
                        time.sleep(TICK)
                    wall = time.monotonic() - w0
                    time.sleep(0.5)  # let the recorder catch up before reading its CPU
                    cpu = cpu_seconds(proc.pid) - c0
                    steps.append(
                        {
                            "target_rate": rate,
                            "sent": sent,
                            "rate": round(sent / wall, 1),
                            "cpu_s": round(cpu, 3),
                            "cpu_pct": round(100 * cpu / (wall + 0.5), 1),
                            "rss_mb": round(rss_mb(proc.pid), 1),
                        }
                    )
                    print(f"step {step}: {sent} poses at {sent / wall:.0f}/s", flush=True)
        finally:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
            log.close()
        with mcap.open("rb") as f:
            rec = fmt.read(f)
        got = Counter(int(r.message.z) for r in rec.records if isinstance(r.message, Pose))
    for k, s in enumerate(steps):
        s["recorded"] = got.get(k, 0)
        s["lost"] = s["sent"] - s["recorded"]
        # Percent of one core per 1,000 msg/s (includes the idle cost: scene, flushes).
        per = s["cpu_pct"] / (s["rate"] / 1000) if s["rate"] > 0 else None
        s["cpu_pct_per_1000_msg_s"] = round(per, 2) if per is not None else None
    clean = [s["rate"] for s in steps if s["lost"] == 0 and s["sent"] > 0]
    doc = {
        "benchmark": "recorder",
        **stamp(args),
        "seconds_per_step": seconds,
        "steps": steps,
        "max_lossless_rate": max(clean, default=None),
    }
    head = f"{'target/s':>9}{'sent/s':>9}{'recorded':>10}{'lost':>7}{'cpu %':>7}{'%/1k msg/s':>11}"
    print("\n" + head)
    for s in steps:
        print(
            f"{s['target_rate']:>9g}{s['rate']:>9.0f}{s['recorded']:>10}{s['lost']:>7}"
            f"{s['cpu_pct']:>7.1f}{show(s['cpu_pct_per_1000_msg_s'], '.2f'):>11}"
        )
    print(f"\nrecorded with no loss up to {show(doc['max_lossless_rate'], '.0f', ' msg/s')}")
    write(doc, out)
    return doc


if __name__ == "__main__":
    ap = argparse.ArgumentParser(
        prog="python -m bench.recorder",
        description=__doc__,
        formatter_class=argparse.RawTextHelpFormatter,
    )
    ap.add_argument("--rates", default="500,1000,2000,4000,8000")
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "recorder.json")
    a = ap.parse_args()
    main([float(x) for x in a.rates.split(",")], a.seconds, a.out, vars(a))
