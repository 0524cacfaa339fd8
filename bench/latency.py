"""Alert-to-replan latency: an observer's alert goes out, the UAV's new plan comes back.

One real UAV agent process (`swarm agent uav`) flies the 18 m Table 2 case. This
process plays the launcher (Start) and the observer: it publishes alerts for s1
whose last known position alternates between two cells, so that every alert makes
the UAV in WBE re-aim and publish a new Plan, and times each alert until the Plan
that answers it arrives. Beside it, in the same run, the bare Zenoh round trip to
an echo process with the same payload. Both are round trips seen from here.

    .venv/bin/python -m bench.latency [--alerts 1000]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents.runtime.node import Node, free_port, make_config
from bench.results_file import show, stamp, write
from schemas.messages import Alert, Plan, Start
from swarm.wire import codec
from swarm.wire.keys import Keys

ROOT = Path(__file__).resolve().parents[1]

SCENARIO = ROOT / "launch" / "table2_18m_v06.toml"
LKPS = [(4.5, 4.5), (13.5, 13.5)]


def echo(listen: str, key_in: str, key_out: str) -> None:
    """The other end of the bare round trip: put back whatever arrives."""
    with Node(make_config([listen], [], lease_s=1.0)) as node:
        node.subscribe(key_in, lambda k, p: node.publish(key_out, p))
        node.liveliness_token(f"{key_in}/@ready")
        sys.stdin.read()  # until the parent closes our stdin


def stats(xs: list[float]) -> dict[str, float | int | None]:
    """n and percentiles in ms; None for each figure if nothing came back."""
    if not xs:
        keys = ("p50_ms", "p90_ms", "p99_ms", "max_ms", "mean_ms")
        return {"n": 0, **dict.fromkeys(keys)}
    a = np.array(xs) * 1000.0
    return {
        "n": len(xs),
        "p50_ms": round(float(np.percentile(a, 50)), 3),
        "p90_ms": round(float(np.percentile(a, 90)), 3),
        "p99_ms": round(float(np.percentile(a, 99)), 3),
        "max_ms": round(float(a.max()), 3),
        "mean_ms": round(float(a.mean()), 3),
    }


def bare_round_trips(n: int, payload: bytes) -> list[float]:
    ep = f"tcp/127.0.0.1:{free_port()}"
    key_in, key_out = "bench/echo/in", "bench/echo/out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "bench.latency", "--echo", ep],
        stdin=subprocess.PIPE,
        cwd=ROOT,
    )
    got = threading.Event()
    out: list[float] = []
    try:
        with Node(make_config([], [ep], lease_s=1.0)) as node:
            node.subscribe(key_out, lambda k, p: got.set())
            deadline = time.monotonic() + 20
            while not node.alive(f"{key_in}/@ready") and time.monotonic() < deadline:
                time.sleep(0.05)
            time.sleep(0.3)
            for _ in range(n + 20):
                got.clear()
                t0 = time.perf_counter()
                node.publish(key_in, payload)
                if got.wait(1.0):
                    out.append(time.perf_counter() - t0)
                time.sleep(0.002)
    finally:
        assert proc.stdin is not None
        proc.stdin.close()
        proc.wait(timeout=10)
    return out[20:]  # the first few warm the links up


def replans(n: int, mission: str) -> tuple[list[float], int]:
    keys = Keys(mission)
    ep = f"tcp/127.0.0.1:{free_port()}"
    epoch = time.time() + 1.0
    log = tempfile.TemporaryFile()  # noqa: SIM115 - the agent writes to it until it stops
    proc = subprocess.Popen(
        [sys.executable, "-m", "swarm_cli", "agent", "uav", "--scenario", str(SCENARIO)]
        + ["--id", "uav1", "--mission", mission, "--connect", ep, "--epoch", repr(epoch)]
        + ["--time-scale", "1.0", "--parent", str(os.getpid())],
        cwd=ROOT,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    answered: dict[int, float] = {}
    lock = threading.Lock()
    latencies: list[float] = []
    missed = 0
    try:
        # We are the router the UAV is a client of.
        with Node(make_config([ep], [], lease_s=1.0)) as node:
            want = {"lkp": None, "sent": 0.0}
            done = threading.Event()

            def on_plan(key: str, payload: bytes) -> None:
                try:
                    plan = codec.decode_as(Plan, payload)
                except codec.DecodeError:
                    return
                now = time.perf_counter()
                with lock:
                    if plan.lkp is not None and tuple(plan.lkp) == want["lkp"]:
                        answered[len(answered)] = now - float(want["sent"] or 0.0)
                        done.set()

            node.subscribe(keys.plan("uav1"), on_plan)
            deadline = time.monotonic() + 30
            while not node.alive(keys.alive("uav", "uav1")) and time.monotonic() < deadline:
                time.sleep(0.05)
            start = Start(t=0.0, epoch=epoch, time_scale=1.0)
            node.publish(keys.start, codec.encode(start))
            while time.time() < epoch + 0.5:
                time.sleep(0.05)
            for k in range(n + 10):
                lkp = LKPS[k % 2]
                t = time.time() - epoch
                alert = Alert(
                    observer="obs1",
                    t=t,
                    survivor="s1",
                    lkp=lkp,
                    heading=-0.785,
                    speed=0.6,
                    t_seen=t,
                )
                done.clear()
                with lock:
                    want["lkp"] = lkp
                    want["sent"] = time.perf_counter()
                node.publish(keys.alert("obs1"), codec.encode(alert))
                if done.wait(1.0):
                    if k >= 10:
                        latencies.append(answered[len(answered) - 1])
                elif k >= 10:
                    missed += 1
                time.sleep(0.005)
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
        log.close()
    return latencies, missed


def main(n: int, out: Path, args: dict[str, Any] | None = None) -> dict[str, Any]:
    mission = f"bench_latency_{os.getpid()}"
    sample = Alert(
        observer="obs1", t=1.0, survivor="s1", lkp=LKPS[0], heading=0.0, speed=0.6, t_seen=1.0
    )
    lat, missed = replans(n, mission)
    bare = bare_round_trips(n, codec.encode(sample))
    doc = {
        "benchmark": "latency",
        **stamp(args),
        "alerts": n,
        "alert_to_replan": stats(lat) | {"missed": missed},
        "zenoh_round_trip": stats(bare),
    }
    print(f"{'':<22}{'n':>6}{'p50 ms':>9}{'p90 ms':>9}{'p99 ms':>9}{'max ms':>9}")
    for name, key in (
        ("alert -> new plan", "alert_to_replan"),
        ("zenoh round trip", "zenoh_round_trip"),
    ):
        s = doc[key]
        print(
            f"{name:<22}{s['n']:>6}"
            + "".join(f"{show(s[k], '.2f'):>9}" for k in ("p50_ms", "p90_ms", "p99_ms", "max_ms"))
        )
    print(f"alerts with no plan within 1 s: {missed}")
    write(doc, out)
    return doc


if __name__ == "__main__":
    ap = argparse.ArgumentParser(
        prog="python -m bench.latency",
        description=__doc__,
        formatter_class=argparse.RawTextHelpFormatter,
    )
    ap.add_argument("--alerts", type=int, default=1000)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "latency.json")
    ap.add_argument("--echo", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.echo:
        echo(a.echo, "bench/echo/in", "bench/echo/out")
    else:
        main(a.alerts, a.out, vars(a))
