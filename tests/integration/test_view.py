"""The live Foxglove view end to end: `swarm launch --view` and `swarm view --connect`.

Real processes on loopback; a test client (tests/foxglove_ws.py) speaks the Foxglove
WebSocket protocol to the viewer. What is checked: the server's greeting and channels,
every message against the JSON Schema its channel advertises, log times in sim time, a
whole scene at once for a viewer that (re)subscribes, and that a mission watched live
ends as it does unwatched.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import jsonschema
import pytest

from agents.runtime.node import free_port
from swarm.view.derived import schema_bytes
from swarm.wire.keys import Keys
from swarm_cli.main import load_scenario
from tests.foxglove_ws import FoxgloveClient, Received

from .conftest import LAUNCH, ROOT, run_launch, start_launch, swarm_cmd, verified

SCENARIO = LAUNCH / "paper_5uav.toml"
SC = load_scenario(SCENARIO)
UAVS = [u.id for u in SC.uavs]
TIME_SCALE = 5.0
# Whether the sweep finds s4 is a coin toss (tests/faults/conftest.py, HIDE_S4): killed
# before the clock starts it never publishes its truth, so the finds are the same each run.
HIDE_S4 = ("--kill", "s4@0")
DERIVED = {"/scene", "/survivors", "/mission", "/log"}
# Wall seconds: the launch's set-up (every agent up, then the epoch) on a loaded machine.
SETUP_S = 90.0
# A viewer's answer to a subscription, wall s: its loop runs every 0.05 s, at nice 10.
AT_ONCE_S = 2.0
# How far a found survivor's t_found (sim s) may move between two runs of this mission,
# with or without a viewer. Measured: seventeen runs of the plain mission at time scale 5
# on this 2-core machine (eight with s4 killed at t=0, six without, three of this test's
# own) found the same survivors by the same UAVs every time (s4 never), t_found spreading
# by 0.21 s (s1 14.06..14.27), 0.044 s (s2 23.584..23.628), 0.26 s (s3 6.30..6.56) and
# 0.30 s (s5 6.88..7.19); the end (all_idle) by 1.1 s (39.73..40.84). Runs with --view
# and with swarm view --connect stayed inside those ranges. 0.75 s is 2.5 times the
# largest spread (a pose period is 0.5 sim s).
T_FOUND_TOL_S = 0.75
END_TOL_S = 2.5
DELETE_ALL = 1


def url(port: int) -> str:
    return f"ws://127.0.0.1:{port}"


def validator(schema: dict[str, Any]) -> jsonschema.protocols.Validator:
    """The validator a schema asks for (`$schema`), Draft 7 for Foxglove's, which has none."""
    cls = jsonschema.validators.validator_for(schema, default=jsonschema.Draft7Validator)
    cls.check_schema(schema)
    return cls(schema)


def assert_valid(client: FoxgloveClient, msgs: list[Received]) -> None:
    """Each message is JSON that its channel's advertised schema accepts."""
    cache: dict[int, jsonschema.protocols.Validator] = {}
    for m in msgs:
        if m.channel_id not in cache:
            cache[m.channel_id] = validator(client.channels[m.channel_id].schema_json())
        errors = list(cache[m.channel_id].iter_errors(m.json()))
        assert not errors, (m.topic, [f"{list(e.path)}: {e.message}" for e in errors[:5]])


def assert_sim_time(msgs: list[Received], t_end: float) -> None:
    """Log times are sim time (ns in [0, t_end]), not UNIX time; a raw message's is its
    own `t`, a derived one's the viewer's sim time (the stamp it carries)."""
    for m in msgs:
        assert 0 <= m.log_time_ns <= t_end * 1e9, (m.topic, m.log_time_ns)
        doc = m.json()
        if m.topic.startswith("sar/") and "@alive" not in m.topic:
            assert m.log_time_ns == int(doc["t"] * 1e9), (m.topic, m.log_time_ns, doc["t"])
        elif m.topic == "/scene":
            stamps = {(e["timestamp"]["sec"], e["timestamp"]["nsec"]) for e in doc["entities"]}
            assert stamps <= {divmod(m.log_time_ns, 1_000_000_000)}, (m.log_time_ns, stamps)
        elif m.topic == "/mission":
            assert abs(doc["t"] * 1e9 - m.log_time_ns) < 1e3, (doc["t"], m.log_time_ns)


def is_snapshot(doc: dict[str, Any]) -> bool:
    return any(d["type"] == DELETE_ALL for d in doc["deletions"])


def assert_snapshot(m: Received) -> None:
    """A whole scene: led by an ALL deletion, one `uav/<id>` entity per UAV, the area."""
    doc = m.json()
    assert is_snapshot(doc), f"no ALL deletion: {doc['deletions']}"
    ids = {e["id"] for e in doc["entities"]}
    assert {f"uav/{u}" for u in UAVS} <= ids, sorted(ids)
    assert "area" in ids, sorted(ids)


def assert_channels(client: FoxgloveClient, mission: str) -> None:
    """The derived channels and every UAV's pose channel, each with its schema."""
    client.wait_topics(DERIVED, 10.0)
    keys = Keys(mission)
    poses = {keys.pose(u) for u in UAVS}
    # Raw channels appear as the first message of each key arrives: after the epoch.
    client.wait_topics(poses, SETUP_S)
    topics = client.topics()
    expect = {
        "/scene": "foxglove.SceneUpdate",
        "/survivors": "sar.SurvivorTable",
        "/mission": "sar.MissionStatus",
        "/log": "foxglove.Log",
        **dict.fromkeys(poses, "Pose"),
    }
    for topic, name in expect.items():
        ch = topics[topic]
        assert (ch.schema_name, ch.encoding, ch.schema_encoding) == (name, "json", "jsonschema")
        schema = ch.schema_json()
        assert schema == json.loads(schema_bytes(name)), topic
        validator(schema)
    assert "$schema" not in topics["/scene"].schema_json()
    draft = "https://json-schema.org/draft/2020-12/schema"
    assert topics[keys.pose(UAVS[0])].schema_json()["$schema"] == draft
    alive = [c for t, c in topics.items() if "/@alive/" in t]
    assert alive and all(c.schema_name == "Liveliness" for c in alive), sorted(topics)
    assert all(t in DERIVED or t.startswith(f"sar/{mission}/") for t in topics), sorted(topics)


def assert_server_info(client: FoxgloveClient, mission: str) -> None:
    info = client.server_info
    assert info is not None
    assert mission in info["name"], info
    assert "time" in info["capabilities"], info


def first_scene_after(client: FoxgloveClient, since: int) -> Received:
    """Read until a /scene message arrives (from index `since` of the messages on); it must
    come at once."""
    client.wait_for(lambda c: bool(c.received("/scene", since)), AT_ONCE_S)
    return client.received("/scene", since)[0]


def outcome(doc: dict[str, Any]) -> dict[str, tuple[bool, str | None, bool]]:
    return {s["id"]: (s["found"], s["found_by"], s["alerted"]) for s in doc["survivors"]}


def assert_same_outcome(watched: dict[str, Any], plain: dict[str, Any]) -> None:
    """The same survivors found by the same UAVs, at about the same sim times."""
    assert outcome(watched) == outcome(plain), (watched["survivors"], plain["survivors"])
    assert watched["end_reason"] == plain["end_reason"]
    for a, b in zip(watched["survivors"], plain["survivors"], strict=True):
        if a["found"]:
            assert abs(a["t_found"] - b["t_found"]) <= T_FOUND_TOL_S, (a, b)
    assert abs(watched["sim_time"] - plain["sim_time"]) <= END_TOL_S, (
        watched["sim_time"],
        plain["sim_time"],
    )
    assert all(u["alive"] for u in watched["uavs"])


def print_outcome(title: str, doc: dict[str, Any]) -> None:
    found = " ".join(f"{s['id']}:{s['found_by']}@{s['t_found']}" for s in doc["survivors"])
    print(
        f"\n[{title}] {doc['end_reason']} at t={doc['sim_time']} sim, "
        f"{doc['wall_time']} s wall: {found}"
    )


def stop(proc: subprocess.Popen[str]) -> None:
    """Ctrl-C a process still running (a failed test's), then wait for it."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)


def test_launch_view_serves_the_mission(tmp_path: Path) -> None:
    mission = f"view_{os.getpid()}"
    port = free_port()
    t0 = time.monotonic()
    launch = start_launch(
        SCENARIO,
        tmp_path / "view",
        mission,
        "--view",
        f"127.0.0.1:{port}",
        "--no-report",
        *HIDE_S4,
        time_scale=TIME_SCALE,
    )
    pose = Keys(mission).pose(UAVS[0])
    try:
        with FoxgloveClient.connect(url(port), SETUP_S) as client:
            assert_server_info(client, mission)
            assert_channels(client, mission)
            subs = client.subscribe(["/scene", pose])
            first = first_scene_after(client, 0)
            assert_snapshot(first)
            # Then what changed, every 0.2 s wall: at least three deltas and a few poses.
            client.wait_for(
                lambda c: (
                    sum(not is_snapshot(m.json()) for m in c.received("/scene")) >= 3
                    and len(c.received(pose)) >= 3
                ),
                10.0,
            )
            got = list(client.messages)
            assert {m.topic for m in got} == {"/scene", pose}
            assert {m.subscription_id for m in got} == set(subs.values())
            assert_valid(client, got)
            assert_sim_time(got, SC.timeout)
            assert client.server_time_ns is not None
            assert 0 <= client.server_time_ns <= SC.timeout * 1e9
            print(
                f"\nfirst client: {len(got)} messages, {len(client.received('/scene'))} "
                f"scenes, {len(client.received(pose))} poses, {len(client.channels)} channels, "
                f"at {time.monotonic() - t0:.1f} s wall"
            )
        # Gone and back: a new connection, a new subscription, the whole scene at once.
        with FoxgloveClient.connect(url(port), 10.0) as again:
            assert_server_info(again, mission)
            again.wait_topics(["/scene", pose], 5.0)
            t_sub = time.monotonic()
            again.subscribe(["/scene"])
            m = first_scene_after(again, 0)
            print(f"reconnected: the whole scene {m.wall - t_sub:.3f} s after subscribing")
            assert_snapshot(m)
            assert_valid(again, [m])
            assert_sim_time([m], SC.timeout)
            # The scene of now, not of the start: it shows the mission has moved on.
            assert m.log_time_ns > first.log_time_ns
        text, _ = launch.communicate(timeout=SETUP_S + SC.timeout / TIME_SCALE)
    finally:
        stop(launch)
    assert launch.returncode == 0, text
    assert "live view: ws://" in text, text
    assert "viewer died" not in text, text
    watched = json.loads((tmp_path / "view" / "s.json").read_text())
    verified(watched["recording"])
    plain, _ = run_launch(
        SCENARIO,
        tmp_path / "plain",
        "--time-scale",
        repr(TIME_SCALE),
        "--mission",
        f"plain_{os.getpid()}",
        "--no-report",
        *HIDE_S4,
    )
    print_outcome("with --view", watched)
    print_outcome("without", plain)
    assert_same_outcome(watched, plain)


def test_view_connect_joins_a_running_mission(tmp_path: Path) -> None:
    """`swarm view --connect` as an outside Zenoh client of the mission's first router: it
    asks for the scenario, serves the mission, and stops on Ctrl-C (exit 0) or at the
    mission's end (a second viewer, left to run)."""
    mission = f"viewc_{os.getpid()}"
    ep = f"tcp/127.0.0.1:{free_port()}"
    launch = start_launch(
        SCENARIO,
        tmp_path,
        mission,
        "--listen",
        ep,
        "--no-report",
        *HIDE_S4,
        time_scale=TIME_SCALE,
    )
    ports = {"view": free_port(), "view2": free_port()}
    viewers = {
        ident: subprocess.Popen(
            swarm_cmd(
                "view",
                "--connect",
                ep,
                "--mission",
                mission,
                "--port",
                str(port),
                "--id",
                ident,
                "--wait",
                repr(SETUP_S),
            ),
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        for ident, port in ports.items()
    }
    procs = list(viewers.values())
    try:
        with FoxgloveClient.connect(url(ports["view"]), SETUP_S) as client:
            assert_server_info(client, mission)
            assert_channels(client, mission)
            client.subscribe(["/scene", "/mission", "/survivors"])
            m = first_scene_after(client, 0)
            assert_snapshot(m)
            client.wait_for(
                lambda c: {"/mission", "/survivors"} <= {m.topic for m in c.messages}, AT_ONCE_S
            )
            assert_valid(client, client.messages)
            assert_sim_time(client.messages, SC.timeout)
            status = client.received("/mission")[-1].json()
            assert (status["survivors"], status["uavs"]) == (len(SC.survivors), len(UAVS))
            assert status["found"] <= status["alerted"] + status["survivors"]
            table = client.received("/survivors")[-1].json()
            assert [r["id"] for r in table["survivors"]] == [v.id for v in SC.survivors]
        # A live router, but no such mission behind it.
        wrong = subprocess.Popen(
            swarm_cmd("view", "--connect", ep, "--mission", "not_" + mission, "--wait", "2"),
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        procs.append(wrong)
        viewer = viewers["view"]
        assert viewer.poll() is None, "the viewer stopped before it was told to"
        viewer.send_signal(signal.SIGINT)
        _, err = viewer.communicate(timeout=30)
        assert viewer.returncode == 0, err
        assert "viewer: stopped" in err, err
        _, err = wrong.communicate(timeout=60)
        assert wrong.returncode == 1, err
        assert f"no mission 'not_{mission}' answered at {ep} in 2 s" in err, err
        assert "no router there" not in err and "Traceback" not in err, err
        text, _ = launch.communicate(timeout=SETUP_S + SC.timeout / TIME_SCALE)
        assert launch.returncode == 0, text
        # The other one stops by itself: the mission said it is over.
        _, err2 = viewers["view2"].communicate(timeout=60)
        assert viewers["view2"].returncode == 0, err2
        assert "viewer: stopped" in err2, err2
    finally:
        for p in procs:
            stop(p)
        stop(launch)
    doc = json.loads((tmp_path / "s.json").read_text())
    verified(doc["recording"])
    print_outcome("with swarm view --connect", doc)
    assert doc["end_reason"] == "all_idle", doc["end_reason"]


def test_view_connect_to_no_mission_exits_1() -> None:
    port = free_port()
    t0 = time.monotonic()
    p = subprocess.run(
        swarm_cmd(
            "view",
            "--connect",
            f"tcp/127.0.0.1:{port}",
            "--mission",
            "nobody_here",
            "--port",
            str(free_port()),
            "--wait",
            "2",
        ),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    took = time.monotonic() - t0
    print(f"\nswarm view with no mission: exit {p.returncode} after {took:.1f} s: {p.stderr!r}")
    assert p.returncode == 1, p.stderr
    assert "no mission 'nobody_here' answered" in p.stderr, p.stderr
    assert f"tcp/127.0.0.1:{port}" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr, p.stderr


def test_view_on_a_taken_port_exits_2(tmp_path: Path) -> None:
    """The WebSocket port is taken: a usage error before anything starts (the scenario is
    given, so no mission needs to answer)."""
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        p = subprocess.run(
            swarm_cmd(
                "view",
                "--connect",
                f"tcp/127.0.0.1:{free_port()}",
                "--scenario",
                str(SCENARIO),
                "--port",
                str(port),
            ),
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=60,
        )
    assert p.returncode == 2, p.stderr
    assert f"--view: cannot serve on 127.0.0.1:{port}: Address already in use" in p.stderr
    assert "Traceback" not in p.stderr, p.stderr


@pytest.mark.parametrize(
    "args",
    [[], ["--mission", "m"], ["--port", "0"]],
    ids=["bare", "mission", "port"],
)
def test_view_without_connect_exits_2(args: list[str]) -> None:
    p = subprocess.run(
        swarm_cmd("view", *args), cwd=ROOT, capture_output=True, text=True, timeout=60
    )
    assert p.returncode == 2, p.stderr
    assert "--connect" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr, p.stderr
