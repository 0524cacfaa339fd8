"""Single agent processes: clean exit on SIGTERM, and the launcher noticing a death."""

from __future__ import annotations

import io
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from agents.runtime.node import Node, free_port, make_config
from swarm.wire.keys import Keys

from .conftest import LAUNCH, ROOT, agent_pids, start_launch, swarm_cmd, verified, wait_for_agents


def test_agents_exit_cleanly_on_sigterm_within_2s() -> None:
    mission = f"term_{os.getpid()}"
    keys = Keys(mission)
    path = LAUNCH / "paper_3uav.toml"
    watch_ep = f"tcp/127.0.0.1:{free_port()}"
    up: set[str] = set()
    lock = threading.Lock()

    def on_alive(key: str, alive: bool) -> None:
        with lock:
            (up.add if alive else up.discard)(key.rsplit("/", 1)[-1])

    node = Node(make_config([watch_ep], []))
    node.watch_liveliness(keys.all_alive, on_alive)
    procs = {}
    try:
        # The watcher is the router the clients use; a second router links to it.
        kinds = (("router", "router2"), ("uav", "uav1"), ("survivor", "s1"), ("observer", "obs1"))
        for kind, ident in kinds:
            listen = ["--listen", f"tcp/127.0.0.1:{free_port()}"] if kind == "router" else []
            procs[ident] = subprocess.Popen(
                swarm_cmd(
                    "agent",
                    kind,
                    "--scenario",
                    str(path),
                    "--id",
                    ident,
                    "--mission",
                    mission,
                    "--epoch",
                    repr(time.time() + 1.0),
                    *listen,
                    "--connect",
                    watch_ep,
                ),
                cwd=ROOT,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
            )
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            with lock:
                if up >= set(procs):
                    break
            time.sleep(0.05)
        assert up >= set(procs), f"tokens seen: {up}"
        time.sleep(1.5)  # past the epoch: the agents are in their loops
        for ident, p in procs.items():
            t0 = time.monotonic()
            p.send_signal(signal.SIGTERM)
            _, err = p.communicate(timeout=10)
            took = time.monotonic() - t0
            print(f"{ident}: exit {p.returncode} after SIGTERM in {took * 1000:.0f} ms")
            assert p.returncode == 0, err
            assert took < 2.0
        deadline = time.monotonic() + 5
        while up and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not up, f"tokens left after exit: {up}"
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
        node.close()


def test_unexpected_agent_death_exits_1(tmp_path: Path) -> None:
    mission = f"death_{os.getpid()}"
    p = start_launch(LAUNCH / "paper_3uav.toml", tmp_path, mission, merge_stderr=False)
    wait_for_agents(mission, 11)  # 8 agents, the recorder and 2 routers
    time.sleep(3.0)
    victim = next(
        pid
        for pid in agent_pids(mission)
        if b"s2" in Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    )
    os.kill(victim, signal.SIGKILL)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 1, out + err
    assert "agent s2 died unexpectedly" in err
    assert agent_pids(mission) == []


def test_launcher_restarts_an_agent_whose_port_was_taken(tmp_path: Path) -> None:
    """router1's first port is already bound: it dies in set-up and the routers start again,
    router1 elsewhere."""
    from agents.launch import launcher
    from swarm_cli.main import load_scenario

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as squatter:
        squatter.bind(("127.0.0.1", 0))
        squatter.listen()
        taken = squatter.getsockname()[1]
        ports = iter([taken])
        path = LAUNCH / "paper_3uav.toml"
        sc = launcher.with_overrides(load_scenario(path), f"squat_{os.getpid()}")
        out = io.StringIO()
        opts = launcher.LaunchOptions(
            time_scale=20.0,
            out_dir=tmp_path,
            summary_path=tmp_path / "s.json",
            ports=lambda: next(ports, None) or free_port(),
        )
        rc = launcher.main(sc, path, opts, out=out)
    assert rc == 0, out.getvalue()
    doc = json.loads((tmp_path / "s.json").read_text())
    verified(doc["recording"])
    assert [p["members"] for p in doc["partitions"]] == [["uav1", "uav2", "uav3"]]
    s1 = next(s for s in doc["survivors"] if s["id"] == "s1")
    assert s1["found_by"] == "uav1"
    log = next((tmp_path / "logs").glob("*/router1.log")).read_text()
    assert "Address" in log or "address" in log or "Error" in log, log[-2000:]


# A survivor or observer process that loads one of these is heavier than it needs to be.
HEAVY = ("numpy", "shapely", "matplotlib", "cryptography")

# Runs `swarm agent ...` in this interpreter, then prints which heavy modules it had loaded.
PROBE = f"""
import atexit, sys
from swarm_cli import main as cli
atexit.register(lambda: print("HEAVY=" + ",".join(m for m in {HEAVY!r} if m in sys.modules)))
sys.exit(cli.main(sys.argv[1:]))
"""

# A survivor walks through an observer's view (seen at t = 5, in view until t = 15), and the
# observer has noise and a scheduled alert: every path of both agents runs.
LIGHT_SCENARIO = """
time_scale = 5.0
[environment]
width = 40.0
height = 40.0
cell = 2.0
[[uavs]]
id = "uav1"
home = [0.0, 0.0]
speed = 1.0
[[survivors]]
id = "s1"
start = [10.0, 20.0]
bearing_deg = 90.0
speed = 1.0
[[observers]]
id = "obs1"
position = [20.0, 20.0]
radius = 5.0
noise_m = 0.5
noise_deg = 5.0
alerts = [{ survivor = "s1", t = 1.0 }]
"""


def test_survivor_and_observer_processes_load_no_heavy_modules(tmp_path: Path) -> None:
    """The real entry (`swarm agent survivor|observer`) runs until the observer has seen the
    survivor and re-alerted; neither process may have loaded numpy, shapely, matplotlib or
    cryptography."""
    from schemas.messages import Alert
    from swarm.wire import codec

    mission = f"light_{os.getpid()}"
    keys = Keys(mission)
    path = tmp_path / "light.toml"
    path.write_text(LIGHT_SCENARIO)
    hub = f"tcp/127.0.0.1:{free_port()}"
    alerts: list[Alert] = []

    def on_alert(key: str, payload: bytes) -> None:
        msg = codec.decode(payload)
        if isinstance(msg, Alert):
            alerts.append(msg)

    node = Node(make_config([hub], []))  # it listens: a router
    node.subscribe(keys.pattern("alert"), on_alert)
    epoch = repr(time.time() + 2.0)
    procs = {}
    try:
        for kind, ident in (("survivor", "s1"), ("observer", "obs1")):
            cmd = ["agent", kind, "--scenario", str(path), "--id", ident, "--mission", mission]
            cmd += ["--epoch", epoch, "--connect", hub]  # clients of our router
            procs[ident] = subprocess.Popen(
                [sys.executable, "-c", PROBE, *cmd],
                cwd=ROOT,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and len(alerts) < 3:
            time.sleep(0.1)
        assert len(alerts) >= 3, f"alerts: {alerts}"
        loaded = {}
        for ident, p in procs.items():
            p.send_signal(signal.SIGTERM)
            out, err = p.communicate(timeout=10)
            assert p.returncode == 0, err
            loaded[ident] = out.strip()
        assert loaded == {"s1": "HEAVY=", "obs1": "HEAVY="}
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
        node.close()
