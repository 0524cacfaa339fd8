"""The Foxglove scene and the live view: /scene bytes per second and the viewer's CPU.

Two parts, on bench/scale.py's generated 600 m scenario (n UAVs, n survivors, 30
observers), at time scale 1 so that sim and wall seconds are the same:

- In process (`--sim-sizes`): the mission runs on the in-memory engine for
  `--seconds`, and its messages, with every UAV's 10 Hz Pose made from its plan as
  the UAV agent makes it, go through the recorder's `Derived` at its 0.2 s ticks
  and into a recording written by the recorder's writer. Measured: the `/scene`
  channel's bytes per second as sent (a snapshot every 5 s, deltas between) and,
  side by side at the same ticks, the whole scene every tick (what /scene was
  before); the recording's size and /scene's share. This is the mission as its
  agents would fly it, whatever the machine.
- Launched (`--launch-sizes`): one `swarm launch --view` per size, with a
  WebSocket client subscribed to every channel the viewer advertises for the whole
  run. From /proc once a second: the viewer's and the recorder's CPU; from the
  recording, /scene bytes per second and the file's size; from the client, bytes
  received. At 100 UAVs this machine (2 cores, 233 processes) starves the UAV
  agents (bench/results/scale.json), so those figures are of a starved mission.

    .venv/bin/python -m bench.scene [--sim-sizes 5,100] [--launch-sizes 5,100] [--seconds 300]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
from websockets.exceptions import WebSocketException

from agents.runtime.node import free_port
from bench import scale
from bench.results_file import show, stamp, write
from mcapio import recording as fmt
from mcapio.recording import RecordingWriter
from mcapio.sim_log import in_time_order, poses_on_plans, record
from schemas.foxglove import SCENE_TOPIC
from schemas.messages import Start
from swarm.mission.scenario import parse
from swarm.sim import mission as sim
from swarm.view import scene as sc
from swarm.view.derived import SCENE_PERIOD_S, Derived
from swarm.wire.keys import Keys
from tests.foxglove_ws import FoxgloveClient

ROOT = Path(__file__).resolve().parents[1]

POSE_HZ = 10.0


class Watcher(threading.Thread):
    """A Foxglove WebSocket client (tests/foxglove_ws.py) on a thread of its own: it
    subscribes to every channel the viewer advertises and counts what comes, until `stop`
    is set or the viewer closes the connection."""

    def __init__(self, port: int) -> None:
        super().__init__(daemon=True)
        self.port = port
        self.stop = threading.Event()
        self.client: FoxgloveClient | None = None

    def run(self) -> None:
        url = f"ws://127.0.0.1:{self.port}"
        while self.client is None:
            if self.stop.is_set():
                return
            try:
                self.client = FoxgloveClient.connect(url, 1.0, keep=False)
            except (OSError, WebSocketException):
                self.stop.wait(0.2)  # the viewer is not up yet
        with self.client as c:
            c.subscribe_all()
            try:
                c.wait_for(lambda _: self.stop.is_set(), math.inf)
            except WebSocketException:
                return  # the viewer closed the connection

    @property
    def bytes(self) -> Counter[str]:
        """Payload bytes received (Message Data headers not included), by topic."""
        return self.client.payload_bytes if self.client else Counter()

    @property
    def messages(self) -> int:
        """Messages received."""
        return self.client.frames.total() if self.client else 0

    @property
    def span(self) -> float:
        """Wall seconds from the first message received to the last."""
        c = self.client
        if c is None or c.first_wall is None or c.last_wall is None:
            return 0.0
        return c.last_wall - c.first_wall


def kb(v: float | None) -> str:
    return show(None if v is None else v / 1e3, ".1f")


def per_s(v: float, span: float) -> int | None:
    return round(v / span) if span > 0 else None


def whole_every_tick(rec: fmt.Recording, t0_ns: int, t1_ns: int) -> int:
    """Bytes of the whole scene every SCENE_PERIOD_S of log time from t0 to t1, fed the
    recording's bus messages as they arrived."""
    scenario = rec.scenario()
    assert scenario is not None
    starts = [r.message for r in rec.records if isinstance(r.message, Start)]
    epoch, ts = (starts[0].epoch, starts[0].time_scale) if starts else (t0_ns / 1e9, 1.0)
    b = sc.SceneBuilder(scenario)
    bus = [r for r in rec.records if r.message is not None and not isinstance(r.message, dict)]
    bus.sort(key=lambda r: r.log_ns)
    total, k = 0, 0
    step = int(SCENE_PERIOD_S * 1e9)
    for tick in range(t0_ns, t1_ns + 1, step):
        while k < len(bus) and bus[k].log_ns <= tick:
            b.take(bus[k].message)  # type: ignore[arg-type]
            k += 1
        total += len(sc.encode(b.update(tick, max((tick / 1e9 - epoch) * ts, 0.0))))
    return total


def in_process(n: int, seconds: float, seed: int, tmp: Path) -> dict[str, Any]:
    """The mission on the in-memory engine, its messages (and 10 Hz Poses) through the
    recorder's Derived and writer, at time scale 1."""
    text = scale.scenario(n, seed)
    scenario = parse(text.encode(), f"scene_{n}")
    keys = Keys(f"scene_{n}")
    t_run = time.process_time()
    log = sim.run(scenario, t_max=seconds, keep_log=True).log or []
    t_run = time.process_time() - t_run
    alt = {u.id: u.altitude for u in scenario.uavs}
    derived = Derived(scenario, keys)
    path = tmp / f"scene_{n}.mcap"
    poses = poses_on_plans(log, alt, seconds, 1.0 / POSE_HZ)
    items = in_time_order(log, [(p.t, p) for p in poses])
    sent = snap_bytes = snaps = whole = 0
    cpu = 0.0
    with path.open("wb") as stream:
        writer = RecordingWriter(stream)
        writer.metadata("scenario", {"toml": text, "mission": keys.mission})

        def put(topic: str, schema: str, data: bytes, t: float) -> None:
            writer.write(topic, schema, data, int(t * 1e9), int(t * 1e9))

        def feed(msg: Any, t: float) -> None:
            nonlocal cpu
            record(writer, keys, t, msg)
            c0 = time.process_time()
            outs = derived.take(msg, int(t * 1e9))
            cpu += time.process_time() - c0
            for o in outs:
                put(o.topic, o.schema, o.data, t)

        k, t = 0, 0.0
        while t <= seconds:
            while k < len(items) and items[k][0] <= t:
                feed(items[k][1], items[k][0])
                k += 1
            c0 = time.process_time()
            outs = derived.tick(t, t, int(t * 1e9))
            cpu += time.process_time() - c0
            for o in outs:
                put(o.topic, o.schema, o.data, t)
                if o.topic == SCENE_TOPIC:
                    sent += len(o.data)
                    if _is_snapshot(json.loads(o.data)):
                        snaps += 1
                        snap_bytes += len(o.data)
            whole += len(sc.encode(derived.scene.update(int(t * 1e9), t)))
            t = round(t + SCENE_PERIOD_S, 6)
        writer.finish()
        message_bytes = writer.bytes
    size = path.stat().st_size
    row = {
        "uavs": n,
        "seconds": seconds,
        "engine_cpu_s": round(t_run, 1),
        "messages": writer.count,
        "scene_bytes_per_s": per_s(sent, seconds),
        "scene_snapshots": snaps,
        "snapshot_bytes_mean": round(snap_bytes / snaps) if snaps else None,
        "delta_bytes_per_s": per_s(sent - snap_bytes, seconds),
        "whole_every_tick_bytes_per_s": per_s(whole, seconds),
        "scene_vs_whole_every_tick": round(sent / whole, 4) if whole else None,
        "recording_bytes": size,
        "recording_mb": round(size / 1e6, 2),
        "recorded_message_bytes": message_bytes,
        "scene_share_of_message_bytes": round(sent / message_bytes, 4) if message_bytes else None,
        "derived_cpu_pct": round(100 * cpu / seconds, 2),
    }
    print(
        f"{n:>4} UAVs in process, {seconds:g} s: /scene {kb(row['scene_bytes_per_s'])} kB/s "
        f"({snaps} snapshots of {kb(row['snapshot_bytes_mean'])} kB, deltas "
        f"{kb(row['delta_bytes_per_s'])} kB/s), whole scene every tick "
        f"{kb(row['whole_every_tick_bytes_per_s'])} kB/s; recording {row['recording_mb']} MB "
        f"({row['messages']} messages); deriving {row['derived_cpu_pct']} % of a core",
        flush=True,
    )
    return row


def _is_snapshot(doc: Any) -> bool:
    dels = doc.get("deletions", []) if isinstance(doc, dict) else []
    return bool(dels) and dels[0]["type"] == sc.DELETE_ALL


def one(n: int, seconds: float, seed: int, tmp: Path) -> dict[str, Any]:
    path = tmp / f"scene_{n}.toml"
    path.write_text(scale.scenario(n, seed))
    mission = f"bench_scene_{n}_{os.getpid()}"
    summary = tmp / f"scene_{n}.json"
    port = free_port()
    sampler = scale.Sampler(mission)
    sampler.start()
    watcher = Watcher(port)
    watcher.start()
    wall0 = time.time()
    proc = subprocess.run(
        [sys.executable, "-m", "swarm_cli", "launch", str(path), "--mission", mission]
        + ["--time-scale", "1", "--timeout", repr(seconds), "--view", f"127.0.0.1:{port}"]
        + ["--out", str(tmp / "runs"), "--summary", str(summary), "--no-report"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=seconds + 1800,
    )
    watcher.stop.set()
    watcher.join(timeout=5)
    sampler.stop.set()
    sampler.join(timeout=10)
    if not summary.exists():
        why = (proc.stderr.strip().splitlines() or ["launch failed"])[-1][:300]
        print(f"{n:>4} UAVs: FAILED: {why}", flush=True)
        return {"uavs": n, "error": why}
    doc = json.loads(summary.read_text())
    rec_path = Path(doc["recording"])
    with rec_path.open("rb") as f:
        rec = fmt.read(f)
    scene = [r for r in rec.records if r.topic == SCENE_TOPIC]
    snaps = [r for r in scene if _is_snapshot(r.message)]
    t0, t1 = scene[0].log_ns, scene[-1].log_ns
    span = (t1 - t0) / 1e9
    sent = sum(len(r.data) for r in scene)
    whole = whole_every_tick(rec, t0, t1)
    live_span = watcher.span
    setup = doc.get("setup_s") or 0.0
    busy = sampler.summary(wall0 + setup, kinds=("viewer", "recorder"))
    snap_bytes = [len(r.data) for r in snaps]
    message_bytes = sum(len(r.data) for r in rec.records)
    live = sum(watcher.bytes.values())
    row = {
        "uavs": n,
        "exit_code": proc.returncode,
        "end_reason": doc["end_reason"],
        "mission_wall_s": round(doc["wall_time"], 1),
        "scene_span_s": round(span, 1),
        "scene_messages": len(scene),
        "scene_snapshots": len(snaps),
        "scene_bytes_per_s": per_s(sent, span),
        "snapshot_bytes_mean": round(float(np.mean(snap_bytes))) if snaps else None,
        "delta_bytes_per_s": per_s(sent - sum(snap_bytes), span),
        "whole_every_tick_bytes_per_s": per_s(whole, span),
        "scene_vs_whole_every_tick": round(sent / whole, 4) if whole else None,
        "recording_bytes": rec_path.stat().st_size,
        "recording_mb": round(rec_path.stat().st_size / 1e6, 2),
        "recorded_message_bytes": message_bytes,
        "scene_share_of_message_bytes": round(sent / message_bytes, 4) if message_bytes else None,
        "live_messages": watcher.messages,
        "live_bytes_per_s": per_s(live, live_span),
        "live_scene_bytes_per_s": per_s(watcher.bytes[SCENE_TOPIC], live_span),
        "viewer_cpu_pct": busy.get("viewer", {}).get("busy_cpu_pct_mean"),
        "recorder_cpu_pct": busy.get("recorder", {}).get("busy_cpu_pct_mean"),
    }
    print(
        f"{n:>4} UAVs: /scene {kb(row['scene_bytes_per_s'])} kB/s ({len(snaps)} snapshots of "
        f"{kb(row['snapshot_bytes_mean'])} kB), whole scene every tick "
        f"{kb(row['whole_every_tick_bytes_per_s'])} kB/s; recording {row['recording_mb']} MB; "
        f"live {kb(row['live_bytes_per_s'])} kB/s; viewer CPU "
        f"{show(row['viewer_cpu_pct'], '.1f', '%')}, recorder "
        f"{show(row['recorder_cpu_pct'], '.1f', '%')}",
        flush=True,
    )
    return row


def main(
    sim_sizes: list[int],
    launch_sizes: list[int],
    seconds: float,
    seed: int,
    out: Path,
    args: dict[str, Any],
) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        sims = [in_process(n, seconds, seed, Path(tmp)) for n in sim_sizes]
        launched = [one(n, seconds, seed, Path(tmp)) for n in launch_sizes]
    doc = {"benchmark": "scene", **stamp(args), "seconds": seconds}
    write({**doc, "in_process": sims, "launched": launched}, out)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(
        prog="python -m bench.scene",
        description=__doc__,
        formatter_class=argparse.RawTextHelpFormatter,
    )
    ap.add_argument("--sim-sizes", default="5,100", help="UAV counts run in process")
    ap.add_argument("--launch-sizes", default="5,100", help="UAV counts launched with --view")
    ap.add_argument("--seconds", type=float, default=300.0, help="sim = wall seconds per size")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "scene.json")
    a = ap.parse_args()
    sizes = [[int(x) for x in v.split(",") if x] for v in (a.sim_sizes, a.launch_sizes)]
    main(sizes[0], sizes[1], a.seconds, a.seed, a.out, vars(a))
