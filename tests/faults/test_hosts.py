"""docs/transport.md's "same mission on real hosts" recipe, with namespaces as the hosts.

`python -m agents.network.radio` makes two namespaces joined by TUN interfaces on one /24: host
A and host B, each with an address of its own and a loopback of its own, so that the
only way between them is the radio. The test then runs that page's commands as they
stand, each with `ip netns exec <host>` in front: on B a router (router3) and B's agents
(uav2, s2, obs1) on it; on A `swarm launch` with `--connect` to B's router and
`--external` for B's agents (A's two routers, A's agents and the recorder). Once plain,
once `--secure` with `swarm pki` certificates naming both hosts' addresses.

From the recording (made at A) and the summary: agents of both hosts were heard,
alerts crossed the hosts both ways (obs1 at B reports s1 to uav1 at A; obs2 at A reports
s2 to uav2 at B) and both alerted survivors were found; the launcher started none of B's
agents; B's agents and router stopped on their own at the mission's end.
"""

from __future__ import annotations

import contextlib
import json
import os
import selectors
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from cryptography import x509

from agents.network.radio import SiteNames, pids_in, remove
from agents.runtime.node import free_port
from mcapio import recording as fmt
from schemas.messages import Alert, Liveliness, Pose, Start, SurvivorState
from tests.integration.conftest import ROOT, copy_scenario, verified

SWARM = str(Path(sys.executable).parent / "swarm")
TIME_SCALE = 10.0
# Sim s: the mission's end, when B's agents stop on their own. It settles (all_idle) at
# about t = 110; the margin is for a busy machine, where a lease may run out and the
# team re-partition and search on.
TIMEOUT = 240.0
# Host B's agents, by kind, as in docs/transport.md.
AT_B = {"uav2": "uav", "s2": "survivor", "obs1": "observer"}
B_ROUTER = "router3"
READY_S = 30.0
LAUNCH_S = 240.0
STOP_S = 10.0


@dataclass
class Hosts:
    """The two namespaces ("hosts") and the radio that joins them."""

    names: SiteNames
    radio: subprocess.Popen[bytes]

    def ns(self, host: str) -> str:
        return self.names.ns("AB".index(host))

    def ip(self, host: str) -> str:
        return self.names.ip("AB".index(host))


def _stop(p: subprocess.Popen[Any], sig: int = signal.SIGTERM) -> None:
    """Stop one process we started, by its pid: the signal, then SIGKILL."""
    if p.poll() is None:
        p.send_signal(sig)
        try:
            p.wait(timeout=STOP_S)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=STOP_S)


@pytest.fixture
def hosts() -> Iterator[Hosts]:
    """Two fresh namespaces on a free 10.232.N.0/24 (SiteNames checks `ip netns list` and
    `ip -o -4 addr` for clashes), joined by the radio; removed on every path."""
    names = SiteNames.choose(2, pid=os.getpid() + 4242)
    cmd = [sys.executable, "-m", "agents.network.radio", "--tag", names.tag, "--base", names.base]
    radio = subprocess.Popen(
        [*cmd, "--sites", "2"],
        cwd=ROOT,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        assert radio.stdout is not None
        sel = selectors.DefaultSelector()
        sel.register(radio.stdout, selectors.EVENT_READ)
        deadline = time.monotonic() + READY_S
        line = b""
        while not line.startswith(b'{"ready"'):
            assert time.monotonic() < deadline, "the radio never said ready"
            assert radio.poll() is None, f"the radio exited ({radio.returncode})"
            if sel.select(0.5):
                line = radio.stdout.readline()
        assert json.loads(line)["ready"] == names.namespaces()
        yield Hosts(names, radio)
    finally:
        # Anything of ours still in a host (the processes fixture stops them first).
        for pid in pids_in(names):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        if radio.poll() is None and radio.stdin is not None:
            with contextlib.suppress(OSError):
                radio.stdin.write(b"stop\n")
                radio.stdin.flush()
        _stop(radio)
        remove(names)
        left = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
        assert not any(ns in left for ns in names.namespaces()), left


@dataclass
class Procs:
    """Processes the test started in the hosts; each is stopped by its pid at the end."""

    hosts: Hosts
    logs: Path
    started: dict[str, subprocess.Popen[str]] = field(default_factory=dict)

    def run(self, host: str, name: str, argv: list[str]) -> subprocess.Popen[str]:
        """`ip netns exec <host> argv` in the background; its output to logs/<name>.log."""
        log = (self.logs / f"{name}.log").open("w")
        p = subprocess.Popen(
            ["ip", "netns", "exec", self.hosts.ns(host), *argv],
            cwd=ROOT,
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
            text=True,
            # Each console line in the log as it is printed (the launcher's tell the test
            # when the mission runs).
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        log.close()
        self.started[name] = p
        return p

    def log(self, name: str) -> str:
        return (self.logs / f"{name}.log").read_text(errors="replace")


@pytest.fixture
def procs(hosts: Hosts, tmp_path: Path) -> Iterator[Procs]:
    logs = tmp_path / "logs"
    logs.mkdir()
    ps = Procs(hosts, logs)
    try:
        yield ps
    finally:
        # The launcher first (Ctrl-C: it stops what it started), then B's processes.
        for name, p in ps.started.items():
            _stop(p, signal.SIGINT if name == "launch" else signal.SIGTERM)


def host_b(scenario: Path, port: int, secure: Path | None) -> dict[str, list[str]]:
    """docs/transport.md's host-B commands: a router, then B's agents on it."""
    proto = "tls" if secure else "tcp"
    tls = ["--tls", str(secure)] if secure else []
    s = str(scenario)
    cmds = {
        B_ROUTER: [SWARM, "agent", "router", "--scenario", s, "--id", B_ROUTER]
        + ["--listen", f"{proto}/0.0.0.0:{port}", *tls]
    }
    for ident, kind in AT_B.items():
        cmds[ident] = [SWARM, "agent", kind, "--scenario", s, "--id", ident]
        cmds[ident] += ["--connect", f"{proto}/127.0.0.1:{port}", *tls]
    return cmds


def host_a(scenario: Path, b_ip: str, port: int, secure: Path | None) -> list[str]:
    """docs/transport.md's host-A command (the launcher), plus where this test wants its output."""
    proto = "tls" if secure else "tcp"
    cmd = [SWARM, "launch", str(scenario), *(["--pki", str(secure)] if secure else [])]
    cmd += ["--connect", f"{proto}/{b_ip}:{port}"]
    for ident in AT_B:
        cmd += ["--external", ident]
    return cmd


@dataclass
class Mission:
    doc: dict[str, Any]
    rec: fmt.Recording
    console: str


def fly(
    hosts: Hosts,
    procs: Procs,
    tmp: Path,
    secure: Path | None = None,
    during: Callable[[int], None] | None = None,
) -> Mission:
    """Host B's commands, then host A's; wait for the launcher's end and for B's agents to
    stop on their own. `during(port of B's router)` runs once the mission's clock runs (the
    launcher has printed the first alert)."""
    mission = f"hosts_{'tls' if secure else 'tcp'}_{os.getpid()}"
    scenario = copy_scenario(
        tmp,
        "paper_3uav.toml",
        {"timeout = 300.0": f'timeout = {TIMEOUT:g}\nmission = "{mission}"'},
    )
    port = free_port()
    b = {name: procs.run("B", name, cmd) for name, cmd in host_b(scenario, port, secure).items()}
    out = tmp / "run"
    launch = procs.run(
        "A",
        "launch",
        host_a(scenario, hosts.ip("B"), port, secure)
        + ["--out", str(out), "--summary", str(out / "s.json")]
        + ["--time-scale", repr(TIME_SCALE), "--no-report"],
    )
    if during is not None:
        deadline = time.monotonic() + LAUNCH_S
        while " alerts: " not in procs.log("launch"):
            assert launch.poll() is None, procs.log("launch")
            assert time.monotonic() < deadline, procs.log("launch")
            time.sleep(0.2)  # the launcher's console goes to a file: poll it
        during(port)
    rc = launch.wait(timeout=LAUNCH_S)
    console = procs.log("launch")
    assert rc == 0, f"launch failed ({rc}):\n{console}"
    # B's processes end by themselves at the Start's t_end (the router 3 s later).
    for name, p in b.items():
        code = p.wait(timeout=TIMEOUT / TIME_SCALE + 60.0)
        assert code == 0, f"{name} at B exited {code}:\n{procs.log(name)}"
    doc: dict[str, Any] = json.loads((out / "s.json").read_text())
    verified(doc["recording"])
    with Path(doc["recording"]).open("rb") as f:
        rec = fmt.read(f)
    print(f"\n{console}")
    return Mission(doc, rec, console)


def assert_across_hosts(m: Mission) -> None:
    doc, rec = m.doc, m.rec
    assert "waiting for external agents: obs1, s2, uav2" in m.console
    # The launcher at A started none of B's agents: they came from the other host.
    assert not set(AT_B) & set(doc["pids"]), doc["pids"]
    assert {"router1", "router2", "uav1", "uav3", "s1", "s3", "obs2"} <= set(doc["pids"])
    # Both hosts heard in A's recording: every UAV's poses, both hosts' survivors' truth,
    # both hosts' observers' alerts, and B's router's token.
    posed = {r.message.uav for r in rec.messages(Pose) if isinstance(r.message, Pose)}
    assert posed == {"uav1", "uav2", "uav3"}, posed
    truths = {
        r.message.survivor
        for r in rec.messages(SurvivorState)
        if isinstance(r.message, SurvivorState)
    }
    assert {"s1", "s2"} <= truths, truths
    alerts = {
        (r.message.observer, r.message.survivor)
        for r in rec.messages(Alert)
        if isinstance(r.message, Alert)
    }
    assert alerts == {("obs1", "s1"), ("obs2", "s2")}, alerts
    tokens = {
        r.message.key.rsplit("/", 1)[-1]
        for r in rec.messages(Liveliness)
        if isinstance(r.message, Liveliness) and r.message.alive
    }
    assert {B_ROUTER, *AT_B} <= tokens, tokens
    starts = {r.message.epoch for r in rec.messages(Start) if isinstance(r.message, Start)}
    assert len(starts) == 1, starts
    # Alerts crossed both ways and were acted on: obs1 (B) -> uav1 (A), obs2 (A) -> uav2 (B).
    found = {s["id"]: s for s in doc["survivors"]}
    assert found["s1"]["alerted"] and found["s1"]["found_by"] == "uav1", found["s1"]
    assert found["s2"]["alerted"] and found["s2"]["found_by"] == "uav2", found["s2"]
    assert not found["s3"]["alerted"], found["s3"]
    # B's UAV counted as up (by its token) to the end, so the mission settled only once it
    # too was idle, well before the timeout.
    uavs = {u["id"]: u for u in doc["uavs"]}
    assert all(u["alive"] and u["final_mode"] == "done" for u in uavs.values()), m.console
    assert doc["end_reason"] == "all_idle" and doc["sim_time"] < TIMEOUT, m.console
    print(
        f"end {doc['end_reason']} at t={doc['sim_time']:.1f} sim, {doc['wall_time']:.1f} s wall; "
        f"found {[(s['id'], s['found_by'], s['t_found']) for s in doc['survivors']]}"
    )


def test_mission_over_two_hosts(hosts: Hosts, procs: Procs, tmp_path: Path) -> None:
    m = fly(hosts, procs, tmp_path)
    assert_across_hosts(m)
    assert m.doc["secure"] is None


def rogue(hosts: Hosts, procs: Procs, name: str, ep: str, *flags: str) -> subprocess.Popen[str]:
    """tests/faults/rogue.py at host B: listens to the mission and forges alerts for s3."""
    mission = f"hosts_tls_{os.getpid()}"
    argv = [sys.executable, "-m", "tests.faults.rogue", "--mission", mission, "--connect", ep]
    return procs.run("B", name, [*argv, "--duration", "4", *flags])


def rogue_result(procs: Procs, name: str) -> dict[str, Any]:
    p = procs.started[name]
    assert p.wait(timeout=60) == 0, procs.log(name)
    doc: dict[str, Any] = json.loads(procs.log(name).strip().splitlines()[-1])
    return doc


def test_secure_mission_over_two_hosts(hosts: Hosts, procs: Procs, tmp_path: Path) -> None:
    pki = tmp_path / "pki"
    made = subprocess.run(
        [SWARM, "pki", "--scenario", str(ROOT / "launch" / "paper_3uav.toml"), "--out", str(pki)]
        + ["--host", hosts.ip("A"), "--host", hosts.ip("B")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert made.returncode == 0, made.stderr
    # Every certificate names both hosts' addresses (and loopback).
    router = x509.load_pem_x509_certificate((pki / f"{B_ROUTER}.pem").read_bytes())
    san = router.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    named = {str(ip) for ip in san.get_values_for_type(x509.IPAddress)}
    assert named == {"127.0.0.1", hosts.ip("A"), hosts.ip("B")}, named
    # `swarm pki` refuses to overwrite a CA, and a bad address, with a usage error.
    again = subprocess.run(
        [SWARM, "pki", "--scenario", str(ROOT / "launch" / "paper_3uav.toml"), "--out", str(pki)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert again.returncode == 2 and "holds a CA already" in again.stderr, again.stderr
    bad = subprocess.run(
        [SWARM, "pki", "--scenario", str(ROOT / "launch" / "paper_3uav.toml")]
        + ["--out", str(tmp_path / "bad"), "--host", "host-b"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert bad.returncode == 2 and "--host" in bad.stderr, bad.stderr
    got: dict[str, dict[str, Any]] = {}

    def outsiders(port: int) -> None:
        """At B, against B's router: no certificate is refused; a stolen one (s2's) gets in
        but B's router's ACL keeps it from alerting as obs1."""
        ep = f"tls/127.0.0.1:{port}"
        rogue(hosts, procs, "no_cert", ep, "--ca", str(pki / "ca.pem"))
        stolen = ["--ca", str(pki / "ca.pem"), "--cert", str(pki / "s2.pem")]
        rogue(hosts, procs, "stolen", ep, *stolen, "--key", str(pki / "s2.key"))
        got["no certificate"] = rogue_result(procs, "no_cert")
        got["stolen s2"] = rogue_result(procs, "stolen")

    m = fly(hosts, procs, tmp_path, secure=pki, during=outsiders)
    assert_across_hosts(m)
    assert m.doc["secure"] == {"pki": str(pki)}
    print(f"rogues at B: {got}")
    assert got["no certificate"]["connected"] is False
    assert got["no certificate"]["received"] == 0
    assert got["stolen s2"]["connected"] and got["stolen s2"]["heard_start"]
    # The forged alerts for s3 never got past B's router (assert_across_hosts: s3 unalerted).
