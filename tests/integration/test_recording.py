"""The recorder in real missions: byte-exact round trip, schemas, SIGKILL, and `swarm inspect`."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from collections import Counter
from pathlib import Path

import jsonschema

from agents.runtime.node import free_port
from mcapio import recording
from schemas.messages import MESSAGE_TYPES, Liveliness
from swarm.wire import codec

from .conftest import LAUNCH, ROOT, Tap, agent_pids, run_launch, start_launch, swarm_cmd, verified
from .test_launch import settled_reason


def read_file(path: str | Path) -> recording.Recording:
    with open(path, "rb") as f:
        return recording.read(f)


def test_round_trip_schemas_and_inspect(tmp_path: Path) -> None:
    mission = f"rec_{os.getpid()}"
    ep = f"tcp/127.0.0.1:{free_port()}"
    tap = Tap(mission, ep)
    try:
        doc, proc = run_launch(
            LAUNCH / "paper_5uav.toml",
            tmp_path,
            "--time-scale",
            "20",
            "--mission",
            mission,
            "--listen",
            ep,
            "--no-report",
        )
    finally:
        time.sleep(0.3)
        tap.close()
    rec = read_file(doc["recording"])
    assert rec.complete and rec.error is None
    by_type = Counter(r.schema for r in rec.records)
    print(
        f"\nrecorded {len(rec.records)} messages, {sum(len(r.data) for r in rec.records)} bytes: "
        f"{dict(by_type)}"
    )
    for kind in (
        "Pose",
        "Heartbeat",
        "Plan",
        "Partition",
        "Coverage",
        "Detection",
        "SurvivorState",
        "Alert",
        "Event",
        "Start",
        "Liveliness",
        "foxglove.SceneUpdate",
        "foxglove.Log",
        "sar.SurvivorTable",
        "sar.MissionStatus",
    ):
        assert by_type[kind] > 0, f"no {kind} recorded"
    validators = {
        s.name: jsonschema.Draft202012Validator(json.loads(s.data)) for s in rec.schemas.values()
    }
    names = {k.__name__ for k in MESSAGE_TYPES}
    for r in rec.records:
        assert rec.channels  # one channel per topic
        if r.schema in names:
            decoded = codec.decode(r.data)
            assert type(decoded).__name__ == r.schema
            assert r.message == decoded
        validators[r.schema].validate(json.loads(r.data))
    topics = [c.topic for c in rec.channels.values()]
    assert len(topics) == len(set(topics))
    # Byte-identical: everything the independent peer heard is in the file, unchanged.
    recorded = Counter((r.topic, r.data) for r in rec.records)
    heard = Counter((k, p) for k, p, _ in tap.seen)
    missing = heard - recorded
    assert not missing, f"{sum(missing.values())} messages heard but not recorded"
    # Liveliness changes are there too: every agent started.
    started = {
        r.message.key.rsplit("/", 1)[-1]
        for r in rec.records
        if isinstance(r.message, Liveliness) and r.message.alive
    }
    assert {"uav1", "uav5", "s1", "obs1"} <= started
    # swarm inspect --json agrees with the launch summary on every survivor.
    p = subprocess.run(
        swarm_cmd("inspect", doc["recording"], "--json"),
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    assert p.returncode == 0, p.stderr
    ins = json.loads(p.stdout)
    assert ins["survivors"] == doc["survivors"]
    assert {c["topic"] for c in ins["channels"]} == set(topics)
    kinds = {e["kind"] for e in ins["events"]}
    assert {"alert", "wbe_start", "find", "agent_start"} <= kinds
    text = subprocess.run(
        swarm_cmd("inspect", doc["recording"]), capture_output=True, text=True, cwd=ROOT, timeout=60
    )
    assert text.returncode == 0 and "wbe_start" in text.stdout and "no summary" not in text.stdout
    echo = subprocess.run(
        swarm_cmd("inspect", doc["recording"], "--echo", "*/detection"),
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    lines = [json.loads(x) for x in echo.stdout.splitlines()]
    assert lines and all(x["topic"].endswith("/detection") for x in lines)
    assert len(lines) == by_type["Detection"]


def test_sigkilled_recorder_leaves_a_readable_file(tmp_path: Path) -> None:
    mission = f"reckill_{os.getpid()}"
    ep = f"tcp/127.0.0.1:{free_port()}"
    tap = Tap(mission, ep)
    path = LAUNCH / "paper_3uav.toml"
    p = start_launch(
        path, tmp_path, mission, "--listen", ep, "--no-report", time_scale=5.0, merge_stderr=False
    )
    try:
        deadline = time.monotonic() + 90
        rec_pid = None
        while rec_pid is None and time.monotonic() < deadline:
            for pid in agent_pids(mission):
                if b"recorder" in Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0"):
                    rec_pid = pid
            time.sleep(0.1)
        assert rec_pid is not None
        while not any(k.endswith("/pose") for k, _, _ in tap.seen) and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(2.0)
        os.kill(rec_pid, signal.SIGKILL)
        t_kill = time.time()
        out, err = p.communicate(timeout=240)
    finally:
        time.sleep(0.3)
        tap.close()
    # The swarm went on to its end; the launcher reports the unexpected death with exit 1.
    assert p.returncode == 1, out + err
    assert "recorder died unexpectedly" in err
    doc = json.loads((tmp_path / "s.json").read_text())
    assert doc["end_reason"] == settled_reason(doc)
    assert all(s["found"] for s in doc["survivors"] if s["alerted"])
    rec = read_file(doc["recording"])
    assert not rec.complete
    # Cut short, it is still a history to check.
    verified(doc["recording"])
    recorded = Counter((r.topic, r.data) for r in rec.records)
    before = Counter((k, d) for k, d, w in tap.seen if w < t_kill - 1.0)
    lost = before - recorded
    print(
        f"\nrecorder killed: {len(rec.records)} messages readable, "
        f"{sum(before.values())} heard more than 1 s before the kill, {sum(lost.values())} lost"
    )
    assert not lost
    ins = subprocess.run(
        swarm_cmd("inspect", doc["recording"]), capture_output=True, text=True, cwd=ROOT, timeout=60
    )
    assert ins.returncode == 0 and "no summary section" in ins.stdout
