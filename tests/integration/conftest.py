"""Helpers for tests that start real processes: run `swarm` and read its summary."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from bench.procstat import agent_processes

ROOT = Path(__file__).resolve().parents[2]
LAUNCH = ROOT / "launch"


class Tap:
    """An independent client that keeps every payload of a mission with its receive wall time.

    It dials `endpoint` (a mission router's extra `--listen`) before the mission
    exists: a Zenoh client's session opens once a router answers, so it opens in
    the background and subscribes as soon as it can, which is before any agent
    has its Start.
    """

    def __init__(self, mission: str, endpoint: str) -> None:
        from agents.runtime.node import Node

        self.lock = threading.Lock()
        self.seen: list[tuple[str, bytes, float]] = []
        self.node: Node | None = None
        self.opener = threading.Thread(target=self._open, args=(mission, endpoint), daemon=True)
        self.opener.start()

    def _open(self, mission: str, endpoint: str) -> None:
        from agents.runtime.node import Node, make_config
        from swarm.wire.keys import Keys

        node = Node(make_config([], [endpoint]))
        node.subscribe(Keys(mission).all, self._take)
        self.node = node

    def _take(self, key: str, payload: bytes) -> None:
        with self.lock:
            self.seen.append((key, payload, time.time()))

    def messages(self, kind: type) -> list[Any]:
        """The decoded messages of one type, in arrival order."""
        from swarm.wire import codec

        with self.lock:
            out = [codec.decode(p) for _, p, _ in self.seen]
        return [m for m in out if isinstance(m, kind)]

    def close(self) -> None:
        self.opener.join(timeout=5.0)
        assert self.node is not None, "the tap never reached a router"
        self.node.close()


def swarm_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "swarm_cli", *args]


def verified(recording: str | Path) -> dict[str, Any]:
    """`swarm verify --json` on a recording (the real command): every promise holds (exit 0).
    Returns the verdict."""
    proc = subprocess.run(
        swarm_cmd("verify", str(recording), "--json"),
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert proc.returncode in (0, 1), f"verify failed ({proc.returncode}): {proc.stderr}"
    doc: dict[str, Any] = json.loads(proc.stdout)
    lines = [
        f"{v['promise']}: {v['agent']} t={v['t']:.2f}: {v['detail']}" for v in doc["violations"]
    ]
    assert proc.returncode == 0 and doc["ok"], f"{recording} breaks promises:\n" + "\n".join(lines)
    return doc


def run_launch(
    scenario: Path, tmp: Path, *extra: str, timeout: float = 240.0
) -> tuple[dict[str, Any], subprocess.CompletedProcess[str]]:
    """Run `swarm launch` to its end; return its JSON summary and the finished process."""
    summary = tmp / f"{scenario.stem}-summary.json"
    proc = subprocess.run(
        swarm_cmd("launch", str(scenario), "--out", str(tmp), "--summary", str(summary), *extra),
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
        env=dict(os.environ),
    )
    assert proc.returncode == 0, f"launch failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    doc: dict[str, Any] = json.loads(summary.read_text())
    if doc.get("recording"):
        verified(doc["recording"])
    return doc, proc


def start_launch(
    scenario: Path,
    tmp: Path,
    mission: str,
    *extra: str,
    merge_stderr: bool = True,
    time_scale: float = 1.0,
) -> subprocess.Popen[str]:
    """Start `swarm launch` in the background; its summary goes to tmp/s.json."""
    return subprocess.Popen(
        swarm_cmd(
            "launch",
            str(scenario),
            "--mission",
            mission,
            "--time-scale",
            repr(time_scale),
            "--out",
            str(tmp),
            "--summary",
            str(tmp / "s.json"),
            *extra,
        ),
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT if merge_stderr else subprocess.PIPE,
        text=True,
    )


def wait_for_agents(mission: str, count: int, timeout: float = 90.0) -> list[int]:
    """Wait until `count` agent processes of the mission run; return their PIDs."""
    deadline = time.monotonic() + timeout
    while len(agent_pids(mission)) < count and time.monotonic() < deadline:
        time.sleep(0.2)  # polling /proc: there is nothing to wait on
    pids = agent_pids(mission)
    assert len(pids) == count, f"{len(pids)} of {count} agents of {mission} running"
    return pids


def agent_pids(mission: str) -> list[int]:
    """PIDs of live processes whose command line names this mission."""
    return [a.pid for a in agent_processes(mission)]


def pid_of(mission: str, ident: str) -> int | None:
    """The PID of agent `ident` of the mission (its command line names both), if it runs."""
    return next((a.pid for a in agent_processes(mission) if a.ident == ident), None)


def proc_stat(pid: int) -> tuple[str, int] | None:
    """(scheduler state letter, start time in clock ticks) of a PID, or None if there is none."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    # The command name (field 2) is in parentheses and may hold spaces: split after it.
    rest = text[text.rindex(")") + 2 :].split()
    return rest[0], int(rest[19])


@dataclass(frozen=True)
class Sample:
    """One reading of a watched thing: the wall time (time.time()) and what was read."""

    wall: float
    value: str


class Sampler:
    """Reads the state of watched processes (and files) from a thread, every `period_s`.

    A process reads as its /proc state letter (R, S, D, T, t, Z...) while it is the same
    process (same start time) and as "gone" once it is not; a file as its stripped text
    or "gone". It only records: a test judges the samples afterwards by their times
    against the recording, so no reading is a synchronisation.
    """

    def __init__(self, period_s: float = 0.02) -> None:
        self.period_s = period_s
        self.lock = threading.Lock()
        self.procs: dict[str, tuple[int, int]] = {}
        self.files: dict[str, Path] = {}
        self.taken: dict[str, list[Sample]] = {}
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name="sampler", daemon=True)
        self.thread.start()

    def watch_pid(self, name: str, pid: int) -> bool:
        """Start reading process `pid` as `name`; False if it is already gone."""
        st = proc_stat(pid)
        if st is None:
            return False
        with self.lock:
            self.procs[name] = (pid, st[1])
            self.taken.setdefault(name, [])
        return True

    def watch_file(self, name: str, path: Path) -> None:
        with self.lock:
            self.files[name] = path
            self.taken.setdefault(name, [])

    def samples(self, name: str) -> list[Sample]:
        with self.lock:
            return list(self.taken.get(name, []))

    def _read_all(self) -> None:
        with self.lock:
            procs, files = dict(self.procs), dict(self.files)
        for name, (pid, started) in procs.items():
            st = proc_stat(pid)
            value = st[0] if st is not None and st[1] == started else "gone"
            self._add(name, value)
        for name, path in files.items():
            try:
                value = path.read_text().strip()
            except OSError:
                value = "gone"
            self._add(name, value)

    def _add(self, name: str, value: str) -> None:
        with self.lock:
            self.taken[name].append(Sample(time.time(), value))

    def _run(self) -> None:
        while not self.stop.wait(self.period_s):
            self._read_all()

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=5.0)


def copy_scenario(tmp: Path, name: str, replace: dict[str, str], stem: str | None = None) -> Path:
    """Write a copy of shipped scenario `name` into `tmp`, each `old` text replaced by `new`."""
    text = (LAUNCH / name).read_text()
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    path = tmp / f"{stem or Path(name).stem}.toml"
    path.write_text(text)
    return path


@pytest.fixture
def scenario_copy(tmp_path: Path):  # type: ignore[no-untyped-def]
    """Write a modified copy of a shipped scenario: scenario_copy(name, {old: new}, stem)."""

    def make(name: str, replace: dict[str, str], stem: str | None = None) -> Path:
        return copy_scenario(tmp_path, name, replace, stem)

    return make
