"""Agent processes of `swarm launch`: start in waves, restart, respawn, watch, stop.

Knows nothing of Zenoh or the mission: liveliness tokens come in as a callable
returning the ids whose token is up, and a set-up restart's new command comes
from a callable, so the supervisor runs with any child processes.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from agents.network.netns import CutNet

STOP_GRACE_S = 3.0
# How long a SIGKILLed agent may take to go (wall s) before a shutdown goes on without it.
KILL_WAIT_S = 5.0
# Agents started at once, and how long to wait for a wave's tokens before the next.
START_WAVE = 16
WAVE_WAIT_S = 20.0
SETUP_RESTARTS = 2
POLL_S = 0.05


class LaunchError(Exception):
    """Set-up failed (exit 1)."""


def agent_env() -> dict[str, str]:
    """The environment an agent starts with: ours, with numpy's OpenBLAS on one thread
    (unless set already). Agents do no linear algebra worth a thread pool, and starting one
    costs 0.13 s of CPU per process: 30 s of the 2 cores when 230 agents start at once."""
    env = dict(os.environ)
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    return env


@dataclass
class AgentProc:
    """One agent process: its command, log, and whether its exit is expected."""

    kind: str
    ident: str
    endpoint: str
    cmd: list[str]
    log_path: Path
    proc: subprocess.Popen[bytes] | None = None
    log: IO[bytes] | None = None
    expected_exit: bool = False
    restarts: int = 0
    net: CutNet | None = None
    # Every PID it ran as, in start order (a respawn or set-up restart adds one).
    pids: list[int] = field(default_factory=list)

    def start(self) -> None:
        """Start (again), appending to the log; a new session, so signals go to it alone."""
        if self.log is not None:
            self.log.close()
        self.log = self.log_path.open("ab")
        self.expected_exit = False
        self.proc = subprocess.Popen(
            self.cmd,
            stdout=self.log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
            env=agent_env(),
        )
        self.pids.append(self.proc.pid)

    def started(self) -> bool:
        return self.proc is not None

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def kill(self) -> None:
        """SIGKILL, if running."""
        if self.proc is not None and self.alive():
            self.proc.kill()

    def freeze(self) -> None:
        """SIGSTOP."""
        if self.proc is not None:
            os.kill(self.proc.pid, signal.SIGSTOP)

    def thaw(self) -> None:
        """SIGCONT, if running."""
        if self.proc is not None and self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGCONT)

    def cuttable(self) -> bool:
        return self.net is not None

    def plug(self, up: bool) -> None:
        """Plug (True) or unplug (False) its namespace's link, if it has one."""
        if self.net is not None:
            self.net.plug(up)


@dataclass
class Supervisor:
    """The launcher's agent processes and what is expected of each."""

    procs: list[AgentProc]
    # Ids whose liveliness token is up.
    tokens: Callable[[], set[str]]
    stop: threading.Event = field(default_factory=threading.Event)
    # Agents that come back after a death, and after how many wall seconds.
    respawn_delay: Mapping[str, float] = field(default_factory=dict)
    wave: int = START_WAVE
    wave_wait_s: float = WAVE_WAIT_S
    setup_restarts: int = SETUP_RESTARTS
    grace_s: float = STOP_GRACE_S
    respawn_at: dict[str, float] = field(default_factory=dict)

    def by_id(self) -> dict[str, AgentProc]:
        return {p.ident: p for p in self.procs}

    def start_waves(self) -> None:
        """Start everyone in waves; dozens of interpreters and handshakes at once starve a
        small machine. A wave ends when its tokens are up, one of it died, or after a while."""
        waiting = [p for p in self.procs if not p.started()]
        for k in range(0, len(waiting), self.wave):
            wave = waiting[k : k + self.wave]
            for p in wave:
                p.start()
            ids = {p.ident for p in wave}
            end = time.monotonic() + self.wave_wait_s
            while time.monotonic() < end and not self.stop.is_set():
                if ids <= self.tokens() or any(not p.alive() for p in wave):
                    break
                time.sleep(POLL_S)

    def wait_up(self, want: set[str], timeout_s: float) -> bool:
        """Wait until every id in `want` has a token, restarting whoever dies meanwhile.

        False if stopped first; LaunchError if an agent keeps dying or time runs out.
        """
        deadline = time.monotonic() + timeout_s
        while not want <= self.tokens():
            for p in self.procs:
                if not p.alive():
                    self.restart(p)
            if self.stop.is_set():
                return False
            if time.monotonic() > deadline:
                missing = sorted(want - self.tokens())
                raise LaunchError(f"agents not up after {timeout_s:.0f}s: {missing}")
            time.sleep(POLL_S)
        return True

    def restart(self, p: AgentProc) -> None:
        """Start `p` again after a set-up death (a client listens on no port of its own)."""
        if p.restarts >= self.setup_restarts or p.kind == "router":
            raise LaunchError(f"agent {p.ident} exited during set-up (see {p.log_path})")
        p.restarts += 1
        p.start()

    def add(self, p: AgentProc) -> None:
        """Start one more agent now (no token to wait for)."""
        p.start()
        self.procs.append(p)

    def schedule_respawn(self, ident: str, when: float) -> None:
        self.respawn_at[ident] = when

    def respawn_due(self, now: float, epoch: float) -> list[AgentProc]:
        """Start again the agents whose respawn time has come; they join the mission at
        `epoch`."""
        due = [ident for ident, when in self.respawn_at.items() if now >= when]
        out = []
        for ident in due:
            del self.respawn_at[ident]
            p = self.by_id()[ident]
            if "--epoch" not in p.cmd:
                p.cmd = [*p.cmd, "--epoch", repr(epoch)]
            p.start()
            out.append(p)
        return out

    def watch(self, now: float) -> tuple[list[AgentProc], list[AgentProc]]:
        """(agents that died and will respawn, agents that died unexpectedly)."""
        respawning = []
        for p in self.procs:
            if (
                not p.alive()
                and p.ident in self.respawn_delay
                and p.ident not in self.respawn_at
                and not p.expected_exit
            ):
                p.expected_exit = True
                self.respawn_at[p.ident] = now + self.respawn_delay[p.ident]
                respawning.append(p)
        died = [p for p in self.procs if not p.alive() and not p.expected_exit]
        return respawning, died

    def running(self, ids: Iterable[str]) -> set[str]:
        """Those of `ids` that run, were not killed on purpose and are not waiting to respawn."""
        procs = self.by_id()
        return {
            i
            for i in ids
            if i in procs
            and procs[i].alive()
            and not procs[i].expected_exit
            and i not in self.respawn_at
        }

    def thaw(self, ids: Iterable[str]) -> None:
        procs = self.by_id()
        for i in ids:
            procs[i].thaw()

    def stop_agents(self) -> None:
        """Stop all but the recorder and the routers, the noise first."""
        stop_all([p for p in self.procs if p.kind == "noise"], self.grace_s)
        stop_all([p for p in self.procs if p.kind not in ("recorder", "router")], self.grace_s)

    def stop_recorder(self) -> None:
        """After the agents, so that it keeps what they said on their way out."""
        stop_all([p for p in self.procs if p.kind == "recorder"], self.grace_s)

    def stop_routers(self) -> None:
        """Last: everyone else speaks through them."""
        stop_all([p for p in self.procs if p.kind == "router"], self.grace_s)


def stop_all(procs: Sequence[AgentProc], grace_s: float = STOP_GRACE_S) -> list[AgentProc]:
    """SIGTERM everyone, then SIGKILL whoever is still there after the grace period; the
    ones not gone even KILL_WAIT_S after that (a saturated machine), left to the kernel
    and said on stderr, so that a shutdown always goes on to the recorder and routers."""
    for p in procs:
        p.expected_exit = True
        if p.alive() and p.proc is not None:
            p.proc.send_signal(signal.SIGTERM)
    running = [p.proc for p in procs if p.proc is not None]
    late = [proc for proc in _waited(running, grace_s) if proc.poll() is None]
    for proc in late:
        proc.kill()
    stuck = _waited(late, KILL_WAIT_S)
    left = [p for p in procs if p.proc in stuck]
    for p in left:
        print(f"{p.ident} did not exit {KILL_WAIT_S:g} s after SIGKILL", file=sys.stderr)
    for p in procs:
        if p.log is not None:
            p.log.close()
    return left


def _waited(
    procs: Sequence[subprocess.Popen[bytes]], within_s: float
) -> list[subprocess.Popen[bytes]]:
    """Wait for each of `procs` until `within_s` from now: those still running then."""
    deadline = time.monotonic() + within_s
    still = []
    for proc in procs:
        try:
            proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            still.append(proc)
    return still
