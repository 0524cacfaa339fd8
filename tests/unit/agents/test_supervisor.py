"""The supervisor's shutdown: it always goes on, even past an agent that will not go."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest

from agents.launch import supervisor
from agents.launch.supervisor import AgentProc, stop_all


class Unkillable:
    """A process that is still there after SIGTERM and SIGKILL (a saturated machine)."""

    def __init__(self) -> None:
        self.signals: list[str] = []
        self.pid = 0

    def poll(self) -> int | None:
        return None

    def send_signal(self, sig: int) -> None:
        self.signals.append("term")

    def kill(self) -> None:
        self.signals.append("kill")

    def wait(self, timeout: float | None = None) -> int:
        raise subprocess.TimeoutExpired("uav1", timeout or 0.0)


def agent(ident: str, tmp_path: Path, proc: object) -> AgentProc:
    p = AgentProc("uav", ident, "tcp/127.0.0.1:1", [], tmp_path / f"{ident}.log")
    p.proc = proc  # type: ignore[assignment]
    p.log = p.log_path.open("ab")
    return p


def test_an_agent_that_outlives_sigkill_is_said_and_the_others_still_stop(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(supervisor, "KILL_WAIT_S", 0.05)
    stuck = Unkillable()
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        procs = [agent("uav1", tmp_path, stuck), agent("uav2", tmp_path, sleeper)]
        procs[0].alive = lambda: True  # type: ignore[method-assign]
        left = stop_all(procs, grace_s=5.0)
        ended = sleeper.poll()
    finally:
        sleeper.kill()
        sleeper.wait()
    assert [p.ident for p in left] == ["uav1"]
    assert stuck.signals == ["term", "kill"]
    assert ended == -signal.SIGTERM  # it went within the grace
    assert all(p.log is not None and p.log.closed for p in procs)
    assert "uav1 did not exit" in capsys.readouterr().err
