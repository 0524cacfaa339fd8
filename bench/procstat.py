"""What /proc says of a process and of the machine: the one sampler of the benchmarks
and the tests that measure CPU or memory."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

TICKS = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    """User plus system CPU time of a process so far (OSError once it is gone)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS


def run_queue(pid: int) -> tuple[float, int]:
    """(seconds spent runnable but waiting for a core, times run) of a process's main
    thread so far (/proc/PID/schedstat; OSError once it is gone): how long a wake-up
    waits for a core on this machine."""
    _, wait_ns, slices = Path(f"/proc/{pid}/schedstat").read_text().split()
    return int(wait_ns) / 1e9, int(slices)


def memory_mb(pid: int) -> dict[str, float]:
    """VmRSS, and its anonymous and file-backed parts, in MB.

    The file-backed part (shared libraries) depends on what the page cache holds, so it
    varies from run to run; the anonymous part is the process's own.
    """
    fields = {"VmRSS:": "rss_mb", "RssAnon:": "anon_mb", "RssFile:": "file_mb"}
    out = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        name, *value = line.split()
        if name in fields:
            out[fields[name]] = int(value[0]) / 1024.0
    return out


def rss_mb(pid: int) -> float:
    """VmRSS in MB (0 for a process that has none, a zombie)."""
    return memory_mb(pid).get("rss_mb", 0.0)


def threads(pid: int) -> int:
    return len(list(Path(f"/proc/{pid}/task").iterdir()))


def machine_ticks() -> tuple[int, int]:
    """(busy, total) clock ticks of all the machine's cores so far (/proc/stat)."""
    f = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    idle = f[3] + f[4]
    return sum(f) - idle, sum(f)


@dataclass(frozen=True)
class AgentProcess:
    """A live `swarm agent KIND --id ID ...` process, as its command line names it."""

    pid: int
    kind: str
    ident: str | None
    parent: int


def agent_processes(mission: str | None = None, parent: int | None = None) -> list[AgentProcess]:
    """Every live (not zombie) agent process whose command line names `mission` and, if
    given, whose parent is `parent`, in PID order: the one way the benchmarks and the
    tests find a mission's agents."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            argv = (d / "cmdline").read_bytes().split(b"\0")
            if b"agent" not in argv or len(argv) <= argv.index(b"agent") + 1:
                continue
            if mission is not None and mission.encode() not in argv:
                continue
            # Only an agent's stat is read: the sampler runs beside what it measures.
            state, ppid = (d / "stat").read_text().rsplit(")", 1)[1].split()[:2]
        except (OSError, ValueError):
            continue
        if state == "Z" or (parent is not None and int(ppid) != parent):
            continue
        args = [a.decode(errors="replace") for a in argv]
        ident = args[args.index("--id") + 1] if "--id" in args[:-1] else None
        out.append(AgentProcess(int(d.name), args[args.index("agent") + 1], ident, int(ppid)))
    return sorted(out, key=lambda a: a.pid)
