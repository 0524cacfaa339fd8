"""The supervisor alone, with trivial child processes: waves, set-up restarts, respawn,
death detection and stopping. A child's "token" is up while it runs."""

from __future__ import annotations

import signal
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from agents.launch.supervisor import AgentProc, LaunchError, Supervisor

SLEEP = [sys.executable, "-c", "import time; print('up', flush=True); time.sleep(60)"]
EXIT = [sys.executable, "-c", "raise SystemExit(3)"]
STUBBORN = [
    sys.executable,
    "-c",
    "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); "
    "print('up', flush=True); time.sleep(60)",
]


def proc(tmp: Path, ident: str, cmd: list[str], kind: str = "uav") -> AgentProc:
    return AgentProc(
        kind, ident, f"tcp/127.0.0.1:{1000 + len(ident)}", list(cmd), tmp / f"{ident}.log"
    )


def tokens(procs: list[AgentProc]) -> set[str]:
    """Running children that said they are up."""
    return {p.ident for p in procs if p.alive() and "up" in p.log_path.read_text()}


def flaky(marker: Path) -> list[str]:
    """Exits 3 the first time, runs the second: a port taken once."""
    return [
        sys.executable,
        "-c",
        f"import pathlib, time; m = pathlib.Path({str(marker)!r})\n"
        "if not m.exists():\n    m.touch(); raise SystemExit(3)\n"
        "print('up', flush=True); time.sleep(60)",
    ]


def supervisor(procs: list[AgentProc], **kw: object) -> Supervisor:
    return Supervisor(procs, tokens=lambda: tokens(procs), grace_s=1.0, **kw)  # type: ignore[arg-type]


@pytest.fixture
def sups() -> Iterator[list[Supervisor]]:
    made: list[Supervisor] = []
    yield made
    for s in made:
        s.stop_agents()
        s.stop_recorder()
        s.stop_routers()


def test_start_in_waves_and_wait_for_every_token(tmp_path: Path, sups: list[Supervisor]) -> None:
    procs = [proc(tmp_path, f"a{k}", SLEEP) for k in range(5)]
    sup = supervisor(procs, wave=2)
    sups.append(sup)
    sup.start_waves()
    assert all(p.started() for p in procs)
    assert sup.wait_up({p.ident for p in procs}, 20.0)
    assert sup.running(["a0", "a4", "nobody"]) == {"a0", "a4"}


def test_a_set_up_death_restarts_the_agent(tmp_path: Path, sups: list[Supervisor]) -> None:
    procs = [proc(tmp_path, "ok", SLEEP), proc(tmp_path, "bad", flaky(tmp_path / "once"))]
    sup = supervisor(procs)
    sups.append(sup)
    sup.start_waves()
    assert sup.wait_up({"ok", "bad"}, 20.0)
    assert procs[1].restarts == 1 and procs[0].restarts == 0


def test_an_agent_that_keeps_dying_in_set_up_fails_the_launch(
    tmp_path: Path, sups: list[Supervisor]
) -> None:
    procs = [proc(tmp_path, "bad", EXIT)]
    sup = supervisor(procs)
    sups.append(sup)
    sup.start_waves()
    with pytest.raises(LaunchError, match="agent bad exited during set-up"):
        sup.wait_up({"bad"}, 30.0)
    assert procs[0].restarts == 2


def test_wait_up_times_out_or_stops(tmp_path: Path, sups: list[Supervisor]) -> None:
    procs = [proc(tmp_path, "a", SLEEP)]
    stop = threading.Event()
    sup = supervisor(procs, stop=stop)
    sups.append(sup)
    sup.start_waves()
    with pytest.raises(LaunchError, match=r"agents not up after 0s: \['ghost'\]"):
        sup.wait_up({"a", "ghost"}, 0.2)
    stop.set()
    assert sup.wait_up({"a", "ghost"}, 10.0) is False


def test_a_death_respawns_on_the_same_endpoint_with_the_epoch(
    tmp_path: Path, sups: list[Supervisor]
) -> None:
    procs = [proc(tmp_path, "uav1", SLEEP), proc(tmp_path, "s1", SLEEP, "survivor")]
    sup = supervisor(procs, respawn_delay={"uav1": 1.0})
    sups.append(sup)
    sup.start_waves()
    endpoint = procs[0].endpoint
    procs[0].kill()
    assert procs[0].proc is not None
    procs[0].proc.wait(5.0)
    respawning, died = sup.watch(now=100.0)
    assert respawning == [procs[0]] and died == []
    assert sup.running(["uav1", "s1"]) == {"s1"}
    assert sup.watch(now=100.5) == ([], [])
    assert sup.respawn_due(100.9, epoch=12.5) == []
    assert sup.respawn_due(101.0, epoch=12.5) == [procs[0]]
    assert procs[0].alive() and procs[0].endpoint == endpoint
    assert procs[0].cmd[-2:] == ["--epoch", "12.5"]
    assert sup.running(["uav1"]) == {"uav1"}


def test_unexpected_deaths_are_reported_and_expected_ones_not(
    tmp_path: Path, sups: list[Supervisor]
) -> None:
    procs = [proc(tmp_path, "a", SLEEP), proc(tmp_path, "b", SLEEP), proc(tmp_path, "c", SLEEP)]
    sup = supervisor(procs)
    sups.append(sup)
    sup.start_waves()
    assert sup.watch(time.time()) == ([], [])
    procs[1].expected_exit = True  # as a kill fault does
    for p in procs[:2]:
        p.kill()
        assert p.proc is not None
        p.proc.wait(5.0)
    assert sup.watch(time.time()) == ([], [procs[0]])


def test_stop_terms_then_kills_the_recorder_then_the_routers_go_last(tmp_path: Path) -> None:
    procs = [
        proc(tmp_path, "a", SLEEP),
        proc(tmp_path, "stubborn", STUBBORN),
        proc(tmp_path, "recorder", SLEEP, "recorder"),
        proc(tmp_path, "router1", SLEEP, "router"),
    ]
    sup = supervisor(procs)
    sup.start_waves()
    assert sup.wait_up({"a", "stubborn", "recorder", "router1"}, 10.0)
    t0 = time.monotonic()
    sup.stop_agents()
    assert time.monotonic() - t0 >= 0.9
    assert procs[0].proc is not None and procs[0].proc.returncode == -signal.SIGTERM
    assert procs[1].proc is not None and procs[1].proc.returncode == -signal.SIGKILL
    assert procs[2].alive()
    sup.stop_recorder()
    assert not procs[2].alive() and procs[3].alive()
    sup.stop_routers()
    assert not procs[3].alive()
    assert all(p.expected_exit for p in procs)
    assert sup.watch(time.time()) == ([], [])
